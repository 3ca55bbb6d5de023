"""Triangle meshes for the 3D view: the bubble template, the scene objects, and bubble colours.

Drawing only; the objects as surfaces live in foamlab/geometry/surfaces.py. A plane is a large quad,
a sphere obstacle an icosphere, and every container (box, prism, convex) is built the same way from
its half-spaces ``m . p >= o``: their intersection's corners (scipy's HalfspaceIntersection), then the
convex hull of those corners.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

from ..scene import Plane, Sphere


def sphere_template(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere (vertices float32, faces uint32): 0 -> 20 faces, 1 -> 80, 2 -> 320."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


def scene_extent(scene, state=None) -> tuple[np.ndarray, float]:
    """A centre and a size that cover the bubbles, sources and bounded objects (for plane quads)."""
    pts = []
    if state is not None and state.count:
        pts += [state.positions.min(0), state.positions.max(0)]
    ini = scene.foam.initial
    if ini.box is not None:
        pts += [np.array(b, float) for b in ini.box]
    for s in scene.foam.sources:
        pts += [np.array(b, float) for b in s.box]
    for o in scene.objects:
        if isinstance(o, Sphere):
            c = np.array(o.center, float)
            pts += [c - o.radius, c + o.radius]
        elif not isinstance(o, Plane):
            v = container_vertices(o.halfspaces())
            if len(v):
                pts += [v.min(0), v.max(0)]
    if not pts:
        return np.zeros(3), 1.0
    p = np.array(pts)
    lo, hi = p.min(0), p.max(0)
    return (lo + hi) / 2, float(max(np.max(hi - lo), 1e-6))


def plane_mesh(point, normal, center, size) -> trimesh.Trimesh:
    """A square of side ``size`` in the plane, centred on ``center``'s projection onto it."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    q = np.asarray(point, float)
    c = np.asarray(center, float)
    c = c - np.dot(c - q, n) * n
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    h = size / 2
    v = np.array([c - h * a - h * b, c + h * a - h * b, c + h * a + h * b, c - h * a + h * b])
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def container_vertices(h: np.ndarray) -> np.ndarray:
    """Corners of ``{p : m . p >= o}`` for rows ``[m, o]`` (empty when the region has no interior)."""
    h = np.asarray(h, float)
    A, b = -h[:, :3], -h[:, 3]  # A p <= b
    norms = np.linalg.norm(A, axis=1)
    # Chebyshev centre: an interior point the intersection needs.
    res = linprog(np.r_[0, 0, 0, -1.0], A_ub=np.c_[A, norms], b_ub=b,
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status != 0 or res.x[3] <= 1e-12:
        return np.zeros((0, 3))
    # scipy's convention: rows [A, -b] with A x + (-b) <= 0.
    hs = HalfspaceIntersection(np.c_[A, -b], res.x[:3])
    return np.asarray(hs.intersections)


def container_mesh(h: np.ndarray) -> trimesh.Trimesh | None:
    v = container_vertices(h)
    if len(v) < 4:
        return None
    hull = ConvexHull(v)
    faces = hull.simplices.copy()
    # Wind every triangle so its normal points outwards (away from the centroid).
    tri = v[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, tri[:, 0] - v.mean(0)) < 0
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(v, faces, process=True)


def object_mesh(obj, center, size) -> trimesh.Trimesh | None:
    """The mesh of one scene object at its preset position (None when it cannot be drawn)."""
    if isinstance(obj, Plane):
        return plane_mesh(obj.point, obj.normal, center, size)
    if isinstance(obj, Sphere):
        m = trimesh.creation.icosphere(subdivisions=3, radius=obj.radius)
        m.apply_translation(obj.center)
        return m
    return container_mesh(obj.halfspaces())


# ------------------------------------------------------------------------------------ colours

# Viridis, sampled at 9 points: perceptually even, readable on light and dark backgrounds.
_VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], float)


def colormap(t: np.ndarray) -> np.ndarray:
    """Values in [0, 1] -> (N, 3) uint8 viridis colours (values outside are clipped)."""
    t = np.clip(np.nan_to_num(np.asarray(t, float)), 0.0, 1.0)
    x = np.linspace(0, 1, len(_VIRIDIS))
    out = np.stack([np.interp(t, x, _VIRIDIS[:, c]) for c in range(3)], axis=-1)
    return out.astype(np.uint8)


def bubble_colors(mode: str, radii: np.ndarray, velocities: np.ndarray, scale: float) -> np.ndarray:
    """Colour by ``"size"`` (radius / ``scale``) or by ``"speed"`` (|v| / ``scale``)."""
    if mode == "speed":
        return colormap(np.linalg.norm(velocities, axis=1) / scale)
    return colormap(radii / scale)
