"""The background thread that steps the foam: play, pause, one-frame step, reset, fault capture.

It is the only thread that calls ``Simulator.advance``. After each frame it hands a :class:`Frame`
(a copy of the state plus timing) to ``on_frame``, which must only store it: sending to browsers
happens elsewhere, so a slow network never slows the simulation. ``set_params`` goes straight to the
simulator, which accepts it from any thread.

**Sharing the cores.** numba's parallel regions collapse when two threads run ``parallel=True``
kernels at once on a machine with few cores (measured on 2 cores: 5 to 30 times slower than one
at a time), and the simulation, the render worker and the error estimate all use them. The policy,
kept in :class:`CpuShare`: while a *foreground* job (a render or an error estimate, which the user
waits for) runs, this thread calls ``numba.set_num_threads(1)`` before its next frame, so its
kernels run serially on one core; when no foreground job is left it restores the full count.
``numba.set_num_threads`` is thread-local, so the foreground thread keeps every thread. The
environment variable ``FOAMLAB_CPU_SHARE=off`` turns the policy off (everyone keeps every thread),
for comparison: ``python -m foamlab bench app --only contention`` measures Render-to-picture while
the simulation plays with the policy on and off, interleaved. (The reverse policy, a one-thread
render beside a full-speed simulation, measured no better for the render.)
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
import time
import traceback
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Callable


class CpuShare:
    """Counts the foreground jobs (renders, error estimates) running now; see the module docstring.

    ``with share.foreground(): ...`` around such a job; the simulation thread asks ``threads()``
    how many numba threads to use for its next frame."""

    def __init__(self, full: int | None = None, enabled: bool | None = None):
        if full is None:
            import numba

            full = numba.config.NUMBA_NUM_THREADS
        self.full = max(1, int(full))
        if enabled is None:
            enabled = os.environ.get("FOAMLAB_CPU_SHARE", "on").lower() not in ("off", "0", "no")
        self.enabled = enabled
        self._lock = threading.Lock()
        self._count = 0

    @property
    def busy(self) -> int:
        return self._count

    @contextlib.contextmanager
    def foreground(self):
        """Mark a foreground job, and give the calling thread numba's full thread count."""
        with self._lock:
            self._count += 1
        try:
            _set_numba_threads(self.full)
            yield
        finally:
            with self._lock:
                self._count -= 1

    def threads(self) -> int:
        """numba threads for the simulation's next frame: 1 while a foreground job runs."""
        return 1 if self._count and self.enabled else self.full


def _set_numba_threads(n: int) -> None:
    try:
        import numba

        if numba.get_num_threads() != n:
            numba.set_num_threads(n)
    except Exception:  # noqa: BLE001 -- a numba without threading: nothing to share
        pass


@dataclass
class Frame:
    """One simulated frame as the viewer shows it."""

    state: object  # FoamState (a copy: the simulator may move on)
    stats: dict
    seq: int  # increases by one per frame; resets give new sequences, never repeats
    generation: int  # increases on every reset / preset load
    wall_ms: float = 0.0  # wall time advance() took for this frame
    steps: int = 0  # integrator steps in this frame
    rejected: int = 0  # steps rejected (and redone smaller) by the adaptive control in this frame
    capped: int = 0  # steps shortened by the max-move / CFL caps in this frame
    threads: int = 0  # numba threads this frame ran with (1 while a render runs)
    ratio: float = 0.0  # simulated / wall seconds over the last second (with real-time pacing)
    capacity: float = 0.0  # simulated / compute seconds: how fast it could run unpaced
    playing: bool = False


@dataclass
class _Reset:
    scene: object
    state: object
    future: Future = field(default_factory=Future)


class SimThread:
    """Steps ``make_simulator(scene)`` in real time (or as fast as it can) in a daemon thread.

    ``on_frame(frame)``: called in this thread after every frame. ``on_fault(exc, text)``: called in
    this thread when the simulator raises; the simulation pauses and keeps its last good state.
    ``on_status(text)``: short human-readable status changes ("compiling ...", "running").
    """

    def __init__(self, make_simulator: Callable, scene, *, on_frame, on_fault, on_status,
                 playing: bool = True, realtime: bool = True, cpu: CpuShare | None = None):
        self._make = make_simulator
        self.cpu = cpu or CpuShare()
        self._on_frame, self._on_fault, self._on_status = on_frame, on_fault, on_status
        self._realtime = realtime
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._playing = playing
        self._steps_requested = 0
        self._pending: collections.deque[_Reset] = collections.deque()
        self.sim = None
        self.fault: BaseException | None = None
        self._seq = 0
        self._generation = -1
        self._window: collections.deque = collections.deque()  # (wall_end, sim_dt, wall_dt, compute)
        self._warm = False  # False until the first advance() returned (numba compiles in it)
        self.ready = threading.Event()  # set once the first simulator exists and produced a frame
        self.first = self.reset(scene)
        self._thread = threading.Thread(target=self._run, name="foamlab-sim", daemon=True)
        self._thread.start()

    # -------------------------------------------------------------------------- control (any thread)
    @property
    def playing(self) -> bool:
        return self._playing

    def play(self) -> None:
        with self._lock:
            self._playing = True
            self.fault = None
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            self._playing = False
        self._wake.set()

    def step(self) -> None:
        """Pause, then advance exactly one frame."""
        with self._lock:
            self._playing = False
            self._steps_requested += 1
        self._wake.set()

    def reset(self, scene, state=None) -> Future:
        """Build a new simulator for ``scene`` in the simulation thread. The returned future holds
        the new simulator, or the exception that refused it (the old simulator then keeps running)."""
        r = _Reset(scene, state)
        with self._lock:
            self._pending.append(r)
        self._wake.set()
        return r.future

    def set_params(self, **changes) -> None:
        """Change the running simulation at once (validated by the simulator: PresetError)."""
        sim = self.sim
        if sim is None:
            raise RuntimeError("the simulator is still starting")
        sim.set_params(**changes)

    def stop(self, timeout: float = 10.0) -> None:
        self._stopping.set()
        self._wake.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # ---------------------------------------------------------------------------- the loop
    def _run(self) -> None:
        frame_end = time.perf_counter()
        while not self._stopping.is_set():
            if self._pending:
                self._do_reset(self._pending.popleft())
                frame_end = time.perf_counter()
                continue
            with self._lock:
                go = self.sim is not None and (self._playing or self._steps_requested > 0)
                if go and not self._playing:
                    self._steps_requested -= 1
            if not go:
                self._wake.wait(0.5)
                self._wake.clear()
                frame_end = time.perf_counter()
                continue
            dt = 1.0 / self.sim.scene.frame_rate
            try:
                frame = self._advance(self.sim, dt)
            except Exception as e:  # noqa: BLE001 -- any fault pauses and is shown, never kills us
                self._fault(e)
                continue
            # Real-time pacing: a frame of dt simulated seconds takes at least dt of wall time.
            frame_end += dt
            now = time.perf_counter()
            if self._realtime and self._playing and frame_end > now:
                self._wake.wait(frame_end - now)
                self._wake.clear()
            else:
                frame_end = now
            self._publish(frame, dt)

    def _advance(self, sim, dt):
        threads = self.cpu.threads()
        _set_numba_threads(threads)  # thread-local: only this thread's kernels
        s = sim.stats
        before = [int(s.get(k, 0)) for k in ("steps", "rejected_steps", "capped_steps")]
        t0 = time.perf_counter()
        sim.advance(dt)
        wall = time.perf_counter() - t0
        stats = dict(sim.stats)
        deltas = [int(stats.get(k, 0)) - b
                  for k, b in zip(("steps", "rejected_steps", "capped_steps"), before)]
        return sim.state.copy(), stats, wall, deltas, threads

    def _publish(self, result, dt):
        state, stats, wall, (steps, rejected, capped), threads = result
        now = time.perf_counter()
        w = self._window
        w.append((now, dt, wall))
        while len(w) > 2 and now - w[0][0] > 1.0:
            w.popleft()
        if len(w) >= 2:  # simulated seconds per wall second, pacing waits included
            recent = list(w)[1:]
            sim_s, span = sum(x[1] for x in recent), w[-1][0] - w[0][0]
        else:
            recent, sim_s, span = list(w), dt, wall
        capacity = sim_s / max(sum(x[2] for x in recent), 1e-9)
        if not self._warm:
            self._warm = True
            self._on_status("running" if self._playing else "paused")
        self._seq += 1
        self._on_frame(Frame(state, stats, self._seq, self._generation, wall * 1e3, steps,
                             rejected=rejected, capped=capped, threads=threads,
                             ratio=sim_s / max(span, 1e-9),
                             capacity=capacity,
                             playing=self._playing))

    def _do_reset(self, r: _Reset) -> None:
        self._on_status("building the simulator (the first start compiles the numba kernels; "
                        "later starts load them from the cache)")
        try:
            sim = self._make(r.scene, r.state)
            # One zero-length advance would not compile everything; show the first frame as is.
            state = sim.state.copy()
        except Exception as e:  # noqa: BLE001 -- refused: the old simulator stays
            r.future.set_exception(e)
            self._on_status("running" if self._playing else "paused")
            if self.sim is None:
                self._fault(e)
            return
        self.sim = sim
        self.fault = None
        self._generation += 1
        self._window.clear()
        self._seq += 1
        self._on_frame(Frame(state, dict(sim.stats), self._seq, self._generation,
                             playing=self._playing))
        r.future.set_result(sim)
        self.ready.set()
        if self._warm or not self._playing:  # paused: the kernels compile at the first step
            self._on_status("running" if self._playing else "paused")

    def _fault(self, e: BaseException) -> None:
        with self._lock:
            self._playing = False
            self._steps_requested = 0
            self.fault = e
        text = "".join(traceback.format_exception(type(e), e, e.__traceback__))
        self._on_status("paused after an error")
        self._on_fault(e, text)
