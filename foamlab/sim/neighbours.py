"""Neighbour finding with temporal coherence (§4.4).

The paper exploits the temporal coherence of sphere overlaps (Kim, Guibas, Shin 1998). foamlab keeps a
Verlet list: all pairs with ``d_ij < r_i + r_j + skin``, rebuilt only when some bubble has moved more
than ``skin / 2`` since the last build, relative to the foam's mean motion (then no pair can have
come into contact unseen).

The list is built over a hashed cell grid that copes with unequal radii: every bubble is entered in
each cell its box ``[p - r - skin/2, p + r + skin/2]`` covers, and a pair is reported only from the
one cell holding the lower corner of the two boxes' intersection, so each pair is found once. A large
bubble covers many cells, but in a foam the cells covered add up to about the volume the bubbles fill,
so a radius ratio of 1:20 costs in proportion to volume, never quadratically.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import kernel

_P1, _P2, _P3 = 73856093, 19349663, 83492791


@nb.njit(cache=True, inline="always")
def _bucket(cx, cy, cz, mask):
    return ((cx * _P1) ^ (cy * _P2) ^ (cz * _P3)) & mask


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


@nb.njit(cache=True)
def _fill_table(pos, rad, lo, hi, mask, bucket_start, e_idx, e_key, e_lo, e_pos):
    """Counting sort of (bubble, cell) entries by hash bucket; each entry carries what the query
    reads (cell key, the bubble's lower cell corner, centre and radius) so that it reads memory in
    order."""
    n = len(lo)
    nbk = mask + 1
    fill = np.zeros(nbk + 1, np.int64)
    for i in range(n):
        for cz in range(lo[i, 2], hi[i, 2] + 1):
            for cy in range(lo[i, 1], hi[i, 1] + 1):
                for cx in range(lo[i, 0], hi[i, 0] + 1):
                    fill[_bucket(cx, cy, cz, mask) + 1] += 1
    for b in range(nbk):
        fill[b + 1] += fill[b]
    bucket_start[:] = fill
    for i in range(n):
        for cz in range(lo[i, 2], hi[i, 2] + 1):
            for cy in range(lo[i, 1], hi[i, 1] + 1):
                for cx in range(lo[i, 0], hi[i, 0] + 1):
                    b = _bucket(cx, cy, cz, mask)
                    e = fill[b]
                    e_idx[e] = i
                    e_key[e] = _key(cx, cy, cz)
                    for a in range(3):
                        e_lo[e, a] = lo[i, a]
                        e_pos[e, a] = pos[i, a]
                    e_pos[e, 3] = rad[i]
                    fill[b] = e + 1


@kernel
def _query(pos, rad, skin, lo, hi, mask, bucket_start, e_idx, e_key, e_lo, e_pos, out, count):
    """For every bubble, the others within ``r_i + r_j + skin``, each pair found from one cell only
    (the lower corner of the two boxes' intersection). Writes up to ``out.shape[1]`` per bubble into
    ``out[i]`` and the true number into ``count[i]`` (a larger number means: retry with more room)."""
    n = len(rad)
    cap = out.shape[1]
    for i in nb.prange(n):
        k = 0
        xi, yi, zi, ri = pos[i, 0], pos[i, 1], pos[i, 2], rad[i]
        l0, l1, l2 = lo[i, 0], lo[i, 1], lo[i, 2]
        for cz in range(lo[i, 2], hi[i, 2] + 1):
            for cy in range(lo[i, 1], hi[i, 1] + 1):
                for cx in range(lo[i, 0], hi[i, 0] + 1):
                    key = _key(cx, cy, cz)
                    b = _bucket(cx, cy, cz, mask)
                    for e in range(bucket_start[b], bucket_start[b + 1]):
                        if e_key[e] != key:
                            continue
                        if (cx != max(l0, e_lo[e, 0]) or cy != max(l1, e_lo[e, 1])
                                or cz != max(l2, e_lo[e, 2])):
                            continue
                        j = e_idx[e]
                        if j == i:
                            continue
                        dx = xi - e_pos[e, 0]
                        dy = yi - e_pos[e, 1]
                        dz = zi - e_pos[e, 2]
                        cut = ri + e_pos[e, 3] + skin
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if k < cap:
                                out[i, k] = j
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
    """A Verlet list (CSR: ``start`` (N + 1,), ``index``) over bubbles within ``r_i + r_j + skin``.

    ``update(pos, rad)`` rebuilds it when it is stale (or forced) and says whether it did."""

    def __init__(self, skin: float):
        self.skin = float(skin)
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
        mask = (1 << max(4, int(np.ceil(np.log2(2 * total))))) - 1
        bucket_start = np.empty(mask + 2, np.int64)
        e_idx = np.empty(total, np.int32)
        e_key = np.empty(total, np.int64)
        e_lo = np.empty((total, 3), np.int64)
        e_pos = np.empty((total, 4))
        _fill_table(pos, rad, lo, hi, mask, bucket_start, e_idx, e_key, e_lo, e_pos)
        count = np.empty(n, np.int64)
        while True:
            out = np.empty((n, self._cap), np.int32)
            _query(pos, rad, self.skin, lo, hi, mask, bucket_start, e_idx, e_key, e_lo, e_pos,
                   out, count)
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
