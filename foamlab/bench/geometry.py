"""``python -m foamlab bench geometry [--quick] [--markdown FILE]``: what the exact film geometry
(:func:`foamlab.geometry.foam_films`) and its mesh cost, against the number of bubbles.

Each foam is the simulation benchmark's packing (``foamlab.bench.sim.foam_scene``: radii 1 +- 0.12,
packing fraction 0.7 in a box container) relaxed for 0.2 s of simulated time, so its contacts are
those of a foam rather than of random points. Times are medians of repeats in this process; the
growth column is the time a bubble relative to the smallest foam's.
"""

from __future__ import annotations

import argparse
import statistics
import time

FULL_SIZES = (300, 1_000, 3_000, 10_000)
QUICK_SIZES = (300, 1_000)


def _median_time(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def measure(sizes, repeats=3, mesh=True):
    """Rows (n, films, seconds for foam_films, seconds for mesh(), faces)."""
    import foamlab
    from foamlab.geometry import foam_films

    from .sim import foam_scene

    rows = []
    for n in sizes:
        scene = foam_scene(n)
        sim = foamlab.Simulator(scene, seed=0)
        sim.advance(0.2)
        state = sim.state
        foam_films(state, scene)  # warm: imports and the mesh kernel's compile below
        t_f, films = _median_time(lambda: foam_films(state, scene), repeats)
        t_m, faces = float("nan"), 0
        if mesh:
            films.mesh(resolution=8)
            t_m, m = _median_time(lambda: films.mesh(), max(1, repeats - 1))
            faces = len(m.faces)
        rows.append((n, len(films.pairs), t_f, t_m, faces))
    return rows


def run(argv: list[str]) -> int:
    from .sim import Report

    p = argparse.ArgumentParser(prog="foamlab bench geometry",
                                description="Time the exact film geometry and its mesh.")
    p.add_argument("--quick", action="store_true", help=f"sizes {QUICK_SIZES} instead of {FULL_SIZES}")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--markdown", metavar="FILE", help="also write the table as markdown")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be >= 1")
    if a.markdown:
        from ..cliutil import UsageError, check_writable_file

        try:
            check_writable_file(a.markdown, "--markdown")
        except UsageError as e:
            p.error(str(e))
    rows = measure(QUICK_SIZES if a.quick else FULL_SIZES, a.repeats)
    rep = Report(a.markdown)
    base = rows[0][2] / rows[0][0]
    rep.table("foam_films(state, scene) and .mesh() (default resolution 32)",
              ["bubbles", "films", "foam_films s", "us a bubble", "x the smallest's", "mesh s", "faces"],
              [[n, m, f"{tf:.3f}", f"{tf / n * 1e6:.0f}", f"{tf / n / base:.2f}", f"{tm:.2f}", faces]
               for n, m, tf, tm, faces in rows],
              ["medians of the repeats; the foam: bench sim's packing relaxed for 0.2 s"])
    rep.save()
    return 0
