"""The render worker: one thread that runs the foam shader on a copy of a frame, one job at a time.

The simulation and the panel never wait for it. Progress, previews (a progressive renderer's
pictures so far, :func:`foamlab.render.render_frame`) and the result go to callbacks (called in
this thread); ``cancel()`` asks the running render to stop at its next check.

A render is a *foreground* job for :class:`~foamlab.viewer.sim_thread.CpuShare`: while it runs the
simulation thread steps with one numba thread and the render keeps numba's full thread count, so the
two never run parallel regions against each other (see :mod:`.sim_thread`).
"""

from __future__ import annotations

import inspect
import queue
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable


class RenderCancelled(Exception):
    """The user pressed Cancel."""


class CancelFlag(threading.Event):
    """An Event that is also a callable (``cancel()`` -> bool), for either renderer convention."""

    def __call__(self) -> bool:
        return self.is_set()


@dataclass
class RenderJob:
    scene: object  # the scene with the parameters of the moment (for the PNG's metadata too)
    state: object  # a FoamState copy
    camera: object  # whatever foamlab.render.render accepts as ``camera``
    width: int
    height: int
    samples: int
    client_id: int | None = None
    submitted: float = field(default_factory=time.perf_counter)


@dataclass
class RenderResult:
    job: RenderJob
    image: object  # (H, W, 3) linear float RGB
    seconds: float  # from submit to picture


class RenderWorker:
    """``render_fn(scene, state, *, width, height, samples, camera, progress, cancel) -> image``."""

    def __init__(self, render_fn: Callable, *, on_progress: Callable[[float], None],
                 on_done: Callable[[RenderResult], None],
                 on_error: Callable[[RenderJob, BaseException, str], None],
                 on_cancelled: Callable[[RenderJob], None], cpu=None,
                 on_preview: Callable[[RenderJob, object, int], None] | None = None):
        self._render = render_fn
        self._on_preview = on_preview
        try:  # a progressive renderer takes ``preview`` (foamlab.render.render does)
            params = inspect.signature(render_fn).parameters
            self._progressive = on_preview is not None and (
                "preview" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()))
        except (TypeError, ValueError):
            self._progressive = False
        self._cpu = cpu
        self._on_progress, self._on_done = on_progress, on_done
        self._on_error, self._on_cancelled = on_error, on_cancelled
        self._jobs: queue.Queue = queue.Queue()
        self._cancel = CancelFlag()
        self._busy = threading.Lock()  # held from submit until the job ends
        self._thread = threading.Thread(target=self._run, name="foamlab-render", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        return self._busy.locked()

    def submit(self, job: RenderJob) -> bool:
        """Queue a render; False (and nothing queued) while another one runs."""
        if not self._busy.acquire(blocking=False):
            return False
        self._cancel.clear()
        self._jobs.put(job)
        return True

    def cancel(self) -> None:
        self._cancel.set()

    def stop(self, timeout: float = 10.0) -> None:
        self._cancel.set()
        self._jobs.put(None)
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                if self._cpu is None:
                    self._one(job)
                else:
                    with self._cpu.foreground():
                        self._one(job)
            finally:
                self._busy.release()

    def _one(self, job: RenderJob) -> None:
        def progress(fraction, *_):
            self._on_progress(float(fraction))
            if self._cancel.is_set():  # for renderers that only report progress
                raise RenderCancelled()

        kw = {}
        if self._progressive:
            kw["preview"] = lambda image, done: self._on_preview(job, image, int(done))
        try:
            image = self._render(job.scene, job.state, width=job.width, height=job.height,
                                 samples=job.samples, camera=job.camera, progress=progress,
                                 cancel=self._cancel, **kw)
            if self._cancel.is_set() or image is None:
                raise RenderCancelled()
        except RenderCancelled:
            self._on_cancelled(job)
        except Exception as e:  # noqa: BLE001 -- shown to the user, the worker lives on
            if self._cancel.is_set():
                self._on_cancelled(job)
            else:
                self._on_error(job, e, "".join(traceback.format_exception(type(e), e, e.__traceback__)))
        else:
            self._on_done(RenderResult(job, image, time.perf_counter() - job.submitted))
