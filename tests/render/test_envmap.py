"""Environment maps (``render.environment`` kind ``map``): the RGBE and EXR readers, the lookup's
convention, validation, paper mode's unchanged images, the Mitsuba reference and the CLI.

Every image file here is written by the test itself (tmp_path), but for the stored arrays of paper
mode's images in tests/render/data."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import render
from foamlab.render.lights import (environment_lookup, environment_tuple, map_frame, read_map,
                                   read_rgbe)
from foamlab.scene import Scene
from foamlab.state import FoamState

NO_FOAM = FoamState(np.zeros((0, 3)), np.zeros(0))
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


# ------------------------------------------------------------------------------ file writers

def rgbe_bytes(rgb):
    """(H, W, 4) uint8 RGBE of float RGB (H, W, 3), Greg Ward's encoding (``frexp``)."""
    rgb = np.asarray(rgb, float)
    v = rgb.max(axis=2)
    m, e = np.frexp(v)
    out = np.zeros(rgb.shape[:2] + (4,), np.uint8)
    ok = v > 1e-32
    scale = np.where(ok, m * 256.0 / np.where(ok, v, 1.0), 0.0)
    out[..., :3] = np.clip(rgb * scale[..., None], 0, 255).astype(np.uint8)
    out[..., 3] = np.where(ok, e + 128, 0).astype(np.uint8)
    return out


def rgbe_decode(q):
    """What the file holds: ``m 2^(e - 136)``."""
    e = q[..., 3].astype(int)
    return np.where(e[..., None] > 0, q[..., :3] * np.ldexp(1.0, e - 136)[..., None], 0.0)


def _rle(values):
    """New run-length encoding of one component of one scanline."""
    out, i, n = bytearray(), 0, len(values)
    while i < n:
        j = i
        while j < n and j - i < 127 and values[j] == values[i]:
            j += 1
        if j - i >= 3:
            out += bytes([128 + j - i, values[i]])
            i = j
            continue
        j = i
        while j < n and j - i < 128 and not (j + 2 < n and values[j] == values[j + 1] == values[j + 2]):
            j += 1
        out += bytes([j - i]) + bytes(values[i:j])
        i = j
    return out


def write_hdr(path, rgb, rle=True, flip=False):
    """A Radiance .hdr of RGB floats (H, W, 3); returns the RGB the file holds."""
    q = rgbe_bytes(rgb)
    h, w = q.shape[:2]
    data = bytearray(b"#?RADIANCE\n# foamlab test\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.0\n\n")
    data += f"{'+Y' if flip else '-Y'} {h} +X {w}\n".encode()
    rows = q[::-1] if flip else q
    for row in rows:
        if rle and 8 <= w <= 32767:
            data += bytes([2, 2, w >> 8, w & 255])
            for c in range(4):
                data += _rle(row[:, c].tolist())
        else:
            data += row.tobytes()
    with open(path, "wb") as f:
        f.write(data)
    return rgbe_decode(q)


def test_map(h=9, w=16, seed=1):
    """A smooth-ish, coloured, everywhere different lat-long texture."""
    rng = np.random.default_rng(seed)
    th = np.pi * np.arange(h)[:, None] / (h - 1)
    ph = 2 * np.pi * (np.arange(w)[None] + 0.5) / w
    base = np.stack(np.broadcast_arrays(0.6 + 0.4 * np.cos(ph) * np.sin(th), 0.5 + 0.4 * np.cos(th),
                                     0.5 + 0.3 * np.sin(ph) * np.sin(th)), axis=-1)
    return base * (1.0 + 0.2 * rng.random((h, w, 1)))


test_map.__test__ = False  # a helper, not a test


def map_env(path, **kw):
    return {"kind": "map", "path": str(path), **kw}


def local_dir(theta, phi):
    return np.array([math.sin(phi) * math.sin(theta), math.cos(theta), -math.cos(phi) * math.sin(theta)])


def lookup(env_tuple, d):
    out = np.zeros(3)
    d = np.asarray(d, float) / np.linalg.norm(d)
    environment_lookup(*env_tuple[:4], d[0], d[1], d[2], out)
    return out


# ------------------------------------------------------------------------------ sky/constant

SKY = {"kind": "sky", "zenith": [0.1, 0.2, 0.5], "horizon": [0.6, 0.5, 0.4], "ground": [0.1, 0.08, 0.05],
       "up": [0.2, 0.1, 1.0], "intensity": 1.3}
CONSTANT = {"kind": "constant", "color": [0.3, 0.4, 0.5], "intensity": 0.9}
# paper mode's images as they were: tests/render/data/paper-{sky,constant}.npy are the little images below
# rendered before environment maps were added (the linear image: exposure 0, the default then; their
# sha256 were 0e87f6f6... and 9299ee84...), paper-studio.npy a 64-bubble foam under the studio (its box
# lights, films, borders and map lookups) rendered before the §5.2 cone angle and the map lookup lost
# their library trig calls. They must agree to rounding (the speed-ups changed the last bits only); a
# changed shading rule moves pixels by far more than the tolerance. The studio image's lookups differ
# from the library's by about 1e-7 (relative; a few pixels more, under the old tolerance 1e-6 on the
# Intel Xeon that made them, up to 2.0e-6 on an AMD EPYC), hence 1e-5.
DATA = Path(__file__).parent / "data"


def little_scene(name):
    return Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, -0.7], "normal": [0, 0, 1],
                                         "color": [0.7, 0.6, 0.5]}],
                            "render": {"environment": SKY if name == "sky" else CONSTANT, "width": 24,
                                       "height": 18, "samples": 2,
                                       "camera": {"position": [3.0, -2.5, 1.5], "look_at": [0, 0, 0],
                                                  "fov": 50}, "exposure": 0}})


def studio_foam():
    """64 overlapping bubbles on a jittered 4x4x4 lattice (no random numbers: the same everywhere)."""
    k = np.arange(64)
    ijk = np.stack([k % 4, (k // 4) % 4, k // 16], axis=1).astype(float)
    pos = 0.9 * ijk + 0.12 * np.sin(np.stack([1.3 * k, 2.1 * k + 1, 0.7 * k + 2], axis=1))
    return FoamState(pos, 0.55 + 0.06 * np.sin(3.1 * k))


def studio_scene():
    return Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, -0.6], "normal": [0, 0, 1],
                                         "color": [0.6, 0.6, 0.6]}],
                            "render": {"environment": {"kind": "studio", "rotation": -30}, "width": 64,
                                       "height": 48, "samples": 1,
                                       "camera": {"position": [-6.0, -7.0, 4.5], "look_at": [1.35, 1.35, 1.2],
                                                  "fov": 40}, "exposure": 0}})


@pytest.mark.parametrize("name", ["sky", "constant", "studio"])
def test_paper_mode_images_are_unchanged(name):
    if name == "studio":
        img = render(studio_scene(), studio_foam())
    else:
        st = FoamState(np.array([[0, 0, 0], [0.8, 0, 0], [0.3, 0.6, 0.2]], float), np.array([0.6, 0.5, 0.45]))
        img = render(little_scene(name), st)
    want = np.load(DATA / f"paper-{name}.npy")
    assert img.shape == want.shape and want.std() > 0
    np.testing.assert_allclose(img, want, rtol=1e-5, atol=1e-9)


# ----------------------------------------------------------------------------------- readers

@pytest.mark.parametrize("rle", [True, False])
@pytest.mark.parametrize("flip", [False, True])
def test_rgbe_reader_gives_the_files_pixels(tmp_path, rle, flip):
    rgb = test_map(7, 40) * np.array([1.0, 30.0, 1e-3])  # large and small values, runs and literals
    rgb[2, 5:30] = [0.25, 0.5, 1.0]  # a long run
    p = tmp_path / "m.hdr"
    want = write_hdr(p, rgb, rle=rle, flip=flip)
    got = read_rgbe(str(p))
    assert got.dtype == np.float32 and got.shape == (7, 40, 3)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=0)
    # one shared exponent, a mantissa >= 128: within 1/128 of the pixel's largest component
    assert np.all(np.abs(got - rgb) <= rgb.max(axis=2, keepdims=True) / 128)


def test_rgbe_reader_narrow_image_and_black(tmp_path):
    rgb = np.zeros((3, 2, 3))
    rgb[1, 1] = [2.0, 0.0, 8.0]
    p = tmp_path / "n.HDR"
    want = write_hdr(p, rgb)
    np.testing.assert_array_equal(read_rgbe(str(p)), want.astype(np.float32))


def test_exr_is_read_with_openexr(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    rgb = test_map(5, 8).astype(np.float32)
    p = tmp_path / "m.exr"
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    planes = {"R": rgb[..., 0], "G": rgb[..., 1].astype(np.float16), "B": rgb[..., 2]}
    # (the binding writes the buffers as they lie in memory: contiguous planes)
    with OpenEXR.File(hdr, {k: np.ascontiguousarray(v) for k, v in planes.items()}) as f:
        f.write(str(p))
    got = read_map(str(p))
    np.testing.assert_allclose(got[..., [0, 2]], rgb[..., [0, 2]], rtol=0, atol=0)
    np.testing.assert_allclose(got[..., 1], rgb[..., 1], rtol=1e-3)


def test_non_finite_exr_pixel_is_refused(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    rgb = np.ones((4, 6, 3), np.float32)
    rgb[2, 3, 1] = np.inf
    p = tmp_path / "inf.exr"
    with OpenEXR.File({"compression": OpenEXR.NO_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": rgb}) as f:
        f.write(str(p))
    sc = Scene.from_dict({"render": {"environment": map_env(p)}})  # validation is cheap: it passes
    with pytest.raises(PresetError) as e:
        render(sc, NO_FOAM, width=2, height=2)
    assert e.value.path == "render.environment.path"
    assert "non-finite" in str(e.value) and "row 2, column 3" in str(e.value)


# ------------------------------------------------------------------------------ validation

@pytest.mark.parametrize("env, path, words", [
    ({"kind": "map"}, "render.environment.path", "required"),
    ({"kind": "map", "path": ""}, "render.environment.path", "required"),
    ({"kind": "map", "path": 3}, "render.environment.path", "required"),
    ({"kind": "map", "path": "studio.png"}, "render.environment.path", ".hdr"),
    ({"kind": "map", "path": "no/such/studio.hdr"}, "render.environment.path", "no such file"),
    ({"kind": "map", "path": "@", "rotation": "x"}, "render.environment.rotation", "degrees"),
    ({"kind": "map", "path": "@", "rotation": float("nan")}, "render.environment.rotation", "finite"),
    ({"kind": "map", "path": "@", "up": [0, 0, 0]}, "render.environment.up", "non-zero"),
    ({"kind": "map", "path": "@", "intensity": -1}, "render.environment.intensity", ">= 0"),
    ({"kind": "map", "path": "@", "color": [1, 1, 1]}, "render.environment.color", "allowed: kind, path"),
    ({"kind": "hdri"}, "render.environment.kind", "'map'"),
])
def test_validation_names_the_field(tmp_path, env, path, words):
    p = tmp_path / "ok.hdr"
    write_hdr(p, np.ones((2, 2, 3)))
    env = {k: (str(p) if v == "@" else v) for k, v in env.items()}
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"environment": env}})
    assert e.value.path == path
    assert words in str(e.value)


@pytest.mark.parametrize("content", [b"", b"P6 not radiance", b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 2 +X 2\n",
                                     b"#?RADIANCE\n\n-Y 2 +X 2\n\x01\x02", b"#?RADIANCE\n\n+X 2 -Y 2\n"])
def test_unreadable_hdr_is_a_preset_error_when_the_frame_is_prepared(tmp_path, content):
    p = tmp_path / "bad.hdr"
    p.write_bytes(content)
    sc = Scene.from_dict({"render": {"environment": map_env(p)}})
    with pytest.raises(PresetError) as e:
        render(sc, NO_FOAM, width=2, height=2)
    assert e.value.path == "render.environment.path"
    assert str(p) in str(e.value)


def test_relative_path_is_from_the_current_directory(tmp_path, monkeypatch):
    write_hdr(tmp_path / "studio.hdr", np.full((3, 4, 3), 0.5))
    monkeypatch.chdir(tmp_path)
    sc = Scene.from_dict({"render": {"environment": map_env("studio.hdr")}})
    img = render(sc, NO_FOAM, width=3, height=2, params={"tonemap": "clamp", "exposure": 0})
    np.testing.assert_allclose(img, 0.5, rtol=1e-6)
    monkeypatch.chdir(ROOT)
    with pytest.raises(PresetError, match="no such file"):
        Scene.from_dict({"render": {"environment": map_env("studio.hdr")}})


def test_relative_path_in_a_preset_file_is_from_its_folder(tmp_path, monkeypatch):
    import json

    (tmp_path / "maps").mkdir()
    write_hdr(tmp_path / "maps" / "studio.hdr", np.full((3, 4, 3), 0.25))
    preset = tmp_path / "p.json"
    preset.write_text(json.dumps({"render": {"environment": map_env("maps/studio.hdr")}}))
    monkeypatch.chdir(ROOT)  # elsewhere: the path is the preset's, not the current directory's
    sc = Scene.load(preset)
    assert sc.render["environment"]["path"] == str(tmp_path / "maps" / "studio.hdr")
    img = render(sc, NO_FOAM, width=3, height=2, params={"tonemap": "clamp", "exposure": 0})
    np.testing.assert_allclose(img, 0.25, rtol=1e-6)


def test_file_changes_are_seen(tmp_path):
    p = tmp_path / "m.hdr"
    write_hdr(p, np.full((3, 4, 3), 0.5))
    sc = Scene.from_dict({"render": {"environment": map_env(p, intensity=2.0), "exposure": 0}})
    assert render(sc, NO_FOAM, width=1, height=1)[0, 0, 0] == pytest.approx(1.0)
    write_hdr(p, np.full((3, 5, 3), 0.25))  # another size: another cache key
    assert render(sc, NO_FOAM, width=1, height=1)[0, 0, 0] == pytest.approx(0.5)


# ---------------------------------------------------------------------------------- lookups

@pytest.mark.parametrize("up, rotation", [([0, 0, 1], 0.0), ([0, 0, 1], 37.0), ([1, 0, 0], -90.0),
                                          ([0.3, -0.5, 0.8], 200.0)])
def test_lookup_at_texel_centres_is_the_texel(tmp_path, up, rotation):
    h, w = 9, 16
    p = tmp_path / "m.hdr"
    tex = write_hdr(p, test_map(h, w))
    env = environment_tuple({"kind": "map", "path": str(p), "rotation": rotation, "up": up,
                             "intensity": 1.5})
    frame = map_frame(up, rotation)
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(frame[1], np.asarray(up) / np.linalg.norm(up))
    assert np.linalg.det(frame) == pytest.approx(1.0)
    for j in range(h):
        for i in range(w):
            if j in (0, h - 1):  # at a pole every column is the same direction: the azimuth is arbitrary
                continue
            d = frame.T @ local_dir(math.pi * j / (h - 1), 2 * math.pi * (i + 0.5) / w)
            np.testing.assert_allclose(lookup(env, d), 1.5 * tex[j, i], rtol=2e-6, err_msg=f"texel {j}, {i}")
    # halfway between two texels: the mean of the two (bilinear)
    d = frame.T @ local_dir(math.pi * 3.5 / (h - 1), 2 * math.pi * 5.0 / w)
    want = 1.5 * tex[3:5, 4:6].mean(axis=(0, 1))
    np.testing.assert_allclose(lookup(env, d), want, rtol=2e-6)
    # the azimuth wraps: between the last column and the first
    d = frame.T @ local_dir(math.pi * 4 / (h - 1), 0.0)
    np.testing.assert_allclose(lookup(env, d), 1.5 * (tex[4, 0] + tex[4, w - 1]) / 2, rtol=2e-6)


def test_orientation_in_words(tmp_path):
    """up z, rotation 0: up sees the top row, down the bottom row, world +x the centre column at the
    horizon row, world +y the quarter column; rotation 90 turns +x's texel to +y."""
    h, w = 5, 8
    p = tmp_path / "m.hdr"
    tex = write_hdr(p, test_map(h, w, seed=3))
    env = environment_tuple(map_env(p))
    np.testing.assert_allclose(lookup(env, [1e-9, 0, 1]), tex[0, 3:5].mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(lookup(env, [1e-9, 0, -1]), tex[4, 3:5].mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(lookup(env, [1, 0, 0]), tex[2, 3:5].mean(axis=0), rtol=2e-6)  # centre
    np.testing.assert_allclose(lookup(env, [0, 1, 0]), tex[2, 1:3].mean(axis=0), rtol=2e-6)  # quarter
    np.testing.assert_allclose(lookup(env, [-1, 0, 0]), (tex[2, 0] + tex[2, 7]) / 2, rtol=2e-6)
    turned = environment_tuple(map_env(p, rotation=90.0))
    np.testing.assert_allclose(lookup(turned, [0, 1, 0]), lookup(env, [1, 0, 0]), rtol=1e-9)
    np.testing.assert_allclose(lookup(turned, [-1, 0, 0]), lookup(env, [0, 1, 0]), rtol=1e-9)


def test_the_background_sees_the_map(tmp_path):
    """A camera ray that meets nothing returns the map's radiance, as environment_lookup gives it."""
    p = tmp_path / "m.hdr"
    write_hdr(p, test_map(9, 16))
    sc = Scene.from_dict({"render": {"environment": map_env(p, rotation=15.0, up=[0, 0.2, 1.0]),
                                     "lights": [], "tonemap": "clamp"}})
    env = environment_tuple(sc.render["environment"] | {"intensity": 1.0})
    from foamlab.render import shading_points

    for d in ([1, 0.3, 0.2], [-0.2, -1, 0.5], [0.1, 0.4, -1]):
        pts = shading_points(sc, NO_FOAM, [0, 0, 0], d)
        assert pts[-1].kind == "background"
        np.testing.assert_allclose(pts[-1].color, lookup(env, d), rtol=1e-12)


# --------------------------------------------------------------------------------- reference

@pytest.fixture(scope="module")
def mi():
    return pytest.importorskip("mitsuba", reason="the reference extra (pip install -e '.[reference]') "
                                                 "is not installed")


@pytest.mark.parametrize("look", [[1, 0, 0], [0.3, -1, 0.4], [-0.5, 0.2, 1.0], [0.2, 0.6, -1.0]])
def test_mitsuba_sees_the_same_map(mi, tmp_path, look):
    from foamlab import reference

    p = tmp_path / "m.hdr"
    write_hdr(p, test_map(17, 32, seed=5), rle=True)
    env = map_env(p, rotation=30.0, up=[0.2, -0.1, 1.0], intensity=1.7)
    sc = Scene.from_dict({"render": {"environment": env, "lights": [], "exposure": 0,
                                     "camera": {"position": [0, 0, 0], "look_at": look,
                                                "up": [0, 0, 1] if abs(look[2]) < 0.9 else [1, 0, 0],
                                                "fov": 60}}})
    a = render(sc, NO_FOAM, width=40, height=30, samples=16)
    b = reference.render_reference(sc, NO_FOAM, width=40, height=30, samples=16)
    assert a.std() > 0.05 * a.mean()  # the view is not flat: orientation matters
    np.testing.assert_allclose(b, a, rtol=0.02, atol=1e-3)


# ----------------------------------------------------------------------------------------- CLI

def test_cli_renders_a_preset_with_a_map(tmp_path):
    write_hdr(tmp_path / "studio.hdr", test_map(9, 16))
    preset = {"render": {"environment": {"kind": "map", "path": "studio.hdr", "rotation": 45.0},
                         "width": 8, "height": 6}}
    (tmp_path / "p.json").write_text(json.dumps(preset))
    r = subprocess.run([sys.executable, "-m", "foamlab", "render", "p.json", "--out", "out.png", "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    from PIL import Image

    im = np.asarray(Image.open(tmp_path / "out.png"))
    assert im.shape[:2] == (6, 8) and im.std() > 0
    os.remove(tmp_path / "studio.hdr")
    r = subprocess.run([sys.executable, "-m", "foamlab", "render", "p.json", "--out", "out2.png", "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode != 0 and "render.environment.path" in r.stderr


# ------------------------------------------------------------------------ irradiance (paper mode)

def test_irradiance_of_a_constant_map_is_the_constant():
    from foamlab.render.lights import irradiance_map

    tex = np.full((40, 80, 3), [0.2, 0.5, 1.5], np.float32)
    irr = irradiance_map(tex)
    np.testing.assert_allclose(irr, np.broadcast_to([0.2, 0.5, 1.5], irr.shape), rtol=2e-3)


def test_irradiance_of_one_bright_patch_follows_the_cosine_and_keeps_its_power():
    """A small bright patch of power P (radiance times solid angle) near the map's pole gives
    ``P cos / pi`` to a surface turned by that angle from it, 0 behind."""
    from foamlab.render.lights import irradiance_map

    h, w = 65, 128
    tex = np.zeros((h, w, 3), np.float32)
    tex[0:2] = 10.0  # a cap about the map's +y (up) pole, rows 0 and 1
    th = np.pi * np.arange(h) / (h - 1)
    half = 0.5 * np.pi / (h - 1)
    omega = 2 * np.pi * (np.cos(np.clip(th - half, 0, np.pi)) - np.cos(np.clip(th + half, 0, np.pi)))
    power = 10.0 * omega[:2].sum()
    irr = irradiance_map(tex)[..., 0]
    tho = np.pi * np.arange(irr.shape[0]) / (irr.shape[0] - 1)
    want = power * np.maximum(np.cos(tho), 0.0) / np.pi
    np.testing.assert_allclose(irr.mean(axis=1), want, rtol=0.03, atol=0.01 * power)  # the cap is 4 deg wide


def test_paper_mode_diffuse_under_a_map_takes_its_irradiance(tmp_path):
    """A white-ish plane facing up under a map, no lights: albedo times the map's irradiance at +z
    (not the map's radiance straight up)."""
    from foamlab.render.lights import irradiance_map

    write_hdr(tmp_path / "m.hdr", test_map(h=17, w=32))
    env = map_env(tmp_path / "m.hdr")
    sc = Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                                       "color": [0.5, 0.5, 0.5]}],
                          "render": {"environment": env, "lights": [], "exposure": 0, "width": 4, "height": 3,
                                     "camera": {"position": [0, 0, 2.0], "look_at": [0, 0.001, 0], "fov": 10}}})
    img = render(sc, FoamState(np.zeros((0, 3)), np.zeros(0)))
    et = environment_tuple(sc.render["environment"] | {"intensity": 1.0})
    want = 0.5 * lookup((et[0], et[1], et[2], irradiance_map(et[3])), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0), want, rtol=1e-5)
    straight_up = 0.5 * lookup(et, np.array([0.0, 0.0, 1.0]))
    assert not np.allclose(want, straight_up, rtol=1e-2)


def test_fast_arc_functions_match_the_library():
    """The map lookup's polynomial acos and atan2 (lights.py) within their stated errors, everywhere."""
    from foamlab.render.lights import acos_fast, atan2_fast

    x = np.concatenate([np.linspace(-1, 1, 20001), [-1.0, -0.0, 0.0, 1.0, 1 - 1e-15, -1 + 1e-15]])
    err = max(abs(acos_fast(v) - math.acos(v)) for v in x)
    assert err < 1.5e-8
    assert acos_fast(1.5) == acos_fast(1.0) and acos_fast(-1.5) == acos_fast(-1.0)  # clamped
    phi = np.linspace(-math.pi, math.pi, 20001)
    for r in (1e-12, 1.0, 3e5):
        ys, xs = r * np.sin(phi), r * np.cos(phi)
        err = max(abs(atan2_fast(a, b) - math.atan2(a, b)) for a, b in zip(ys, xs)
                  if abs(abs(math.atan2(a, b)) - math.pi) > 1e-9)  # +-pi: the same direction
        assert err < 1e-8
    assert atan2_fast(0.0, 0.0) == 0.0 and atan2_fast(0.0, -1.0) == pytest.approx(math.pi)
    assert atan2_fast(1.0, 0.0) == pytest.approx(math.pi / 2) and atan2_fast(-1.0, 0.0) == pytest.approx(-math.pi / 2)
