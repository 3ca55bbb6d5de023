"""Flattened foam spheres (§4.6): what the renderer intersects, the same clipping the exact film
geometry (films.py) applies.

§4.6: "The spheres are flattened at the intersection with scene objects." Each bubble sphere is
clipped by the free space of every object it cuts (docs/model.md: bubble i touches surface k when
the signed distance ``s_k < r_i``):

- a plane or a container face ``m . p >= o`` clips it by exactly that half-space;
- a sphere obstacle (centre c, radius R) clips it by the obstacle's tangent plane at the point
  closest to the bubble centre, ``m = (p_i - c) / |p_i - c|``, ``m . p >= m . c + R``: a flat
  face, as the paper says, and a convex cut, so every flattened bubble stays convex and a ray
  meets it in one interval ``[t0, t1]``.

A bubble that lies wholly outside the free space (``s_k <= -r_i`` for some surface) is dropped.

``clip`` adds half-spaces that clip every sphere the same way without being scene objects: the
periodic faces of a tile (foamlab/geometry/tile.py), for the picture only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Box, Convex, Plane, Prism, Sphere
from .surfaces import compile_surfaces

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
    one rule for moving objects lives in :meth:`foamlab.geometry.surfaces.Surfaces.at`)."""
    return compile_surfaces([obj], 1.0, 0.0).at(time)


def sphere_obstacle_at(obj: Sphere, time: float) -> tuple[np.ndarray, float]:
    g = compile_surfaces([obj], 1.0, 0.0).at(time)[0]
    return g[:3].copy(), float(g[3])


def flatten_spheres(scene, positions: np.ndarray, radii: np.ndarray, time: float,
                    clip: np.ndarray | None = None) -> FoamGeometry:
    """§4.6: clip every sphere by the free space of the objects it cuts (see the module docstring),
    and by the half-spaces ``clip`` (K, 4) rows ``[m, o]`` (unit m, free side ``m . p >= o``) when
    given, as if they were planes."""
    p = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.ascontiguousarray(radii, dtype=np.float64).reshape(-1)
    n = len(r)
    keep = np.ones(n, dtype=bool)
    rows: list[list[np.ndarray]] = [[] for _ in range(n)]
    for obj in scene.simulated_objects():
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
    if clip is not None and len(clip):
        h = np.ascontiguousarray(clip, dtype=np.float64).reshape(-1, 4)
        s = p @ h[:, :3].T - h[:, 3]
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
