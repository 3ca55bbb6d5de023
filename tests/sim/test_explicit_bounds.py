"""The explicit velocity pass that also works out the stable-step and move-rate figures
(velocity.explicit_velocities_bounded) against the velocities and forces.stiffest's pass it
replaces and against the formulas written out in numpy: ``v_i = b_i / D_i``, ``max_i lam_i /
D_i`` over the bubbles that are not lone ones at a surface (when those are subcycled),
``max_i |v_i| / r_i`` (``inf`` when a velocity is not finite); and the half-list pass that does
the same where nothing follows it (forces.repulsion_owned with ``v``) against the two passes."""

import numpy as np
import pytest

from foamlab.geometry.periodic import NOT_PERIODIC, PeriodicBox
from foamlab.sim import forces, velocity
from foamlab.sim._jit import PARALLEL_MIN, runs
from foamlab.sim.neighbours import NeighbourList


def _case(n, seed, bad=False):
    rng = np.random.default_rng(seed)
    b = rng.normal(size=(n, 3))
    D = 0.1 + rng.random(n)
    lam = rng.random(n) * 5.0
    n_nb = rng.integers(0, 4, n).astype(np.int32)
    n_obj = rng.integers(0, 2, n).astype(np.int32)
    rad = 0.8 + 0.4 * rng.random(n)
    if bad:
        b[n // 2, 1] = np.inf
    return b, D, lam, n_nb, n_obj, rad


def _numpy(b, D, lam, n_nb, n_obj, skip, rad):
    v = b * (1.0 / D)[:, None]
    keep = ~((n_nb == 0) & (n_obj > 0)) if skip else np.ones(len(D), bool)
    stiff = float((lam[keep] / D[keep]).max()) if keep.any() else 0.0
    q = (v * v).sum(axis=1) / rad**2
    rate = float(np.sqrt(q.max())) if np.isfinite(q).all() else np.inf
    return v, max(stiff, 0.0), rate


@pytest.mark.parametrize("n", [300, PARALLEL_MIN + 500])
@pytest.mark.parametrize("skip", [False, True])
@pytest.mark.parametrize("bad", [False, True])
def test_one_pass_equals_the_two_and_the_formulas(n, skip, bad):
    b, D, lam, n_nb, n_obj, rad = _case(n, 7 + n, bad)
    v1 = np.empty((n, 3))
    m1, r1 = velocity.explicit_velocities_bounded(b, D, v1, lam, n_nb, n_obj, skip, rad)
    v2 = b * (1.0 / D)[:, None]  # the rule the simulator's explicit pass used to apply alone
    m2, r2 = forces.stiffest(lam, D, n_nb, 0.0, n_obj, skip, v2, rad)
    np.testing.assert_array_equal(v1, v2)
    assert (m1, r1) == (m2, r2)
    v3, m3, r3 = _numpy(b, D, lam, n_nb, n_obj, skip, rad)
    np.testing.assert_allclose(v1, v3, rtol=1e-15)
    assert m1 == pytest.approx(m3, rel=1e-15)
    assert (r1 == np.inf) == bad
    if not bad:
        assert r1 == pytest.approx(r3, rel=1e-15)


def test_skipping_lone_bubbles_drops_only_theirs():
    # the stiffest bubble is a lone one at a surface: left out when it is subcycled
    b, D, lam, n_nb, n_obj, rad = _case(50, 3)
    lam[10], n_nb[10], n_obj[10] = 1e3, 0, 1
    v = np.empty((50, 3))
    m_all, _ = velocity.explicit_velocities_bounded(b, D, v, lam, n_nb, n_obj, False, rad)
    m_skip, _ = velocity.explicit_velocities_bounded(b, D, v, lam, n_nb, n_obj, True, rad)
    assert m_all == 1e3 / D[10]
    assert m_skip < m_all


@pytest.mark.parametrize("n", [300, PARALLEL_MIN + 500])
@pytest.mark.parametrize("tally", [False, True])
@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("bad", [False, True])
def test_the_half_list_pass_works_out_the_explicit_velocities_as_the_velocity_pass(n, tally, periodic,
                                                                                  bad):
    # where nothing follows the half-list pass (no surfaces, no shear, k_v = 0), the pass turns
    # its rows into v = F / k_air and the two figures itself: the same numbers, bit for bit
    rng = np.random.default_rng(n + 2 * tally + periodic)
    side = (n / 0.4) ** (1 / 3)
    pos = rng.uniform(0, side, (n, 3))
    rad = 0.5 + 0.3 * rng.random(n)
    if bad:
        pos[n // 3] = np.nan  # a non-finite centre: its velocity is not finite, the rate inf
    ids = np.arange(n, dtype=np.int64)
    pbox = PeriodicBox((0.0,) * 3, (side,) * 3, (True, True, False)) if periodic else None
    box = pbox.box_array(0.0) if periodic else NOT_PERIODIC
    nl = NeighbourList(0.3, half=True, box=pbox)
    nl.build(np.nan_to_num(pos), rad)
    k_air, g = 0.1, np.array([0.0, 0.0, -0.1])
    cross = nl.cross(runs(n))
    F1, lam1, nb1 = np.empty((n, 3)), np.empty(n), np.empty(n, np.int32)
    assert forces.repulsion_owned(pos, rad, ids, nl.start, nl.index, *cross, 1.0, g, F1, lam1, nb1,
                                  box, tally) is None
    v1 = np.empty((n, 3))
    zero = np.zeros(n, np.int32)
    m1, r1 = velocity.explicit_velocities_bounded(F1, np.full(n, k_air), v1, lam1, nb1, zero, False,
                                                  rad)
    F2, lam2, nb2, v2 = np.empty((n, 3)), np.empty(n), np.empty(n, np.int32), np.empty((n, 3))
    m2, r2 = forces.repulsion_owned(pos, rad, ids, nl.start, nl.index, *cross, 1.0, g, F2, lam2, nb2,
                                    box, tally, k_air, v2)
    np.testing.assert_array_equal(F1, F2)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(lam1, lam2)
    np.testing.assert_array_equal(nb1, nb2)
    assert (m1, r1) == (m2, r2)
    assert (r2 == np.inf) == bad
    assert (m2 > 0) == tally  # without the tally lam is 0 and so the stiffness
