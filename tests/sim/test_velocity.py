"""The §4.4 solvers on hand-made contact graphs: what their theory promises."""

import math

import numpy as np
import pytest

from foamlab.sim import velocity


def random_system(n, seed, k_v=1.0, mean_contacts=5):
    """A symmetric random contact graph (CSR: start, count, index), drags D_i in [0.1, 0.6] and a
    right-hand side."""
    rng = np.random.default_rng(seed)
    pairs = set()
    while len(pairs) < n * mean_contacts // 2:
        i, j = rng.integers(0, n, 2)
        if i != j:
            pairs.add((min(i, j), max(i, j)))
    rows = [[] for _ in range(n)]
    for i, j in sorted(pairs):
        rows[i].append(j)
        rows[j].append(i)
    n_nb = np.array([len(r) for r in rows], np.int32)
    start = np.zeros(n + 1, np.int64)
    start[1:] = np.cumsum(n_nb)
    index = np.array([j for r in rows for j in r], np.int32)
    D = rng.uniform(0.1, 0.6, n)
    b = rng.normal(size=(n, 3))
    return b, D, n_nb, start, index, k_v


def residuals(b, D, n_nb, start, index, k_v, v):
    """Per column |rhs - A v| / |rhs| of the row-scaled system, in plain numpy."""
    m = np.maximum(n_nb, 1)[:, None]
    rhs = m * b
    Av = (k_v * n_nb + m[:, 0] * D)[:, None] * v
    for i in range(len(D)):
        Av[i] -= k_v * v[index[start[i]:start[i] + n_nb[i]]].sum(axis=0)
    return np.linalg.norm(rhs - Av, axis=0) / np.linalg.norm(rhs, axis=0)


@pytest.mark.parametrize("n,seed", [(400, 1), (3000, 2)])
@pytest.mark.parametrize("tol", [1e-3, 1e-8])
def test_chebyshev_converges_within_its_bound(n, seed, tol):
    """From x = 0, Chebyshev on eigenvalues in [1 - q, 1 + q] (Gershgorin) reduces every
    column's residual in the M^-1 norm by 1 / T_k(1 / q) after k iterations, so in the 2-norm by
    that times sqrt(max diag / min diag): it must stop by the k where that reaches ``tol``."""
    b, D, n_nb, start, index, k_v = random_system(n, seed)
    v = np.zeros((n, 3))
    it, res = velocity.chebyshev(b, D, n_nb, start, index, k_v, v, tol, 100_000)
    assert np.all(residuals(b, D, n_nb, start, index, k_v, v) <= tol * (1 + 1e-6))
    q = np.max(k_v / (k_v + D[n_nb > 0]))
    diag = k_v * n_nb + np.maximum(n_nb, 1) * D
    bound = math.ceil(math.acosh(math.sqrt(diag.max() / diag.min()) / tol) / math.acosh(1 / q))
    assert 0 < it <= bound


@pytest.mark.parametrize("solver", ["cg", "chebyshev"])
def test_solvers_reach_the_tolerance_they_report(solver):
    b, D, n_nb, start, index, k_v = random_system(1000, 3)
    v = np.zeros((1000, 3))
    it, res = getattr(velocity, solver)(b, D, n_nb, start, index, k_v, v, 1e-6, 100_000)
    r = residuals(b, D, n_nb, start, index, k_v, v)
    assert np.all(r <= 1e-6 * (1 + 1e-6))
    assert res == pytest.approx(np.sqrt((r ** 2 * np.linalg.norm(
        np.maximum(n_nb, 1)[:, None] * b, axis=0) ** 2).sum() / (
        np.linalg.norm(np.maximum(n_nb, 1)[:, None] * b) ** 2)), rel=1e-6)
