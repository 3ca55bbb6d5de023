"""The lab driven from Python through its GUI handles, as a browser would (no browser needed)."""

import json
from pathlib import Path
import urllib.request

import numpy as np
import pytest

from foamlab import Scene
from foamlab.errors import PresetError
from .conftest import preset_in_view, wait_until


def has_renderer() -> bool:
    try:
        from foamlab import render

        return callable(getattr(render, "render", None))
    except ImportError:
        return False


def test_sliders_change_the_running_simulation(make_lab):
    lab = make_lab()
    lab.panel.k_r.value = 2.5
    lab.panel.gravity.value = 0.6
    lab.panel.accuracy.value = "balanced"
    wait_until(lambda: lab.simulator.scene.foam.k_r == 2.5, what="k_r to reach the simulator")
    sim_scene = wait_until(lambda: lab.simulator.scene.foam.gravity[2] == pytest.approx(-0.6)
                           and lab.simulator.scene, what="gravity to reach the simulator")
    assert sim_scene.accuracy == "balanced"
    assert lab.scene.foam.k_r == 2.5  # what an export would write
    frame = lab.wait_for_frame(lab.wait_for_frame().seq)
    assert frame.state.time > 0 and frame.stats["count"] == 50
    # frames go out from the UI thread, throttled to max_fps: the first may trail the frame above
    wait_until(lambda: lab.frames_sent > 0, what="a frame to reach the scene")


def test_the_gravity_number_shows_beside_the_sliders_and_follows_gravity(make_lab):
    """The Foam folder says the running foam's gravity number and its verdict
    (foamlab/rheology.py); raising gravity raises the number."""
    from foamlab.viewer.lab import gravity_text

    lab = make_lab()
    text = wait_until(lambda: lab.panel.gravity_hint.content, what="the gravity number")
    assert "gravity number" in text and "foam" in text
    low = lab.scene.gravity_number(lab.wait_for_frame().state).number
    lab.panel.gravity.value = 3.0
    wait_until(lambda: lab.simulator.scene.foam.gravity[2] == pytest.approx(-3.0), what="gravity")
    high = lab.scene.gravity_number(lab.wait_for_frame().state).number
    assert high > 5 * low
    wait_until(lambda: lab.panel.gravity_hint.content != text, timeout=30,
               what="the hint to follow gravity")
    assert lab.panel.description.content == lab.scene.description  # the preset's own words
    flat = Scene.from_dict({**lab.scene.to_dict(), "foam": {**lab.scene.to_dict()["foam"], "k_a": 0.0}})
    assert "liquid" in gravity_text(flat, lab.wait_for_frame().state)


def test_slider_ranges_suit_the_preset(make_lab):
    lab = make_lab()
    for key in ("k_r", "k_a", "k_v", "k_air", "gravity"):
        h = lab.panel.sliders[key]
        assert h.min <= h.value <= h.max and h.max >= 2 * h.value, key
    assert lab.panel.k_air.min > 0
    assert not lab.panel.source_rate.visible  # no sources in small.json


def test_pause_step_and_reset(make_lab):
    lab = make_lab()
    lab.panel.pause.value = True
    wait_until(lambda: not lab.sim.playing, what="pause")
    # a frame that was being computed when Pause came may still land; then nothing more
    wait_until(lambda: lab.wait_for_frame(lab.wait_for_frame().seq, timeout=0.3) is None,
               what="the simulation to go quiet")
    seq = lab.wait_for_frame().seq
    lab.panel.step.value = True
    frame = lab.wait_for_frame(seq, timeout=30)
    assert frame is not None and not frame.playing and frame.seq == seq + 1
    assert lab.wait_for_frame(frame.seq, timeout=0.5) is None  # paused: no more frames
    lab.panel.reset.value = True
    frame = wait_until(lambda: lab.wait_for_frame().generation == 1 and lab.wait_for_frame(),
                       what="the reset frame")
    assert frame.state.time == 0.0


def test_bad_typed_value_is_refused(make_lab):
    lab = make_lab()
    lab.panel.render_width.value = 0
    lab.panel.render_samples.value = -3
    assert lab.sync()
    assert lab.sync()  # the revert posted by the refusal has run
    assert lab.panel.render_width.value == 48 and lab.panel.render_samples.value == 1
    text = " ".join(body for _, body in lab.messages)
    assert "render width: must be a whole number from 16 to 4096, got 0" in text
    assert "render samples" in text
    assert not lab.set_param("k_air", 0.0)  # the simulator's own check names the field
    assert "foam.k_air" in lab.messages[-1][1]
    assert lab.scene.foam.k_air == 0.2


def test_preset_dropdown_loads_and_refuses(make_lab, presets):
    lab = make_lab()
    assert set(lab.panel.preset.options) == {"small", "other", "bad"}
    before = lab.scene
    lab.panel.preset.value = "bad"
    assert "foam.k_air" in lab.messages[-1][1] and "bad" in lab.messages[-1][1]
    assert lab.scene is before and lab.simulator.scene.foam.k_air == 0.2
    assert lab.sync() and lab.sync()
    assert lab.panel.preset.value == "small"  # the dropdown went back

    lab.panel.preset.value = "other"
    assert lab.scene.name == "other"
    wait_until(lambda: lab.wait_for_frame().stats.get("count", 0) >= 30, what="the other preset")
    assert lab.sync()
    assert lab.panel.source_rate.visible and lab.panel.k_r.value == 3.0
    lab.panel.source_rate.value = 9.0
    wait_until(lambda: lab.simulator.scene.foam.sources[0].rate == 9.0, what="source rate")


def test_export_writes_a_loadable_preset(make_lab, presets):
    lab = make_lab()
    lab.panel.k_v.value = 0.75
    lab.panel.export_name.value = "../My foam!"
    lab.panel.export.value = True
    path = presets / "My-foam.json"
    assert path.is_file(), lab.messages
    loaded = Scene.load(path)
    assert loaded.foam.k_v == 0.75 and loaded.name == "My-foam"
    assert loaded.to_dict() == lab.export_scene("My-foam").to_dict()
    assert loaded.render["camera"]["fov"] > 0 and loaded.render["width"] == 48
    assert not list(presets.parent.glob("*.json"))  # nothing outside presets/

    before = path.read_bytes()
    lab.panel.k_v.value = 0.25
    assert lab.export_preset("My foam") is None  # no silent overwrite
    assert "already exists" in lab.messages[-1][1]
    assert path.read_bytes() == before
    assert lab.export_preset("///") is None and "export name" in lab.messages[-1][1]
    assert not list(presets.glob(".tmp*"))
    lab.sync()
    assert "My-foam" in lab.panel.preset.options


@pytest.mark.skipif(not has_renderer(), reason="foamlab.render.render is not there yet")
def test_render_shows_an_image_and_saves_a_snapshot(make_lab, tmp_path):
    lab = make_lab()
    lab.panel.render_button.value = True
    wait_until(lambda: lab.render_result is not None, timeout=120, what="the render")
    wait_until(lambda: lab.panel.image.visible, what="the image in the panel")
    assert lab.render_result.image.shape == (32, 48, 3)
    assert lab.panel.image.image.shape == (32, 48, 3)
    lab.panel.snapshot.value = True
    pngs = list((tmp_path / "snapshots").glob("small-*.png"))
    assert len(pngs) == 1
    from PIL import Image

    meta = json.loads(next(v for v in Image.open(pngs[0]).text.values() if v.startswith("{")))
    assert "small" in json.dumps(meta)


def test_render_is_progressive_and_ends_on_the_one_shot_picture(make_lab, monkeypatch):
    """Render with several samples shows pictures as the samples come (one sample first) and ends
    on the image a one-shot render of the same job gives, bit for bit."""
    from foamlab.render import renderer
    from foamlab.viewer.lab import default_render

    monkeypatch.setattr(renderer, "PREVIEW_EVERY_S", 1e-9)  # a picture after every sample
    lab = make_lab()
    lab.panel.render_fields["samples"].value = 4
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None, timeout=120, what="the render")
    assert lab.previews == 3  # after samples 1, 2 and 3; the 4th is the final picture
    job = lab.render_result.job
    one = default_render(job.scene, job.state, width=job.width, height=job.height, samples=job.samples,
                         camera=job.camera)
    np.testing.assert_array_equal(lab.render_result.image, one)
    wait_until(lambda: "4 samples," in lab.panel.render_info.content, what="the final caption")


def slow_render(scene, state, *, width, height, samples, camera, progress, cancel):
    for i in range(2000):
        if cancel.is_set():
            return None
        progress(i / 2000)
        cancel.wait(0.01)
    return np.zeros((height, width, 3))


def test_render_cancel_keeps_the_lab_responsive(make_lab):
    lab = make_lab(render_fn=slow_render)
    assert lab.request_render()
    wait_until(lambda: lab.panel.progress.visible, what="the progress bar")
    assert not lab.request_render()  # one at a time
    seq = lab.wait_for_frame().seq
    assert lab.wait_for_frame(seq, timeout=30) is not None  # the simulation goes on meanwhile
    lab.panel.cancel_button.value = True
    wait_until(lambda: not lab.rendering and "cancelled" in lab.panel.render_info.content,
               what="the cancel")
    assert lab.render_result is None


def broken_render(*args, **kwargs):
    raise RuntimeError("shader exploded")


def test_render_fault_is_shown(make_lab):
    lab = make_lab(render_fn=broken_render)
    assert lab.request_render()
    wait_until(lambda: any("shader exploded" in b for _, b in lab.messages), what="the message")
    wait_until(lambda: not lab.rendering, what="the worker to be free")
    assert lab.request_render()  # the worker lives on


def test_simulation_fault_pauses_and_keeps_serving(make_lab):
    from foamlab.viewer.lab import default_simulator

    calls = {"n": 0}

    def faulty(scene, state):
        sim = default_simulator(scene, state)
        real = sim.advance

        def advance(seconds):
            calls["n"] += 1
            if calls["n"] == 3:
                raise FloatingPointError("bubbles went to infinity")
            return real(seconds)

        sim.advance = advance
        return sim

    lab = make_lab(simulator_factory=faulty)
    wait_until(lambda: any("went to infinity" in b for _, b in lab.messages), what="the fault")
    assert not lab.sim.playing and lab.sim.alive
    with urllib.request.urlopen(lab.url, timeout=10) as r:
        assert r.status == 200
    lab.play()  # goes on from the last good state
    seq = lab.wait_for_frame().seq
    assert lab.wait_for_frame(seq, timeout=30) is not None


def test_meshes_of_containers():
    from foamlab.viewer import meshes

    s = Scene.from_dict({"objects": [
        {"kind": "box", "min": [0, 0, 0], "max": [1, 2, 3]},
        {"kind": "prism", "radius": 1, "height": 2, "sides": 6},
        {"kind": "convex", "planes": [[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [-1, -1, -1, -1]]},
        {"kind": "sphere", "center": [0, 0, 0], "radius": 2}]})
    box, prism, tet, sphere = (meshes.object_mesh(o, np.zeros(3), 10) for o in s.objects)
    assert box.volume == pytest.approx(6.0)
    assert prism.volume == pytest.approx(2 * 3 * np.sqrt(3) / 2)
    assert tet.volume == pytest.approx(1 / 6)
    assert sphere.volume == pytest.approx(4 / 3 * np.pi * 8, rel=0.02)
    quad = meshes.plane_mesh((0, 0, 1), (0, 0, 2), (5, 5, 5), 4.0)
    assert np.allclose(quad.vertices[:, 2], 1) and quad.area == pytest.approx(16)
    c = meshes.colormap(np.array([-1, 0, 1, 2, np.nan]))
    assert c.dtype == np.uint8 and c.shape == (5, 3)


def test_first_browser_sees_the_scene_from_its_start(make_lab):
    """serve() runs the lab with restart_for_first_client: the kernels compile and the foam steps
    before anyone looks, and the first browser to connect gets the scene from t = 0 (once)."""
    lab = make_lab(restart_for_first_client=True)
    wait_until(lambda: lab.wait_for_frame().state.time > 0.2, what="the foam to run a while")
    lab._client_connected(None)  # what viser calls when a browser connects
    frame = wait_until(lambda: lab.wait_for_frame().generation == 1 and lab.wait_for_frame(),
                       what="the restarted frame")
    assert frame.state.time < 0.2
    lab._client_connected(None)  # a second tab does not restart the scene
    wait_until(lambda: lab.wait_for_frame().state.time > 0.3, what="the foam to run on")
    assert lab.wait_for_frame().generation == 1


# ------------------------------------------------------------------------------- record

def _small_record(lab, **values):
    for key, v in values.items():
        lab.panel.record_fields[key].value = v


def test_record_makes_a_clip_beside_the_live_view(make_lab, tmp_path):
    from foamlab.animation.encode import count_video_frames

    lab = make_lab()
    lab.wait_for_frame()
    _small_record(lab, seconds=0.12, fps=25.0, width=32, height=24, samples=1)
    seq = lab.wait_for_frame().seq
    lab.panel.record_button.value = True
    wait_until(lambda: lab.recording or lab.record_result is not None, what="the recording to start")
    assert lab.wait_for_frame(seq, timeout=120) is not None  # the live simulation goes on meanwhile
    wait_until(lambda: lab.record_result is not None, timeout=180, what="the clip")
    clip = lab.record_result
    assert clip.video.startswith(str(tmp_path / "snapshots")) and clip.video.endswith(".mp4")
    assert count_video_frames(clip.video) == 3
    wait_until(lambda: lab.panel.record_player.visible, what="the player in the panel")
    assert "data:video/mp4;base64," in lab.panel.record_player.content
    assert not lab.panel.record_download.disabled and not lab.panel.record_button.disabled
    assert "Recorded 3 frames" in lab.panel.record_info.content


def test_record_refuses_bad_values_and_can_be_cancelled(make_lab):
    lab = make_lab()
    lab.wait_for_frame()
    assert not lab.request_record(seconds=0)
    assert "record seconds" in lab.messages[-1][1]
    assert not lab.request_record(width=20.5)
    assert "record width" in lab.messages[-1][1]
    assert lab.request_record(seconds=20.0, fps=25.0, width=48, height=32, samples=4)
    assert not lab.request_record()  # one at a time
    wait_until(lambda: lab.panel.record_progress.value > 0, timeout=120, what="a first frame")
    lab.panel.record_cancel.value = True
    wait_until(lambda: not lab.recording and "cancelled" in lab.panel.record_info.content, timeout=60,
               what="the cancel")
    assert lab.record_result is None
    assert lab.request_record(seconds=0.04, fps=25.0, width=32, height=24, samples=1)  # the next one works
    wait_until(lambda: lab.record_result is not None, timeout=120, what="the next clip")


def test_the_shader_is_prepared_in_the_background_at_start(make_lab):
    """foamlab's renderer is compiled (or loaded) while the lab starts; the panel then says Render
    answers at once. A caller's own render_fn is left alone."""
    lab = make_lab()
    wait_until(lambda: lab.shader_ready_seconds is not None, timeout=180, what="the shader warm-up")
    wait_until(lambda: "Shader ready" in lab.panel.render_info.content, what="the panel to say so")
    other = make_lab(render_fn=slow_render)
    assert other._shader_thread is None and other.shader_ready_seconds is None


def test_a_first_start_waits_for_the_shader_s_child_process_and_stop_ends_it(make_lab, monkeypatch):
    """Where the shader is not in numba's cache yet, the lab starts a child process to compile it
    (foamlab/render/warm.py) and loads it once the child is done; stopping the lab ends a child
    still at work instead of waiting for its compile."""
    import subprocess
    import sys
    import time

    from foamlab.render import warm

    children = []

    def child(seconds):
        def start(scene):
            children.append(subprocess.Popen([sys.executable, "-c", f"import time; time.sleep({seconds})"]))
            return children[-1]
        return start

    monkeypatch.setattr(warm, "start", child(120))
    assert make_lab()._shader_child is None and children == []  # shader_process=False: none
    lab = make_lab(shader_process=True)
    assert lab._shader_child is children[0]
    wait_until(lambda: lab.ready_seconds is not None, what="the simulation")
    time.sleep(1.0)
    assert lab.shader_ready_seconds is None  # still waiting for the child
    assert lab.request_render()  # a Render pressed meanwhile waits for the child too, and cancels
    time.sleep(1.0)
    assert lab.rendering and lab.render_result is None
    lab.panel.cancel_button.value = True
    wait_until(lambda: not lab.rendering and "cancelled" in lab.panel.render_info.content,
               what="the cancel while waiting")
    assert children[0].poll() is None
    t0 = time.monotonic()
    lab.stop()
    assert time.monotonic() - t0 < 20 and children[0].poll() is not None
    monkeypatch.setattr(warm, "start", child(0.5))
    done = make_lab(shader_process=True)
    wait_until(lambda: done.shader_ready_seconds is not None, timeout=180, what="the warm-up after the child")
    assert children[1].poll() == 0


def test_the_picture_is_shown_large_and_toggles_with_the_live_view(make_lab):
    lab = make_lab()
    assert not lab.panel.picture_window.visible and not lab.panel.picture_toggle.visible
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None and lab.panel.picture_window.visible, timeout=120,
               what="the picture window")
    p = lab.panel
    assert p.picture.image.shape == lab.render_result.image.shape  # at its own size
    assert "samples" in p.picture_info.content and p.picture_toggle.label == "Show the live view"
    p.picture_toggle.value = True  # a click: back to the live view
    wait_until(lambda: not p.picture_window.visible, what="the live view")
    assert p.picture_toggle.label == "Show the picture"
    p.picture_toggle.value = True
    wait_until(lambda: p.picture_window.visible, what="the picture again")
    p.picture_close.value = True
    wait_until(lambda: not p.picture_window.visible, what="Close")


def test_the_clip_loops_at_its_duration_and_the_toggle_stops_it(make_lab, presets, tmp_path):
    """A preset with ``duration`` starts over when its simulated time reaches it (a new
    generation from t = 0, the live parameters kept); with Loop off it runs on."""
    d = json.loads((presets / "small.json").read_text())
    d["duration"] = 0.3
    (presets / "looping.json").write_text(json.dumps(d))
    lab = make_lab("looping")  # in real time: a frame every 1/25 s of simulated time
    assert lab.panel.loop.visible and lab.panel.loop.value and "0.3" in lab.panel.loop.label
    lab.panel.k_r.value = 2.5
    frame = wait_until(lambda: lab.loops >= 1 and lab.wait_for_frame().generation >= 1 and lab.wait_for_frame(),
                       timeout=120, what="the clip to start over")
    assert frame.state.time < 0.3 + 0.05 and lab.simulator.scene.foam.k_r == 2.5
    lab.panel.loop.value = False
    gen = lab.wait_for_frame().generation
    wait_until(lambda: lab.wait_for_frame().state.time > 0.6, timeout=120, what="the scene to run on")
    assert lab.wait_for_frame().generation == gen


def test_the_slides_stay_in_the_default_view_for_their_clip():
    """slide and slide-3000 loop every ``duration`` seconds (README): over one clip the foam's
    centre stays inside the preset camera's view (a 4:3 window) and most bubbles with it, so a
    lab left running shows foam after 10 minutes, and the Figure 9 motion of the first seconds is
    the preset's own (nothing added to the scene)."""
    from foamlab import Simulator

    root = Path(__file__).resolve().parents[2] / "presets"
    for name in ("slide", "slide-3000"):
        sc = Scene.load(root / f"{name}.json")
        assert sc.duration is not None and 5 <= sc.duration <= 20, name
        sim = Simulator(sc.replace(accuracy="draft"), seed=0)
        for _ in range(int(sc.duration)):
            st = sim.advance(1.0)
            assert preset_in_view(sc, st.positions.mean(axis=0))[0], (name, sim.time)  # the centre
            inside = preset_in_view(sc, st.positions)
            assert inside.mean() >= 0.5, (name, sim.time, inside.mean())


def test_render_look_controls_validate_and_reach_the_render(make_lab):
    """Mode, environment, exposure and interference in the Render folder: a bad exposure is refused
    with a notice naming render.exposure and the field goes back; good values reach the render's
    scene (and so the snapshot's metadata)."""
    lab = make_lab()
    p = lab.panel
    assert p.render_mode.value == "paper" and p.render_environment.value == "preset"
    assert p.render_exposure.value == "auto" and p.render_interference.value is False
    p.render_exposure.value = "bright"
    wait_until(lambda: any("render.exposure" in body for _, body in lab.messages), what="the refusal")
    wait_until(lambda: p.render_exposure.value == "auto", what="the field to go back")
    p.render_exposure.value = "99"
    wait_until(lambda: sum("render.exposure" in body for _, body in lab.messages) == 2, what="out of range")
    wait_until(lambda: p.render_exposure.value == "auto", what="the field to go back")
    p.render_exposure.value = "1.5"
    p.render_mode.value = "path"
    p.render_environment.value = "sky"
    p.render_interference.value = True
    lab.sync()
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None, timeout=180, what="the render")
    r = lab.render_result.job.scene.render
    assert r["mode"] == "path" and r["environment"]["kind"] == "sky" and r["exposure"] == 1.5
    assert r["film_thickness"] == lab.DEFAULT_FILMS
    assert lab.scene.render.get("mode", "paper") == "paper"  # the preset itself is untouched
    assert r.get("radiance_cache") is None  # plain path mode


def test_render_mode_path_with_the_cache_reaches_the_render(make_lab):
    """The Mode dropdown's "path + cache": path mode with the radiance cache's defaults
    (foamlab/render/cache.py) in the render's scene; "path" again turns the cache off."""
    lab = make_lab()
    p = lab.panel
    p.render_mode.value = "path + cache"
    lab.sync()
    over = lab.render_overrides()
    assert over["mode"] == "path" and over["radiance_cache"] is True
    p.render_mode.value = "path"
    lab.sync()
    assert lab.render_overrides()["radiance_cache"] is None
    with pytest.raises(PresetError) as e:
        lab.render_overrides({**{k: h.value for k, h in p.render_look.items()}, "mode": "cached"})
    assert "render.mode" in str(e.value) and "path + cache" in str(e.value)
    p.render_mode.value = "path + cache"
    lab.sync()
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None, timeout=180, what="the render")
    r = lab.render_result.job.scene.render
    assert r["mode"] == "path" and r["radiance_cache"] is True


@pytest.mark.parametrize("name, seconds", [("wet", 600.0), ("dry", 120.0), ("glass", 30.0)])
def test_the_other_presets_keep_their_foam_in_the_default_view(name, seconds):
    """Left running, wet and dry (no gravity, no objects) still show all their foam after 10
    minutes (dry 2 minutes here: as dry as the model allows it is stiff, and 600 s take 90 s of
    the suite; 600 s passed this test on 2026-12-16); glass holds its foam in the glass (30 s here:
    sources and rupture near their balance; 600 s were checked by hand, 2026-12-16: every bubble in
    view, 960-1,040 of them)."""
    from foamlab import Simulator

    sc = Scene.load(Path(__file__).resolve().parents[2] / "presets" / f"{name}.json")
    st = Simulator(sc, seed=0).advance(seconds)
    inside = preset_in_view(sc, st.positions)
    assert len(inside) > 100 and inside.mean() > 0.95, (name, len(inside), inside.mean())


def test_render_lens_controls_validate_reach_the_render_and_the_export(make_lab):
    """Aperture and Focus in the Render folder (the thin lens, foamlab/render/camera.py): bad text
    is refused with a notice naming render.camera.<field> and the field goes back; good values reach
    the render's camera and an exported preset; aperture 0 is a pinhole again (no lens keys)."""
    lab = make_lab()
    p = lab.panel
    assert p.render_aperture.value == "0" and p.render_focus.value == "auto"
    assert lab.render_lens() == {}
    for field, bad, path in (("aperture", "-1", "render.camera.aperture_radius"),
                             ("aperture", "wide", "render.camera.aperture_radius"),
                             ("focus", "0", "render.camera.focus_distance")):
        n = sum(path in body for _, body in lab.messages)
        getattr(p, "render_" + field).value = bad
        wait_until(lambda: sum(path in body for _, body in lab.messages) == n + 1, what="the refusal")
        good = "0" if field == "aperture" else "auto"
        wait_until(lambda: getattr(p, "render_" + field).value == good, what="the field to go back")
    p.render_aperture.value = "0.4"
    lab.sync()
    assert lab.render_lens() == {"aperture_radius": 0.4}  # focus auto: on the look-at point
    p.render_focus.value = "12.5"
    lab.sync()
    assert lab.request_render()
    wait_until(lambda: lab.render_result is not None, timeout=180, what="the render")
    cam = lab.render_result.job.camera
    assert cam["aperture_radius"] == 0.4 and cam["focus_distance"] == 12.5 and "position" in cam
    exported = lab.export_scene("lens").render["camera"]
    assert exported["aperture_radius"] == 0.4 and exported["focus_distance"] == 12.5
    p.render_aperture.value = "0"
    lab.sync()
    exported = lab.export_scene("pinhole").render["camera"]
    assert "aperture_radius" not in exported and "focus_distance" not in exported


def _first_sphere_hit(origin, d, pos, rad):
    """The nearest positive ray parameter at which ``origin + t d`` (unit ``d``) meets a sphere."""
    oc = origin - pos
    b = oc @ d
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - rad * rad)
    ok = disc >= 0
    s = np.sqrt(np.where(ok, disc, 0.0))
    t = np.where(ok, np.where(-b - s > 0, -b - s, -b + s), np.inf)
    t = np.where(t > 0, t, np.inf)
    return float(t.min())


def test_ctrl_click_focuses_on_the_first_surface_along_the_ray(make_lab):
    """A Ctrl+click's ray (here handed to focus_at as viser would) sets Focus to the distance
    along the view of the first bubble it meets: a plain ray-sphere intersection over the frame's
    bubbles, projected on the view, seen through the container's glass wall; a ray that meets
    nothing is refused and Focus stays."""
    from foamlab.render import shading_points
    from foamlab.viewer.cameras import client_camera

    lab = make_lab()
    lab.panel.pause.value = True  # the frame the click meets is the one measured here
    wait_until(lambda: not lab.sim.playing, what="pause")
    wait_until(lambda: lab.wait_for_frame(lab.wait_for_frame().seq, timeout=0.3) is None,
               what="the simulation to go quiet")
    st = lab.wait_for_frame().state
    cam = client_camera(None, lab._base_scene)
    o = np.asarray(cam["position"], float)
    view = np.subtract(cam["look_at"], o)
    view /= np.linalg.norm(view)
    # towards a bubble off the axis, so that the distance along the view differs from the ray's
    target = st.positions[np.argmax(np.linalg.norm(st.positions - st.positions.mean(axis=0), axis=1))]
    d = (target - o) / np.linalg.norm(target - o)
    t = _first_sphere_hit(o, d, st.positions, st.radii)
    assert shading_points(lab._base_scene, st, o, d, max_points=1)[0].rule == 6  # the wall first
    f = lab.focus_at(o, d)
    assert f == pytest.approx(t * float(d @ view), rel=1e-6)
    assert float(d @ view) < 0.9999  # the projection matters here
    wait_until(lambda: lab.panel.render_focus.value == f"{f:.4g}", what="the Focus field")
    lab.sync()
    assert lab.render_lens({"aperture": "0.3", "focus": lab.panel.render_focus.value})[
        "focus_distance"] == pytest.approx(f, rel=1e-3)
    n = len(lab.messages)
    assert lab.focus_at(o, -view) is None  # away from the foam: nothing there
    assert "met no bubble" in lab.messages[n][1]
    assert lab.panel.render_focus.value == f"{f:.4g}"


@pytest.mark.parametrize("dt, text", [(1 / 60, "1/60"), (0.04, "1/25"), (0.0025, "1/400"),
                                      (0.03, "0.03"), (1.0, "1"), (0.0123, "0.0123")])
def test_the_cost_line_writes_a_step_as_a_fraction_of_a_second_where_it_is_one(dt, text):
    from foamlab.viewer.lab import step_text

    assert step_text(dt) == text
