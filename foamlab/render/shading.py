"""§5: the foam shader. Shading points along a ray, liquid films (§5.1), Plateau borders (§5.2).

One numba function, :func:`walk_ray`, walks a ray through the flattened spheres (accel.py) in
order, keeps the spheres the ray is inside and the order it entered them, decides at every
intersection whether it is a shading point, shades it and composites it. The image kernel
(renderer.py) and :func:`foamlab.render.shading_points` both call it; the latter only switches the
recording of the points on, so what the tests see is what the image uses.

The rules (docs/render.md; ``w`` = ``plateau_width``):

1. Plateau border, gap case: the ray enters a sphere from free space and the last intersection,
   with another sphere, lies less than ``w`` behind.
2. Plateau border, triple case: the ray is in exactly three spheres and leaves the one of the
   three it entered first.
3. Film, entering: a sphere is entered from free space and rule 1 does not hold.
4. Film, leaving: the ray leaves a sphere into free space and rule 1 holds neither here nor at the
   next intersection (a one-intersection look-ahead: the decision waits for the next event).
5. Separating film: the ray is in exactly two spheres and leaves the one it entered first; its
   position and normal average the entry into the second sphere and this exit, both normals
   turned to face the incoming ray first.

Every other intersection shades nothing. Compositing, front to back: each shading point adds
``T c`` to the pixel and multiplies the transmittance ``T`` (1 at the camera) by ``1 - a``, with
``a = R_film`` for films and glass, ``a = plateau_opacity`` for Plateau borders; an opaque object
or the environment ends the ray (``a = 1``); the walk stops once ``T < min_transmittance``.

Interference colours (render key ``film_thickness``; off by default): a film then reflects the RGB
``R_rgb = film_color(thickness, cos)`` (foamlab/render/interference.py: the coherent Airy
reflectance under D65 through the CIE 1931 observer), looked up in a table, with the bubble's
thickness (a separating film: the mean of its two bubbles'), and ``a`` is that colour's luminance
(Rec. 709 weights), since one transmittance carries all three channels.

Path mode (foamlab/render/path.py) walks the same points with the same rules in two more modes
(``tmp[T_MODE]``, only where ``walk_ray`` gets an array as ``pm``; the §5 image passes ``None`` and
numba compiles it without them): *event* mode stops at the first point the path scatters at, each
point taking it with its probability ``p`` (``R`` of a film or pane, ``plateau_opacity`` of a
border, 1 for an opaque object or the environment), and leaves what it stopped at in
``tmp[T_EV_*]``; *shadow* mode multiplies the transmittance by ``1 - R`` per channel at every
point and by 0 at an opaque object, and lets the environment through.

Solid glass spheres and liquid bodies (foamlab/render/objects.py) meet the walk as points of rule
9 (``RULE_BODY``): the §5 image draws a glass sphere's as panes and shades a liquid's entry
(``_liquid``, ending the ray); in event mode each is an event with probability 1 (trace_path
refracts or reflects there; ``T_EV_N`` is the body's *outward* normal), in shadow mode it blocks.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from .accel import clipped_interval, ray_box
from .interference import lookup_rgb
from .lights import ENV_MAP, environment_lookup, light_travel, map_texel
from .objects import APP_LIQUID, APP_SOLID, M_IOR, M_SIGMA, body_span, object_hits, occluded

# kinds of shading points (``shading_points`` names them)
FILM = 0
SEPARATING_FILM = 1
PLATEAU_BORDER = 2
OBJECT = 3
BACKGROUND = 4
KIND_NAMES = ("film", "separating_film", "plateau_border", "object", "background")
# which rule made a point: 1..5 as above, 6 glass pane, 7 opaque object, 8 environment, 9 the
# surface of a solid glass or liquid body (a dielectric interface)
RULE_GLASS = 6
RULE_OPAQUE = 7
RULE_BACKGROUND = 8
RULE_BODY = 9

# the render parameters as the kernel reads them (a float64 array, params.py fills it)
P_WIDTH = 0
P_DIFFUSION = 1
P_COS_POWER = 2
P_PB_OPACITY = 3
P_IOR = 4
P_GLASS_IOR = 5
P_HIGHLIGHT = 6
P_MIN_T = 7
P_EPS = 8
P_FILM_TMAX = 9  # the film colour table's largest thickness, nm
P_MAX_DEPTH = 10  # path mode (foamlab/render/path.py): scattering events on a path at most
P_RR_DEPTH = 11  # path mode: Russian roulette from this depth on
P_PHASE_NORM = 12  # path mode: C_n, the integral of cos^n over (-pi/2, pi/2) (the border's spread)
P_PC_R = 13  # path mode: plateau_color (3 entries)
P_HIGHLIGHT_MIN = 16  # the cosine below which a highlight c^h is under HIGHLIGHT_FLOOR (skipped)
P_NEE_THETA = 17  # path mode: the films' next event's roulette scale (0: off; renderer.prepare sets it)
N_PARAMS = 18
# a light's highlight ``c^h`` below this fraction of its intensity is not added: it could not change
# a float64 sum that holds any environment radiance above about 1e-4 (its last bit is 1.1e-16 of it)
HIGHLIGHT_FLOOR = 1e-20

# what a walk does at its shading points, in the per-ray scratch ``tmp[T_MODE]`` (work[10]):
# composite them (the §5 image), stop at the first one a path scatters at (path mode), or only
# multiply the transmittance (a shadow ray). ``make_work`` zeroes it: the §5 image by default.
MODE_PAPER = 0.0
MODE_EVENT = 1.0
MODE_SHADOW = 2.0
T_MODE = 31
T_U = 30  # event mode: the walk's uniform number
# event mode: what the walk stopped at (foamlab/render/path.py reads these)
T_EV_KIND = 14
T_EV_RULE = 15
T_EV_T = 16
T_EV_N = 17  # 3 entries: the surface normal (an object's turned to face the ray)
T_EV_Q = 20  # 3 entries: a Plateau border's principal direction
T_EV_S0 = 23
T_EV_OBJ = 24
T_EV_W = 25  # 3 entries: the event's weight (reflectance / probability, per channel)
# event mode, the films' next event (foamlab/render/path.py): one reached film or pane drawn in
# proportion to what its mirror direction would show it, kept by a one-number reservoir
T_NEE_ON = 32  # 1: draw one (the caller sets it and T_NEE_U, and zeroes T_NEE_W)
T_NEE_U = 33  # the reservoir's uniform number
T_NEE_W = 34  # the sum of the candidates' weights
T_NEE_WK = 35  # the drawn candidate's weight
T_NEE_T = 36  # its distance along the ray
T_NEE_R = 37  # 3 entries: its mirror direction
T_NEE_V = 40  # 3 entries: its throughput x reflectance x environment in the mirror direction
TMP_SIZE = 43

EVENT_CAP = 1024  # intersections known but not yet processed, per ray
INSIDE_CAP = 64  # spheres the ray is inside at once
GLASS_CAP = 32


# ------------------------------------------------------------------------------ §5.1 films

@njit(cache=True, _nrt=False)
def film_R(cos_i, ior):
    """Unpolarised reflectance of a free-standing film (§5.1), incoherent, two interfaces.

    Per polarisation the single interface (air to index ``n``, Snell ``sin t = sin i / n``) has
    ``r_s = (cos i - n cos t) / (cos i + n cos t)``, ``r_p = (n cos i - cos t) / (n cos i + cos t)``,
    ``R = r^2``; the film's two interfaces with all inner reflections summed incoherently give
    ``R + (1 - R)^2 R (1 + R^2 + R^4 + ...) = 2R / (1 + R)``; the result is the mean of s and p.
    """
    c = min(abs(cos_i), 1.0)
    s2 = (1.0 - c * c) / (ior * ior)
    if s2 >= 1.0:
        return 1.0
    ct = math.sqrt(1.0 - s2)
    rs = (c - ior * ct) / (c + ior * ct)
    rp = (ior * c - ct) / (ior * c + ct)
    Rs = rs * rs
    Rp = rp * rp
    return 0.5 * (2.0 * Rs / (1.0 + Rs) + 2.0 * Rp / (1.0 + Rp))


def film_reflectance(cos_theta, ior=1.33):
    """§5.1 film reflectance ``0.5 (2R_s/(1+R_s) + 2R_p/(1+R_p))`` for ``cos_theta`` (scalar or
    array; its absolute value is used) and index of refraction ``ior`` (> 0)."""
    if not (isinstance(ior, (int, float, np.floating, np.integer)) and math.isfinite(ior) and ior > 0):
        raise ValueError(f"ior: must be a finite number > 0, got {ior!r}")
    c = np.asarray(cos_theta, dtype=np.float64)
    if not np.all(np.isfinite(c)) or np.any(np.abs(c) > 1.0 + 1e-12):
        raise ValueError("cos_theta: must be finite and in [-1, 1]")
    out = np.empty(c.shape)
    flat_c, flat_o = c.reshape(-1), out.reshape(-1)
    for i in range(flat_c.size):
        flat_o[i] = film_R(float(flat_c[i]), float(ior))
    return float(out) if out.ndim == 0 else out


@njit(cache=True, _nrt=False)
def _luma(r, g, b):
    """Rec. 709 luminance of linear RGB (image.LUMA)."""
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


# ----------------------------------------------------------------------- §5.2 Plateau borders

@njit(cache=True, _nrt=False)
def _normalise(x, y, z):
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return x / n, y / n, z / n, n


@njit(cache=True, _nrt=False)
def _any_perpendicular(x, y, z):
    if abs(x) < 0.6:
        a, b, c = 0.0, -z, y  # (1,0,0) x n
    else:
        a, b, c = z, 0.0, -x  # (0,1,0) x n
    a, b, c, _ = _normalise(a, b, c)
    return a, b, c


@njit(cache=True, _nrt=False)
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, _nrt=False)
def principal_direction2(ax, ay, az, bx, by, bz, dx, dy, dz):
    """§5.2, two adjacent surfaces: ``d = n_a x n_b / |n_a x n_b|``. When the normals are
    (anti)parallel, ``d = n_a x ray / |...|`` (a direction in the border's plane), else any
    perpendicular of ``n_a``."""
    x, y, z, n = _normalise(*_cross(ax, ay, az, bx, by, bz))
    if n > 1e-6:
        return x, y, z
    x, y, z, n = _normalise(*_cross(ax, ay, az, dx, dy, dz))
    if n > 1e-6:
        return x, y, z
    return _any_perpendicular(ax, ay, az)


@njit(cache=True, _nrt=False)
def smallest_eigenvector(m):
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 ``m`` (closed form:
    trigonometric eigenvalues, then the cross product of two rows of ``m - lambda I``)."""
    a00, a11, a22 = float(m[0, 0]), float(m[1, 1]), float(m[2, 2])
    a01, a02, a12 = float(m[0, 1]), float(m[0, 2]), float(m[1, 2])
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    if p < 1e-14 * max(abs(q), 1e-300):
        return 1.0, 0.0, 0.0  # m = q I: every direction is an eigenvector
    b00, b11, b22 = (a00 - q) / p, (a11 - q) / p, (a22 - q) / p
    b01, b02, b12 = a01 / p, a02 / p, a12 / p
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = min(max(det / 2.0, -1.0), 1.0)
    phi = math.acos(r) / 3.0
    lam = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    # rows of m - lam I
    u0, u1, u2 = a00 - lam, a01, a02
    v0, v1, v2 = a01, a11 - lam, a12
    w0, w1, w2 = a02, a12, a22 - lam
    # the eigenvector is perpendicular to every row: the largest cross product of two rows
    x1, y1, z1 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
    x2, y2, z2 = u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0
    x3, y3, z3 = v1 * w2 - v2 * w1, v2 * w0 - v0 * w2, v0 * w1 - v1 * w0
    n1 = x1 * x1 + y1 * y1 + z1 * z1
    n2 = x2 * x2 + y2 * y2 + z2 * z2
    n3 = x3 * x3 + y3 * y3 + z3 * z3
    bx, by, bz, best = x1, y1, z1, n1
    if n2 > best:
        bx, by, bz, best = x2, y2, z2, n2
    if n3 > best:
        bx, by, bz, best = x3, y3, z3, n3
    su = u0 * u0 + u1 * u1 + u2 * u2
    sv = v0 * v0 + v1 * v1 + v2 * v2
    sw = w0 * w0 + w1 * w1 + w2 * w2
    scale = max(su, max(sv, sw))
    if best <= 1e-20 * scale * scale:
        # double smallest eigenvalue: any vector perpendicular to the largest row
        if su == scale:
            return _any_perpendicular(u0, u1, u2)
        if sv == scale:
            return _any_perpendicular(v0, v1, v2)
        return _any_perpendicular(w0, w1, w2)
    x, y, z, _ = _normalise(bx, by, bz)
    return x, y, z


@njit(cache=True)
def principal_direction3(normals):
    """§5.2, three (or more) adjacent surfaces: ``d`` minimises ``sum (n_k . d)^2``, the
    eigenvector of the smallest eigenvalue of ``sum_k n_k n_k^T``."""
    m = np.zeros((3, 3))
    for k in range(normals.shape[0]):
        for a in range(3):
            for b in range(3):
                m[a, b] += normals[k, a] * normals[k, b]
    return smallest_eigenvector(m)


@njit(cache=True, _nrt=False)
def plateau_theta(vx, vy, vz, lx, ly, lz, px, py, pz):
    """§5.2: light travelling along ``l`` keeps its component along the principal direction ``d``
    and leaves on the cone around ``d`` of half-angle ``acos(l . d)``; the smallest angle between
    that cone and the direction ``v`` to the camera is ``theta = |acos(v . d) - acos(l . d)|``
    (the same for ``-d``)."""
    cv = min(max(vx * px + vy * py + vz * pz, -1.0), 1.0)
    cl = min(max(lx * px + ly * py + lz * pz, -1.0), 1.0)
    return abs(math.acos(cv) - math.acos(cl))


@njit(cache=True, _nrt=False)
def power(c, n, n_int):
    """``c ** n`` for ``c > 0``; by repeated squaring when ``n_int >= 0`` (then ``n == n_int``, see
    :func:`int_exponent`): a few multiplications instead of a library ``pow``, equal to rounding."""
    if n_int < 0:
        return c ** n
    r = 1.0
    b = c
    e = n_int
    while e > 0:
        if e & 1:
            r *= b
        b *= b
        e >>= 1
    return r


@njit(cache=True, _nrt=False)
def int_exponent(n):
    """``n`` as an integer for :func:`power` when it is one from 0 to 1024, else -1."""
    if 0.0 <= n <= 1024.0 and n == math.floor(n):
        return int(n)
    return -1


@njit(cache=True, _nrt=False)
def cos_power(theta, n):
    """``cos^n(theta)``, 0 where ``cos theta <= 0`` (theta beyond 90 degrees)."""
    c = math.cos(theta)
    if c <= 0.0:
        return 0.0
    return c ** n


# --------------------------------------------------------------------------- local shading

@njit(cache=True, _nrt=False)
def _mirrored(px, py, pz, nx, ny, nz, dx, dy, dz, lights, env, prm, tmp):
    """What a mirror-like surface at p with normal n shows along d: ``E(r) + sum_l I_l max(0,
    r . -l)^h`` (the highlight), ``r`` the mirror direction. Returns (r, g, b)."""
    light_kind, light_vec, light_rgb = lights
    env_kind, env_cols, env_up, env_tex, env_irr = env
    dn = dx * nx + dy * ny + dz * nz
    rx = dx - 2.0 * dn * nx
    ry = dy - 2.0 * dn * ny
    rz = dz - 2.0 * dn * nz
    environment_lookup(env_kind, env_cols, env_up, env_tex, rx, ry, rz, tmp[8:11])
    cr, cg, cb = tmp[8], tmp[9], tmp[10]
    h = prm[P_HIGHLIGHT]
    c_min = prm[P_HIGHLIGHT_MIN]
    h_int = int_exponent(h)
    for k in range(len(light_kind)):
        lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
        c = -(rx * lx + ry * ly + rz * lz)
        if c > c_min:
            s = power(c, h, h_int)
            cr += s * light_rgb[k, 0]
            cg += s * light_rgb[k, 1]
            cb += s * light_rgb[k, 2]
    return cr, cg, cb


# compiled into _emit (three sites), every film's shading: 0.947 x paper mode's frame (docs/render.md)
@njit(cache=True, _nrt=False, inline="always")
def _reflective(px, py, pz, nx, ny, nz, dx, dy, dz, ior, lights, env, prm, tmp):
    """Film or glass pane: ``R (E(r) + sum_l I_l max(0, r . -l)^h)``, ``r`` the mirror direction."""
    R = film_R(dx * nx + dy * ny + dz * nz, ior)
    cr, cg, cb = _mirrored(px, py, pz, nx, ny, nz, dx, dy, dz, lights, env, prm, tmp)
    return R * cr, R * cg, R * cb, R


@njit(cache=True, _nrt=False)
def fresnel(cos_i, n1, n2):
    """Unpolarised reflectance of one smooth interface from index ``n1`` into ``n2`` at incidence
    ``cos_i`` (its absolute value); 1 under total internal reflection. Returns (R, cos_t)."""
    c = min(abs(cos_i), 1.0)
    eta = n1 / n2
    s2 = eta * eta * (1.0 - c * c)
    if s2 >= 1.0:
        return 1.0, 0.0
    ct = math.sqrt(1.0 - s2)
    rs = (n1 * c - n2 * ct) / (n1 * c + n2 * ct)
    rp = (n2 * c - n1 * ct) / (n2 * c + n1 * ct)
    return 0.5 * (rs * rs + rp * rp), ct


@njit(cache=True, _nrt=False)
def _liquid(k_obj, ox, oy, oz, px, py, pz, nx, ny, nz, dx, dy, dz, objs, lights, env, prm, tmp):
    """§5 image, a liquid's surface where the ray enters: ``R (E(r) + highlights) + (1 - R) tint
    E(d)``, ``tint = exp(-sigma chord)`` (= ``color^(chord / distance)``), ending the ray."""
    mat = objs[6]
    R, _ct = fresnel(dx * nx + dy * ny + dz * nz, 1.0, mat[k_obj, M_IOR])
    ta, tb = body_span(k_obj, ox, oy, oz, dx, dy, dz, objs)
    t0 = (px - ox) * dx + (py - oy) * dy + (pz - oz) * dz
    chord = max(tb - t0, 0.0)
    mr, mg, mb = _mirrored(px, py, pz, nx, ny, nz, dx, dy, dz, lights, env, prm, tmp)
    env_kind, env_cols, env_up, env_tex, env_irr = env
    environment_lookup(env_kind, env_cols, env_up, env_tex, dx, dy, dz, tmp[8:11])
    q = 1.0 - R
    cr = R * mr + q * math.exp(-mat[k_obj, M_SIGMA] * chord) * tmp[8]
    cg = R * mg + q * math.exp(-mat[k_obj, M_SIGMA + 1] * chord) * tmp[9]
    cb = R * mb + q * math.exp(-mat[k_obj, M_SIGMA + 2] * chord) * tmp[10]
    return cr, cg, cb, 1.0


@njit(cache=True, _nrt=False)
def _iridescent(px, py, pz, nx, ny, nz, dx, dy, dz, t_nm, film_rgb, lights, env, prm, tmp):
    """A film of thickness ``t_nm`` with interference colours: ``R_rgb (E(r) + sum_l I_l
    max(0, r . -l)^h)`` per channel, ``a`` the luminance of ``R_rgb`` (see the module docstring)."""
    rr, rg, rb = lookup_rgb(film_rgb, prm[P_FILM_TMAX], t_nm, dx * nx + dy * ny + dz * nz)
    cr, cg, cb = _mirrored(px, py, pz, nx, ny, nz, dx, dy, dz, lights, env, prm, tmp)
    a = min(max(_luma(rr, rg, rb), 0.0), 1.0)
    return rr * cr, rg * cg, rb * cb, a


@njit(cache=True, _nrt=False)
def _plateau(px, py, pz, ddx, ddy, ddz, dx, dy, dz, lights, prm):
    """§5.2: ``diffusion * sum_l I_l + sum_l I_l cos^n(theta_l)``."""
    light_kind, light_vec, light_rgb = lights
    diff = prm[P_DIFFUSION]
    n = prm[P_COS_POWER]
    cr = 0.0
    cg = 0.0
    cb = 0.0
    # cos(theta) of plateau_theta without its arc cosines: cos(a_v - a_l) = c_v c_l + s_v s_l
    # (angles in [0, pi], so the sines are the non-negative roots); the same numbers to rounding
    c_v = min(max(-dx * ddx + -dy * ddy + -dz * ddz, -1.0), 1.0)
    s_v = math.sqrt(1.0 - c_v * c_v)
    n_int = int_exponent(n)
    for k in range(len(light_kind)):
        lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
        c_l = min(max(lx * ddx + ly * ddy + lz * ddz, -1.0), 1.0)
        c = c_v * c_l + s_v * math.sqrt(1.0 - c_l * c_l)
        w = diff + (power(c, n, n_int) if c > 0.0 else 0.0)
        cr += w * light_rgb[k, 0]
        cg += w * light_rgb[k, 1]
        cb += w * light_rgb[k, 2]
    return cr, cg, cb, prm[P_PB_OPACITY]


@njit(cache=True, _nrt=False)
def _diffuse(k_obj, px, py, pz, nx, ny, nz, objs, lights, env, prm, tmp):
    """Opaque object: ``albedo (E(n) + sum_l I_l max(0, n . -l) V_l)``, V from shadow rays; under a
    map or the studio ``E(n)`` is the map's irradiance (lights.irradiance_map), under a sky or a
    constant the environment in the normal's direction."""
    light_kind, light_vec, light_rgb = lights
    env_kind, env_cols, env_up, env_tex, env_irr = env
    col = objs[2]
    if env_kind[0] == ENV_MAP:
        map_texel(env_cols, env_irr, nx, ny, nz, tmp[8:11])
    else:
        environment_lookup(env_kind, env_cols, env_up, env_tex, nx, ny, nz, tmp[8:11])
    cr, cg, cb = tmp[8], tmp[9], tmp[10]
    eps = prm[P_EPS]
    for k in range(len(light_kind)):
        lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
        c = -(nx * lx + ny * ly + nz * lz)
        if c > 0.0 and not occluded(px + eps * nx, py + eps * ny, pz + eps * nz, -lx, -ly, -lz,
                                    dist, eps, objs):
            cr += c * light_rgb[k, 0]
            cg += c * light_rgb[k, 1]
            cb += c * light_rgb[k, 2]
    return col[k_obj, 0] * cr, col[k_obj, 1] * cg, col[k_obj, 2] * cb, 1.0


@njit(cache=True, _nrt=False)
def _nee_candidate(t, mx, my, mz, vr, vg, vb, tmp):
    """Offer a reached film or pane at distance t, mirror direction m, to the films' next event:
    weight ``w = luma(v)``, ``v`` the path's throughput to it times its reflectance times the
    environment in m. The reservoir keeps one candidate with probability ``w / sum w`` from one
    uniform number (kept: ``u < w / W`` rescaled to ``u W / w``; passed: ``(u - w/W) / (1 - w/W)``)."""
    w = _luma(vr, vg, vb)
    if not w > 0.0:
        return
    W = tmp[T_NEE_W] + w
    tmp[T_NEE_W] = W
    f = w / W
    u = tmp[T_NEE_U]
    if u < f:
        tmp[T_NEE_U] = u / f
        tmp[T_NEE_WK] = w
        tmp[T_NEE_T] = t
        tmp[T_NEE_R] = mx
        tmp[T_NEE_R + 1] = my
        tmp[T_NEE_R + 2] = mz
        tmp[T_NEE_V] = vr
        tmp[T_NEE_V + 1] = vg
        tmp[T_NEE_V + 2] = vb
    else:
        tmp[T_NEE_U] = (u - f) / (1.0 - f)


@njit(cache=True, _nrt=False)
def _path_point(kind, rule, t, dx, dy, dz, nx, ny, nz, qx, qy, qz, s0, s1, k_obj, objs, films, env, prm, tmp,
                acc):
    """A shading point in event or shadow mode (the module docstring's last paragraph)."""
    if acc[3] <= 0.0:  # the walk has already stopped at an event
        return
    if kind == BACKGROUND:
        if tmp[T_MODE] == MODE_SHADOW:
            return  # the shadow ray got through
        rr = rg = rb = 1.0
    elif kind == OBJECT and rule != RULE_GLASS:
        rr = rg = rb = 1.0
    elif kind == PLATEAU_BORDER:
        rr = rg = rb = prm[P_PB_OPACITY]
    elif kind == OBJECT:
        rr = rg = rb = film_R(dx * nx + dy * ny + dz * nz, _pane_ior(k_obj, objs, prm))
    elif len(films[0]) > 0:
        t_nm = films[0][s0] if kind == FILM else 0.5 * (films[0][s0] + films[0][s1])
        rr, rg, rb = lookup_rgb(films[1], prm[P_FILM_TMAX], t_nm, dx * nx + dy * ny + dz * nz)
    else:
        rr = rg = rb = film_R(dx * nx + dy * ny + dz * nz, prm[P_IOR])
    if tmp[T_MODE] == MODE_SHADOW:
        acc[0] *= 1.0 - rr
        acc[1] *= 1.0 - rg
        acc[2] *= 1.0 - rb
        acc[3] = max(acc[0], max(acc[1], acc[2]))
        return
    # event mode: scatter here with probability p (given that no earlier point took the path),
    # decided by the walk's one uniform number u: the path stops at the first point where the
    # probability of having passed every point so far, prod (1 - p_i), falls below u. acc[3]
    # holds that product divided by u. The weights R / p and (1 - R) / (1 - p) keep it unbiased
    # for any p; a film or pane takes p = (r + g) / 2 with r its reflectance (of a coloured film,
    # its largest channel: then no channel's R_c / p exceeds 2; the luminance let a saturated
    # interference colour's weight grow to several times that, and dry's variance was 1.5-3 x,
    # docs/render.md) and g the share of its reflection in what it shows, guessed from the
    # environment in the mirror and the straight direction, ``g = r E(m) / (r E(m) + (1 - r)
    # E(d))``: a film that mirrors a bright box is chosen to reflect more often (less noise).
    # Where the films' next event runs (``tmp[T_NEE_ON]``, foamlab/render/path.py) the film is
    # offered to its reservoir instead and reflects with plain p: that light is then found by a
    # shadow walk, and the guide's paths towards it would add nothing.
    if rr == rg and rg == rb:
        p = min(max(rr, 0.0), 1.0)
    else:
        p = min(max(max(rr, max(rg, rb)), 0.0), 1.0)
    if (kind == FILM or kind == SEPARATING_FILM or kind == OBJECT) and 0.0 < p < 1.0:
        env_kind, env_cols, env_up, env_tex, env_irr = env
        dn = dx * nx + dy * ny + dz * nz
        mx, my, mz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
        environment_lookup(env_kind, env_cols, env_up, env_tex, mx, my, mz, tmp[8:11])
        em = _luma(tmp[8], tmp[9], tmp[10])
        if tmp[T_NEE_ON] != 0.0:
            _nee_candidate(t, mx, my, mz, acc[0] * rr * tmp[8], acc[1] * rg * tmp[9], acc[2] * rb * tmp[10], tmp)
        else:
            environment_lookup(env_kind, env_cols, env_up, env_tex, dx, dy, dz, tmp[8:11])
            ed = _luma(tmp[8], tmp[9], tmp[10])
            a = p * em
            b = (1.0 - p) * ed
            if a + b > 0.0:
                p = 0.5 * p + 0.5 * a / (a + b)
    if p >= 1.0 or acc[3] * (1.0 - p) < 1.0:
        tmp[T_EV_W] = 1.0
        tmp[T_EV_W + 1] = 1.0
        tmp[T_EV_W + 2] = 1.0
        if p > 0.0 and p < 1.0:
            tmp[T_EV_W] = rr / p
            tmp[T_EV_W + 1] = rg / p
            tmp[T_EV_W + 2] = rb / p
        tmp[T_EV_KIND] = kind
        tmp[T_EV_RULE] = rule
        tmp[T_EV_T] = t
        if kind == OBJECT and rule != RULE_BODY and nx * dx + ny * dy + nz * dz > 0.0:
            nx, ny, nz = -nx, -ny, -nz
        tmp[T_EV_N] = nx
        tmp[T_EV_N + 1] = ny
        tmp[T_EV_N + 2] = nz
        tmp[T_EV_Q] = qx
        tmp[T_EV_Q + 1] = qy
        tmp[T_EV_Q + 2] = qz
        tmp[T_EV_S0] = s0
        tmp[T_EV_OBJ] = k_obj
        acc[3] = 0.0
        return
    acc[3] *= 1.0 - p
    q = 1.0 / (1.0 - p)
    acc[0] *= (1.0 - rr) * q
    acc[1] *= (1.0 - rg) * q
    acc[2] *= (1.0 - rb) * q


@njit(cache=True, _nrt=False)
def _record_point(kind, rule, t, ox, oy, oz, dx, dy, dz, nx, ny, nz, qx, qy, qz, s0, s1, s2, rec, nrec):
    """Record a shading point without shading it (``rec_rgb`` zero): a shadow-mode walk with
    ``rec_on`` lists the points the radiance cache's estimator composites itself
    (foamlab/render/cache.py), stopping where their transmittance falls below ``min_t``."""
    rec_t, rec_kind, rec_rule, rec_pos, rec_n, rec_dir, rec_sph, rec_rgb = rec
    rec_t[nrec] = t
    rec_kind[nrec] = kind
    rec_rule[nrec] = rule
    if t == np.inf:
        rec_pos[nrec, 0], rec_pos[nrec, 1], rec_pos[nrec, 2] = np.inf, np.inf, np.inf
    else:
        rec_pos[nrec, 0], rec_pos[nrec, 1], rec_pos[nrec, 2] = ox + t * dx, oy + t * dy, oz + t * dz
    rec_n[nrec, 0], rec_n[nrec, 1], rec_n[nrec, 2] = nx, ny, nz
    rec_dir[nrec, 0], rec_dir[nrec, 1], rec_dir[nrec, 2] = qx, qy, qz
    rec_sph[nrec, 0], rec_sph[nrec, 1], rec_sph[nrec, 2] = s0, s1, s2
    rec_rgb[nrec, 0], rec_rgb[nrec, 1], rec_rgb[nrec, 2], rec_rgb[nrec, 3] = 0.0, 0.0, 0.0, 0.0
    return nrec + 1


@njit(cache=True, _nrt=False)
def _emit(kind, rule, t, ox, oy, oz, dx, dy, dz, nx, ny, nz, qx, qy, qz, s0, s1, s2, k_obj,
          objs, films, lights, env, prm, tmp, acc, rec, rec_on, nrec, pm):
    """Shade one shading point, composite it front to back (``L += T c``, ``T *= 1 - a``) and
    record it when asked. ``n`` is the surface normal, ``q`` a Plateau border's principal
    direction. Returns the new record count. In event and shadow mode: :func:`_path_point`.

    Callers pass ``kind``, ``rule`` and the ``-1`` placeholders as ``np.int64``, never as literals:
    numba compiles a called function once per combination of literal arguments, and the nine call
    sites' literals made eleven copies of this function (and of ``_path_point``) a render mode,
    each compiled with its callees, for a few comparisons saved a shading point."""
    if pm is not None:
        _path_point(kind, rule, t, dx, dy, dz, nx, ny, nz, qx, qy, qz, s0, s1, k_obj, objs, films, env, prm,
                    tmp, acc)
        if rec_on and nrec < len(rec[0]):  # a shadow walk that records its points (the radiance cache's)
            nrec = _record_point(kind, rule, t, ox, oy, oz, dx, dy, dz, nx, ny, nz, qx, qy, qz, s0, s1, s2, rec,
                                 nrec)
        return nrec
    if t == np.inf:
        px, py, pz = np.inf, np.inf, np.inf
    else:
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    if (kind == FILM or kind == SEPARATING_FILM) and len(films[0]) > 0:
        t_nm = films[0][s0] if kind == FILM else 0.5 * (films[0][s0] + films[0][s1])
        cr, cg, cb, a = _iridescent(px, py, pz, nx, ny, nz, dx, dy, dz, t_nm, films[1], lights, env,
                                    prm, tmp)
    elif kind == FILM or kind == SEPARATING_FILM:
        cr, cg, cb, a = _reflective(px, py, pz, nx, ny, nz, dx, dy, dz, prm[P_IOR], lights, env, prm, tmp)
    elif kind == PLATEAU_BORDER:
        cr, cg, cb, a = _plateau(px, py, pz, qx, qy, qz, dx, dy, dz, lights, prm)
    elif kind == OBJECT and rule == RULE_GLASS:
        cr, cg, cb, a = _reflective(px, py, pz, nx, ny, nz, dx, dy, dz, _pane_ior(k_obj, objs, prm), lights,
                                    env, prm, tmp)
    elif kind == OBJECT and rule == RULE_BODY:
        if objs[1][k_obj] == APP_SOLID:  # the §5 image draws a glass sphere as panes
            cr, cg, cb, a = _reflective(px, py, pz, nx, ny, nz, dx, dy, dz, _pane_ior(k_obj, objs, prm),
                                        lights, env, prm, tmp)
        elif nx * dx + ny * dy + nz * dz < 0.0:  # a liquid, entering
            cr, cg, cb, a = _liquid(k_obj, ox, oy, oz, px, py, pz, nx, ny, nz, dx, dy, dz, objs, lights, env,
                                    prm, tmp)
        else:  # a liquid left (the ray started inside): nothing drawn
            cr, cg, cb, a = 0.0, 0.0, 0.0, 0.0
    elif kind == OBJECT:
        if nx * dx + ny * dy + nz * dz > 0.0:
            nx, ny, nz = -nx, -ny, -nz
        cr, cg, cb, a = _diffuse(k_obj, px, py, pz, nx, ny, nz, objs, lights, env, prm, tmp)
    else:
        env_kind, env_cols, env_up, env_tex, env_irr = env
        environment_lookup(env_kind, env_cols, env_up, env_tex, dx, dy, dz, tmp[8:11])
        cr, cg, cb, a = tmp[8], tmp[9], tmp[10], 1.0
    T = acc[3]
    acc[0] += T * cr
    acc[1] += T * cg
    acc[2] += T * cb
    acc[3] = T * (1.0 - a)
    if rec_on and nrec < len(rec[0]):
        rec_t, rec_kind, rec_rule, rec_pos, rec_n, rec_dir, rec_sph, rec_rgb = rec
        rec_t[nrec] = t
        rec_kind[nrec] = kind
        rec_rule[nrec] = rule
        rec_pos[nrec, 0], rec_pos[nrec, 1], rec_pos[nrec, 2] = px, py, pz
        rec_n[nrec, 0], rec_n[nrec, 1], rec_n[nrec, 2] = nx, ny, nz
        rec_dir[nrec, 0], rec_dir[nrec, 1], rec_dir[nrec, 2] = qx, qy, qz
        rec_sph[nrec, 0], rec_sph[nrec, 1], rec_sph[nrec, 2] = s0, s1, s2
        rec_rgb[nrec, 0], rec_rgb[nrec, 1], rec_rgb[nrec, 2], rec_rgb[nrec, 3] = cr, cg, cb, a
        nrec += 1
    return nrec


@njit(cache=True, _nrt=False)
def _pane_ior(k_obj, objs, prm):
    """A glass pane's index: the object's ``ior``, else the render section's ``glass_ior``."""
    ior = objs[6][k_obj, M_IOR]
    return ior if ior > 0.0 else prm[P_GLASS_IOR]


@njit(cache=True, _nrt=False)
def _flush_glass(t_limit, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env, prm, work, rec, rec_on,
                 nrec, pm):
    """Composite the glass panes in front of ``t_limit``; returns (next pane, record count)."""
    g_t, g_n, g_obj, tmp, acc = work[7], work[8], work[9], work[10], work[11]
    app = objs[1]
    none = np.int64(-1)  # not a literal -1: see _emit
    while gh < ng and g_t[gh] < t_limit and acc[3] >= prm[P_MIN_T]:
        k = g_obj[gh]
        rule = RULE_BODY if app[k] == APP_SOLID or app[k] == APP_LIQUID else RULE_GLASS
        nrec = _emit(np.int64(OBJECT), rule, g_t[gh], ox, oy, oz, dx, dy, dz, g_n[gh, 0], g_n[gh, 1], g_n[gh, 2],
                     0.0, 0.0, 0.0, g_obj[gh], none, none, g_obj[gh], objs, films, lights, env, prm, tmp, acc, rec,
                     rec_on, nrec, pm)
        gh += 1
    return gh, nrec


@njit(cache=True, _nrt=False)
def _facing(nx, ny, nz, dx, dy, dz):
    """The normal turned to face the incoming ray (``n . d <= 0``)."""
    if nx * dx + ny * dy + nz * dz > 0.0:
        return -nx, -ny, -nz
    return nx, ny, nz


# --------------------------------------------------------------------------------- the walk

@njit(cache=True, _nrt=False)
def walk_ray(ox, oy, oz, dx, dy, dz, tmin, tend, geo, grid, objs, lights, env, prm, work, rec, rec_on, pm):
    """Trace one unit ray on ``(tmin, tend)``: the §5 rules over its sphere intersections in order,
    object hits, compositing. Leaves the radiance in ``work[11][0:3]`` (``[3]`` is the
    transmittance left) and returns the number of recorded shading points (when ``rec_on``).
    ``pm``: ``None`` for the §5 image (numba compiles that case on its own, with the path-mode
    branches pruned), else any array: then ``work[10][T_MODE]`` says event or shadow mode and
    ``work[11][0:3]`` is the throughput's change (event) or the transmittance (shadow), see the
    module docstring."""
    centers, radii, clip_start, clip_planes, film_nm, film_rgb = geo
    films = (film_nm, film_rgb)
    g_lo, g_cell, g_dims, c_start, c_items = grid
    ev_t, ev_s, ev_e, ev_n, in_s, in_t, in_n, g_t, g_n, g_obj, tmp, acc, _m, mbox = work
    stamp = mbox[0] + 1  # this walk's number: each sphere is tested once a walk
    mbox[0] = stamp
    if pm is None:
        acc[0] = 0.0
        acc[1] = 0.0
        acc[2] = 0.0
        acc[3] = 1.0
    else:
        acc[0] = 1.0
        acc[1] = 1.0
        acc[2] = 1.0
        acc[3] = 1.0
        if tmp[T_MODE] == MODE_EVENT:
            acc[3] = 1.0 / max(tmp[T_U], 1e-300)
    nrec = np.int64(0)
    w = prm[P_WIDTH]
    min_t = prm[P_MIN_T]
    none = np.int64(-1)  # not a literal -1: see _emit

    t_op, k_op, ng = object_hits(ox, oy, oz, dx, dy, dz, tmin, tend, objs, g_t, g_n, g_obj,
                                 tmp[11:14])
    opx, opy, opz = tmp[11], tmp[12], tmp[13]
    gh = np.int64(0)
    tmax = min(t_op, tend)

    # ---- grid walk set-up (3D-DDA, Amanatides & Woo)
    h = g_cell[0]
    inv_h = g_cell[1]
    cells_left = False
    ix = iy = iz = 0
    sx = sy = sz = 0
    tmx = tmy = tmz = np.inf
    tdx = tdy = tdz = np.inf
    if len(radii) > 0:
        te, tx = ray_box(ox, oy, oz, dx, dy, dz, g_lo, g_dims, h)
        ts = max(te, tmin)
        if ts <= tx and ts <= tmax:
            cells_left = True
            ix = min(max(int(math.floor((ox + ts * dx - g_lo[0]) * inv_h)), 0), g_dims[0] - 1)
            iy = min(max(int(math.floor((oy + ts * dy - g_lo[1]) * inv_h)), 0), g_dims[1] - 1)
            iz = min(max(int(math.floor((oz + ts * dz - g_lo[2]) * inv_h)), 0), g_dims[2] - 1)
            if dx > 0.0:
                sx, tmx, tdx = 1, (g_lo[0] + (ix + 1) * h - ox) / dx, h / dx
            elif dx < 0.0:
                sx, tmx, tdx = -1, (g_lo[0] + ix * h - ox) / dx, -h / dx
            if dy > 0.0:
                sy, tmy, tdy = 1, (g_lo[1] + (iy + 1) * h - oy) / dy, h / dy
            elif dy < 0.0:
                sy, tmy, tdy = -1, (g_lo[1] + iy * h - oy) / dy, -h / dy
            if dz > 0.0:
                sz, tmz, tdz = 1, (g_lo[2] + (iz + 1) * h - oz) / dz, h / dz
            elif dz < 0.0:
                sz, tmz, tdz = -1, (g_lo[2] + iz * h - oz) / dz, -h / dz
    processed = False
    head = 0
    tail = 0
    n_in = 0
    iv = tmp[0:8]

    have_prev = False
    prev_t = 0.0
    prev_s = none
    pnx = pny = pnz = 0.0
    pend = False
    pend_t = 0.0
    pend_s = none
    qnx = qny = qnz = 0.0

    while True:
        # ---- make the front event final: walk cells, testing their spheres, until it lies in a done cell
        while cells_left:
            tc_exit = min(tmx, min(tmy, tmz))
            if processed:
                if head < tail and ev_t[head] < tc_exit:
                    break
                if tc_exit >= tmax:
                    cells_left = False
                    break
                if tmx <= tmy and tmx <= tmz:
                    ix += sx
                    tmx += tdx
                elif tmy <= tmz:
                    iy += sy
                    tmy += tdy
                else:
                    iz += sz
                    tmz += tdz
                if ix < 0 or iy < 0 or iz < 0 or ix >= g_dims[0] or iy >= g_dims[1] or iz >= g_dims[2]:
                    cells_left = False
                    break
                processed = False
                tc_exit = min(tmx, min(tmy, tmz))
            # is this the last cell the ray visits before tmax or the grid's far side?
            last = tc_exit >= tmax
            if not last:
                if tmx <= tmy and tmx <= tmz:
                    nxt = ix + sx
                    last = nxt < 0 or nxt >= g_dims[0]
                elif tmy <= tmz:
                    nxt = iy + sy
                    last = nxt < 0 or nxt >= g_dims[1]
                else:
                    nxt = iz + sz
                    last = nxt < 0 or nxt >= g_dims[2]
            cid = ix + g_dims[0] * (iy + g_dims[1] * iz)
            for j in range(c_start[cid], c_start[cid + 1]):
                s = c_items[j]
                if mbox[s + 1] == stamp:
                    continue
                mbox[s + 1] = stamp
                if not clipped_interval(ox, oy, oz, dx, dy, dz, s, centers, radii, clip_start,
                                        clip_planes, iv):
                    continue
                t0 = iv[0]
                t1 = iv[1]
                if t1 <= tmin:
                    continue
                if max(t0, tmin) > tmax:
                    continue
                # insert the entry and (if before tmax) the exit, keeping ev sorted
                for e in range(2):
                    te_ = t0 if e == 0 else t1
                    if e == 1 and te_ > tmax:
                        break
                    if tail >= EVENT_CAP:  # compact, or drop when full
                        if head > 0:
                            for q in range(head, tail):
                                ev_t[q - head] = ev_t[q]
                                ev_s[q - head] = ev_s[q]
                                ev_e[q - head] = ev_e[q]
                                ev_n[q - head, 0] = ev_n[q, 0]
                                ev_n[q - head, 1] = ev_n[q, 1]
                                ev_n[q - head, 2] = ev_n[q, 2]
                            tail -= head
                            head = 0
                        else:
                            break
                    q = tail
                    while q > head and ev_t[q - 1] > te_:
                        ev_t[q] = ev_t[q - 1]
                        ev_s[q] = ev_s[q - 1]
                        ev_e[q] = ev_e[q - 1]
                        ev_n[q, 0] = ev_n[q - 1, 0]
                        ev_n[q, 1] = ev_n[q - 1, 1]
                        ev_n[q, 2] = ev_n[q - 1, 2]
                        q -= 1
                    ev_t[q] = te_
                    ev_s[q] = s
                    ev_e[q] = 1 - e
                    ev_n[q, 0] = iv[2 + 3 * e]
                    ev_n[q, 1] = iv[3 + 3 * e]
                    ev_n[q, 2] = iv[4 + 3 * e]
                    tail += 1
            processed = True
            if last:
                cells_left = False

        if head >= tail:
            break
        # ---- the next intersection along the ray
        t = ev_t[head]
        s = ev_s[head]
        entry = ev_e[head] == 1
        nx, ny, nz = ev_n[head, 0], ev_n[head, 1], ev_n[head, 2]
        head += 1

        if pend:  # rule 4's look-ahead: is this intersection a gap-case Plateau border?
            pend = False
            if not (entry and n_in == 0 and have_prev and prev_s != s and t - prev_t < w):
                gh, nrec = _flush_glass(pend_t, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env, prm,
                                        work, rec, rec_on, nrec, pm)
                nrec = _emit(np.int64(FILM), np.int64(4), pend_t, ox, oy, oz, dx, dy, dz, qnx, qny, qnz, 0.0, 0.0,
                             0.0, pend_s, none, none, none, objs, films, lights, env, prm, tmp, acc, rec, rec_on,
                             nrec, pm)
                if acc[3] < min_t:
                    return nrec

        if entry:
            if n_in == 0 and t >= tmin:
                gh, nrec = _flush_glass(t, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env, prm,
                                        work, rec, rec_on, nrec, pm)
                if have_prev and prev_s != s and t - prev_t < w:  # rule 1, gap case
                    qx, qy, qz = principal_direction2(pnx, pny, pnz, nx, ny, nz, dx, dy, dz)
                    nrec = _emit(np.int64(PLATEAU_BORDER), np.int64(1), t, ox, oy, oz, dx, dy, dz, nx, ny, nz, qx,
                                 qy, qz, prev_s, s, none, none, objs, films, lights, env, prm, tmp, acc, rec,
                                 rec_on, nrec, pm)
                else:  # rule 3, film entering
                    nrec = _emit(np.int64(FILM), np.int64(3), t, ox, oy, oz, dx, dy, dz, nx, ny, nz, 0.0, 0.0, 0.0,
                                 s, none, none, none, objs, films, lights, env, prm, tmp, acc, rec, rec_on, nrec,
                                 pm)
                if acc[3] < min_t:
                    return nrec
            if n_in < INSIDE_CAP:
                in_s[n_in] = s
                in_t[n_in] = t
                in_n[n_in, 0], in_n[n_in, 1], in_n[n_in, 2] = nx, ny, nz
                n_in += 1
        else:
            k = -1
            for q in range(n_in):
                if in_s[q] == s:
                    k = q
                    break
            if k >= 0:
                if n_in == 3 and k == 0:  # rule 2, triple case
                    if t >= tmin:
                        gh, nrec = _flush_glass(t, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env,
                                                prm, work, rec, rec_on, nrec, pm)
                        mat = work[12]
                        mat[:, :] = 0.0
                        for q in range(3):  # normals of the three films: unit c_i - c_j
                            c0 = in_s[q]
                            c1 = in_s[(q + 1) % 3]
                            a0, a1, a2, _ = _normalise(centers[c0, 0] - centers[c1, 0],
                                                       centers[c0, 1] - centers[c1, 1],
                                                       centers[c0, 2] - centers[c1, 2])
                            mat[0, 0] += a0 * a0
                            mat[0, 1] += a0 * a1
                            mat[0, 2] += a0 * a2
                            mat[1, 1] += a1 * a1
                            mat[1, 2] += a1 * a2
                            mat[2, 2] += a2 * a2
                        mat[1, 0] = mat[0, 1]
                        mat[2, 0] = mat[0, 2]
                        mat[2, 1] = mat[1, 2]
                        qx, qy, qz = smallest_eigenvector(mat)
                        nrec = _emit(np.int64(PLATEAU_BORDER), np.int64(2), t, ox, oy, oz, dx, dy, dz, nx, ny, nz,
                                     qx, qy, qz, in_s[0], in_s[1], in_s[2], none, objs, films, lights, env, prm,
                                     tmp, acc, rec, rec_on, nrec, pm)
                        if acc[3] < min_t:
                            return nrec
                elif n_in == 2 and k == 0:  # rule 5, separating film
                    ta = 0.5 * (in_t[1] + t)
                    if ta >= tmin:
                        gh, nrec = _flush_glass(ta, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env,
                                                prm, work, rec, rec_on, nrec, pm)
                        ax, ay, az = _facing(in_n[1, 0], in_n[1, 1], in_n[1, 2], dx, dy, dz)
                        bx, by, bz = _facing(nx, ny, nz, dx, dy, dz)
                        mx, my, mz, mn = _normalise(ax + bx, ay + by, az + bz)
                        if mn == 0.0:
                            mx, my, mz = -dx, -dy, -dz
                        nrec = _emit(np.int64(SEPARATING_FILM), np.int64(5), ta, ox, oy, oz, dx, dy, dz, mx, my,
                                     mz, 0.0, 0.0, 0.0, in_s[0], in_s[1], none, none, objs, films, lights, env,
                                     prm, tmp, acc, rec, rec_on, nrec, pm)
                        if acc[3] < min_t:
                            return nrec
                elif n_in == 1 and t >= tmin:  # rule 4 candidate: decide at the next intersection
                    pend = True
                    pend_t = t
                    pend_s = s
                    qnx, qny, qnz = nx, ny, nz
                for q in range(k, n_in - 1):
                    in_s[q] = in_s[q + 1]
                    in_t[q] = in_t[q + 1]
                    in_n[q, 0], in_n[q, 1], in_n[q, 2] = in_n[q + 1, 0], in_n[q + 1, 1], in_n[q + 1, 2]
                n_in -= 1
        have_prev = True
        prev_t = t
        prev_s = s
        pnx, pny, pnz = nx, ny, nz

    if pend:  # no next intersection: rule 4 holds
        gh, nrec = _flush_glass(pend_t, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env, prm, work,
                                rec, rec_on, nrec, pm)
        nrec = _emit(np.int64(FILM), np.int64(4), pend_t, ox, oy, oz, dx, dy, dz, qnx, qny, qnz, 0.0, 0.0, 0.0,
                     pend_s, none, none, none, objs, films, lights, env, prm, tmp, acc, rec, rec_on, nrec, pm)
        if acc[3] < min_t:
            return nrec
    gh, nrec = _flush_glass(tmax, gh, ng, ox, oy, oz, dx, dy, dz, objs, films, lights, env, prm, work, rec,
                            rec_on, nrec, pm)
    if acc[3] < min_t:
        return nrec
    if k_op >= 0:
        nrec = _emit(np.int64(OBJECT), np.int64(RULE_OPAQUE), t_op, ox, oy, oz, dx, dy, dz, opx, opy, opz, 0.0,
                     0.0, 0.0, k_op, none, none, k_op, objs, films, lights, env, prm, tmp, acc, rec, rec_on, nrec,
                     pm)
    else:
        nrec = _emit(np.int64(BACKGROUND), np.int64(RULE_BACKGROUND), np.inf, ox, oy, oz, dx, dy, dz, 0.0, 0.0,
                     0.0, 0.0, 0.0, 0.0, none, none, none, none, objs, films, lights, env, prm, tmp, acc, rec,
                     rec_on, nrec, pm)
    return nrec


def make_work(n_spheres: int):
    """Per-ray scratch arrays for :func:`walk_ray` over ``n_spheres`` flattened spheres (allocate
    once per row / thread)."""
    return make_work_nb(int(n_spheres))


def make_record(cap: int):
    """Arrays that record up to ``cap`` shading points (``shading_points``)."""
    return make_record_nb(int(cap))


@njit(cache=True)
def make_work_nb(n_spheres):
    """Per-ray scratch arrays for :func:`walk_ray`, made inside numba or from Python; the last is
    the walk's mailbox (``[0]`` the last walk's number, ``[1 + s]`` the last walk that tested
    sphere ``s``)."""
    return (np.empty(EVENT_CAP), np.empty(EVENT_CAP, np.int64), np.empty(EVENT_CAP, np.int64),
            np.empty((EVENT_CAP, 3)), np.empty(INSIDE_CAP, np.int64), np.empty(INSIDE_CAP),
            np.empty((INSIDE_CAP, 3)), np.empty(GLASS_CAP), np.empty((GLASS_CAP, 3)),
            np.empty(GLASS_CAP, np.int64), np.zeros(TMP_SIZE), np.zeros(4), np.zeros((3, 3)),
            np.zeros(n_spheres + 1, np.int64))


@njit(cache=True)
def thread_work_nb(mailboxes, n_spheres):
    """:func:`make_work_nb`'s arrays for the calling thread of a parallel image loop, with row
    ``numba.get_thread_id()`` of ``mailboxes`` (one row of ``n_spheres + 1`` a thread, zeroed once
    a render by :func:`mailboxes`) as the mailbox instead of a new zeroed one: a 100,000-bubble
    frame would otherwise clear 0.8 MB a row of pixels. Walk numbers keep counting up from row to
    row of one thread, so a stamp left by an earlier row is never taken for the current walk's. A
    thread whose id has no row in ``mailboxes`` (the pool grown since it was made), or mailboxes of
    another sphere count, get a fresh zeroed mailbox."""
    w = make_work_nb(0)
    tid = numba.get_thread_id()
    if tid < mailboxes.shape[0] and mailboxes.shape[1] == n_spheres + 1:
        mbox = mailboxes[tid]
    else:
        mbox = np.zeros(n_spheres + 1, np.int64)
    return (w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9], w[10], w[11], w[12], mbox)


def mailboxes(n_spheres: int) -> np.ndarray:
    """One zeroed mailbox row per thread of numba's pool as it is set now (:func:`thread_work_nb`)."""
    return np.zeros((numba.get_num_threads(), int(n_spheres) + 1), np.int64)


@njit(cache=True)
def make_record_nb(cap):
    return (np.empty(cap), np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty((cap, 3)),
            np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3), np.int64), np.empty((cap, 4)))
