"""Path mode's radiance cache (foamlab/render/cache.py, ``render.radiance_cache``): its harmonics
against quadrature and sampling, the cache against brute-force paths, energy, shadows, agreement
with plain path mode, determinism and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from foamlab.errors import PresetError
from foamlab.render import cache as RC
from foamlab.render import render
from foamlab.render.params import resolve
from foamlab.render.path import _next, phase_sample, trace_path
from foamlab.render.renderer import prepare
from foamlab.render.shading import make_record_nb, make_work_nb
from foamlab.scene import Scene
from foamlab.state import FoamState

from .test_path import CAM, PLANE, cluster, scene


def fibonacci(n):
    i = np.arange(n)
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(1.0 - z * z)
    ga = math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(ga * i), r * np.sin(ga * i), z], axis=1)


def sh_matrix(w):
    y = np.zeros(RC.N_SH)
    out = np.zeros((len(w), RC.N_SH))
    for k, v in enumerate(w):
        RC.sh9(v[0], v[1], v[2], y)
        out[k] = y
    return out


# ---------------------------------------------------------------------------- harmonics

def test_harmonics_are_orthonormal_over_the_sphere():
    w = fibonacci(20000)
    Y = sh_matrix(w)
    gram = Y.T @ Y * (4 * math.pi / len(w))
    np.testing.assert_allclose(gram, np.eye(RC.N_SH), atol=2e-3)


@njit(cache=True)
def _phase_mean(c, d, q, n, count):
    key = np.array([3, 5, 0], np.uint64)
    y = np.zeros(9)
    acc = np.zeros(3)
    for _ in range(count):
        wx, wy, wz = phase_sample(d[0], d[1], d[2], q[0], q[1], q[2], n, key)
        RC.sh9(wx, wy, wz, y)
        for k in range(3):
            for l in range(9):
                acc[k] += c[l, k] * y[l]
    return acc / count


@pytest.mark.parametrize("n", [0.0, 2.0, 8.0, 60.0])
def test_closed_form_phase_integral_matches_the_phase_sampler(n):
    """sh_phase's moments against the mean of the harmonics over path mode's own phase sampler."""
    rng = np.random.default_rng(int(n) + 1)
    c = rng.normal(size=(RC.N_SH, 3))
    c[0] += 6.0  # positive throughout, so the clamp at 0 does not act
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    q = rng.normal(size=3)
    q /= np.linalg.norm(q)
    m = RC.phase_moments(n)
    got = np.zeros(3)
    RC.sh_phase(c, *d, *q, m[0], m[1], np.zeros(RC.N_SH), got)
    want = _phase_mean(c, d, q, n, 400_000)
    np.testing.assert_allclose(got, want, atol=0.02)
    assert np.abs(got - c[0] * 0.282095).max() > 0.05  # not the mean over the sphere: the test can tell


def test_irradiance_matches_the_clamped_cosine_quadrature():
    rng = np.random.default_rng(4)
    c = 0.5 * rng.normal(size=(RC.N_SH, 3))
    c[0] += 8.0
    w = fibonacci(40000)
    L = sh_matrix(w) @ c  # (M, 3), positive
    assert L.min() > 0
    for n in (np.array([0, 0, 1.0]), np.array([0.6, -0.48, 0.64])):
        want = (np.maximum(w @ n, 0.0)[:, None] * L).sum(axis=0) * 4 * math.pi / len(w)
        got = np.zeros(3)
        RC.sh_irradiance(c, *n, np.zeros(RC.N_SH), got)
        np.testing.assert_allclose(got, want, rtol=2e-3)


def test_environment_harmonics_reproduce_a_sky():
    """env_sh projected from the environment: the DC term is its mean radiance over the sphere."""
    sc = scene(environment={"kind": "sky"})
    fr = prepare(sc, cluster(), resolve(sc, cluster()))
    c = RC.env_sh(fr.env)
    w = fibonacci(8192)
    from foamlab.render.lights import environment_lookup

    e = np.zeros(3)
    tot = np.zeros(3)
    for v in w:
        environment_lookup(*fr.env[:4], *v, e)
        tot += e
    np.testing.assert_allclose(c[0] * 0.282095, tot / len(w), rtol=1e-3)


# ------------------------------------------------------------------------- the cache

@njit(cache=True)
def _brute(p, w, n, seed, geo, grid, objs, lights, env, envd, prm):
    work = make_work_nb(len(geo[1]))
    rec = make_record_nb(1)
    key = np.zeros(3, np.uint64)
    key[0] = seed
    res = np.zeros(6)
    first = np.zeros(5)
    acc = np.zeros(3)
    for i in range(n):
        key[1] = i
        key[2] = 0
        for k in range(5):
            first[k] = _next(key)
        trace_path(p[0], p[1], p[2], w[i, 0], w[i, 1], w[i, 2], geo, grid, objs, lights, env, envd, prm, work, rec,
                   key, first, res)
        acc += res[:3]
    return acc / n


def test_cache_mean_radiance_at_a_probe_is_the_paths_mean():
    """At a probe inside the foam, the cached L_all's mean over the sphere (its DC term) against
    the mean of 8,192 independent paths in uniformly random directions (a plain Monte Carlo of the
    same integral); with a lit floor and a sky, so the light is far from uniform. Unsmoothed
    (``smooth`` 0): the filter mixes in the neighbours' light, which is another integral."""
    light = {"kind": "directional", "direction": [0.3, 0.2, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "sky"}, radiance_cache={"directions": 512, "smooth": 0})
    st = cluster(n=60, spread=1.2)
    fr = prepare(sc, st, resolve(sc, st))
    coef, origin, h, dims, valid, _e = fr.cache.arrays
    rng = np.random.default_rng(0)
    checked = 0
    for pidx in np.flatnonzero(valid)[::max(1, valid.sum() // 6)][:6]:
        ix, iy, iz = pidx % dims[0], (pidx // dims[0]) % dims[1], pidx // (dims[0] * dims[1])
        p = origin + h * np.array([ix, iy, iz])
        cached = coef[pidx, 0] / (4 * math.pi * 0.282095)
        w = rng.normal(size=(8192, 3))
        w /= np.linalg.norm(w, axis=1)[:, None]
        want = _brute(p, w, len(w), 99, *fr.kernel_args()[:5], fr.envd, fr.kernel_args()[5])
        np.testing.assert_allclose(cached, want, rtol=0.06, atol=0.01)
        checked += 1
    assert checked >= 3


def test_lookup_interpolates_between_probes_and_skips_invalid_ones():
    coef = np.zeros((8, RC.N_SH, 3))
    coef[:, 0, :] = np.arange(8)[:, None] / 0.282095  # DC only: the radiance is the probe's index
    valid = np.ones(8, bool)
    cache = (coef, np.zeros(3), 1.0, np.array([2, 2, 2]), valid)
    w = np.array([0, 0, 1.0])
    # probe index (iz * 2 + iy) * 2 + ix: along x the value goes 0 -> 1
    assert RC.cache_lookup(cache, np.array([0.25, 0, 0]), w)[0] == pytest.approx(0.25)
    centre = RC.cache_lookup(cache, np.array([0.5, 0.5, 0.5]), w)[0]
    assert centre == pytest.approx(3.5)
    valid[7] = False  # the corner (1, 1, 1) left out: the mean of the other seven
    assert RC.cache_lookup(cache, np.array([0.5, 0.5, 0.5]), w)[0] == pytest.approx(3.0)


def _smooth_loops(coef, dims, valid, smooth):
    """smooth_probes written plainly: probe by probe, its six face neighbours by index."""
    nx, ny, nz = dims
    out = coef.copy()
    for p in range(len(valid)):
        if not valid[p]:
            continue
        ix, iy, iz = p % nx, (p // nx) % ny, p // (nx * ny)
        acc, n = np.zeros(coef.shape[1:]), 0
        for dx, dy, dz in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            jx, jy, jz = ix + dx, iy + dy, iz + dz
            if 0 <= jx < nx and 0 <= jy < ny and 0 <= jz < nz:
                q = (jz * ny + jy) * nx + jx
                if valid[q]:
                    acc += coef[q]
                    n += 1
        if n:
            out[p] = (1 - smooth) * coef[p] + smooth * acc / n
    return out


def test_smoothing_matches_a_plain_loop_over_the_neighbours():
    rng = np.random.default_rng(3)
    dims = np.array([3, 4, 5])
    coef = rng.normal(size=(60, RC.N_SH, 3))
    valid = rng.random(60) > 0.3
    coef[~valid] = 0.0
    for smooth in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(RC.smooth_probes(coef, dims, valid, smooth),
                                   _smooth_loops(coef, dims, valid, smooth), rtol=0, atol=1e-12)


def test_smoothing_keeps_a_uniform_field_and_cuts_independent_noise():
    """A field the same at every valid probe is a fixed point; independent unit noise at interior
    probes keeps (1 - s)^2 + s^2 / 6 of its variance (0.292 at s = 0.5)."""
    dims = np.array([24, 24, 24])
    n = int(np.prod(dims))
    valid = np.ones(n, bool)
    valid[::7] = False
    flat = np.zeros((n, RC.N_SH, 3))
    flat[valid] = np.arange(RC.N_SH * 3).reshape(RC.N_SH, 3)
    np.testing.assert_allclose(RC.smooth_probes(flat, dims, valid, 0.5)[valid], flat[valid], atol=1e-12)
    noise = np.random.default_rng(4).normal(size=(n, RC.N_SH, 3))
    valid[:] = True
    out = RC.smooth_probes(noise, dims, valid, 0.5)
    idx = np.arange(n)
    ix, iy, iz = idx % 24, (idx // 24) % 24, idx // 576
    interior = (ix > 0) & (ix < 23) & (iy > 0) & (iy < 23) & (iz > 0) & (iz < 23)
    assert out[interior].var() == pytest.approx(0.25 + 0.25 / 6, rel=0.03)


def test_probes_inside_an_opaque_sphere_or_below_a_plane_are_not_valid():
    sphere = {"kind": "sphere", "center": [0.0, 0.0, 0.0], "radius": 0.6}
    sc = scene([sphere, PLANE], radiance_cache={"spacing": 1.0, "directions": 16})
    st = cluster(n=60, spread=1.6)
    fr = prepare(sc, st, resolve(sc, st))
    _coef, origin, h, dims, valid, _e = fr.cache.arrays
    idx = np.arange(len(valid))
    pts = origin + h * np.stack([idx % dims[0], (idx // dims[0]) % dims[1], idx // (dims[0] * dims[1])], axis=1)
    inside = np.linalg.norm(pts, axis=1) < 0.6
    below = pts[:, 2] < PLANE["point"][2]
    assert inside.any() and below.any()
    np.testing.assert_array_equal(valid, ~(inside | below))


# ------------------------------------------------------------------------ the estimator

def test_white_furnace_is_one_within_noise():
    """Non-absorbing films and borders in a uniform environment of radiance 1: the cache holds 1 in
    every direction (within its paths' noise), so every film, border and the rest of each ray
    composites to 1."""
    sc = scene(radiance_cache={"directions": 256}, samples=4, width=24, height=20)
    img = render(sc, cluster(n=60, spread=1.0))
    assert abs(img.mean() - 1.0) < 0.01, img.mean()
    assert np.abs(img - 1.0).max() < 0.06


def test_absorbing_borders_darken_the_cached_furnace():
    """Borders that pass on half the light: the pixels that see the foam are darker than 1 (the
    others see the environment, 1)."""
    sc = scene(radiance_cache=True, plateau_color=[0.5, 0.5, 0.5], samples=4, width=24, height=20)
    img = render(sc, cluster(n=60, spread=1.0))
    foam = np.abs(img - 1.0).max(axis=2) > 1e-9
    assert foam.mean() > 0.2
    assert img[foam].mean() < 0.9, img[foam].mean()


def test_a_foam_casts_a_shadow_with_the_cache():
    """As test_path's shadow case: the plane behind the slab is darker than beside it."""
    rng = np.random.default_rng(5)
    g = np.arange(-1.0, 1.01, 0.4)
    p = np.stack(np.meshgrid(g, g, g + 2.0), axis=-1).reshape(-1, 3) + rng.normal(0, 0.03, (216, 3))
    st = FoamState(p, np.full(len(p), 0.24))
    light = {"kind": "directional", "direction": [1.0, 0.0, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "constant", "color": [0, 0, 0]}, radiance_cache=True,
               samples=4, width=60, height=12, plateau_opacity=0.5,
               camera={"position": [0, -0.01, 8.0], "look_at": [0, 0, -1.0], "fov": 20})
    img = render(sc, st)
    xs = (np.arange(60) + 0.5) / 60 * 2 * 9 * math.tan(math.radians(10)) * 5 - 9 * math.tan(math.radians(10)) * 5
    shadow = img[4:8, (xs > 3.0) & (xs < 4.0)].mean()
    beside = img[4:8, (xs > -4.5) & (xs < -3.0)].mean()
    assert shadow < 0.8 * beside, (shadow, beside)


def test_close_to_plain_path_mode_under_a_sky():
    """Biased, but near: the cached image's mean brightness within 8 % of plain path mode's
    (256 samples) on a lit foam over a plane, and its pixels closer to it than paper mode's."""
    light = {"kind": "directional", "direction": [0.3, 0.2, -1.0], "intensity": 1.0}
    st = cluster(n=60, spread=1.2)
    keys = dict(lights=[light], environment={"kind": "sky"}, width=40, height=32)
    plain = render(scene([PLANE], samples=256, **keys), st)
    cached = render(scene([PLANE], samples=16, radiance_cache=True, **keys), st)
    paper = render(scene([PLANE], samples=16, mode="paper", **keys), st)
    assert abs(cached.mean() / plain.mean() - 1.0) < 0.08, (cached.mean(), plain.mean())
    assert np.abs(cached - plain).mean() < 0.5 * np.abs(paper - plain).mean()


def test_same_seed_same_image_other_seed_other_image():
    light = {"kind": "directional", "direction": [0.3, 0.2, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "sky"}, radiance_cache=True)
    st = cluster()
    a = render(sc, st)
    b = render(sc, st)
    c = render(sc, st, params={"seed": 9})
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_body_falls_back_to_plain_path_mode():
    """A ray that meets a glass ball is traced by plain path mode: the same pixels as without the
    cache where the ball covers the whole picture."""
    ball = {"kind": "sphere", "center": [0.0, 0.0, 0.0], "radius": 50.0, "appearance": "glass"}
    st = FoamState(np.array([[100.0, 0.0, 0.0]]), np.array([0.3]))
    cam = {"position": [0.0, -60.0, 0.0], "look_at": [0.0, 0.0, 0.0], "fov": 10}
    with_cache = render(scene([ball], camera=cam, radiance_cache=True, environment={"kind": "sky"}), st)
    plain = render(scene([ball], camera=cam, environment={"kind": "sky"}), st)
    np.testing.assert_array_equal(with_cache, plain)


# --------------------------------------------------------------------------- validation

def test_true_gives_the_defaults_and_null_turns_it_off():
    st = cluster()
    assert resolve(scene(radiance_cache=True), st).radiance_cache == {"directions": 1024, "spacing": 5.0,
                                                                     "smooth": 0.5, "rest": 0.03, "exact": 0.03}
    assert resolve(scene(radiance_cache=None), st).radiance_cache is None
    assert resolve(scene(radiance_cache={"spacing": 3}), st).radiance_cache["spacing"] == 3.0
    # paper mode builds no cache
    sc = scene(mode="paper", radiance_cache=True)
    assert prepare(sc, st, resolve(sc, st)).cache is None


@pytest.mark.parametrize("value,path,words", [
    ("yes", "render.radiance_cache", "must be an object"),
    ({"size": 3}, "render.radiance_cache.size", "unknown field"),
    ({"directions": 2}, "render.radiance_cache.directions", "from 4 to 16384"),
    ({"directions": 8.5}, "render.radiance_cache.directions", "integer"),
    ({"spacing": 0.1}, "render.radiance_cache.spacing", ">= 0.25"),
    ({"rest": 1.5}, "render.radiance_cache.rest", "<= 1"),
    ({"exact": -1}, "render.radiance_cache.exact", ">= 0"),
    ({"smooth": 1.5}, "render.radiance_cache.smooth", "<= 1"),
    ({"smooth": "lots"}, "render.radiance_cache.smooth", "number"),
])
def test_validation_names_the_field(value, path, words):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"radiance_cache": value}})
    assert path in str(e.value) and words in str(e.value), str(e.value)


def test_too_many_probes_is_refused_with_the_field(monkeypatch):
    monkeypatch.setattr(RC, "MAX_PROBES", 10)
    sc = scene(radiance_cache=True)
    st = cluster()
    with pytest.raises(PresetError) as e:
        prepare(sc, st, resolve(sc, st))
    assert "render.radiance_cache.spacing" in str(e.value) and "probes" in str(e.value)
