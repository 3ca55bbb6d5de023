"""``python -m foamlab bench soak``: a long run of ``slide-3000`` with rupture and a source (§4.5).

Runs ``--steps`` accepted steps (default 100,000) of ``presets/slide-3000.json`` with a rupture rate
``--rupture`` (per bubble per second) and a source of ``--source`` bubbles per second, frame by frame
(``advance(1 / frame_rate)``, as the app does), and prints a table over time of

- the resident memory (RSS, from ``/proc/self/statm``): it should stay flat;
- the bubble count against the count the rates predict (§4.5, docs/model.md): with rupture rate
  ``a`` and source rate ``S`` the mean is ``E N(t) = S/a + (N0 - S/a) e^(-a t)`` and the variance
  ``N0 p (1 - p) + (S/a)(1 - p)`` with ``p = e^(-a t)`` (binomial survival of the first bubbles plus a
  Poisson number of survivors of the births); the table gives the z-score;
- the wall time per step (median over the frames of each window): it should not grow.

Nothing is asserted; the verdicts at the end compare the last window with the first (after a
warm-up window that includes numba compilation). Not part of CI.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time

from ..cliutil import Parser, UsageError
from ..scene import Scene
from . import REPO


def rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError):  # pragma: no cover - not Linux
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def expected_count(n0: float, source: float, rupture: float, t: float) -> tuple[float, float]:
    """Mean and standard deviation of the bubble count at time ``t`` (§4.5 birth-death process)."""
    if rupture <= 0:
        return n0 + source * t, math.sqrt(source * t)
    p = math.exp(-rupture * t)
    inf = source / rupture
    return inf + (n0 - inf) * p, math.sqrt(n0 * p * (1 - p) + inf * (1 - p))


def soak_scene(rupture: float, source: float, accuracy: str) -> Scene:
    d = Scene.load(os.path.join(REPO, "presets", "slide-3000.json")).to_dict()
    d["foam"]["rupture_rate"] = rupture
    d["foam"]["sources"] = [{"rate": source, "box": [[-24.0, -8.0, 6.0], [-6.0, 8.0, 8.0]],
                             "radius_mean": 0.5, "radius_std": 0.08, "radius_min": 0.3,
                             "radius_max": 0.7}]
    d["accuracy"] = accuracy
    d["name"] = "slide-3000-soak"
    return Scene.from_dict(d)


def _parse(argv):
    ap = Parser(prog="foamlab bench soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000, help="accepted steps (default 100000)")
    ap.add_argument("--quick", action="store_true", help="2,000 steps (a smoke run)")
    ap.add_argument("--rupture", type=float, default=0.01, help="rupture rate /s (default 0.01)")
    ap.add_argument("--source", type=float, default=20.0, help="source rate /s (default 20)")
    ap.add_argument("--accuracy", default="balanced", choices=["draft", "balanced", "accurate"])
    ap.add_argument("--rows", type=int, default=10, help="table rows (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.quick:
        a.steps = min(a.steps, 2_000)
    if a.steps < 1 or a.rows < 2 or a.rupture < 0 or a.source < 0:
        raise UsageError("foamlab bench soak: --steps >= 1, --rows >= 2, rates >= 0")
    return a


def run(argv: list[str]) -> int:
    """``foamlab bench soak [--steps N] [--quick] [--rupture A] [--source S] [--accuracy L]``."""
    try:
        a = _parse(argv)
    except UsageError as e:
        print(e.line(), file=sys.stderr)
        return 2
    from .. import Simulator

    scene = soak_scene(a.rupture, a.source, a.accuracy)
    load0 = os.getloadavg()
    print(f"foamlab bench soak: {a.steps:,} steps of slide-3000 at {a.accuracy}, rupture "
          f"{a.rupture:g}/s, source {a.source:g}/s (steady state {a.source / a.rupture if a.rupture else math.inf:,.0f}); "
          f"load average at start {load0[0]:.2f}, {os.cpu_count()} CPUs", flush=True)
    sim = Simulator(scene, seed=a.seed)
    n0 = len(sim.state.radii)
    frame = 1.0 / scene.frame_rate
    window = max(1, a.steps // a.rows)
    rows, ms = [], []
    next_row = window
    t_start = time.perf_counter()
    st = sim.stats
    hdr = (f"{'steps':>8} {'sim s':>8} {'count':>6} {'expected':>9} {'z':>6} {'ruptured':>8} "
           f"{'born':>7} {'RSS MB':>7} {'ms/step':>8} {'rejected':>8}")
    print(hdr, flush=True)
    while st["steps"] < a.steps:
        s0 = st["steps"]
        t0 = time.perf_counter()
        sim.advance(frame)
        k = st["steps"] - s0
        ms.append((time.perf_counter() - t0) * 1e3 / max(k, 1))
        if st["steps"] >= next_row or st["steps"] >= a.steps:
            t = sim.time
            mean, sd = expected_count(n0, a.source, a.rupture, t)
            n = st["count"]
            row = {"steps": st["steps"], "t": t, "count": n, "expected": mean,
                   "z": (n - mean) / sd if sd > 0 else 0.0, "ruptured": st["ruptured"],
                   "born": st["born"], "rss": rss_mb(), "ms": statistics.median(ms),
                   "rejected": st["rejected_steps"]}
            rows.append(row)
            ms = []
            print(f"{row['steps']:>8,} {t:>8.1f} {n:>6,} {mean:>9.1f} {row['z']:>6.2f} "
                  f"{row['ruptured']:>8,} {row['born']:>7,} {row['rss']:>7.1f} {row['ms']:>8.2f} "
                  f"{row['rejected']:>8,}", flush=True)
            while next_row <= st["steps"]:
                next_row += window
    wall = time.perf_counter() - t_start
    load1 = os.getloadavg()
    base = rows[1] if len(rows) > 2 else rows[0]  # first window includes compilation
    last = rows[-1]
    zmax = max(abs(r["z"]) for r in rows)
    print(f"\n{a.steps:,} steps in {wall:.0f} s ({sim.time:.1f} s simulated); "
          f"load average at the end {load1[0]:.2f}")
    print(f"memory: RSS {base['rss']:.1f} MB after window 2 -> {last['rss']:.1f} MB at the end "
          f"({last['rss'] - base['rss']:+.1f} MB)")
    print(f"count: {last['count']:,} vs expected {last['expected']:.1f}; largest |z| over the "
          f"table {zmax:.2f} (|z| < 3 expected for a correct birth-death process)")
    print(f"speed: {base['ms']:.2f} ms/step in window 2 -> {last['ms']:.2f} in the last "
          f"(ratio {last['ms'] / base['ms']:.2f}; count ratio {last['count'] / max(base['count'], 1):.2f})")
    return 0
