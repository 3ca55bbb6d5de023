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


@nb.njit(cache=True, parallel=True)
def explicit_velocities(b, D, v):
    """``k_v = 0``: ``v_i = b_i / D_i``."""
    for i in nb.prange(len(D)):
        for a in range(3):
            v[i, a] = b[i, a] / D[i]


@nb.njit(cache=True, parallel=True)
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


@nb.njit(cache=True, parallel=True)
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


@nb.njit(cache=True, parallel=True)
def _cg_matvec(D, n_nb, c_start, c_index, k_v, p, Ap):
    """``Ap = A p`` and the three column dot products ``p . Ap``."""
    d0, d1, d2 = 0.0, 0.0, 0.0
    for i in nb.prange(len(D)):
        n = n_nb[i]
        diag = k_v * n + max(n, 1) * D[i]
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
    return d0, d1, d2


@nb.njit(cache=True, parallel=True)
def _cg_update(x, r, z, p, Ap, inv_diag, al0, al1, al2):
    """x += alpha p; r -= alpha Ap; z = M^-1 r; returns (r . z, r . r) per column."""
    rz0, rz1, rz2, rr0, rr1, rr2 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in nb.prange(len(inv_diag)):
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
    return rz0, rz1, rz2, rr0, rr1, rr2


@nb.njit(cache=True, parallel=True)
def _cg_direction(p, z, be0, be1, be2):
    for i in nb.prange(len(p)):
        p[i, 0] = z[i, 0] + be0 * p[i, 0]
        p[i, 1] = z[i, 1] + be1 * p[i, 1]
        p[i, 2] = z[i, 2] + be2 * p[i, 2]


@nb.njit(cache=True)
def _cg(b, D, n_nb, c_start, c_index, k_v, x, tol, max_iter):
    n = len(D)
    inv_diag = np.empty(n)
    rhs = np.empty((n, 3))
    for i in range(n):
        m = max(n_nb[i], 1)
        inv_diag[i] = 1.0 / (k_v * n_nb[i] + m * D[i])
        for a in range(3):
            rhs[i, a] = m * b[i, a]
    Ap = np.empty((n, 3))
    _cg_matvec(D, n_nb, c_start, c_index, k_v, x, Ap)
    r = rhs - Ap
    z = np.empty((n, 3))
    bb = np.zeros(3)
    for a in range(3):
        bb[a] = np.sum(rhs[:, a] ** 2)
    zero = np.zeros(n)
    rz0, rz1, rz2, rr0, rr1, rr2 = _cg_update(x, r, z, r, r, inv_diag, 0.0, 0.0, 0.0)
    rz = np.array([rz0, rz1, rz2])
    rr = np.array([rr0, rr1, rr2])
    p = z.copy()
    it = 0
    tol2 = tol * tol
    while it < max_iter:
        done = True
        for a in range(3):
            if rr[a] > tol2 * bb[a]:
                done = False
        if done:
            break
        d0, d1, d2 = _cg_matvec(D, n_nb, c_start, c_index, k_v, p, Ap)
        pAp = np.array([d0, d1, d2])
        al = np.zeros(3)
        for a in range(3):
            if rr[a] > tol2 * bb[a] and pAp[a] > 0:
                al[a] = rz[a] / pAp[a]
        rz0, rz1, rz2, rr0, rr1, rr2 = _cg_update(x, r, z, p, Ap, inv_diag, al[0], al[1], al[2])
        rzn = np.array([rz0, rz1, rz2])
        be = np.zeros(3)
        for a in range(3):
            if rz[a] > 0:
                be[a] = rzn[a] / rz[a]
        rz = rzn
        rr = np.array([rr0, rr1, rr2])
        _cg_direction(p, z, be[0], be[1], be[2])
        it += 1
    tot_b = bb.sum()
    res = np.sqrt(rr.sum() / tot_b) if tot_b > 0 else np.sqrt(rr.sum())
    return it, res


def cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter):
    """Preconditioned CG from the velocities in ``v`` (updated in place); (iterations, residual)."""
    it, res = _cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter)
    return int(it), float(res)
