"""Flattened foam spheres (§4.6) and the uniform grid that finds them along a ray (3D-DDA).

§4.6: "The spheres are flattened at the intersection with scene objects." Each bubble sphere is
clipped by the free space of every object it cuts (docs/model.md: bubble i touches surface k when
the signed distance ``s_k < r_i``):

- a plane or a container face ``m . p >= o`` clips it by exactly that half-space;
- a sphere obstacle (centre c, radius R) clips it by the obstacle's tangent plane at the point
  closest to the bubble centre, ``m = (p_i - c) / |p_i - c|``, ``m . p >= m . c + R``: a flat
  face, as the paper says, and a convex cut, so every flattened bubble stays convex and a ray
  meets it in one interval ``[t0, t1]``.

A bubble that lies wholly outside the free space (``s_k <= -r_i`` for some surface) is dropped.

The grid (Amanatides and Woo 1987) stores, per cell, the spheres whose ball meets the cell.
``grid_walk`` in shading.py visits the cells in ray order and *claims* each sphere in the one cell
whose t-range holds ``max(t0, tmin)``, the first point of its interval on the ray: every sphere is
claimed exactly once, with no per-ray mailbox, and once a cell is done every intersection before
its exit is known (the point lies inside the sphere, so the sphere is registered in that cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..scene import Box, Convex, Plane, Prism, Sphere
from ..sim.objects import compile_surfaces

#: a sphere's clip planes are kept when they cut it (s < r); this pads the test a little.
_REGISTER_PAD = 1e-7


@dataclass
class FoamGeometry:
    """The flattened spheres of one frame: centres, radii and per-sphere clip planes (CSR).

    ``clip_planes[clip_start[i]:clip_start[i+1]]`` are rows ``[mx, my, mz, o]``: sphere ``i`` keeps
    the part with ``m . p >= o``. ``index[i]`` is the row of the sphere in the state it came from.
    """

    centers: np.ndarray
    radii: np.ndarray
    clip_start: np.ndarray
    clip_planes: np.ndarray
    index: np.ndarray

    @property
    def count(self) -> int:
        return len(self.radii)


def object_halfspaces(obj, time: float) -> np.ndarray:
    """(K, 4) free-side half-spaces of a plane or container at ``time`` (moved by velocity * t; the
    one rule for moving objects lives in :meth:`foamlab.sim.objects.Surfaces.at`)."""
    return compile_surfaces([obj], 1.0, 0.0).at(time)


def sphere_obstacle_at(obj: Sphere, time: float) -> tuple[np.ndarray, float]:
    g = compile_surfaces([obj], 1.0, 0.0).at(time)[0]
    return g[:3].copy(), float(g[3])


def flatten_spheres(scene, positions: np.ndarray, radii: np.ndarray, time: float) -> FoamGeometry:
    """§4.6: clip every sphere by the free space of the objects it cuts (see the module docstring)."""
    p = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    n = len(r)
    keep = np.ones(n, dtype=bool)
    rows: list[list[np.ndarray]] = [[] for _ in range(n)]
    for obj in scene.objects:
        if isinstance(obj, Sphere):
            c, R = sphere_obstacle_at(obj, time)
            v = p - c
            dist = np.linalg.norm(v, axis=1)
            s = dist - R
            keep &= s > -r
            cut = np.nonzero((s < r) & keep)[0]
            for i in cut:
                m = v[i] / dist[i] if dist[i] > 0 else np.array([0.0, 0.0, 1.0])
                rows[i].append(np.array([m[0], m[1], m[2], float(m @ c) + R]))
        elif isinstance(obj, (Plane, Box, Prism, Convex)):
            h = object_halfspaces(obj, time)
            s = p @ h[:, :3].T - h[:, 3]  # (n, K) signed distances
            keep &= np.all(s > -r[:, None], axis=1)
            ii, kk = np.nonzero((s < r[:, None]) & keep[:, None])
            for i, k in zip(ii, kk):
                rows[i].append(h[k])
    idx = np.nonzero(keep)[0]
    counts = np.array([len(rows[i]) for i in idx], dtype=np.int64)
    start = np.zeros(len(idx) + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    planes = np.zeros((int(start[-1]), 4), dtype=np.float64)
    j = 0
    for i in idx:
        for row in rows[i]:
            planes[j] = row
            j += 1
    return FoamGeometry(np.ascontiguousarray(p[idx]), np.ascontiguousarray(r[idx]), start, planes,
                        idx.astype(np.int64))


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

@njit(cache=True, _nrt=False)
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
