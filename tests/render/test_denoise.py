"""The denoiser for path mode (foamlab/render/denoise.py, the 'denoise' extra)."""

from __future__ import annotations

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import denoise as D
from foamlab.render import render
from foamlab.scene import Scene
from foamlab.state import FoamState

needs_oidn = pytest.mark.skipif(not D.available(), reason="the denoise extra (pip install -e '.[denoise]')")


def foam_scene(**render_keys):
    rng = np.random.default_rng(3)
    p = rng.normal(size=(60, 3)) * 0.6
    st = FoamState(p, 0.3 * (0.8 + 0.4 * rng.random(60)))
    rk = {"mode": "path", "exposure": 0, "width": 48, "height": 36, "environment": {"kind": "studio"},
          "objects": None}
    rk.pop("objects")
    rk.update(render_keys)
    sc = Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, -1.0], "color": [0.5, 0.5, 0.6]}],
                          "render": rk})
    return sc, st


@needs_oidn
def test_denoised_image_is_closer_to_the_converged_one():
    """At 2 samples the denoised picture lies nearer (RMS) to the 256-sample picture than the raw
    one does, and keeps its mean brightness."""
    sc, st = foam_scene()
    raw = render(sc, st, samples=2, params={"denoise": False})
    den = render(sc, st, samples=2, params={"denoise": True})
    ref = render(sc, st, samples=256, params={"denoise": False, "seed": 7})
    rms = lambda a: float(np.sqrt(np.mean((a - ref) ** 2)))  # noqa: E731
    assert rms(den) < 0.7 * rms(raw), (rms(den), rms(raw))
    assert abs(den.mean() - ref.mean()) < 0.05 * ref.mean()
    np.testing.assert_array_equal(den, D.denoise(raw))  # the same as denoising the raw image


@needs_oidn
def test_denoise_is_deterministic_and_auto_means_on_when_installed():
    sc, st = foam_scene(samples=2)
    a = render(sc, st)
    b = render(sc, st, params={"denoise": True})
    assert np.array_equal(a, b)


def test_paper_mode_is_never_denoised():
    sc, st = foam_scene(mode="paper", samples=1)
    assert np.array_equal(render(sc, st, params={"denoise": False}), render(sc, st, params={"denoise": "auto"}))


@pytest.mark.parametrize("value", ["yes", 1, None, [True]])
def test_bad_denoise_value_names_the_field(value):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"denoise": value}})
    assert "render.denoise" in str(e.value) and '"auto", true or false' in str(e.value)


def test_denoise_true_without_the_extra_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(D, "available", lambda: False)
    sc, st = foam_scene(samples=1)
    with pytest.raises(PresetError) as e:
        render(sc, st, params={"denoise": True})
    assert "render.denoise" in str(e.value) and "denoise" in str(e.value) and "pip install" in str(e.value)
    # and "auto" quietly renders the raw image
    assert render(sc, st, params={"denoise": "auto"}).shape == (36, 48, 3)


def _hdr_test_image(h=400, w=150, seed=5):
    """A grainy HDR picture with structure: a gradient, a bright disc, stripes, multiplicative noise
    and a few fireflies."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    base = 0.2 + 0.6 * x[..., None] * np.array([1.0, 0.8, 0.6])
    base = base + 4.0 * (((x - 0.5) ** 2 + (y - 0.4) ** 2) < 0.02)[..., None]
    base = base * (1.0 + 0.5 * (np.sin(40 * y) > 0))[..., None]
    img = base * rng.gamma(2.0, 0.5, size=(h, w, 3))
    img[rng.integers(0, h, 12), rng.integers(0, w, 12)] = 50.0
    return img


@needs_oidn
@pytest.mark.parametrize("bands", [2, 3, 4])
def test_bands_give_the_whole_images_result_bit_for_bit(bands):
    """Denoised in bands of rows (each with OVERLAP rows of its neighbours, one exposure for the
    whole image), the picture is the whole image's denoised, to the last bit."""
    img = _hdr_test_image()
    assert len(D.band_cuts(img.shape[0], bands)) == bands + 1  # really cut
    whole = D.denoise(img, bands=1)
    np.testing.assert_array_equal(D.denoise(img, bands=bands), whole)


@needs_oidn
@pytest.mark.parametrize("bands", [2, 3])
def test_a_wide_image_is_cut_into_columns_with_the_same_result(bands):
    img = np.ascontiguousarray(_hdr_test_image().transpose(1, 0, 2))  # 150 x 300: wider than high
    whole = D.denoise(img, bands=1)
    np.testing.assert_array_equal(D.denoise(img, bands=bands), whole)


@needs_oidn
def test_too_little_overlap_would_show_at_the_cuts(monkeypatch):
    """The check above can fail: with a quarter of the overlap the bands differ from the whole."""
    img = _hdr_test_image()
    whole = D.denoise(img, bands=1)
    monkeypatch.setattr(D, "OVERLAP", 24)
    assert np.abs(D.denoise(img, bands=3) - whole).max() > 1e-4


def test_autoexposure_is_oidns_rule():
    """0.18 over the log-average of the 16 x 16-pixel bins' mean luminance (bins at or below 1e-8
    left out), against a plain loop over the bins, and on images whose answer is known."""
    rng = np.random.default_rng(2)
    img = rng.gamma(1.5, 0.3, size=(37, 53, 3))
    img[:16, :20] = 0.0  # dark bins do not count
    h, w = img.shape[:2]
    nh, nw = -(-h // 16), -(-w // 16)
    logs = []
    for i in range(nh):
        for j in range(nw):
            b = img[i * h // nh:(i + 1) * h // nh, j * w // nw:(j + 1) * w // nw]
            lum = float(np.mean(0.212671 * b[..., 0] + 0.715160 * b[..., 1] + 0.072169 * b[..., 2]))
            if lum > 1e-8:
                logs.append(np.log2(lum))
    assert D.autoexposure(img) == pytest.approx(0.18 / 2.0 ** np.mean(logs), rel=1e-12)
    assert D.autoexposure(np.full((40, 40, 3), 0.5)) == pytest.approx(0.36, rel=1e-12)
    half = np.zeros((32, 32, 3))
    half[16:] = 2.0
    assert D.autoexposure(half) == pytest.approx(0.09, rel=1e-12)  # the black half is left out
    assert D.autoexposure(np.zeros((8, 8, 3))) == 1.0


@pytest.mark.parametrize("h, bands", [(630, 2), (315, 2), (315, 3), (257, 4), (100, 2), (40, 3), (1000, 7)])
def test_band_cuts_cover_the_rows_on_aligned_cuts(h, bands):
    cuts = D.band_cuts(h, bands)
    assert cuts[0] == 0 and cuts[-1] == h and all(a < b for a, b in zip(cuts, cuts[1:]))
    assert all(c % D.ALIGN == 0 for c in cuts[1:-1])
    assert len(cuts) - 1 <= bands
    assert len(cuts) == 2 or min(b - a for a, b in zip(cuts, cuts[1:])) >= D.MIN_BAND - D.ALIGN


@needs_oidn
@pytest.mark.parametrize("bands", [0, -1, 1.5, True, "2"])
def test_bad_bands_is_a_clear_error(bands):
    with pytest.raises(ValueError) as e:
        D.denoise(np.ones((20, 20, 3)), bands=bands)
    assert "bands" in str(e.value) and ">= 1" in str(e.value)
