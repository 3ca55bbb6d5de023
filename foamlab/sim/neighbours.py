"""Neighbour finding with temporal coherence (§4.4).

The paper exploits the temporal coherence of sphere overlaps (Kim, Guibas, Shin 1998). foamlab keeps a
Verlet list: all pairs with ``d_ij < r_i + r_j + skin``, rebuilt only when some bubble has moved more
than ``skin / 2`` since the last build, relative to the foam's mean motion (then no pair can have
come into contact unseen).

The list is built over a cell grid (dense, so that entries lie in spatial order; hashed when a dense
grid would be mostly empty) that copes with unequal radii: every bubble is entered in
each cell its box ``[p - r - skin/2, p + r + skin/2]`` covers, and a pair is reported only from the
one cell holding the lower corner of the two boxes' intersection, so each pair is found once. A large
bubble covers many cells, but in a foam the cells covered add up to about the volume the bubbles fill,
so a radius ratio of 1:20 costs in proportion to volume, never quadratically.

Most foams have radii within a factor of two or so, and for them a cheaper structure does
(``method = "uniform"``, chosen when the largest cutoff ``2 r_max + skin`` is at most twice the
mean one): each bubble in one cell of side ``2 r_max + skin``, the entries sorted by cell into one
contiguous float32 array, and of each bubble's 27-cell block only the cells within
``r_i + r_max + skin`` scanned, row by row along x as contiguous runs (a half list scans the rows
above its own and the rest of its own row, as LAMMPS's half stencil does). Each pair is then tested
once or twice, with no corner flags, from memory read in order.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._jit import kernel, run_length, runs

_P1, _P2, _P3 = 73856093, 19349663, 83492791
METHODS = ("auto", "uniform", "cells")


@nb.njit(cache=True, inline="always")
def _bucket(cx, cy, cz, grid):
    """The table slot of a cell: its index in a dense grid (``grid = (nx, ny, 0)``), or a hash
    (``grid = (0, 0, mask)``) when a dense grid would be mostly empty."""
    if grid[0] > 0:
        return cx + grid[0] * (cy + grid[1] * cz)
    return ((cx * _P1) ^ (cy * _P2) ^ (cz * _P3)) & grid[2]


@nb.njit(cache=True, inline="always")
def _key(cx, cy, cz):
    return cx + (cy << 21) + (cz << 42)


@kernel(allocates=True)
def _cell_ranges(pos, rad, half_skin, origin, inv_h, lo, hi):
    """Cell coordinates [lo, hi] of each bubble's box, and the number of cells it covers."""
    n = len(rad)
    counts = np.empty(n, np.int64)
    for i in nb.prange(n):
        c = 1
        for a in range(3):
            e = rad[i] + half_skin
            l = int(np.floor((pos[i, a] - e - origin[a]) * inv_h))
            u = int(np.floor((pos[i, a] + e - origin[a]) * inv_h))
            lo[i, a] = l
            hi[i, a] = u
            c *= u - l + 1
        counts[i] = c
    return counts


@nb.njit(cache=True, inline="always")
def _corner_flags(cx, cy, cz, l0, l1, l2):
    """Bit a is set when the cell is the box's lowest on axis a. Two boxes that both cover a cell
    have their intersection's lower corner there exactly when, on every axis, one of them does."""
    return (cx == l0) | ((cy == l1) << 1) | ((cz == l2) << 2)


@kernel(allocates=True)
def _fill_table(pos, rad, lo, hi, grid, nbk, chunks, bucket_start, e_idx, e_key, e_flags, e_pos):
    """Counting sort of (bubble, cell) entries by table slot, in ``chunks`` runs of bubbles at once
    (each with its own histogram, so that the order within a slot stays the bubble order, which
    the half-list query relies on). Each
    entry carries what the query reads (bubble, cell key, corner flags, centre and radius in
    float32) so that the query reads little memory, in order."""
    n = len(lo)
    hist = np.zeros((chunks, nbk), np.int64)
    size = (n + chunks - 1) // chunks
    for c in nb.prange(chunks):
        for i in range(c * size, min(n, (c + 1) * size)):
            for cz in range(lo[i, 2], hi[i, 2] + 1):
                for cy in range(lo[i, 1], hi[i, 1] + 1):
                    for cx in range(lo[i, 0], hi[i, 0] + 1):
                        hist[c, _bucket(cx, cy, cz, grid)] += 1
    total = 0
    for b in range(nbk):
        bucket_start[b] = total
        for c in range(chunks):
            k = hist[c, b]
            hist[c, b] = total
            total += k
    bucket_start[nbk] = total
    for c in nb.prange(chunks):
        for i in range(c * size, min(n, (c + 1) * size)):
            for cz in range(lo[i, 2], hi[i, 2] + 1):
                for cy in range(lo[i, 1], hi[i, 1] + 1):
                    for cx in range(lo[i, 0], hi[i, 0] + 1):
                        b = _bucket(cx, cy, cz, grid)
                        e = hist[c, b]
                        e_idx[e] = i
                        e_key[e] = _key(cx, cy, cz)
                        e_flags[e] = _corner_flags(cx, cy, cz, lo[i, 0], lo[i, 1], lo[i, 2])
                        e_pos[e, 0] = pos[i, 0]
                        e_pos[e, 1] = pos[i, 1]
                        e_pos[e, 2] = pos[i, 2]
                        e_pos[e, 3] = rad[i]
                        hist[c, b] = e + 1


@nb.njit(cache=True, inline="always")
def _near(e, fi, key, hashed, xi, yi, zi, ri, e_flags, e_key, e_pos):
    """Entry e pairs with the bubble at (xi, yi, zi) here: this cell is the lower corner of the two
    boxes' intersection, and the centres lie within the (float32, padded) cutoff."""
    if (fi | e_flags[e]) != 7:
        return False
    if hashed and e_key[e] != key:
        return False
    dx = xi - e_pos[e, 0]
    dy = yi - e_pos[e, 1]
    dz = zi - e_pos[e, 2]
    cut = ri + e_pos[e, 3] * np.float32(1.0 + 1e-5)
    return dx * dx + dy * dy + dz * dz < cut * cut


@kernel
def _query(pos, rad, skin, slack, lo, hi, grid, bucket_start, e_idx, e_key, e_flags, e_pos, half,
           out, count):
    """For every bubble, the others within ``r_i + r_j + skin``, each pair found from one cell only
    (the lower corner of the two boxes' intersection). Writes up to ``out.shape[1]`` per bubble into
    ``out[i]`` and the true number into ``count[i]`` (a larger number means: retry with more room).
    The distance test runs in float32 with a margin (1e-5 relative, plus ``slack`` for the
    rounding of the centres), so the list is a superset of the exact one.
    With ``half`` only the neighbours j > i are listed (each pair once)."""
    n = len(rad)
    cap = out.shape[1]
    hashed = grid[0] == 0
    for i in nb.prange(n):
        k = 0
        xi, yi, zi = np.float32(pos[i, 0]), np.float32(pos[i, 1]), np.float32(pos[i, 2])
        ri = np.float32(rad[i] + skin) * np.float32(1.0 + 1e-5) + np.float32(1e-6 * skin + slack)
        for cz in range(lo[i, 2], hi[i, 2] + 1):
            for cy in range(lo[i, 1], hi[i, 1] + 1):
                for cx in range(lo[i, 0], hi[i, 0] + 1):
                    fi = _corner_flags(cx, cy, cz, lo[i, 0], lo[i, 1], lo[i, 2])
                    key = _key(cx, cy, cz)
                    b = _bucket(cx, cy, cz, grid)
                    lo_e, hi_e = bucket_start[b], bucket_start[b + 1]
                    if half:  # a slot's entries are in bubble order: from the top down to j = i
                        for e in range(hi_e - 1, lo_e - 1, -1):
                            if e_idx[e] <= i:
                                break
                            if _near(e, fi, key, hashed, xi, yi, zi, ri, e_flags, e_key, e_pos):
                                if k < cap:
                                    out[i, k] = e_idx[e]
                                k += 1
                    else:
                        for e in range(lo_e, hi_e):
                            if _near(e, fi, key, hashed, xi, yi, zi, ri, e_flags, e_key,
                                     e_pos) and e_idx[e] != i:
                                if k < cap:
                                    out[i, k] = e_idx[e]
                                k += 1
        count[i] = k


@nb.njit(cache=True)
def _sort_by_cell(pos, rad, origin, inv_h, dims, cell_start, s_idx, s_pos, s_cell):
    """Counting sort of the bubbles by cell (a dense grid ``dims``, x fastest): ``cell_start``
    (cells + 1,), and per sorted entry the bubble, its centre relative to ``origin`` and radius
    in float32, and its cell (the query takes the cell from here, not from the rounded centre,
    so that "after me in sorted order" means the same to both bubbles of a pair)."""
    n = len(rad)
    nx, ny = dims[0], dims[1]
    cell = np.empty(n, np.int64)
    cell_start[:] = 0
    for i in range(n):
        cx = min(max(int(np.floor((pos[i, 0] - origin[0]) * inv_h)), 0), dims[0] - 1)
        cy = min(max(int(np.floor((pos[i, 1] - origin[1]) * inv_h)), 0), dims[1] - 1)
        cz = min(max(int(np.floor((pos[i, 2] - origin[2]) * inv_h)), 0), dims[2] - 1)
        c = cx + nx * (cy + ny * cz)
        cell[i] = c
        cell_start[c + 1] += 1
    for b in range(len(cell_start) - 1):
        cell_start[b + 1] += cell_start[b]
    fill = cell_start[:-1].copy()
    for i in range(n):
        e = fill[cell[i]]
        fill[cell[i]] = e + 1
        s_idx[e] = i
        s_pos[e, 0] = pos[i, 0] - origin[0]
        s_pos[e, 1] = pos[i, 1] - origin[1]
        s_pos[e, 2] = pos[i, 2] - origin[2]
        s_pos[e, 3] = rad[i]
        c = cell[i]
        s_cell[e, 0] = c % nx
        s_cell[e, 1] = (c // nx) % ny
        s_cell[e, 2] = c // (nx * ny)


@kernel(fastmath=True)
def _query_uniform(s_idx, s_pos, s_cell, cell_start, dims, h, rmax, skin, slack, out, count):
    """A half list (each pair once): for each sorted entry a (bubble i = s_idx[a]), the entries
    after a in sorted order within ``r_i + r_j + skin``, in the cells (side ``h >= 2 r_max + skin``)
    within ``r_i + r_max + skin`` of its centre: the rest of its own row of cells along x and the
    rows above it, as LAMMPS's half stencil; each row one contiguous run of entries. The test is
    branch-free (every candidate is written, the count advances on a hit). Float32 with a margin,
    as in :func:`_query` (1e-5 relative, which also covers fastmath's reassociation and the
    rounding of ``* (1 / h)``, plus ``slack`` for the rounding of the centres): a superset of the
    exact list."""
    n = len(s_idx)
    cap = out.shape[1]
    nx, ny, nz = dims[0], dims[1], dims[2]
    pad = np.float32(1.0 + 1e-5)
    inv_h = 1.0 / h
    for a in nb.prange(n):
        i = s_idx[a]
        row_out = out[i]
        xi, yi, zi = s_pos[a, 0], s_pos[a, 1], s_pos[a, 2]
        ri = np.float32(s_pos[a, 3] + skin) * pad + np.float32(1e-6 * skin + slack)
        cx, cy, cz = s_cell[a, 0], s_cell[a, 1], s_cell[a, 2]
        # the cells within c_i = r_i + r_max + skin of the centre: 2 or 3 along each axis
        ci = (ri + rmax) * pad + slack
        x0 = min(max(int(np.floor((xi - ci) * inv_h)), 0), cx)
        x1 = max(min(int(np.floor((xi + ci) * inv_h)), nx - 1), cx)
        y0 = min(max(int(np.floor((yi - ci) * inv_h)), 0), cy)
        y1 = max(min(int(np.floor((yi + ci) * inv_h)), ny - 1), cy)
        z1 = max(min(int(np.floor((zi + ci) * inv_h)), nz - 1), cz)
        k = 0
        for z in range(cz, z1 + 1):
            for y in range(cy if z == cz else y0, y1 + 1):
                row = nx * (y + ny * z)
                e0, e1 = cell_start[row + x0], cell_start[row + x1 + 1]
                if z == cz and y == cy:
                    e0 = a + 1  # own row: only the entries after a
                for e in range(e0, e1):
                    dx = xi - s_pos[e, 0]
                    dyy = yi - s_pos[e, 1]
                    dzz = zi - s_pos[e, 2]
                    cut = ri + s_pos[e, 3] * pad
                    row_out[min(k, cap - 1)] = s_idx[e]
                    k += dx * dx + dyy * dyy + dzz * dzz < cut * cut
        count[i] = k


def _rounding_slack(extent: float) -> float:
    """A distance that covers float32 rounding of coordinates up to ``extent`` in size: each is
    off by at most half an ulp (``2^-24 extent``), a difference of two by twice that, a distance
    over three axes by ``sqrt(3)`` times more; 8 ulps leave room for the arithmetic."""
    return 8.0 * 2.0 ** -24 * extent


@nb.njit(cache=True)
def _bounds(pos, rad):
    """(min corner, max corner, largest radius, mean radius) in one pass."""
    n = len(rad)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    rmax = 0.0
    rsum = 0.0
    for i in range(n):
        for a in range(3):
            lo[a] = min(lo[a], pos[i, a])
            hi[a] = max(hi[a], pos[i, a])
        rmax = max(rmax, rad[i])
        rsum += rad[i]
    return lo, hi, rmax, rsum / max(n, 1)


@kernel
def _compact(count, out, start, index):
    for i in nb.prange(len(count)):
        s = start[i]
        for k in range(count[i]):
            index[s + k] = out[i, k]


@kernel(allocates=True)
def _mirror_counts(count, out, chunks):
    """``rc[c, j]``: how many rows of the c-th run of rows (of ``chunks``) list bubble j."""
    n = len(count)
    rc = np.zeros((chunks, n), np.int64)
    size = (n + chunks - 1) // chunks
    for c in nb.prange(chunks):
        for i in range(c * size, min(n, (c + 1) * size)):
            for k in range(count[i]):
                rc[c, out[i, k]] += 1
    return rc


@nb.njit(cache=True)
def _mirror_starts(count, rc, start):
    """``start`` of the full list whose rows are a half list's (each pair once) plus every bubble
    that listed the row's bubble; ``rc`` becomes where each run's entries for a row begin."""
    n = len(count)
    start[0] = 0
    for j in range(n):
        fill = start[j] + count[j]
        for c in range(rc.shape[0]):
            m = rc[c, j]
            rc[c, j] = fill
            fill += m
        start[j + 1] = fill


@kernel
def _mirror_reverse(count, out, fill, index):
    """Appends i to the row of every j that i lists, after the row's own ``count[j]`` entries;
    each run of rows (one per row of ``fill``, from :func:`_mirror_starts`) writes its own slots,
    so every row's mirrored entries come in the order of i, as a serial pass would write them."""
    n = len(count)
    chunks = fill.shape[0]
    size = (n + chunks - 1) // chunks
    for c in nb.prange(chunks):
        for i in range(c * size, min(n, (c + 1) * size)):
            for k in range(count[i]):
                j = out[i, k]
                index[fill[c, j]] = i
                fill[c, j] += 1


@kernel
def _leaving(start, index, chunks, size, k_out, cnt):
    """For each run of rows c (in parallel): the entries ``k`` of its rows whose bubble lies in
    another run, into ``k_out`` from ``start[lo]`` on; ``cnt[c]`` how many. One flat sweep over
    the run's entries (a loop over rows and their entries takes 4 x as long)."""
    n = len(start) - 1
    for c in nb.prange(chunks):
        lo, hi = c * size, min(n, (c + 1) * size)
        if lo >= hi:
            cnt[c] = 0
            continue
        s0 = start[lo]
        m = 0
        for k in range(s0, start[hi]):
            j = index[k]
            if j < lo or j >= hi:
                k_out[s0 + m] = k
                m += 1
        cnt[c] = m


@nb.njit(cache=True)
def _cross_fill(start, index, chunks, size, k_out, cnt):
    """:func:`cross_pairs` from :func:`_leaving`'s entries (a few per cent of the list)."""
    per = np.zeros(chunks, np.int64)
    for c in range(chunks):
        if cnt[c] == 0:
            continue
        s0 = start[c * size]
        per[c] += cnt[c]
        for q in range(s0, s0 + cnt[c]):
            per[index[k_out[q]] // size] += 1
    x_start = np.zeros(chunks + 1, np.int64)
    for c in range(chunks):
        x_start[c + 1] = x_start[c] + per[c]
    fill = x_start[:-1].copy()
    x_a = np.empty(x_start[-1], np.int32)
    x_b = np.empty(x_start[-1], np.int32)
    for c in range(chunks):
        if cnt[c] == 0:
            continue
        s0 = start[c * size]
        for q in range(s0, s0 + cnt[c]):
            k = k_out[q]
            i = np.searchsorted(start, k, side="right") - 1  # the row holding entry k
            j = index[k]
            cj = j // size
            x_a[fill[c]], x_b[fill[c]] = i, j
            fill[c] += 1
            x_a[fill[cj]], x_b[fill[cj]] = j, i
            fill[cj] += 1
    return x_start, x_a, x_b


def cross_pairs(start, index, chunks):
    """The pairs of a half list (CSR ``start``, ``index``; each pair once) whose two bubbles lie in
    different runs of rows (``chunks`` runs of ``ceil(n / chunks)`` rows, as :func:`runs` deals
    them to threads), listed for each run from its own side: run c's pairs are
    ``(x_a[q], x_b[q])`` for ``q`` in ``x_start[c] .. x_start[c + 1]``, with ``x_a[q]`` in run c.
    Every such pair appears twice (once for each run); pairs within one run not at all. For
    :func:`foamlab.sim.forces.repulsion_owned`, where each thread writes its own rows only."""
    size = run_length(len(start) - 1, chunks)
    k_out = np.empty(len(index), np.int64)
    cnt = np.zeros(chunks, np.int64)
    _leaving(start, index, chunks, size, k_out, cnt)
    return _cross_fill(start, index, chunks, size, k_out, cnt)


@kernel
def max_displacement_ratio(pos, ref, half_skin):
    """max_i |(p_i - ref_i) - c| / (skin / 2), with c the mean displacement.

    For any common vector c, ``|d(p_i - p_j)| <= |dp_i - c| + |dp_j - c|``: no pair can have closed
    in by more than the skin while this stays below 1. Taking c as the mean motion means a foam
    that slides as a whole does not force rebuilds (the object surfaces are not in the list)."""
    n = len(pos)
    cx, cy, cz = 0.0, 0.0, 0.0
    for i in nb.prange(n):
        cx += pos[i, 0] - ref[i, 0]
        cy += pos[i, 1] - ref[i, 1]
        cz += pos[i, 2] - ref[i, 2]
    if n > 0:
        cx, cy, cz = cx / n, cy / n, cz / n
    m = 0.0
    for i in nb.prange(n):
        dx = pos[i, 0] - ref[i, 0] - cx
        dy = pos[i, 1] - ref[i, 1] - cy
        dz = pos[i, 2] - ref[i, 2] - cz
        m = max(m, dx * dx + dy * dy + dz * dz)
    return np.sqrt(m) / half_skin if half_skin > 0 else (np.inf if m > 0 else 0.0)


@kernel(allocates=True)
def displacement_bound(pos, ref, c, half_skin):
    """One pass: (max_i |(p_i - ref_i) - c| / (skin / 2) for a given common vector c, and the
    mean displacement). Any c gives a valid bound (see :func:`max_displacement_ratio`); the list
    passes c extrapolated from the last checks, and only when this bound fails computes the exact
    one around the mean."""
    n = len(pos)
    sx, sy, sz, m = 0.0, 0.0, 0.0, 0.0
    for i in nb.prange(n):
        dx = pos[i, 0] - ref[i, 0]
        dy = pos[i, 1] - ref[i, 1]
        dz = pos[i, 2] - ref[i, 2]
        sx += dx
        sy += dy
        sz += dz
        ex, ey, ez = dx - c[0], dy - c[1], dz - c[2]
        m = max(m, ex * ex + ey * ey + ez * ez)
    mean = np.array([sx, sy, sz]) / max(n, 1)
    return (np.sqrt(m) / half_skin if half_skin > 0 else (np.inf if m > 0 else 0.0)), mean


@nb.njit(cache=True)
def _fold_images(start, index, owner, n, half):
    """The rows of the ``n`` real bubbles of a full list over bubbles and ghosts, each entry
    replaced by ``owner`` (the bubble a ghost copies); with ``half`` only the entries ``j > i``
    (each pair then appears once). The box being at least twice the listing distance, no row
    holds a bubble twice or itself."""
    new_start = np.zeros(n + 1, np.int64)
    for i in range(n):
        c = 0
        for k in range(start[i], start[i + 1]):
            if not half or owner[index[k]] > i:
                c += 1
        new_start[i + 1] = new_start[i] + c
    out = np.empty(new_start[n], np.int32)
    for i in range(n):
        c = new_start[i]
        for k in range(start[i], start[i + 1]):
            j = owner[index[k]]
            if not half or j > i:
                out[c] = j
                c += 1
    return new_start, out


@nb.njit(cache=True)
def _cell_keys(pos, lo, h, dims):
    """Each centre's cell (side ``h`` from ``lo``, x fastest) as one number."""
    n = len(pos)
    key = np.empty(n, np.int64)
    for i in range(n):
        c0 = min(int(np.floor((pos[i, 0] - lo[0]) / h)), dims[0] - 1)
        c1 = min(int(np.floor((pos[i, 1] - lo[1]) / h)), dims[1] - 1)
        c2 = min(int(np.floor((pos[i, 2] - lo[2]) / h)), dims[2] - 1)
        key[i] = c0 + dims[0] * (c1 + dims[1] * c2)
    return key


@nb.njit(cache=True)
def _counting_order(key, cells):
    """The stable sort of ``key`` (values in ``[0, cells)``) by counting: ``np.argsort(key,
    kind="stable")``, in O(n + cells)."""
    start = np.zeros(cells + 1, np.int64)
    for k in key:
        start[k + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    perm = np.empty(len(key), np.int64)
    for i in range(len(key)):
        perm[start[key[i]]] = i
        start[key[i]] += 1
    return perm


def spatial_order(pos, h: float) -> np.ndarray:
    """A permutation that puts the bubbles in the order of the cells (side ``h``, x fastest)
    holding their centres, as the uniform grid scans them: neighbours then lie close together in
    memory (LAMMPS sorts its atoms by bin for the same reason). A counting sort where the grid
    has at most 8 cells a bubble (a stable argsort otherwise: the same permutation)."""
    n = len(pos)
    if n == 0:
        return np.zeros(0, np.int64)
    lo, hi, _, _ = _bounds(pos, np.zeros(n))
    dims = np.floor((hi - lo) / h).astype(np.int64) + 1
    key = _cell_keys(np.ascontiguousarray(pos, dtype=np.float64), lo, float(h), dims)
    cells = int(np.prod(dims.astype(float)))
    if cells <= 8 * n:
        return _counting_order(key, cells)
    return np.argsort(key, kind="stable")


@nb.njit(cache=True)
def order_scatter(pos, perm):
    """Mean distance between bubbles adjacent in the arrays, in their order (``perm`` empty) or
    in the order ``perm``: about 1.5 spacings in the cell order, 2 in a lattice's, half the
    foam's size in a random order."""
    n = len(pos)
    if n < 2:
        return 0.0
    s = 0.0
    ordered = len(perm) > 0
    for k in range(n - 1):
        a, b = (perm[k], perm[k + 1]) if ordered else (k, k + 1)
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dz = pos[b, 2] - pos[a, 2]
        s += np.sqrt(dx * dx + dy * dy + dz * dz)
    return s / (n - 1)


class NeighbourList:
    """A Verlet list (CSR: ``start`` (N + 1,), ``index``) over bubbles within ``r_i + r_j + skin``;
    a full list (each pair from both sides) or, with ``half``, each pair once (from either side).
    ``method``: "uniform" (one cell per bubble; narrow radius distributions), "cells" (any radii),
    or "auto" (uniform when ``2 r_max + skin <= 2 (2 r_mean + skin)``: its cells then hold up to
    8 times the volume of the box grid's, whose every test costs about 4 times as much, with
    corner flags and unpredictable branches). The uniform grid's dense array of cells may hold at
    most 8 per bubble; a foam too spread out for that, even without its outermost 0.4 % on each
    axis, is built with "cells". ``built_with`` says which the last build used.

    ``update(pos, rad)`` rebuilds it when it is stale (or forced) and says whether it did.

    ``box`` (a :class:`foamlab.geometry.periodic.PeriodicBox`, or None): periodic boundaries. The
    list is then built over the centres wrapped into the box plus their images across the faces
    (ghosts, within the longest listing distance of a face), and every ghost is folded back onto
    the bubble it copies, so each row lists real bubbles only and the kernels take the minimum
    image of each pair. Under Lees-Edwards shear the images slide: the list is stale once the
    slide since the build plus twice the largest move exceeds the skin (``update(..., t=)``)."""

    def __init__(self, skin: float, half: bool = False, method: str = "auto", box=None):
        if method not in METHODS:
            raise ValueError(f"method: must be one of {', '.join(METHODS)}, got {method!r}")
        self.skin = float(skin)
        self.half = bool(half)  # list each pair once (from either side)
        self.method = method    # "auto": uniform when the radii allow, else cells
        self.built_with = None
        self.start = np.zeros(1, np.int64)
        self.index = np.zeros(0, np.int32)
        self.ref = None
        self.builds = 0
        self.cells_entered = 0
        self._cap = 32  # room per bubble in the one-pass query; grows when a bubble needs more
        self._out = None  # the query's (bubbles, room) scratch array, kept between builds
        self.box = box  # periodic boundaries (PeriodicBox) or None
        self._t_build = 0.0
        self._cross_key = None
        self._cross = None
        # the walk since the build: (the positions array it has reached, the sum of its steps'
        # largest moves in radii); see note_step
        self._walk = (None, math.inf)
        self._r_max = 0.0

    def invalidate(self):
        self.ref = None
        self._walk = (None, math.inf)

    def note_step(self, before, after, moved: float) -> None:
        """An accepted step took the positions ``before`` to ``after`` (new arrays), moving no
        bubble further than ``moved`` of its own radius (the integrator's own measure of the step,
        foamlab/sim/integrators.py ``note_move``). Summed from the build over the steps since,
        ``S r_max`` bounds every bubble's displacement from the list's reference positions (the
        triangle inequality), and while it stays under the half skin :meth:`stale` needs no pass
        over the positions. The sum holds only along an unbroken chain of such steps from the
        positions the list was built on: anything else (a step from other positions, a move not
        measured, such as a centre put back on a surface) ends it until the next build."""
        arr, total = self._walk
        if arr is before and math.isfinite(moved) and moved >= 0.0:
            self._walk = (after, total + moved)
        else:
            self._walk = (None, math.inf)

    def cross(self, chunks: int):
        """:func:`cross_pairs` of the current half list for ``chunks`` runs, worked out once a
        build."""
        key = (self.builds, chunks)
        if self._cross_key != key:
            self._cross = cross_pairs(self.start, self.index, chunks)
            self._cross_key = key
        return self._cross

    def stale(self, pos, t: float = 0.0) -> bool:
        if self.ref is None or len(self.ref) != len(pos):
            return True
        limit = 1.0
        if self.box is not None and self.box.shear_rate != 0.0:
            # the images across y have slid by |gamma L_y (t - t_build)| since the build
            slide = abs(self.box.shear_rate * self.box.length[1] * (t - self._t_build))
            if slide >= self.skin:
                return True
            limit = 1.0 - slide / self.skin
        arr, total = self._walk
        if arr is pos and total * self._r_max * (1.0 + 1e-9) < limit * 0.5 * self.skin:
            return False  # the steps since the build moved no bubble by half the skin (note_step)
        c = 2.0 * self._drift[1] - self._drift[0]  # the mean motion, extrapolated
        bound, mean = displacement_bound(pos, self.ref, c, 0.5 * self.skin)
        self._drift = (self._drift[1], mean)
        if bound < limit:
            return False
        return max_displacement_ratio(pos, self.ref, 0.5 * self.skin) >= limit

    def update(self, pos, rad, force=False, t: float = 0.0) -> bool:
        if not force and not self.stale(pos, t):
            return False
        self.build(pos, rad, t)
        return True

    def build(self, pos, rad, t: float = 0.0):
        n = len(rad)
        self.builds += 1
        self.ref = pos.copy()
        self._t_build = float(t)
        self._drift = (np.zeros(3), np.zeros(3))  # the mean displacement at the last two checks
        self._walk = (pos, 0.0)
        self._r_max = float(rad.max()) if n else 0.0
        if n == 0:
            self.start = np.zeros(1, np.int64)
            self.index = np.zeros(0, np.int32)
            return
        if self.box is not None:
            self._build_periodic(pos, rad, t)
            return
        self._build_plain(pos, rad, self.half)

    def _build_periodic(self, pos, rad, t):
        """The list over the wrapped centres and their images (ghosts), each ghost folded back
        onto its bubble (see the class docstring)."""
        n = len(rad)
        reach = 2.0 * float(rad.max()) + self.skin
        self.box.check_fits(reach)
        wrapped, _ = self.box.wrap(pos, t)
        gpos, src = self.box.images(wrapped, t, reach)
        aug_pos = np.ascontiguousarray(np.concatenate([wrapped, gpos]))
        aug_rad = np.ascontiguousarray(np.concatenate([rad, rad[src]]))
        self._build_plain(aug_pos, aug_rad, False)  # the full list: every real row complete
        owner = np.concatenate([np.arange(n), src]).astype(np.int32)
        self.start, self.index = _fold_images(self.start, self.index, owner, n, self.half)

    def _build_plain(self, pos, rad, half):
        n = len(rad)
        self._half_now = half
        lo, hi, rmax, rmean = _bounds(pos, rad)
        h = (2.0 * rmax + self.skin) * (1.0 + 1e-5)
        limit = max(8.0 * n, 4096.0)  # cells of the dense grid
        box = lo
        dims = np.floor((hi - lo) / h).astype(np.int64) + 1
        if float(np.prod(dims.astype(float))) > limit and n >= 250:
            # a few bubbles far out must not blow the grid up: the box of the central 99.6 % on
            # each axis, the rest clamped into its border cells (clamping moves no two centres
            # further apart, so neighbours stay in neighbouring cells)
            k = n // 250
            box = np.array([np.partition(pos[:, a], k)[k] for a in range(3)])
            top = np.array([np.partition(pos[:, a], n - 1 - k)[n - 1 - k] for a in range(3)])
            dims = np.floor((top - box) / h).astype(np.int64) + 1
        narrow = 2.0 * rmax + self.skin <= 2.0 * (2.0 * rmean + self.skin)
        compact = float(np.prod(dims.astype(float))) <= limit
        if compact and (self.method == "uniform" or (self.method == "auto" and narrow)):
            self._build_uniform(pos, rad, box, h, dims, rmax, float((hi - lo).max()))
        else:
            self._build_cells(pos, rad)

    def _build_uniform(self, pos, rad, origin, h, dims, rmax, extent):
        """One entry per bubble in a dense grid of cells of side ``2 r_max + skin`` from
        ``origin``, centres outside it in its border cells; ``extent``: the foam's size."""
        n = len(rad)
        self.built_with = "uniform"
        self.cells_entered = n
        cell_start = np.empty(int(np.prod(dims)) + 1, np.int64)
        s_idx = np.empty(n, np.int32)
        s_pos = np.empty((n, 4), np.float32)
        s_cell = np.empty((n, 3), np.int32)
        _sort_by_cell(pos, rad, origin, 1.0 / h, dims, cell_start, s_idx, s_pos, s_cell)
        slack = _rounding_slack(extent + float(np.max(dims)) * h)  # |centre - origin| bound
        # a full list is the half list mirrored: the half query visits half the cells
        self._finish(n, lambda out, count: _query_uniform(
            s_idx, s_pos, s_cell, cell_start, dims, h, rmax, self.skin, slack, out, count),
            mirror=not self._half_now)

    def _finish(self, n, query, mirror=False):
        """Run ``query(out, count)`` with room for ``self._cap - 1`` neighbours a bubble (again
        with more room if some bubble had more), then compact into CSR; ``mirror``: the query
        gave a half list, the CSR is the full one (each pair from both sides)."""
        count = np.empty(n, np.int64)
        while True:
            out = self._out
            if out is None or out.shape[0] < n or out.shape[1] != self._cap:
                out = self._out = np.empty((n, self._cap), np.int32)  # kept: no page faults
            query(out, count)
            most = int(count.max())
            if most < self._cap:  # the last slot is the branch-free query's scratch slot
                break
            self._cap = most + 8
        start = np.zeros(n + 1, np.int64)
        if mirror:
            chunks = runs(n)
            fill = _mirror_counts(count, out, chunks)
            _mirror_starts(count, fill, start)
            index = np.empty(int(start[-1]), np.int32)
            _compact(count, out, start, index)  # each row's own entries first, then
            _mirror_reverse(count, out, fill, index)  # the bubbles that listed it
        else:
            np.cumsum(count, out=start[1:])
            index = np.empty(int(start[-1]), np.int32)
            _compact(count, out, start, index)
        if most < self._cap // 3 and self._cap > 32:
            self._cap = max(32, 2 * most)
        self.start, self.index = start, index

    def _build_cells(self, pos, rad):
        """Every bubble entered in each cell its box covers (any radii)."""
        n = len(rad)
        self.built_with = "cells"
        h = 2.0 * float(np.median(rad)) + self.skin
        origin = pos.min(axis=0) - rad.max() - self.skin
        lo = np.empty((n, 3), np.int64)
        hi = np.empty((n, 3), np.int64)
        counts = _cell_ranges(pos, rad, 0.5 * self.skin, origin, 1.0 / h, lo, hi)
        total = int(counts.sum())
        self.cells_entered = total
        dims = hi.max(axis=0) + 1
        if np.prod(dims.astype(float)) <= max(4.0 * total, 4096.0):
            grid = np.array([dims[0], dims[1], 0], np.int64)  # dense: entries in spatial order
            nbk = int(np.prod(dims))
        else:
            nbk = 1 << max(4, int(np.ceil(np.log2(2 * total))))
            grid = np.array([0, 0, nbk - 1], np.int64)
        self.dense = grid[0] > 0
        bucket_start = np.empty(nbk + 1, np.int64)
        e_idx = np.empty(total, np.int32)
        e_key = np.empty(total, np.int64)
        e_flags = np.empty(total, np.int8)
        e_pos = np.empty((total, 4), np.float32)
        chunks = runs(n)
        _fill_table(pos, rad, lo, hi, grid, nbk, chunks, bucket_start, e_idx, e_key, e_flags,
                    e_pos)
        slack = _rounding_slack(float(np.abs(pos).max()))  # absolute centres, in float32
        self._finish(n, lambda out, count: _query(
            pos, rad, self.skin, slack, lo, hi, grid, bucket_start, e_idx, e_key, e_flags, e_pos,
            self._half_now, out, count))
