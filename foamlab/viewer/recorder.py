"""The lab's Record: a clip from the running foam, made beside the live view.

``Recorder.start(scene, state, ...)`` copies the running simulation's scene (its current
parameters) and state, and in a thread of its own simulates the clip in a new ``Simulator`` (the
live one keeps running) and renders it with foamlab/animation/clip.py on the same kind of farm
``foamlab animate`` uses: a local Dask cluster (the ``farm`` extra; started on the first Record,
kept for the next ones, closed with the lab), or, without the extra, in that thread. The frames and
the MP4 go to ``snapshots/<name>-<time>_frames/`` and ``snapshots/<name>-<time>.mp4``. Progress,
the end and errors are reported through the callbacks; ``cancel()`` stops at the next frame.
"""

from __future__ import annotations

import os
import threading



class Recorder:
    def __init__(self, on_progress, on_done, on_error, on_cancelled, workers: int | None = None):
        self._on_progress, self._on_done = on_progress, on_done
        self._on_error, self._on_cancelled = on_error, on_cancelled
        self._workers = workers
        self._farm = None
        self._thread = None
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self.farm_kind = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, scene, state, *, seed, seconds, fps, width, height, samples, camera, folder, video) -> bool:
        """Begin a clip; False if one is already being recorded."""
        with self._lock:
            if self.busy:
                return False
            self._cancel.clear()
            self._thread = threading.Thread(
                target=self._run, name="foamlab-record", daemon=True,
                args=(scene, state, seed, seconds, fps, width, height, samples, camera, folder, video))
            self._thread.start()
            return True

    def cancel(self) -> None:
        self._cancel.set()

    def _farm_for_clip(self):
        from ..animation.farm import DaskFarm, FarmUnavailable, InProcessFarm, dask_available

        if self._farm is None and dask_available():
            try:
                n = self._workers or max(1, (os.cpu_count() or 2) - 1)  # a core stays with the live view
                self._farm = DaskFarm(workers=n)
            except (FarmUnavailable, OSError):
                self._farm = None
        farm = self._farm or InProcessFarm()
        self.farm_kind = farm.kind
        return farm

    def _run(self, scene, state, seed, seconds, fps, width, height, samples, camera, folder, video):
        from ..animation.clip import ClipCancelled, fixed_render, make_clip
        from ..animation.frames import frame_count

        n = frame_count(seconds, fps)
        done = {"sim": 0, "rendered": 0}

        def simulated(k):
            done["sim"] = k + 1
            self._on_progress(done["sim"], done["rendered"], n)

        def rendered(k):
            done["rendered"] += 1
            self._on_progress(done["sim"], done["rendered"], n)

        farm = None
        try:
            farm = self._farm_for_clip()
            render = fixed_render(scene, state, width=width, height=height, samples=samples, camera=camera)
            clip = make_clip(scene, state, seconds=seconds, fps=fps, render=render, folder=folder, out=video,
                             farm=farm, seed=seed, start_name=f"lab:{state.time:.6f}", on_simulated=simulated,
                             on_rendered=rendered, cancel=self._cancel)
        except ClipCancelled:
            farm.reset()
            self._on_cancelled(done["rendered"], n)
        except Exception as e:  # noqa: BLE001 -- shown in the panel; the lab lives on
            if farm is not None:
                farm.reset()
            self._on_error(e)
        else:
            self._on_done(clip)

    def stop(self) -> None:
        self.cancel()
        if self._thread is not None:
            self._thread.join(10)
        if self._farm is not None:
            self._farm.close()
            self._farm = None
