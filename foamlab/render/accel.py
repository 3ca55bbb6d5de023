"""The uniform grid that finds the flattened spheres (foamlab/geometry/flatten.py, §4.6) along a ray
(3D-DDA), and the ray / flattened-sphere interval.

The grid (Amanatides and Woo 1987) stores, per cell, the spheres whose ball meets the cell.
The walk (``walk_ray`` in shading.py) visits the cells in ray order and tests each sphere the first
time it meets it, once a walk (a mailbox: the walk's number kept per sphere, so a sphere registered
in several cells the ray crosses is not tested again; 60 tests a ray through slide-3000's foam
instead of 113); a sphere the ray enters goes into the walk's sorted pending list then. Once a
cell is done every intersection before its exit is known: the first point of a sphere's interval,
``max(t0, tmin)``, lies inside the sphere, so the sphere is registered in the cell that holds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..geometry.flatten import FoamGeometry

#: a sphere's clip planes are kept when they cut it (s < r); this pads the test a little.
_REGISTER_PAD = 1e-7


# ------------------------------------------------------------------------------------ the grid

@dataclass
class Grid:
    """A uniform grid: ``origin`` (3,), cubic cells of edge ``cell``, ``dims`` (3,) cells;
    sphere ids of cell ``c`` (x fastest) are ``items[start[c]:start[c+1]]``."""

    origin: np.ndarray
    cell: float
    dims: np.ndarray
    start: np.ndarray
    items: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.start.nbytes + self.items.nbytes)

    def as_tuple(self):
        return (self.origin, np.array([self.cell, 1.0 / self.cell]), self.dims, self.start, self.items)


@njit(cache=True, _nrt=False)
def _cell_range(c, r, lo, inv, dims, a):
    i0 = int(math.floor((c[a] - r - lo[a]) * inv))
    i1 = int(math.floor((c[a] + r - lo[a]) * inv))
    return max(i0, 0), min(i1, dims[a] - 1)


@njit(cache=True, _nrt=False)
def _ball_meets_cell(c, r2, lo, h, ix, iy, iz, pad):
    """Squared distance from the centre to the cell box <= r^2 (padded)."""
    d2 = 0.0
    idx = (ix, iy, iz)
    for a in range(3):
        b0 = lo[a] + idx[a] * h - pad
        b1 = b0 + h + 2 * pad
        if c[a] < b0:
            d2 += (b0 - c[a]) ** 2
        elif c[a] > b1:
            d2 += (c[a] - b1) ** 2
    return d2 <= r2


@njit(cache=True, _nrt=False)
def _fill_grid(centers, radii, lo, h, dims, start, items, count_only):
    inv = 1.0 / h
    nx, ny = dims[0], dims[1]
    pad = h * _REGISTER_PAD * 10.0
    for i in range(len(radii)):
        c = centers[i]
        r = radii[i] * (1.0 + _REGISTER_PAD) + pad
        x0, x1 = _cell_range(c, r, lo, inv, dims, 0)
        y0, y1 = _cell_range(c, r, lo, inv, dims, 1)
        z0, z1 = _cell_range(c, r, lo, inv, dims, 2)
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    if _ball_meets_cell(c, r * r, lo, h, ix, iy, iz, pad):
                        cid = ix + nx * (iy + ny * iz)
                        if count_only:
                            start[cid + 1] += 1
                        else:
                            items[start[cid]] = i
                            start[cid] += 1


def build_grid(geo: FoamGeometry, cells_per_sphere: float = 1.0) -> Grid:
    """A uniform grid over the spheres' bounding box with cubic cells of edge about one mean bubble
    diameter (about ``cells_per_sphere`` cells per sphere in dense foam), capped at 256 per axis."""
    n = geo.count
    if n == 0:
        return Grid(np.zeros(3), 1.0, np.ones(3, dtype=np.int64), np.zeros(2, dtype=np.int64),
                    np.zeros(0, dtype=np.int64))
    lo = np.min(geo.centers - geo.radii[:, None], axis=0)
    hi = np.max(geo.centers + geo.radii[:, None], axis=0)
    ext = hi - lo
    pad = 1e-6 * max(float(np.max(ext)), 1e-12)
    lo, hi = lo - pad, hi + pad
    ext = hi - lo
    h = 2.0 * float(np.mean(geo.radii)) / cells_per_sphere ** (1.0 / 3.0)
    h = max(h, float(np.max(ext)) / 256.0)
    while np.prod(np.ceil(ext / h)) > 8_000_000:
        h *= 1.25
    dims = np.maximum(1, np.ceil(ext / h)).astype(np.int64)
    ncell = int(np.prod(dims))
    start = np.zeros(ncell + 1, dtype=np.int64)
    items = np.zeros(0, dtype=np.int64)
    _fill_grid(geo.centers, geo.radii, lo, h, dims, start, items, True)
    start = np.cumsum(start)
    items = np.zeros(int(start[-1]), dtype=np.int64)
    fill = start.copy()
    _fill_grid(geo.centers, geo.radii, lo, h, dims, fill, items, False)
    return Grid(lo, h, dims, start, items)


# ------------------------------------------------------------------------ ray / flattened sphere

# compiled into its one caller, walk_ray's sphere test (60 a ray), rather than called with five array
# descriptors as arguments: 0.905 x paper mode's frame, 0.874 x path mode's (docs/render.md)
@njit(cache=True, _nrt=False, inline="always")
def clipped_interval(ox, oy, oz, dx, dy, dz, i, centers, radii, clip_start, clip_planes, out):
    """The interval ``[t0, t1]`` where the unit ray ``o + t d`` is inside flattened sphere ``i``.

    Sphere: ``t = -b -+ sqrt(b^2 - |o - c|^2 + r^2)``, ``b = (o - c) . d``; each clip plane
    ``m . p >= o_k`` moves ``t0`` up (ray entering the free side, ``m . d > 0``) or ``t1`` down.
    Writes ``out = [t0, t1, n0x, n0y, n0z, n1x, n1y, n1z]`` (outward normals at entry and exit:
    the sphere's ``(p - c)/r`` or a clip face's ``-m``); returns False when the ray misses.
    """
    cx = ox - centers[i, 0]
    cy = oy - centers[i, 1]
    cz = oz - centers[i, 2]
    r = radii[i]
    b = cx * dx + cy * dy + cz * dz
    disc = b * b - (cx * cx + cy * cy + cz * cz - r * r)
    if disc <= 0.0:
        return False
    sq = math.sqrt(disc)
    t0 = -b - sq
    t1 = -b + sq
    inv = 1.0 / r
    n0x = (cx + t0 * dx) * inv
    n0y = (cy + t0 * dy) * inv
    n0z = (cz + t0 * dz) * inv
    n1x = (cx + t1 * dx) * inv
    n1y = (cy + t1 * dy) * inv
    n1z = (cz + t1 * dz) * inv
    for k in range(clip_start[i], clip_start[i + 1]):
        mx = clip_planes[k, 0]
        my = clip_planes[k, 1]
        mz = clip_planes[k, 2]
        den = mx * dx + my * dy + mz * dz
        dist = mx * ox + my * oy + mz * oz - clip_planes[k, 3]
        if abs(den) < 1e-15:
            if dist < 0.0:
                return False
            continue
        tp = -dist / den
        if den > 0.0:
            if tp > t0:
                t0 = tp
                n0x, n0y, n0z = -mx, -my, -mz
        elif tp < t1:
            t1 = tp
            n1x, n1y, n1z = -mx, -my, -mz
        if t0 >= t1:
            return False
    out[0] = t0
    out[1] = t1
    out[2] = n0x
    out[3] = n0y
    out[4] = n0z
    out[5] = n1x
    out[6] = n1y
    out[7] = n1z
    return True


@njit(cache=True, _nrt=False)
def ray_box(ox, oy, oz, dx, dy, dz, lo, dims, h):
    """Slab test: (t_enter, t_exit) of the ray with the grid's box ``[lo, lo + dims h]``;
    t_enter > t_exit on a miss."""
    t_in = -np.inf
    t_out = np.inf
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    for a in range(3):
        if d[a] != 0.0:
            inv = 1.0 / d[a]
            ta = (lo[a] - o[a]) * inv
            tb = (lo[a] + dims[a] * h - o[a]) * inv
            if ta > tb:
                ta, tb = tb, ta
            t_in = max(t_in, ta)
            t_out = min(t_out, tb)
        elif o[a] < lo[a] or o[a] > lo[a] + dims[a] * h:
            return 1.0, -1.0
    return t_in, t_out
