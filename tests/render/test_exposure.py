"""Exposure: the automatic rule (log-average luminance to middle grey, the 99th percentile kept below
the tone curve's shoulder), render.exposure's validation, OpenEXR output and ``render --exr``."""

import math
import os
import stat

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import read_png_metadata, render, to_srgb8
from foamlab.render.image import (
    HIGHLIGHT_LIMIT,
    apply_exposure,
    auto_exposure,
    luminance,
    read_exr_metadata,
    resolve_exposure,
    save_exr,
)
from foamlab.render.params import resolve, validate_render
from foamlab.scene import Scene

from .conftest import make_scene, make_state

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SLIDE = os.path.join(ROOT, "presets", "slide.json")


def grey(value, shape=(20, 30)):
    return np.full((*shape, 3), float(value))


def with_pixels(base, value, count, shape=(100, 100)):
    """A grey image of ``base`` whose first ``count`` pixels (row-major) are ``value``."""
    img = grey(base, shape)
    img.reshape(-1, 3)[:count] = value
    return img


def read_exr(path):
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = {k: np.asarray(v.pixels) for k, v in f.channels().items()}
        header = dict(f.header())  # the binding empties its dict when the file closes
    return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1), header


# ------------------------------------------------------------------------------ the rule

@pytest.mark.parametrize("level", [1e-3, 0.05, 0.18, 0.5, 3.0, 100.0])
def test_a_constant_image_goes_to_middle_grey(level):
    assert auto_exposure(grey(level)) == pytest.approx(math.log2(0.18 / level), abs=1e-12)
    exposed = apply_exposure(grey(level), "auto")
    np.testing.assert_allclose(luminance(exposed), 0.18, rtol=1e-12)


def test_luminance_is_rec709_so_a_coloured_constant_image_meters_by_its_y():
    rgb = np.array([0.9, 0.2, 0.05])
    y = 0.2126 * 0.9 + 0.7152 * 0.2 + 0.0722 * 0.05
    img = np.broadcast_to(rgb, (8, 8, 3)).copy()
    assert auto_exposure(img) == pytest.approx(math.log2(0.18 / y), abs=1e-12)
    # the same luminance in another colour: the same exposure
    assert auto_exposure(grey(y, (8, 8))) == pytest.approx(auto_exposure(img), abs=1e-12)


def test_the_result_is_clamped_to_20_stops():
    assert auto_exposure(grey(1e-9)) == 20.0  # log2(0.18e9) = 27.4
    assert auto_exposure(grey(1e9)) == -20.0  # -32.4


@pytest.mark.parametrize("img", [
    np.zeros((16, 16, 3)),
    grey(-1.0),                       # negative counts as 0
    grey(math.nan),                   # so does NaN
    with_pixels(0.0, 5.0, 99),        # fewer than 1 % of the pixels lit: nothing to meter
    np.zeros((0, 4, 3)),
])
def test_a_black_image_gets_0_stops(img):
    assert auto_exposure(img) == 0.0


def test_same_image_same_stops_and_scaling_shifts_them_exactly():
    img = np.random.default_rng(3).lognormal(-1.5, 1.2, (63, 80, 3))
    a = auto_exposure(img)
    assert auto_exposure(img.copy()) == a and auto_exposure(img) == a
    assert auto_exposure(img.astype(np.float32)) == pytest.approx(a, abs=1e-6)
    for k in (-3, 2, 7):
        assert auto_exposure(img * 2.0 ** k) == pytest.approx(a - k, abs=1e-9)


def test_the_percentile_clamp_bites_when_over_1_percent_is_very_bright():
    # 2 % of the pixels at 100 over grey 0.18: the key alone would barely lower the exposure
    img = with_pixels(0.18, 100.0, 200)
    key_stops = math.log2(0.18 / math.exp(0.98 * math.log(0.18) + 0.02 * math.log(100.0)))
    assert key_stops == pytest.approx(-0.18, abs=0.01)
    stops = auto_exposure(img)
    assert stops == pytest.approx(math.log2(HIGHLIGHT_LIMIT / 100.0), abs=1e-12)  # -4.64
    assert stops < key_stops - 4
    assert np.percentile(luminance(apply_exposure(img, stops)), 99) == pytest.approx(HIGHLIGHT_LIMIT)


def test_the_percentile_clamp_leaves_a_few_highlights_alone():
    # 0.5 % of the pixels at 100: the 99th percentile is the grey, the key decides
    img = with_pixels(0.18, 100.0, 50)
    expected = math.log2(0.18 / math.exp(0.995 * math.log(0.18) + 0.005 * math.log(100.0)))
    assert auto_exposure(img) == pytest.approx(expected, abs=1e-12)


def test_dark_pixels_count_at_a_floor_12_stops_below_the_highlights():
    # 10 % black, 90 % grey 0.18: the black pixels count at 0.18 / 2^12, 1.2 stops in all
    img = with_pixels(0.18, 0.0, 1000)
    assert auto_exposure(img) == pytest.approx(1.2, abs=1e-12)
    # half black: the floor keeps the key finite and the percentile clamp holds the grey at 4
    img = with_pixels(0.5, 0.0, 5000)
    assert auto_exposure(img) == pytest.approx(math.log2(HIGHLIGHT_LIMIT / 0.5), abs=1e-12)


def test_resolve_and_apply_exposure():
    img = grey(0.5)
    assert resolve_exposure(img, 1.5) == 1.5 and resolve_exposure(img, 0) == 0.0
    assert resolve_exposure(img, "auto") == auto_exposure(img)
    with pytest.raises(ValueError, match="auto"):
        resolve_exposure(img, "bright")
    np.testing.assert_array_equal(apply_exposure(grey(0.5), 1.0), grey(1.0))
    np.testing.assert_array_equal(to_srgb8(img, "aces", "auto"),
                                  to_srgb8(img, "aces", auto_exposure(img)))
    assert not np.array_equal(to_srgb8(img, "aces", "auto"), to_srgb8(img, "aces"))


# ------------------------------------------------------------------------------ the key

def test_the_default_is_auto_and_numbers_stay_numbers():
    assert validate_render({})["exposure"] == "auto"
    assert validate_render({"exposure": "auto"})["exposure"] == "auto"
    assert validate_render({"exposure": -2})["exposure"] == -2.0
    assert validate_render({"exposure": 20})["exposure"] == 20.0
    assert validate_render({"exposure": -20.0})["exposure"] == -20.0


@pytest.mark.parametrize("value", ["bright", "Auto", "", 20.5, -21, 100, True, False, None, math.nan,
                                   math.inf, [1.0], {"stops": 1}])
def test_bad_exposure_values_name_the_key_and_what_is_allowed(value):
    with pytest.raises(PresetError) as e:
        validate_render({"exposure": value})
    assert e.value.path == "render.exposure"
    if not (isinstance(value, float) and not math.isfinite(value)):
        assert "-20 to 20" in str(e.value) and '"auto"' in str(e.value)
    with pytest.raises(PresetError, match=r"render\.exposure"):
        Scene.from_dict({"render": {"exposure": value}})


def test_render_applies_the_automatic_exposure_to_the_linear_image():
    scene = make_scene([{"kind": "sphere", "center": [0, 0, 0], "radius": 1.0}],
                       {"camera": {"position": [0, -5, 1], "look_at": [0, 0, 0]}})
    state = make_state([[1.5, 0, 0.5]], [0.6])
    linear = render(scene, state, width=24, height=16, params={"exposure": 0})
    auto = render(scene, state, width=24, height=16)
    stops = auto_exposure(linear)
    assert stops != 0.0
    np.testing.assert_allclose(auto, linear * 2.0 ** stops, rtol=1e-12)
    assert resolve(scene, state, width=4, height=4).exposure == "auto"
    two = render(scene, state, width=24, height=16, params={"exposure": 2})
    np.testing.assert_allclose(two, 4 * linear, rtol=1e-12)


# ------------------------------------------------------------------------------ OpenEXR

def test_save_exr_round_trip(tmp_path):
    img = np.random.default_rng(1).uniform(-0.5, 40.0, (7, 9, 3))
    img[0, 0] = [1e-8, 3.0e4, 0.0]
    path = tmp_path / "a.exr"
    meta = {"scene": {"name": "x"}, "exposure": -1.25, "arr": np.arange(3)}
    save_exr(path, img, meta)
    back, header = read_exr(path)
    assert back.dtype == np.float32 and back.shape == img.shape
    np.testing.assert_array_equal(back, img.astype(np.float32))
    np.testing.assert_allclose(back, img, rtol=2 ** -23)
    assert read_exr_metadata(path) == {"scene": {"name": "x"}, "exposure": -1.25, "arr": [0, 1, 2]}
    assert isinstance(header["foamlab"], str)
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]  # no temporary file left
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o666 & ~umask
    # over an existing file, atomically; and without metadata
    save_exr(path, img[:2, :3])
    back, _ = read_exr(path)
    assert back.shape == (2, 3, 3) and read_exr_metadata(path) == {}
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]


def test_save_exr_refuses_what_is_not_a_linear_rgb_image(tmp_path):
    for bad in (np.zeros((4, 4)), np.zeros((4, 4, 4)), np.zeros((4, 4, 3), np.uint8)):
        with pytest.raises(ValueError, match="image"):
            save_exr(tmp_path / "b.exr", bad)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------------------ the command

@pytest.fixture(scope="module")
def slide():
    if not os.path.exists(SLIDE):
        pytest.skip("presets/slide.json not there yet")
    scene = Scene.load(SLIDE)
    return scene, scene.initial_state()


def test_render_exr_writes_the_linear_image_beside_the_png(tmp_path, slide):
    from foamlab.render import command

    out = tmp_path / "f.png"
    assert command.run([SLIDE, "--out", str(out), "--width", "24", "--height", "16", "--exr",
                        "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.exr", "f.png"]
    scene, state = slide
    linear = render(scene, state, width=24, height=16, params={"exposure": 0})
    exr, _ = read_exr(tmp_path / "f.exr")
    np.testing.assert_allclose(exr, linear, rtol=2 ** -23, atol=0)
    np.testing.assert_array_equal(exr, linear.astype(np.float32))
    meta = read_png_metadata(out)
    assert read_exr_metadata(tmp_path / "f.exr") == meta
    assert meta["render"]["exposure"] == "auto"
    assert meta["exposure"] == auto_exposure(linear) != 0.0
    from PIL import Image

    png = np.asarray(Image.open(out).convert("RGB"))
    np.testing.assert_array_equal(png, to_srgb8(linear, meta["render"]["tonemap"], meta["exposure"]))


def test_render_exposure_flag(tmp_path, slide):
    from foamlab.render import command

    out = tmp_path / "g.png"
    assert command.run([SLIDE, "--out", str(out), "--width", "12", "--height", "8", "--exposure",
                        "-1.5", "--quiet"]) == 0
    meta = read_png_metadata(out)
    assert meta["exposure"] == -1.5 and meta["render"]["exposure"] == -1.5
    assert not (tmp_path / "g.exr").exists()  # no --exr, no EXR
    for bad in ("bright", "21", "nan", "-inf", "Auto"):
        assert command.run([SLIDE, "--out", str(out), "--exposure", bad, "--quiet"]) == 2
