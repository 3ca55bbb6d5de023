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
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import PARALLEL_MIN, kernel

_P1, _P2, _P3 = 73856093, 19349663, 83492791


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


@kernel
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


@kernel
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
def _query(pos, rad, skin, lo, hi, grid, bucket_start, e_idx, e_key, e_flags, e_pos, half, out,
           count):
    """For every bubble, the others within ``r_i + r_j + skin``, each pair found from one cell only
    (the lower corner of the two boxes' intersection). Writes up to ``out.shape[1]`` per bubble into
    ``out[i]`` and the true number into ``count[i]`` (a larger number means: retry with more room).
    The distance test runs in float32 with a margin, so the list is a superset of the exact one.
    With ``half`` only the neighbours j > i are listed (each pair once)."""
    n = len(rad)
    cap = out.shape[1]
    hashed = grid[0] == 0
    for i in nb.prange(n):
        k = 0
        xi, yi, zi = np.float32(pos[i, 0]), np.float32(pos[i, 1]), np.float32(pos[i, 2])
        ri = np.float32(rad[i] + skin) * np.float32(1.0 + 1e-5) + np.float32(1e-6 * skin)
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


@kernel
def _compact(count, out, start, index):
    for i in nb.prange(len(count)):
        s = start[i]
        for k in range(count[i]):
            index[s + k] = out[i, k]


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


class NeighbourList:
    """A Verlet list (CSR: ``start`` (N + 1,), ``index``) over bubbles within ``r_i + r_j + skin``;
    a full list (each pair from both sides) or, with ``half``, each pair once.

    ``update(pos, rad)`` rebuilds it when it is stale (or forced) and says whether it did."""

    def __init__(self, skin: float, half: bool = False):
        self.skin = float(skin)
        self.half = bool(half)  # list each pair once (from its lower index)
        self.start = np.zeros(1, np.int64)
        self.index = np.zeros(0, np.int32)
        self.ref = None
        self.builds = 0
        self.cells_entered = 0
        self._cap = 32  # room per bubble in the one-pass query; grows when a bubble needs more

    def invalidate(self):
        self.ref = None

    def stale(self, pos) -> bool:
        if self.ref is None or len(self.ref) != len(pos):
            return True
        return max_displacement_ratio(pos, self.ref, 0.5 * self.skin) >= 1.0

    def update(self, pos, rad, force=False) -> bool:
        if not force and not self.stale(pos):
            return False
        self.build(pos, rad)
        return True

    def build(self, pos, rad):
        n = len(rad)
        self.builds += 1
        self.ref = pos.copy()
        if n == 0:
            self.start = np.zeros(1, np.int64)
            self.index = np.zeros(0, np.int32)
            return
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
        chunks = nb.get_num_threads() if n >= PARALLEL_MIN else 1
        _fill_table(pos, rad, lo, hi, grid, nbk, chunks, bucket_start, e_idx, e_key, e_flags,
                    e_pos)
        count = np.empty(n, np.int64)
        while True:
            out = np.empty((n, self._cap), np.int32)
            _query(pos, rad, self.skin, lo, hi, grid, bucket_start, e_idx, e_key, e_flags, e_pos,
                   self.half, out, count)
            most = int(count.max())
            if most <= self._cap:
                break
            self._cap = most + 8
        start = np.zeros(n + 1, np.int64)
        np.cumsum(count, out=start[1:])
        index = np.empty(int(start[-1]), np.int32)
        _compact(count, out, start, index)
        if most < self._cap // 3 and self._cap > 32:
            self._cap = max(32, 2 * most)
        self.start, self.index = start, index
