"""``python -m foamlab animate PRESET --seconds S --out FILE.mp4 [--fps F] [--width W --height H]
[--samples N] [--accuracy LEVEL] [--mode paper|path] [--denoise auto|true|false] [--seed K]
[--frames DIR] [--from STATE.npz]
[--gif] [--workers N | --scheduler tcp://HOST:PORT | --serial] [--quiet]``.

Simulates the clip once, in this process (the simulation is sequential in time), and sends each
frame to be rendered as soon as it is simulated: to a local Dask cluster of ``--workers`` processes
(default: one per core), to an existing cluster with ``--scheduler``, or, without the ``farm`` extra
or with ``--serial``, in this process. Each finished frame is written at once as a PNG with its
metadata (atomically); the same command again renders only the frames that are missing or changed
(foamlab/animation/frames.py). Then the frames are encoded as an MP4 (H.264, yuv420p) with
``round(S * fps)`` frames and, with ``--gif``, a GIF beside it (at most 480 pixels wide).

For a clip that does not flicker or jump, the camera is resolved once (the preset's, or auto-framed
on the first frame) and an ``auto`` exposure is metered once, on a quarter-size render of the first
frame; both are then the same for every frame.

Bad arguments print one line and exit with status 2, before any work; a frame that fails stops the
run with that frame's error (status 1), the frames already finished kept.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import time

import numpy as np

from ..cliutil import (Parser, UsageError, add_denoise_flag, add_lens_flags, check_writable_folder,
                       denoise_setting, lens_settings, with_lens)
from .frames import check_fps

PROG = "foamlab animate"
SCHEDULER_TIMEOUT_S = 10.0  # how long --scheduler waits for the cluster to answer


def _parser() -> Parser:
    p = Parser(prog=PROG, description="Simulate a preset's clip, render every frame in parallel, encode a video.")
    p.add_argument("preset", help="preset JSON file")
    p.add_argument("--seconds", type=float, required=True, metavar="S", help="length of the clip")
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="the video to write")
    p.add_argument("--fps", type=float, help="frames a second (default: the preset's frame_rate)")
    p.add_argument("--width", type=int, metavar="W")
    p.add_argument("--height", type=int, metavar="H")
    p.add_argument("--samples", type=int, metavar="N", help="samples per pixel")
    p.add_argument("--accuracy", choices=["draft", "balanced", "accurate"])
    p.add_argument("--mode", choices=["paper", "path"], help="render mode (default: the preset's)")
    add_denoise_flag(p, "path mode's frames")
    add_lens_flags(p)
    p.add_argument("--seed", type=int, default=0, help="the simulation's seed (default 0)")
    p.add_argument("--frames", metavar="DIR", help="folder for the PNG frames (default: beside the "
                                                   "video, FILE_frames/)")
    p.add_argument("--from", dest="start", metavar="STATE.npz",
                   help="start from the last frame of a frames file ('foamlab simulate --out')")
    p.add_argument("--gif", action="store_true", help="also write FILE.gif (at most 480 pixels wide)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local Dask worker processes (default: "
                                                                "one per core)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="render on this Dask cluster")
    where.add_argument("--serial", action="store_true", help="render in this process, one frame at a time")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _start_state(path):
    """The last frame of a frames file, and a digest that names it."""
    from ..state import load_frames

    try:
        frames, _ = load_frames(path)
    except FileNotFoundError:
        raise UsageError(f"--from: no such file: {path}") from None
    except Exception as e:  # noqa: BLE001  (a damaged or foreign file)
        raise UsageError(f"--from: cannot read {path} as a frames file ({e})") from None
    if not frames:
        raise UsageError(f"--from: {path} holds no frames")
    st = frames[-1]
    h = hashlib.sha256()
    for a in (st.positions, st.radii, st.velocities, st.ids):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(st.time).encode())
    return st, "from:" + h.hexdigest()[:24]


def check_args(a):
    """Every argument, before any work: UsageError naming the flag."""
    if not (math.isfinite(a.seconds) and 0 < a.seconds <= 3600):
        raise UsageError(f"--seconds: must be a number above 0 and at most 3600, got {a.seconds}")
    if a.fps is not None:
        try:
            check_fps(a.fps)
        except ValueError:
            raise UsageError(f"--fps: must be a number above 0 and at most 240, got {a.fps}") from None
    for name in ("width", "height", "samples", "workers"):
        v = getattr(a, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name}: must be a positive integer, got {v}")
    if a.seed < 0:
        raise UsageError(f"--seed: must be an integer >= 0, got {a.seed}")
    lens_settings(a.aperture, a.focus)
    if not a.out.lower().endswith(".mp4"):
        raise UsageError(f"--out: must name a .mp4 file, got {a.out}")
    check_writable_folder(os.path.dirname(os.path.abspath(a.out)), "--out")
    frames = a.frames or os.path.splitext(os.path.abspath(a.out))[0] + "_frames"
    if os.path.exists(frames) and not os.path.isdir(frames):
        raise UsageError(f"--frames: {frames} exists and is not a folder")
    check_writable_folder(frames if os.path.isdir(frames) else os.path.dirname(os.path.abspath(frames)), "--frames")
    if a.scheduler is not None and not a.scheduler.strip():
        raise UsageError("--scheduler: give the scheduler's address, e.g. tcp://10.0.0.5:8786")
    return frames


def run(argv: list[str]) -> int:
    from ..errors import PresetError, SimulationError

    try:
        a = _parser().parse_args(argv)
        folder = check_args(a)
        return _animate(a, folder)
    except UsageError as e:
        print(e.line() if e.prog else f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except PresetError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"{PROG}: error: simulation failed: {e}", file=sys.stderr)
        return 1


def _say(a, text):
    if not a.quiet:
        print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def _make_farm(a):
    from .farm import DaskFarm, FarmUnavailable, InProcessFarm, dask_available

    if a.serial:
        return InProcessFarm()
    if not dask_available():
        if a.scheduler or a.workers:
            raise UsageError(f"--{'scheduler' if a.scheduler else 'workers'} needs dask.distributed; "
                             "pip install -e '.[farm]'")
        _say(a, "rendering in this process; for parallel rendering on this machine or a Dask cluster: "
                "pip install -e '.[farm]'")
        return InProcessFarm()
    try:
        return DaskFarm(workers=a.workers, address=a.scheduler, timeout_s=SCHEDULER_TIMEOUT_S)
    except FarmUnavailable as e:
        raise UsageError(f"--scheduler: {e}" if a.scheduler else str(e)) from None


def _animate(a, folder) -> int:
    from ..scene import Scene

    scene = with_lens(Scene.load(a.preset), lens_settings(a.aperture, a.focus))
    if a.accuracy:
        scene = scene.replace(accuracy=a.accuracy)
    if a.start:
        start, start_name = _start_state(a.start)
    else:
        start, start_name = scene.initial_state(), "preset"
    # a cluster named by address is reached first: a wrong address is a bad argument, found before any work
    farm = _make_farm(a) if a.scheduler else None
    try:
        return _plan_and_run(a, folder, scene, start, start_name, farm)
    finally:
        if farm is not None:
            farm.close()


def _plan_and_run(a, folder, scene, start, start_name, farm) -> int:
    from tqdm import tqdm

    from .clip import FrameFailed, encode_clip, fixed_render, plan_clip, render_frames
    from .encode import EncoderUnavailable

    fps = check_fps(a.fps if a.fps is not None else scene.frame_rate)
    render = fixed_render(scene, start, width=a.width, height=a.height, samples=a.samples, mode=a.mode,
                          denoise=denoise_setting(a.denoise))
    plan, keys, todo = plan_clip(scene, start, start_name, a.seed, a.seconds, fps, render, folder)
    n = plan.count
    _say(a, f"{n} frames at {fps:g} fps ({render['width']}x{render['height']}, {render['samples']} spp, "
            f"{render['mode']} mode, exposure {render['exposure']:+.2f}); {n - len(todo)} already in {folder}, "
            f"{len(todo)} to render")
    t_start = time.perf_counter()
    if todo:
        own = farm is None
        farm = farm or _make_farm(a)
        _say(a, f"rendering on {farm.kind}")
        bars = [tqdm(total=max(todo) + 1, desc="simulated", unit="frame", file=sys.stderr, disable=a.quiet,
                     position=0, dynamic_ncols=True),
                tqdm(total=len(todo), desc="rendered ", unit="frame", file=sys.stderr, disable=a.quiet,
                     position=1, dynamic_ncols=True)]
        failed = None
        try:
            render_frames(scene, start, start_name, a.seed, plan, keys, todo, render, farm,
                          on_simulated=lambda k: bars[0].update(1), on_rendered=lambda k: bars[1].update(1))
        except FrameFailed as e:
            failed = e
        finally:
            for b in bars:
                b.close()
            if own:
                farm.close()
        if failed is not None:
            print(f"{PROG}: error: {failed}", file=sys.stderr)
            return 1
    try:
        m, gif = encode_clip(plan, a.out, a.gif)
    except EncoderUnavailable as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"{PROG}: error: cannot write the video {a.out}: {e.strerror or e}", file=sys.stderr)
        return 1
    _say(a, f"wrote {a.out} ({m} frames, {m / fps:.2f} s)" + (f" and {gif}" if gif else "")
            + f"; {time.perf_counter() - t_start:.1f} s")
    return 0
