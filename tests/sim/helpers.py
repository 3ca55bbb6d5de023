"""Scenes built in code for the simulation tests."""

import numpy as np

from foamlab import FoamState, Scene


def scene(foam=None, objects=(), accuracy="balanced", **top):
    d = {"foam": {"k_r": 1.0, "k_a": 0.0, "k_v": 0.0, "k_air": 0.1, **(foam or {})},
         "objects": list(objects), "accuracy": accuracy, **top}
    return Scene.from_dict(d)


def random_foam(n, seed=0, box=6.0, rmin=0.5, rmax=1.2):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, box, (n, 3))
    rad = rng.uniform(rmin, rmax, n)
    return FoamState(pos, rad, ids=rng.permutation(n) * 3 + 1)
