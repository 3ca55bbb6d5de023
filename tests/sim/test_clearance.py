"""Clearance records (foamlab/sim/forces.py ``clearance_bound``): the surface kernels pass over a
bubble whose record proves it clear of every surface. The bound must never be above the true
clearance (an invariant checked against every surface's distance by brute force), and skipping by
it must not change a single bit of a simulation (checked against the same run with every record
void, so that every bubble looks at every surface each time)."""

import numpy as np
import pytest

from foamlab import Simulator
from foamlab.geometry.surfaces import compile_surfaces, surface_distance
from foamlab.sim import forces

from .helpers import random_foam, scene


def _objects(moving):
    w = [0.0, 0.0, 0.3] if moving else [0.0, 0.0, 0.0]
    return [{"kind": "box", "min": [-1.0, -1.0, -1.0], "max": [7.0, 7.0, 9.0], "k_of": 0.5},
            {"kind": "sphere", "center": [3.0, 3.0, 2.5], "radius": 1.2, "velocity": w},
            {"kind": "plane", "point": [0.0, 0.0, -0.5], "normal": [0.0, 0.0, 1.0], "velocity": w,
             "k_of": 0.2}]


def test_bound_never_exceeds_the_true_clearance():
    surf = compile_surfaces(scene(objects=_objects(True)).simulated_objects(), 1.0, 0.0)
    rng = np.random.default_rng(3)
    n = 400
    rad = rng.uniform(0.3, 1.0, n)
    clear = np.zeros((n, 5))
    p0 = rng.uniform(-1, 8, (n, 3))
    t0 = rng.uniform(0, 2, n)
    for i in range(n):
        s = min(surface_distance(surf.kind, surf.at(t0[i]), k, *p0[i])[0] for k in range(surf.count))
        clear[i] = (*p0[i], t0[i], s - rad[i])
    assert surf.speed == pytest.approx(0.3)
    for move, dt in ((0.7, 1.0), (0.05, 0.2)):  # far, and as far as a step or two goes
        p1 = p0 + rng.normal(0, move, (n, 3))
        t1 = t0 + rng.uniform(-dt, dt, n)
        tight = 0
        for i in range(n):
            true = min(surface_distance(surf.kind, surf.at(t1[i]), k, *p1[i])[0]
                       for k in range(surf.count))
            b = forces.clearance_bound(clear, i, *p1[i], t1[i], surf.speed)
            assert b <= true - rad[i] + 1e-12
            tight += b > true - rad[i] - 0.25
        if move < 0.1:
            assert tight > 0.9 * n  # a useful bound, not just -inf


def _void_records(monkeypatch):
    def void(self):
        c = np.zeros((len(self._rad), 5))
        c[:, 4] = -np.inf
        return c
    monkeypatch.setattr(Simulator, "_clearance", void)


@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("level", ["draft", "balanced"])
def test_skipping_changes_nothing(monkeypatch, level, moving):
    foam = {"k_r": 4.0, "k_a": 1.0, "k_v": 1.0, "k_air": 0.1, "gravity": [0.0, 0.2, -0.5]}
    sc = scene(foam, _objects(moving), accuracy=level)
    state = random_foam(150, seed=5, box=6.0, rmin=0.4, rmax=0.8)
    sim = Simulator(sc, state=state)
    sim.advance(0.6)
    rec = sim._clearance()
    skipped = np.array([forces.clearance_bound(rec, i, *sim._pos[i], sim.t, sim._surf.speed)
                        for i in range(len(rec))]) > 0
    assert skipped.mean() > 0.3  # the run did pass bubbles over
    assert sim.stats["kept_inside"] >= 0
    with monkeypatch.context() as m:
        _void_records(m)
        ref = Simulator(sc, state=state)
        ref.advance(0.6)
    assert ref.stats["steps"] == sim.stats["steps"]
    np.testing.assert_array_equal(sim.state.positions, ref.state.positions)
    np.testing.assert_array_equal(sim.state.velocities, ref.state.velocities)
