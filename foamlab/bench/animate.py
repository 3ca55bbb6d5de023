"""``python -m foamlab bench animate [--quick] [--out DIR]``: the animation pipeline against the
serial loop a user would write, and what going through Dask costs.

On ``slide-3000`` (4 s at 25 fps, 800x630, 1 spp, paper mode; ``--quick``: ``slide``, 0.4 s at
200x158), all in one run on this machine:

1. **The serial loop** (the baseline): ``Simulator(scene)``, then per frame ``advance(1/fps)``,
   ``render`` (numba's threads on every core) and ``save_png``: the straightforward loop, with the
   kernels warm and the camera and exposure fixed as ``animate`` fixes them.
2. **The pipeline**, ``foamlab animate``: in this process (``--serial``), and on a local Dask
   cluster of 1 and of 2 worker processes; each wall time the whole command's, from its start
   (with the cluster's) to its video written (the encode is also timed apart, once, on the same
   frames: the serial loop writes PNGs only). Frames per second, and the ratio to the serial loop.
3. **Dask's overhead per frame**: each simulated frame rendered by ``render_job`` in this process
   and then sent through a local cluster of one worker (with every core's threads) and awaited: the
   median difference of the pairs (pairs, so that the machine's drift cancels); and the bytes a frame sends (the pickled job) and gets back (the
   PNG).
4. **Scaling on paper**: from these figures, the frame rate with ``W`` workers on a network is at
   most ``min(W / t_render, 1 / t_sim, link / bytes, 1 / t_client)``.

Writes ``animate.md`` into ``--out`` (default ``docs/``; ``--quick`` a temporary folder), atomically.
"""

from __future__ import annotations

import datetime
import os
import pickle
import statistics
import sys
import tempfile
import time

from ..cliutil import Parser, UsageError, check_writable_folder
from . import REPO, shown_command

PROG = "foamlab bench animate"
FULL = dict(preset="slide-3000", seconds=4.0, fps=25.0, width=800, height=630, samples=1, overhead_frames=12)
QUICK = dict(preset="slide", seconds=0.4, fps=25.0, width=200, height=158, samples=1, overhead_frames=4)


def parse(argv):
    ap = Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="slide, 0.4 s at 200x158 (about a minute)")
    ap.add_argument("--out", help="folder for animate.md (default docs/; --quick: a temporary folder)")
    ap.add_argument("--seconds", type=float, help="length of the clip")
    a = ap.parse_args(argv)
    cfg = dict(QUICK if a.quick else FULL)
    if a.seconds is not None:
        if not 0 < a.seconds <= 60:
            raise UsageError(f"--seconds: must be above 0 and at most 60, got {a.seconds}", PROG)
        cfg["seconds"] = a.seconds
    if a.out is not None:
        check_writable_folder(a.out, "--out", PROG)
    out = a.out or (None if a.quick else os.path.join(REPO, "docs"))
    return a, cfg, out


def run(argv: list[str]) -> int:
    try:
        a, cfg, out = parse(argv)
    except UsageError as e:
        print(e.line(), file=sys.stderr)
        return 2
    from ..animation.farm import dask_available

    if not dask_available():
        print(f"{PROG}: needs dask.distributed; pip install -e '.[farm]'", file=sys.stderr)
        return 2
    return _run(a, cfg, out or tempfile.mkdtemp(prefix="foamlab-animate-"), argv)


def _say(text):
    print(text, flush=True)


def serial_loop(scene, render_over, cfg, folder) -> float:
    """The baseline: simulate a frame, render it, write it; returns the wall seconds."""
    from .. import Simulator
    from ..animation.frames import frame_count
    from ..render import render
    from ..render.image import save_png

    n = frame_count(cfg["seconds"], cfg["fps"])
    t0 = time.perf_counter()
    sim = Simulator(scene, seed=0)
    for k in range(n):
        if k:
            sim.advance(k / cfg["fps"] - sim.time)
        st = sim.state
        img = render(scene, st, params=render_over)
        save_png(os.path.join(folder, f"f{k:05d}.png"), img, {"frame": k})
    return time.perf_counter() - t0


def pipeline(preset_path, cfg, folder, how) -> tuple[float, float]:
    """``foamlab animate``, the whole command (its MP4 encode included); (wall s, the encode of the same
    frames timed again apart, s)."""
    from ..animation import command
    from ..animation.encode import encode_mp4

    args = [preset_path, "--seconds", str(cfg["seconds"]), "--fps", str(cfg["fps"]), "--width", str(cfg["width"]),
            "--height", str(cfg["height"]), "--samples", str(cfg["samples"]), "--frames", folder,
            "--out", os.path.join(folder, "clip.mp4"), "--quiet", *how]
    t0 = time.perf_counter()
    status = command.run(args)
    wall = time.perf_counter() - t0
    if status:
        raise RuntimeError(f"animate {' '.join(how)} failed with status {status}")
    paths = sorted(os.path.join(folder, f) for f in os.listdir(folder) if f.startswith("frame_"))
    t1 = time.perf_counter()
    encode_mp4(paths, os.path.join(folder, "again.mp4"), cfg["fps"])
    enc = time.perf_counter() - t1
    return wall, enc


def startup(scene, render_over) -> float:
    """A local cluster of two workers: from nothing to a first (8x6) frame of the clip back, wall
    seconds (the processes' start, foamlab's import and the kernels loaded from numba's cache)."""
    from ..animation.farm import DaskFarm, FrameJob

    t0 = time.perf_counter()
    farm = DaskFarm(workers=2)
    try:
        st = scene.initial_state()
        farm.submit(FrameJob(0, "up", scene.to_json(), st.positions, st.radii, st.ids, 0.0,
                             {**render_over, "width": 8, "height": 6}))
        while not farm.collect(block=True):
            pass
    finally:
        farm.close()
    return time.perf_counter() - t0


def simulation_only(scene, cfg) -> float:
    """The clip's simulation alone (what the client does besides sending frames); wall seconds."""
    from .. import Simulator
    from ..animation.frames import frame_count

    t0 = time.perf_counter()
    sim = Simulator(scene, seed=0)
    for k in range(1, frame_count(cfg["seconds"], cfg["fps"])):
        sim.advance(k / cfg["fps"] - sim.time)
        sim.state
    return time.perf_counter() - t0


def overhead(scene, render_over, cfg) -> dict:
    """Dask's cost a frame: the same jobs in this process and through a one-worker cluster."""
    import logging

    from distributed import Client, LocalCluster

    from .. import Simulator
    from ..animation.farm import FrameJob, render_job

    sim = Simulator(scene, seed=0)
    jobs = []
    for k in range(cfg["overhead_frames"]):
        if k:
            sim.advance(1.0 / cfg["fps"])
        st = sim.state
        jobs.append(FrameJob(k, f"k{k}", scene.to_json(), st.positions, st.radii, st.ids, st.time, render_over))
    render_job(jobs[0])  # warm
    here, there, results = [], [], []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.submit(render_job, jobs[0], pure=False).result()  # the worker's kernels loaded
        for j in jobs:  # paired, one frame at a time: the machine's drift cancels in each pair
            t0 = time.perf_counter()
            results.append(render_job(j))
            here.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            client.submit(render_job, j, pure=False).result()
            there.append(time.perf_counter() - t0)
    t_here, t_dask = sum(here), sum(there)
    per_frame = statistics.median(b - a for a, b in zip(here, there))
    return {"frames": len(jobs), "here_s": t_here, "dask_s": t_dask,
            "per_frame_ms": 1e3 * per_frame,
            "job_bytes": statistics.median(len(pickle.dumps(j, protocol=5)) for j in jobs),
            "png_bytes": statistics.median(len(r["png"]) for r in results),
            "render_s": t_here / len(jobs)}


def _run(a, cfg, out, argv) -> int:
    from ..animation.clip import fixed_render
    from ..animation.frames import frame_count
    from ..render import render
    from ..scene import Scene
    from ..state import atomic_write_bytes
    from .look import machine

    t_all = time.perf_counter()
    preset = os.path.join(REPO, "presets", f"{cfg['preset']}.json")
    scene = Scene.load(preset)
    n = frame_count(cfg["seconds"], cfg["fps"])

    over = fixed_render(scene, scene.initial_state(), width=cfg["width"], height=cfg["height"],
                        samples=cfg["samples"], mode="paper")
    render(scene, scene.initial_state(), params={**over, "width": 16, "height": 12})  # kernels warm
    from .. import Simulator

    Simulator(scene, seed=0).advance(1.0 / cfg["fps"])  # the simulation's kernels warm too
    t_up = startup(scene, over)
    _say(f"{PROG}: {cfg['preset']}, {n} frames at {cfg['fps']:g} fps, {cfg['width']}x{cfg['height']}, "
         f"{cfg['samples']} spp, paper mode")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        def folder(name):
            p = os.path.join(tmp, name)
            os.makedirs(p)
            return p

        t_serial = serial_loop(scene, over, cfg, folder("serial"))
        rows.append(("serial loop (simulate, render, save a frame at a time)", t_serial, None))
        _say(f"  serial loop: {t_serial:.1f} s")
        enc = None
        for label, how in (("animate, in this process (--serial)", ["--serial"]),
                           ("animate, local Dask cluster, 1 worker", ["--workers", "1"]),
                           ("animate, local Dask cluster, 2 workers", ["--workers", "2"])):
            wall, e = pipeline(preset, cfg, folder(how[-1]), how)
            enc = e if enc is None else min(enc, e)
            rows.append((label, wall, t_serial / wall))
            _say(f"  {label}: {wall:.1f} s ({t_serial / wall:.2f} x the serial loop)")
        # the serial loop once more, after: the machine's drift shows in the two baselines
        t_serial2 = serial_loop(scene, over, cfg, folder("serial2"))
        rows.append(("serial loop again (drift check)", t_serial2, None))
        _say(f"  serial loop again: {t_serial2:.1f} s")
    t_sim = simulation_only(scene, cfg) / n
    ov = overhead(scene, over, cfg)
    _say(f"  Dask overhead: {ov['per_frame_ms']:.0f} ms a frame; job {ov['job_bytes'] / 1024:.0f} KiB, "
         f"PNG {ov['png_bytes'] / 1024:.0f} KiB")
    base = statistics.median([t_serial, t_serial2])
    date = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    lines = ["# Animations: the pipeline against the serial loop\n",
             f"Generated by `python -m foamlab {shown_command(['bench', 'animate', *argv])}` on {date} in "
             f"{time.perf_counter() - t_all:.0f} s; {machine()}.\n",
             f"`{cfg['preset']}`, {cfg['seconds']:g} s at {cfg['fps']:g} fps ({n} frames), "
             f"{cfg['width']}x{cfg['height']}, {cfg['samples']} spp, paper mode, camera and exposure fixed "
             "(as `animate` fixes them). Each wall time runs from the start to the last frame written, "
             "with the simulation, the cluster's start and the workers' first kernel load; the ratio is "
             f"to the median of the two serial loops ({base:.1f} s). The `animate` rows also include "
             f"encoding the MP4, {enc:.2f} s (timed again apart on the same frames; the serial loop "
             f"writes PNGs only). Starting a local cluster of two workers and getting a first "
             f"frame back takes {t_up:.1f} s of each Dask row.\n",
             "| run | wall s | frames/s | x serial loop |", "| --- | --- | --- | --- |"]
    for label, wall, _ in rows:
        lines.append(f"| {label} | {wall:.3g} | {n / wall:.3g} | {base / wall:.2f} |")
    link = 1e9 / 8  # 1 Gbit/s in bytes
    per_frame = ov["job_bytes"] + ov["png_bytes"]
    lines += ["", "## Going through Dask\n",
              f"{ov['frames']} simulated frames rendered one after another in this process took "
              f"{ov['here_s']:.2f} s; the same jobs through a local cluster of one worker (all cores' "
              f"threads), each sent and awaited right after its render here, {ov['dask_s']:.2f} s: "
              f"**{ov['per_frame_ms']:.0f} ms a frame** of overhead, the median of the pairs (serialising, "
              f"the scheduler, sending the PNG back). A frame sends "
              f"{ov['job_bytes'] / 1024:.0f} KiB (the pickled job: the scene's JSON and 56 bytes a "
              f"bubble) and gets back {ov['png_bytes'] / 1024:.0f} KiB (the PNG).\n",
              "## How it would scale\n",
              f"A frame's render takes {ov['render_s']:.2f} s on this machine's cores; on a network the "
              f"frame rate with `W` such workers is at most `min(W / {ov['render_s']:.2f} s, 1 / t_sim, "
              f"link / {per_frame / 1024:.0f} KiB, 1 / t_client)`, with `t_sim` = {1e3 * t_sim:.0f} ms (the "
              f"clip's simulation alone, {n} frames, in this process). On a 1 Gbit/s link the bytes allow "
              f"{link / per_frame:.0f} frames a second and the simulation {1 / t_sim:.1f}: the client "
              "simulates serially in time, so past "
              f"about {ov['render_s'] / t_sim:.0f} workers the simulation, not the farm, sets the frame rate "
              "(a render farm scales the rendering; a faster simulation needs a faster client).\n"]
    text = "\n".join(lines) + "\n"
    path = os.path.join(out, "animate.md")
    atomic_write_bytes(path, text.encode())
    _say(text)
    _say(f"wrote {path}")
    return 0
