"""Scene objects as the camera sees them: the plane, sphere obstacles and container walls.

Each object is drawn as its preset ``appearance`` says (``Scene`` objects' ``surface_appearance()``):

- ``opaque``: diffuse (Lambert) with the object's ``surface_color()`` as albedo, lit by every light
  it can see (shadow rays against the other opaque objects) plus the environment in the normal's
  direction; it ends the ray. A container is drawn from the inside only: the walls where the ray
  *leaves* the container (a cut-away), so the foam inside stays in view.
- ``glass``: a thin pane with the two-interface reflectance ``film_reflectance(cos, glass_ior)``
  (the same formula as a liquid film, §5.1) of the environment and of the lights; the ray goes on
  with transmittance ``1 - R``. A glass container gives a pane where the ray enters and where it
  leaves.
- ``glass`` on a sphere: a solid glass ball (``APP_SOLID``). The §5 image draws its surface as two
  panes, as a glass pane (entry and exit); path mode refracts at it (foamlab/render/path.py).
- ``liquid`` (a sphere or a container, ``APP_LIQUID``): an absorbing dielectric of index ``ior``
  with the absorption coefficient ``sigma = -ln(color) / distance`` per channel (Beer-Lambert:
  ``color`` is what white light keeps after ``distance``). The §5 image shades the surface where
  the ray enters, ``R E(r) + (1 - R) color^(chord / distance) E(d)`` (``R`` the single-interface
  Fresnel reflectance, ``chord`` the ray's length inside the body, ``E(r)`` with the lights'
  highlights), and ends the ray there; path mode refracts and absorbs. A liquid blocks the shadow
  rays of opaque objects.
- ``hidden``: not drawn (it still flattens the bubbles, §4.6).

Solid and liquid bodies are found by :func:`object_hits` in the glass list as panes are (their
entry and exit), with *outward* unit normals, so the side a ray meets is ``d . n < 0`` entering.
Render-only objects (``simulate: false``) are drawn as any other.

Moving objects sit at their preset position plus ``velocity * state.time`` (docs/model.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..scene import Plane, Sphere
from ..geometry.flatten import object_halfspaces, sphere_obstacle_at

OBJ_PLANE = 0
OBJ_SPHERE = 1
OBJ_CONVEX = 2
APP_OPAQUE = 0
APP_GLASS = 1  # a thin pane: planes and containers
APP_SOLID = 2  # a glass sphere: a solid refracting ball
APP_LIQUID = 3  # a liquid sphere or container: an absorbing dielectric
_APP = {"opaque": APP_OPAQUE, "glass": APP_GLASS, "liquid": APP_LIQUID}
# the material array's columns: ior (0: the render section's glass_ior), sigma r, g, b
M_IOR = 0
M_SIGMA = 1


def pack_objects(scene, time: float):
    """The drawn objects as arrays: (kind, appearance, colour (K,3), sphere (K,4), hs_start (K+1,),
    hs (H,4), material (K,4): ior, sigma r, g, b). Hidden objects are left out."""
    kinds, apps, cols, sph, hs, start, mat = [], [], [], [], [], [0], []
    for obj in scene.objects:
        app = obj.surface_appearance()
        if app == "hidden":
            continue
        code = _APP[app]
        if code == APP_GLASS and isinstance(obj, Sphere):
            code = APP_SOLID
        apps.append(code)
        cols.append(obj.surface_color())
        ior = obj.surface_ior()
        mat.append([0.0 if ior is None else ior, *obj.absorption()])
        if isinstance(obj, Sphere):
            c, r = sphere_obstacle_at(obj, time)
            kinds.append(OBJ_SPHERE)
            sph.append([c[0], c[1], c[2], r])
            start.append(start[-1])
        else:
            h = object_halfspaces(obj, time)
            kinds.append(OBJ_PLANE if isinstance(obj, Plane) else OBJ_CONVEX)
            sph.append([0.0, 0.0, 0.0, 0.0])
            hs.extend(h)
            start.append(start[-1] + len(h))
    return (np.array(kinds, dtype=np.int64), np.array(apps, dtype=np.int64),
            np.array(cols, dtype=np.float64).reshape(-1, 3), np.array(sph, dtype=np.float64).reshape(-1, 4),
            np.array(start, dtype=np.int64), np.array(hs, dtype=np.float64).reshape(-1, 4),
            np.array(mat, dtype=np.float64).reshape(-1, 4))


@njit(cache=True, _nrt=False)
def _convex_span(ox, oy, oz, dx, dy, dz, hs, k0, k1):
    """(t_in, face_in, t_out, face_out) of the ray with the intersection of half-spaces k0..k1."""
    t_in = -np.inf
    t_out = np.inf
    f_in = -1
    f_out = -1
    for k in range(k0, k1):
        den = hs[k, 0] * dx + hs[k, 1] * dy + hs[k, 2] * dz
        dist = hs[k, 0] * ox + hs[k, 1] * oy + hs[k, 2] * oz - hs[k, 3]
        if abs(den) < 1e-15:
            if dist < 0.0:
                return 1.0, -1, -1.0, -1
            continue
        tp = -dist / den
        if den > 0.0:
            if tp > t_in:
                t_in = tp
                f_in = k
        elif tp < t_out:
            t_out = tp
            f_out = k
    return t_in, f_in, t_out, f_out


@njit(cache=True, _nrt=False)
def _sphere_span(ox, oy, oz, dx, dy, dz, c):
    px = ox - c[0]
    py = oy - c[1]
    pz = oz - c[2]
    b = px * dx + py * dy + pz * dz
    disc = b * b - (px * px + py * py + pz * pz - c[3] * c[3])
    if disc <= 0.0:
        return 1.0, -1.0
    sq = math.sqrt(disc)
    return -b - sq, -b + sq


@njit(cache=True, _nrt=False)
def _add_glass(t, nx, ny, nz, k, g_t, g_n, g_obj, ng):
    """Insert a glass hit, keeping g_t sorted (few entries)."""
    if ng >= len(g_t):
        return ng
    j = ng
    while j > 0 and g_t[j - 1] > t:
        g_t[j] = g_t[j - 1]
        g_obj[j] = g_obj[j - 1]
        for a in range(3):
            g_n[j, a] = g_n[j - 1, a]
        j -= 1
    g_t[j] = t
    g_obj[j] = k
    g_n[j, 0] = nx
    g_n[j, 1] = ny
    g_n[j, 2] = nz
    return ng + 1


@njit(cache=True, _nrt=False)
def object_hits(ox, oy, oz, dx, dy, dz, tmin, tmax, objs, g_t, g_n, g_obj, op_n):
    """Intersect the ray with the drawn objects on ``(tmin, tmax)``.

    Returns ``(t_opaque, k_opaque, n_glass)``: the nearest opaque hit (``inf``, -1 if none; its
    unit normal in ``op_n``) and the glass panes before it, sorted, in ``g_t``, ``g_n``, ``g_obj``.
    """
    kind, app, col, sph, hs_start, hs, mat = objs
    t_op = tmax
    k_op = -1
    ng = 0
    for k in range(len(kind)):
        if kind[k] == OBJ_SPHERE:
            c = sph[k]
            ta, tb = _sphere_span(ox, oy, oz, dx, dy, dz, c)
            if ta > tb:
                continue
            for side in range(2):
                t = ta if side == 0 else tb
                if t <= tmin or t >= t_op:
                    continue
                nx = (ox + t * dx - c[0]) / c[3]
                ny = (oy + t * dy - c[1]) / c[3]
                nz = (oz + t * dz - c[2]) / c[3]
                if app[k] == APP_OPAQUE:
                    t_op = t
                    k_op = k
                    op_n[0], op_n[1], op_n[2] = nx, ny, nz
                    break
                ng = _add_glass(t, nx, ny, nz, k, g_t, g_n, g_obj, ng)
        else:
            k0 = hs_start[k]
            k1 = hs_start[k + 1]
            if kind[k] == OBJ_PLANE:
                den = hs[k0, 0] * dx + hs[k0, 1] * dy + hs[k0, 2] * dz
                if den == 0.0:
                    continue
                t = (hs[k0, 3] - (hs[k0, 0] * ox + hs[k0, 1] * oy + hs[k0, 2] * oz)) / den
                f_hit = k0
                if t <= tmin or t >= t_op:
                    continue
                if app[k] == APP_OPAQUE:
                    t_op = t
                    k_op = k
                    op_n[0], op_n[1], op_n[2] = hs[k0, 0], hs[k0, 1], hs[k0, 2]
                else:
                    ng = _add_glass(t, hs[f_hit, 0], hs[f_hit, 1], hs[f_hit, 2], k, g_t, g_n, g_obj, ng)
                continue
            t_in, f_in, t_out, f_out = _convex_span(ox, oy, oz, dx, dy, dz, hs, k0, k1)
            if t_in >= t_out:
                continue
            if app[k] == APP_OPAQUE:
                if f_out >= 0 and tmin < t_out < t_op:
                    t_op = t_out
                    k_op = k
                    op_n[0], op_n[1], op_n[2] = hs[f_out, 0], hs[f_out, 1], hs[f_out, 2]
            else:
                sg = 1.0 if app[k] == APP_GLASS else -1.0  # a body's normals face outward
                if f_in >= 0 and tmin < t_in < t_op:
                    ng = _add_glass(t_in, sg * hs[f_in, 0], sg * hs[f_in, 1], sg * hs[f_in, 2], k, g_t,
                                    g_n, g_obj, ng)
                if f_out >= 0 and tmin < t_out < t_op:
                    ng = _add_glass(t_out, sg * hs[f_out, 0], sg * hs[f_out, 1], sg * hs[f_out, 2], k,
                                    g_t, g_n, g_obj, ng)
    # glass panes behind the opaque hit are not seen
    while ng > 0 and g_t[ng - 1] >= t_op:
        ng -= 1
    if k_op < 0:
        t_op = np.inf
    return t_op, k_op, ng


# compiled into _diffuse's light loop, its one caller (docs/render.md)
@njit(cache=True, _nrt=False, inline="always")
def occluded(px, py, pz, lx, ly, lz, dist, eps, objs):
    """True when an opaque object or a liquid blocks the segment from p towards the light (unit l,
    length dist)."""
    kind, app, col, sph, hs_start, hs, mat = objs
    for k in range(len(kind)):
        if app[k] == APP_LIQUID:
            if kind[k] == OBJ_SPHERE:
                ta, tb = _sphere_span(px, py, pz, lx, ly, lz, sph[k])
            else:
                ta, f_in, tb, f_out = _convex_span(px, py, pz, lx, ly, lz, hs, hs_start[k], hs_start[k + 1])
            if ta < tb and ta < dist and tb > eps:
                return True
            continue
        if app[k] != APP_OPAQUE:
            continue
        if kind[k] == OBJ_SPHERE:
            ta, tb = _sphere_span(px, py, pz, lx, ly, lz, sph[k])
            if ta <= tb and ((eps < ta < dist) or (eps < tb < dist)):
                return True
        elif kind[k] == OBJ_PLANE:
            k0 = hs_start[k]
            den = hs[k0, 0] * lx + hs[k0, 1] * ly + hs[k0, 2] * lz
            if den != 0.0:
                t = (hs[k0, 3] - (hs[k0, 0] * px + hs[k0, 1] * py + hs[k0, 2] * pz)) / den
                if eps < t < dist:
                    return True
        else:
            t_in, f_in, t_out, f_out = _convex_span(px, py, pz, lx, ly, lz, hs, hs_start[k],
                                                    hs_start[k + 1])
            if t_in < t_out and f_out >= 0 and eps < t_out < dist:
                return True
    return False


@njit(cache=True, _nrt=False)
def body_span(k, ox, oy, oz, dx, dy, dz, objs):
    """(t_in, t_out) of the ray through the solid or liquid body ``k`` (t_in > t_out: missed)."""
    kind, app, col, sph, hs_start, hs, mat = objs
    if kind[k] == OBJ_SPHERE:
        return _sphere_span(ox, oy, oz, dx, dy, dz, sph[k])
    t_in, f_in, t_out, f_out = _convex_span(ox, oy, oz, dx, dy, dz, hs, hs_start[k], hs_start[k + 1])
    return t_in, t_out
