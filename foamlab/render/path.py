"""Path mode (``render.mode = "path"``): light transport along the §5 reconstruction.

The paper's shader (shading.py, ``mode = "paper"``) shades every point a ray meets locally and
composites them; its §7 names "an actual simulation of the multiple scattering" as the next step.
Path mode is that step. It walks the same shading points with the same rules (:func:`walk_ray` in
*event* mode) and follows one path of light per sample, backwards from the camera:

- **Films** (rules 3-5) and **glass panes**: the path reflects in the mirror direction with the
  film's probability ``R`` (§5.1's incoherent two-interface Fresnel reflectance, or, with
  ``film_thickness``, the largest channel ``p`` of the interference colour ``R_rgb`` and then the
  weight ``R_rgb / p``, or ``(1 - R_rgb) / (1 - p)`` when it goes through; where the films' next
  event below is off, either probability is then guided by the environment, shading.py) and
  otherwise goes straight through (a film is thin: no refraction). The choice is made by one uniform number per walk: the
  path stops at the first point where the probability of having passed every point before,
  ``prod (1 - p_i)``, falls below it, which picks each point with its right probability.
- **Plateau borders** (rules 1-2) take the path with probability ``plateau_opacity`` (the share of
  the pixel's ray the border covers, as in §5) and scatter it as §3.5 / §5.2 describe: light
  along a border keeps the component of its direction along the border's principal direction
  ``d`` and leaves on the cone about ``d``. This holds exactly for light refracted or reflected
  by any surface that is a straight prism along ``d`` (its normals are all perpendicular to
  ``d``); the spread about the cone stands for the border's bending. The new direction is
  ``alpha = alpha_in + delta`` from ``d`` at a uniform azimuth, ``alpha_in`` the angle of the
  incoming direction and ``delta`` with density ``cos^n(delta) / C_n`` on ``(-pi/2, pi/2)``
  (``n = cos_power``, ``C_n = sqrt(pi) Gamma((n+1)/2) / Gamma(n/2+1)``); the phase function is
  that density per solid angle, :func:`phase_pdf`, and the path's weight is multiplied by
  ``plateau_color`` (the liquid's absorption across a border). The §5.2 diffusion term is not
  used: the multiple scattering it stands for is now simulated.
- **Opaque objects**: Lambertian, ``albedo / pi``, cosine-sampled.
- **Glass balls and liquids** (``RULE_BODY``, foamlab/render/objects.py): one smooth dielectric
  interface between air (index 1) and the body's ``ior``, entering when ``d . n < 0`` for the
  body's outward normal ``n``. The path reflects with the exact unpolarised Fresnel reflectance
  ``F = (r_s^2 + r_p^2) / 2`` (shading.fresnel; ``F = 1`` under total internal reflection), else
  refracts (Snell) with weight 1 either way. The path tracks the body it is in (-1 for air): inside
  a liquid its weight is multiplied by ``exp(-sigma t)`` per channel along each segment (``t`` the
  distance to the next event). No ``n^2`` radiance factor is applied: the bodies are closed and
  every path enters and leaves them (the factors cancel), as no light or environment is inside one.
  Bodies are not nested (a body inside a body is treated as entered from air). Each such event
  counts towards ``max_depth``.
- **The environment** ends the path with its radiance.

Next-event estimation at every border and opaque object: towards each light (point and
directional lights are delta lights, so this is the only way to reach them; a light of
``intensity I`` gives the irradiance ``pi I`` that foamlab's paper mode and the reference also use,
so a white diffuse plane facing it has radiance ``I``) and, for ``map`` environments, towards one
direction drawn from the environment's luminance (:func:`env_sample`: piecewise constant over its
texels, times their solid angle), combined with the direction sampling by the power heuristic
(Veach 1997). A shadow ray is a walk in *shadow* mode: opaque objects block it and every film,
border and glass pane it passes multiplies its transmittance by ``1 - R`` (per channel), so a
foam casts a soft, coloured shadow; glass balls and liquids block it (as Mitsuba's do). Films reflect lights only through such paths: a point or
directional light has no extent, so its mirror image in a film is not seen (as in the reference).

**The films' next event** (``film_next_event``, on by default). Films and panes are mirrors, so
the light they reflect cannot be sampled towards; without help it is found only when a path
happens to reflect at a film and then leave the foam towards something bright, and under a studio
those paths carry most of the noise (docs/render.md, "Where path mode's noise comes from"). So the
event walk of each segment (in air) also keeps, by weighted reservoir sampling with one uniform
number, one of the films and panes the path passes on it (or stops at), drawn with weight ``w_k =
luma(v_k)``, ``v_k = t_k R_k E(m_k)``: the segment's throughput to film ``k`` (the ``(1 - R) /
(1 - p)`` of the points before it), its reflectance and the environment in its mirror direction
``m_k``. A shadow walk along ``m_k`` then adds ``(W / w_k) v_k T(m_k)`` (``W = sum w``): an
unbiased estimate of ``sum_k t_k R_k T(m_k) E(m_k)``, the light that reaches the segment by one
reflection at one of its films and no further event, since each film is offered exactly when the
path reaches it. That light is therefore not counted again when a path's own film reflection
leaves the foam (the environment it meets after a film's reflection adds nothing). Without the
roulette below the estimate is at most ``W`` (per channel, times ``v_c / luma(v)``), whatever the
foam's shadow. Segments whose bound ``max(b) W`` (``b`` the path's throughput) is below ``theta``
take the shadow walk only with probability ``max(b) W / theta`` (and divide by it); ``theta`` is a
quarter of the environment's mean luminance (``env_mean_luminance``), so faint segments deep in a
path rarely pay for a walk.
The film's choice of reflecting is then its plain probability ``R`` (the guide by the environment
in the mirror and straight directions, shading.py, steered paths towards light that the next
event now finds itself). Inside a glass ball or a liquid (shadow walks are blocked there) the
segment keeps the path's own estimate and the guide.

The path ends after ``max_depth`` scattering events (reflections, border and object bounces;
going through a film is not one), or by Russian roulette from ``roulette_depth`` on: it goes on
with probability ``q = min(0.95, max(weight))`` and its weight is divided by ``q`` (unbiased).
Every random number is a hash of (seed, pixel, sample, counter) (sampling.py): the same seed gives
the same image on any number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


from .image import luminance
from .lights import ENV_MAP, environment_lookup, light_travel
from .sampling import cosine_hemisphere, hash_uniform, orthonormal, pixel_ray, scattered
from .objects import M_IOR, M_SIGMA
from .shading import (BACKGROUND, FILM, MODE_EVENT, MODE_SHADOW, OBJECT, P_COS_POWER, P_EPS, P_GLASS_IOR,
                      P_MAX_DEPTH, P_PC_R, P_PHASE_NORM, P_RR_DEPTH, PLATEAU_BORDER, RULE_BODY, RULE_GLASS,
                      P_NEE_THETA, SEPARATING_FILM, _luma, fresnel,
                      T_EV_KIND, T_EV_N, T_EV_OBJ, T_EV_Q, T_EV_RULE, T_EV_T, T_EV_W, T_MODE, T_NEE_ON, T_NEE_R, T_NEE_T,
                      T_NEE_U, T_NEE_V, T_NEE_W, T_NEE_WK, T_U, make_record_nb,
                      thread_work_nb, walk_ray)

_PATH_STREAM = 1 << 40  # counters of path mode's numbers start here (the camera jitter uses 2s, 2s+1)


def phase_norm(n: float) -> float:
    """``C_n``: the integral of ``cos^n`` over ``(-pi/2, pi/2)``."""
    return math.sqrt(math.pi) * math.exp(math.lgamma((n + 1.0) / 2.0) - math.lgamma(n / 2.0 + 1.0))


# ------------------------------------------------------------------------ random numbers

@njit(cache=True, _nrt=False)
def _next(key):
    """The next uniform number of a path (key: seed, pixel, counter)."""
    u = hash_uniform(key[0], key[1], key[2])
    key[2] += np.uint64(1)
    return u


# --------------------------------------------------------------------- the border's phase

@njit(cache=True, _nrt=False)
def _delta_pdf(delta, n, norm):
    if abs(delta) >= 0.5 * math.pi:
        return 0.0
    return math.cos(delta) ** n / norm


@njit(cache=True, _nrt=False)
def phase_pdf(dx, dy, dz, qx, qy, qz, wx, wy, wz, n, norm):
    """Density per solid angle of the new direction w of a path arriving along d at a Plateau border
    with principal direction q (all unit): ``sum_k p_delta(alpha_k - alpha_in) / (2 pi sin
    alpha_w)`` over the three angles ``alpha_k`` (``alpha_w``, ``-alpha_w``, ``2 pi - alpha_w``)
    whose ray from q points along w."""
    a_in = math.acos(min(1.0, max(-1.0, dx * qx + dy * qy + dz * qz)))
    cw = min(1.0, max(-1.0, wx * qx + wy * qy + wz * qz))
    a_w = math.acos(cw)
    s = max(math.sqrt(max(0.0, 1.0 - cw * cw)), 1e-7)
    tot = (_delta_pdf(a_w - a_in, n, norm) + _delta_pdf(-a_w - a_in, n, norm)
           + _delta_pdf(2.0 * math.pi - a_w - a_in, n, norm))
    return tot / (2.0 * math.pi * s)


@njit(cache=True, _nrt=False)
def _sample_delta(n, key):
    """delta with density cos^n(delta) / C_n on (-pi/2, pi/2), by rejection: from a uniform
    proposal for n < 2, else from the normal N(0, 1/n), which bounds it (ln cos x <= -x^2/2)."""
    for _ in range(256):
        if n < 2.0:
            d = math.pi * (_next(key) - 0.5)
            if _next(key) < math.cos(d) ** n:
                return d
        else:
            u1 = max(_next(key), 1e-300)
            u2 = _next(key)
            d = math.sqrt(-2.0 * math.log(u1) / n) * math.cos(2.0 * math.pi * u2)
            if abs(d) < 0.5 * math.pi and _next(key) * math.exp(-0.5 * n * d * d) < math.cos(d) ** n:
                return d
    return 0.0


@njit(cache=True, _nrt=False)
def phase_sample(dx, dy, dz, qx, qy, qz, n, key, u_phi=-1.0):
    """A new direction for a path arriving along d at a border with principal direction q (the
    azimuth from ``u_phi`` when it is given, >= 0)."""
    a = math.acos(min(1.0, max(-1.0, dx * qx + dy * qy + dz * qz))) + _sample_delta(n, key)
    phi = 2.0 * math.pi * (u_phi if u_phi >= 0.0 else _next(key))
    e1x, e1y, e1z, e2x, e2y, e2z = orthonormal(qx, qy, qz)
    ca, sa = math.cos(a), math.sin(a)
    cp, sp = math.cos(phi), math.sin(phi)
    return (ca * qx + sa * (cp * e1x + sp * e2x), ca * qy + sa * (cp * e1y + sp * e2y),
            ca * qz + sa * (cp * e1z + sp * e2z))


# --------------------------------------------------------------- environment sampling

def env_distribution(env):
    """What :func:`env_sample` needs for the walk's ``env`` tuple: ``(active (1,) int64, row cdf
    (H+1,), column cdfs (H, W+1), cell pdf (H, W) per solid angle)``. Active only for a ``map``
    (a sky or a constant is smooth: direction sampling alone serves it). The cells are the
    texels' (rows centred on polar angles ``pi j / (H - 1)``, columns on azimuths
    ``2 pi (i + 1/2) / W``); a cell's weight is its luminance, plus 0.1 % of the mean so that no
    direction has density 0, times its solid angle."""
    kind, _frame, _up, tex, _irr = env
    if int(kind[0]) != ENV_MAP or tex.shape[0] < 2:
        z = np.zeros((1, 2))
        return (np.zeros(1, np.int64), np.array([0.0, 1.0]), z, np.ones((1, 1)))
    h, w = tex.shape[0], tex.shape[1]
    lum = luminance(tex)
    lum = lum + 1e-3 * max(float(lum.mean()), 1e-12)
    d = math.pi / (h - 1)
    th = np.arange(h) * d
    lo = np.clip(th - 0.5 * d, 0.0, math.pi)
    hi = np.clip(th + 0.5 * d, 0.0, math.pi)
    omega = (2.0 * math.pi / w) * (np.cos(lo) - np.cos(hi))  # (H,)
    wgt = lum * omega[:, None]
    rows = wgt.sum(axis=1)
    total = float(rows.sum())
    rcdf = np.concatenate([[0.0], np.cumsum(rows)]) / total
    rcdf[-1] = 1.0
    ccdf = np.concatenate([np.zeros((h, 1)), np.cumsum(wgt, axis=1)], axis=1) / rows[:, None]
    ccdf[:, -1] = 1.0
    pdf = wgt / total / omega[:, None]
    return (np.ones(1, np.int64), np.ascontiguousarray(rcdf), np.ascontiguousarray(ccdf),
            np.ascontiguousarray(pdf))


@njit(cache=True, _nrt=False)
def env_pdf(env, envd, wx, wy, wz):
    """Density per solid angle of :func:`env_sample` in world direction w."""
    frame = env[1]
    pdf = envd[3]
    h, w = pdf.shape[0], pdf.shape[1]
    vx = frame[0, 0] * wx + frame[0, 1] * wy + frame[0, 2] * wz
    vy = frame[1, 0] * wx + frame[1, 1] * wy + frame[1, 2] * wz
    vz = frame[2, 0] * wx + frame[2, 1] * wy + frame[2, 2] * wz
    theta = math.acos(max(-1.0, min(1.0, vy)))
    u = math.atan2(vx, -vz) * (0.5 / math.pi)
    u -= math.floor(u)
    j = min(max(int(math.floor(theta * (h - 1) / math.pi + 0.5)), 0), h - 1)
    i = min(int(u * w), w - 1)
    return pdf[j, i]


@njit(cache=True, _nrt=False)
def env_sample(env, envd, key, u1=-1.0, u2=-1.0):
    """A world direction drawn from the map's luminance (the cell from ``u1``, ``u2`` when they are
    given, >= 0); returns (x, y, z, pdf)."""
    frame = env[1]
    rcdf, ccdf, pdf = envd[1], envd[2], envd[3]
    h, w = pdf.shape[0], pdf.shape[1]
    if u1 < 0.0:
        u1 = _next(key)
        u2 = _next(key)
    j = min(max(np.searchsorted(rcdf, u1, side="right") - 1, 0), h - 1)
    i = min(max(np.searchsorted(ccdf[j], u2, side="right") - 1, 0), w - 1)
    d = math.pi / (h - 1)
    lo = min(max(j * d - 0.5 * d, 0.0), math.pi)
    hi = min(max(j * d + 0.5 * d, 0.0), math.pi)
    c = math.cos(lo) - _next(key) * (math.cos(lo) - math.cos(hi))
    s = math.sqrt(max(0.0, 1.0 - c * c))
    phi = 2.0 * math.pi * (i + _next(key)) / w
    vx, vy, vz = math.sin(phi) * s, c, -math.cos(phi) * s
    # world = frame^T local
    x = frame[0, 0] * vx + frame[1, 0] * vy + frame[2, 0] * vz
    y = frame[0, 1] * vx + frame[1, 1] * vy + frame[2, 1] * vz
    z = frame[0, 2] * vx + frame[1, 2] * vy + frame[2, 2] * vz
    return x, y, z, pdf[j, i]


@njit(cache=True)
def env_mean_luminance(env, n=4096):
    """The environment's mean luminance over the sphere of directions, from ``n`` directions of a
    Fibonacci lattice (equal areas): the scale of the films' next event's roulette."""
    env_kind, env_cols, env_up, env_tex, _env_irr = env
    out = np.zeros(3)
    tot = 0.0
    ga = math.pi * (3.0 - math.sqrt(5.0))
    for i in range(n):
        z = 1.0 - (2.0 * i + 1.0) / n
        r = math.sqrt(max(0.0, 1.0 - z * z))
        environment_lookup(env_kind, env_cols, env_up, env_tex, r * math.cos(ga * i), r * math.sin(ga * i), z, out)
        tot += _luma(out[0], out[1], out[2])
    return tot / n


# ------------------------------------------------------------------------------- the path

@njit(cache=True, _nrt=False)
def _transmittance(px, py, pz, wx, wy, wz, tmin, dist, geo, grid, objs, lights, env, prm, work, rec):
    """Transmittance (r, g, b) of the foam and objects from p along w up to ``dist``."""
    tmp, acc = work[10], work[11]
    tmp[T_MODE] = MODE_SHADOW
    no_rec = np.bool_(False)  # a plain bool, as from Python: walk_ray compiles once (see _emit)
    walk_ray(px, py, pz, wx, wy, wz, tmin, dist, geo, grid, objs, lights, env, prm, work, rec, no_rec, tmp)
    return acc[0], acc[1], acc[2]


@njit(cache=True, _nrt=False)
def _mis(a, b):
    """Power heuristic weight of a strategy with density a against one with density b."""
    a2 = a * a
    return a2 / (a2 + b * b)


@njit(cache=True, _nrt=False)
def _film_next_event(ox, oy, oz, dx, dy, dz, b_max, theta, geo, grid, objs, lights, env, prm, work, rec, key):
    """The films' next event for the segment just walked (module docstring): the light of the
    environment that the reached film drawn by the walk's reservoir (``tmp[T_NEE_*]``) reflects
    along its mirror direction, through the foam's transmittance, divided by its probability
    ``w / W``; taken with probability ``q = min(1, b_max W / theta)`` and divided by it. Returns the
    (r, g, b) to multiply by the path's throughput at the segment's start; keeps ``acc[0:3]``."""
    tmp, acc = work[10], work[11]
    W = tmp[T_NEE_W]
    q = min(1.0, b_max * W / theta)
    if q < 1.0 and _next(key) >= q:
        return 0.0, 0.0, 0.0
    s = W / (tmp[T_NEE_WK] * q)
    tk = tmp[T_NEE_T]
    mx, my, mz = tmp[T_NEE_R], tmp[T_NEE_R + 1], tmp[T_NEE_R + 2]
    vr, vg, vb = tmp[T_NEE_V], tmp[T_NEE_V + 1], tmp[T_NEE_V + 2]
    ar, ag, ab = acc[0], acc[1], acc[2]  # the segment's own weights, which the shadow walk overwrites
    tr, tg, tb = _transmittance(ox + tk * dx, oy + tk * dy, oz + tk * dz, mx, my, mz, 10.0 * prm[P_EPS], np.inf,
                                geo, grid, objs, lights, env, prm, work, rec)
    acc[0], acc[1], acc[2] = ar, ag, ab
    return s * vr * tr, s * vg * tg, s * vb * tb


@njit(cache=True, _nrt=False)
def trace_path(ox, oy, oz, dx, dy, dz, geo, grid, objs, lights, env, envd, prm, work, rec, key, first, out):
    """Radiance (into ``out[0:3]``) of one path from o along the unit d (module docstring).
    ``first``: the uniform numbers of the path's first scattering (the choice along the camera ray,
    the environment sample, the new direction), stratified over the pixel's samples by the caller."""
    tmp, acc = work[10], work[11]
    no_rec = np.bool_(False)  # as in _transmittance
    light_kind, light_vec, light_rgb = lights
    col = objs[2]
    mat = objs[6]
    env_kind, env_cols, env_up, env_tex, _env_irr = env
    env_is = envd[0][0] == 1
    n_cos = prm[P_COS_POWER]
    norm = prm[P_PHASE_NORM]
    max_depth = int(prm[P_MAX_DEPTH])
    rr_depth = int(prm[P_RR_DEPTH])
    teps = 10.0 * prm[P_EPS]
    lr = lg = lb = 0.0
    br = bg = bb = 1.0
    tmin = 0.0
    last_pdf = 0.0  # density of the last direction (0: the camera or a mirror, a delta)
    depth = 0
    med = -1  # the body the path is in (-1: air)
    theta = prm[P_NEE_THETA]
    film_nee = False  # the last event was a film's or pane's reflection whose direct light was estimated
    while True:
        tmp[T_MODE] = MODE_EVENT
        tmp[T_U] = first[0] if depth == 0 else _next(key)
        nee = theta > 0.0 and depth < max_depth and med < 0  # the films' next event on this segment
        tmp[T_NEE_ON] = 1.0 if nee else 0.0
        tmp[T_NEE_W] = 0.0
        if nee:
            tmp[T_NEE_U] = _next(key)
        walk_ray(ox, oy, oz, dx, dy, dz, tmin, np.inf, geo, grid, objs, lights, env, prm, work, rec, no_rec, tmp)
        if nee and tmp[T_NEE_W] > 0.0:
            er, eg, eb = _film_next_event(ox, oy, oz, dx, dy, dz, max(br, max(bg, bb)), theta, geo, grid, objs,
                                          lights, env, prm, work, rec, key)
            lr += br * er
            lg += bg * eg
            lb += bb * eb
        br *= acc[0] * tmp[T_EV_W]
        bg *= acc[1] * tmp[T_EV_W + 1]
        bb *= acc[2] * tmp[T_EV_W + 2]
        kind = int(tmp[T_EV_KIND])
        if med >= 0:  # Beer-Lambert along the segment inside a liquid
            if kind == BACKGROUND:
                med = -1  # left the body unseen (a grazing exit): no segment to absorb along
            else:
                seg = tmp[T_EV_T]
                br *= math.exp(-mat[med, M_SIGMA] * seg)
                bg *= math.exp(-mat[med, M_SIGMA + 1] * seg)
                bb *= math.exp(-mat[med, M_SIGMA + 2] * seg)
        if kind == BACKGROUND:
            if film_nee:  # this light was the last segment's films' next event
                break
            environment_lookup(env_kind, env_cols, env_up, env_tex, dx, dy, dz, tmp[8:11])
            w = 1.0
            if env_is and last_pdf > 0.0:
                w = _mis(last_pdf, env_pdf(env, envd, dx, dy, dz))
            lr += w * br * tmp[8]
            lg += w * bg * tmp[9]
            lb += w * bb * tmp[10]
            break
        t = tmp[T_EV_T]
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        nx, ny, nz = tmp[T_EV_N], tmp[T_EV_N + 1], tmp[T_EV_N + 2]
        rule = int(tmp[T_EV_RULE])
        if depth >= max_depth:
            break
        film_nee = False
        if kind == FILM or kind == SEPARATING_FILM or (kind == OBJECT and rule == RULE_GLASS):
            film_nee = nee
            dn = dx * nx + dy * ny + dz * nz
            dx, dy, dz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
            last_pdf = 0.0
        elif kind == OBJECT and rule == RULE_BODY:  # a dielectric interface: Fresnel, Snell
            k_obj = int(tmp[T_EV_OBJ])
            ior = mat[k_obj, M_IOR] if mat[k_obj, M_IOR] > 0.0 else prm[P_GLASS_IOR]
            dn = dx * nx + dy * ny + dz * nz  # n: the body's outward normal
            entering = dn < 0.0
            n1, n2 = (1.0, ior) if entering else (ior, 1.0)
            F, ct = fresnel(dn, n1, n2)
            u = first[3] if depth == 0 else _next(key)
            if u < F:  # reflect (always under total internal reflection, F = 1)
                dx, dy, dz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
            else:  # refract: d' = eta d + (eta |cos_i| - cos_t) m, m the normal on the incoming side
                eta = n1 / n2
                ci = abs(dn)
                sgn = 1.0 if entering else -1.0  # m = n entering, -n leaving
                f = eta * ci - ct
                rx = eta * dx + f * sgn * nx
                ry = eta * dy + f * sgn * ny
                rz = eta * dz + f * sgn * nz
                rn = math.sqrt(rx * rx + ry * ry + rz * rz)
                dx, dy, dz = rx / rn, ry / rn, rz / rn
                med = k_obj if entering else -1
            last_pdf = 0.0
        elif kind == PLATEAU_BORDER:
            qx, qy, qz = tmp[T_EV_Q], tmp[T_EV_Q + 1], tmp[T_EV_Q + 2]
            br *= prm[P_PC_R]
            bg *= prm[P_PC_R + 1]
            bb *= prm[P_PC_R + 2]
            for k in range(len(light_kind)):  # next event: the lights
                lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
                f = phase_pdf(dx, dy, dz, qx, qy, qz, -lx, -ly, -lz, n_cos, norm) * math.pi
                if f > 0.0:
                    tr, tg, tb = _transmittance(px, py, pz, -lx, -ly, -lz, teps, dist, geo, grid, objs,
                                                lights, env, prm, work, rec)
                    lr += br * f * tr * light_rgb[k, 0]
                    lg += bg * f * tg * light_rgb[k, 1]
                    lb += bb * f * tb * light_rgb[k, 2]
            if env_is:  # next event: the environment
                wx, wy, wz, pe = env_sample(env, envd, key, first[1], first[2]) if depth == 0 else \
                    env_sample(env, envd, key)
                f = phase_pdf(dx, dy, dz, qx, qy, qz, wx, wy, wz, n_cos, norm)
                if f > 0.0 and pe > 0.0:
                    tr, tg, tb = _transmittance(px, py, pz, wx, wy, wz, teps, np.inf, geo, grid, objs,
                                                lights, env, prm, work, rec)
                    environment_lookup(env_kind, env_cols, env_up, env_tex, wx, wy, wz, tmp[8:11])
                    s = f * _mis(pe, f) / pe
                    lr += br * s * tr * tmp[8]
                    lg += bg * s * tg * tmp[9]
                    lb += bb * s * tb * tmp[10]
            wx, wy, wz = phase_sample(dx, dy, dz, qx, qy, qz, n_cos, key, first[4] if depth == 0 else -1.0)
            last_pdf = phase_pdf(dx, dy, dz, qx, qy, qz, wx, wy, wz, n_cos, norm)
            dx, dy, dz = wx, wy, wz
        else:  # an opaque object: Lambert
            k_obj = int(tmp[T_EV_OBJ])
            ar, ag, ab = col[k_obj, 0], col[k_obj, 1], col[k_obj, 2]
            for k in range(len(light_kind)):
                lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
                c = -(nx * lx + ny * ly + nz * lz)
                if c > 0.0:
                    tr, tg, tb = _transmittance(px, py, pz, -lx, -ly, -lz, teps, dist, geo, grid, objs,
                                                lights, env, prm, work, rec)
                    lr += br * ar * c * tr * light_rgb[k, 0]
                    lg += bg * ag * c * tg * light_rgb[k, 1]
                    lb += bb * ab * c * tb * light_rgb[k, 2]
            if env_is:
                wx, wy, wz, pe = env_sample(env, envd, key, first[1], first[2]) if depth == 0 else \
                    env_sample(env, envd, key)
                c = nx * wx + ny * wy + nz * wz
                if c > 0.0 and pe > 0.0:
                    tr, tg, tb = _transmittance(px, py, pz, wx, wy, wz, teps, np.inf, geo, grid, objs,
                                                lights, env, prm, work, rec)
                    environment_lookup(env_kind, env_cols, env_up, env_tex, wx, wy, wz, tmp[8:11])
                    s = c / math.pi * _mis(pe, c / math.pi) / pe
                    lr += br * ar * s * tr * tmp[8]
                    lg += bg * ag * s * tg * tmp[9]
                    lb += bb * ab * s * tb * tmp[10]
            br *= ar
            bg *= ag
            bb *= ab
            if depth == 0:
                wx, wy, wz, c = cosine_hemisphere(first[3], first[4], nx, ny, nz)
            else:
                wx, wy, wz, c = cosine_hemisphere(_next(key), _next(key), nx, ny, nz)
            last_pdf = c / math.pi
            dx, dy, dz = wx, wy, wz
        depth += 1
        ox, oy, oz = px, py, pz
        tmin = teps
        if depth >= rr_depth:
            q = min(0.95, max(br, max(bg, bb)))
            if q <= 0.0 or _next(key) >= q:
                break
            br /= q
            bg /= q
            bb /= q
    out[0] = lr
    out[1] = lg
    out[2] = lb


@njit(cache=True, _nrt=False)
def _first_numbers(seed, pix, s, sa, sb, first):
    """The uniform numbers of sample ``s``'s first scattering, stratified over the pixel's
    ``sa x sb`` samples: the choice along the camera ray on ``sa sb`` strata of [0, 1), the
    environment sample and the new direction each on the ``sa x sb`` grid of [0, 1)^2. Each set of
    strata is shifted by its own per-pixel offset (so that no two are paired alike in every pixel),
    and every number is jittered within its stratum: each is still uniform, so the estimate stays
    unbiased, and the pixel's samples spread evenly over the choices (fewer than binomially many
    unlucky ones)."""
    spp = sa * sb
    base = 1 << 39  # counters of these numbers: below the path's own, above the camera jitter's
    for k in range(3):
        sh = int(hash_uniform(seed, pix, base - 1 - k) * spp) % spp
        t = (s + sh) % spp
        c = base + 16 * s + 4 * k
        if k == 0:
            first[0] = (t + hash_uniform(seed, pix, c)) / spp
        else:
            first[2 * k - 1] = (t % sa + hash_uniform(seed, pix, c + 1)) / sa
            first[2 * k] = (t // sa + hash_uniform(seed, pix, c + 2)) / sb


@njit(cache=True, parallel=True)
def render_rows_path(row0, nrows, x0, width, height, sa, sb, s0, s1, seed, cam, geo, grid, objs, lights, env,
                     envd, prm, out, mbox):
    """Rows ``row0 .. row0 + nrows``, columns ``x0 .. x0 + out.shape[1]`` of a path-mode image:
    samples ``s0 .. s1`` added in order to the sums in ``out`` (as renderer.render_rows, ``mbox`` too)."""
    for kk in prange(nrows):
        k = scattered(kk, nrows)  # out's row; rows of unequal cost spread over the threads
        y = row0 + k
        work = thread_work_nb(mbox, len(geo[1]))
        rec = make_record_nb(1)
        key = np.zeros(3, np.uint64)
        res = np.zeros(3)
        first = np.zeros(5)
        for i in range(out.shape[1]):
            x = x0 + i
            pix = y * width + x
            r = out[k, i, 0]
            g = out[k, i, 1]
            b = out[k, i, 2]
            for s in range(s0, s1):
                ox, oy, oz, dx, dy, dz = pixel_ray(cam, seed, pix, s, sa, sb, x, y, width, height)
                key[0] = seed
                key[1] = pix
                key[2] = _PATH_STREAM + s * (1 << 24)
                _first_numbers(seed, pix, s, sa, sb, first)
                trace_path(ox, oy, oz, dx, dy, dz, geo, grid, objs, lights, env, envd, prm, work, rec, key,
                           first, res)
                r += res[0]
                g += res[1]
                b += res[2]
            out[k, i, 0] = r
            out[k, i, 1] = g
            out[k, i, 2] = b
