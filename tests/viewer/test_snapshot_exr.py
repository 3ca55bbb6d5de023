"""The lab's exposure and its "Keep HDR (.exr)" snapshot: the panel shows the linear image at the
preset's (automatic) exposure; a snapshot keeps that picture as PNG and, when asked, the linear image
beside it as OpenEXR."""

import math

import numpy as np
import pytest
from PIL import Image

from foamlab.render import read_png_metadata, to_srgb8
from foamlab.render.image import auto_exposure, read_exr_metadata

from .conftest import wait_until

LEVEL = 0.5  # the stand-in renderer's constant linear image


def constant_render(scene, state, *, width, height, samples, camera, progress, cancel):
    progress(1.0)
    img = np.full((height, width, 3), LEVEL)
    img[0, 0] = [2.0, 1.0, 0.25]  # one pixel apart, so the EXR's pixels are not all one value
    return img


def rendered(lab):
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None, what="the render")
    wait_until(lambda: lab.panel.image.visible, what="the image in the panel")
    return lab.render_result.image


def test_the_panel_shows_the_auto_exposed_picture_and_keeps_the_hdr(make_lab, tmp_path):
    import OpenEXR

    lab = make_lab(render_fn=constant_render)
    linear = rendered(lab)
    stops = auto_exposure(linear)
    assert stops == pytest.approx(math.log2(0.18 / LEVEL), abs=2e-3)  # the grey's (one pixel apart)
    np.testing.assert_array_equal(lab.panel.image.image, to_srgb8(linear, "aces", stops))
    assert "(auto)" in lab.panel.render_info.content

    assert lab.panel.keep_exr.value is False
    png = lab.save_snapshot()
    assert png is not None and not png.with_suffix(".exr").exists()  # not asked: PNG only
    lab.panel.keep_exr.value = True
    png = lab.save_snapshot()
    exr = png.with_suffix(".exr")
    assert exr.is_file(), lab.messages
    meta = read_png_metadata(png)
    assert meta["exposure"] == stops and read_exr_metadata(exr) == meta
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")),
                                  to_srgb8(linear, "aces", stops))
    with OpenEXR.File(str(exr)) as f:
        back = np.asarray(f.channels()["RGB"].pixels)
    np.testing.assert_array_equal(back, linear.astype(np.float32))  # before exposure
    names = [p.name for p in (tmp_path / "snapshots").iterdir()]
    assert sum(n.endswith(".png") for n in names) == 2 and [n for n in names if n.endswith(".exr")] == [
        exr.name]  # and no temporary file


def test_an_explicit_exposure_is_applied_as_given(make_lab, presets):
    import json

    d = json.loads((presets / "small.json").read_text())
    d["render"]["exposure"] = 1.0
    (presets / "small.json").write_text(json.dumps(d))
    lab = make_lab(render_fn=constant_render)
    linear = rendered(lab)
    np.testing.assert_array_equal(lab.panel.image.image, to_srgb8(linear * 2.0, "aces"))
    png = lab.save_snapshot(exr=True)
    assert read_png_metadata(png)["exposure"] == 1.0
    assert "(auto)" not in lab.panel.render_info.content
