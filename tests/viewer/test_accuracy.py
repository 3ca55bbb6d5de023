"""Issue 5 in the app: the live cost of the accuracy, the "Estimate error" button, sharing the
cores between the simulation and renders, and the camera's up direction."""

import math
import threading

import numpy as np
import pytest

from foamlab import Scene
from .conftest import SMALL, small_preset, wait_until


def test_live_cost_shows_per_frame_figures(make_lab):
    lab = make_lab()
    lab.panel.accuracy.value = "balanced"
    wait_until(lambda: lab.simulator.scene.accuracy == "balanced", what="balanced")
    frame = lab.wait_for_frame(lab.wait_for_frame().seq + 2)
    assert frame.steps >= 1 and frame.rejected >= 0 and frame.capped >= 0 and frame.wall_ms > 0
    text = wait_until(lambda: "**balanced**" in lab.panel.cost.content and lab.panel.cost.content,
                      what="the cost text")
    for words in ("ms/frame", "steps/frame", "rejected", "capped", "CG", "residual"):
        assert words in text, words
    from foamlab.sim.accuracy import resolve

    solver = {"cg": "CG", "jacobi": "Jacobi"}[resolve("draft").solver]
    lab.panel.accuracy.value = "draft"
    wait_until(lambda: "**draft**" in lab.panel.cost.content and solver in lab.panel.cost.content,
               what="the draft cost text")


def test_estimate_error_button_shows_a_result(make_lab):
    lab = make_lab()
    lab.panel.accuracy.value = "draft"
    wait_until(lambda: lab.simulator.scene.accuracy == "draft", what="draft")
    t_before = lab.wait_for_frame().state.time
    lab.panel.estimate.value = True  # as a click in the browser
    wait_until(lambda: lab.estimates_shown == 1, timeout=60, what="the estimate in the panel")
    r = lab.error_estimate
    assert r.level == "draft" and r.reference == "accurate"
    assert math.isfinite(r.error) and r.error > 0
    assert r.wall_level > 0 and r.wall_reference > 0 and r.ratio > 0 and r.seconds > 0
    assert r.bubbles == 50
    assert "error" in lab.panel.estimate_info.content and not lab.panel.estimate.disabled
    # the live simulation ran on meanwhile, at its own level
    assert lab.simulator.scene.accuracy == "draft"
    wait_until(lambda: lab.wait_for_frame().state.time > t_before, what="the live simulation")


def test_estimate_refuses_a_second_one_while_running(make_lab):
    lab = make_lab()
    assert lab.estimate_error(duration=0.2)
    if lab.estimating:  # it may already have finished on a fast machine
        assert not lab.estimate_error()
        assert "already running" in lab.messages[-1][1]
    wait_until(lambda: lab.estimates_shown == 1, timeout=60, what="the estimate")


def test_tighter_level_has_smaller_error_on_the_same_state():
    from foamlab.sim.simulator import Simulator
    from foamlab.viewer.estimate import estimate_error, reference_accuracy

    scene = Scene.from_dict(SMALL)
    sim = Simulator(scene, seed=0)
    sim.advance(0.2)  # falling and starting to touch
    state = sim.state
    errors = {}
    for level in ("draft", "balanced", "accurate"):
        r = estimate_error(scene.replace(accuracy=level), state, duration=0.2)
        assert math.isfinite(r.error) and r.error > 0, level
        errors[level] = r.error
    assert errors["balanced"] < errors["draft"]
    assert errors["accurate"] < errors["draft"]
    ref = reference_accuracy("accurate")  # accurate is compared with a tighter accurate
    assert ref["level"] == "accurate" and ref["tol"] < 1e-4 and ref["solver_tol"] <= 1e-10
    assert reference_accuracy("draft") == "accurate"


def test_estimate_stops_at_its_wall_budget():
    from foamlab.viewer.estimate import estimate_error

    scene = Scene.from_dict(SMALL).replace(accuracy="draft")
    r = estimate_error(scene, scene.initial_state(), duration=5.0, wall_budget=0.0)
    assert r.truncated and 0 < r.seconds <= 0.01 + 1e-12  # one chunk, then the budget check


def test_estimate_ignores_rupture_and_sources():
    from foamlab.viewer.estimate import side_scene

    d = small_preset(rupture_rate=0.5, sources=[{"rate": 5.0, "box": [[0, 0, 1], [0.2, 0.2, 1.2]],
                                                 "radius_mean": 0.1}])
    s = side_scene(Scene.from_dict(d), "accurate")
    assert s.foam.rupture_rate == 0 and s.foam.sources[0].rate == 0 and s.accuracy == "accurate"


def test_cpu_share_gives_way_to_foreground_jobs():
    from foamlab.viewer.sim_thread import CpuShare

    share = CpuShare(full=2)
    assert share.threads() == 2
    inside = threading.Event()
    release = threading.Event()

    def job():
        with share.foreground():
            inside.set()
            release.wait(10)

    t = threading.Thread(target=job)
    t.start()
    assert inside.wait(10)
    assert share.threads() == 1 and share.busy == 1
    release.set()
    t.join(10)
    assert share.threads() == 2 and share.busy == 0


def slow_render(scene, state, *, width, height, samples, camera, progress, cancel):
    for i in range(300):
        if cancel.is_set():
            return None
        progress(i / 300)
        cancel.wait(0.01)
    return np.zeros((height, width, 3))


def test_simulation_steps_with_one_thread_while_a_render_runs(make_lab):
    lab = make_lab(render_fn=slow_render)
    lab.cpu.full = 2  # as on a two-core machine, whatever this one has
    assert lab.request_render()
    wait_until(lambda: lab.cpu.busy == 1, what="the render to start")
    seq = lab.wait_for_frame().seq
    frame = lab.wait_for_frame(seq + 1, timeout=30)
    assert frame.threads == 1
    wait_until(lambda: not lab.rendering, timeout=30, what="the render")
    wait_until(lambda: lab.wait_for_frame().threads == 2, what="the full thread count back")


# ---------------------------------------------------------------------------------- camera

def test_camera_up_is_against_tilted_gravity():
    from foamlab.viewer.cameras import preset_camera

    g = (0.422618, 0.0, -0.906308)
    scene = Scene.from_dict(small_preset(gravity=list(g)))
    up = preset_camera(scene)["up"]
    assert np.allclose(up, -np.asarray(g) / np.linalg.norm(g))
    d = small_preset(gravity=list(g))
    d["render"]["camera"] = {"position": [0, -10, 3], "look_at": [0, 0, 0], "fov": 35}
    assert np.allclose(preset_camera(Scene.from_dict(d))["up"], up)  # a camera without up
    d["render"]["camera"]["up"] = [0, 0, 2]
    assert preset_camera(Scene.from_dict(d))["up"] == [0.0, 0.0, 1.0]  # the preset's own up
    none = Scene.from_dict(small_preset(gravity=[0, 0, 0]))
    assert preset_camera(none)["up"] == [0.0, 0.0, 1.0]


def test_slide_preset_opens_looking_down_the_slope(tmp_path):
    from pathlib import Path

    from foamlab.viewer.cameras import preset_camera

    root = Path(__file__).resolve().parents[2]
    scene = Scene.load(root / "presets" / "slide.json")
    cam = preset_camera(scene)
    g = np.asarray(scene.foam.gravity, float)
    if scene.render.get("camera", {}).get("up") is None:
        assert np.allclose(cam["up"], -g / np.linalg.norm(g))
    assert np.isclose(np.linalg.norm(cam["up"]), 1.0)


def test_lab_camera_follows_the_slope(make_lab, presets):
    import json

    g = [0.422618, 0.0, -0.906308]
    d = small_preset(gravity=g)
    d["name"] = "tilted"
    (presets / "tilted.json").write_text(json.dumps(d))
    lab = make_lab("tilted")
    assert np.allclose(lab.server.initial_camera.up, -np.asarray(g) / np.linalg.norm(g))
    lab.panel.preset.value = "small"  # back to -z gravity: the camera's up is +z again
    assert lab.sync()
    assert np.allclose(lab.server.initial_camera.up, [0, 0, 1])


def test_cpu_share_can_be_turned_off(monkeypatch):
    from foamlab.viewer.sim_thread import CpuShare

    monkeypatch.setenv("FOAMLAB_CPU_SHARE", "off")
    share = CpuShare(full=2)
    with share.foreground():
        assert share.threads() == 2
