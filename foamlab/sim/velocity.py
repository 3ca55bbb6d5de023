"""The massless velocity system of §4.4 and its solvers.

The total force on each bubble is zero (Durian's massless bubbles), so with ``n_i = |NB_i|``,
``D_i = kof_i + k_air`` and ``b_i = F^ra_i + g_i + F_g`` (docs/model.md):

    (k_v [n_i > 0] + D_i) v_i - k_v mean_{j in NB_i} v_j = b_i

Rows multiplied by ``n_i`` give ``A v = rhs`` with ``A = k_v L + diag(max(n_i, 1) D_i)``, symmetric
positive definite; one ``A`` serves x, y and z. Solvers, from cheap to accurate:

- ``explicit``: ``k_v = 0``, no system at all: ``v_i = b_i / D_i``.
- ``jacobi``: a fixed number of Jacobi sweeps, warm-started from the last velocities.
- ``cg``: Jacobi-preconditioned conjugate gradients to a relative residual ``solver_tol``.
- ``chebyshev``: Jacobi-preconditioned Chebyshev iteration to the same residual, on the exact
  spectral bounds of the Jacobi-scaled matrix (Gershgorin, below): one pass over the contacts an
  iteration and no dot products between passes, against CG's two; CG needs fewer iterations at
  loose tolerances, Chebyshev wins at tight ones (docs/performance.md).

The contact graph is given as ``c_start`` (N,), ``n_nb`` (N,) and ``c_index``: the contacts of i are
``c_index[c_start[i] : c_start[i] + n_nb[i]]``.

Each returns the relative residual ``|rhs - A v| / |rhs|`` (Frobenius over x, y, z).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import kernel
from .forces import stiffness_and_rate


@nb.njit(cache=True, inline="always")
def _neighbour_sum(u, n_nb, c_start, c_index, i):
    """``sum_{j in NB_i} u_j``, three components."""
    sx, sy, sz = 0.0, 0.0, 0.0
    for k in range(c_start[i], c_start[i] + n_nb[i]):
        j = c_index[k]
        sx += u[j, 0]
        sy += u[j, 1]
        sz += u[j, 2]
    return sx, sy, sz


@nb.njit(cache=True, inline="always")
def _row_residual(b, D, n_nb, c_start, c_index, k_v, x, i):
    """Row i of the row-scaled system at ``x``: ``(diag_i, rhs_i, (rhs - A x)_i)``, the last two
    as three components each."""
    m = max(n_nb[i], 1)
    diag = k_v * n_nb[i] + m * D[i]
    sx, sy, sz = _neighbour_sum(x, n_nb, c_start, c_index, i)
    h0, h1, h2 = m * b[i, 0], m * b[i, 1], m * b[i, 2]
    e0 = h0 - diag * x[i, 0] + k_v * sx
    e1 = h1 - diag * x[i, 1] + k_v * sy
    e2 = h2 - diag * x[i, 2] + k_v * sz
    return diag, h0, h1, h2, e0, e1, e2


@kernel
def explicit_velocities_bounded(b, D, v, lam, n_nb, n_obj, skip_lone, rad):
    """``k_v = 0``: ``v_i = b_i / D_i`` (as ``b_i (1 / D_i)``: one division a bubble instead of
    three, 0.42 x the pass's time at N = 10,000; a division is the slow part of this pass) and, in
    the same pass, :func:`foamlab.sim.forces.stiffest`'s two figures for ``k_v = 0`` (the stiffest
    ``lam_i / D_i`` and ``max_i |v_i| / r_i``, ``inf`` when a velocity is not finite): one parallel
    region and one pass over ``v`` a step fewer than a separate ``stiffest`` (docs/performance.md),
    the same numbers."""
    m = 0.0
    q = 0.0
    bad = 0
    for i in nb.prange(len(D)):
        w = 1.0 / D[i]
        v[i, 0] = b[i, 0] * w
        v[i, 1] = b[i, 1] * w
        v[i, 2] = b[i, 2] * w
        s, r2 = stiffness_and_rate(lam, D, n_nb, 0.0, n_obj, skip_lone, v, rad, i)
        if not np.isfinite(r2):
            bad += 1
        else:
            q = max(q, r2)
        m = max(m, s)
    return m, (np.sqrt(q) if bad == 0 else np.inf)


@kernel
def _jacobi_sweep(b, D, n_nb, c_start, c_index, k_v, v_in, v_out):
    for i in nb.prange(len(D)):
        n = n_nb[i]
        if n == 0:
            for a in range(3):
                v_out[i, a] = b[i, a] / D[i]
            continue
        sx, sy, sz = _neighbour_sum(v_in, n_nb, c_start, c_index, i)
        w = k_v / n
        inv = 1.0 / (k_v + D[i])
        v_out[i, 0] = (b[i, 0] + w * sx) * inv
        v_out[i, 1] = (b[i, 1] + w * sy) * inv
        v_out[i, 2] = (b[i, 2] + w * sz) * inv


@kernel
def residual(b, D, n_nb, c_start, c_index, k_v, v):
    """``|rhs - A v|_F / |rhs|_F`` of the row-scaled system."""
    rr = 0.0
    bb = 0.0
    for i in nb.prange(len(D)):
        diag, h0, h1, h2, e0, e1, e2 = _row_residual(b, D, n_nb, c_start, c_index, k_v, v, i)
        rr += e0 * e0 + e1 * e1 + e2 * e2
        bb += h0 * h0 + h1 * h1 + h2 * h2
    return np.sqrt(rr / bb) if bb > 0 else np.sqrt(rr)


def jacobi(b, D, n_nb, c_start, c_index, k_v, v, sweeps):
    """``sweeps`` Jacobi iterations from the velocities in ``v`` (updated in place)."""
    tmp = np.empty_like(v)
    src, dst = v, tmp
    for _ in range(sweeps):
        _jacobi_sweep(b, D, n_nb, c_start, c_index, k_v, src, dst)
        src, dst = dst, src
    if src is not v:
        v[:] = src
    return sweeps, residual(b, D, n_nb, c_start, c_index, k_v, v)


def _cg_impl(b, D, n_nb, c_start, c_index, k_v, x0, x, tol, max_iter):
    """Jacobi-preconditioned CG on the three columns at once (each with its own alpha, beta).

    Two parallel loops an iteration. The product is taken of the preconditioned residual ``z``
    alone, and the new direction's product follows from the recurrence of the directions:
    ``p = z + beta p`` gives ``A p = A z + beta A p`` (both formed row by row in the product's
    pass), so the pass gathers three numbers a contact (``z`` of each neighbour) instead of the
    six that forming ``A (z + beta p)`` directly needs: 0.72 x the time an iteration at N =
    10,000 (docs/performance.md). Then ``x``, ``r`` and ``z = M^-1 r`` are updated together with
    the dot products. The solve starts from ``x0`` and works in ``x``, which the first pass fills
    (the same array for a solve in place)."""
    n = len(D)
    inv_diag = np.empty(n)
    diag_a = np.empty(n)
    r = np.empty((n, 3))
    z = np.empty((n, 3))
    p = np.empty((n, 3))  # first written by the first product pass, as is Ap
    Ap = np.empty((n, 3))
    bb = np.zeros(3)
    rz = np.zeros(3)
    rr = np.zeros(3)
    b0, b1, b2, z0s, z1s, z2s, r0s, r1s, r2s = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in nb.prange(n):
        diag, h0, h1, h2, e0, e1, e2 = _row_residual(b, D, n_nb, c_start, c_index, k_v, x0, i)
        x[i, 0], x[i, 1], x[i, 2] = x0[i, 0], x0[i, 1], x0[i, 2]
        w = 1.0 / diag
        inv_diag[i] = w
        diag_a[i] = diag
        r[i, 0], r[i, 1], r[i, 2] = e0, e1, e2
        z[i, 0], z[i, 1], z[i, 2] = e0 * w, e1 * w, e2 * w
        b0 += h0 * h0
        b1 += h1 * h1
        b2 += h2 * h2
        z0s += e0 * e0 * w
        z1s += e1 * e1 * w
        z2s += e2 * e2 * w
        r0s += e0 * e0
        r1s += e1 * e1
        r2s += e2 * e2
    bb[0], bb[1], bb[2] = b0, b1, b2
    rz[0], rz[1], rz[2] = z0s, z1s, z2s
    rr[0], rr[1], rr[2] = r0s, r1s, r2s
    be0, be1, be2 = 0.0, 0.0, 0.0
    it = 0
    tol2 = tol * tol
    while it < max_iter:
        if rr[0] <= tol2 * bb[0] and rr[1] <= tol2 * bb[1] and rr[2] <= tol2 * bb[2]:
            break
        d0, d1, d2 = 0.0, 0.0, 0.0
        first = it == 0  # p = z and A p = A z: the old p and A p are not read
        for i in nb.prange(n):  # p = z + beta p and A p = A z + beta A p
            diag = diag_a[i]
            sx, sy, sz = _neighbour_sum(z, n_nb, c_start, c_index, i)
            q0, q1, q2 = z[i, 0], z[i, 1], z[i, 2]
            a0 = diag * z[i, 0] - k_v * sx
            a1 = diag * z[i, 1] - k_v * sy
            a2 = diag * z[i, 2] - k_v * sz
            if not first:
                q0 += be0 * p[i, 0]
                q1 += be1 * p[i, 1]
                q2 += be2 * p[i, 2]
                a0 += be0 * Ap[i, 0]
                a1 += be1 * Ap[i, 1]
                a2 += be2 * Ap[i, 2]
            p[i, 0], p[i, 1], p[i, 2] = q0, q1, q2
            Ap[i, 0], Ap[i, 1], Ap[i, 2] = a0, a1, a2
            d0 += q0 * a0
            d1 += q1 * a1
            d2 += q2 * a2
        al0 = rz[0] / d0 if rr[0] > tol2 * bb[0] and d0 > 0 else 0.0
        al1 = rz[1] / d1 if rr[1] > tol2 * bb[1] and d1 > 0 else 0.0
        al2 = rz[2] / d2 if rr[2] > tol2 * bb[2] and d2 > 0 else 0.0
        rz0, rz1, rz2, rr0, rr1, rr2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for i in nb.prange(n):  # x += alpha p, r -= alpha Ap, z = M^-1 r
            x[i, 0] += al0 * p[i, 0]
            x[i, 1] += al1 * p[i, 1]
            x[i, 2] += al2 * p[i, 2]
            e0 = r[i, 0] - al0 * Ap[i, 0]
            e1 = r[i, 1] - al1 * Ap[i, 1]
            e2 = r[i, 2] - al2 * Ap[i, 2]
            r[i, 0], r[i, 1], r[i, 2] = e0, e1, e2
            w = inv_diag[i]
            z[i, 0], z[i, 1], z[i, 2] = e0 * w, e1 * w, e2 * w
            rz0 += e0 * e0 * w
            rz1 += e1 * e1 * w
            rz2 += e2 * e2 * w
            rr0 += e0 * e0
            rr1 += e1 * e1
            rr2 += e2 * e2
        # a converged column keeps beta 0 (its direction then stays bounded)
        be0 = rz0 / rz[0] if al0 != 0.0 and rz[0] > 0 else 0.0
        be1 = rz1 / rz[1] if al1 != 0.0 and rz[1] > 0 else 0.0
        be2 = rz2 / rz[2] if al2 != 0.0 and rz[2] > 0 else 0.0
        rz[0], rz[1], rz[2] = rz0, rz1, rz2
        rr[0], rr[1], rr[2] = rr0, rr1, rr2
        it += 1
    tot = bb[0] + bb[1] + bb[2]
    res = np.sqrt((rr[0] + rr[1] + rr[2]) / tot) if tot > 0 else np.sqrt(rr[0] + rr[1] + rr[2])
    return it, res


_cg = kernel(_cg_impl, allocates=True)


def cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter, start=None):
    """Preconditioned CG from the velocities in ``v`` (updated in place), or from ``start`` into
    ``v`` when it is given (no copy of the start needed); (iterations, residual)."""
    it, res = _cg(b, D, n_nb, c_start, c_index, k_v, v if start is None else start, v, tol, max_iter)
    return int(it), float(res)


def _chebyshev_impl(b, D, n_nb, c_start, c_index, k_v, x, tol, max_iter):
    """Jacobi-preconditioned Chebyshev iteration (Saad, Iterative Methods for Sparse Linear
    Systems, 2nd ed., Algorithm 12.1) on the three columns at once.

    Row i of ``M^-1 A`` has 1 on the diagonal and off-diagonal magnitudes summing to
    ``q_i = k_v / (k_v + D_i)`` (rows with contacts; 0 without), so by Gershgorin its eigenvalues,
    which are those of the symmetric ``M^-1/2 A M^-1/2``, lie in ``[1 - q, 1 + q]`` with
    ``q = max_i q_i < 1``. With ``theta = 1``, ``delta = q``, ``sigma = 1 / q``:
    ``x += d``, ``r -= A d``, ``rho' = 1 / (2 sigma - rho)``, ``d = rho' rho d + 2 rho' / delta
    M^-1 r`` -- one pass, ``d`` double-buffered (the neighbours' old ``d`` is read while the new
    one is written). Stops when every column's ``|r| <= tol |rhs|``, as :func:`cg`."""
    n = len(D)
    r = np.empty((n, 3))
    d = np.empty((n, 3))
    d_new = np.empty((n, 3))
    diag = np.empty(n)
    q = 0.0
    for i in nb.prange(n):
        if n_nb[i] > 0:
            q = max(q, k_v / (k_v + D[i]))
    b0, b1, b2, r0, r1, r2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in nb.prange(n):  # r = rhs - A x, d = M^-1 r (theta = 1)
        dg, h0, h1, h2, e0, e1, e2 = _row_residual(b, D, n_nb, c_start, c_index, k_v, x, i)
        diag[i] = dg
        r[i, 0], r[i, 1], r[i, 2] = e0, e1, e2
        d[i, 0], d[i, 1], d[i, 2] = e0 / dg, e1 / dg, e2 / dg
        b0 += h0 * h0
        b1 += h1 * h1
        b2 += h2 * h2
        r0 += e0 * e0
        r1 += e1 * e1
        r2 += e2 * e2
    tol2 = tol * tol
    t0, t1, t2 = tol2 * b0, tol2 * b1, tol2 * b2
    it = 0
    if q <= 1e-12:  # no contacts: A is diagonal and one Jacobi step is exact
        for i in nb.prange(n):
            for a in range(3):
                x[i, a] += d[i, a]
        r0, r1, r2 = 0.0, 0.0, 0.0
    sigma = 1.0 / max(q, 1e-12)
    rho = q
    while not (r0 <= t0 and r1 <= t1 and r2 <= t2) and it < max_iter:
        rho_new = 1.0 / (2.0 * sigma - rho)
        c_old = rho_new * rho
        c_res = 2.0 * rho_new / q
        r0, r1, r2 = 0.0, 0.0, 0.0
        for i in nb.prange(n):
            sx, sy, sz = _neighbour_sum(d, n_nb, c_start, c_index, i)
            dg = diag[i]
            a0, a1, a2 = d[i, 0], d[i, 1], d[i, 2]
            e0 = r[i, 0] - (dg * a0 - k_v * sx)
            e1 = r[i, 1] - (dg * a1 - k_v * sy)
            e2 = r[i, 2] - (dg * a2 - k_v * sz)
            r[i, 0], r[i, 1], r[i, 2] = e0, e1, e2
            x[i, 0] += a0
            x[i, 1] += a1
            x[i, 2] += a2
            w = c_res / dg
            d_new[i, 0] = c_old * a0 + w * e0
            d_new[i, 1] = c_old * a1 + w * e1
            d_new[i, 2] = c_old * a2 + w * e2
            r0 += e0 * e0
            r1 += e1 * e1
            r2 += e2 * e2
        d, d_new = d_new, d
        rho = rho_new
        it += 1
    tot = b0 + b1 + b2
    res = np.sqrt((r0 + r1 + r2) / tot) if tot > 0 else np.sqrt(r0 + r1 + r2)
    return it, res


_chebyshev = kernel(_chebyshev_impl, allocates=True)


def chebyshev(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter):
    """Chebyshev iteration from the velocities in ``v`` (updated in place); (iterations,
    residual)."""
    it, res = _chebyshev(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter)
    return int(it), float(res)

