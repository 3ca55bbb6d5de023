"""The render section: defaults, and PresetError with the field path for bad values."""

import math

import pytest

from foamlab.errors import PresetError
from foamlab.render.params import validate_render
from foamlab.scene import Scene


def test_defaults():
    v = validate_render({})
    assert (v["width"], v["height"], v["samples"]) == (800, 630, 1)
    assert v["ior"] == 1.33 and v["camera"] is None and v["plateau_width"] is None
    assert v["tonemap"] in ("clamp", "reinhard", "aces") and v["lights"]


@pytest.mark.parametrize("section, path", [
    ({"bogus": 1}, "render.bogus"),
    ({"width": 0}, "render.width"),
    ({"width": 10.5}, "render.width"),
    ({"samples": True}, "render.samples"),
    ({"ior": 0.5}, "render.ior"),
    ({"ior": "water"}, "render.ior"),
    ({"plateau_width": -1}, "render.plateau_width"),
    ({"plateau_opacity": 1.5}, "render.plateau_opacity"),
    ({"cos_power": math.inf}, "render.cos_power"),
    ({"diffusion": math.nan}, "render.diffusion"),
    ({"exposure": 100}, "render.exposure"),
    ({"tonemap": "filmic"}, "render.tonemap"),
    ({"camera": {"fov": 0}}, "render.camera.fov"),
    ({"camera": {"fov": 180}}, "render.camera.fov"),
    ({"camera": {"position": [0, 0, 1]}}, "render.camera"),
    ({"camera": {"position": [0, 0, 1], "look_at": [0, 0, 1]}}, "render.camera.look_at"),
    ({"camera": {"position": [0, 0, 1], "look_at": [0, 0, 0]}}, "render.camera.up"),
    ({"camera": {"position": [0, 0], "look_at": [0, 0, 0]}}, "render.camera.position"),
    ({"camera": {"zoom": 2}}, "render.camera.zoom"),
    ({"lights": [{"kind": "spot"}]}, "render.lights[0].kind"),
    ({"lights": [{"kind": "point"}]}, "render.lights[0].position"),
    ({"lights": [{"kind": "directional", "direction": [0, 0, 0]}]}, "render.lights[0].direction"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "intensity": -1}]}, "render.lights[0].intensity"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "color": [1, -1, 1]}]}, "render.lights[0].color[1]"),
    ({"environment": {"kind": "hdr"}}, "render.environment.kind"),
    ({"environment": {"kind": "constant", "zenith": [1, 1, 1]}}, "render.environment.zenith"),
])
def test_bad_values_name_the_field(section, path):
    with pytest.raises(PresetError) as e:
        validate_render(section, "render")
    assert e.value.path == path
    assert str(e.value).startswith(path + ":")


def test_scene_load_validates_the_render_section():
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"camera": {"fov": -3}}})
    assert e.value.path == "render.camera.fov" and "degrees" in str(e.value)
    s = Scene.from_dict({"render": {"width": 64, "height": 48, "lights": [
        {"kind": "point", "position": [0, 0, 5], "intensity": 2}]}})
    assert s.render["width"] == 64
