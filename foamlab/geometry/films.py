"""The exact film geometry of a sphere foam: the power (Laguerre) diagram of the bubbles restricted
to their union, clipped by the scene's objects.

The paper (§4) models bubbles as spheres that overlap where they touch; §5 guesses films and Plateau
borders from the order in which a ray meets those spheres. Under the same assumption the foam's
structure is defined exactly (Busaryev et al. 2012 build their films the same way):

- the **power** of a point ``x`` with respect to bubble i is ``pow_i(x) = |x - p_i|^2 - r_i^2``
  (negative inside the ball); each point of the foam belongs to the bubble of least power;
- a **separating film** between bubbles i and j is the set of points where ``pow_i = pow_j <=
  pow_k`` for every other k, inside ball i: a convex piece of the radical plane of i and j, the disc
  ``D_ij`` (where the two spheres cross) cut by the radical lines with the common neighbours;
- the **outer film** of bubble i is the part of sphere i covered by no other ball: the sphere minus
  the caps the other balls cut from it (on sphere i, ``pow_i = 0``, so "in no other ball" is "in the
  power cell of i");
- **Plateau borders** run where three films meet: along the power-diagram edges inside the union
  (``triple_length``: the line where three radical planes meet, inside the three balls) and where a
  separating film meets the outer surface (``rim_length``: arcs of the circles ``D_ij`` is bounded by).

Objects clip the foam as the renderer's §4.6 flattening does: a plane or a container face keeps the
bubbles on its free side ``m . x >= o``; a sphere obstacle keeps them outside its ball (the renderer
approximates that cut by the tangent plane at the point nearest the bubble; here it is exact). A
bubble wholly outside the free space, or wholly inside another bubble, owns no point of the foam
and contributes nothing. Where films and outer films meet an object there are contact lines
(``wall_length``).

A periodic scene (docs/model.md "Periodic boxes") is taken as the renderer draws it (render key
``periodic_view``, foamlab/geometry/tile.py): by default one box of the infinite foam, its bubbles
and their images cut at the box's periodic faces. The faces clip like planes, but they are cuts,
not walls: where a film or an outer film meets one there is no contact line, and each bubble's part
of a face (the face inside its ball and its power cell) is a flat film of its own, a *cut face*
(``cut_area``; in the mesh with the films), so the tile is closed as the renderer's is.

Every area and length is computed in closed form from the boundary curves (segments and circle
arcs), with no meshing: a film's area by Green's theorem over its boundary in its plane, an outer
film's by integrating the 1-form ``(1 - cos theta) d phi`` (whose exterior derivative is the area
form of the unit sphere, singular only at one pole chosen inside a covering ball) over the arcs that
bound it. Each boundary curve is split at its crossings with every other curve; a piece is kept
when its midpoint satisfies every other constraint, which makes the construction independent of the
region's topology (holes, several pieces). :meth:`FoamFilms.mesh` triangulates the same geometry.

Cost: one k-d tree query for overlapping pairs, then per film work in the number of common
neighbours (squared, about 5-10 in a foam), per bubble in the number of its caps (squared): linear
in N for a foam of bounded coordination.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import PresetError

MESH_KINDS = ("outer", "film", "border")

# relative tolerance for "on the allowed side" tests at piece midpoints (scaled by the bubble size)
_TOL = 1e-12


def default_plateau_width(radii) -> float:
    """The renderer's default Plateau border width ``w`` (§5): half the mean bubble radius."""
    r = np.asarray(radii, float)
    return 0.5 * float(np.mean(r)) if len(r) else 0.0


# ------------------------------------------------------------------------------ the result

@dataclass
class Arc:
    """A circle arc in 3D: ``center + radius (cos t e1 + sin t e2)`` for t from ``t0`` to ``t1``
    (``t1 < t0`` runs clockwise about ``e1 x e2``)."""

    center: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    radius: float
    t0: float
    t1: float

    @property
    def length(self) -> float:
        return abs(self.t1 - self.t0) * self.radius

    def points(self, n: int) -> np.ndarray:
        t = np.linspace(self.t0, self.t1, max(int(n), 1) + 1)
        return self.center + self.radius * (np.cos(t)[:, None] * self.e1 + np.sin(t)[:, None] * self.e2)


@dataclass
class FoamFilms:
    """The films of one foam state (see the module docstring). Rows refer to the state's order.

    ``pairs`` (M, 2) bubble rows of each separating film (``i < j``), ``film_area`` (M,),
    ``outer_area`` (N,), ``triple_length`` / ``rim_length`` / ``wall_length`` (floats) and
    ``border_length = triple_length + rim_length``, the total length of the Plateau borders.
    ``triple_segments`` maps a sorted bubble triple to its border segments ((2, 3) arrays),
    ``rims`` maps a film's pair to its boundary arcs on the outer surface; ``walls`` lists the
    contact lines with objects (segments and arcs).

    For a periodic scene's tile the rows are the tile's spheres (``positions``, ``radii``; images
    included), ``index`` the state row each is a copy of, and ``cut_area`` (rows) the area of each
    sphere's cut faces (module docstring); without a tile ``index`` is ``0 .. N-1`` and
    ``cut_area`` zeros."""

    positions: np.ndarray
    radii: np.ndarray
    pairs: np.ndarray
    film_area: np.ndarray
    outer_area: np.ndarray
    triple_length: float
    rim_length: float
    wall_length: float
    triple_segments: dict = field(default_factory=dict)
    rims: dict = field(default_factory=dict)
    walls: list = field(default_factory=list)
    cut_area: np.ndarray | None = None
    index: np.ndarray | None = None
    # internals the mesh needs
    _films: list = field(default_factory=list, repr=False)
    _caps: list = field(default_factory=list, repr=False)

    @property
    def border_length(self) -> float:
        return self.triple_length + self.rim_length

    @property
    def count(self) -> int:
        return len(self.radii)

    def mesh(self, kinds=MESH_KINDS, border_width=None, resolution: int = 32, border_sides: int = 8):
        """A ``trimesh.Trimesh`` of the chosen ``kinds`` (``outer``, ``film``, ``border``), with
        ``face_attributes["kind"]`` indexing :data:`MESH_KINDS`.

        ``resolution``: segments on a full circle (arcs, film rims and the sphere tessellation follow
        it). Outer films are the bubble spheres tessellated and cut exactly by the planes that bound
        them (every cap's circle lies in a plane); separating films are their convex polygons
        (a sphere obstacle's hole removed triangle by triangle); Plateau borders (the triple
        segments, the rims and the contact lines with objects) are closed tubes of diameter
        ``border_width`` (default: :func:`default_plateau_width`, the render section's default
        ``plateau_width``) with ``border_sides`` sides."""
        from . import mesh

        return mesh.build(self, kinds, border_width, resolution, border_sides)


# ------------------------------------------------------------------------------ input

def _check_state(state):
    p = np.asarray(getattr(state, "positions", None), dtype=np.float64)
    r = np.asarray(getattr(state, "radii", None), dtype=np.float64)
    if p.ndim != 2 or (p.size and p.shape[1] != 3) or r.ndim != 1 or len(r) != len(p):
        raise PresetError("state", f"positions must be (N, 3) and radii (N,), got {p.shape} and {r.shape}")
    p = p.reshape(-1, 3)
    if not np.all(np.isfinite(p)):
        bad = int(np.nonzero(~np.all(np.isfinite(p), axis=1))[0][0])
        raise PresetError(f"state.positions[{bad}]", "must be finite numbers")
    if not np.all(np.isfinite(r) & (r > 0)):
        bad = int(np.nonzero(~(np.isfinite(r) & (r > 0)))[0][0])
        raise PresetError(f"state.radii[{bad}]", f"must be a finite number > 0, got {r[bad]}")
    return np.ascontiguousarray(p), np.ascontiguousarray(r)


def _object_constraints(scene, time):
    """(half-spaces (H, 4) rows m, o with free side m . x >= o (unit m), obstacles (S, 4) c, R)."""
    if scene is None or not scene.simulated_objects():
        return np.zeros((0, 4)), np.zeros((0, 4))
    from .surfaces import HALFSPACE, compile_surfaces

    s = compile_surfaces(scene.simulated_objects(), 1.0, 0.0)
    g = np.asarray(s.at(float(time)), float)
    hs = g[s.kind == HALFSPACE].copy()
    if len(hs):
        norm = np.linalg.norm(hs[:, :3], axis=1)
        hs /= norm[:, None]
    return hs, g[s.kind != HALFSPACE].copy()


# ------------------------------------------------------------------------------ small geometry

def _cross(a, b):
    """The cross product of two 3-vectors (np.cross costs ~20 us a call on small arrays)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def basis(e):
    """Two unit vectors completing the unit vector ``e`` to a right-handed frame (e1, e2, e)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(e[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _cross(e, a)
    e1 /= math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    return e1, _cross(e, e1)


def _angle(x, y):
    return math.atan2(y, x) % (2 * math.pi)


def _tri_area(a, b, c):
    """Signed area of the geodesic triangle a, b, c on the unit sphere (Van Oosterom and Strackee
    1983): positive when a, b, c run counter-clockwise seen from outside."""
    num = float(np.dot(a, _cross(b, c)))
    den = 1.0 + float(np.dot(a, b) + np.dot(b, c) + np.dot(c, a))
    return 2.0 * math.atan2(num, den)


def _circle_line_params(cx, cy, rho, n, h):
    """Angles on the circle (centre c, radius rho) where it crosses the line n . x = h (|n| = 1)."""
    d = h - (n[0] * cx + n[1] * cy)
    if abs(d) >= rho:
        return []
    base = math.atan2(n[1], n[0])
    w = math.acos(d / rho)
    return [(base + w) % (2 * math.pi), (base - w) % (2 * math.pi)]


def _circle_circle_params(c1, r1, c2, r2):
    """Angles on circle 1 where it crosses circle 2 (2D)."""
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    d = math.hypot(dx, dy)
    if d == 0.0 or d >= r1 + r2 or d <= abs(r1 - r2):
        return []
    cos_w = (d * d + r1 * r1 - r2 * r2) / (2 * d * r1)
    w = math.acos(max(-1.0, min(1.0, cos_w)))
    base = math.atan2(dy, dx)
    return [(base + w) % (2 * math.pi), (base - w) % (2 * math.pi)]


def _arc_pieces(cuts):
    """Sub-arcs [t0, t1] (t1 > t0) of a full circle split at ``cuts`` (angles in [0, 2 pi))."""
    if not cuts:
        return [(0.0, 2 * math.pi)]
    c = sorted(cuts)
    out = [(c[k], c[k + 1]) for k in range(len(c) - 1) if c[k + 1] - c[k] > 1e-15]
    out.append((c[-1], c[0] + 2 * math.pi))
    return out


# ------------------------------------------------------------------------------ a film (2D)

def planar_region(a, lines, holes, scale):
    """The region of the plane inside the disc ``|x| <= a``, on the side ``n . x <= h`` of every
    line (rows ``nx, ny, h``, unit n) and outside every hole (rows ``cx, cy, rho``).

    Returns ``(area, pieces)``; each piece is ``("line", k, x0, x1)`` (a segment of line k from
    x0 to x1, the region on its left), ``("rim", t0, t1)`` (an arc of the disc's circle,
    counter-clockwise) or ``("hole", k, t0, t1)`` (an arc of hole k, clockwise: t1 < t0)."""
    tol = _TOL * scale
    lines = [ln for ln in lines]
    holes = [hl for hl in holes]

    def inside(x, y, skip_line=-1, skip_hole=-1, skip_disc=False):
        if not skip_disc and x * x + y * y > a * a + tol * a:
            return False
        for k, (nx, ny, h) in enumerate(lines):
            if k != skip_line and nx * x + ny * y > h + tol:
                return False
        for k, (cx, cy, rho) in enumerate(holes):
            if k != skip_hole and (x - cx) ** 2 + (y - cy) ** 2 < rho * rho - tol * rho:
                return False
        return True

    area = 0.0
    pieces = []
    # the disc's circle: counter-clockwise, region inside
    cuts = []
    for nx, ny, h in lines:
        cuts += _circle_line_params(0.0, 0.0, a, (nx, ny), h)
    for cx, cy, rho in holes:
        cuts += _circle_circle_params((0.0, 0.0), a, (cx, cy), rho)
    for t0, t1 in _arc_pieces(cuts):
        tm = 0.5 * (t0 + t1)
        if inside(a * math.cos(tm), a * math.sin(tm), skip_disc=True):
            area += 0.5 * a * a * (t1 - t0)
            pieces.append(("rim", t0, t1))
    # the lines: along t = (-ny, nx), region on the left (n . x < h)
    for k, (nx, ny, h) in enumerate(lines):
        if abs(h) >= a:
            continue
        s = math.sqrt(a * a - h * h)
        fx, fy, tx, ty = h * nx, h * ny, -ny, nx
        us = [-s, s]
        for m, (mx, my, hm) in enumerate(lines):
            if m == k:
                continue
            den = mx * tx + my * ty
            if abs(den) < 1e-15:
                continue
            u = (hm - (mx * fx + my * fy)) / den
            if -s < u < s:
                us.append(u)
        for cx, cy, rho in holes:
            # |f + u t - c|^2 = rho^2
            px, py = fx - cx, fy - cy
            b = px * tx + py * ty
            disc = b * b - (px * px + py * py - rho * rho)
            if disc > 0:
                sq = math.sqrt(disc)
                us += [u for u in (-b - sq, -b + sq) if -s < u < s]
        us.sort()
        for u0, u1 in zip(us[:-1], us[1:]):
            if u1 - u0 <= 1e-15 * a:
                continue
            um = 0.5 * (u0 + u1)
            if inside(fx + um * tx, fy + um * ty, skip_line=k, skip_disc=True):
                x0 = (fx + u0 * tx, fy + u0 * ty)
                x1 = (fx + u1 * tx, fy + u1 * ty)
                area += 0.5 * (x0[0] * x1[1] - x0[1] * x1[0])
                pieces.append(("line", k, x0, x1))
    # the holes: clockwise, region outside
    for k, (cx, cy, rho) in enumerate(holes):
        cuts = _circle_circle_params((cx, cy), rho, (0.0, 0.0), a)
        for nx, ny, h in lines:
            cuts += _circle_line_params(cx, cy, rho, (nx, ny), h)
        for m, (mx, my, mr) in enumerate(holes):
            if m != k:
                cuts += _circle_circle_params((cx, cy), rho, (mx, my), mr)
        for t0, t1 in _arc_pieces(cuts):
            tm = 0.5 * (t0 + t1)
            if inside(cx + rho * math.cos(tm), cy + rho * math.sin(tm), skip_hole=k):
                # clockwise from t1 to t0: 1/2 (rho^2 dt + rho (cx d sin - cy d cos))
                ta, tb = t1, t0
                area += 0.5 * (rho * rho * (tb - ta) + rho * (cx * (math.sin(tb) - math.sin(ta))
                                                              - cy * (math.cos(tb) - math.cos(ta))))
                pieces.append(("hole", k, t1, t0))
    return max(area, 0.0), pieces


# ------------------------------------------------------------------------------ an outer film

def sphere_region(caps):
    """The part of the unit sphere outside every cap ``{u : q . u > c}`` (rows ``qx, qy, qz, c``).

    Returns ``(area, arcs)``: the area (of the unit sphere) and the boundary arcs as
    ``(k, t0, t1)`` on cap k's circle ``c q + sqrt(1 - c^2) (cos t e1 + sin t e2)`` (with
    ``e1, e2 = basis(q)``), the region lying outside cap k."""
    caps = [cp for cp in caps if cp[3] < 1.0]
    if not caps:
        return 4 * math.pi, []
    if any(cp[3] <= -1.0 for cp in caps):
        return 0.0, []
    q = [np.asarray(cp[:3], float) for cp in caps]
    c = [float(cp[3]) for cp in caps]
    frames = [basis(qk) for qk in q]
    # the pole: the centre of the largest cap lies inside it, so on no boundary arc
    p0 = int(np.argmin(c))
    south = q[p0]
    north = -south
    area = 0.0
    arcs = []
    for k in range(len(caps)):
        s_k = math.sqrt(max(0.0, 1.0 - c[k] * c[k]))
        e1, e2 = frames[k]
        cuts = []
        for m in range(len(caps)):
            if m == k:
                continue
            # q_m . u(t) = c_m with u(t) = c_k q_k + s_k (cos t e1 + sin t e2)
            A = s_k * float(q[m] @ e1)
            B = s_k * float(q[m] @ e2)
            C = c[m] - c[k] * float(q[m] @ q[k])
            R = math.hypot(A, B)
            if R > 0 and abs(C) < R:
                base = math.atan2(B, A)
                w = math.acos(C / R)
                cuts += [(base + w) % (2 * math.pi), (base - w) % (2 * math.pi)]
        for t0, t1 in _arc_pieces(cuts):
            tm = 0.5 * (t0 + t1)
            u = c[k] * q[k] + s_k * (math.cos(tm) * e1 + math.sin(tm) * e2)
            if any(float(q[m] @ u) > c[m] + _TOL for m in range(len(caps)) if m != k):
                continue
            arcs.append((k, t0, t1))
            # the region lies outside cap k: the boundary runs clockwise about q_k (t1 -> t0)
            a_pt = c[k] * q[k] + s_k * (math.cos(t1) * e1 + math.sin(t1) * e2)
            b_pt = c[k] * q[k] + s_k * (math.cos(t0) * e1 + math.sin(t0) * e2)
            if float(q[k] @ south) > c[k]:  # the pole is in cap k: use the complementary cap
                qq, cc, dphi = -q[k], -c[k], (t1 - t0)
            else:
                qq, cc, dphi = q[k], c[k], -(t1 - t0)
            area += dphi * (1.0 - cc) + _tri_area(north, a_pt, qq) + _tri_area(north, qq, b_pt)
    return min(max(area, 0.0), 4 * math.pi), arcs


# ------------------------------------------------------------------------------ the foam

def _tile(scene, state, p, r, periodic_view):
    """``(p, r, index, faces)``: a periodic scene's tile for ``periodic_view`` (None: the scene's
    ``render.periodic_view``, else ``"tile"``), or the state as it is with no faces."""
    from ..render_schema import _periodic_view
    from .periodic import PeriodicBox
    from .tile import periodic_tile, view_tiles

    index, faces = np.arange(len(r), dtype=np.int64), np.zeros((0, 4))
    path = "periodic_view"
    if periodic_view is None:
        sec = scene.render if scene is not None and isinstance(scene.render, dict) else {}
        periodic_view, path = sec.get("periodic_view", "tile"), "render.periodic_view"
    view = _periodic_view(periodic_view, path)
    tiles = view_tiles(scene, view, path) if scene is not None else None
    if tiles is None or not len(r):
        return p, r, index, faces
    tile = periodic_tile(PeriodicBox.of(scene), p, r, float(getattr(state, "time", 0.0)), tiles)
    return tile.positions, tile.radii, tile.index, tile.halfspaces


def foam_films(state, scene=None, periodic_view=None) -> FoamFilms:
    """The exact films of ``state`` (a :class:`foamlab.state.FoamState` or anything with
    ``positions``, ``radii`` and ``time``), clipped by ``scene``'s objects when given; a periodic
    scene's as the renderer draws it (``periodic_view``: ``"tile"``, ``{"tiles": [nx, ny, nz]}`` or
    ``"off"``; None: the scene's ``render.periodic_view``, default ``"tile"``; module docstring).

    Raises :class:`foamlab.errors.PresetError` naming ``state.positions[i]`` or ``state.radii[i]``
    for non-finite centres or radii <= 0, or the periodic view's field when it is not allowed."""
    from scipy.spatial import cKDTree

    p, r = _check_state(state)
    p, r, index, faces = _tile(scene, state, p, r, periodic_view)
    n = len(r)
    hs, obst = _object_constraints(scene, getattr(state, "time", 0.0))
    n_obj = len(hs)  # rows from n_obj on: the tile's periodic faces (cuts, not walls)
    if len(faces):
        hs = np.concatenate([hs, faces])
    scale = float(np.max(r)) if n else 1.0

    # bubbles that own no point of the foam: wholly outside the free space, or inside another ball
    active = np.ones(n, dtype=bool)
    if len(hs) and n:
        s = p @ hs[:, :3].T - hs[:, 3]
        active &= np.all(s > -r[:, None], axis=1)
    for c_o in obst:
        active &= np.linalg.norm(p - c_o[:3], axis=1) + r > c_o[3]
    pairs = []
    if n > 1:
        tree = cKDTree(p)
        rmax = float(np.max(r))
        cand = tree.query_ball_point(p, r + rmax)
        for i in range(n):
            for j in cand[i]:
                if j > i:
                    pairs.append((i, j))
    pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    d = np.zeros(0)
    if len(pairs):
        d = np.linalg.norm(p[pairs[:, 1]] - p[pairs[:, 0]], axis=1)
        rs = r[pairs[:, 0]] + r[pairs[:, 1]]
        pairs, d = pairs[d < rs], d[d < rs]
        ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
        # engulfed: inside the other ball (identical balls: the later row is the duplicate)
        in_j = d + ri <= rj
        in_i = (d + rj <= ri) & ~in_j
        same = (d <= 1e-12 * scale) & (np.abs(ri - rj) <= 1e-12 * scale)
        in_i |= same
        in_j &= ~same
        active[pairs[in_j, 0]] = False
        active[pairs[in_i, 1]] = False
        keep = active[pairs[:, 0]] & active[pairs[:, 1]]
        pairs, d = pairs[keep], d[keep]
    nb = [[] for _ in range(n)]
    for i, j in pairs:
        nb[i].append(int(j))
        nb[j].append(int(i))
    nbset = [set(x) for x in nb]

    out_pairs, areas, films = [], [], []
    triple_segments: dict = {}
    rims: dict = {}
    walls: list = []
    triple_len = rim_len = wall_len = 0.0
    for (i, j), dij in zip(pairs, d):
        i, j = int(i), int(j)
        e = (p[j] - p[i]) / dij
        x0 = (dij * dij + r[i] * r[i] - r[j] * r[j]) / (2 * dij)
        a2 = r[i] * r[i] - x0 * x0
        if a2 <= 0:
            continue
        a = math.sqrt(a2)
        m = p[i] + x0 * e
        e1, e2 = basis(e)
        lines, tags, holes = [], [], []
        empty = _bubble_lines(sorted(nbset[i] & nbset[j]), p, r, i, m, e1, e2, scale, lines, tags)
        if empty or _plane_lines(hs, m, e1, e2, a, lines, tags,
                                 lambda h_i: "object" if h_i < n_obj else "face"):
            continue
        empty = _obstacle_holes(obst, m, e, e1, e2, a, holes)
        if empty:
            continue
        area, pieces = planar_region(a, lines, holes, scale)
        if area <= 0.0 and not pieces:
            continue
        out_pairs.append((i, j))
        areas.append(area)
        films.append((i, j, m, e1, e2, a, lines, tags, holes))
        to3 = lambda x: m + x[0] * e1 + x[1] * e2  # noqa: E731
        for pc in pieces:
            if pc[0] == "line":
                kind, idx = tags[pc[1]]
                seg = np.array([to3(pc[2]), to3(pc[3])])
                length = float(np.linalg.norm(seg[1] - seg[0]))
                if kind == "bubble":
                    key = tuple(sorted((i, j, idx)))
                    triple_segments.setdefault(key, []).append(seg)
                    if idx > j:  # each triple segment is on three films: count it on one
                        triple_len += length
                elif kind == "object":  # a periodic face is a cut: no contact line
                    walls.append(("film", (i, j), seg))
                    wall_len += length
            elif pc[0] == "rim":
                arc = Arc(m, e1, e2, a, pc[1], pc[2])
                rims.setdefault((i, j), []).append(arc)
                rim_len += arc.length
            else:
                cx, cy, rho = holes[pc[1]]
                arc = Arc(m + cx * e1 + cy * e2, e1, e2, rho, pc[2], pc[3])
                walls.append(("film", (i, j), arc))
                wall_len += arc.length

    outer = np.zeros(n)
    caps_all = [None] * n
    for i in range(n):
        if not active[i]:
            continue
        caps, tags = [], []
        for k in nb[i]:
            v = p[k] - p[i]
            dik = float(np.linalg.norm(v))
            caps.append((*(v / dik), (dik * dik + r[i] * r[i] - r[k] * r[k]) / (2 * dik * r[i])))
            tags.append(("bubble", k))
        for h_i, h in enumerate(hs):
            c = float(h[:3] @ p[i] - h[3]) / r[i]
            if c < 1.0:
                caps.append((*(-h[:3]), c))
                tags.append(("object" if h_i < n_obj else "face", h_i))
        for o_i, c_o in enumerate(obst):
            v = c_o[:3] - p[i]
            dio = float(np.linalg.norm(v))
            if dio >= r[i] + c_o[3] or dio + c_o[3] <= r[i] or dio == 0.0:
                continue
            caps.append((*(v / dio), (dio * dio + r[i] * r[i] - c_o[3] ** 2) / (2 * dio * r[i])))
            tags.append(("obstacle", o_i))
        area, arcs = sphere_region(caps)
        outer[i] = area * r[i] * r[i]
        caps_all[i] = (np.array(caps, float).reshape(-1, 4), tags)
        valid = [cp for cp in caps if cp[3] < 1.0]
        vtags = [t for cp, t in zip(caps, tags) if cp[3] < 1.0]
        for k, t0, t1 in arcs:
            if vtags[k][0] in ("bubble", "face"):
                continue  # a rim: counted with its film; or a cut face's edge, no wall
            q = np.asarray(valid[k][:3])
            c = float(valid[k][3])
            e1, e2 = basis(q)
            arc = Arc(p[i] + r[i] * c * q, e1, e2, r[i] * math.sqrt(max(0.0, 1 - c * c)), t0, t1)
            walls.append(("outer", (i,), arc))
            wall_len += arc.length
    cut_area = np.zeros(n)
    for f_i in range(n_obj, len(hs)):
        _cut_faces(f_i, p, r, active, nb, hs, obst, scale, cut_area, films)
    return FoamFilms(p, r, np.array(out_pairs, dtype=np.int64).reshape(-1, 2), np.array(areas, float),
                     outer, triple_len, rim_len, wall_len, triple_segments, rims, walls, cut_area, index,
                     films, caps_all)


def _cut_faces(f_i, p, r, active, nb, hs, obst, scale, cut_area, films):
    """The cut faces on periodic face ``hs[f_i]`` (``n . x >= o``): for each bubble crossing its
    plane, the disc where the plane meets its ball, on its side of the radical line of each
    neighbour (``pow_i <= pow_k``), on the free side of the other planes and outside the obstacles;
    added to ``cut_area`` and, for the mesh, to ``films`` as ``(i, -1, ...)``."""
    nf = hs[f_i, :3]
    sd = p @ nf - hs[f_i, 3]
    for i in np.nonzero(active & (sd < r))[0]:
        i = int(i)
        a2 = r[i] * r[i] - sd[i] * sd[i]
        if a2 <= 0:
            continue
        a = math.sqrt(a2)
        m = p[i] - sd[i] * nf
        e1, e2 = basis(nf)
        lines, tags, holes = [], [], []
        empty = _bubble_lines(nb[i], p, r, i, m, e1, e2, scale, lines, tags)
        if not empty:
            empty = _plane_lines(hs, m, e1, e2, a, lines, tags, lambda h_i: "plane", skip=f_i)
        if not empty:
            empty = _obstacle_holes(obst, m, nf, e1, e2, a, holes)
        if empty:
            continue
        area, pieces = planar_region(a, lines, holes, scale)
        if area <= 0.0 and not pieces:
            continue
        cut_area[i] += area
        films.append((i, -1, m, e1, e2, a, lines, tags, holes))


def _obstacle_holes(obst, m, normal, e1, e2, a, holes) -> bool:
    """The sphere obstacles ``obst`` (rows ``c, R``) cut from a disc of radius ``a`` about ``m`` in
    the plane of unit ``normal`` (in-plane axes ``e1``, ``e2``): each obstacle that reaches into the
    disc appends its circle ``(cx, cy, rho)`` to ``holes``; returns True when one covers the whole
    disc (nothing of it is left)."""
    for c_o in obst:
        v = c_o[:3] - m
        delta = float(v @ normal)
        rho2 = c_o[3] ** 2 - delta * delta
        if rho2 <= 0:
            continue
        cx, cy = float(v @ e1), float(v @ e2)
        rho = math.sqrt(rho2)
        dc = math.hypot(cx, cy)
        if dc >= rho + a:
            continue
        if dc + a <= rho:
            return True
        holes.append((cx, cy, rho))
    return False


def _bubble_lines(ks, p, r, i, m, e1, e2, scale, lines, tags) -> bool:
    """The power-diagram cuts of bubbles ``ks`` on bubble i's disc about ``m`` (in-plane axes
    ``e1``, ``e2``): each appends a line ``(n_x, n_y, offset)`` (the part of the plane nearer i than
    k in power) to ``lines`` and ``("bubble", k)`` to ``tags``; returns True when one bubble's cut
    leaves nothing of the plane (its centre straight above or below, and nearer)."""
    for k in ks:
        g = p[k] - p[i]
        rhs = (float((m - p[k]) @ (m - p[k])) - float((m - p[i]) @ (m - p[i]))
               + r[i] * r[i] - r[k] * r[k]) / 2.0
        nv = np.array([g @ e1, g @ e2])
        ln = float(np.hypot(*nv))
        if ln < 1e-14 * scale:
            if rhs < 0:
                return True
            continue
        lines.append((nv[0] / ln, nv[1] / ln, rhs / ln))
        tags.append(("bubble", k))
    return False


def _plane_lines(hs, m, e1, e2, a, lines, tags, kind, skip=-1) -> bool:
    """The half-spaces ``hs`` (rows ``m_o, o``: free where ``m_o . p >= o``) as cuts of a disc of
    radius ``a`` about ``m`` (in-plane axes ``e1``, ``e2``): ``m_o . (m + x) >= o`` is
    ``(-m_o . e1, -m_o . e2) . x <= m_o . m - o``. Each half-space that reaches into the disc
    appends its line to ``lines`` and ``(kind(h_i), h_i)`` to ``tags``; row ``skip`` is left out.
    Returns True when one parallel to the disc leaves nothing of it."""
    for h_i, h in enumerate(hs):
        if h_i == skip:
            continue
        nv = -np.array([h[:3] @ e1, h[:3] @ e2])
        rhs = float(h[:3] @ m - h[3])
        ln = float(np.hypot(*nv))
        if ln < 1e-14:
            if rhs < 0:
                return True
            continue
        if rhs / ln >= a:  # the disc is wholly on the free side
            continue
        lines.append((nv[0] / ln, nv[1] / ln, rhs / ln))
        tags.append((kind(h_i), h_i))
    return False
