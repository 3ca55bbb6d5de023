"""foamlab/render/warm.py: the shader's warm-up, in this process or in a child of its own."""

import subprocess
import sys

from foamlab.render import warm
from foamlab.scene import Scene

SCENE = {"name": "warm", "foam": {"initial": {"count": 30, "box": [[0, 0, 0], [4, 4, 4]], "radius_mean": 0.6}},
         "render": {"mode": "paper", "environment": {"kind": "sky"}}}


def test_warm_here_leaves_the_mode_compiled_and_the_child_then_is_not_needed():
    scene = Scene.from_dict(SCENE)
    warm.warm(scene)  # compiles, or loads from the suite's cache
    assert warm.compiled(scene)
    assert warm.start(scene) is None


def test_the_child_entry_point_warms_a_scene_from_standard_input():
    scene = Scene.from_dict(SCENE)
    warm.warm(scene)  # so that the child only loads the kernels
    out = subprocess.run([sys.executable, "-m", "foamlab.render.warm"], check=False, input=scene.to_json(),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    bad = subprocess.run([sys.executable, "-m", "foamlab.render.warm"], check=False, input="{not json",
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and "not valid JSON" in bad.stderr


def test_start_runs_a_child_when_the_kernels_are_not_cached(monkeypatch):
    scene = Scene.from_dict(SCENE)
    warm.warm(scene)
    monkeypatch.setattr(warm, "compiled", lambda s: False)
    child = warm.start(scene)
    assert child is not None
    assert child.wait(timeout=300) == 0


def test_compiled_looks_at_the_kernel_of_the_scene_s_mode(monkeypatch):
    seen = []
    monkeypatch.setattr("foamlab.kernel_cache.cached", lambda f, name: seen.append(name) or True)
    for mode in ("paper", "path"):
        d = dict(SCENE, render={"mode": mode})
        assert warm.compiled(Scene.from_dict(d))
    assert seen == ["render_rows", "render_rows_path"]


def test_render_command_compiles_ahead_only_while_it_simulates(monkeypatch, tmp_path):
    """`foamlab render --seconds S` starts the child for the mode it renders in (--mode included);
    without a simulation first (no --seconds, --seconds 0, --state) or with --reference, none."""
    from foamlab.render import command

    started = []
    monkeypatch.setattr(warm, "start", lambda scene: started.append(scene.render.get("mode", "paper")))
    scene = Scene.from_dict(SCENE)
    out = str(tmp_path / "x.png")

    def child(*argv):
        return command._warm_child(command._parser().parse_args(["p.json", "--out", out, *argv]), scene)

    for argv in ((), ("--seconds", "0"), ("--state", "f.npz"), ("--seconds", "1", "--reference")):
        child(*argv)
    assert started == []
    child("--seconds", "1")
    child("--seconds", "1", "--mode", "path")
    assert started == ["paper", "path"]


def test_wait_ends_with_the_child_or_when_abandoned():
    import threading
    import time

    assert warm.wait(None)
    quick = subprocess.Popen([sys.executable, "-c", "pass"])
    assert warm.wait(quick, threading.Event()) and quick.poll() == 0
    slow = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    flag = threading.Event()
    threading.Timer(0.5, flag.set).start()
    t0 = time.monotonic()
    assert not warm.wait(slow, flag)
    assert time.monotonic() - t0 < 10 and slow.poll() is None
    warm.stop(slow)
    assert slow.poll() is not None
