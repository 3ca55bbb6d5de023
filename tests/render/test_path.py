"""Path mode (foamlab/render/path.py): energy, analytic lighting, shadows, sampling densities,
determinism and validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import render, shading_points
from foamlab.render import shading as S
from foamlab.render.lights import environment_tuple
from foamlab.render.params import resolve
from foamlab.render.path import env_distribution, env_pdf, env_sample, phase_norm, phase_pdf, phase_sample
from foamlab.render.renderer import prepare
from foamlab.scene import Scene
from foamlab.state import FoamState

from .test_envmap import map_env, test_map, write_hdr

CAM = {"position": [4.0, -3.5, 2.5], "look_at": [0.0, 0.0, 0.0], "fov": 45}


def cluster(n=40, seed=2, spread=1.2, r=0.35):
    """A lump of overlapping bubbles about the origin."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3)) * spread / 2
    return FoamState(p, r * (0.8 + 0.4 * rng.random(n)))


def scene(objects=(), **render_keys):
    rk = {"mode": "path", "exposure": 0, "denoise": False, "width": 20, "height": 16, "samples": 4, "camera": CAM,
          "lights": [], "environment": {"kind": "constant", "color": [1.0, 1.0, 1.0]}}
    rk.update(render_keys)
    return Scene.from_dict({"objects": list(objects), "render": rk})


# ------------------------------------------------------------------------------ energy

def test_white_furnace_without_roulette_every_path_returns_one():
    """Non-absorbing films and borders in a uniform environment of radiance 1: without the films'
    next event every path ends in the environment with weight exactly 1 (films reflect or pass with
    their own probability, borders scatter with weight plateau_color = 1)."""
    img = render(scene(max_depth=4096, roulette_depth=4096, film_next_event=False), cluster())
    np.testing.assert_allclose(img, 1.0, rtol=0, atol=1e-12)


def test_white_furnace_with_the_films_next_event_is_one_within_noise():
    """The films' next event replaces the light a path finds right after a film's reflection by a
    shadow ray from one film it passed: each path's radiance then varies (the shadow ray's
    transmittance, the film drawn, the roulette), but its mean stays 1."""
    img = render(scene(max_depth=4096, roulette_depth=4096, samples=16, width=24, height=20),
                 cluster(n=60, spread=1.0))
    per_pixel = img.reshape(-1, 3)
    m = per_pixel.mean(axis=0)
    se = per_pixel.std(axis=0, ddof=1) / math.sqrt(len(per_pixel))
    assert np.all(np.abs(m - 1.0) < 4 * se + 1e-3), (m, se)
    assert per_pixel.std() > 1e-3  # the estimate did vary: the films' next event ran


def test_white_furnace_with_roulette_and_interference_is_one_within_noise():
    """With Russian roulette and interference colours the weights vary path by path; the mean must
    still be 1 (an unbiased estimator of a conserving foam)."""
    sc = scene(samples=16, width=24, height=20, roulette_depth=1,
               film_thickness={"top_nm": 150, "bottom_nm": 900, "jitter": 0.3})
    img = render(sc, cluster(n=60, spread=1.0))
    per_pixel = img.reshape(-1, 3)
    m = per_pixel.mean(axis=0)
    se = per_pixel.std(axis=0, ddof=1) / math.sqrt(len(per_pixel))
    assert np.all(np.abs(m - 1.0) < 4 * se + 1e-3), (m, se)
    assert per_pixel.std() > 1e-3  # the weights did vary: the test is not the one above


def test_films_next_event_has_the_plain_estimators_mean_and_less_noise():
    """Under the studio, where much of a foam's light comes from films mirroring its boxes, the
    films' next event and the path's own reflections alone are two estimators of the same image:
    their means agree within their noise, and the next event's variance of one sample is the
    smaller (the reason it exists: 0.49-0.66 x here, 0.41 x on slide-3000, docs/render.md)."""
    st = cluster(n=400, spread=1.6)
    spp, pairs = 16, ((1, 2), (3, 4), (5, 6))
    mean, var1 = {}, {}
    for on in (True, False):
        imgs = [[render(scene(environment={"kind": "studio"}, samples=spp, width=24, height=20,
                              film_next_event=on, seed=sd), st) for sd in pair] for pair in pairs]
        mean[on] = np.mean([a + b for a, b in imgs], axis=0) / 2
        var1[on] = float(np.mean([0.5 * np.mean((a - b) ** 2) * spp for a, b in imgs]))
    n = spp * 2 * len(pairs)  # samples a pixel in each mean
    diff = (mean[True] - mean[False]).reshape(-1, 3).mean(axis=0)
    se = math.sqrt((var1[True] + var1[False]) / n / (24 * 20))
    assert np.all(np.abs(diff) < 4 * se), (diff, se)
    assert var1[True] < 0.8 * var1[False], var1


def test_absorbing_borders_darken_the_furnace():
    # without the films' next event each path's radiance is at most 1 (with it, only the mean)
    sc = scene(max_depth=4096, roulette_depth=4096, plateau_color=[0.5, 0.5, 0.5], plateau_opacity=1.0,
               film_next_event=False)
    img = render(sc, cluster())
    assert img.min() < 0.9 and img.max() <= 1.0 + 1e-12


# ---------------------------------------------------------------------- analytic lighting

PLANE = {"kind": "plane", "point": [0, 0, -1.0], "normal": [0, 0, 1], "color": [0.6, 0.5, 0.4]}
EMPTY = FoamState(np.zeros((0, 3)), np.zeros(0))


def test_diffuse_plane_under_a_directional_light():
    """Radiance albedo * I * cos (the irradiance pi I of foamlab's lights) with a black environment,
    on every pixel that sees the plane."""
    cos = 0.8
    light = {"kind": "directional", "direction": [0.6, 0.0, -cos], "intensity": 1.5}
    sc = scene([PLANE], lights=[light], environment={"kind": "constant", "color": [0, 0, 0]},
               camera={"position": [0, 0, 3.0], "look_at": [0, 0.01, -1.0], "fov": 40})
    img = render(sc, EMPTY)
    np.testing.assert_allclose(img, np.broadcast_to(np.array(PLANE["color"]) * 1.5 * cos, img.shape),
                               rtol=1e-12)


def test_diffuse_plane_in_a_constant_environment():
    """A plane under a constant sky of radiance L reflects albedo * L (every bounce reaches it)."""
    sc = scene([PLANE], environment={"kind": "constant", "color": [0.5, 1.0, 2.0]},
               camera={"position": [0, 0, 3.0], "look_at": [0, 0.01, -1.0], "fov": 40})
    img = render(sc, EMPTY)
    np.testing.assert_allclose(img, np.broadcast_to(np.array(PLANE["color"]) * [0.5, 1.0, 2.0], img.shape),
                               rtol=1e-12)


def test_diffuse_plane_under_a_map_matches_the_irradiance_integral(tmp_path):
    """Environment sampling with MIS against cosine sampling: the plane's mean radiance equals
    albedo / pi * integral of L(w) cos over the upper hemisphere, by quadrature of the same
    bilinear lookup the renderer uses."""
    tex = test_map(h=17, w=32, seed=3)
    tex[3, 5] *= 40.0  # a bright spot for importance sampling to find
    f = tmp_path / "m.hdr"
    tex = write_hdr(f, tex)
    env = map_env(f, rotation=20.0)
    sc = scene([PLANE], environment=env, samples=64, width=8, height=6,
               camera={"position": [0, 0, 3.0], "look_at": [0, 0.01, -1.0], "fov": 20})
    img = render(sc, EMPTY)
    # quadrature over the upper hemisphere
    et = environment_tuple({**env, "intensity": 1.0, "up": [0.0, 0.0, 1.0]})
    from foamlab.render.lights import environment_lookup

    nt, npf = 200, 400
    th = (np.arange(nt) + 0.5) * (math.pi / 2) / nt
    ph = (np.arange(npf) + 0.5) * 2 * math.pi / npf
    out = np.zeros(3)
    total = np.zeros(3)
    for t in th:
        for p in ph:
            d = (math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t))
            environment_lookup(*et[:4], d[0], d[1], d[2], out)
            total += out * math.cos(t) * math.sin(t)
    e = total * (math.pi / 2 / nt) * (2 * math.pi / npf) / math.pi
    want = np.array(PLANE["color"]) * e
    got = img.reshape(-1, 3).mean(axis=0)
    se = img.reshape(-1, 3).std(axis=0, ddof=1) / math.sqrt(img.shape[0] * img.shape[1])
    assert np.all(np.abs(got - want) < 4 * se + 0.01 * want), (got, want, se)


# ----------------------------------------------------------------------------- shadows

def test_a_foam_casts_a_shadow_on_the_plane():
    """A slab of foam held above the plane, light at 45 degrees: the plane in its shadow (seen past
    the slab, not through it) is darker than beside it, and no darker than the light the slab lets
    straight through, the mean product of 1 - a along the light's rays (paper mode's alphas from
    shading_points, an independent path through the code); scattered light only adds to that."""
    rng = np.random.default_rng(5)
    g = np.arange(-1.0, 1.01, 0.4)
    p = np.stack(np.meshgrid(g, g, g + 2.0), axis=-1).reshape(-1, 3) + rng.normal(0, 0.03, (216, 3))
    st = FoamState(p, np.full(len(p), 0.24))
    light = {"kind": "directional", "direction": [1.0, 0.0, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "constant", "color": [0, 0, 0]},
               samples=16, width=60, height=12, plateau_opacity=0.5,
               camera={"position": [0, -0.01, 8.0], "look_at": [0, 0, -1.0], "fov": 20})
    img = render(sc, st)
    # the picture spans x from about -7.9 to 7.9 on the plane; the shadow lies at x in [2, 5]
    xs = (np.arange(60) + 0.5) / 60 * 2 * 9 * math.tan(math.radians(10)) * 5 - 9 * math.tan(math.radians(10)) * 5
    shadow = img[4:8, (xs > 3.0) & (xs < 4.0)].mean()
    beside = img[4:8, (xs > -4.5) & (xs < -3.0)].mean()
    # the direct light under the slab: transmittance along the light's rays to those plane points
    d = np.array([-1.0, 0.0, 1.0]) / math.sqrt(2)
    ts = []
    for x in np.linspace(3.0, 4.0, 6):
        for y in np.linspace(-0.2, 0.2, 3):
            pts = shading_points(sc, st, np.array([x, y, -1.0 + 1e-6]), d, params={"mode": "paper"})
            ts.append(np.prod([1 - q.alpha for q in pts if q.kind != "background"]))
    t_direct = float(np.mean(ts))
    assert t_direct < 0.8  # the slab does shade the plane there
    assert 0.9 * t_direct * beside < shadow < 0.9 * beside, (shadow, beside, t_direct)


def test_shadow_walk_transmittance_is_the_product_of_the_paper_alphas():
    """A shadow-mode walk multiplies 1 - a over the same shading points the paper's compositing
    sees (its alphas from shading_points, an independent path through the code)."""
    st = cluster(n=80, spread=1.5)
    sc = scene(mode="paper", plateau_opacity=0.4)
    o = np.array([-4.0, 0.0, 0.0])
    d = np.array([1.0, 0.0, 0.0])
    pts = shading_points(sc, st, o, d)
    want = np.prod([1 - q.alpha for q in pts if q.kind != "background"])
    assert {q.kind for q in pts} == {"film", "separating_film", "plateau_border", "background"}
    fr = prepare(sc, st, resolve(sc, st, width=1, height=1, overrides={"min_transmittance": 0.0}))
    work = S.make_work(fr.geometry.count)
    work[10][S.T_MODE] = S.MODE_SHADOW
    S.walk_ray(o[0], o[1], o[2], d[0], d[1], d[2], 0.0, np.inf, *fr.kernel_args(), work, S.make_record(1), False,
               work[10])
    np.testing.assert_allclose(work[11][:3], want, rtol=1e-12)


# ------------------------------------------------------------------------- densities

@pytest.mark.parametrize("n", [0.0, 1.0, 8.0, 60.0])
def test_phase_pdf_integrates_to_one_and_matches_its_sampler(n):
    rng = np.random.default_rng(int(n) + 1)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    q = rng.normal(size=3)
    q /= np.linalg.norm(q)
    norm = phase_norm(n)
    # integral over the sphere (Fibonacci points, equal areas)
    m = 200_000
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    ph = math.pi * (1 + 5 ** 0.5) * k
    w = np.c_[np.sqrt(1 - z * z) * np.cos(ph), np.sqrt(1 - z * z) * np.sin(ph), z]
    vals = np.array([phase_pdf(*d, *q, *wi, n, norm) for wi in w])
    assert abs(vals.mean() * 4 * math.pi - 1.0) < 0.01
    # the sampler's histogram of w . q against the density's
    key = np.array([7, 3, 0], np.uint64)
    cs = np.array([np.dot(phase_sample(*d, *q, n, key), q) for _ in range(40_000)])
    bins = np.linspace(-1, 1, 11)
    hist = np.histogram(cs, bins)[0] / len(cs)
    dens = np.array([vals[(z2 >= a) & (z2 < b)].sum() for a, b in zip(bins[:-1], bins[1:])
                     for z2 in [w @ q]]) * 4 * math.pi / m
    np.testing.assert_allclose(hist, dens, atol=0.012)


def test_border_keeps_the_axial_component_for_a_narrow_spread():
    """As n grows the new direction's component along the border's direction equals the incoming
    one's (light along a straight prism keeps it)."""
    key = np.array([1, 2, 0], np.uint64)
    d = np.array([0.3, -0.4, 0.866])
    d /= np.linalg.norm(d)
    q = np.array([0.0, 0.6, 0.8])
    for _ in range(200):
        w = np.array(phase_sample(*d, *q, 1e5, key))
        assert abs(np.linalg.norm(w) - 1) < 1e-12
        assert abs(w @ q - d @ q) < 0.02


def test_environment_sampling_density_integrates_to_one_and_matches_samples(tmp_path):
    tex = test_map(h=9, w=16, seed=4)
    tex[2, 3] *= 30
    f = tmp_path / "m.hdr"
    write_hdr(f, tex)
    env = environment_tuple({**map_env(f), "intensity": 1.0, "rotation": 33.0, "up": [0.2, 0.1, 1.0]})
    envd = env_distribution(env)
    assert envd[0][0] == 1
    m = 100_000
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    ph = math.pi * (1 + 5 ** 0.5) * k
    w = np.c_[np.sqrt(1 - z * z) * np.cos(ph), np.sqrt(1 - z * z) * np.sin(ph), z]
    p = np.array([env_pdf(env, envd, *wi) for wi in w])
    assert abs(p.mean() * 4 * math.pi - 1.0) < 0.01
    key = np.array([5, 6, 0], np.uint64)
    for _ in range(2000):
        x, y, zz, pe = env_sample(env, envd, key)
        assert abs(math.hypot(x, y, zz) - 1) < 1e-9
        assert pe == pytest.approx(env_pdf(env, envd, x, y, zz), rel=1e-9)


# ---------------------------------------------------------------------- determinism etc.

def test_same_seed_same_image_other_seed_other_image():
    light = {"kind": "directional", "direction": [0.3, 0.2, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "sky"})
    st = cluster()
    a = render(sc, st)
    b = render(sc, st)
    c = render(sc, st, params={"seed": 9})
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_paper_mode_is_the_default():
    sc = Scene.from_dict({"render": {}})
    p = resolve(sc, cluster())
    assert p.mode == "paper"


@pytest.mark.parametrize("key,value,words", [
    ("mode", "pathtracer", "paper, path"),
    ("mode", 1, "paper, path"),
    ("max_depth", 0, "from 1 to 4096"),
    ("max_depth", 2.5, "integer"),
    ("roulette_depth", -1, "from 0 to 4096"),
    ("plateau_color", [1.0, 1.2, 0.0], "from 0 to 1"),
    ("plateau_color", [1.0, 1.0], "3 numbers"),
    ("film_next_event", "yes", "true or false"),
    ("film_next_event", 1, "true or false"),
])
def test_validation_names_the_field(key, value, words):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {key: value}})
    assert f"render.{key}" in str(e.value) and words in str(e.value)


@pytest.mark.parametrize("mode", ["paper", "path"])
def test_a_window_is_the_crop_of_the_full_image(mode):
    from foamlab.render import render_frame

    light = {"kind": "directional", "direction": [0.3, 0.2, -1.0], "intensity": 1.0}
    sc = scene([PLANE], lights=[light], environment={"kind": "sky"}, mode=mode)
    st = cluster()
    fr = prepare(sc, st, resolve(sc, st))
    full = render_frame(fr)
    part = render_frame(fr, window=(3, 5, 9, 7))
    assert np.array_equal(part, full[5:12, 3:12])
    with pytest.raises(PresetError, match="window"):
        render_frame(fr, window=(15, 0, 9, 7))


def test_a_coloured_film_takes_the_path_with_its_largest_channel():
    """With interference colours a film reflects with probability p = its colour's largest channel
    (in a uniform environment the guide adds nothing), so the path's weights R_c / p stay at most
    1 here (2 under any guide). The colours' luminance, the rule before, let saturated colours
    weigh more than twice that (checked below on the same colours), and such weights made dry's
    variance 1.5-3 x (docs/render.md)."""
    from foamlab.render.interference import lookup_rgb

    sc = scene(film_thickness={"top_nm": 150, "bottom_nm": 900, "jitter": 0.3})
    st = cluster()
    fr = prepare(sc, st, resolve(sc, st))
    assert len(fr.film_rgb) > 1
    tmp = np.zeros(S.TMP_SIZE)
    acc = np.zeros(4)
    over_two = 0
    for t_nm in np.linspace(100.0, 1000.0, 46):
        for c in (1.0, 0.7, 0.3):
            tmp[:] = 0.0
            tmp[S.T_MODE] = S.MODE_EVENT
            acc[:] = 1.0  # u = 1: the first point of any probability takes the path
            dx, dz = math.sqrt(1.0 - c * c), -c
            S._path_point(S.FILM, 3, 1.0, dx, 0.0, dz, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0, -1, -1, fr.objs,
                          (np.array([t_nm]), fr.film_rgb), fr.env, fr.prm, tmp, acc)
            assert tmp[S.T_EV_KIND] == S.FILM and acc[3] == 0.0
            R = np.array(lookup_rgb(fr.film_rgb, fr.prm[S.P_FILM_TMAX], t_nm, -c))
            np.testing.assert_allclose(tmp[S.T_EV_W:S.T_EV_W + 3], R / R.max(), rtol=1e-9)
            luma = 0.2126 * R[0] + 0.7152 * R[1] + 0.0722 * R[2]
            over_two += R.max() / luma > 2.0
    assert over_two > 0
