"""The procedural studio (``render.environment`` kind ``studio``, foamlab/render/studio.py): where its
lights are, the floor, the bake, validation, the same image as a map of the same pixels, the
Mitsuba reference and path mode.

The directions below are the ones foamlab/render/studio.py documents (azimuth from world +x towards
+y for up +z, elevation above the horizon), written out here so that a change of the layout that
leaves the documentation behind fails."""

import math

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import render, studio
from foamlab.render.lights import (
    ENV_MAP,
    environment_lookup,
    environment_map,
    environment_tuple,
    map_frame,
)
from foamlab.render_schema import validate_render
from foamlab.scene import Scene
from foamlab.state import FoamState

NO_FOAM = FoamState(np.zeros((0, 3)), np.zeros(0))
KEY = (240.0, 50.0)  # documented centre of the key box (azimuth, elevation), degrees
LUMA = np.array([0.2126, 0.7152, 0.0722])


def world_dir(az, el):
    a, e = math.radians(az), math.radians(el)
    return np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])


def lookup(env_tuple, d):
    out = np.zeros(3)
    d = np.asarray(d, float) / np.linalg.norm(d)
    environment_lookup(*env_tuple[:4], d[0], d[1], d[2], out)
    return out


def studio_env(**kw):
    """The validated environment (defaults filled in), as the renderer gets it."""
    return validate_render({"environment": {"kind": "studio", **kw}})["environment"]


def brightest(env_tuple, to_world):
    """The direction of the brightest radiance, searched on a 2-degree grid of (azimuth, elevation)
    in the frame ``to_world`` (3x3, columns: the frame's x, y, z in the world; z = up) and refined on
    a 0.1-degree grid around the best."""
    def best(azs, els):
        top, arg = -1.0, None
        for el in els:
            for az in azs:
                lum = lookup(env_tuple, to_world @ world_dir(az, el)) @ LUMA
                if lum > top:
                    top, arg = lum, (az, el)
        return arg

    az, el = best(np.arange(0.0, 360.0, 2.0), np.arange(-88.0, 89.0, 2.0))
    return best(az + np.arange(-2.0, 2.01, 0.1), el + np.arange(-2.0, 2.01, 0.1))


# ---------------------------------------------------------------------------- the layout

@pytest.mark.parametrize("rotation", [0.0, 90.0])
def test_key_box_is_brightest_in_the_documented_direction(rotation):
    env = environment_tuple(studio_env(rotation=rotation))
    assert env[0][0] == ENV_MAP
    az, el = brightest(env, np.eye(3))
    assert el == pytest.approx(KEY[1], abs=0.5)
    # rotation turns the studio about up, right-handed: the key's azimuth grows by it
    assert (az - KEY[0] - rotation + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.5)


def test_key_box_follows_a_tilted_up():
    up = np.array([-0.4226, 0.0, 0.9063])
    env = environment_tuple(studio_env(up=up.tolist(), rotation=-44.0))
    f = map_frame(up, -44.0)  # rows: the map's x, y = up, z; the studio's azimuth 0 is its z
    to_world = np.stack([f[2], f[0], f[1]], axis=1)  # (azimuth 0, azimuth 90, up) in the world
    az, el = brightest(env, to_world)
    assert el == pytest.approx(KEY[1], abs=0.5)
    assert (az - KEY[0] + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.5)


def test_key_and_fill_and_strips_are_where_the_module_says():
    env = environment_tuple(studio_env())
    key = lookup(env, world_dir(*KEY))
    assert 8.0 < key @ LUMA < 12.0  # an HDR key, 10 at its centre
    fill = lookup(env, world_dir(325.0, 15.0))
    assert 0.15 < (fill @ LUMA) / (key @ LUMA) < 0.35  # about a quarter of the key
    for az in (55.0, 125.0):  # two strips behind, elevation 0 to 48
        for el in (5.0, 24.0, 45.0):
            assert lookup(env, world_dir(az, el)) @ LUMA > 4.0, (az, el)
        assert lookup(env, world_dir(az + 7.0, 24.0)) @ LUMA < 0.5  # narrow: 5 degrees a side
    # nothing bright in a 40-degree view towards +y, the direction the set is built to be seen in
    for az in np.arange(70.0, 111.0, 2.0):
        for el in np.arange(-40.0, 20.0, 2.0):
            assert lookup(env, world_dir(az, el)) @ LUMA < 0.5, (az, el)


def test_floor_below_the_horizon():
    floor, backdrop = [0.3, 0.1, 0.05], [0.02, 0.2, 0.4]
    env = environment_tuple(studio_env(floor=floor, backdrop=backdrop))
    other = environment_tuple(studio_env(floor=floor, backdrop=[1.0, 1.0, 1.0]))
    down = lookup(env, [0.0, 1e-9, -1.0])
    # straight down: floor x (0.5 + 0) x (0.6 + 0)
    np.testing.assert_allclose(down, 0.3 * np.array(floor), rtol=1e-5)
    for az in (0.0, 90.0, 200.0, 270.0):
        prev = None
        for el in (-80.0, -45.0, -20.0, -6.0):
            d = world_dir(az, el)
            c = lookup(env, d)
            np.testing.assert_allclose(c / c[0], np.array(floor) / floor[0], rtol=1e-5)  # the floor's colour
            np.testing.assert_allclose(lookup(other, d), c, rtol=1e-6)  # not the backdrop's
            if prev is not None:
                assert c[0] > prev  # a little brighter towards the horizon
            prev = c[0]
    # above the horizon it is the backdrop (where no box is)
    up = lookup(env, world_dir(90.0, 20.0))
    np.testing.assert_allclose(up / up[2], np.array(backdrop) / backdrop[2], rtol=1e-5)


def column(az, cols=1024):
    """The texture column that faces azimuth ``az`` (up +z, rotation 0): Mitsuba's azimuth is
    ``phi = 180 - az``."""
    return round(((180.0 - az) % 360.0) / 360.0 * cols - 0.5) % cols


def test_horizon_is_blended_and_the_texture_is_smooth():
    tex = studio.texture()
    h = tex.shape[0]
    # across the horizon (rows around H / 2), where no box is (behind and in front of the
    # subject), no step larger than the 8-degree blend allows
    cols = [column(az) for az in list(range(70, 111, 5)) + list(range(200, 301, 5))]
    mid = tex[h // 2 - 30:h // 2 + 30, cols]
    assert np.abs(np.diff(mid, axis=0)).max() < 0.01
    assert np.ptp(mid[:, :, 0], axis=0).min() > 0.01  # but it does change across it
    # the box edges: no jump of more than a third of a box's radiance between neighbouring texels
    assert np.abs(np.diff(tex, axis=0)).max() < 10.0 / 3
    assert np.abs(np.diff(tex, axis=1)).max() < 10.0 / 3
    # the azimuth wraps around without a seam
    assert np.abs(tex[:, 0] - tex[:, -1]).max() < 0.01


# ------------------------------------------------------------------------------- the bake

def test_texture_is_finite_non_negative_and_deterministic(monkeypatch):
    tex = studio.texture()
    assert tex.shape == (512, 1024, 3) and tex.dtype == np.float32 and not tex.flags.writeable
    assert np.all(np.isfinite(tex)) and tex.min() >= 0.0 and tex.max() > 5.0
    assert studio.texture() is tex  # cached
    monkeypatch.setattr(studio, "_CACHE", {})
    again = studio.texture()
    assert again is not tex and np.array_equal(again, tex)  # baked again, bit for bit
    other = studio.texture(floor=(0.1, 0.1, 0.1))
    assert not np.array_equal(other, tex)


def test_texture_samples_the_radiance_function_at_texel_centres():
    tex = studio.texture(rows=65, cols=128)
    d = studio.texel_directions(65, 128, np.float64)
    np.testing.assert_allclose(tex, studio.radiance(d), rtol=1e-5, atol=1e-3)  # float32 directions


def test_bake_is_fast():
    import time

    t0 = time.perf_counter()
    studio.radiance(studio.texel_directions())
    assert time.perf_counter() - t0 < 0.5


def test_environment_tuple_and_map_are_the_baked_texture_times_intensity():
    env = studio_env(rotation=30.0, up=[0.0, 0.3, 1.0], intensity=1.7)
    tex, frame = environment_map(env)
    np.testing.assert_array_equal(tex, studio.texture() * np.float32(1.7))
    np.testing.assert_allclose(frame, map_frame([0.0, 0.3, 1.0], 30.0))
    k, cols, up, t, _irr = environment_tuple(env)
    assert k[0] == ENV_MAP and np.array_equal(t, tex) and np.array_equal(cols, frame)
    assert t.flags.writeable  # a fresh copy: the cached texture stays as it is
    np.testing.assert_allclose(up, np.array([0.0, 0.3, 1.0]) / math.hypot(0.3, 1.0))


# ----------------------------------------------------------------------------- validation

def test_defaults_are_filled_in():
    env = studio_env()
    assert env == {"kind": "studio", "rotation": 0.0, "up": [0.0, 0.0, 1.0],
                   "floor": list(studio.DEFAULT_FLOOR), "backdrop": list(studio.DEFAULT_BACKDROP),
                   "intensity": 1.0}


@pytest.mark.parametrize("env, path, words", [
    ({"rotation": "x"}, "render.environment.rotation", "degrees"),
    ({"rotation": float("inf")}, "render.environment.rotation", "finite"),
    ({"up": [0, 0, 0]}, "render.environment.up", "non-zero"),
    ({"up": [0, 1]}, "render.environment.up", "3 numbers"),
    ({"intensity": -1}, "render.environment.intensity", ">= 0"),
    ({"floor": [1, 1]}, "render.environment.floor", "3 numbers"),
    ({"floor": [0.2, -0.1, 0.2]}, "render.environment.floor[1]", ">= 0"),
    ({"backdrop": "grey"}, "render.environment.backdrop", "3 numbers"),
    ({"path": "studio.hdr"}, "render.environment.path", "allowed: kind, rotation, up, floor, backdrop"),
    ({"color": [1, 1, 1]}, "render.environment.color", "unknown field"),
])
def test_validation_names_the_field(env, path, words):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"environment": {"kind": "studio", **env}}})
    assert e.value.path == path
    assert words in str(e.value)


def test_an_unknown_kind_lists_all_four():
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"environment": {"kind": "studios"}}})
    assert e.value.path == "render.environment.kind"
    for k in ("'sky'", "'constant'", "'map'", "'studio'"):
        assert k in str(e.value)


# ------------------------------------------------------------------ the same as a map of it

def test_render_is_the_same_as_a_map_of_the_baked_texture(tmp_path):
    """A studio and an OpenEXR map holding its baked pixels, with the same rotation, up and
    intensity, give the same image, bit for bit: in path mode as they are, in paper mode (glass and
    films only: its diffuse objects take the studio's irradiance without the boxes) when the map's
    scene has the studio's boxes as its lights (what paper mode adds under a studio)."""
    OpenEXR = pytest.importorskip("OpenEXR")
    floor = [0.3, 0.25, 0.2]
    tex = studio.texture(floor=floor)
    p = tmp_path / "studio.exr"
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": np.ascontiguousarray(tex)}) as f:
        f.write(str(p))
    common = {"rotation": 35.0, "up": [0.1, -0.2, 1.0], "intensity": 1.3}
    scenes = []
    boxes = studio.box_lights({"kind": "studio", "floor": floor, **common})
    plane = {"kind": "plane", "point": [0, 0, -0.7], "normal": [0, 0, 1], "color": [0.7, 0.6, 0.5]}
    ball = {"kind": "sphere", "center": [1.6, 0.4, -0.2], "radius": 0.5, "appearance": "glass"}
    st = FoamState(np.array([[0, 0, 0], [0.8, 0, 0], [0.3, 0.6, 0.2]], float), np.array([0.6, 0.5, 0.45]))
    for mode, objects in (("path", [plane, ball]), ("paper", [ball])):
        scenes = []
        for env, lights in (({"kind": "studio", "floor": floor, **common}, None),
                            ({"kind": "map", "path": str(p), **common}, boxes if mode == "paper" else [])):
            scenes.append(Scene.from_dict({
                "objects": objects,
                "render": {"environment": env, "width": 32, "height": 24, "samples": 2, "mode": mode,
                           **({} if lights is None else {"lights": lights}),
                           "camera": {"position": [3.0, -2.5, 1.5], "look_at": [0, 0, 0], "fov": 60}}}))
        a, b = render(scenes[0], st), render(scenes[1], st)
        assert a.std() > 0.05 * a.mean()
        np.testing.assert_array_equal(a, b)
    # and a studio turned by another angle is another image
    turned = Scene.from_dict({**scenes[0].to_dict(), "render": {
        **scenes[0].to_dict()["render"], "environment": {"kind": "studio", "floor": floor, **common,
                                                          "rotation": 125.0}}})
    assert not np.array_equal(render(turned, st), a)


# ------------------------------------------------------------------------------ reference

@pytest.fixture(scope="module")
def mi():
    return pytest.importorskip("mitsuba", reason="the reference extra (pip install -e '.[reference]') "
                                                 "is not installed")


@pytest.mark.parametrize("rotation", [0.0, 90.0])
@pytest.mark.parametrize("offset, side", [(-20.0, "left"), (20.0, "right")])
def test_reference_sees_the_key_in_a_mirror_on_the_same_side(mi, rotation, offset, side):
    """A glass pane (a weak mirror) under the camera, which looks down at 50 degrees towards the key
    box's azimuth + ``offset``: its reflection lies in the left half of the picture when the camera
    looks to the key's left of it (azimuth - 20), in the right half otherwise, in both renderers."""
    from foamlab import reference

    az, el = math.radians(KEY[0] + rotation + offset), math.radians(-KEY[1])
    look = [math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), 1.0 + math.sin(el)]
    sc = Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                                       "appearance": "glass"}],
                          "render": {"environment": {"kind": "studio", "rotation": rotation}, "lights": [],
                                     "exposure": 0, "camera": {"position": [0, 0, 1], "look_at": look,
                                                               "fov": 50}}})
    a = render(sc, NO_FOAM, width=24, height=18, samples=4) @ LUMA
    b = reference.render_reference(sc, NO_FOAM, width=24, height=18, samples=4) @ LUMA
    assert np.all(np.isfinite(b)) and b.min() >= 0
    for img in (a, b):
        left, right = img[:, :12].mean(), img[:, 12:].mean()
        bright, dark = (left, right) if side == "left" else (right, left)
        assert bright > 2.0 * dark
    assert b.mean() == pytest.approx(a.mean(), rel=0.25)


def white_floor_and_its_irradiance(mode="paper"):
    """A white diffuse plane facing up, seen from above, nothing else, under the studio at half
    intensity; and what an integrating renderer gives it: the cosine-weighted mean of the studio over
    the upper hemisphere, ``(1/pi) int L cos dw`` (the radiance of the ``constant`` environment that
    would light it alike), summed over the texture's texels."""
    sc = Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                                       "color": [1, 1, 1]}],
                          "render": {"mode": mode, "lights": [], "exposure": 0,
                                     "environment": {"kind": "studio", "rotation": 30.0, "intensity": 0.5},
                                     "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "up": [0, 1, 0],
                                                "fov": 30}}})
    tex = 0.5 * studio.texture().astype(np.float64)
    h, w = tex.shape[:2]
    th = np.pi * np.arange(h) / (h - 1)
    dw = np.sin(th) * (np.pi / (h - 1)) * (2 * np.pi / w)  # texel solid angles
    want = (tex * (dw * np.clip(np.cos(th), 0, None))[:, None, None]).sum(axis=(0, 1)) / np.pi
    assert 0.3 < want @ LUMA < 0.5  # mostly the boxes: the backdrop alone gives about 0.02
    return sc, want


def test_reference_lights_a_white_floor_with_the_studios_irradiance(mi):
    """Mitsuba integrates the studio over the plane's hemisphere (foamlab's §5 picture takes
    ``E(n)``, the studio straight up, instead)."""
    from foamlab import reference

    sc, want = white_floor_and_its_irradiance()
    got = reference.render_reference(sc, NO_FOAM, width=24, height=18, samples=16)
    np.testing.assert_allclose(got.reshape(-1, 3).mean(axis=0), want, rtol=0.03)


def test_path_mode_lights_a_white_floor_with_the_studios_irradiance():
    """foamlab's path mode importance-samples the studio as it does a map, and integrates it."""
    sc, want = white_floor_and_its_irradiance("path")
    got = render(sc, NO_FOAM, width=24, height=18, samples=16)
    np.testing.assert_allclose(got.reshape(-1, 3).mean(axis=0), want, rtol=0.03)


def test_box_lights_carry_each_boxs_irradiance_from_its_direction():
    """Each box as a directional light: travelling from the box's centre (turned with up and
    rotation), with pi * intensity * colour = the box's radiance times its (soft-edged) solid
    angle, which lies between the sharp rectangle's at 80 % and at 100 % (the fall-off inside)."""
    env = studio_env(rotation=90.0)
    lights = studio.box_lights(env)
    assert len(lights) == len(studio.BOXES)
    frame = map_frame([0.0, 0.0, 1.0], 90.0)
    for li, (_, az, el, hw, hh, rgb) in zip(lights, studio.BOXES):
        c = frame.T @ studio.local_direction(az, el)
        np.testing.assert_allclose(li["direction"], -c, atol=1e-12)
        e = np.pi * li["intensity"] * np.asarray(li["color"])
        omega = e / np.asarray(rgb)
        assert np.allclose(omega, omega[0])
        sharp = studio.solid_angle_sr(hw, hh)
        assert 0.8 * sharp < omega[0] < 1.0 * sharp + 0.02


def test_a_studio_has_no_default_lights_and_paper_mode_adds_its_boxes():
    from foamlab.render.params import resolve
    from foamlab.render.renderer import prepare

    sc = Scene.from_dict({"render": {"environment": {"kind": "studio"}}})
    st = FoamState(np.zeros((1, 3)), np.ones(1))
    assert resolve(sc, st).lights == []
    assert len(prepare(sc, st, resolve(sc, st)).lights[0]) == len(studio.BOXES)
    assert len(prepare(sc, st, resolve(sc, st, overrides={"mode": "path"})).lights[0]) == 0
    sky = Scene.from_dict({"render": {"environment": {"kind": "sky"}}})
    assert len(resolve(sky, st).lights) == 2
