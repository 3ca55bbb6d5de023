"""The Verlet list against brute force, and its cost with very unequal radii."""

import numpy as np
import pytest

from foamlab.sim.neighbours import NeighbourList


def brute(pos, rad, skin):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    cut = rad[:, None] + rad[None] + skin
    m = (d < cut) & ~np.eye(len(rad), dtype=bool)
    return {(i, j) for i, j in zip(*np.nonzero(m))}


def exact(nl, pos, rad, skin, margin=None):
    """The list holds every pair within r_i + r_j + skin, and none beyond a float32 margin."""
    got = listed(nl)
    loose = brute(pos, rad, skin + (margin or 1e-4 * (skin + 2 * rad.max())))
    return brute(pos, rad, skin) <= got <= loose


def listed(nl):
    pairs = [(i, int(j)) for i in range(len(nl.start) - 1)
             for j in nl.index[nl.start[i]:nl.start[i + 1]]]
    got = set(pairs)
    assert len(got) == len(pairs), "a pair is listed twice from the same side"
    if nl.half:  # each pair once, from either side: mirror it to compare with the full list
        assert not any((j, i) in got for i, j in got), "a half list holds a pair from both sides"
        got |= {(j, i) for i, j in got}
    return got


@pytest.mark.parametrize("ratio", [1, 5, 20, 100])
def test_list_equals_brute_force(ratio):
    rng = np.random.default_rng(ratio)
    n = 600
    rad = np.where(rng.random(n) < 0.03, 0.3 * ratio, 0.3)
    pos = rng.uniform(0, 12, (n, 3))
    nl = NeighbourList(skin=0.15)
    nl.build(pos, rad)
    assert exact(nl, pos, rad, 0.15)


@pytest.mark.parametrize("method", ["uniform", "cells"])
@pytest.mark.parametrize("half", [False, True])
def test_both_structures_and_half_lists_equal_brute_force(method, half):
    """A polydisperse foam packed like the benchmark's, some bubbles on the grid's edges."""
    rng = np.random.default_rng(7)
    n = 900
    rad = np.clip(rng.normal(1.0, 0.12, n), 0.64, 1.36)
    pos = rng.uniform(-5, 14, (n, 3))
    pos[:20, 0] = pos[:20, 0].min()  # a flat face at the low corner of the grid
    nl = NeighbourList(skin=0.3, half=half, method=method)
    nl.build(pos, rad)
    assert nl.built_with == method
    assert exact(nl, pos, rad, 0.3)


@pytest.mark.parametrize("method", ["uniform", "cells"])
@pytest.mark.parametrize("half", [False, True])
def test_far_from_the_origin_and_on_cell_boundaries(method, half):
    """Centres 10^4 away from the origin (float32 keeps about 1e-3 there), and a lattice whose
    spacing is the uniform grid's cell, so that many centres lie on cell faces."""
    rad = np.full(512, 0.5)
    skin = 0.2
    h = (2 * 0.5 + skin) * (1 + 1e-5)  # the uniform grid's cell side for these radii
    lattice = np.stack(np.meshgrid(*[np.arange(8)] * 3, indexing="ij"), -1).reshape(-1, 3)
    for pos in (lattice * h * 0.5 + 1e4, lattice * h - 3.0):
        nl = NeighbourList(skin=skin, half=half, method=method)
        nl.build(pos, rad)
        assert nl.built_with == method
        assert exact(nl, pos, rad, skin)


@pytest.mark.parametrize("half", [False, True])
def test_a_few_strays_far_away_keep_the_uniform_grid(half):
    """A compact foam and a handful of bubbles far out on every side (and two close together far
    out): the grid covers the foam, the strays share its border cells, the list stays exact."""
    rng = np.random.default_rng(9)
    pos = rng.uniform(0, 10, (1000, 3))
    pos[:3] = [[400.0, 5, 5], [-300.0, 5, 5], [5, 5, 900.0]]
    pos[3:5] = [[5, -700.0, 5], [5.3, -700.2, 5.1]]  # a touching pair far out
    rad = np.full(1000, 0.5)
    nl = NeighbourList(skin=0.2, half=half)
    nl.build(pos, rad)
    assert nl.built_with == "uniform"
    # float32 centres 1,600 apart are good to about 1e-4: the margin grows with the foam's size
    assert exact(nl, pos, rad, 0.2, margin=1e-6 * 1600)
    assert (3, 4) in listed(nl) or (4, 3) in listed(nl)


def test_auto_picks_the_uniform_grid_only_for_narrow_radii():
    rng = np.random.default_rng(8)
    pos = rng.uniform(0, 10, (300, 3))
    nl = NeighbourList(skin=0.2)
    nl.build(pos, np.full(300, 0.5))
    assert nl.built_with == "uniform"
    rad = np.full(300, 0.5)
    rad[0] = 2.0  # one bubble four times the others: a cell that big would hold far too many
    nl.build(pos, rad)
    assert nl.built_with == "cells"
    assert exact(nl, pos, rad, 0.2)


def test_rebuild_only_when_moved_half_the_skin():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 5, (100, 3))
    rad = np.full(100, 0.4)
    nl = NeighbourList(skin=0.2)
    assert nl.update(pos, rad)
    moved = pos.copy()
    moved[7] += [0.09, 0, 0]
    assert not nl.update(moved, rad)
    moved[7] += [0.02, 0, 0]
    assert nl.update(moved, rad)
    assert nl.builds == 2


def test_unequal_radii_cost_scales_with_volume_not_quadratically():
    """1:20 radii: cells entered per bubble stay bounded as the foam grows."""
    per = []
    for n in (2000, 8000):
        rng = np.random.default_rng(1)
        side = (n / 2000) ** (1 / 3) * 20
        rad = np.where(rng.random(n) < 0.002, 4.0, 0.2)
        pos = rng.uniform(0, side, (n, 3))
        nl = NeighbourList(skin=0.1)
        nl.build(pos, rad)
        per.append(nl.cells_entered / n)
        assert exact(nl, pos, rad, 0.1) if n == 2000 else True
    assert per[1] < 1.5 * per[0]


def listed_foam(seed, n, radius=0.4, skin=0.2, box=5.0):
    """A random foam, its list built: (positions, radii, list, the pairs listed)."""
    pos = np.random.default_rng(seed).uniform(0, box, (n, 3))
    rad = np.full(n, radius)
    nl = NeighbourList(skin=skin)
    nl.update(pos, rad)
    return pos, rad, nl, listed(nl)


def test_a_foam_moving_as_a_whole_keeps_its_list():
    pos, rad, nl, before = listed_foam(2, 200)
    shifted = pos + [3.0, -1.0, 0.5]
    shifted[3] += [0.05, 0, 0]
    assert not nl.update(shifted, rad)  # relative motion below half the skin: still valid
    assert brute(shifted, rad, 0.0) <= before  # and every contact is in the list


def test_crowded_bubbles_grow_the_room_per_bubble():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 2, (400, 3))  # about 100 neighbours each, more than the initial room
    rad = np.full(400, 0.5)
    nl = NeighbourList(skin=0.1)
    nl.build(pos, rad)
    assert exact(nl, pos, rad, 0.1)


@pytest.mark.parametrize("apart", [0.15, 0.21])
def test_a_steadily_drifting_foam_keeps_its_list_until_one_bubble_moves_apart(apart):
    """The one-pass check around the extrapolated mean motion, then the exact one: a drifting
    foam keeps its list, a kept list holds every contact, and a bubble that moved more than a
    skin from the rest (more than half a skin from any common motion) forces a rebuild."""
    pos, rad, nl, before = listed_foam(4, 300)
    drift = np.array([0.02, 0.01, -0.015])
    for k in range(1, 30):  # the whole foam drifts 3 skins, far beyond half a skin
        assert not nl.update(pos + k * drift, rad)
    moved = pos + 30 * drift
    moved[5] += [0.0, apart, 0.0]
    rebuilt = nl.update(moved, rad)
    if apart > 0.2:
        assert rebuilt
    elif not rebuilt:
        assert brute(moved, rad, 0.0) <= before  # kept: still every contact


@pytest.mark.parametrize("half", [False, True])
def test_the_parallel_build_lists_what_the_serial_one_does_in_the_same_order(half, monkeypatch):
    """Above PARALLEL_MIN bubbles the kernels run in parallel and the half list is mirrored in
    runs of rows; the full list must hold every pair (brute force) and come out entry for entry
    as the serial build writes it (the order the simulator's results depend on)."""
    from foamlab.sim import _jit

    rng = np.random.default_rng(11)
    n = 3000
    side = (n * 4.19 / 0.6) ** (1 / 3)
    rad = np.clip(rng.normal(1.0, 0.12, n), 0.64, 1.36)
    pos = rng.uniform(0, side, (n, 3))
    assert n >= _jit.PARALLEL_MIN
    par = NeighbourList(skin=0.5, half=half, method="uniform")
    par.build(pos, rad)
    assert exact(par, pos, rad, 0.5)
    monkeypatch.setattr(_jit, "PARALLEL_MIN", 10 ** 9)  # every kernel serial, one run of rows
    ser = NeighbourList(skin=0.5, half=half, method="uniform")
    ser.build(pos, rad)
    assert np.array_equal(par.start, ser.start)
    assert np.array_equal(par.index, ser.index)
