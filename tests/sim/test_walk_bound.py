"""The neighbour list's walk bound (foamlab/sim/neighbours.py ``NeighbourList.note_step``): summed
from the build, the integrator's largest move of each accepted step (in radii) times the largest
radius bounds every bubble's displacement (the triangle inequality), so while it stays under the
half skin the list needs no pass over the positions. The list must stay valid (every pair closer
than ``r_i + r_j`` listed) whichever way ``stale`` decides, the pass must be skipped only along an
unbroken chain of noted steps from the positions it was built on, and a simulation must move its
bubbles exactly as it does with every step checked."""

import math

import numpy as np
import pytest

from foamlab import Simulator
from foamlab.sim import neighbours
from foamlab.sim.neighbours import NeighbourList

from .helpers import random_foam, scene


def _missing(nl, pos, rad):
    """Pairs in contact (d < r_i + r_j) that the list does not hold (brute force)."""
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    touch = (d < rad[:, None] + rad[None]) & ~np.eye(len(rad), dtype=bool)
    listed = np.zeros_like(touch)
    for i in range(len(rad)):
        listed[i, nl.index[nl.start[i]:nl.start[i + 1]]] = True
    listed |= listed.T  # half lists hold each pair once
    return int((touch & ~listed).sum())


def _counting_check(monkeypatch):
    calls = []
    real = neighbours.displacement_bound

    def counted(*a):
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(neighbours, "displacement_bound", counted)
    return calls


def _built(n, seed):
    st = random_foam(n, seed=seed)
    nl = NeighbourList(skin=0.4)
    nl.build(st.positions, st.radii)
    return st.positions, st.radii, nl


def test_noted_small_steps_skip_the_pass_and_the_sum_ends_it(monkeypatch):
    pos, rad, nl = _built(200, 3)
    calls = _counting_check(monkeypatch)
    rng = np.random.default_rng(1)
    step = 0.02  # in radii: r_max 1.2, half skin 0.2, so 8 steps fit (8 * 0.024 < 0.2)
    skipped = 0
    for k in range(12):
        d = rng.normal(size=pos.shape)
        d *= (step * rad / np.linalg.norm(d, axis=1))[:, None]  # every bubble moves step r_i
        new = pos + d
        nl.note_step(pos, new, step)
        pos = new
        before = len(calls)
        assert not nl.stale(pos)  # 12 * 0.02 r never reaches the skin's half here
        skipped += len(calls) == before
        assert _missing(nl, pos, rad) == 0
    # the bound reaches the half skin after 8 steps: from then on the pass runs
    assert skipped == 8
    assert len(calls) == 4


def test_a_broken_chain_or_an_unmeasured_move_checks_again(monkeypatch):
    pos, rad, nl = _built(100, 5)
    calls = _counting_check(monkeypatch)
    a = pos + 1e-3
    nl.note_step(pos, a, 1e-3)
    assert not nl.stale(a) and len(calls) == 0
    b = a + 1e-3
    nl.note_step(pos, b, 1e-3)  # a step from positions the chain has not reached
    assert not nl.stale(b) and len(calls) == 1
    nl.build(b, rad)
    c = b + 1e-3
    nl.note_step(b, c, math.inf)  # a move nobody measured (a centre put back on a surface)
    assert not nl.stale(c) and len(calls) == 2
    nl.build(c, rad)
    assert not nl.stale(c.copy()) and len(calls) == 3  # other positions than the chain's own
    nl.invalidate()
    assert nl.stale(c)


def test_an_under_the_bound_walk_that_closes_a_pair_rebuilds():
    # moves noted honestly: one bubble walks into another over several steps
    pos = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [10.0, 0.0, 0.0]])
    rad = np.ones(3)
    nl = NeighbourList(skin=0.4)
    nl.build(pos, rad)
    rebuilt = 0
    for k in range(10):
        new = pos.copy()
        new[1, 0] -= 0.1  # 0.1 of its radius a step
        nl.note_step(pos, new, 0.1)
        pos = new
        rebuilt += nl.update(pos, rad)
        assert _missing(nl, pos, rad) == 0
    assert rebuilt >= 2  # 1 radius walked with a skin of 0.4: at least two rebuilds


@pytest.mark.parametrize("foam,accuracy", [
    ({"k_v": 0.0, "k_a": 0.0}, {"level": "draft", "integrator": "euler", "dt": 0.01, "cfl": 0.0}),
    ({"k_v": 1.0, "k_a": 0.3}, "balanced"),
])
def test_a_run_moves_exactly_as_with_every_step_checked(foam, accuracy, monkeypatch):
    st = random_foam(2500, seed=11, box=16.0)
    sc = scene(foam, accuracy=accuracy)
    a = Simulator(sc, state=st)
    a.advance(0.3)
    monkeypatch.setattr(NeighbourList, "note_step",
                        lambda self, before, after, moved: setattr(self, "_walk", (None, math.inf)))
    b = Simulator(sc, state=st)
    b.advance(0.3)
    np.testing.assert_array_equal(a.state.positions, b.state.positions)
    assert a.stats["neighbour_rebuilds"] == b.stats["neighbour_rebuilds"]
