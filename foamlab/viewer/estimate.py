"""The "Estimate error" button: the error of the current accuracy level, from a short side run.

From a copy of the running state, two fresh simulators run the same short stretch of simulated time
(``duration``, 0.25 s by default): one at the current accuracy, one at a tighter *reference*:

- ``draft`` and ``balanced`` are compared with ``accurate``;
- ``accurate`` (or any manual setting at that level) with itself at a tenth of its ``tol`` and a
  CG tolerance of at most 1e-10.

The error is the RMS distance between the two runs' bubble centres at the end, as a fraction of the
mean bubble radius. The side runs have no rupture and no sources (the same bubbles in both, and no
dice), so what is measured is the integration and solver error only. They run frame by frame in
lock step; when their wall time passes ``wall_budget`` they stop early at the last whole frame and
the shorter stretch is reported. The live simulator is never touched: only its ``scene`` (which
includes pending changes) and a copy of its ``state`` are read.

The lock step is in chunks of at most ``CHUNK`` simulated seconds (a frame split evenly), and the
wall budget is checked between chunks: a chunk at ``accurate`` on thousands of bubbles can take
seconds on a busy two-core machine, so the budget may be overrun by about one chunk of both runs.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import msgspec
import numpy as np

from ..sim import accuracy as _accuracy

REFERENCE_TOL_FACTOR = 0.1
REFERENCE_SOLVER_TOL = 1e-10
CHUNK = 0.01  # simulated seconds between wall-budget checks (at most)


@dataclass
class ErrorEstimate:
    level: str  # the current accuracy, as a short label
    reference: str  # the tighter accuracy it was compared with
    error: float  # RMS centre distance / mean radius after ``seconds``
    seconds: float  # simulated seconds actually run (less than asked when the budget ran out)
    wall_level: float  # wall seconds of the run at the current level
    wall_reference: float  # wall seconds of the reference run
    steps_level: int
    steps_reference: int
    rejected_level: int
    rejected_reference: int
    bubbles: int
    truncated: bool  # the wall budget ended the side run early

    @property
    def ratio(self) -> float:
        """How many times the reference's wall time the current level's is (cost of tightening)."""
        return self.wall_reference / max(self.wall_level, 1e-9)

    def text(self) -> str:
        short = " (wall budget reached)" if self.truncated else ""
        return (f"**error ≈ {self.error:.3g} mean radii** after {self.seconds:.2f} s{short}, "
                f"{self.bubbles} bubbles  \n"
                f"{self.level}: {self.wall_level * 1e3:.0f} ms, {self.steps_level} steps "
                f"({self.rejected_level} rejected)  \n"
                f"{self.reference}: {self.wall_reference * 1e3:.0f} ms, {self.steps_reference} "
                f"steps ({self.rejected_reference} rejected)  \n"
                f"reference / current wall time: **{self.ratio:.1f}x**")


def accuracy_label(spec) -> str:
    if isinstance(spec, str):
        return spec
    d = spec if isinstance(spec, dict) else msgspec.to_builtins(spec)
    extra = ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
                      for k, v in d.items() if k != "level" and v is not None)
    return f"{d.get('level', 'balanced')} ({extra})" if extra else str(d.get("level", "balanced"))


def reference_accuracy(spec):
    """The tighter accuracy the current ``spec`` is compared with (see the module docstring)."""
    cur = _accuracy.resolve(spec)
    if cur.level != "accurate":
        return "accurate"
    return {"level": "accurate", "integrator": cur.integrator,
            "tol": cur.tol * REFERENCE_TOL_FACTOR,
            "solver_tol": min(cur.solver_tol, REFERENCE_SOLVER_TOL),
            "cg_max_iter": max(cur.cg_max_iter, 5000)}


def side_scene(scene, accuracy):
    """``scene`` at ``accuracy``, without rupture or sources."""
    d = scene.to_dict()
    d["accuracy"] = accuracy if isinstance(accuracy, (str, dict)) else msgspec.to_builtins(accuracy)
    d["foam"]["rupture_rate"] = 0.0
    for s in d["foam"].get("sources", []):
        s["rate"] = 0.0
    return type(scene).from_dict(d)


def estimate_error(scene, state, *, seed: int = 0, duration: float = 0.25,
                   wall_budget: float = 20.0, reference=None, make_simulator=None,
                   cancel: threading.Event | None = None) -> ErrorEstimate:
    """Run ``state`` on at ``scene``'s accuracy and at ``reference`` (default:
    :func:`reference_accuracy`) for ``duration`` simulated seconds; compare the centres."""
    if state.count == 0:
        raise ValueError("there are no bubbles to compare")
    if make_simulator is None:
        from ..sim.simulator import Simulator

        def make_simulator(sc, st):
            return Simulator(sc, seed=seed, state=st)

    ref_spec = reference_accuracy(scene.accuracy) if reference is None else reference
    sims = [make_simulator(side_scene(scene, scene.accuracy), state.copy()),
            make_simulator(side_scene(scene, ref_spec), state.copy())]
    frame = 1.0 / scene.frame_rate
    dt = frame / max(1, int(math.ceil(frame / CHUNK - 1e-9)))
    frames = max(1, int(math.ceil(duration / dt - 1e-9)))
    wall = [0.0, 0.0]
    done, truncated = 0, False
    for k in range(frames):
        if cancel is not None and cancel.is_set():
            raise InterruptedError("cancelled")
        if k > 0 and sum(wall) > wall_budget:
            truncated = True
            break
        for i, sim in enumerate(sims):
            t0 = time.perf_counter()
            sim.advance(dt)
            wall[i] += time.perf_counter() - t0
        done += 1
    a, b = sims[0].state, sims[1].state
    common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    d2 = np.sum((a.positions[ia] - b.positions[ib]) ** 2, axis=1)
    mean_r = float(np.mean(state.radii))
    error = float(np.sqrt(np.mean(d2))) / mean_r if len(common) else math.nan
    s0, s1 = sims[0].stats, sims[1].stats
    return ErrorEstimate(accuracy_label(scene.accuracy), accuracy_label(ref_spec), error,
                         done * dt, wall[0], wall[1], int(s0.get("steps", 0)),
                         int(s1.get("steps", 0)), int(s0.get("rejected_steps", 0)),
                         int(s1.get("rejected_steps", 0)), int(len(common)), truncated)
