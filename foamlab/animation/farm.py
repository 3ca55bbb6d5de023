"""Where a clip's frames are rendered: in this process, or on Dask workers (the ``farm`` extra).

A frame travels as a :class:`FrameJob`: the scene as JSON, the frame's bubbles (positions, radii,
ids: 56 bytes a bubble), its time and the render settings, never the whole run. A worker renders it
with ``foamlab.render`` and sends back the finished PNG (metadata inside), which the client writes
to disk by an atomic rename, so a studio's render machines need foamlab installed and nothing
shared with the client: ``dask worker tcp://HOST:PORT`` on each is enough.

Both farms have one small interface: ``submit(job)``, ``collect(block)`` (the jobs finished since
the last call, each with its result or its error), ``pending`` and ``close()``.

- :class:`InProcessFarm` renders at ``submit`` time, in this process (no extra needed).
- :class:`DaskFarm` sends each job to a ``distributed`` cluster: by default a ``LocalCluster`` of
  worker processes (one thread each, and numba's threads shared out among them: with ``W``
  workers on ``C`` cores each renders with ``max(1, C // W)`` threads), or an existing scheduler
  (``address``). A worker that dies mid-frame has its frame re-run by the scheduler (up to
  ``distributed.scheduler.allowed-failures`` deaths, 3 by default); an error the frame raises itself
  is not retried: it is the frame's, and fails the run.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np

INSTALL = "pip install -e '.[farm]'"


class FarmUnavailable(RuntimeError):
    """dask.distributed is not installed, or the scheduler cannot be reached."""


@dataclass
class FrameJob:
    """Everything a worker needs for frame ``k``."""

    k: int
    key: str
    scene_json: str
    positions: np.ndarray
    radii: np.ndarray
    ids: np.ndarray
    time: float
    render: dict  # the render section's overrides: size, samples, camera, exposure (stops), mode...
    meta: dict = field(default_factory=dict)  # more PNG metadata (frame, fps, start, seed)
    threads: int | None = None  # numba threads for this frame (None: the worker's own setting)

    def nbytes(self) -> int:
        return (len(self.scene_json.encode()) + self.positions.nbytes + self.radii.nbytes + self.ids.nbytes
                + len(repr(self.render)) + len(repr(self.meta)))


def use_threads(threads: int | None) -> None:
    """numba's threads for the calling thread (a worker's task), at most what numba started; None
    leaves the worker's own setting."""
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def render_job(job: FrameJob) -> dict:
    """Render ``job`` (on a worker or here): ``{"k", "png" (bytes), "seconds", "bubbles",
    "exposure"}``. Runs wherever foamlab is importable."""
    from ..render import prepare, render_frame
    from ..render.image import png_bytes
    from ..render.params import resolve
    from ..scene import Scene
    from ..state import FoamState

    use_threads(job.threads)
    scene = Scene.from_json(job.scene_json)
    state = FoamState(job.positions, job.radii, None, job.ids, job.time)
    params = resolve(scene, state, overrides=job.render)
    t0 = time.perf_counter()
    img = render_frame(prepare(scene, state, params))  # what foamlab.render.render does, resolved once
    dt = time.perf_counter() - t0
    meta = {"scene": scene.to_dict(), "render": params.to_dict(), "state_time": state.time,
            "bubbles": int(state.count), "seconds": dt, "exposure": params.exposure, **job.meta,
            "frame_key": job.key}
    return {"k": job.k, "png": png_bytes(img, meta, params.tonemap), "seconds": dt,
            "bubbles": int(state.count), "exposure": params.exposure}


class InProcessFarm:
    """Renders each job when it is submitted, in this process."""

    workers = 1
    kind = "this process"

    def __init__(self):
        self._done: list = []

    @property
    def pending(self) -> int:
        return 0

    def submit(self, job: FrameJob) -> None:
        try:
            self._done.append((job, render_job(job), None))
        except Exception as e:  # noqa: BLE001  (handed to the caller with its frame)
            self._done.append((job, None, e))

    def collect(self, block: bool = False) -> list:
        out, self._done = self._done, []
        return out

    def reset(self) -> None:
        self._done = []

    def close(self) -> None:
        pass


def dask_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("distributed") is not None


class DaskFarm:
    """Jobs on a ``distributed`` cluster: a new ``LocalCluster`` of ``workers`` processes, or the
    scheduler at ``address`` (``tcp://HOST:PORT``)."""

    def __init__(self, workers: int | None = None, address: str | None = None, timeout_s: float = 20.0):
        if not dask_available():
            raise FarmUnavailable(f"parallel rendering needs dask.distributed; {INSTALL}")
        import logging

        from distributed import Client, LocalCluster

        self._cluster = None
        self._futures: dict = {}
        self.threads = None
        self.local = address is None  # the workers share this machine's cores
        try:
            if address:
                self.kind = f"the Dask scheduler at {address}"
                self.client = Client(address, timeout=f"{timeout_s}s")
            else:
                n = workers or os.cpu_count() or 1
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self._cluster)
                self.threads = max(1, (os.cpu_count() or 1) // n)
                self.kind = f"a local Dask cluster of {n} worker process{'es' if n > 1 else ''}"
        except OSError as e:
            self.close()
            raise FarmUnavailable(f"cannot reach the Dask scheduler at {address}: {e}") from None
        from distributed import as_completed

        self._ready = as_completed()

    @property
    def workers(self) -> int:
        try:
            return max(1, len(self.client.scheduler_info(n_workers=-1)["workers"]))
        except Exception:  # noqa: BLE001
            return 1

    @property
    def pending(self) -> int:
        return len(self._futures)

    def submit(self, job: FrameJob) -> None:
        if self.threads and not job.threads:
            job.threads = self.threads
        fut = self.client.submit(render_job, job, key=f"foamlab-frame-{job.k}-{job.key[:12]}", pure=False,
                                 retries=0)
        self._futures[fut.key] = (job, fut)
        self._ready.add(fut)

    def collect(self, block: bool = False) -> list:
        if not self._futures:
            return []
        if not block and not self._ready.has_ready():
            return []
        out = []
        for fut in self._ready.next_batch(block=True):
            job, _ = self._futures.pop(fut.key)
            try:
                out.append((job, fut.result(), None))
            except Exception as e:  # noqa: BLE001  (the frame's own error, or KilledWorker)
                out.append((job, None, e))
        return out

    def reset(self) -> None:
        """Forget the jobs still pending (cancelled on the cluster): after a cancelled or failed
        clip, so the farm can serve the next one."""
        from distributed import as_completed

        for _, fut in list(self._futures.values()):
            fut.cancel()
        self._futures.clear()
        self._ready = as_completed()

    def run_all(self, fn, jobs) -> list:
        """``[fn(*job, threads=...) for job in jobs]`` on the workers, in order (for independent
        runs such as ``bench accuracy``'s settings); the first error is raised here."""
        futs = [self.client.submit(fn, *job, threads=self.threads, pure=False, retries=0) for job in jobs]
        try:
            return self.client.gather(futs)
        finally:
            for f in futs:
                f.release()

    def close(self) -> None:
        if self._futures:
            self.reset()
        for thing in (getattr(self, "client", None), self._cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # noqa: BLE001  (closing after a failure: nothing more to do)
                    pass
        self._cluster = None
