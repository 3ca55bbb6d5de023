"""The massless velocity system of §4.4 and its solvers.

The total force on each bubble is zero (Durian's massless bubbles), so with ``n_i = |NB_i|``,
``D_i = kof_i + k_air`` and ``b_i = F^ra_i + g_i + F_g`` (docs/model.md):

    (k_v [n_i > 0] + D_i) v_i - k_v mean_{j in NB_i} v_j = b_i

Rows multiplied by ``n_i`` give ``A v = rhs`` with ``A = k_v L + diag(max(n_i, 1) D_i)``, symmetric
positive definite; one ``A`` serves x, y and z. Solvers, from cheap to accurate:

- ``explicit``: ``k_v = 0``, no system at all: ``v_i = b_i / D_i``.
- ``jacobi``: a fixed number of Jacobi sweeps, warm-started from the last velocities.
- ``cg``: Jacobi-preconditioned conjugate gradients to a relative residual ``solver_tol``.

Each returns the relative residual ``|rhs - A v| / |rhs|`` (Frobenius over x, y, z).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import kernel


@kernel
def explicit_velocities(b, D, v):
    """``k_v = 0``: ``v_i = b_i / D_i``."""
    for i in nb.prange(len(D)):
        for a in range(3):
            v[i, a] = b[i, a] / D[i]


@kernel
def _jacobi_sweep(b, D, n_nb, c_start, c_index, k_v, v_in, v_out):
    for i in nb.prange(len(D)):
        n = n_nb[i]
        if n == 0:
            for a in range(3):
                v_out[i, a] = b[i, a] / D[i]
            continue
        sx, sy, sz = 0.0, 0.0, 0.0
        for k in range(c_start[i], c_start[i + 1]):
            j = c_index[k]
            sx += v_in[j, 0]
            sy += v_in[j, 1]
            sz += v_in[j, 2]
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
        n = n_nb[i]
        m = max(n, 1)
        diag = k_v * n + m * D[i]
        for a in range(3):
            s = 0.0
            for k in range(c_start[i], c_start[i + 1]):
                s += v[c_index[k], a]
            rhs = m * b[i, a]
            r = rhs - diag * v[i, a] + k_v * s
            rr += r * r
            bb += rhs * rhs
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


def _cg_impl(b, D, n_nb, c_start, c_index, k_v, x, tol, max_iter):
    """Jacobi-preconditioned CG on the three columns at once (each with its own alpha, beta)."""
    n = len(D)
    inv_diag = np.empty(n)
    rhs = np.empty((n, 3))
    r = np.empty((n, 3))
    z = np.empty((n, 3))
    p = np.empty((n, 3))
    Ap = np.empty((n, 3))
    bb = np.zeros(3)
    rz = np.zeros(3)
    rr = np.zeros(3)
    for i in nb.prange(n):
        m = max(n_nb[i], 1)
        diag = k_v * n_nb[i] + m * D[i]
        inv_diag[i] = 1.0 / diag
        for a in range(3):
            s = 0.0
            for k in range(c_start[i], c_start[i + 1]):
                s += x[c_index[k], a]
            rhs[i, a] = m * b[i, a]
            r[i, a] = rhs[i, a] - diag * x[i, a] + k_v * s
            z[i, a] = r[i, a] * inv_diag[i]
            p[i, a] = z[i, a]
    for a in range(3):
        bb[a] = np.sum(rhs[:, a] * rhs[:, a])
        rz[a] = np.sum(r[:, a] * z[:, a])
        rr[a] = np.sum(r[:, a] * r[:, a])
    it = 0
    tol2 = tol * tol
    al = np.zeros(3)
    while it < max_iter:
        if rr[0] <= tol2 * bb[0] and rr[1] <= tol2 * bb[1] and rr[2] <= tol2 * bb[2]:
            break
        d0, d1, d2 = 0.0, 0.0, 0.0
        for i in nb.prange(n):  # Ap = A p and p . Ap
            diag = k_v * n_nb[i] + max(n_nb[i], 1) * D[i]
            sx, sy, sz = 0.0, 0.0, 0.0
            for k in range(c_start[i], c_start[i + 1]):
                j = c_index[k]
                sx += p[j, 0]
                sy += p[j, 1]
                sz += p[j, 2]
            a0 = diag * p[i, 0] - k_v * sx
            a1 = diag * p[i, 1] - k_v * sy
            a2 = diag * p[i, 2] - k_v * sz
            Ap[i, 0] = a0
            Ap[i, 1] = a1
            Ap[i, 2] = a2
            d0 += p[i, 0] * a0
            d1 += p[i, 1] * a1
            d2 += p[i, 2] * a2
        pAp = (d0, d1, d2)
        for a in range(3):
            al[a] = rz[a] / pAp[a] if rr[a] > tol2 * bb[a] and pAp[a] > 0 else 0.0
        al0, al1, al2 = al[0], al[1], al[2]
        rz0, rz1, rz2, rr0, rr1, rr2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for i in nb.prange(n):  # x += alpha p, r -= alpha Ap, z = M^-1 r
            x[i, 0] += al0 * p[i, 0]
            x[i, 1] += al1 * p[i, 1]
            x[i, 2] += al2 * p[i, 2]
            r0 = r[i, 0] - al0 * Ap[i, 0]
            r1 = r[i, 1] - al1 * Ap[i, 1]
            r2 = r[i, 2] - al2 * Ap[i, 2]
            r[i, 0] = r0
            r[i, 1] = r1
            r[i, 2] = r2
            z0, z1, z2 = r0 * inv_diag[i], r1 * inv_diag[i], r2 * inv_diag[i]
            z[i, 0] = z0
            z[i, 1] = z1
            z[i, 2] = z2
            rz0 += r0 * z0
            rz1 += r1 * z1
            rz2 += r2 * z2
            rr0 += r0 * r0
            rr1 += r1 * r1
            rr2 += r2 * r2
        be0 = rz0 / rz[0] if rz[0] > 0 else 0.0
        be1 = rz1 / rz[1] if rz[1] > 0 else 0.0
        be2 = rz2 / rz[2] if rz[2] > 0 else 0.0
        rz[0], rz[1], rz[2] = rz0, rz1, rz2
        rr[0], rr[1], rr[2] = rr0, rr1, rr2
        for i in nb.prange(n):  # p = z + beta p
            p[i, 0] = z[i, 0] + be0 * p[i, 0]
            p[i, 1] = z[i, 1] + be1 * p[i, 1]
            p[i, 2] = z[i, 2] + be2 * p[i, 2]
        it += 1
    tot = bb[0] + bb[1] + bb[2]
    res = np.sqrt((rr[0] + rr[1] + rr[2]) / tot) if tot > 0 else np.sqrt(rr[0] + rr[1] + rr[2])
    return it, res


_cg = kernel(_cg_impl)


def cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter):
    """Preconditioned CG from the velocities in ``v`` (updated in place); (iterations, residual)."""
    it, res = _cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter)
    return int(it), float(res)
