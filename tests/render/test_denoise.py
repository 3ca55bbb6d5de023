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
