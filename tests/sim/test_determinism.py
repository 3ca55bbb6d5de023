"""Same seed and same calls give identical arrays; another seed gives another foam."""

import numpy as np

from foamlab import Simulator

from .helpers import scene

FOAM = {"k_a": 0.3, "k_v": 1.0, "gravity": [0, 0, -0.3], "rupture_rate": 0.4,
        "initial": {"count": 300, "box": [[0, 0, 0], [6, 6, 6]], "radius_mean": 0.5,
                    "radius_std": 0.1, "seed": 1},
        "sources": [{"rate": 60.0, "box": [[0, 0, 0], [6, 6, 1]], "radius_mean": 0.4}]}
OBJ = [{"kind": "box", "min": [-1, -1, -1], "max": [7, 7, 9]}]


def run(seed, level="balanced"):
    sim = Simulator(scene(FOAM, OBJ, accuracy=level), seed=seed)
    for _ in range(10):
        sim.advance(0.04)
    sim.set_params(k_a=0.0)
    sim.advance(0.1)
    return sim.state


def test_same_seed_same_foam():
    for level in ("draft", "accurate"):
        a, b = run(5, level), run(5, level)
        for f in ("positions", "radii", "velocities", "ids"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_other_seed_other_foam():
    a, b = run(5), run(6)
    assert a.count != b.count or not np.array_equal(a.ids, b.ids)


def test_ids_stay_unique_and_stable():
    sim = Simulator(scene(FOAM, OBJ), seed=3)
    first = sim.state
    for _ in range(10):
        sim.advance(0.05)
    st = sim.state
    assert len(np.unique(st.ids)) == st.count
    survivors = np.intersect1d(first.ids, st.ids)
    # a survivor keeps its radius: the id follows the bubble
    r0 = dict(zip(first.ids, first.radii))
    r1 = dict(zip(st.ids, st.radii))
    assert len(survivors) > 0 and all(r0[i] == r1[i] for i in survivors)
    assert st.ids.max() >= first.ids.max()  # new bubbles got fresh ids
