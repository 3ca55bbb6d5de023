"""The explicit velocity pass that also works out the stable-step and move-rate figures
(velocity.explicit_velocities_bounded) against the velocities and forces.stiffest's pass it
replaces and against the formulas written out in numpy: ``v_i = b_i / D_i``, ``max_i lam_i /
D_i`` over the bubbles that are not lone ones at a surface (when those are subcycled),
``max_i |v_i| / r_i`` (``inf`` when a velocity is not finite)."""

import numpy as np
import pytest

from foamlab.sim import forces, velocity
from foamlab.sim._jit import PARALLEL_MIN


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
