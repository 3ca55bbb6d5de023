"""Object materials (issue 12, item 3): opaque, glass (thin panes; a solid ball for a sphere),
liquid (an absorbing dielectric), hidden; render-only objects (``simulate: false``)."""

import numpy as np
import pytest

from foamlab import FoamState, PresetError, Scene, Simulator
from foamlab.render import render

CAM = {"position": [0, -10, 0], "look_at": [0, 0, 0], "up": [0, 0, 1], "fov": 30}
CONSTANT = {"kind": "constant", "color": [1, 1, 1], "intensity": 1}


def _scene(objects, **render_keys):
    r = {"camera": CAM, "environment": CONSTANT, "lights": [], "exposure": 0, **render_keys}
    return Scene.from_dict({"objects": objects, "render": r})


def _ball(app, **kw):
    return {"kind": "sphere", "center": [0, 0, 0], "radius": 1.0, "k_of": 0.0, "appearance": app, **kw}


# ---------------------------------------------------------------------------------- validation

@pytest.mark.parametrize("obj, path, words", [
    (_ball("liquid", ior=0.9), "objects[0].ior", ">= 1"),
    (_ball("liquid", ior=3.5), "objects[0].ior", "<= 3"),
    (_ball("liquid", distance=0.0), "objects[0].distance", "> 0"),
    (_ball("metal"), "objects[0].appearance", "liquid"),
    (_ball("liquid", simulate="no"), "objects[0].simulate", "true or false"),
    ({"kind": "plane", "appearance": "liquid"}, "objects[0].appearance", "closed body"),
])
def test_invalid_material_fields_name_their_path(obj, path, words):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"objects": [obj]})
    assert str(e.value).startswith(path), str(e.value)
    assert words in str(e.value)


def test_material_defaults_and_absorption():
    s = Scene.from_dict({"objects": [_ball("liquid", color=[0.5, 1.0, 0.25], distance=2.0),
                                     _ball("glass"), {"kind": "plane"}]})
    liq, gl, pl = s.objects
    assert liq.surface_ior() == 1.33 and gl.surface_ior() is None and pl.simulate
    np.testing.assert_allclose(liq.absorption(), [np.log(2) / 2, 0.0, np.log(4) / 2])
    assert gl.absorption() == (0.0, 0.0, 0.0)
    assert Scene.from_dict(s.to_dict()).objects[0].distance == 2.0  # round trip


# ---------------------------------------------------------------------- render-only objects

def _fall(simulate):
    floor = {"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "k_of": 1.0, "simulate": simulate}
    sc = Scene.from_dict({"foam": {"k_r": 1.0, "k_a": 0.0, "k_v": 0.0, "k_air": 0.5,
                                   "gravity": [0, 0, -4.0]}, "objects": [floor]})
    sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 1.0]]), np.array([0.5])))
    return float(sim.advance(3.0).positions[0, 2])


def test_render_only_plane_does_not_touch_the_simulation():
    assert _fall(True) > -0.1  # a normal plane holds the bubble up (its centre stays on the plane)
    assert _fall(False) < -5.0  # a render-only one lets it fall through


def test_render_only_object_is_still_drawn_and_does_not_flatten():
    from foamlab.geometry.flatten import flatten_spheres

    plane = {"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "simulate": False}
    sc = Scene.from_dict({"objects": [plane]})
    g = flatten_spheres(sc, np.array([[0.0, 0.0, 0.2]]), np.array([0.5]), 0.0)
    assert g.clip_start[-1] == 0  # no clipping plane from a render-only object
    from foamlab.render.objects import pack_objects

    assert len(pack_objects(sc, 0.0)[0]) == 1


# ------------------------------------------------------------------------------- path mode

PATH = {"mode": "path", "max_depth": 4096, "roulette_depth": 4096, "denoise": False}


def test_furnace_glass_ball_and_clear_liquid_conserve_energy():
    sc = _scene([_ball("glass", ior=1.5, center=[-1.2, 0, 0]),
                 _ball("liquid", ior=1.33, color=[1, 1, 1], center=[1.2, 0, 0])], **PATH)
    img = render(sc, sc.initial_state(), width=24, height=12, samples=4)
    np.testing.assert_allclose(img, 1.0, atol=1e-9)


def test_absorbing_liquid_is_darker_and_tinted():
    ball = _ball("liquid", color=[0.9, 0.5, 0.2], distance=2.0)
    for mode in ({}, PATH):
        sc = _scene([ball], **mode)
        img = render(sc, sc.initial_state(), width=9, height=9, samples=16)
        c = img[4, 4]
        # at normal incidence through the centre: about color^(2 / distance) = color, plus ~4 %
        # reflected and the inner reflections
        assert c[0] > c[1] > c[2], (mode, c)
        np.testing.assert_allclose(c, [0.9, 0.5, 0.2], atol=0.06)
        assert img[0, 0].tolist() == pytest.approx([1, 1, 1])  # the environment beside it


def test_glass_ball_refracts_in_path_mode():
    """A ball lens turns a horizontal ray through its upper half downwards: a pixel above the centre
    sees the red ground (the sky blends into it below the horizon), one below it the blue sky. The
    §5 panes (paper mode) let the rays go straight: the sky above, the ground's start below."""
    sky = {"kind": "sky", "zenith": [0, 0, 1], "horizon": [0, 0, 1], "ground": [1, 0, 0], "up": [0, 0, 1],
           "intensity": 1}
    out = {}
    for name, mode in (("paper", {}), ("path", PATH)):
        sc = _scene([_ball("glass", ior=1.5)], environment=sky, **mode)
        out[name] = render(sc, sc.initial_state(), width=15, height=15, samples=16)
    up, down = out["path"][5, 7], out["path"][9, 7]  # 0.7 radii above and below the centre
    assert up[0] > 0.5 and out["paper"][5, 7][0] < 0.2, (up, out["paper"][5, 7])
    assert down[0] < 0.1 and out["paper"][9, 7][0] > 0.15, (down, out["paper"][9, 7])


def test_liquid_blocks_shadow_rays_in_both_modes():
    floor = {"kind": "plane", "point": [0, 0, -1.0], "normal": [0, 0, 1], "color": [1, 1, 1]}
    light = [{"kind": "directional", "direction": [0, 0, -1], "intensity": 1.0}]
    cam = {"position": [0, -6, 2], "look_at": [0, 0, -1], "up": [0, 0, 1], "fov": 20}
    dark = {"kind": "constant", "color": [0, 0, 0], "intensity": 0}
    for mode in ({}, PATH):
        vals = []
        for objs in ([floor], [floor, _ball("liquid", center=[0, 0, 0.5], radius=0.5, color=[1, 1, 1])]):
            sc = Scene.from_dict({"objects": objs, "render": {"camera": cam, "environment": dark,
                                                               "lights": light, "exposure": 0, **mode}})
            img = render(sc, sc.initial_state(), width=21, height=21, samples=4)
            vals.append(img[10, 10].mean())  # the floor point under the ball, seen beside it
        assert vals[0] > 0.5 and vals[1] < 0.05 * vals[0], (mode, vals)


# ------------------------------------------------------------------------------- reference

def test_reference_renders_liquid_and_glass_balls():
    pytest.importorskip("mitsuba")
    from foamlab.reference import render_reference

    sc = _scene([_ball("liquid", color=[0.9, 0.5, 0.2], distance=2.0, center=[-1.2, 0, 0]),
                 _ball("glass", center=[1.2, 0, 0])])
    img = render_reference(sc, sc.initial_state(), width=24, height=12, samples=64)
    assert img.shape == (12, 24, 3) and np.isfinite(img).all()
    c = img[6, 9] / img[0, 0]  # the liquid's centre against the environment
    assert c[0] > c[1] > c[2] and c[2] < 0.5, c
