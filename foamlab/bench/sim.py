"""``python -m foamlab bench sim``: what one simulation step costs, and against what.

Every figure is a median over repeats, and every comparison is a ratio against a baseline timed in
the same run on the same machine (figures vary by up to 25% between runs; see
``shared/notes/anchors.md`` beside the repository). Nothing here asserts a time. Sections:

1. per-step cost (ms a step, ns a bubble-step) at each accuracy level, for a foam like anchors.md's;
2. the same foam stepped by the plain numpy/scipy reference (``foamlab.sim.reference.EulerCG``,
   explicit Euler + Jacobi-preconditioned CG to 1e-6 warm-started from the last step's velocities;
   the cold start from zero shown beside it), and reference / foamlab (target: a draft step >= 25x
   at N = 10,000);
   2b. at N = 10,000, the reference and foamlab runs over the same simulated time with their
   errors against a fine solution, from the relaxed foam and from the fresh packing: what foamlab
   costs at the reference's accuracy (target >= 20x on both);
3. scaling: ns a bubble-step at the largest N over that at 3,000 (target <= 1.5);
4. effects: the step with one effect switched off (or on) at a time, with the phase split;
5. frame cost of each preset in ``presets/*.json`` at ``balanced`` (target: slide-3000 <= 40 ms);
6. peak memory at the largest N (target <= 1 GB);
7. numba compile time, cold (empty cache folder) and cached;
8. LAMMPS side by side (``--lammps``; only when the ``lammps`` module imports; never a dependency):
   inertial atoms (mass 1, ``fix viscous``, as first measured), the step and the build apart (8b),
   and LAMMPS with foamlab's own massless dynamics (8c: ``fix brownian`` with its noise off, the
   same motion and builds as foamlab's window);
9. bubble order: a foam handed over in random order, with and without the spatial reordering;
10. large foams in a glass: a 1/25-s frame at ``balanced`` for 30,000 and 100,000 bubbles (at most
    the largest ``--sizes``), from the packing and settled (target: 30,000 in real time, <= 40 ms);
11. the limit: the bytes each level's step must move at 10,000 and 100,000 against the triad
    bandwidth measured in the same run (in cache and from memory), the step as a multiple of it.

The foam (§4, anchors.md): radii normal(1, 0.12), packing fraction 0.7 in a cube that is also the
box container, ``k_r 1, k_a 0.3, k_v 1, k_air 0.1``, gravity ``(0, 0, -0.1)``; fixed-step levels
step ``dt = 0.01``.
"""

from __future__ import annotations

import glob
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..cliutil import Parser, UsageError, check_writable_file
from ..scene import Scene
from . import REPO

LEVELS = ("draft", "balanced", "accurate")
FULL_SIZES = (1_000, 3_000, 10_000, 30_000, 100_000)
QUICK_SIZES = (1_000, 10_000)
EFFECTS_N = 10_000
DT = 0.01
PACKING = 0.7
RADIUS_MEAN, RADIUS_STD = 1.0, 0.12
# section 8's "same step": LAMMPS's settings (explicit Euler, dt 0.01, skin 0.3, no stable-step cap)
LAMMPS_SAME = {"level": "draft", "integrator": "euler", "dt": DT, "skin": 0.3 / RADIUS_MEAN, "cfl": 0.0}
# "matched": foamlab taking the reference's own step (explicit Euler, CG to 1e-6, dt 0.01)
MATCHED = {"level": "draft", "integrator": "euler", "dt": DT, "solver": "cg", "solver_tol": 1e-6,
           "cg_max_iter": 10_000}


# ------------------------------------------------------------------------------------- scenes

def cube_side(n: int, packing: float = PACKING, mean: float = RADIUS_MEAN,
              std: float = RADIUS_STD) -> float:
    """Side L of the cube holding ``n`` bubbles at ``packing``: ``n 4/3 pi E[r^3] = packing L^3``
    with ``E[r^3] = mean^3 + 3 mean std^2`` for normal radii."""
    return (n * 4.0 / 3.0 * math.pi * (mean ** 3 + 3 * mean * std ** 2) / packing) ** (1.0 / 3.0)


def foam_scene(n: int, accuracy="balanced", *, k_a: float = 0.3, k_v: float = 1.0,
               k_air: float = 0.1, gravity=(0.0, 0.0, -0.1), objects: bool = True,
               rupture_rate: float = 0.0, source_rate: float = 0.0, seed: int = 0) -> Scene:
    """The benchmark foam: ``n`` bubbles in a cube of packing fraction 0.7, which is also the box
    container (``objects=False`` drops it); a source, if any, fills the top tenth of the cube."""
    L = cube_side(n)
    box = [[0.0, 0.0, 0.0], [L, L, L]]
    foam = {"k_r": 1.0, "k_a": k_a, "k_v": k_v, "k_air": k_air, "gravity": list(gravity),
            "rupture_rate": rupture_rate,
            "initial": {"count": n, "box": box, "radius_mean": RADIUS_MEAN,
                        "radius_std": RADIUS_STD, "seed": seed}}
    if source_rate > 0:
        foam["sources"] = [{"rate": source_rate, "box": [[0.0, 0.0, 0.9 * L], [L, L, L]],
                            "radius_mean": RADIUS_MEAN, "radius_std": RADIUS_STD}]
    objs = [{"kind": "box", "min": box[0], "max": box[1], "k_of": 1.0}] if objects else []
    return Scene.from_dict({"name": f"bench-{n}", "foam": foam, "objects": objs,
                            "accuracy": accuracy})


def lammps_scene(n: int, accuracy=None) -> Scene:
    """Section 8's foam: the bench foam with what LAMMPS's comparison runs (repulsion and air drag:
    ``k_a = 0``, ``k_v = 0``, no objects, no gravity); ``accuracy`` None: :data:`LAMMPS_SAME`."""
    return foam_scene(n, LAMMPS_SAME if accuracy is None else accuracy, k_a=0.0, k_v=0.0,
                      objects=False, gravity=(0.0, 0.0, 0.0))


# ------------------------------------------------------------------------------------- timing

def _steps_for(n: int) -> int:
    """Steps per timed repeat: enough wall time to time, little at large N. At N = 10,000 that is
    20 steps, about two neighbour-list builds' worth at `draft`: a repeat of a handful of steps holds
    a build or none, and its median then lands on either side of the amortised cost."""
    return max(3, min(50, int(200_000 / max(n, 1))))


def repeat_unit(sim) -> float:
    """The simulated time of one of ``sim``'s steps as the timing counts them: the accuracy's own
    fixed step (``dt`` of euler and heun), or ``DT`` for the adaptive integrators."""
    from ..sim.integrators import ADAPTIVE

    acc = sim.accuracy
    return DT if acc.integrator in ADAPTIVE else acc.dt


def timed_advance(sim, seconds: float) -> tuple[float, int, int]:
    """Advance ``sim`` by ``seconds``: (wall s, accepted steps, rejected steps) of that advance."""
    st = sim.stats
    a, rj = st["steps"], st["rejected_steps"]
    t0 = time.perf_counter()
    sim.advance(seconds)
    return time.perf_counter() - t0, st["steps"] - a, st["rejected_steps"] - rj


def simulator_repeats(scene: Scene, steps: int, warmup_s: float = 0.05, state=None,
                      unit: float | None = None):
    """A fresh ``Simulator`` advanced by ``warmup_s`` (compiles, relaxes the packing), and a
    function that advances it by one repeat, ``steps * unit`` seconds (``unit`` None:
    :func:`repeat_unit`, so that a repeat holds about ``steps`` steps at every level), and returns
    :func:`timed_advance`'s (wall s, steps, rejected): for timing foamlab alone or in turn with a
    baseline, repeat by repeat."""
    from .. import Simulator

    sim = Simulator(scene, seed=0, state=state)
    seconds = steps * (repeat_unit(sim) if unit is None else unit)
    if warmup_s > 0:
        sim.advance(warmup_s)
    return sim, lambda: timed_advance(sim, seconds)


def _ms_step(repeat) -> float:
    """ms a step of one repeat (:func:`timed_advance`'s tuple)."""
    wall, k, _ = repeat
    return wall * 1e3 / max(k, 1)


def time_simulator(scene: Scene, repeats: int, steps: int, warmup_s: float = 0.05, state=None,
                   unit: float | None = None):
    """``repeats`` repeats of :func:`simulator_repeats`. Returns a dict: ``ms_step`` (median over
    repeats of wall / accepted steps), ``steps`` and ``rejected`` (per repeat, mean), ``rebuilds``
    (per step), ``phases`` (ms a step, from ``stats["phase_seconds"]``), ``effects``, ``n`` and the
    simulator."""
    sim, once = simulator_repeats(scene, steps, warmup_s, state, unit)
    st = sim.stats
    s0, b0 = st["steps"], st["neighbour_rebuilds"]
    ph0 = dict(st["phase_seconds"])
    done = [once() for _ in range(repeats)]
    wall_total = sum(w for w, _, _ in done)
    total_steps = max(st["steps"] - s0, 1)
    phases = {p: (st["phase_seconds"][p] - ph0.get(p, 0.0)) * 1e3 / total_steps
              for p in st["phase_seconds"]}
    phases["other"] = wall_total * 1e3 / total_steps - sum(phases.values())
    per_step = [_ms_step(r) for r in done]
    return {"ms_step": statistics.median(per_step), "ms_step_min": min(per_step),
            "ms_step_mean": wall_total * 1e3 / total_steps,
            "steps": statistics.mean(k for _, k, _ in done),
            "rejected": statistics.mean(rj for _, _, rj in done),
            "rebuilds": (st["neighbour_rebuilds"] - b0) / total_steps,
            "phases": phases, "effects": list(st.get("effects", [])),
            "n": len(sim.state.radii), "sim": sim}


def time_reference(scene: Scene, state, repeats: int, warm: bool = True):
    """``repeats`` explicit-Euler steps of the numpy reference (``foamlab.sim.reference.EulerCG``,
    CG to rtol 1e-6) from ``state``; ``warm``: each solve starts from the last step's velocities
    (one untimed solve first gives the first step its start, as any step of a running loop has),
    else from zero. Median ms a step, the contacts / forces / solve split and CG iterations a step."""
    from ..sim import reference

    p, t = state.positions.copy(), state.time
    stepper = reference.EulerCG(scene, state.radii, state.ids, warm=warm)
    if warm:
        stepper.velocities(p, t)
    walls, timings, iters = [], {}, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        p = stepper.step(p, t, DT, timings=timings)
        walls.append(time.perf_counter() - t0)
        t += DT
        iters.append(stepper.iterations)
    split = {k: v * 1e3 / repeats for k, v in timings.items()}
    return {"ms_step": statistics.median(walls) * 1e3, "split": split,
            "iterations": statistics.mean(iters)}


# -------------------------------------------------------------------------------------- tables

class Report:
    """Tables printed as they come (rich, when it imports) and kept for ``--markdown``."""

    def __init__(self, markdown: str | None):
        self.markdown = markdown
        self.parts: list[str] = []
        try:
            from rich.console import Console

            self.console = Console(width=max(160, Console().width))
        except ImportError:  # pragma: no cover - rich is installed with foamlab's venv
            self.console = None

    def text(self, line: str) -> None:
        self.parts.append(line + "\n")
        print(line, flush=True)

    def table(self, title: str, headers: list[str], rows: list[list], notes: list[str] = ()):
        rows = [[_cell(c) for c in row] for row in rows]
        md = [f"### {title}", "", "| " + " | ".join(headers) + " |",
              "| " + " | ".join("---" for _ in headers) + " |"]
        md += ["| " + " | ".join(row) + " |" for row in rows]
        md += [""] + [f"{n}  " for n in notes] + [""]
        self.parts.append("\n".join(md) + "\n")
        if self.console is not None:
            from rich.table import Table

            t = Table(title=title, title_justify="left")
            for h in headers:
                t.add_column(h, justify="right" if h != headers[0] else "left")
            for row in rows:
                t.add_row(*row)
            self.console.print(t)
            for n in notes:
                self.console.print(n, markup=False, highlight=False)
            self.console.print()
        else:  # pragma: no cover
            print("\n".join(md), flush=True)
        sys.stdout.flush()

    def save(self) -> None:
        if self.markdown:
            from ..state import atomic_write_bytes

            atomic_write_bytes(self.markdown, "\n".join(self.parts).encode())


def _cell(x) -> str:
    if isinstance(x, float):
        if not math.isfinite(x):
            return "-"
        if x == 0:
            return "0"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        if abs(x) >= 10:
            return f"{x:.1f}"
        if abs(x) >= 0.01:
            return f"{x:.2f}"
        return f"{x:.2g}"
    if isinstance(x, int):
        return f"{x:,}"
    return str(x)


def _verdict(value: float, target: float, smaller_is_better: bool) -> str:
    if not math.isfinite(value):
        return "n/a"
    ok = value <= target if smaller_is_better else value >= target
    return "meets" if ok else "misses"


# ------------------------------------------------------------------------------------ sections

def prime_kernels() -> None:
    """Load (or compile) every simulation kernel the tables use before anything is timed: a small
    foam at each level and in the repulsion-only pipeline, long enough for neighbour rebuilds and
    both staleness checks, serial and parallel builds."""
    from .. import Simulator

    for n in (300, 2_500):
        for level in LEVELS:
            Simulator(foam_scene(n, level)).advance(0.3)
        Simulator(foam_scene(n, "draft", k_a=0.0, k_v=0.0, objects=False,
                             gravity=(0.0, 0.0, 0.0))).advance(0.3)


def section_steps(rep: Report, sizes, repeats):
    """1: ms a step and ns a bubble-step, per size and level."""
    results = {}
    rows = []
    for n in sizes:
        for level in LEVELS:
            res = time_simulator(foam_scene(n, level), repeats, _steps_for(n))
            results[(n, level)] = res
            ns = res["ms_step"] * 1e6 / n
            ph = res["phases"]
            rows.append([n, level, res["ms_step"], res["ms_step_min"], res["ms_step_mean"], ns,
                         res["steps"],
                         res["rejected"],
                         res["rebuilds"], ph.get("neighbours", 0.0),
                         ph.get("forces", 0.0) + ph.get("objects", 0.0), ph.get("velocity", 0.0)])
            res.pop("sim")
    rep.table("1. Per-step cost (foamlab)",
              ["N", "level", "ms/step", "min ms/step", "mean ms/step", "ns/bubble-step",
               "steps/repeat",
               "rejected/repeat",
               "rebuilds/step", "neighbours ms", "forces+objects ms", "velocity ms"],
              rows, [f"Median over {repeats} repeats after a 0.05 s warm-up (every kernel loaded "
                     "beforehand), each repeat max(3, min(50, 200,000 / N)) of the level's own "
                     "steps (20 at N = 10,000; accurate: that many times 0.01 s); per step = wall / "
                     "accepted steps (rejected steps' cost included). Phases from "
                     "sim.stats['phase_seconds'], ms a step. min = the least disturbed repeat "
                     "(other processes on the machine inflate the median); mean = all repeats' "
                     "wall over all their steps."])
    return results


def section_reference(rep: Report, sizes, repeats):
    """2: the numpy reference on the same foam (warm-started CG, and cold for comparison), and
    reference / foamlab against the warm start. The warm reference's steps and foamlab's repeats
    (each level and the matched method) are timed in turn, repeat by repeat, and each ratio is the
    median of the repeats' ratios: a machine whose load changes during the run then changes
    both sides of a ratio alike."""
    from .. import Simulator
    from ..sim import reference

    rows = []
    ratios = {}
    for n in sizes:
        scene = foam_scene(n, "balanced")
        sim = Simulator(scene, seed=0)
        sim.advance(0.05)  # the same relaxed foam foamlab is timed on
        reps = max(3, repeats) if n < 30_000 else max(1, min(repeats, 3))
        cold = time_reference(scene, sim.state, max(1, min(reps, 3)), warm=False)
        runs = {level: simulator_repeats(foam_scene(n, level), _steps_for(n))[1] for level in LEVELS}
        runs["matched"] = simulator_repeats(foam_scene(n, MATCHED), _steps_for(n))[1]
        p, t = sim.state.positions.copy(), sim.state.time
        stepper = reference.EulerCG(scene, sim.state.radii, sim.state.ids, warm=True)
        stepper.velocities(p, t)  # the first timed step starts warm, as any step of a loop does
        ref_ms, timings, iters = [], {}, []
        ms = {k: [] for k in runs}
        for _ in range(reps):
            t0 = time.perf_counter()
            p = stepper.step(p, t, DT, timings=timings)
            ref_ms.append((time.perf_counter() - t0) * 1e3)
            t += DT
            iters.append(stepper.iterations)
            for k, once in runs.items():
                ms[k].append(_ms_step(once()))
        ref_med = statistics.median(ref_ms)
        for k in runs:
            ratios[(n, k)] = statistics.median(r / f for r, f in zip(ref_ms, ms[k]))
        split = {k: v * 1e3 / reps for k, v in timings.items()}
        row = [n, ref_med, cold["ms_step"], f"{split.get('contacts', 0):.1f} / {split.get('forces', 0):.1f} / "
               f"{split.get('solve', 0):.1f}", statistics.mean(iters) / 3, cold["iterations"] / 3,
               statistics.median(ms["matched"]), ratios[(n, "matched")]]
        row += [statistics.median(ms[level]) for level in LEVELS]
        row += [ratios[(n, level)] for level in LEVELS]
        rows.append(row)
    notes = ["reference = foamlab.sim.reference.EulerCG (cKDTree + scipy.sparse Jacobi-preconditioned "
             "CG to 1e-6, explicit Euler, dt 0.01), warm: each CG solve starts from the last step's "
             "velocities (the baseline); cold: from zero (shown for comparison only). matched = foamlab "
             "with the same method (euler, CG 1e-6, dt 0.01). The warm reference's steps and "
             "foamlab's repeats are timed in turn (a reference step, then one repeat of each "
             "foamlab run; section 1's repeats), ratio = the median over the repeats of warm "
             "reference ms / foamlab ms (larger: foamlab faster); a balanced step (Adams-Bashforth "
             "2) evaluates the velocities once, as a draft step does, and its first step twice "
             "(the Ralston start)."]
    if EFFECTS_N in sizes:
        notes.append(f"Targets at N = {EFFECTS_N:,}: a draft step >= 25x, equal accuracy >= 20x (section 2b): "
                     + ", ".join(
            f"{k} {ratios[(EFFECTS_N, k)]:.1f}x" for k in ("matched", "draft", "balanced"))
            + f"; draft {_verdict(ratios[(EFFECTS_N, 'draft')], 25, False)}.")
    rep.table("2. Numpy reference vs foamlab",
              ["N", "reference ms/step (warm)", "cold ms/step", "warm contacts / forces / solve ms",
               "CG its/component warm", "cold", "matched ms/step", "ref/matched"]
              + [f"{level} ms/step" for level in LEVELS] + [f"ref/{level}" for level in LEVELS],
              rows, notes)
    return ratios


# 2b: the runs compared at equal simulated time; the fine solution's settings
EQUAL_T = 0.2
FINE = {"level": "accurate", "integrator": "heun", "dt": 0.000625, "solver": "cg",
        "solver_tol": 1e-10, "cg_max_iter": 10_000, "max_move": 1.0, "cfl": 0.0}
EQUAL_RUNS = (  # (label, accuracy): the levels, the reference's own step, and steps around them
    ("draft", "draft"),
    ("balanced", "balanced"),
    ("accurate", "accurate"),
    ("the reference's step (euler 0.01, CG 1e-6)", MATCHED),
    ("euler 0.01, CG 1e-3", dict(MATCHED, solver_tol=1e-3)),
    ("euler 0.01, CG 1e-2", dict(MATCHED, solver_tol=1e-2)),
    ("heun 0.02, CG 3e-3 (balanced until 2026-12-18)", {"level": "balanced", "integrator": "heun",
                                                        "dt": 0.02}),
    ("heun 0.02, CG 1e-3", {"level": "balanced", "integrator": "heun", "dt": 0.02, "solver_tol": 1e-3}),
    ("heun 0.03, CG 3e-3", {"level": "balanced", "integrator": "heun", "dt": 0.03}),
    ("heun 0.04, CG 3e-3", {"level": "balanced", "integrator": "heun", "dt": 0.04}),
    ("euler 0.02, CG 1e-3", dict(MATCHED, dt=0.02, solver_tol=1e-3)),
    ("ralston 0.02, CG 3e-3", {"level": "balanced", "integrator": "ralston", "dt": 0.02}),
    ("ralston 0.025, CG 1e-3", {"level": "balanced", "integrator": "ralston", "dt": 0.025, "solver_tol": 1e-3}),
    ("ralston 0.025, CG 3e-3", {"level": "balanced", "integrator": "ralston", "dt": 0.025}),
    # Adams-Bashforth 2: second order from one evaluation a step (foamlab/sim/integrators.py);
    # at 1/60 s and CG 3e-3 it is the balanced level, above
    ("ab2 1/70, CG 3e-3", {"level": "balanced", "integrator": "ab2", "dt": 1 / 70}),
    ("ab2 1/60, CG 1e-3", {"level": "balanced", "integrator": "ab2", "dt": 1 / 60, "solver_tol": 1e-3}),
    ("ab2 0.02, CG 1e-3", {"level": "balanced", "integrator": "ab2", "dt": 0.02, "solver_tol": 1e-3}),
)


def section_equal_accuracy(rep: Report, n: int, repeats: int, start: str = "relaxed"):
    """2b: the reference and foamlab runs over the same simulated time, each with its position
    error against a fine solution: what foamlab costs at the reference's accuracy. ``start``:
    ``"relaxed"`` (the foam of sections 1-2, after 0.05 s) or ``"fresh"`` (the random packing
    itself, the first 0.2 s, where contacts change most)."""
    from .. import FoamState, Simulator
    from ..sim import reference
    from .accuracy import rms_error  # matched by id, over the mean radius

    scene = foam_scene(n, "balanced")
    sim = Simulator(scene, seed=0)
    if start == "relaxed":
        sim.advance(0.05)  # the relaxed foam of sections 1 and 2
    st0 = sim.state

    def foamlab_run(acc, reps):
        walls = []
        for _ in range(reps):
            run = Simulator(foam_scene(n, acc), seed=0, state=st0)
            t0 = time.perf_counter()
            out = run.advance(EQUAL_T)
            walls.append(time.perf_counter() - t0)
        return out, statistics.median(walls), run.stats

    fine, _, fine_stats = foamlab_run(FINE, 1)
    coarser, _, _ = foamlab_run(dict(FINE, dt=2 * FINE["dt"]), 1)
    fine_bound = rms_error(coarser, fine)
    steps = int(round(EQUAL_T / DT))

    def reference_run(warm, reps):
        walls = []
        for _ in range(reps):
            p = st0.positions.copy()
            stepper = reference.EulerCG(scene, st0.radii, st0.ids, warm=warm)
            t0 = time.perf_counter()
            for k in range(steps):
                p = stepper.step(p, st0.time + k * DT, DT)
            walls.append(time.perf_counter() - t0)
        return FoamState(p, st0.radii, ids=st0.ids, time=st0.time + EQUAL_T), statistics.median(walls)

    # in turn, repeat by repeat: a warm reference run, then one run of each foamlab setting; each
    # ratio is the median of the repeats' (the load of the machine then weighs on both sides)
    reps = max(3, repeats)
    ref_walls, walls, results = [], {label: [] for label, _ in EQUAL_RUNS}, {}
    for _ in range(reps):
        ref_state, w = reference_run(True, 1)
        ref_walls.append(w)
        for label, acc in EQUAL_RUNS:
            out, w, st = foamlab_run(acc, 1)
            walls[label].append(w)
            results[label] = (out, st)
    ref_wall = statistics.median(ref_walls)
    cold_state, cold_wall = reference_run(False, max(1, min(repeats, 3)))
    ref_err = rms_error(ref_state, fine)
    cold_err = rms_error(cold_state, fine)
    rows = [["numpy reference, warm CG (the baseline)", "euler, dt 0.01, CG 1e-6", ref_wall * 1e3,
             ref_wall * 1e3 * DT / EQUAL_T, ref_err, 1.0, 1.0, "yes", steps],
            ["numpy reference, cold CG", "euler, dt 0.01, CG 1e-6 from zero", cold_wall * 1e3,
             cold_wall * 1e3 * DT / EQUAL_T, cold_err, cold_err / ref_err, ref_wall / cold_wall,
             "yes" if cold_err <= ref_err else "no", steps]]
    best, errors, same_step = None, {}, math.nan
    for label, acc in EQUAL_RUNS:
        out, st = results[label]
        wall = statistics.median(walls[label])
        ratio = statistics.median(r / w for r, w in zip(ref_walls, walls[label]))
        err = rms_error(out, fine)
        ok = err <= ref_err
        a = _accuracy_label(acc)
        rows.append([f"foamlab {label}", a, wall * 1e3, wall * 1e3 * DT / EQUAL_T, err, err / ref_err,
                     ratio, "yes" if ok else "no", st["steps"]])
        if ok and (best is None or ratio > best[1]):
            best = (label, ratio)
        errors[label] = err
        if acc is MATCHED:  # the same method as the reference: the same trajectory
            same_step = rms_error(out, ref_state)
    what = ("the relaxed foam of sections 1-2" if start == "relaxed"
            else "the fresh random packing (t = 0: the first 0.2 s, where contacts change most)")
    notes = [f"N = {n:,}, {what}, advanced {EQUAL_T} s by each run; "
             f"error = RMS position error / mean radius against a fine solution (heun, dt "
             f"{FINE['dt']}, CG 1e-10), which differs by {fine_bound:.1e} from the same at twice "
             f"the step. Walls: medians of {reps} runs, timed in turn (a warm reference run, then "
             f"one run of each foamlab setting; the cold reference: {max(1, min(repeats, 3))} runs "
             "after them); ms per 0.01 s = the cost of one reference step's worth of simulated "
             "time. 'as accurate' = error <= the warm reference's; 'reference wall / wall' = the "
             "median over the repeats of the warm reference's wall over the run's."]
    levels = [r for r in rows[2:5] if r[7] == "yes"]
    confirmed = None
    if best is not None:
        # the fastest of several settings, each timed on noisy repeats, is picked partly for its
        # luck: its ratio is timed again on fresh repeats (in turn with the reference, as above),
        # and the verdict takes that figure
        acc = dict(EQUAL_RUNS)[best[0]]
        again = []
        for _ in range(reps):
            _s, rw = reference_run(True, 1)
            foamlab_run(acc, 1)  # untimed: as in the loop above, the timed run follows foamlab's own
            _o, fw, _st = foamlab_run(acc, 1)
            again.append(rw / fw)
        confirmed = statistics.median(again)
        notes.append(
            f"At the reference's accuracy or better over the same simulated time: fastest "
            f"foamlab run '{best[0]}' {best[1]:.1f}x the warm reference, {confirmed:.1f}x timed "
            f"again on {reps} fresh repeats (the figure the verdict takes: the fastest of several "
            "settings is picked partly for its luck); of the levels, "
            + (", ".join(f"{r[0].split()[-1]} {r[6]:.1f}x" for r in levels) or "none")
            + f" (target >= 20x: {_verdict(confirmed, 20, False)}).")
    rep.table(f"2b. Equal accuracy at N = {n:,} from the {start} foam: the same simulated time, error "
              "against a fine solution", ["run", "settings", "wall ms", "ms per 0.01 s simulated",
                                          "rms err (r)", "err / reference's", "reference wall / wall",
                                          "as accurate", "steps"], rows, notes)
    return {"reference_error": ref_err, "cold_error": cold_err, "errors": errors, "best": best,
            "best_confirmed": confirmed,
            "fine_bound": fine_bound, "same_step_difference": same_step,
            "kept_inside": fine_stats["kept_inside"], "reference_wall": ref_wall, "cold_wall": cold_wall}


def _accuracy_label(acc) -> str:
    from ..sim.accuracy import resolve

    a = resolve(acc)
    tol = "" if a.integrator not in ("rk23", "rk45") else f" tol {a.tol:g} r"
    step = f"dt {a.dt:g}" if not tol else "adaptive"
    return f"{a.integrator}, {step}{tol}, {a.solver} {a.solver_tol:g}"


def section_scaling(rep: Report, sizes, sim_results):
    """3: ns a bubble-step at the largest N over that at 3,000 (or the smallest measured)."""
    big = max(sizes)
    small = 3_000 if 3_000 in sizes and big > 3_000 else min(sizes)
    rows = []
    for level in LEVELS:
        a = sim_results[(small, level)]["ms_step"] * 1e6 / small
        b = sim_results[(big, level)]["ms_step"] * 1e6 / big
        ratio = b / a
        verdict = _verdict(ratio, 1.5, True) if (small, big) == (3_000, 100_000) else "n/a"
        rows.append([level, a, b, ratio, verdict])
    rep.table(f"3. Scaling: ns/bubble-step at N = {big:,} over N = {small:,}",
              ["level", f"ns @ {small:,}", f"ns @ {big:,}", "ratio", "target <= 1.5 (100k / 3k)"],
              rows)


EFFECT_VARIANTS = [
    ("all (k_a, k_v, objects, gravity)", {}),
    ("k_a = 0", {"k_a": 0.0}),
    ("k_v = 0", {"k_v": 0.0}),
    ("no objects", {"objects": False}),
    ("no gravity", {"gravity": (0.0, 0.0, 0.0)}),
    ("rupture 0.05/s + source 200/s on", {"rupture_rate": 0.05, "source_rate": 200.0}),
]


def section_effects(rep: Report, repeats, n=EFFECTS_N, level="balanced"):
    """4: one effect off (or rupture/sources on) at a time, at N = 10,000, ``balanced``."""
    rows = []
    base = None
    for label, kw in EFFECT_VARIANTS:
        res = time_simulator(foam_scene(n, level, **kw), repeats, _steps_for(n))
        res.pop("sim")
        base = base or res["ms_step"]
        ph = res["phases"]
        extra = [e for e in res["effects"] if e not in ("repulsion", "air")]
        rows.append([label, " ".join(extra), res["ms_step"],
                     res["ms_step"] / base] +
                    [ph.get(p, 0.0) for p in ("neighbours", "forces", "objects",
                                               "velocity", "events", "other")])
    rep.table(f"4. Effects at N = {n:,}, {level}",
              ["variant", "effects besides repulsion, air", "ms/step", "vs all", "neighbours",
               "forces (incl. contacts)", "objects", "velocity", "events", "other"],
              rows, ["Phase columns: ms a step from sim.stats['phase_seconds']; other = wall - "
                     "phases (integrator, Python)."])


def section_presets(rep: Report, repeats, folder=None):
    """5: one 1/25-s frame of each preset at ``balanced``."""
    from .. import Simulator

    folder = folder or os.path.join(REPO, "presets")
    paths = sorted(glob.glob(os.path.join(folder, "*.json")))
    rows = []
    for path in paths:
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            scene = Scene.load(path).replace(accuracy="balanced")
            sim = Simulator(scene, seed=0)
            sim.advance(1 / 25)  # warm-up frame
            walls, steps = [], []
            for _ in range(repeats):
                s0 = sim.stats["steps"]
                t0 = time.perf_counter()
                sim.advance(1 / 25)
                walls.append(time.perf_counter() - t0)
                steps.append(sim.stats["steps"] - s0)
            ms = statistics.median(walls) * 1e3
            target = _verdict(ms, 40, True) if name.startswith("slide-3000") else ""
            rows.append([name, sim.stats.get("count", 0), ms, statistics.mean(steps), target])
        except Exception as e:  # a broken preset is a finding, not a crash of the benchmark
            rows.append([name, "-", "-", "-", f"error: {type(e).__name__}: {e}"[:120]])
    if not rows:
        rep.text(f"5. Frame cost: no presets in {folder}; skipped.\n")
        return
    rep.table("5. Frame cost of the presets (balanced, one 1/25-s frame)",
              ["preset", "bubbles", "ms/frame", "steps/frame", "target (slide-3000 <= 40 ms)"],
              rows, [f"Median over {repeats} frames after one warm-up frame."])


_MEMORY_CODE = r"""
import json, resource, sys, time, tracemalloc
from foamlab.bench.sim import foam_scene
from foamlab import Simulator
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
Simulator(foam_scene(300, "balanced")).advance(0.02)   # compile outside the traced part
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
sim = Simulator(foam_scene(int(sys.argv[1]), sys.argv[2]), seed=0)
sim.advance(0.05)
cur, peak = tracemalloc.get_traced_memory()
print(json.dumps({"traced_peak": peak, "maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "import_compile_rss_kb": base}))
"""


LARGE_SIZES = (30_000, 100_000)
FRAME_S = 1 / 25


def glass_scene(n: int, accuracy="balanced", gravity=(0.0, 0.0, -0.1)) -> Scene:
    """``n`` of the benchmark's bubbles poured into a closed 24-sided glass (a prism, like
    ``presets/glass.json``'s, whose radius R is such that the foam at packing 0.7 would stand 2R
    high), with gravity: the bubbles start in the box inscribed in the glass, as tall as their
    volume needs, and settle downwards."""
    vol = n * 4.0 / 3.0 * math.pi * (RADIUS_MEAN ** 3 + 3 * RADIUS_MEAN * RADIUS_STD ** 2) / PACKING
    R = (vol / (2.0 * math.pi)) ** (1.0 / 3.0)
    a = R * math.cos(math.pi / 24) / math.sqrt(2.0) - RADIUS_MEAN  # the inscribed square's half side
    hb = vol / (4.0 * a * a)
    foam = {"k_r": 1.0, "k_a": 0.3, "k_v": 1.0, "k_air": 0.1, "gravity": list(gravity),
            "initial": {"count": n, "box": [[-a, -a, RADIUS_MEAN], [a, a, RADIUS_MEAN + hb]],
                        "radius_mean": RADIUS_MEAN, "radius_std": RADIUS_STD, "seed": 0}}
    objs = [{"kind": "prism", "center": [0.0, 0.0, 0.0], "radius": R, "height": hb * 1.25 + 4 * RADIUS_MEAN,
             "sides": 24, "k_of": 0.5}]
    return Scene.from_dict({"name": f"glass-{n}", "foam": foam, "objects": objs, "accuracy": accuracy})


def section_large(rep: Report, repeats, sizes=LARGE_SIZES, settle_s: float = 1.0):
    """10: a 1/25-s frame of a large foam in a glass at ``balanced``: the first frames from the
    packing, and frames after ``settle_s`` of settling (target: 30,000 in real time, <= 40 ms)."""
    from .. import Simulator

    rows = []
    for n in sizes:
        sim = Simulator(glass_scene(n), seed=0)
        sim.advance(FRAME_S)  # compiles nothing new (primed), builds the first lists

        def frames(k):
            walls, steps = [], []
            for _ in range(k):
                s0 = sim.stats["steps"]
                t0 = time.perf_counter()
                sim.advance(FRAME_S)
                walls.append(time.perf_counter() - t0)
                steps.append(sim.stats["steps"] - s0)
            return statistics.median(walls) * 1e3, max(walls) * 1e3, statistics.mean(steps)

        first = frames(max(3, repeats))
        sim.advance(settle_s)
        settled = frames(max(3, repeats))
        for label, (ms, worst, steps) in (("from the packing", first), (f"after {settle_s:g} s", settled)):
            verdict = _verdict(ms, 40, True) if n == 30_000 else ""
            rows.append([n, label, ms, worst, steps, ms / steps, 1e3 * FRAME_S / ms, verdict])
    rep.table("10. Large foams in a glass: one 1/25-s frame at balanced",
              ["N", "frames", "ms/frame (median)", "slowest ms", "steps/frame", "ms/step",
               "x real time", "target <= 40 ms at 30,000"], rows,
              ["The benchmark's foam (radii normal(1, 0.12), k_r 1, k_a 0.3, k_v 1, k_air 0.1, gravity "
               "(0, 0, -0.1)) poured into a closed 24-sided glass whose radius R lets it stand 2R high "
               "(foamlab/bench/sim.py glass_scene); frames: the first after one warm-up frame, and "
               "again after settling; 'x real time' = 40 ms / ms a frame."])


BOUND_SIZES = (10_000, 100_000)


def triad_gbs(n_bytes_per_array: int, repeats: int = 7) -> float:
    """The machine's streaming bandwidth, GB/s: ``a = b + s c`` (STREAM's triad, all threads) over
    arrays of ``n_bytes_per_array`` each, 24 bytes counted an element (two read, one written; the
    write-allocate read not counted, as STREAM does); the median of ``repeats`` timed runs."""
    from ..sim import limits

    n = max(1024, n_bytes_per_array // 8)
    a, b, c = np.zeros(n), np.ones(n), np.full(n, 2.0)
    limits.triad(a, b, c, 3.0)  # compiled, pages touched
    walls = []
    reps = max(1, int(2e8 // (24 * n)))  # at least ~0.2 GB a timed run
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(reps):
            limits.triad(a, b, c, 3.0)
        walls.append((time.perf_counter() - t0) / reps)
    return 24 * n / statistics.median(walls) / 1e9


def section_bound(rep: Report, repeats, sizes=BOUND_SIZES):
    """11: the bytes a step must move (foamlab.sim.limits.step_bytes: every pass counted, each
    array once a pass) against the machine's triad bandwidth measured here, in cache and from
    memory: each level's step as a multiple of that lower bound."""
    from ..sim import limits

    rows = []
    bw = {}
    for n in sizes:
        for level in LEVELS:
            res = time_simulator(foam_scene(n, level), repeats, _steps_for(n))
            sim = res.pop("sim")
            st = sim.stats
            s0, e0, i0, b0 = st["steps"] + st["rejected_steps"], st["evaluations"], \
                st["solver_iterations_total"], st["neighbour_rebuilds"]
            sim.advance(_steps_for(n) * (DT if level == "accurate" else sim.accuracy.dt))
            steps = max(st["steps"] + st["rejected_steps"] - s0, 1)
            evals = (st["evaluations"] - e0) / steps
            its = (st["solver_iterations_total"] - i0) / max(st["evaluations"] - e0, 1)
            builds = (st["neighbour_rebuilds"] - b0) / steps
            counts = limits.foam_counts(sim)  # one more evaluation: after the counts above
            model = limits.step_bytes(n=counts["n"], listed=counts["listed"], contacts=counts["contacts"],
                                      evaluations=evals, iterations=its, rebuilds=builds,
                                      objects=bool(counts["objects"]))
            total = sum(model.values())
            if n not in bw:
                ws = limits.working_set_bytes(counts["n"], counts["listed"])
                bw[n] = (triad_gbs(max(ws // 3, 1 << 16)), triad_gbs(256 << 20), ws)
            cache_gbs, mem_gbs, ws = bw[n]
            lb_cache = total / (cache_gbs * 1e9) * 1e3
            lb_mem = total / (mem_gbs * 1e9) * 1e3
            rows.append([n, level, res["ms_step"], total / 1e6, ws / 1e6, model["solver"] / total * 100, evals, its,
                         cache_gbs, lb_cache, res["ms_step"] / lb_cache, mem_gbs, lb_mem,
                         res["ms_step"] / lb_mem])
    rep.table("11. The limit: bytes a step must move against the measured bandwidth",
              ["N", "level", "ms/step", "MB a step", "working set MB", "solver %", "evaluations/step", "CG its/evaluation",
               "triad GB/s (working-set size)", "bound ms", "step / bound", "triad GB/s (256 MB arrays)",
               "bound ms", "step / bound"], rows,
              ["MB a step: foamlab.sim.limits.step_bytes, each array read or written once a pass (gathers "
               "from neighbours assumed in cache, writes without their write-allocate read: a lower "
               "bound), the neighbour build amortised over the steps between builds; the counts "
               "(contacts, listed pairs, evaluations, CG iterations) measured from the same run. "
               "Working set: the distinct bytes a step touches (limits.working_set_bytes). Bandwidth: the "
               "triad a = b + s c on all threads, once with three arrays that together are the working "
               "set's size (where the step's data live: caches at 10,000) and once "
               "with three 256 MB arrays (memory). bound = MB / bandwidth; step / bound = how far each "
               "level's step is from streaming its data at that rate."])


def _run_python(code: str, args=(), env=None, timeout=900):
    """Run ``code`` in a fresh interpreter (repository on the path); its last stdout line is JSON."""
    e = dict(os.environ)
    e["PYTHONPATH"] = REPO + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    e.update(env or {})
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                       text=True, env=e, timeout=timeout)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"subprocess failed ({p.returncode}): {tail}")
    return json.loads(p.stdout.strip().splitlines()[-1]), wall


def section_memory(rep: Report, n):
    """6: tracemalloc peak (numpy allocations) and the process's peak RSS, in a fresh process."""
    rows = []
    for level in ("balanced", "accurate"):
        try:
            m, _ = _run_python(_MEMORY_CODE, [n, level])
            rss = m["maxrss_kb"] / 1024
            rows.append([n, level, m["traced_peak"] / 2 ** 20, m["import_compile_rss_kb"] / 1024,
                         rss, _verdict(rss, 1024, True) if n >= 100_000 else "n/a"])
        except Exception as e:
            rows.append([n, level, "-", "-", "-", f"error: {e}"[:120]])
    rep.table(f"6. Peak memory at N = {n:,}",
              ["N", "level", "tracemalloc peak MiB", "RSS after import+compile MiB",
               "peak RSS MiB", "target <= 1 GB"],
              rows, ["tracemalloc sees allocations made from Python (numpy arrays created "
                     "outside numba); arrays numba allocates inside its kernels are only in the "
                     "RSS. Peak RSS (resource.getrusage ru_maxrss) includes the interpreter, "
                     "numpy, scipy, numba and LLVM."])


_COMPILE_CODE = r"""
import json, time
t0 = time.perf_counter()
import foamlab
from foamlab.bench.sim import foam_scene
t1 = time.perf_counter()
for level in ("draft", "balanced", "accurate"):
    foamlab.Simulator(foam_scene(200, level), seed=0).advance(0.02)
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_runs": t2 - t1}))
"""


def section_compile(rep: Report):
    """7: import + first small run of each level, with an empty numba cache and then cached."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="foamlab-numba-cache-") as cache:
        for label in ("cold (empty NUMBA_CACHE_DIR)", "cached (same folder)"):
            try:
                m, wall = _run_python(_COMPILE_CODE, env={"NUMBA_CACHE_DIR": cache})
                rows.append([label, m["import"], m["first_runs"], wall])
            except Exception as e:
                rows.append([label, "-", "-", f"error: {e}"[:120]])
    rep.table("7. Numba compile time (s)",
              ["cache", "import foamlab", "Simulator(200).advance(0.02) x 3 levels",
               "whole subprocess"], rows,
              ["Each row is a fresh interpreter; both use the same temporary cache folder."])


_LAMMPS_CODE = r"""
import json, math, os, sys, tempfile, time
import numpy as np
from lammps import lammps
from foamlab.bench.sim import foam_scene
n, steps, threads, every = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
dynamics = sys.argv[5]  # "inertial" (mass 1, viscous drag, nve) or "overdamped" (foamlab's)
st = foam_scene(n, "draft").initial_state()
p, r = st.positions, st.radii
# bin the radii into atom types; harmonic/cut: E = k (rc - d)^2, F = 2 k (rc - d) for d < rc;
# foamlab's repulsion k_r (1 - d/R) = (k_r / R)(R - d): k = k_r / (2 R), rc = R = r_i + r_j.
T = 16
edges = np.linspace(r.min(), r.max() + 1e-9, T + 1)
typ = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, T - 1)
centre = 0.5 * (edges[:-1] + edges[1:])
lo, hi = p.min(0) - 3, p.max(0) + 3
d = tempfile.mkdtemp()
with open(os.path.join(d, "foam.data"), "w") as f:
    f.write(f"foam\n\n{n} atoms\n{T} atom types\n\n")
    for a in range(3):
        f.write(f"{lo[a]} {hi[a]} {'xyz'[a]}lo {'xyz'[a]}hi\n")
    f.write("\nMasses\n\n" + "".join(f"{t + 1} 1.0\n" for t in range(T)))
    f.write("\nAtoms # atomic\n\n")
    f.write("".join(f"{i + 1} {typ[i] + 1} {p[i, 0]} {p[i, 1]} {p[i, 2]}\n" for i in range(n)))
log = os.path.join(d, "log.lammps")
args = ["-log", log, "-screen", "none", "-nocite"]
if threads > 1:
    args += ["-sf", "omp", "-pk", "omp", str(threads)]
lmp = lammps(cmdargs=args)
cmds = ["units lj", "atom_style atomic", "boundary s s s", f"read_data {os.path.join(d, 'foam.data')}",
        f"pair_style harmonic/cut"]
for a in range(T):
    for b in range(a, T):
        R = centre[a] + centre[b]
        cmds.append(f"pair_coeff {a + 1} {b + 1} {1.0 / (2 * R)} {R}")
# every: a neighbour build every step (check no), to time one build by difference
cmds += ["neighbor 0.3 bin", f"neigh_modify delay 0 every 1 check {'no' if every else 'yes'}",
         "timestep 0.01", "thermo 0"]
if dynamics == "overdamped":
    # massless bubbles, foamlab's model at k_v = 0: dx = dt F / gamma_t with gamma_t = k_air;
    # fix brownian with its noise off (rng none; the temperature then enters nothing)
    cmds += ["fix move all brownian 1.0 1 rng none gamma_t 0.1"]
else:
    cmds += ["fix damp all viscous 0.1", "fix move all nve"]
cmds += ["run 0"]
for c in cmds:
    lmp.command(c)
t0 = time.perf_counter()
lmp.command(f"run {steps}")
wall = time.perf_counter() - t0
ids = lmp.numpy.extract_atom("id")
x = np.empty((n, 3))
x[ids - 1] = lmp.numpy.extract_atom("x")[: len(ids)]
moved = float(np.sqrt(np.mean(np.sum((x - p) ** 2, axis=1))))  # RMS move from the packing
lmp.close()
builds = [int(l.split("=")[1]) for l in open(log) if l.startswith("Neighbor list builds")]
print(json.dumps({"ms_step": wall * 1e3 / steps, "builds": builds[-1] if builds else -1,
                  "moved": moved, "version": lmp.version()}))
"""


def _lammps_env():
    lib = os.path.join(sys.prefix, "lib")
    ld = os.environ.get("LD_LIBRARY_PATH", "")
    return {"LD_LIBRARY_PATH": lib + (os.pathsep + ld if ld else ""), "OMP_NUM_THREADS": "2"}


def section_lammps(rep: Report, sizes, repeats, enabled: bool):
    """8: LAMMPS (harmonic/cut repulsion, viscous damping) vs foamlab at k_v = 0, k_a = 0."""
    if not enabled:
        rep.text("8. LAMMPS: skipped (pass --lammps).\n")
        return
    try:
        _run_python("import json, lammps; print(json.dumps(1))", env=_lammps_env(), timeout=120)
    except Exception:
        rep.table("8. LAMMPS side by side", ["N", "LAMMPS"], [["-", "not installed"]],
                  ["The 'lammps' Python module does not import (try pip install 'lammps[mpi]'; "
                   "it is not a foamlab dependency)."])
        return
    rows, build_rows, od_rows = [], [], []
    same = LAMMPS_SAME
    for n in [s for s in sizes if s >= 10_000] or [max(sizes)]:
        steps = max(20, min(500, int(2_000_000 / n)))

        def lammps_run(threads, every=False, dynamics="inertial"):
            try:
                return _run_python(_LAMMPS_CODE, [n, steps, threads, int(every), dynamics],
                                   env=_lammps_env())[0]
            except Exception as e:
                rep.text(f"LAMMPS N={n} threads={threads} {dynamics}: {e}"[:200])
                return {"ms_step": float("nan"), "builds": -1, "moved": float("nan")}

        def foamlab_window(acc):
            # LAMMPS's window: from the packing (after the first step, as LAMMPS's timed run
            # starts after its setup run), the same simulated time, a fresh simulator each time
            scene = lammps_scene(n, acc)
            res = time_simulator(scene, 1, steps, warmup_s=DT, unit=DT)
            # (ms a step of the level's own, ms per 0.01 s simulated: the window's cost, builds)
            return (res["ms_step"], res["ms_step"] * res["steps"] / steps,
                    res["rebuilds"] * res["steps"], res["sim"])

        lam1 = lammps_run(1)["ms_step"]
        reps = {k: [] for k in ("lammps", "lammps_every", "od", "od_every", "same", "draft",
                                "balanced", "draft_dt", "balanced_dt", "fl_build")}
        builds = {"lammps": 0, "od": 0, "same": 0}
        moved = {"od": float("nan"), "same": float("nan")}
        start = lammps_scene(n).initial_state().positions
        for _ in range(max(3, min(repeats, 5))):  # interleaved: each ratio from one machine state
            r = lammps_run(2)
            reps["lammps"].append(r["ms_step"])
            builds["lammps"] = r["builds"]
            reps["lammps_every"].append(lammps_run(2, every=True)["ms_step"])
            r = lammps_run(2, dynamics="overdamped")
            reps["od"].append(r["ms_step"])
            builds["od"], moved["od"] = r["builds"], r["moved"]
            reps["od_every"].append(lammps_run(2, every=True, dynamics="overdamped")["ms_step"])
            for name, acc in (("same", same), ("draft", "draft"), ("balanced", "balanced")):
                ms, per_dt, nb_, sim = foamlab_window(acc)
                reps[name].append(ms)
                if name != "same":  # the same step is 0.01 s: its ms a step is the window's
                    reps[name + "_dt"].append(per_dt)
                if name == "same":
                    builds["same"] = nb_
                    reps["fl_build"].append(_build_ms(sim))
                    end = sim.state.positions
                    moved["same"] = float(np.sqrt(np.mean(np.sum((end - start) ** 2, axis=1))))
        med = {k: statistics.median(v) for k, v in reps.items()}
        per = builds["same"] / steps
        fl_free = med["same"] - per * med["fl_build"]  # a foamlab step without builds

        def apart(window, every, nb):
            """(one LAMMPS build, a LAMMPS step without builds), by difference: the every-step
            run holds ``steps`` builds, the other ``nb``."""
            nb = max(nb, 0)
            build = (med[every] - med[window]) * steps / max(steps - nb, 1)
            return build, med[window] - nb / steps * build

        lam_build, lam_free = apart("lammps", "lammps_every", builds["lammps"])
        od_build, od_free = apart("od", "od_every", builds["od"])

        def ratio(k, base):
            return statistics.median(a / b for a, b in zip(reps[k], reps[base]))

        rows.append([n, lam1, med["lammps"], med["same"], med["draft"], med["balanced"],
                     ratio("same", "lammps"), ratio("draft", "lammps"),
                     f"{builds['lammps']} / {builds['same']}"])
        build_rows.append([n, lam_free, fl_free, fl_free / lam_free, lam_build,
                           med["fl_build"], med["fl_build"] / lam_build,
                           med["same"] / (lam_free + per * lam_build)])
        od_rows.append([n, med["od"], med["same"], ratio("same", "od"), ratio("draft_dt", "od"),
                        ratio("balanced_dt", "od"),
                        f"{builds['od']} / {builds['same']}",
                        f"{moved['od']:.4g} / {moved['same']:.4g}", od_free, fl_free,
                        fl_free / od_free, od_build, med["fl_build"] / od_build])
    rep.table("8. LAMMPS side by side (repulsion + drag only)",
              ["N", "LAMMPS 1 thread ms/step", "LAMMPS 2 OpenMP ms/step",
               "foamlab same step ms/step", "foamlab draft ms/step",
               "foamlab balanced ms/step", "same step / LAMMPS 2 threads",
               "draft / LAMMPS 2 threads", "neighbour builds in the window (LAMMPS / foamlab)"],
              rows, ["LAMMPS: pair_style harmonic/cut (radii in 16 type bins), neighbour skin 0.3, "
                     "fix viscous 0.1 + fix nve (mass 1), dt 0.01, shrink-wrapped box. foamlab: "
                     "k_a = 0, k_v = 0, no objects, no gravity (repulsion and air drag). LAMMPS "
                     "has no velocity solve. foamlab 'same step': explicit Euler, dt 0.01, skin 0.3 "
                     "(LAMMPS's settings); draft and balanced as their levels are. Each figure "
                     "covers the same simulated time from the packing (its steps x 0.01 s, a fresh "
                     "run each time); LAMMPS and foamlab runs alternate, ratios are medians of the "
                     "per-repeat ratios. The windows do not hold the same work: LAMMPS's atoms start "
                     "from rest and barely move, foamlab's massless bubbles move at once at F / k_air "
                     "and need neighbour builds; the next table separates the two costs, and 8c "
                     "runs LAMMPS with foamlab's own (massless) dynamics."])
    rep.table("8b. The step and the neighbour build, separately (2 threads each)",
              ["N", "LAMMPS step without builds ms", "foamlab same step without builds ms",
               "step: foamlab / LAMMPS (issue 14: <= 1)", "LAMMPS one build ms",
               "foamlab one build ms", "build: foamlab / LAMMPS",
               "the window at foamlab's build count: foamlab / LAMMPS"],
              build_rows, ["LAMMPS's build: from its ms/step with a build every step (neigh_modify "
                           "check no) and its ms/step with its own builds. foamlab's: "
                           "NeighbourList.build (half list, uniform grid) on the window's last "
                           "positions, median of 5. Each step without builds: the window's ms/step "
                           "less its builds' share. Last column: foamlab's window against LAMMPS's "
                           "step plus foamlab's number of builds at LAMMPS's build cost."])
    rep.table("8c. LAMMPS with foamlab's dynamics: massless bubbles (fix brownian, noise off)",
              ["N", "LAMMPS 2 OpenMP ms/step", "foamlab same step ms/step",
               "window: foamlab / LAMMPS (issue 14: <= 1)", "draft window / LAMMPS",
               "balanced window / LAMMPS",
               "neighbour builds (LAMMPS / foamlab)", "RMS move from the packing (LAMMPS / foamlab)",
               "LAMMPS step without builds ms", "foamlab same step without builds ms",
               "step: foamlab / LAMMPS (issue 14: <= 1)", "LAMMPS one build ms",
               "build: foamlab / LAMMPS"],
              od_rows, ["LAMMPS as in 8 but integrated as foamlab's model is at k_v = 0: fix "
                        "brownian 1.0 1 rng none gamma_t 0.1, LAMMPS's overdamped integrator with "
                        "its noise turned off, which moves each atom by dt F / gamma_t (gamma_t = "
                        "k_air) as foamlab's explicit Euler does; no mass, no velocity Verlet. Both "
                        "windows now hold the same motion (the RMS move; the forces differ only by "
                        "LAMMPS's binned radii) and about the same builds. fix brownian has no "
                        "OpenMP version: its O(N) update runs on one thread, the pair forces on "
                        "two. Step and build apart as in 8b, from LAMMPS's own every-step run. "
                        "The draft and balanced windows: the same simulated time at those levels' "
                        "own steps (and their own accuracy, not that of LAMMPS's explicit Euler "
                        "at dt 0.01)."])


def _build_ms(sim, repeats: int = 5) -> float:
    """Median wall time (ms) of a fresh build of ``sim``'s neighbour list at its positions."""
    nl = sim._nl
    pos, rad = sim._pos, sim._rad
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        nl.build(pos, rad)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls) * 1e3


def section_order(rep: Report, sizes, repeats):
    """9: a foam handed over in random order, with and without the simulator's spatial order."""
    from .. import FoamState, Simulator
    from ..sim import simulator as simmod

    n = max(sizes)
    if n < simmod.REORDER_MIN:
        rep.text(f"9. Bubble order: skipped (N = {n:,} is below the reordering threshold).\n")
        return
    scene = foam_scene(n, "balanced")
    st = scene.initial_state()
    perm = np.random.default_rng(1).permutation(n)
    shuffled = FoamState(st.positions[perm].copy(), st.radii[perm].copy())
    rows = []
    saved = simmod.REORDER_MIN
    try:
        for label, state, minimum in (("spatial (the packing's own)", None, saved),
                                      ("random", shuffled, 10 ** 12),
                                      ("random", shuffled, saved)):
            simmod.REORDER_MIN = minimum
            res = time_simulator(scene, repeats, _steps_for(n), state=state)
            rows.append([label, "on" if minimum == saved else "off", res["ms_step"],
                         res["sim"].stats["reorders"]])
            res.pop("sim")
    finally:
        simmod.REORDER_MIN = saved
    base = rows[0][2]
    for r in rows:
        r.insert(3, r[2] / base)
    rep.table(f"9. Bubble order at N = {n:,}, balanced",
              ["order handed over", "spatial reordering", "ms/step", "vs spatial", "reorders"],
              rows, ["The simulator keeps its arrays in the order of the neighbour grid's cells "
                     f"(above {saved:,} bubbles, renewed every {simmod.REORDER_EVERY} rebuilds); "
                     "sim.state keeps the caller's order."])


# --------------------------------------------------------------------------------------- CLI

def parse_sizes(text: str, prog: str = "") -> tuple:
    """``--sizes``: comma-separated bubble counts, each 2 to 5,000,000 (UsageError naming it)."""
    try:
        sizes = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise UsageError(f"--sizes: expected comma-separated integers, got {text!r}", prog) from None
    if not sizes or any(s < 2 or s > 5_000_000 for s in sizes):
        raise UsageError(f"--sizes: each size must be between 2 and 5,000,000, got {text!r}", prog)
    return sizes


def _parse(argv):
    ap = Parser(prog="foamlab bench sim", description="Time the simulation (see module doc).")
    ap.add_argument("--quick", action="store_true", help="N = 1,000 and 10,000 only, 3 repeats")
    ap.add_argument("--sizes", help="comma-separated bubble counts (default 1000,...,100000)")
    ap.add_argument("--repeats", type=int, help="timed repeats per figure (default 5; quick 3)")
    ap.add_argument("--lammps", action="store_true", help="time LAMMPS side by side if installed")
    ap.add_argument("--markdown", metavar="FILE", help="also write the tables to FILE (atomically)")
    ap.add_argument("--presets", metavar="DIR", help="preset folder (default: the repository's)")
    ap.add_argument("--skip", default="", help="comma-separated sections to skip (1-11)")
    a = ap.parse_args(argv)
    if a.sizes is not None:
        sizes = parse_sizes(a.sizes)
    else:
        sizes = QUICK_SIZES if a.quick else FULL_SIZES
    a.sizes = tuple(sorted(set(sizes)))
    if a.repeats is None:
        a.repeats = 3 if a.quick else 5
    if not 1 <= a.repeats <= 1000:
        raise UsageError(f"--repeats: must be between 1 and 1000, got {a.repeats}")
    if a.markdown:
        check_writable_file(a.markdown, "--markdown")
    if a.presets and not os.path.isdir(a.presets):
        raise UsageError(f"--presets: {a.presets} is not a folder")
    try:
        a.skip = {int(s) for s in a.skip.split(",") if s.strip()}
    except ValueError:
        raise UsageError(f"--skip: expected section numbers 1-11, got {a.skip!r}") from None
    if not a.skip <= set(range(1, 12)):
        raise UsageError(f"--skip: expected section numbers 1-11, got {sorted(a.skip)}")
    if {2, 3} - a.skip and 1 in a.skip:
        raise UsageError("--skip: sections 2 and 3 need section 1")
    return a


def run(argv: list[str]) -> int:
    """``foamlab bench sim [--quick] [--sizes ...] [--repeats R] [--lammps] [--markdown FILE]``."""
    try:
        a = _parse(list(argv))
    except UsageError as e:
        print(f"foamlab bench sim: {e}", file=sys.stderr)
        return 2
    except SystemExit as e:  # --help
        return int(e.code or 0)

    import numba
    import numpy

    import foamlab

    rep = Report(a.markdown)
    load = os.getloadavg()
    rep.text(f"# foamlab bench sim ({time.strftime('%Y-%m-%d %H:%M')})\n")
    rep.text(f"foamlab {foamlab.__version__}, numpy {numpy.__version__}, numba {numba.__version__}"
             f" ({numba.get_num_threads()} threads), {os.cpu_count()} CPUs; load average at "
             f"start {load[0]:.2f}. Sizes {', '.join(f'{s:,}' for s in a.sizes)}; "
             f"{a.repeats} repeats.\n")
    try:
        prime_kernels()  # compile (or load) everything once before any timing
        foamlab.Simulator(foam_scene(200, MATCHED)).advance(0.02)
        results = section_steps(rep, a.sizes, a.repeats) if 1 not in a.skip else {}
        if 2 not in a.skip:
            section_reference(rep, a.sizes, a.repeats)
            if EFFECTS_N in a.sizes:
                section_equal_accuracy(rep, EFFECTS_N, a.repeats, "relaxed")
                section_equal_accuracy(rep, EFFECTS_N, a.repeats, "fresh")
        if 3 not in a.skip:
            section_scaling(rep, a.sizes, results)
        if 4 not in a.skip:
            section_effects(rep, a.repeats)
        if 5 not in a.skip:
            section_presets(rep, a.repeats, a.presets)
        if 6 not in a.skip:
            section_memory(rep, 100_000)
        if 7 not in a.skip:
            section_compile(rep)
        if 8 not in a.skip:
            section_lammps(rep, a.sizes, a.repeats, a.lammps)
        if 9 not in a.skip:
            section_order(rep, a.sizes, a.repeats)
        if 10 not in a.skip:
            section_large(rep, a.repeats, tuple(n for n in LARGE_SIZES if n <= max(a.sizes)) or (max(a.sizes),))
        if 11 not in a.skip:
            section_bound(rep, a.repeats, tuple(n for n in BOUND_SIZES if n <= max(a.sizes)) or (max(a.sizes),))
    except KeyboardInterrupt:
        print("foamlab bench sim: interrupted", file=sys.stderr)
        rep.save()
        return 130
    load = os.getloadavg()
    rep.text(f"Load average at the end {load[0]:.2f} (other work on the machine skews the times).")
    rep.save()
    return 0
