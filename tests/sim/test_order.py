"""The simulator keeps large foams in spatial order for speed; callers never see it."""

import numpy as np
import pytest

from foamlab import FoamState, Simulator
from foamlab.sim import simulator as simmod

from .helpers import scene

FOAM = {"k_a": 0.3, "k_v": 1.0, "gravity": [0, 0, -0.3]}
OBJ = [{"kind": "box", "min": [-1, -1, -1], "max": [13, 13, 13]}]


def shuffled_foam(n=1500, seed=3):
    """A relaxed-looking foam handed over in random order, with ids not in order either."""
    rng = np.random.default_rng(seed)
    side = int(round(n ** (1 / 3))) + 1
    cells = np.stack(np.unravel_index(np.arange(side ** 3), (side,) * 3), 1)[:n]
    pos = (cells + 0.5 + rng.uniform(-0.2, 0.2, (n, 3))) * (12.0 / side)
    rad = rng.uniform(0.45, 0.6, n)
    perm = rng.permutation(n)
    return FoamState(pos[perm], rad[perm], ids=rng.permutation(n) * 7 + 2)


def locality(pos):
    """Mean distance between bubbles adjacent in the arrays (small in spatial order)."""
    return float(np.linalg.norm(np.diff(pos, axis=0), axis=1).mean())


@pytest.fixture
def reorder_from(monkeypatch):
    def set_min(n):
        monkeypatch.setattr(simmod, "REORDER_MIN", n)
    return set_min


def run(foam, steps=8, level="balanced", **extra):
    sim = Simulator(scene({**FOAM, **extra}, OBJ, accuracy=level), state=foam)
    for _ in range(steps):
        sim.advance(0.02)
    return sim


def test_reordering_changes_the_inside_not_what_callers_see(reorder_from):
    foam = shuffled_foam()
    reorder_from(10 ** 9)
    plain = run(foam)
    reorder_from(100)
    sorted_ = run(foam)
    assert sorted_.stats["reorders"] >= 1 and plain.stats["reorders"] == 0
    assert locality(sorted_._pos) < 0.3 * locality(foam.positions)  # inside: spatial order
    a, b = plain.state, sorted_.state
    np.testing.assert_array_equal(b.ids, foam.ids)  # outside: the caller's order
    np.testing.assert_array_equal(b.radii, foam.radii)
    # the same foam up to the order in which forces are summed
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.velocities, a.velocities, rtol=0, atol=1e-7)
    ea, eb = plain.evaluate(), sorted_.evaluate()
    for k in ("velocities", "b", "drag", "n_nb", "n_obj"):
        np.testing.assert_allclose(eb[k], ea[k], rtol=0, atol=1e-7, err_msg=k)
    assert sorted_.potential_energy() == pytest.approx(plain.potential_energy(), rel=1e-9)


def test_rupture_and_births_keep_the_callers_order(reorder_from):
    """Survivors keep their relative order; newborns follow, in the order of their ids."""
    foam = shuffled_foam()
    reorder_from(100)
    src = [{"rate": 400.0, "box": [[0, 0, 0], [12, 12, 2]], "radius_mean": 0.5}]
    sim = run(foam, steps=10, rupture_rate=2.0, sources=src)
    st = sim.state
    assert sim.stats["ruptured"] > 0 and sim.stats["born"] > 0 and sim.stats["reorders"] >= 1
    old = np.isin(st.ids, foam.ids)
    where = {int(i): k for k, i in enumerate(foam.ids)}
    survivors = np.array([where[int(i)] for i in st.ids[old]])
    assert np.all(np.diff(survivors) > 0)  # in the initial order
    assert old[:old.sum()].all()  # all survivors first
    assert np.all(np.diff(st.ids[~old]) > 0)  # newborns by id, as born
    assert len(st.ids) == len(foam.ids) - sim.stats["ruptured"] + sim.stats["born"]


def test_same_seed_same_foam_with_reordering(reorder_from):
    reorder_from(100)
    a = run(shuffled_foam(), rupture_rate=1.0).state
    b = run(shuffled_foam(), rupture_rate=1.0).state
    for f in ("positions", "radii", "velocities", "ids"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


@pytest.mark.parametrize("n, side", [(1, 5.0), (2_000, 30.0), (50, 1e4)])
def test_spatial_order_is_the_stable_sort_by_cell(n, side):
    """The counting sort (a dense grid) and the argsort (a sparse one, ``side`` 1e4: far more
    cells than bubbles) both give numpy's stable argsort of the cell keys; the order's scatter is
    the mean distance between neighbours in the arrays."""
    from foamlab.sim.neighbours import order_scatter, spatial_order

    rng = np.random.default_rng(n)
    pos, h = rng.uniform(0.0, side, (n, 3)), 2.9
    lo = pos.min(axis=0)
    dims = np.floor((pos.max(axis=0) - lo) / h).astype(np.int64) + 1
    c = np.minimum(np.floor((pos - lo) / h).astype(np.int64), dims - 1)
    want = np.argsort(c[:, 0] + dims[0] * (c[:, 1] + dims[1] * c[:, 2]), kind="stable")
    perm = spatial_order(pos, h)
    np.testing.assert_array_equal(perm, want)
    assert order_scatter(pos, perm) == pytest.approx(locality(pos[perm]) if n > 1 else 0.0, rel=1e-12)
    assert order_scatter(pos, np.zeros(0, np.int64)) == pytest.approx(locality(pos) if n > 1 else 0.0,
                                                                      rel=1e-12)
