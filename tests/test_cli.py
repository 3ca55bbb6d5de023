"""python -m foamlab simulate: frames at the preset's rate; bad input exits 2 with one line."""

import os
import subprocess
import sys

import numpy as np
import pytest

from foamlab import Scene
from foamlab.state import load_frames

ROOT = os.path.join(os.path.dirname(__file__), "..")


def run(*args):
    return subprocess.run([sys.executable, "-m", "foamlab", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)


@pytest.fixture
def small_preset(tmp_path):
    s = Scene.from_dict({"name": "tiny", "frame_rate": 20.0,
                         "foam": {"k_v": 1.0, "gravity": [0, 0, -1],
                                  "initial": {"count": 40, "box": [[0, 0, 1], [3, 3, 3]], "radius_mean": 0.4}},
                         "objects": [{"kind": "plane"}]})
    p = tmp_path / "tiny.json"
    s.save(p)
    return p


def test_simulate_writes_frames(small_preset, tmp_path):
    out = tmp_path / "f.npz"
    r = run("simulate", str(small_preset), "--seconds", "0.5", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    frames, scene_json = load_frames(out)
    assert len(frames) == 11  # frame 0 and 10 frames at 20 per second
    np.testing.assert_allclose([f.time for f in frames], np.arange(11) / 20.0, atol=1e-12)
    assert Scene.from_json(scene_json).name == "tiny"
    assert frames[-1].positions[:, 2].mean() < frames[0].positions[:, 2].mean()  # it fell


@pytest.mark.parametrize("args,msg", [
    (["simulate", "nope.json", "--seconds", "1"], "cannot read preset"),
    (["simulate", "{preset}", "--seconds", "-2"], "--seconds"),
    (["simulate", "{preset}", "--seconds", "nan"], "--seconds"),
    (["simulate", "{preset}"], "--seconds"),
    (["simulate", "{preset}", "--seconds", "1", "--accuracy", "ultra"], "--accuracy"),
    (["simulate", "{preset}", "--seconds", "1", "--out", "x.txt"], ".npz"),
    (["frobnicate"], "unknown command"),
    (["render", "{preset}", "--out", "x.png", "--exposure", "bright"], "--exposure"),
    (["render", "{preset}", "--out", "x.png", "--exposure", "21"], '-20 to 20, or "auto"'),
    (["render", "{preset}", "--out", "x.png", "--exposure", "nan"], "--exposure"),
    (["render", "{preset}", "--out", "x.png", "--exposure"], "--exposure"),
    (["render", "{preset}", "--out", "x.png", "--mode", "pathtrace"], "--mode"),
])
def test_bad_input_one_line_exit_2(args, msg, small_preset):
    r = run(*[a.replace("{preset}", str(small_preset)) for a in args])
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and msg in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_bad_preset_value_exit_2(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"foam": {"k_air": 0}}')
    r = run("simulate", str(p), "--seconds", "1")
    assert r.returncode == 2 and "foam.k_air" in r.stderr


def test_bench_sim_prints_its_tables(tmp_path):
    """A tiny run of the simulation benchmark: sections 1 and 2 with the reference ratio."""
    md = tmp_path / "bench.md"
    r = run("bench", "sim", "--sizes", "300", "--repeats", "1", "--skip", "3,4,5,6,7,8,9,10,11",
            "--markdown", str(md))
    assert r.returncode == 0, r.stderr
    text = md.read_text()
    assert "### 1. Per-step cost" in text and "### 2. Numpy reference vs foamlab" in text
    rows = [l for l in text.splitlines() if l.startswith("| 300 |")]
    assert len(rows) == 4  # three levels, then the reference row
    header = next(l for l in text.splitlines() if l.startswith("| N | reference ms/step (warm)"))
    ratio = float(rows[-1].split("|")[header.split("|").index(" ref/matched ")])
    assert ratio > 0


@pytest.mark.parametrize("args,msg", [
    (["bench", "sim", "--sizes", "ten"], "--sizes"),
    (["bench", "sim", "--sizes", "1"], "--sizes"),
])
def test_bench_bad_input_one_line_exit_2(args, msg):
    r = run(*args)
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and msg in lines[0], r.stderr


def test_render_in_path_mode_records_the_mode(small_preset, tmp_path):
    from foamlab.render.image import read_png_metadata

    out = tmp_path / "p.png"
    r = run("render", str(small_preset), "--out", str(out), "--width", "24", "--height", "18",
            "--mode", "path", "--quiet")
    assert r.returncode == 0, r.stderr
    assert read_png_metadata(out)["render"]["mode"] == "path"


def test_render_denoise_flag_overrides_the_preset(small_preset, tmp_path):
    """--denoise false writes path mode's raw image (and records it); a value outside auto / true /
    false is refused in one line."""
    from foamlab.render.image import read_png_metadata

    out = tmp_path / "raw.png"
    r = run("render", str(small_preset), "--out", str(out), "--width", "24", "--height", "18",
            "--mode", "path", "--denoise", "false", "--quiet")
    assert r.returncode == 0, r.stderr
    assert read_png_metadata(out)["render"]["denoise"] is False
    r = run("render", str(small_preset), "--out", str(out), "--denoise", "maybe")
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "--denoise" in lines[0] and "auto" in lines[0], r.stderr


def test_render_radiance_cache_flag_records_the_cache_and_refuses_paper_mode(small_preset, tmp_path):
    """--radiance-cache renders path mode with the cache's defaults (recorded in the PNG); with
    --mode paper or --reference it is refused in one line."""
    from foamlab.render.image import read_png_metadata

    out = tmp_path / "c.png"
    r = run("render", str(small_preset), "--out", str(out), "--width", "24", "--height", "18",
            "--radiance-cache", "--denoise", "false", "--quiet")
    assert r.returncode == 0, r.stderr
    meta = read_png_metadata(out)["render"]
    assert meta["mode"] == "path" and meta["radiance_cache"]["directions"] == 1024
    for extra in (["--mode", "paper"], ["--reference"]):
        r = run("render", str(small_preset), "--out", str(out), "--radiance-cache", *extra)
        assert r.returncode == 2
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert len(lines) == 1 and "--radiance-cache" in lines[0] and extra[0] in lines[0], r.stderr


def test_render_lens_flags_reach_the_camera_and_bad_ones_are_refused(small_preset, tmp_path):
    """--aperture and --focus set the camera's thin lens (recorded in the PNG's metadata); a
    negative radius or a zero focus is refused in one line naming the flag, before any work."""
    from foamlab.render.image import read_png_metadata

    out = tmp_path / "dof.png"
    r = run("render", str(small_preset), "--out", str(out), "--width", "24", "--height", "18",
            "--samples", "2", "--aperture", "0.3", "--focus", "9", "--quiet")
    assert r.returncode == 0, r.stderr
    cam = read_png_metadata(out)["render"]["camera"]
    assert cam["aperture_radius"] == 0.3 and cam["focus_distance"] == 9.0
    for flag, bad in (("--aperture", "-1"), ("--focus", "0"), ("--aperture", "wide")):
        r = run("render", str(small_preset), "--out", str(out), flag, bad)
        assert r.returncode == 2
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert len(lines) == 1 and flag in lines[0], r.stderr


@pytest.mark.parametrize("where", ["missing-folder/x.npz", "readonly/x.npz"])
def test_simulate_checks_its_out_folder_before_it_simulates(small_preset, tmp_path, where):
    """An --out in a folder that does not exist (or cannot be written) is refused in one line before
    any simulation runs, not after the run with a traceback (the work would be lost)."""
    ro = tmp_path / "readonly"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if where.startswith("readonly") and os.access(ro, os.W_OK):
            pytest.skip("running as a user who may write anywhere (root): the permission case is moot")
        r = run("simulate", str(small_preset), "--seconds", "1", "--out", str(tmp_path / where))
    finally:
        ro.chmod(0o700)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert "compiling" not in r.stderr and "simulating" not in r.stderr  # refused before the work


@pytest.mark.parametrize("args", [
    ["bench", "accuracy", "--out", "no-such-folder"],
    ["bench", "animate", "--out", "no-such-folder"],
    ["bench", "look", "--out", "no-such-folder"],
    ["bench", "path", "--out", "no-such-folder"],
    ["bench", "sim", "--markdown", "no-such-folder/x.md"],
    ["bench", "geometry", "--markdown", "no-such-folder/x.md"],
    ["render", "presets/slide.json", "--out", "no-such-folder/x.png"],
    ["animate", "presets/slide.json", "--seconds", "1", "--out", "no-such-folder/x.mp4"],
])
def test_every_command_checks_where_it_will_write_before_it_works(args):
    """One line naming the flag, exit status 2, and no work done first (issue 16)."""
    r = run(*args)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert ("--out" in last or "--markdown" in last) and "no-such-folder" in last and "Traceback" not in r.stderr


def test_generated_pages_show_repository_paths_not_this_machines():
    import os

    from foamlab.bench import REPO, shown_command

    words = ["bench", "look", "--out", os.path.join(REPO, "docs"), "--ref-cache",
             os.path.join(REPO, "out", "look-cache"), "--x", "/elsewhere/file", REPO + "-other/y"]
    assert shown_command(words) == ("bench look --out docs --ref-cache " + os.path.join("out", "look-cache")
                                    + " --x /elsewhere/file " + REPO + "-other/y")


def test_render_time_limit_records_its_passes_and_refuses_bad_limits(small_preset, tmp_path):
    from foamlab.render.image import read_png_metadata

    out = tmp_path / "t.png"
    r = run("render", str(small_preset), "--out", str(out), "--width", "16", "--height", "12",
            "--samples", "2", "--time-limit", "0.5", "--quiet")
    assert r.returncode == 0, r.stderr
    meta = read_png_metadata(out)
    assert meta["passes"] >= 1 and meta["samples_done"] == 2 * meta["passes"] and meta["time_limit"] == 0.5
    for bad in ("0", "-3", "nan"):
        r = run("render", str(small_preset), "--out", str(out), "--time-limit", bad)
        assert r.returncode == 2
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        assert len(lines) == 1 and "--time-limit" in lines[0], r.stderr
    r = run("render", str(small_preset), "--out", str(out), "--time-limit", "2", "--reference")
    assert r.returncode == 2 and "--time-limit" in r.stderr
