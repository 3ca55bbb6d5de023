"""The massless velocity system of §4.4 and its solvers.

The total force on each bubble is zero (Durian's massless bubbles), so with ``n_i = |NB_i|``,
``D_i = kof_i + k_air`` and ``b_i = F^ra_i + g_i + F_g`` (docs/model.md):

    (k_v [n_i > 0] + D_i) v_i - k_v mean_{j in NB_i} v_j = b_i

Rows multiplied by ``n_i`` give ``A v = rhs`` with ``A = k_v L + diag(max(n_i, 1) D_i)``, symmetric
positive definite; one ``A`` serves x, y and z. Solvers, from cheap to accurate:

- ``explicit``: ``k_v = 0``, no system at all: ``v_i = b_i / D_i``.
- ``jacobi``: a fixed number of Jacobi sweeps, warm-started from the last velocities.
- ``cg``: Jacobi-preconditioned conjugate gradients to a relative residual ``solver_tol``.

The contact graph is given as ``c_start`` (N,), ``n_nb`` (N,) and ``c_index``: the contacts of i are
``c_index[c_start[i] : c_start[i] + n_nb[i]]``.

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
        for k in range(c_start[i], c_start[i] + n_nb[i]):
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
            for k in range(c_start[i], c_start[i] + n_nb[i]):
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
    """Jacobi-preconditioned CG on the three columns at once (each with its own alpha, beta).

    Two parallel loops an iteration: the new search direction ``p = z + beta p`` is formed inside
    the product ``A p`` (from ``z`` and the old ``p`` of each neighbour, into a second buffer), then
    ``x``, ``r`` and ``z = M^-1 r`` are updated together with the dot products."""
    n = len(D)
    inv_diag = np.empty(n)
    r = np.empty((n, 3))
    z = np.empty((n, 3))
    p = np.zeros((n, 3))
    q = np.empty((n, 3))
    Ap = np.empty((n, 3))
    bb = np.zeros(3)
    rz = np.zeros(3)
    rr = np.zeros(3)
    b0, b1, b2, z0s, z1s, z2s, r0s, r1s, r2s = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in nb.prange(n):
        m = max(n_nb[i], 1)
        diag = k_v * n_nb[i] + m * D[i]
        inv_diag[i] = 1.0 / diag
        sx, sy, sz = 0.0, 0.0, 0.0
        for k in range(c_start[i], c_start[i] + n_nb[i]):
            j = c_index[k]
            sx += x[j, 0]
            sy += x[j, 1]
            sz += x[j, 2]
        h0, h1, h2 = m * b[i, 0], m * b[i, 1], m * b[i, 2]
        e0 = h0 - diag * x[i, 0] + k_v * sx
        e1 = h1 - diag * x[i, 1] + k_v * sy
        e2 = h2 - diag * x[i, 2] + k_v * sz
        r[i, 0], r[i, 1], r[i, 2] = e0, e1, e2
        z[i, 0], z[i, 1], z[i, 2] = e0 / diag, e1 / diag, e2 / diag
        b0 += h0 * h0
        b1 += h1 * h1
        b2 += h2 * h2
        z0s += e0 * e0 / diag
        z1s += e1 * e1 / diag
        z2s += e2 * e2 / diag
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
        for i in nb.prange(n):  # q = z + beta p (the new direction) and Ap = A q
            diag = k_v * n_nb[i] + max(n_nb[i], 1) * D[i]
            sx, sy, sz = 0.0, 0.0, 0.0
            for k in range(c_start[i], c_start[i] + n_nb[i]):
                j = c_index[k]
                sx += z[j, 0] + be0 * p[j, 0]
                sy += z[j, 1] + be1 * p[j, 1]
                sz += z[j, 2] + be2 * p[j, 2]
            q0 = z[i, 0] + be0 * p[i, 0]
            q1 = z[i, 1] + be1 * p[i, 1]
            q2 = z[i, 2] + be2 * p[i, 2]
            q[i, 0], q[i, 1], q[i, 2] = q0, q1, q2
            a0 = diag * q0 - k_v * sx
            a1 = diag * q1 - k_v * sy
            a2 = diag * q2 - k_v * sz
            Ap[i, 0], Ap[i, 1], Ap[i, 2] = a0, a1, a2
            d0 += q0 * a0
            d1 += q1 * a1
            d2 += q2 * a2
        p, q = q, p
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


_cg = kernel(_cg_impl)


def cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter):
    """Preconditioned CG from the velocities in ``v`` (updated in place); (iterations, residual)."""
    it, res = _cg(b, D, n_nb, c_start, c_index, k_v, v, tol, max_iter)
    return int(it), float(res)
