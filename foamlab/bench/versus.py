"""``python -m foamlab bench versus REV``: this checkout's simulator against a git revision's, in one
process, stepping in turn.

On a shared, noisy machine the same step can take 1.3 ms one minute and 2.1 ms the next (2-thread
code suffers more from a busy neighbour than a serial baseline), so two runs of ``bench sim`` minutes
apart cannot show a 10 % change. Here the revision's ``foamlab`` package is copied out of git
(``git archive``) as a package of another name (``foamlab_rev``: the package imports itself
relatively), both are imported into this process, and a simulator of each steps the same scene in
turn: a turn is ``steps`` of the level's own steps of one, then of the other (the order alternating
between turns). The ratio is the median over the turns of this checkout's ms a step over the
revision's, so a change in the machine's load within the run weighs on both sides alike.

Scenes: ``bench sim``'s foam (``foam_scene``: a box of packing fraction 0.7, every effect on) at
each size and level, with ``--glass`` section 10's foam in a 24-sided glass (26 surfaces) and with
``--lammps`` section 8's foam at its "same step" (repulsion and drag at LAMMPS's settings), each
side's built by its own ``foamlab.bench.sim`` (a revision reads the scene files of its time only).
Both start from the packing the scene gives; the table also gives how far apart their bubbles are
at the end (0 when the two revisions compute the same numbers on the same scene; where a revision
defined the bench's foam differently, the distance says so).
"""

from __future__ import annotations

import importlib
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time

import numpy as np

from ..cliutil import Parser, UsageError
from . import REPO
from .sim import (
    LAMMPS_SAME,
    LEVELS,
    Report,
    foam_scene,
    glass_scene,
    lammps_scene,
    parse_sizes,
    repeat_unit,
    timed_advance,
)

PACKAGE = "foamlab_rev"


def checkout_package(rev: str, folder: str, repo: str = REPO) -> str:
    """Copy revision ``rev``'s ``foamlab`` package into ``folder/foamlab_rev``; returns the full
    commit. Raises UsageError naming ``REV`` when git cannot resolve it."""
    try:
        full = subprocess.run(["git", "-C", repo, "rev-parse", "--verify", f"{rev}^{{commit}}"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        raise UsageError(f"REV: not a commit of the git checkout at {repo}: {rev!r}") from None
    tar_path = os.path.join(folder, "rev.tar")
    with open(tar_path, "wb") as f:
        subprocess.run(["git", "-C", repo, "archive", "--format=tar", full, "foamlab"], stdout=f,
                       check=True)
    with tarfile.open(tar_path) as t:
        t.extractall(folder, filter="data")
    os.remove(tar_path)
    os.rename(os.path.join(folder, "foamlab"), os.path.join(folder, PACKAGE))
    return full


def _import_rev(folder: str):
    """The revision's Simulator class and its bench module, imported from ``folder``."""
    if folder not in sys.path:
        sys.path.insert(0, folder)
    sim = importlib.import_module(f"{PACKAGE}.sim.simulator")
    bench = importlib.import_module(f"{PACKAGE}.bench.sim")
    return sim.Simulator, bench


def _rev_scene(rev, rev_bench, what, n, level):
    """The scene as the revision's own bench builds it (an older revision may not read this
    checkout's scene files); UsageError naming REV where it cannot."""
    try:
        if what == "glass":
            return rev_bench.glass_scene(n)
        if what == "lammps":  # a revision before lammps_scene: the same scene from foam_scene
            if hasattr(rev_bench, "lammps_scene"):
                return rev_bench.lammps_scene(n)
            return rev_bench.foam_scene(n, LAMMPS_SAME, k_a=0.0, k_v=0.0, objects=False,
                                         gravity=(0.0, 0.0, 0.0))
        return rev_bench.foam_scene(n, level)
    except Exception as e:  # noqa: BLE001 - any failure of the other code is the revision's
        raise UsageError(f"REV: {rev}'s bench cannot build the {what} scene ({type(e).__name__}: "
                         f"{e})") from None


def _pair(scene, rev_scene, rev_sim_cls, warmup_s):
    """This checkout's simulator and the revision's on their scenes, from the same state, warmed
    up."""
    from .. import Simulator

    here = Simulator(scene, seed=0)
    there = rev_sim_cls(rev_scene, seed=0)
    here.advance(warmup_s)
    there.advance(warmup_s)
    return here, there


def _turns(here, there, steps: int, turns: int):
    """ms a step of each, turn by turn (the order alternating)."""
    seconds = steps * repeat_unit(here)
    ms = {"here": [], "there": []}
    for k in range(turns):
        order = (("here", here), ("there", there)) if k % 2 == 0 else (("there", there), ("here", here))
        for name, sim in order:
            wall, done, _ = timed_advance(sim, seconds)
            ms[name].append(wall * 1e3 / max(done, 1))
    return ms["here"], ms["there"]


def compare(rev: str, sizes=(10_000,), levels=LEVELS, turns: int = 21, glass: bool = False,
            rep: Report | None = None, lammps: bool = False) -> list[dict]:
    """Time this checkout against ``rev`` (module docstring); returns one dict a scene (``what``,
    ``n``, ``level``, ``rev_ms``, ``ms``, ``ratio``, ``apart`` = the largest distance between the
    two runs' bubbles at the end, over the mean radius)."""
    folder = tempfile.mkdtemp(prefix="foamlab-versus-")
    try:
        full = checkout_package(rev, folder)
        rev_sim, rev_bench = _import_rev(folder)
        cases = [("foam", n, level, foam_scene(n, level)) for n in sizes for level in levels]
        if glass:
            cases += [("glass", n, "balanced", glass_scene(n)) for n in sizes]
        if lammps:
            cases += [("lammps", n, "same step", lammps_scene(n)) for n in sizes]
        rows = []
        for what, n, level, scene in cases:
            here, there = _pair(scene, _rev_scene(rev, rev_bench, what, n, level), rev_sim, 0.05)
            steps = max(3, min(20, int(200_000 / n)))
            a, b = _turns(here, there, steps, turns)
            ratio = statistics.median(x / y for x, y in zip(a, b))
            p, q = here.state, there.state
            apart = float(np.max(np.linalg.norm(p.positions - q.positions, axis=1)) / np.mean(p.radii)) \
                if len(p.radii) == len(q.radii) else float("nan")
            rows.append({"what": what, "n": n, "level": level, "rev_ms": statistics.median(b),
                         "ms": statistics.median(a), "ratio": ratio, "apart": apart})
        if rep is not None:
            rep.table(f"This checkout against {rev} ({full[:10]}), stepping in turn",
                      ["scene", "N", "level", f"{rev} ms/step", "this checkout ms/step",
                       "ratio (median of turns)", "bubbles apart at the end (r)"],
                      [[r["what"], r["n"], r["level"], r["rev_ms"], r["ms"], r["ratio"], r["apart"]]
                       for r in rows],
                      [(f"{turns} turns; a turn is max(3, min(20, 200,000 / N)) of the level's own "
                        "steps of each simulator, the order alternating; ratio < 1: this checkout "
                        "is faster. Each starts from its scene's packing and steps 0.05 s before the "
                        "turns.")])
        return rows
    finally:
        for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
            del sys.modules[name]
        if folder in sys.path:
            sys.path.remove(folder)
        shutil.rmtree(folder, ignore_errors=True)


def run(argv: list[str]) -> int:
    ap = Parser(prog="foamlab bench versus", description="This checkout's simulator against a git "
                "revision's, in one process (see module doc).")
    ap.add_argument("rev", metavar="REV", help="a git revision of this checkout, e.g. HEAD~3")
    ap.add_argument("--sizes", default="10000", help="comma-separated bubble counts (default 10000)")
    ap.add_argument("--levels", default=",".join(LEVELS), help="comma-separated accuracy levels")
    ap.add_argument("--turns", type=int, default=21, help="turns of each (default 21)")
    ap.add_argument("--glass", action="store_true", help="also section 10's foam in a glass")
    ap.add_argument("--lammps", action="store_true", help="also section 8's foam at its same step "
                    "(repulsion and drag, LAMMPS's settings)")
    ap.add_argument("--markdown", metavar="FILE", help="also write the table to FILE (atomically)")
    a = ap.parse_args(argv)
    sizes = parse_sizes(a.sizes, ap.prog)
    levels = tuple(s.strip() for s in a.levels.split(",") if s.strip())
    if not levels or any(lv not in LEVELS for lv in levels):
        raise UsageError(f"--levels: each must be one of {', '.join(LEVELS)}, got {a.levels!r}", ap.prog)
    if a.turns < 1:
        raise UsageError(f"--turns: must be at least 1, got {a.turns}", ap.prog)
    rep = Report(a.markdown)
    rep.text(f"# foamlab bench versus {a.rev} ({time.strftime('%Y-%m-%d %H:%M')})\n")
    rep.text(f"load average at start {os.getloadavg()[0]:.2f}\n")
    compare(a.rev, sizes, levels, a.turns, a.glass, rep, a.lammps)
    rep.text(f"load average at the end {os.getloadavg()[0]:.2f}\n")
    rep.save()
    return 0
