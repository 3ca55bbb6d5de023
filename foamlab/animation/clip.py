"""One clip, start to video: the loop ``foamlab animate`` and the lab's Record share.

:func:`fixed_render` resolves the settings every frame shares (size, samples, mode, the camera of
the first frame, an ``auto`` exposure metered once on it); :func:`render_frames` simulates the clip
in its own ``Simulator`` (sequential in time) and hands each frame still to be rendered to a farm
(foamlab/animation/farm.py) the moment it exists, writing each finished PNG atomically;
:func:`make_clip` adds the frame plan, the resume check and the encoding.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from .frames import FramePlan, frame_count, frame_key

MAX_IN_FLIGHT_PER_WORKER = 3  # simulated frames waiting for a worker (bounds the memory they hold)


class ClipCancelled(Exception):
    """The clip was cancelled (its finished frames are kept)."""


class FrameFailed(Exception):
    """A frame raised an error of its own; ``k`` is the frame, ``error`` the exception."""

    def __init__(self, k: int, error: BaseException, folder: str):
        super().__init__(f"frame {k} failed: {type(error).__name__}: {error}; the finished frames are "
                         f"kept in {folder}")
        self.k, self.error = k, error


@dataclass
class Clip:
    """What :func:`make_clip` made."""

    video: str
    gif: str | None
    frames: int
    rendered: int  # frames rendered by this call (the others were already finished)
    fps: float
    seconds: float  # wall time
    folder: str


def fixed_render(scene, state, width=None, height=None, samples=None, mode=None, exposure=None,
                 camera=None, denoise=None) -> dict:
    """The render overrides all frames share: size, samples, mode, denoising (given, else the
    preset's), the camera (given, or the
    preset's, or auto-framed on ``state``) and the exposure (given, the preset's stops, or ``auto``
    metered once on a quarter-size render of ``state``) so that a clip neither jumps nor flickers."""
    from ..render import render
    from ..render.image import resolve_exposure
    from ..render.params import resolve

    over = {k: v for k, v in (("width", width), ("height", height), ("samples", samples), ("mode", mode),
                               ("camera", camera), ("exposure", exposure), ("denoise", denoise))
            if v is not None}
    p = resolve(scene, state, overrides=over)
    over["camera"] = {k: [float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(v)
                      for k, v in p.camera.items()}
    over.update(width=p.width, height=p.height, samples=p.samples, mode=p.mode)
    if p.exposure == "auto":
        w, h = max(8, p.width // 2), max(6, p.height // 2)
        probe = render(scene, state, params={**over, "width": w, "height": h, "samples": 1, "exposure": 0.0})
        over["exposure"] = round(float(resolve_exposure(probe, "auto")), 4)
    else:
        over["exposure"] = float(p.exposure)
    return over


def plan_clip(scene, start, start_name, seed, seconds, fps, render, folder):
    """The frame plan and each frame's key; the frames still to render."""
    n = frame_count(seconds, fps)
    os.makedirs(folder, exist_ok=True)
    plan = FramePlan(folder, float(start.time), fps, n)
    scene_dict = scene.to_dict()
    keys = [frame_key(scene_dict, render, start_name, seed, k, plan.time(k)) for k in range(n)]
    return plan, keys, set(plan.missing(keys))


def render_frames(scene, start, start_name, seed, plan, keys, todo, render, farm, *, on_simulated=None,
                  on_rendered=None, cancel: threading.Event | None = None) -> None:
    """Simulate up to the last frame in ``todo`` and render those frames on ``farm``, each PNG
    written as it arrives. Raises :class:`FrameFailed` (the lowest failed frame) or
    :class:`ClipCancelled`; the farm is left open (the caller closes it)."""
    import numba

    from ..sim.simulator import Simulator
    from ..state import atomic_write_bytes
    from .farm import FrameJob

    if not todo:
        return
    scene_json = scene.to_json()
    last = max(todo)
    failed = []

    def take(results):
        for job, res, err in results:
            if err is not None:
                failed.append((job.k, err))
                continue
            atomic_write_bytes(plan.path(job.k), res["png"])
            if on_rendered:
                on_rendered(job.k)

    def check():
        if cancel is not None and cancel.is_set():
            raise ClipCancelled("recording cancelled")

    threads = numba.get_num_threads()
    if getattr(farm, "local", False):
        # the workers render on this machine's cores: the simulation (a few per cent of the work) takes
        # one thread, so that its threads do not spin on the cores the renders need (numba's count is
        # per thread, and the caller's is given back at the end)
        numba.set_num_threads(1)
    try:
        sim = Simulator(scene, seed=seed, state=start)
        limit = MAX_IN_FLIGHT_PER_WORKER * farm.workers
        for k in range(last + 1):
            check()
            if k > 0:
                sim.advance(plan.time(k) - sim.time)
            if on_simulated:
                on_simulated(k)
            if k in todo:
                st = sim.state
                farm.submit(FrameJob(k, keys[k], scene_json, st.positions, st.radii, st.ids, plan.time(k), render,
                                     meta={"frame": k, "fps": plan.fps, "start": start_name, "seed": seed,
                                           "frames": plan.count}))
            take(farm.collect(block=False))
            while farm.pending >= limit and not failed:
                check()
                take(farm.collect(block=True))
            if failed:
                break
        while farm.pending and not failed:
            check()
            take(farm.collect(block=True))
    finally:
        numba.set_num_threads(threads)
    if failed:
        k, err = min(failed, key=lambda x: x[0])
        raise FrameFailed(k, err, plan.folder)


def encode_clip(plan, out, gif=False) -> tuple[int, str | None]:
    """The plan's frames as the MP4 ``out`` and with ``gif`` a GIF beside it (same name, ``.gif``):
    (frames encoded, the GIF's path or None)."""
    from .encode import encode_gif, encode_mp4

    m = encode_mp4(plan.paths(), out, plan.fps)
    gif_path = None
    if gif:
        gif_path = os.path.splitext(out)[0] + ".gif"
        encode_gif(plan.paths(), gif_path, plan.fps)
    return m, gif_path


def make_clip(scene, start, *, seconds, fps, render, folder, out, farm, seed=0, start_name="preset",
              gif=False, on_simulated=None, on_rendered=None, cancel=None) -> Clip:
    """The whole clip: plan, render what is missing on ``farm``, encode ``out`` (MP4) and with
    ``gif`` a GIF beside it."""
    t0 = time.perf_counter()
    plan, keys, todo = plan_clip(scene, start, start_name, seed, seconds, fps, render, folder)
    render_frames(scene, start, start_name, seed, plan, keys, todo, render, farm, on_simulated=on_simulated,
                  on_rendered=on_rendered, cancel=cancel)
    m, gif_path = encode_clip(plan, out, gif)
    return Clip(out, gif_path, m, len(todo), fps, time.perf_counter() - t0, folder)
