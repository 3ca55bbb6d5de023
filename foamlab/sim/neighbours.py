"""Neighbour finding with temporal coherence (§4.4).

The paper exploits the temporal coherence of sphere overlaps (Kim, Guibas, Shin 1998). foamlab keeps a
Verlet list: all pairs with ``d_ij < r_i + r_j + skin``, rebuilt only when some bubble has moved more
than ``skin / 2`` since the last build (then no pair can have come into contact unseen).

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
def _fill_table(lo, hi, mask, bucket_start, entry_bubble, entry_key):
    """Counting sort of (bubble, cell) entries by hash bucket."""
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
                    entry_bubble[e] = i
                    entry_key[e] = _key(cx, cy, cz)
                    fill[b] = e + 1


@kernel
def _query(pos, rad, skin, lo, hi, mask, bucket_start, entry_bubble, entry_key, start, out, write):
    """For every bubble, the others within ``r_i + r_j + skin`` (each pair found from one cell only).

    With ``write`` False it counts into ``start[i + 1]``; with True it writes into ``out`` from
    ``start[i]``."""
    n = len(rad)
    for i in nb.prange(n):
        k = start[i] if write else 0
        for cz in range(lo[i, 2], hi[i, 2] + 1):
            for cy in range(lo[i, 1], hi[i, 1] + 1):
                for cx in range(lo[i, 0], hi[i, 0] + 1):
                    key = _key(cx, cy, cz)
                    b = _bucket(cx, cy, cz, mask)
                    for e in range(bucket_start[b], bucket_start[b + 1]):
                        if entry_key[e] != key:
                            continue
                        j = entry_bubble[e]
                        if j == i:
                            continue
                        # report the pair only from the lower corner of the boxes' intersection
                        if (cx != max(lo[i, 0], lo[j, 0]) or cy != max(lo[i, 1], lo[j, 1])
                                or cz != max(lo[i, 2], lo[j, 2])):
                            continue
                        dx = pos[i, 0] - pos[j, 0]
                        dy = pos[i, 1] - pos[j, 1]
                        dz = pos[i, 2] - pos[j, 2]
                        cut = rad[i] + rad[j] + skin
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if write:
                                out[k] = j
                            k += 1
        if not write:
            start[i + 1] = k


@kernel
def max_displacement_ratio(pos, ref, half_skin):
    """max_i |p_i - ref_i| / (skin / 2): the list is stale when this reaches 1."""
    n = len(pos)
    m = 0.0
    for i in nb.prange(n):
        dx = pos[i, 0] - ref[i, 0]
        dy = pos[i, 1] - ref[i, 1]
        dz = pos[i, 2] - ref[i, 2]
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
        entry_bubble = np.empty(total, np.int32)
        entry_key = np.empty(total, np.int64)
        _fill_table(lo, hi, mask, bucket_start, entry_bubble, entry_key)
        start = np.zeros(n + 1, np.int64)
        dummy = np.zeros(0, np.int32)
        _query(pos, rad, self.skin, lo, hi, mask, bucket_start, entry_bubble, entry_key,
               start, dummy, False)
        np.cumsum(start, out=start)
        index = np.empty(int(start[-1]), np.int32)
        _query(pos, rad, self.skin, lo, hi, mask, bucket_start, entry_bubble, entry_key,
               start, index, True)
        self.start, self.index = start, index
