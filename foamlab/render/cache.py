"""Path mode's radiance cache (``render.radiance_cache``): the camera ray's films and borders
composited as §5 composites them, the light they reflect and scatter taken from a cache of path-
traced radiance.

The plain path estimator (foamlab/render/path.py) follows one random path a sample; its noise
comes from the random walk itself (which films a path reflects at, which way a border sends it:
docs/render.md), and at 4 samples a pixel its image is still grainy. This estimator keeps the
camera ray's own walk deterministic, as the paper's §5 shader does (every film and border along
the ray composited front to back, ``L += T c``, ``T *= 1 - a``), and replaces the §5.2
diffusion term, which the paper's §7 says should become "an actual simulation of the multiple
scattering", by that simulation, computed once a frame and cached:

- **The cache.** Probes on a regular grid over the flattened spheres' bounding box (spacing
  ``spacing`` times the mean radius, padded by half a spacing). At each probe ``x``, ``directions``
  paths of path mode (:func:`foamlab.render.path.trace_path`, every rule and next event of that
  mode) leave along the directions of a Fibonacci lattice turned at random per probe; their
  radiance ``L(x, w)`` is projected on the real spherical harmonics up to order 2 (nine
  coefficients a colour; Ramamoorthi and Hanrahan 2001). Between probes the coefficients are
  interpolated trilinearly; probes inside an opaque sphere or below a plane are left out of the
  interpolation. Each probe's coefficients are then blended with the mean of its valid face
  neighbours' (weight ``smooth``, :func:`smooth_probes`): a low-pass over one spacing that cuts
  the noise of the probes' few paths (``smooth`` 0.5 leaves 0.54 of its standard deviation, as
  3.4 times the paths would) for a little more spatial blur.
- **A film or pane** at ``x`` with reflectance ``R`` (§5.1's, or the interference colour) adds
  ``T R L(x, m)``, ``m`` the mirror direction; then ``T *= 1 - R``. Where ``luma(T R) >= exact``
  (the camera's first few films) ``L(x, m)`` is not read from the cache but walked: a walk along
  ``m`` recorded and composited the same way, its own films reading the cache, down to a
  transmittance of MIRROR_REST, the cache giving the rest. So the sharp mirror images of the
  studio's boxes, and the foam's light seen in a film, stay sharp; order-2 harmonics would blur
  them (read from the cache at once, the films' light came out 4-12 % too bright on bench path's
  foam: the blur spreads the bright inward half of a surface film's surroundings over its dark
  outward half).
- **A Plateau border** adds ``T a c_p S``, ``a`` its opacity (``plateau_opacity``), ``c_p`` the
  liquid's colour (``plateau_color``) and ``S`` the cached light through path mode's phase
  function (§3.5, §5.2), in closed form (:func:`sh_phase`: the harmonics are polynomials of degree
  2, so the phase function's first two moments integrate them exactly), plus each point or
  directional light's next event through a shadow walk; then ``T *= 1 - a``.
- **An opaque object** (Lambertian) adds ``T`` times its lights' next events and the cache's
  irradiance (:func:`sh_irradiance`; far from the probes the environment's own harmonics); the
  ray stops. **The background** adds ``T E(d)``. Below a transmittance of ``rest`` the camera
  ray's walk stops and the cache gives the light beyond its last point, ``T L(x, d)``.
- A sample whose ray meets a glass ball or a liquid is traced by plain path mode instead (the
  cache holds no light inside a body).

Nothing in the camera's part is random but the pixel's antialiasing (and the lens), so a few
samples a pixel look converged. The estimator is biased: the harmonics blur the light that the
borders scatter and the deeper films reflect, and each probe's few paths leave a noise that is
the same for every sample of the frame (the cache draws on the frame's seed). It therefore
converges to an image of its own; ``bench path --radiance-cache`` measures its noise against that
image and its distance from plain path mode's converged image (docs/path-cache.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..render_schema import MAX_PROBES
from .interference import lookup_rgb
from .lights import environment_lookup, light_travel
from .path import _PATH_STREAM, _first_numbers, _next, _transmittance, phase_pdf, phase_sample, trace_path
from .sampling import cosine_hemisphere, hash_uniform, pixel_ray, scattered
from .shading import (BACKGROUND, FILM, MODE_SHADOW, OBJECT, T_MODE, P_EPS, P_FILM_TMAX, P_GLASS_IOR, P_IOR, P_MIN_T, P_COS_POWER,
                      P_PB_OPACITY, P_PC_R, P_PHASE_NORM, PLATEAU_BORDER, RULE_BODY, RULE_GLASS, SEPARATING_FILM, _luma,
                      _pane_ior, film_R, make_record_nb, thread_work_nb, walk_ray)

N_SH = 9  # real spherical harmonics up to order 2
_CACHE_STREAM = 1 << 41  # counters of the cache's numbers (above path mode's)
REC_CAP = 512  # shading points recorded along a camera ray (the walk stops recording after them)
MIRROR_REST = 0.3  # a film's mirror walk hands over to the cache below this transmittance


@njit(cache=True, _nrt=False, inline="always")
def sh9_moments(x, y, z, xx, yy, zz, xy, yz, xz, out):
    """The nine real spherical harmonics ``Y_lm`` (l <= 2) as the polynomials of degree 2 they are,
    of a direction's components (x, y, z) and products (xx = x x, ...): for a unit direction its
    harmonics (:func:`sh9`), for the mean and second moments of a distribution of directions the
    mean of its harmonics (:func:`sh_phase`)."""
    out[0] = 0.282095
    out[1] = 0.488603 * y
    out[2] = 0.488603 * z
    out[3] = 0.488603 * x
    out[4] = 1.092548 * xy
    out[5] = 1.092548 * yz
    out[6] = 0.315392 * (3.0 * zz - 1.0)
    out[7] = 1.092548 * xz
    out[8] = 0.546274 * (xx - yy)


@njit(cache=True, _nrt=False, inline="always")
def sh9(x, y, z, out):
    """The nine real spherical harmonics ``Y_lm`` (l <= 2) of the unit direction (x, y, z)."""
    sh9_moments(x, y, z, x * x, y * y, z * z, x * y, y * z, x * z, out)


def probe_grid(geo, spacing: float, objs):
    """``(origin (3,), h, dims (3,) int64, valid (P,) bool)``: the probes' grid over the flattened
    spheres' bounding box (padded by half a spacing), ``h = spacing`` times their mean radius; a
    probe inside an opaque sphere or below a plane is not valid."""
    c, r = geo.centers, geo.radii
    if len(r) == 0:
        return np.zeros(3), 1.0, np.ones(3, np.int64), np.zeros(1, bool)
    h = float(spacing) * float(np.mean(r))
    lo = (c - r[:, None]).min(axis=0) - 0.5 * h
    hi = (c + r[:, None]).max(axis=0) + 0.5 * h
    dims = np.maximum(2, np.ceil((hi - lo) / h).astype(np.int64) + 1)
    ix, iy, iz = np.meshgrid(np.arange(dims[0]), np.arange(dims[1]), np.arange(dims[2]), indexing="ij")
    pts = lo + h * np.stack([ix.ravel(order="F"), iy.ravel(order="F"), iz.ravel(order="F")], axis=1)
    valid = np.ones(len(pts), bool)
    kinds, apps, _cols, sph, start, hs, _mat = objs
    from .objects import OBJ_PLANE, OBJ_SPHERE

    for k in range(len(kinds)):
        if kinds[k] == OBJ_SPHERE:
            valid &= np.linalg.norm(pts - sph[k, :3], axis=1) >= sph[k, 3]
        elif kinds[k] == OBJ_PLANE:
            for j in range(start[k], start[k + 1]):
                valid &= pts @ hs[j, :3] - hs[j, 3] >= 0.0
    return lo, h, dims, valid


@njit(cache=True, parallel=True)
def build_cache(origin, h, dims, valid, n_dir, seed, geo, grid, objs, lights, env, envd, prm, mbox, coef):
    """``coef[p]``: the harmonics (N_SH x 3) of the radiance at probe ``p`` (index ``(iz dims[1] +
    iy) dims[0] + ix``) from ``n_dir`` paths of path mode (module docstring); invalid probes get
    zeros."""
    nx, ny = dims[0], dims[1]
    n_probe = len(valid)
    ga = math.pi * (3.0 - math.sqrt(5.0))
    for p in prange(n_probe):
        for l in range(N_SH):
            for c in range(3):
                coef[p, l, c] = 0.0
        if not valid[p]:
            continue
        work = thread_work_nb(mbox, len(geo[1]))
        rec = make_record_nb(1)
        key = np.zeros(3, np.uint64)
        res = np.zeros(3)
        first = np.zeros(5)
        y = np.zeros(N_SH)
        ix = p % nx
        iy = (p // nx) % ny
        iz = p // (nx * ny)
        px, py, pz = origin[0] + h * ix, origin[1] + h * iy, origin[2] + h * iz
        # a random rotation of the lattice: a uniform unit quaternion (Shoemake 1992)
        u1 = hash_uniform(seed, p, _CACHE_STREAM - 1)
        u2 = hash_uniform(seed, p, _CACHE_STREAM - 2)
        u3 = hash_uniform(seed, p, _CACHE_STREAM - 3)
        s1, s2 = math.sqrt(1.0 - u1), math.sqrt(u1)
        qw, qx = s1 * math.sin(2 * math.pi * u2), s1 * math.cos(2 * math.pi * u2)
        qy, qz = s2 * math.sin(2 * math.pi * u3), s2 * math.cos(2 * math.pi * u3)
        w = 4.0 * math.pi / n_dir
        for i in range(n_dir):
            z0 = 1.0 - (2.0 * i + 1.0) / n_dir
            r0 = math.sqrt(max(0.0, 1.0 - z0 * z0))
            x0, y0 = r0 * math.cos(ga * i), r0 * math.sin(ga * i)
            # rotate (x0, y0, z0) by the quaternion
            tx = 2.0 * (qy * z0 - qz * y0)
            ty = 2.0 * (qz * x0 - qx * z0)
            tz = 2.0 * (qx * y0 - qy * x0)
            dx = x0 + qw * tx + (qy * tz - qz * ty)
            dy = y0 + qw * ty + (qz * tx - qx * tz)
            dz = z0 + qw * tz + (qx * ty - qy * tx)
            dn = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / dn, dy / dn, dz / dn
            key[0] = seed
            key[1] = p
            key[2] = _CACHE_STREAM + i * (1 << 24)
            for k in range(5):
                first[k] = _next(key)
            trace_path(px, py, pz, dx, dy, dz, geo, grid, objs, lights, env, envd, prm, work, rec, key, first, res)
            sh9(dx, dy, dz, y)
            for l in range(N_SH):
                for c in range(3):
                    coef[p, l, c] += w * y[l] * res[c]


def smooth_probes(coef, dims, valid, smooth: float) -> np.ndarray:
    """The probes' harmonics ``coef`` (P, N_SH, 3) filtered: each valid probe's become
    ``(1 - smooth) c_p + smooth mean(c_q)`` over its valid face neighbours ``q`` (up to six; a probe
    without any keeps its own). Invalid probes stay as they are. A field that is the same at every
    valid probe is left unchanged; independent noise of variance s2 at interior probes keeps
    ``((1 - smooth)^2 + smooth^2 / 6) s2``."""
    nx, ny, nz = (int(v) for v in dims)
    c = coef.reshape(nz, ny, nx, N_SH, 3)  # probe index (iz ny + iy) nx + ix
    v = valid.reshape(nz, ny, nx)
    total = np.zeros_like(c)
    count = np.zeros(v.shape)
    for axis in range(3):
        for lo, hi in ((slice(1, None), slice(None, -1)), (slice(None, -1), slice(1, None))):
            dst = [slice(None)] * 3
            src = [slice(None)] * 3
            dst[axis], src[axis] = lo, hi  # every probe takes its neighbour on one side along axis
            dst, src = tuple(dst), tuple(src)
            total[dst] += c[src] * v[src][..., None, None]
            count[dst] += v[src]
    keep = v & (count > 0)
    mean = total / np.maximum(count, 1.0)[..., None, None]
    out = np.where(keep[..., None, None], (1.0 - smooth) * c + smooth * mean, c)
    return np.ascontiguousarray(out.reshape(coef.shape))


@njit(cache=True, _nrt=False)
def cache_blend(coef, origin, h, dims, valid, px, py, pz, c):
    """``c`` (N_SH x 3): the cached radiance's harmonics at p, trilinear over the valid probes of p's
    cell (zeros where it has none; a point outside the probes' box takes the nearest cell's)."""
    fx = min(max((px - origin[0]) / h, 0.0), dims[0] - 1.000001)
    fy = min(max((py - origin[1]) / h, 0.0), dims[1] - 1.000001)
    fz = min(max((pz - origin[2]) / h, 0.0), dims[2] - 1.000001)
    ix, iy, iz = int(fx), int(fy), int(fz)
    ax, ay, az = fx - ix, fy - iy, fz - iz
    for l in range(N_SH):
        c[l, 0] = c[l, 1] = c[l, 2] = 0.0
    wsum = 0.0
    for k in range(8):
        jx, jy, jz = ix + (k & 1), iy + ((k >> 1) & 1), iz + ((k >> 2) & 1)
        p = (jz * dims[1] + jy) * dims[0] + jx
        if not valid[p]:
            continue
        wt = (ax if k & 1 else 1.0 - ax) * (ay if (k >> 1) & 1 else 1.0 - ay) * (az if (k >> 2) & 1 else 1.0 - az)
        if wt <= 0.0:
            continue
        wsum += wt
        for l in range(N_SH):
            c[l, 0] += wt * coef[p, l, 0]
            c[l, 1] += wt * coef[p, l, 1]
            c[l, 2] += wt * coef[p, l, 2]
    if wsum > 0.0 and wsum < 1.0:
        inv = 1.0 / wsum
        for l in range(N_SH):
            c[l, 0] *= inv
            c[l, 1] *= inv
            c[l, 2] *= inv


@njit(cache=True, _nrt=False)
def sh_radiance(c, wx, wy, wz, y, out):
    """``out[0:3]``: the radiance of the harmonics ``c`` (N_SH x 3) from the unit direction w (not
    clamped: where order-2 harmonics of a sharp light ring below zero a clamp would add light that
    is not there; the estimator clamps each sample's sum instead)."""
    sh9(wx, wy, wz, y)
    r = g = b = 0.0
    for l in range(N_SH):
        r += c[l, 0] * y[l]
        g += c[l, 1] * y[l]
        b += c[l, 2] * y[l]
    out[0] = r
    out[1] = g
    out[2] = b


def cache_lookup(cache, p, w):
    """The cached radiance (3,) arriving at point p from the unit direction w (for tests and
    tools)."""
    coef, origin, h, dims, valid = cache[:5]
    c = np.zeros((N_SH, 3))
    out = np.zeros(3)
    cache_blend(coef, origin, float(h), dims, valid, float(p[0]), float(p[1]), float(p[2]), c)
    sh_radiance(c, float(w[0]), float(w[1]), float(w[2]), np.zeros(N_SH), out)
    return out


@njit(cache=True, _nrt=False)
def sh_phase(c, dx, dy, dz, qx, qy, qz, m1, m2, y, out):
    """``out[0:3]``: the light a border with principal direction q scatters from a ray along d,
    ``int p(w) L(w) dw`` with ``p`` path mode's phase function (:func:`foamlab.render.path.phase_pdf`)
    and ``L`` the harmonics ``c``, in closed form (clamped at 0). The new direction is
    ``w = cos(a) q + sin(a) (cos(phi) e1 + sin(phi) e2)`` with ``a = a_in + delta``, ``phi`` uniform,
    so ``E[w] = m1 cos(a_in) q`` and ``E[w w^T] = C q q^T + (1 - C) / 2 (I - q q^T)`` with
    ``C = E[cos^2 a] = (1 + m2 cos(2 a_in)) / 2``, ``m1 = E[cos delta] = C_{n+1} / C_n`` and
    ``m2 = E[cos 2 delta] = 2 C_{n+2} / C_n - 1`` (:func:`phase_moments`); the harmonics up to order
    2 are polynomials of degree 2 in w, so their mean is exact from these moments
    (:func:`sh9_moments`, into the scratch ``y`` (N_SH,))."""
    ci = min(1.0, max(-1.0, dx * qx + dy * qy + dz * qz))
    c2 = 2.0 * ci * ci - 1.0  # cos(2 a_in)
    mean = m1 * ci
    ex, ey, ez = mean * qx, mean * qy, mean * qz
    C = 0.5 * (1.0 + m2 * c2)
    o = 0.5 * (1.0 - C)  # the (I - q q^T) part's weight
    a = C - o
    xx, yy, zz = o + a * qx * qx, o + a * qy * qy, o + a * qz * qz
    xy, yz, xz = a * qx * qy, a * qy * qz, a * qx * qz
    sh9_moments(ex, ey, ez, xx, yy, zz, xy, yz, xz, y)
    for k in range(3):
        v = 0.0
        for l in range(N_SH):
            v += c[l, k] * y[l]
        out[k] = max(v, 0.0)


def phase_moments(n: float) -> np.ndarray:
    """``(m1, m2) = (E[cos delta], E[cos 2 delta])`` of the border's spread ``cos^n(delta) / C_n``."""
    from .path import phase_norm

    c0 = phase_norm(n)
    return np.array([phase_norm(n + 1.0) / c0, 2.0 * phase_norm(n + 2.0) / c0 - 1.0])


@njit(cache=True)
def env_sh(env, n=4096):
    """The environment's harmonics (N_SH x 3), from ``n`` directions of a Fibonacci lattice: the
    light of the scene's surroundings where no probe is near (an object away from the foam)."""
    env_kind, env_cols, env_up, env_tex, _env_irr = env
    c = np.zeros((N_SH, 3))
    y = np.zeros(N_SH)
    e = np.zeros(3)
    ga = math.pi * (3.0 - math.sqrt(5.0))
    w = 4.0 * math.pi / n
    for i in range(n):
        z = 1.0 - (2.0 * i + 1.0) / n
        r = math.sqrt(max(0.0, 1.0 - z * z))
        x, yy = r * math.cos(ga * i), r * math.sin(ga * i)
        environment_lookup(env_kind, env_cols, env_up, env_tex, x, yy, z, e)
        sh9(x, yy, z, y)
        for l in range(N_SH):
            for k in range(3):
                c[l, k] += w * y[l] * e[k]
    return c


@njit(cache=True, _nrt=False)
def sh_irradiance(c, nx, ny, nz, y, out):
    """``out[0:3]``: the irradiance ``int max(0, n . w) L(w) dw`` of the harmonics ``c`` on a
    surface with unit normal n: the clamped cosine's own harmonics scale order l by ``pi``,
    ``2 pi / 3``, ``pi / 4`` (Ramamoorthi and Hanrahan 2001); clamped at 0."""
    sh9(nx, ny, nz, y)
    for k in range(3):
        v = math.pi * c[0, k] * y[0]
        v += (2.0 * math.pi / 3.0) * (c[1, k] * y[1] + c[2, k] * y[2] + c[3, k] * y[3])
        v += 0.25 * math.pi * (c[4, k] * y[4] + c[5, k] * y[5] + c[6, k] * y[6] + c[7, k] * y[7] + c[8, k] * y[8])
        out[k] = max(v, 0.0)


@njit(cache=True, _nrt=False)
def outside(origin, h, dims, px, py, pz):
    """How far p lies outside the probes' box, in spacings (0 inside)."""
    d2 = 0.0
    for a, v in ((0, px), (1, py), (2, pz)):
        lo = origin[a]
        hi = origin[a] + h * (dims[a] - 1)
        e = lo - v if v < lo else (v - hi if v > hi else 0.0)
        d2 += e * e
    return math.sqrt(d2) / h


@njit(cache=True, _nrt=False)
def _film_reflectance(kind, dn, k, rec_sph, films, objs, prm):
    """A recorded film's or pane's reflectance (r, g, b) at ``dn = d . n``."""
    if kind == OBJECT:
        r = film_R(dn, _pane_ior(rec_sph[k, 0], objs, prm))
        return r, r, r
    if len(films[0]) > 0:
        s0, s1 = rec_sph[k, 0], rec_sph[k, 1]
        t_nm = films[0][s0] if kind == FILM else 0.5 * (films[0][s0] + films[0][s1])
        return lookup_rgb(films[1], prm[P_FILM_TMAX], t_nm, dn)
    r = film_R(dn, prm[P_IOR])
    return r, r, r


@njit(cache=True, _nrt=False)
def _border_light(dx, dy, dz, k, rec_pos, rec_dir, cache, phase_m, geo, grid, objs, lights, env, prm, work, rec,
                  scratch):
    """The light (r, g, b) a recorded Plateau border scatters along -d: the cache's ``L_all``
    through the phase function (:func:`sh_phase`) and the lights' next events."""
    coef, origin, h, dims, valid, _env_c = cache
    y, lc, res, cb, _sec = scratch
    px, py, pz = rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2]
    qx, qy, qz = rec_dir[k, 0], rec_dir[k, 1], rec_dir[k, 2]
    cache_blend(coef, origin, h, dims, valid, px, py, pz, cb)
    sh_phase(cb, dx, dy, dz, qx, qy, qz, phase_m[0], phase_m[1], y, lc)
    sr, sg, sb = lc[0], lc[1], lc[2]
    if _border_lights(dx, dy, dz, qx, qy, qz, px, py, pz, 10.0 * prm[P_EPS], geo, grid, objs, lights, env, prm,
                        work, rec, res):
        sr += res[0]
        sg += res[1]
        sb += res[2]
    return sr, sg, sb


@njit(cache=True, _nrt=False)
def _border_lights(dx, dy, dz, qx, qy, qz, px, py, pz, teps, geo, grid, objs, lights, env, prm, work, rec, res):
    """The point and directional lights' light that a border at p scatters along -d (their next
    events through shadow walks, path mode's phase function) into ``res[0:3]``; False when the
    scene has no lights."""
    light_kind, light_vec, light_rgb = lights
    if len(light_kind) == 0:
        return False
    res[0] = res[1] = res[2] = 0.0
    for k in range(len(light_kind)):
        lx, ly, lz, dist = light_travel(light_kind, light_vec, k, px, py, pz)
        f = phase_pdf(dx, dy, dz, qx, qy, qz, -lx, -ly, -lz, prm[P_COS_POWER], prm[P_PHASE_NORM]) * math.pi
        if f > 0.0:
            tr, tg, tb = _transmittance(px, py, pz, -lx, -ly, -lz, teps, dist, geo, grid, objs, lights, env, prm,
                                        work, rec)
            res[0] += f * tr * light_rgb[k, 0]
            res[1] += f * tg * light_rgb[k, 1]
            res[2] += f * tb * light_rgb[k, 2]
    return True


@njit(cache=True, _nrt=False)
def _object_light(dx, dy, dz, k, rec_pos, rec_n, rec_sph, cache, geo, grid, objs, lights, env, prm, work, rec,
                  scratch):
    """The light (r, g, b) a recorded opaque (Lambertian) object sends along -d: its lights' next
    events and the cache's irradiance near the foam, the environment's far from it, blended over
    one spacing outside the probes' box."""
    coef, origin, h, dims, valid, env_c = cache
    y, lc, res, cb, _sec = scratch
    light_kind, light_vec, light_rgb = lights
    col = objs[2]
    px, py, pz = rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2]
    nx, ny, nz = rec_n[k, 0], rec_n[k, 1], rec_n[k, 2]
    k_obj = rec_sph[k, 0]
    if nx * dx + ny * dy + nz * dz > 0.0:
        nx, ny, nz = -nx, -ny, -nz
    sr = sg = sb = 0.0
    for j in range(len(light_kind)):
        lx, ly, lz, dist = light_travel(light_kind, light_vec, j, px, py, pz)
        c = -(nx * lx + ny * ly + nz * lz)
        if c > 0.0:
            tr, tg, tb = _transmittance(px, py, pz, -lx, -ly, -lz, 10.0 * prm[P_EPS], dist, geo, grid, objs, lights,
                                        env, prm, work, rec)
            sr += c * tr * light_rgb[j, 0]
            sg += c * tg * light_rgb[j, 1]
            sb += c * tb * light_rgb[j, 2]
    f = min(1.0, outside(origin, h, dims, px, py, pz))
    res[0] = res[1] = res[2] = 0.0
    if f < 1.0:
        cache_blend(coef, origin, h, dims, valid, px, py, pz, cb)
        sh_irradiance(cb, nx, ny, nz, y, res)
    if f > 0.0:
        sh_irradiance(env_c, nx, ny, nz, y, lc)
        for j in range(3):
            res[j] = (1.0 - f) * res[j] + f * lc[j]
    s_pi = 1.0 / math.pi
    return (col[k_obj, 0] * (sr + s_pi * res[0]), col[k_obj, 1] * (sg + s_pi * res[1]),
            col[k_obj, 2] * (sb + s_pi * res[2]))


@njit(cache=True, _nrt=False)
def _cached_light(cache, px, py, pz, wx, wy, wz, scratch):
    """The cache's ``L_all`` (r, g, b) arriving at p from w."""
    coef, origin, h, dims, valid, _env_c = cache
    y, lc, _res, cb, _sec = scratch
    cache_blend(coef, origin, h, dims, valid, px, py, pz, cb)
    sh_radiance(cb, wx, wy, wz, y, lc)
    return lc[0], lc[1], lc[2]


@njit(cache=True, _nrt=False)
def _is_mirror(kind, rule):
    """Whether a recorded point is a film or a glass pane (a mirror with a reflectance)."""
    return kind == FILM or kind == SEPARATING_FILM or (kind == OBJECT and rule == RULE_GLASS)


# what _point_light says of a recorded point
GOES_ON, STOPS, BODY = 0, 1, 2


@njit(cache=True, _nrt=False)
def _point_light(k, kind, rule, dx, dy, dz, er, eg, eb, rr, rg, rb, recs, cache, phase_m, geo, grid, objs, lights,
                 env, prm, work, rec, scratch):
    """Recorded point ``k`` of a ray along d: ``(status, c (r, g, b), a (r, g, b))`` with ``c`` its
    light towards the camera before the transmittance in front of it and ``a`` the share of the ray
    it takes (``T *= 1 - a``). A film or pane is given its reflectance ``rr, rg, rb`` and the light
    ``er, eg, eb`` along its mirror direction (the callers decide where that comes from); status
    STOPS for the background and opaque objects, BODY for a glass ball or liquid (the caller hands
    the ray to plain path mode)."""
    _rec_t, _kind, _rule, rec_pos, rec_n, rec_dir, rec_sph, _rgb = recs
    if kind == BACKGROUND:
        tmp = work[10]
        environment_lookup(env[0], env[1], env[2], env[3], dx, dy, dz, tmp[8:11])
        return STOPS, tmp[8], tmp[9], tmp[10], 1.0, 1.0, 1.0
    if _is_mirror(kind, rule):
        return GOES_ON, rr * er, rg * eg, rb * eb, rr, rg, rb
    if kind == PLATEAU_BORDER:
        a = prm[P_PB_OPACITY]
        sr, sg, sb = _border_light(dx, dy, dz, k, rec_pos, rec_dir, cache, phase_m, geo, grid, objs, lights, env,
                                   prm, work, rec, scratch)
        return GOES_ON, a * prm[P_PC_R] * sr, a * prm[P_PC_R + 1] * sg, a * prm[P_PC_R + 2] * sb, a, a, a
    if kind == OBJECT and rule == RULE_BODY:
        return BODY, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0
    sr, sg, sb = _object_light(dx, dy, dz, k, rec_pos, rec_n, rec_sph, cache, geo, grid, objs, lights, env, prm,
                               work, rec, scratch)
    return STOPS, sr, sg, sb, 1.0, 1.0, 1.0


@njit(cache=True, _nrt=False)
def shade_records(dx, dy, dz, nrec, cache, phase_m, exact, geo, grid, objs, lights, env, prm,
                  prm_sec, work, recs, rec2, rec, scratch, out):
    """``out[0:3]``: the radiance along a ray of direction d from its recorded shading points
    ``recs``, the camera ray's, composited front to back (module docstring; each point by
    :func:`_point_light`). A film or pane takes the cache's light along its mirror direction unless
    it is bright enough (``luma(T R) >= exact``): then its mirror ray is walked
    (transmittance floor ``prm_sec``), recorded into ``rec2`` and composited by :func:`shade_mirror`.
    Below the last point the cache gives the rest of the ray. Returns False where the ray meets a body (the caller traces it by plain path mode)."""
    _rec_t, rec_kind, rec_rule, rec_pos, rec_n, _rec_dir, rec_sph, _rec_rgb = recs
    films = geo[4], geo[5]
    sec = scratch[4]
    Tr = Tg = Tb = 1.0
    lr = lg = lb = 0.0
    ended = False  # the ray reached the background or an object (else its walk stopped at rest)
    for k in range(nrec):
        if max(Tr, max(Tg, Tb)) < prm[P_MIN_T]:
            ended = True
            break
        kind = rec_kind[k]
        rule = rec_rule[k]
        rr = rg = rb = er = eg = eb = 0.0
        if _is_mirror(kind, rule):
            px, py, pz = rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2]
            nx, ny, nz = rec_n[k, 0], rec_n[k, 1], rec_n[k, 2]
            dn = dx * nx + dy * ny + dz * nz
            rr, rg, rb = _film_reflectance(kind, dn, k, rec_sph, films, objs, prm)
            mx, my, mz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
            done = False
            if _luma(Tr * rr, Tg * rg, Tb * rb) >= exact:
                tmp = work[10]
                tmp[T_MODE] = MODE_SHADOW
                n2 = walk_ray(px, py, pz, mx, my, mz, 10.0 * prm[P_EPS], np.inf, geo, grid, objs, lights, env,
                              prm_sec, work, rec2, np.bool_(True), tmp)
                done = shade_mirror(mx, my, mz, n2, cache, phase_m, geo, grid, objs, lights, env, prm, work, rec2, rec,
                                    scratch, sec)
                er, eg, eb = sec[0], sec[1], sec[2]
            if not done:
                er, eg, eb = _cached_light(cache, px, py, pz, mx, my, mz, scratch)
        status, cr, cg, cb, ar, ag, ab = _point_light(k, kind, rule, dx, dy, dz, er, eg, eb, rr, rg, rb, recs, cache,
                                                      phase_m, geo, grid, objs, lights, env, prm, work, rec, scratch)
        if status == BODY:
            return False
        lr += Tr * cr
        lg += Tg * cg
        lb += Tb * cb
        if status == STOPS:
            ended = True
            break
        Tr *= 1.0 - ar
        Tg *= 1.0 - ag
        Tb *= 1.0 - ab
    if not ended and nrec > 0:  # the rest of the ray, beyond its last recorded point, from the cache
        k = nrec - 1
        er, eg, eb = _cached_light(cache, rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2], dx, dy, dz, scratch)
        lr += Tr * er
        lg += Tg * eg
        lb += Tb * eb
    out[0] = lr
    out[1] = lg
    out[2] = lb
    return True


@njit(cache=True, _nrt=False)
def shade_mirror(dx, dy, dz, nrec, cache, phase_m, geo, grid, objs, lights, env, prm, work, recs, rec, scratch, out):
    """:func:`shade_records` for a film's mirror ray: every film on it takes the cache's light (its
    own function, not shade_records calling itself: numba crashed loading that recursion from its
    cache)."""
    _rec_t, rec_kind, rec_rule, rec_pos, rec_n, _rec_dir, rec_sph, _rec_rgb = recs
    films = geo[4], geo[5]
    Tr = Tg = Tb = 1.0
    lr = lg = lb = 0.0
    ended = False
    for k in range(nrec):
        kind = rec_kind[k]
        rule = rec_rule[k]
        rr = rg = rb = er = eg = eb = 0.0
        if _is_mirror(kind, rule):
            nx, ny, nz = rec_n[k, 0], rec_n[k, 1], rec_n[k, 2]
            dn = dx * nx + dy * ny + dz * nz
            rr, rg, rb = _film_reflectance(kind, dn, k, rec_sph, films, objs, prm)
            er, eg, eb = _cached_light(cache, rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2], dx - 2.0 * dn * nx,
                                       dy - 2.0 * dn * ny, dz - 2.0 * dn * nz, scratch)
        status, cr, cg, cb, ar, ag, ab = _point_light(k, kind, rule, dx, dy, dz, er, eg, eb, rr, rg, rb, recs, cache,
                                                      phase_m, geo, grid, objs, lights, env, prm, work, rec, scratch)
        if status == BODY:
            return False
        lr += Tr * cr
        lg += Tg * cg
        lb += Tb * cb
        if status == STOPS:
            ended = True
            break
        Tr *= 1.0 - ar
        Tg *= 1.0 - ag
        Tb *= 1.0 - ab
    if not ended and nrec > 0:
        k = nrec - 1
        er, eg, eb = _cached_light(cache, rec_pos[k, 0], rec_pos[k, 1], rec_pos[k, 2], dx, dy, dz, scratch)
        lr += Tr * er
        lg += Tg * eg
        lb += Tb * eb
    out[0] = lr
    out[1] = lg
    out[2] = lb
    return True


@njit(cache=True, parallel=True)
def render_rows_cached(row0, nrows, x0, width, height, sa, sb, s0, s1, seed, cam, geo, grid, objs, lights, env,
                       envd, prm, prm_cam, prm_sec, cache, phase_m, exact, out, mbox):
    """Rows of an image by the cached estimator (as path.render_rows_path, the cache and its
    settings besides)."""
    rec_on = np.bool_(True)
    for kk in prange(nrows):
        k = scattered(kk, nrows)
        y = row0 + k
        work = thread_work_nb(mbox, len(geo[1]))
        rec = make_record_nb(REC_CAP)
        rec1 = make_record_nb(1)
        key = np.zeros(3, np.uint64)
        res = np.zeros(3)
        first = np.zeros(5)
        scratch = (np.empty(N_SH), np.empty(3), np.empty(3), np.empty((N_SH, 3)), np.empty(3))
        rec2 = make_record_nb(REC_CAP)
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
                work[10][T_MODE] = MODE_SHADOW  # a recording shadow walk: the points, unshaded
                nrec = walk_ray(ox, oy, oz, dx, dy, dz, 0.0, np.inf, geo, grid, objs, lights, env, prm_cam, work,
                                rec, rec_on, work[10])
                if not shade_records(dx, dy, dz, nrec, cache, phase_m, exact, geo, grid, objs, lights, env,
                                     prm, prm_sec, work, rec, rec2, rec1, scratch, res):
                    trace_path(ox, oy, oz, dx, dy, dz, geo, grid, objs, lights, env, envd, prm, work, rec1, key,
                               first, res)
                r += max(res[0], 0.0)
                g += max(res[1], 0.0)
                b += max(res[2], 0.0)
            out[k, i, 0] = r
            out[k, i, 1] = g
            out[k, i, 2] = b


# ----------------------------------------------------------------------------- from Python

@dataclass
class RadianceCache:
    """One frame's cache and what the camera kernel needs besides (:func:`build`)."""

    arrays: tuple  # (coef (P, N_SH, 3), origin (3,), h, dims (3,), valid (P,), the environment's harmonics)
    prm_cam: np.ndarray  # the kernel parameters of the camera ray's walk (its transmittance floor: rest)
    prm_sec: np.ndarray  # those of a film's mirror walk (floor MIRROR_REST)
    phase_m: np.ndarray  # (m1, m2): phase_moments
    exact: float  # the throughput luma(T R) from which a film's mirror image is walked
    seconds: float  # the build's wall time

    @property
    def probes(self) -> int:
        return int(self.arrays[4].sum())


def build(frame, settings: dict, mbox=None) -> RadianceCache:
    """The radiance cache of a prepared path-mode frame (foamlab/render/renderer.py ``Frame``) with
    ``render.radiance_cache``'s ``settings``; its paths draw on the frame's seed."""
    import time

    from .shading import P_MIN_T as _MT, mailboxes

    t0 = time.perf_counter()
    p = frame.params
    origin, h, dims, valid = probe_grid(frame.geometry, settings["spacing"], frame.objs)
    if len(valid) > MAX_PROBES:  # the schema's bound, for a foam whose extent it could not know
        from ..errors import PresetError

        raise PresetError("render.radiance_cache.spacing",
                          f"{settings['spacing']:g} mean radii gives {len(valid):,} probes over this foam; "
                          f"at most {MAX_PROBES:,}: a larger spacing")
    coef = np.zeros((len(valid), N_SH, 3))
    args = frame.kernel_args()
    if mbox is None:
        mbox = mailboxes(frame.geometry.count)
    if valid.any():
        build_cache(origin, float(h), dims, valid, int(settings["directions"]), int(p.seed), *args[:5], frame.envd,
                    args[5], mbox, coef)
        coef = smooth_probes(coef, dims, valid, float(settings["smooth"]))
    prm_cam = frame.prm.copy()
    prm_cam[_MT] = max(float(frame.prm[_MT]), float(settings["rest"]))
    prm_sec = frame.prm.copy()
    prm_sec[_MT] = max(float(frame.prm[_MT]), MIRROR_REST)
    arrays = (coef, origin, float(h), dims, valid, env_sh(frame.env))
    return RadianceCache(arrays, prm_cam, prm_sec, phase_moments(float(p.cos_power)), float(settings["exact"]),
                         time.perf_counter() - t0)


def render_rows(cache: RadianceCache, frame, row0, nrows, x0, width, height, sa, sb, s0, s1, seed, out, mbox):
    """:func:`render_rows_cached` for a prepared frame (the arguments as path.render_rows_path's)."""
    args = frame.kernel_args()
    render_rows_cached(row0, nrows, x0, width, height, sa, sb, s0, s1, seed, frame.cam, *args[:5], frame.envd,
                       args[5], cache.prm_cam, cache.prm_sec, cache.arrays, cache.phase_m, cache.exact, out, mbox)
