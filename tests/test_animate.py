"""foamlab animate: frames simulated once and rendered on a real local Dask cluster, the video's frame
count, resuming (nothing twice, only what is missing), a worker killed mid-run, a frame's own error,
the serial path without the extra, and bad arguments (one line, exit status 2)."""

import importlib.util
import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from foamlab import cli
from foamlab.animation import command, farm
from foamlab.animation.encode import count_video_frames, read_frame
from foamlab.render.image import read_png_metadata

needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="dask.distributed not installed (pip install -e '.[farm]')")

TINY = {"name": "tiny", "frame_rate": 25.0,
        "foam": {"k_r": 1.0, "k_a": 0.2, "k_v": 1.0, "k_air": 0.1, "gravity": [0, 0, -1.0],
                 "initial": {"count": 24, "box": [[-1.5, -1.5, 0.3], [1.5, 1.5, 2.5]], "radius_mean": 0.45,
                             "radius_std": 0.05, "seed": 3}},
        "objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "color": [0.5, 0.5, 0.5]}],
        "accuracy": "draft",
        "render": {"width": 40, "height": 30, "samples": 1,
                   "camera": {"position": [6, -6, 4], "look_at": [0, 0, 1], "fov": 40},
                   "environment": {"kind": "sky"}}}


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.json"
    p.write_text(json.dumps(TINY))
    return str(p)


def frames_of(folder):
    return sorted(f for f in os.listdir(folder) if f.endswith(".png"))


def animate(*argv):
    return cli.main(["animate", *map(str, argv)])


# --------------------------------------------------------------------------- the whole run

@needs_dask
def test_local_cluster_renders_every_frame_and_a_rerun_only_what_is_missing(tiny, tmp_path, capsys):
    import numba

    out = tmp_path / "clip.mp4"
    threads = numba.get_num_threads()
    assert animate(tiny, "--seconds", 0.24, "--out", out, "--workers", 2, "--gif") == 0
    assert numba.get_num_threads() == threads  # the simulation's one thread given back
    err = capsys.readouterr().err
    assert "a local Dask cluster of 2 worker processes" in err
    folder = tmp_path / "clip_frames"
    names = frames_of(folder)
    assert names == [f"frame_{k:05d}.png" for k in range(6)]  # round(0.24 * 25)
    assert count_video_frames(str(out)) == 6
    assert (tmp_path / "clip.gif").is_file()
    metas = [read_png_metadata(folder / n) for n in names]
    times = [m["state_time"] for m in metas]
    np.testing.assert_allclose(times, np.arange(6) / 25.0, atol=1e-9)
    assert [m["frame"] for m in metas] == list(range(6))
    assert len({m["exposure"] for m in metas}) == 1  # metered once: no flicker
    pics = [read_frame(folder / n) for n in names]
    assert not np.array_equal(pics[0], pics[-1])  # the foam moved under gravity

    # the same command again: nothing to render, the files untouched
    stamps = [os.stat(folder / n).st_mtime_ns for n in names]
    assert animate(tiny, "--seconds", 0.24, "--out", out, "--workers", 2) == 0
    assert "6 already in" in capsys.readouterr().err
    assert [os.stat(folder / n).st_mtime_ns for n in names] == stamps

    # one frame deleted: only that one rendered, and the same picture as before (same seed)
    os.remove(folder / names[3])
    assert animate(tiny, "--seconds", 0.24, "--out", out, "--serial") == 0
    err = capsys.readouterr().err
    assert "5 already in" in err and "1 to render" in err
    assert [os.stat(folder / n).st_mtime_ns for i, n in enumerate(names) if i != 3] == stamps[:3] + stamps[4:]
    np.testing.assert_array_equal(read_frame(folder / names[3]), pics[3])  # workers and this process agree

    # another setting (the size) renders all frames again
    assert animate(tiny, "--seconds", 0.24, "--out", out, "--serial", "--width", 32, "--height", 24) == 0
    assert read_frame(folder / names[0]).shape == (24, 32, 3)


@needs_dask
def test_a_worker_killed_mid_run_still_gives_every_frame(tiny, tmp_path):
    import logging

    from distributed import LocalCluster

    # no Client of the test's own: animate's Client is the only one in this process (two clients on
    # different event loops in one process trip over each other in distributed)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        folder = tmp_path / "clip_frames"
        killed = []

        def killer():
            deadline = time.time() + 120
            while time.time() < deadline and not (folder.is_dir() and frames_of(folder)):
                time.sleep(0.05)
            pid = sorted(n.process.pid for n in cluster.workers.values())[0]  # the Nanny's worker process
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        t = threading.Thread(target=killer, daemon=True)
        t.start()
        status = animate(tiny, "--seconds", 0.6, "--out", tmp_path / "clip.mp4", "--scheduler",
                         cluster.scheduler_address, "--samples", 4, "--quiet")
        t.join(timeout=5)
    assert killed, "no worker was killed: the test proved nothing"
    assert status == 0
    assert frames_of(folder) == [f"frame_{k:05d}.png" for k in range(15)]
    assert count_video_frames(str(tmp_path / "clip.mp4")) == 15


def test_serial_without_the_extra_says_how_to_get_parallel_rendering(tiny, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(farm, "dask_available", lambda: False)
    assert animate(tiny, "--seconds", 0.08, "--out", tmp_path / "a.mp4") == 0
    err = capsys.readouterr().err
    assert "rendering in this process" in err and "pip install -e '.[farm]'" in err
    assert count_video_frames(str(tmp_path / "a.mp4")) == 2
    assert animate(tiny, "--seconds", 0.08, "--out", tmp_path / "b.mp4", "--workers", 2) == 2
    assert "needs dask.distributed" in capsys.readouterr().err


def test_a_frame_that_fails_stops_the_run_and_keeps_the_finished_frames(tiny, tmp_path, monkeypatch, capsys):
    real = farm.render_job

    def flaky(job):
        if job.k == 2:
            raise ValueError("no light today")
        return real(job)

    monkeypatch.setattr(farm, "render_job", flaky)
    assert animate(tiny, "--seconds", 0.2, "--out", tmp_path / "a.mp4", "--serial", "--quiet") == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "frame 2 failed" in err and "no light today" in err
    assert frames_of(tmp_path / "a_frames") == ["frame_00000.png", "frame_00001.png"]
    assert not (tmp_path / "a.mp4").exists()


def test_from_a_saved_simulation_starts_at_its_last_frame(tiny, tmp_path):
    assert cli.main(["simulate", tiny, "--seconds", "0.12", "--out", str(tmp_path / "s.npz"), "--quiet"]) == 0
    assert animate(tiny, "--seconds", 0.08, "--out", tmp_path / "a.mp4", "--serial", "--quiet",
                   "--from", tmp_path / "s.npz") == 0
    metas = [read_png_metadata(tmp_path / "a_frames" / n) for n in frames_of(tmp_path / "a_frames")]
    np.testing.assert_allclose([m["state_time"] for m in metas], [0.12, 0.16], atol=1e-9)
    assert metas[0]["start"].startswith("from:")


def test_denoise_flag_reaches_every_frame(tiny, tmp_path):
    """--denoise false renders path mode's frames raw, and the frames record it (so a rerun with
    another setting renders them again rather than keeping the old ones)."""
    out = tmp_path / "raw.mp4"
    assert animate(tiny, "--seconds", 0.08, "--out", out, "--serial", "--quiet", "--mode", "path",
                   "--denoise", "false") == 0
    folder = tmp_path / "raw_frames"
    metas = [read_png_metadata(folder / n) for n in frames_of(folder)]
    assert len(metas) == 2 and all(m["render"]["denoise"] is False for m in metas)
    assert all(m["render"]["mode"] == "path" for m in metas)


def test_lens_flags_reach_every_frame(tiny, tmp_path):
    """--aperture and --focus put the thin lens into every frame's camera (and so into the frames'
    keys: a rerun without them renders the frames again)."""
    out = tmp_path / "dof.mp4"
    assert animate(tiny, "--seconds", 0.08, "--out", out, "--serial", "--quiet", "--aperture", "0.2",
                   "--focus", "6") == 0
    folder = tmp_path / "dof_frames"
    cams = [read_png_metadata(folder / n)["render"]["camera"] for n in frames_of(folder)]
    assert len(cams) == 2 and all(c["aperture_radius"] == 0.2 and c["focus_distance"] == 6.0 for c in cams)


# --------------------------------------------------------------------------- bad arguments

@pytest.mark.parametrize("args, word", [
    (["--seconds", "0"], "--seconds"),
    (["--seconds", "nan"], "--seconds"),
    (["--fps", "0"], "--fps"),
    (["--width", "0"], "--width"),
    (["--workers", "0"], "--workers"),
    (["--seed", "-1"], "--seed"),
    (["--out", "clip.avi"], "--out"),
    (["--out", "no/such/folder/clip.mp4"], "--out"),
    (["--from", "missing.npz"], "--from"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["--accuracy", "perfect"], "--accuracy"),
    (["--denoise", "maybe"], "--denoise"),
    (["--aperture", "-0.5"], "--aperture"),
    (["--focus", "0"], "--focus"),
])
def test_bad_arguments_one_line_and_exit_2(tiny, tmp_path, monkeypatch, capsys, args, word):
    monkeypatch.chdir(tmp_path)
    argv = {"--seconds": "0.1", "--out": "clip.mp4"}
    rest = []
    it = iter(args)
    for a in it:
        if a in argv:
            argv[a] = next(it)
        else:
            rest.append(a)
    flat = [x for kv in argv.items() for x in kv]
    assert animate(tiny, *flat, *rest) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err, err
    assert not any(f.endswith(".png") for _, _, fs in os.walk(tmp_path) for f in fs)  # no work done


def test_a_bad_preset_one_line_and_exit_2(tmp_path, capsys):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({**TINY, "frame_rate": -1}))
    assert animate(p, "--seconds", 0.1, "--out", tmp_path / "a.mp4") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "frame_rate" in err


@needs_dask
def test_an_unreachable_scheduler_one_line_and_exit_2(tiny, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(command, "SCHEDULER_TIMEOUT_S", 2.0)
    assert animate(tiny, "--seconds", 0.08, "--out", tmp_path / "a.mp4", "--scheduler", "tcp://127.0.0.1:9") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scheduler" in err and "127.0.0.1:9" in err


# --------------------------------------------------------------------------- the benchmark

@needs_dask
def test_bench_animate_writes_its_table(tmp_path, monkeypatch, capsys):
    from foamlab.bench import animate as bench

    monkeypatch.setitem(bench.QUICK, "preset", "wet")
    monkeypatch.setitem(bench.QUICK, "seconds", 0.12)
    monkeypatch.setitem(bench.QUICK, "width", 32)
    monkeypatch.setitem(bench.QUICK, "height", 24)
    monkeypatch.setitem(bench.QUICK, "overhead_frames", 2)
    assert cli.main(["bench", "animate", "--quick", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "animate.md").read_text()
    rows = [line.split("|") for line in md.splitlines() if line.startswith("| animate") or line.startswith("| serial")]
    assert len(rows) == 5
    for r in rows:
        wall, fps = float(r[2]), float(r[3])
        assert wall > 0 and fps == pytest.approx(3 / wall, rel=0.02)  # 3 frames
    assert "KiB (the pickled job" in md and "ms a\nframe" not in md


def test_bench_animate_bad_option_one_line(capsys):
    assert cli.main(["bench", "animate", "--seconds", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--seconds" in err
