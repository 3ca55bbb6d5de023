"""Triangle meshes of the exact film geometry (:meth:`foamlab.geometry.FoamFilms.mesh`).

- ``outer``: each bubble's sphere tessellated (an icosphere fine enough for ``resolution``
  segments on a great circle) and cut by the plane of every cap that bounds its outer film; the
  cut's new vertices are put back on the sphere. Vertex normals are the sphere's.
- ``film``: the film's convex polygon (its disc as a ``resolution``-gon cut by the radical lines and
  object planes), fanned from its centroid; a sphere obstacle's hole is removed triangle by
  triangle after two subdivisions. Normals: the plane's (from bubble i towards j).
- ``border``: a closed tube of ``border_sides`` sides along every Plateau border and contact line
  (straight segments and sampled arcs), capped at both ends. Normals: radial, the caps' along the
  tube.

The result is a ``trimesh.Trimesh`` triangle soup (no vertex is shared between pieces, so each
piece keeps its own normals) with ``face_attributes["kind"]`` indexing ``MESH_KINDS``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .films import MESH_KINDS, Arc, default_plateau_width


@nb.njit(cache=True)
def clip_triangles(tris, planes):
    """Cut triangles (T, 3, 3) by half-spaces ``planes`` (P, 4) rows ``q, c``, keeping
    ``q . x <= c``; returns the kept pieces fanned into triangles (K, 3, 3)."""
    T = tris.shape[0]
    P = planes.shape[0]
    cap = 3 + P
    out = np.empty((T * (1 + P), 3, 3))
    k = 0
    poly = np.empty((cap + 1, 3))
    nxt = np.empty((cap + 1, 3))
    for t in range(T):
        m = 3
        for a in range(3):
            for c in range(3):
                poly[a, c] = tris[t, a, c]
        for pl in range(P):
            if m == 0:
                break
            qx, qy, qz, cc = planes[pl, 0], planes[pl, 1], planes[pl, 2], planes[pl, 3]
            n2 = 0
            for a in range(m):
                b = (a + 1) % m
                da = qx * poly[a, 0] + qy * poly[a, 1] + qz * poly[a, 2] - cc
                db = qx * poly[b, 0] + qy * poly[b, 1] + qz * poly[b, 2] - cc
                if da <= 0.0:
                    for c in range(3):
                        nxt[n2, c] = poly[a, c]
                    n2 += 1
                if (da <= 0.0) != (db <= 0.0):
                    s = da / (da - db)
                    for c in range(3):
                        nxt[n2, c] = poly[a, c] + s * (poly[b, c] - poly[a, c])
                    n2 += 1
            m = n2
            for a in range(m):
                for c in range(3):
                    poly[a, c] = nxt[a, c]
        for a in range(1, m - 1):
            for c in range(3):
                out[k, 0, c] = poly[0, c]
                out[k, 1, c] = poly[a, c]
                out[k, 2, c] = poly[a + 1, c]
            k += 1
    return out[:k]


def _icosphere(resolution: int):
    import trimesh

    # an icosahedron's edge spans 1.107 rad; each subdivision halves it
    sub = max(1, int(math.ceil(math.log2(1.1071 / (2 * math.pi / max(resolution, 3))))))
    ico = trimesh.creation.icosphere(subdivisions=min(sub, 6))
    return np.ascontiguousarray(ico.vertices[ico.faces], dtype=np.float64)


def _outer(films, resolution):
    template = _icosphere(resolution)
    tris, norms = [], []
    for i, entry in enumerate(films._caps):
        if entry is None:
            continue
        caps, _ = entry
        caps = caps[caps[:, 3] < 1.0] if len(caps) else np.zeros((0, 4))
        if len(caps) and np.any(caps[:, 3] <= -1.0):
            continue
        pieces = clip_triangles(template, np.ascontiguousarray(caps)) if len(caps) else template
        if not len(pieces):
            continue
        u = pieces / np.linalg.norm(pieces, axis=2, keepdims=True)
        tris.append(films.positions[i] + films.radii[i] * u)
        norms.append(u)
    return tris, norms


def _clip_polygon_2d(poly, nx, ny, h):
    out = []
    m = len(poly)
    for a in range(m):
        pa, pb = poly[a], poly[(a + 1) % m]
        da = nx * pa[0] + ny * pa[1] - h
        db = nx * pb[0] + ny * pb[1] - h
        if da <= 0:
            out.append(pa)
        if (da <= 0) != (db <= 0):
            s = da / (da - db)
            out.append((pa[0] + s * (pb[0] - pa[0]), pa[1] + s * (pb[1] - pa[1])))
    return out


def _subdivide(tri2):
    """Each 2D triangle (T, 3, 2) into four."""
    a, b, c = tri2[:, 0], tri2[:, 1], tri2[:, 2]
    ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
    return np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def _films(films, resolution):
    tris, norms = [], []
    n_side = max(int(resolution), 8)
    ang = np.linspace(0, 2 * np.pi, n_side, endpoint=False)
    for i, j, m, e1, e2, a, lines, _tags, holes in films._films:
        poly = [(a * math.cos(t), a * math.sin(t)) for t in ang]
        for nx, ny, h in lines:
            poly = _clip_polygon_2d(poly, nx, ny, h)
            if len(poly) < 3:
                break
        if len(poly) < 3:
            continue
        P = np.array(poly)
        c = P.mean(axis=0)
        tri2 = np.stack([np.repeat(c[None], len(P), 0), P, np.roll(P, -1, axis=0)], axis=1)
        if holes:
            tri2 = _subdivide(_subdivide(tri2))
            cen = tri2.mean(axis=1)
            keep = np.ones(len(tri2), bool)
            for cx, cy, rho in holes:
                keep &= (cen[:, 0] - cx) ** 2 + (cen[:, 1] - cy) ** 2 >= rho * rho
            tri2 = tri2[keep]
        if not len(tri2):
            continue
        t3 = m + tri2[..., :1] * e1 + tri2[..., 1:] * e2
        tris.append(t3)
        nrm = np.cross(e1, e2)
        norms.append(np.broadcast_to(nrm, t3.shape))
    return tris, norms


def _polylines(films, resolution):
    """The border curves as point lists: the triple segments, the rims and the contact lines."""
    step = 2 * math.pi / max(int(resolution), 3)
    out = []

    def add(piece):
        if isinstance(piece, Arc):
            out.append(piece.points(max(2, int(math.ceil(abs(piece.t1 - piece.t0) / step)))))
        else:
            out.append(np.asarray(piece))
    for segs in films.triple_segments.values():
        add(segs[0])
    for arcs in films.rims.values():
        for arc in arcs:
            add(arc)
    for _kind, _ids, piece in films.walls:
        add(piece)
    return out


def _tubes(pts, radius, sides):
    """Triangles (K, 3, 3) and vertex normals of closed tubes along ``pts`` (B, n, 3): B polylines
    of n points each, framed by parallel transport, capped at both ends."""
    B, n, _ = pts.shape
    d = np.diff(pts, axis=1)
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    tang = np.empty_like(pts)
    tang[:, 0], tang[:, -1] = d[:, 0], d[:, -1]
    if n > 2:
        mid = d[:, :-1] + d[:, 1:]
        ln = np.linalg.norm(mid, axis=2, keepdims=True)
        tang[:, 1:-1] = np.where(ln > 1e-12, mid / np.maximum(ln, 1e-300), d[:, :-1])
    ref = np.where(np.abs(tang[:, :1, 0:1]) < 0.9, [[[1.0, 0.0, 0.0]]], [[[0.0, 1.0, 0.0]]])[:, 0]
    N = np.empty_like(pts)
    v = np.cross(tang[:, 0], ref)
    for k in range(n):  # parallel transport of the frame
        v = v - np.sum(v * tang[:, k], axis=1, keepdims=True) * tang[:, k]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        N[:, k] = v
    Bn = np.cross(tang, N)
    phi = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    dirs = np.cos(phi)[None, None, :, None] * N[:, :, None] + np.sin(phi)[None, None, :, None] * Bn[:, :, None]
    ring = pts[:, :, None] + radius * dirs  # (B, n, s, 3)
    a0, a1 = ring[:, :-1], np.roll(ring[:, :-1], -1, axis=2)
    b0, b1 = ring[:, 1:], np.roll(ring[:, 1:], -1, axis=2)
    n0, n1 = dirs[:, :-1], np.roll(dirs[:, :-1], -1, axis=2)
    m0, m1 = dirs[:, 1:], np.roll(dirs[:, 1:], -1, axis=2)
    tri = [np.stack([a0, a1, b1], 3).reshape(-1, 3, 3), np.stack([a0, b1, b0], 3).reshape(-1, 3, 3)]
    nrm = [np.stack([n0, n1, m1], 3).reshape(-1, 3, 3), np.stack([n0, m1, m0], 3).reshape(-1, 3, 3)]
    for end, sign in ((0, -1.0), (n - 1, 1.0)):
        r0 = ring[:, end]
        r1 = np.roll(r0, -1, axis=1)
        c = np.broadcast_to(pts[:, end, None], r0.shape)
        t = np.stack([c, r1, r0] if sign < 0 else [c, r0, r1], axis=2).reshape(-1, 3, 3)
        tri.append(t)
        nrm.append(np.broadcast_to(sign * tang[:, end, None, None], (B, sides, 3, 3)).reshape(-1, 3, 3))
    return np.concatenate(tri), np.concatenate(nrm)


def _borders(films, width, resolution, sides):
    tris, norms = [], []
    if not width > 0:
        return tris, norms
    groups: dict = {}
    for pts in _polylines(films, resolution):
        pts = np.asarray(pts, float)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12 * width])
        pts = pts[keep]
        if len(pts) >= 2:
            groups.setdefault(len(pts), []).append(pts)
    for _n, group in sorted(groups.items()):
        t, nrm = _tubes(np.array(group), width / 2, sides)
        tris.append(t)
        norms.append(nrm)
    return tris, norms


def build(films, kinds=MESH_KINDS, border_width=None, resolution=32, border_sides=8):
    import trimesh

    kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    for k in kinds:
        if k not in MESH_KINDS:
            raise ValueError(f"kinds: unknown kind {k!r}; allowed: {', '.join(MESH_KINDS)}")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 3 <= resolution <= 4096:
        raise ValueError(f"resolution: must be an integer from 3 to 4096, got {resolution!r}")
    if isinstance(border_sides, bool) or not isinstance(border_sides, (int, np.integer)) or not 3 <= border_sides <= 256:
        raise ValueError(f"border_sides: must be an integer from 3 to 256, got {border_sides!r}")
    if border_width is None:
        border_width = default_plateau_width(films.radii)
    elif isinstance(border_width, bool) or not isinstance(border_width, (int, float)) or not (
            math.isfinite(border_width) and border_width >= 0):
        raise ValueError(f"border_width: must be a finite number >= 0, got {border_width!r}")
    parts = {"outer": lambda: _outer(films, resolution), "film": lambda: _films(films, resolution),
             "border": lambda: _borders(films, float(border_width), resolution, border_sides)}
    tris, norms, labels = [], [], []
    for k in kinds:
        t, nrm = parts[k]()
        if t:
            t = np.concatenate(t)
            tris.append(t)
            norms.append(np.concatenate(nrm))
            labels.append(np.full(len(t), MESH_KINDS.index(k), dtype=np.int64))
    if tris:
        T = np.concatenate(tris)
        Nv = np.concatenate(norms).reshape(-1, 3)
        L = np.concatenate(labels)
    else:
        T, Nv, L = np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0, np.int64)
    V = T.reshape(-1, 3)
    F = np.arange(len(V), dtype=np.int64).reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices=V, faces=F, vertex_normals=Nv if len(V) else None, process=False,
                           validate=False)
    mesh.face_attributes["kind"] = L
    mesh.metadata["kinds"] = MESH_KINDS
    mesh.metadata["border_width"] = float(border_width)
    return mesh
