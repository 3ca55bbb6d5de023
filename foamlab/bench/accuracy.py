"""``python -m foamlab bench accuracy``: what accuracy costs in time, for the simulator and renderer.

Simulation study (§4.4 time integration of the massless velocities, §4.1-§4.3 forces): fixed scenes
(``slide``, a dense jammed block in a box container, the ``dry`` cluster) are advanced for a fixed
simulated time with

- every integrator (``euler``, ``heun`` over step sizes ``dt``; ``rk23``, ``rk45`` over tolerances),
- every velocity solver setting (Jacobi sweeps, CG and Chebyshev tolerances) at one fixed integrator,
- several neighbour skins (the skin changes only the cost: the contacts found are exact),
- the three named levels as they ship,

and each run's wall time (median over repeats, after a warm-up that compiles every kernel) is set
against its error from a *reference run*: ``rk45`` at a very tight tolerance with CG to 1e-12. The
reference is shown to have converged by running it again at a ten times looser tolerance: the RMS
difference of the two bounds the looser one's error, and the study's errors lie well above it.

Errors (all at the end of the run): RMS position error over the bubbles (matched by id) as a fraction
of the mean radius; and physical ones, each computed with ``foamlab.sim.reference`` (plain numpy,
docs/model.md): the relative residual ``|n b - A v| / |n b|`` of the velocities the run's own solver
gives at its final positions (§4.4), the mean overlap ``1 - d/R`` over touching pairs (§4.1) and the
mean contact number ``|NB_i|``, each reported as the value and its difference from the reference's.

To isolate the integrator, the sweeps set ``max_move`` to 1 (its largest allowed value) and ``cfl`` to
0 (fixed steps are exactly ``dt``); the named levels keep their own settings.

Stiffness study (issue 15: a stiffer foam needs smaller steps): the ``slide`` and ``dry`` presets
with their attraction ``k_a / k_r`` varied (the cohesion that lets a heap stand, foamlab/rheology.py)
and ``slide`` as it was before it became a cohesive heap; for each variant a reference of its own and
the three named levels: steps a frame over the first ``stiff_frames_s`` seconds, wall time a frame,
and the error at the end of the study's time against that reference.

Render study (§5): samples per pixel and image size against a many-sample reference at the largest
size; a smaller image is compared after pixel replication to the reference size, so its error also
holds what the lower resolution loses.

Outputs (``--out DIR``, default ``docs/``), each written atomically: ``accuracy.csv`` (one row per
run), ``accuracy-stiffness.csv`` (the stiffness study's rows), ``accuracy.md`` (tables, measured
convergence orders, the explanation), and, when matplotlib imports (``pip install foamlab[chart]``),
``img/accuracy.png`` and ``img/accuracy-render.png`` (log-log error against wall time, one line per
method, the Pareto front marked).
"""

from __future__ import annotations

import csv
import io
import math
import os
import statistics
import sys
import tempfile
import time

import numpy as np

from ..cliutil import Parser, UsageError, check_writable_folder
from ..scene import Scene
from ..sim.integrators import ADAPTIVE, INTEGRATORS, ORDER
from . import REPO

# Sweeps leave the integrator alone: largest move cap, no CFL shortening, exact-ish velocities.
BASE = {"level": "accurate", "solver": "cg", "solver_tol": 1e-12, "cg_max_iter": 100_000,
        "skin": 0.6, "max_move": 1.0, "cfl": 0.0, "jacobi_sweeps": 20}
TEXTBOOK = {name: ORDER[name] for name in INTEGRATORS}  # each method's order

FULL = dict(
    seconds=0.3, repeats=3,
    dts=(0.02, 0.01, 0.005, 0.0025, 0.00125, 0.000625),
    tols=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
    sweeps=(1, 2, 4, 8, 16, 32), cg_tols=(1e-1, 1e-2, 1e-3, 1e-4, 1e-6),
    skins=(0.1, 0.3, 0.6, 1.0, 2.0),
    ref_tol=1e-8, check_tol=1e-7,
    render_sizes=((96, 72), (192, 144), (384, 288)), render_spp=(1, 2, 4, 8, 16, 32),
    render_ref_spp=256,
    stiff_tol=1e-7, stiff_check_tol=1e-6, stiff_frames_s=2.0,
)
QUICK = dict(
    seconds=0.1, repeats=1,
    dts=(0.02, 0.01, 0.005, 0.0025),
    tols=(1e-2, 1e-3, 1e-4),
    sweeps=(1, 4, 16), cg_tols=(1e-1, 1e-3, 1e-6),
    skins=(0.2, 0.6, 1.5),
    ref_tol=1e-6, check_tol=1e-5,
    render_sizes=((96, 72), (192, 144)), render_spp=(1, 4, 16),
    render_ref_spp=64,
    stiff_tol=1e-5, stiff_check_tol=1e-4, stiff_frames_s=0.4,
)
SOLVER_STEP = {"integrator": "heun", "dt": 0.0025}  # the integrator under the solver/skin sweeps


# ------------------------------------------------------------------------------------- scenes

def jammed_scene(n: int = 600, packing: float = 0.85) -> Scene:
    """A dense jammed block: ``n`` bubbles, radii normal(0.5, 0.05), packed at ``packing`` (above
    random close packing, so every bubble is pressed by its neighbours) in a box container that is
    the packing box, under gravity; ``slide``'s coefficients (§4.1-§4.3)."""
    mean, std = 0.5, 0.05
    L = (n * 4.0 / 3.0 * math.pi * (mean ** 3 + 3 * mean * std ** 2) / packing) ** (1 / 3)
    box = [[0.0, 0.0, 0.0], [L, L, L]]
    return Scene.from_dict({
        "name": "jammed",
        "foam": {"k_r": 20.0, "k_a": 2.0, "k_v": 4.0, "k_air": 0.05, "gravity": [0.0, 0.0, -1.0],
                 "initial": {"count": n, "box": box, "radius_mean": mean, "radius_std": std,
                             "seed": 5}},
        "objects": [{"kind": "box", "min": box[0], "max": box[1], "k_of": 0.5}]})


def study_scenes() -> dict[str, Scene]:
    return {"slide": Scene.load(os.path.join(REPO, "presets", "slide.json")),
            "jammed": jammed_scene(),
            "dry": Scene.load(os.path.join(REPO, "presets", "dry.json"))}


# slide before issue 15 made it a cohesive heap (commit 2fc290a): weak attraction, full gravity
SLIDE_BEFORE = {"k_a": 2.0, "gravity": [0.422618, 0.0, -0.906308], "plane_k_of": 0.1}
LEVELS = ("draft", "balanced", "accurate")


def stiffness_variants() -> list[tuple[str, str, Scene]]:
    """``(family, label, scene)``: ``slide`` and ``dry`` with ``k_a / k_r`` varied around the
    presets' (marked "preset"), and ``slide`` as it was before issue 15."""
    out = []
    for family, k_as in (("slide", (0.0, 4.0, 16.0, 32.0)), ("dry", (8.0, 16.0, 32.0, 64.0))):
        base = Scene.load(os.path.join(REPO, "presets", f"{family}.json"))
        for k_a in k_as:
            d = base.to_dict()
            preset = k_a == d["foam"]["k_a"]
            d["foam"]["k_a"] = k_a
            label = f"k_a/k_r {k_a / d['foam']['k_r']:g}" + (" (preset)" if preset else "")
            out.append((family, label, Scene.from_dict(d)))
        if family == "slide":
            d = base.to_dict()
            d["foam"]["k_a"] = SLIDE_BEFORE["k_a"]
            d["foam"]["gravity"] = SLIDE_BEFORE["gravity"]
            for o in d["objects"]:
                if o["kind"] == "plane":
                    o["k_of"] = SLIDE_BEFORE["plane_k_of"]
            label = f"k_a/k_r {SLIDE_BEFORE['k_a'] / d['foam']['k_r']:g}, before issue 15"
            out.append((family, label, Scene.from_dict(d)))
    return out


def settings(cfg) -> list[tuple[str, str, dict]]:
    """``(method, setting label, accuracy dict)`` for every run of the simulation study."""
    out = []
    for integ in (name for name in INTEGRATORS if name not in ADAPTIVE):  # the fixed steps
        for dt in cfg["dts"]:
            out.append((integ, f"dt={dt:g}", {**BASE, "integrator": integ, "dt": dt}))
    for integ in ADAPTIVE:
        for tol in cfg["tols"]:
            out.append((integ, f"tol={tol:g}", {**BASE, "integrator": integ, "tol": tol}))
    for sw in cfg["sweeps"]:
        out.append(("jacobi", f"sweeps={sw}", {**BASE, **SOLVER_STEP, "solver": "jacobi",
                                               "jacobi_sweeps": sw}))
    for solver in ("cg", "chebyshev"):
        for tol in cfg["cg_tols"]:
            out.append((solver, f"solver_tol={tol:g}", {**BASE, **SOLVER_STEP, "solver": solver,
                                                        "solver_tol": tol}))
    for skin in cfg["skins"]:
        out.append(("skin", f"skin={skin:g}", {**BASE, **SOLVER_STEP, "skin": skin}))
    for level in ("draft", "balanced", "accurate"):
        out.append(("level", level, level))
    # the levels' own solver tolerance against a tighter and a looser one (foamlab.sim.accuracy)
    for level, tols in (("balanced", (1e-3, 1e-2)), ("accurate", (1e-8, 1e-6))):
        for tol in tols:
            out.append(("level", f"{level}, CG {tol:g}", {"level": level, "solver_tol": tol}))
    out.append(("level", "accurate, Chebyshev", {"level": "accurate", "solver": "chebyshev"}))
    return out


# ---------------------------------------------------------------------------------- measuring

def run_once(scene: Scene, accuracy, seconds: float):
    """A fresh simulator advanced by ``seconds``: (wall seconds, simulator)."""
    from .. import Simulator

    sim = Simulator(scene.replace(accuracy=accuracy), seed=0)
    t0 = time.perf_counter()
    sim.advance(seconds)
    return time.perf_counter() - t0, sim


def physical(scene: Scene, sim) -> dict:
    """Residual of the run's own velocities in the exact §4.4 system, mean overlap, mean contacts."""
    from ..sim import reference

    st = sim.state
    ev = reference.evaluate(scene, st.positions, st.radii, st.ids, st.time)
    v = sim.evaluate()["velocities"]
    rhs = ev.rhs
    nr = float(np.linalg.norm(rhs))
    resid = float(np.linalg.norm(rhs - ev.A @ v)) / nr if nr > 0 else 0.0
    pairs = ev.pairs
    if len(pairs):
        d = np.linalg.norm(st.positions[pairs[:, 0]] - st.positions[pairs[:, 1]], axis=1)
        overlap = float(np.mean(1.0 - d / (st.radii[pairs[:, 0]] + st.radii[pairs[:, 1]])))
    else:
        overlap = 0.0
    return {"residual": resid, "overlap": overlap, "contacts": float(np.mean(ev.n_nb))}


def rms_error(state, ref_state) -> float:
    """RMS distance of matching bubbles (by id) over the reference's mean radius."""
    a = dict(zip(state.ids.tolist(), range(len(state.ids))))
    rows = [(a[i], k) for k, i in enumerate(ref_state.ids.tolist()) if i in a]
    if len(rows) != len(ref_state.ids) or len(state.ids) != len(ref_state.ids):
        return math.inf
    ia, ib = np.array(rows).T
    d = state.positions[ia] - ref_state.positions[ib]
    return float(np.sqrt(np.mean(np.einsum("ij,ij->i", d, d))) / np.mean(ref_state.radii))


def measure(scene, accuracy, seconds, repeats):
    """Median wall time over ``repeats`` fresh runs; the last run's simulator."""
    from ..errors import SimulationError

    walls, sim = [], None
    for _ in range(repeats):
        try:
            w, sim = run_once(scene, accuracy, seconds)
        except SimulationError:
            return math.nan, None
        walls.append(w)
    return statistics.median(walls), sim


def warm_up(scene):
    """Compile every kernel path (each integrator and solver) before anything is timed."""
    for integ, extra in (("euler", {"dt": 0.01}), ("rk45", {"tol": 1e-2})):
        for solver in ("jacobi", "cg", "chebyshev"):
            run_once(scene, {**BASE, "integrator": integ, "solver": solver, **extra}, 0.02)


def convergence_order(rows) -> float:
    """Least-squares slope of log(error) against log(mean step length): error ~ h^p."""
    pts = [(math.log(r["mean_step"]), math.log(r["rms_err"])) for r in rows
           if r["rms_err"] > 0 and math.isfinite(r["rms_err"]) and r["mean_step"] > 0]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def pareto(rows, xkey="wall_s", ykey="rms_err"):
    """Indices of the rows no other row beats in both time and error."""
    ok = [i for i, r in enumerate(rows) if math.isfinite(r[xkey]) and math.isfinite(r[ykey])]
    front = []
    for i in sorted(ok, key=lambda i: (rows[i][xkey], rows[i][ykey])):
        if not front or rows[i][ykey] < rows[front[-1]][ykey]:
            front.append(i)
    return set(front)


# -------------------------------------------------------------------------------- studies

_WARMED: set = set()  # scenes whose kernels this process has compiled (a Dask worker's, too)


def setting_row(name, scene_json, method, label, acc, T, repeats, ref_arrays, ref_phys, threads=None):
    """One row of the simulation study: ``acc`` run ``repeats`` times for ``T`` seconds on the
    scene, timed and measured against the reference's state (``ref_arrays``: positions, radii, ids,
    time) and physical figures. Runs here or on a Dask worker (``bench accuracy --workers`` or
    ``--scheduler``); ``threads``: numba's threads for it."""
    from ..animation.farm import use_threads
    from ..state import FoamState

    use_threads(threads)
    scene = Scene.from_json(scene_json)
    if name not in _WARMED:
        warm_up(scene)
        _WARMED.add(name)
    ref_state = FoamState(ref_arrays[0], ref_arrays[1], None, ref_arrays[2], ref_arrays[3])
    wall, sim = measure(scene, acc, T, repeats)
    row = {"scene": name, "method": method, "setting": label, "seconds": T, "wall_s": wall}
    if sim is None:
        row.update(steps=0, rejected=0, mean_step=math.nan, rms_err=math.inf,
                   residual=math.nan, overlap=math.nan, contacts=math.nan,
                   d_overlap=math.nan, d_contacts=math.nan, failed=True)
    else:
        ph = physical(scene, sim)
        st = sim.stats
        row.update(steps=st["steps"], rejected=st["rejected_steps"],
                   mean_step=T / max(st["steps"], 1), rms_err=rms_error(sim.state, ref_state),
                   residual=ph["residual"], overlap=ph["overlap"], contacts=ph["contacts"],
                   d_overlap=abs(ph["overlap"] - ref_phys["overlap"]),
                   d_contacts=abs(ph["contacts"] - ref_phys["contacts"]), failed=False)
    return row


def sim_study(cfg, say, farm=None):
    """The simulation study; ``farm`` (foamlab.animation.farm.DaskFarm) runs the settings of each
    scene in parallel on its workers, the reference runs stay in this process."""
    from .. import Simulator  # noqa: F401  (import errors surface before the long work)

    results, refs = [], {}
    T = cfg["seconds"]
    for name, scene in study_scenes().items():
        t0 = time.perf_counter()
        warm_up(scene)
        ref_w, ref = run_once(scene, {**BASE, "integrator": "rk45", "tol": cfg["ref_tol"]}, T)
        chk_w, chk = run_once(scene, {**BASE, "integrator": "rk45", "tol": cfg["check_tol"]}, T)
        ref_phys = physical(scene, ref)
        refs[name] = {"n": len(ref.state.radii), "wall_s": ref_w, "steps": ref.stats["steps"],
                      "rejected": ref.stats["rejected_steps"], "check_tol": cfg["check_tol"],
                      "ref_tol": cfg["ref_tol"], "check_err": rms_error(chk.state, ref.state),
                      "check_wall_s": chk_w, **ref_phys}
        say(f"  {name}: N = {refs[name]['n']}, reference rk45 tol {cfg['ref_tol']:g}: "
            f"{ref_w:.1f} s, {ref.stats['steps']} steps ({ref.stats['rejected_steps']} rejected); "
            f"tol {cfg['check_tol']:g} differs by {refs[name]['check_err']:.2g} r")
        rs = ref.state
        ref_arrays = (rs.positions, rs.radii, rs.ids, rs.time)
        _WARMED.add(name)
        jobs = [(name, scene.to_json(), method, label, acc, T, cfg["repeats"], ref_arrays, ref_phys)
                for method, label, acc in settings(cfg)]
        if farm is None:
            results += [setting_row(*j) for j in jobs]
        else:
            results += farm.run_all(setting_row, jobs)
        say(f"  {name}: {len(settings(cfg))} settings in {time.perf_counter() - t0:.0f} s")
    return results, refs


def stiffness_study(cfg, say, variants=None):
    """For each variant of :func:`stiffness_variants`: the gravity number, a reference of its own
    (``rk45`` at ``stiff_tol``, checked at ``stiff_check_tol``) over the study's time, and per
    named level the steps a frame over ``stiff_frames_s`` s (at least the study's time), the wall
    time a frame there (median of ``repeats``), and the error at the study's time against the
    reference, taken on the way."""
    T = cfg["seconds"]
    rows = []
    for family, label, scene in (variants if variants is not None else stiffness_variants()):
        t0 = time.perf_counter()
        warm_up(scene)
        _, ref = run_once(scene, {**BASE, "integrator": "rk45", "tol": cfg["stiff_tol"]}, T)
        _, chk = run_once(scene, {**BASE, "integrator": "rk45", "tol": cfg["stiff_check_tol"]}, T)
        g = scene.gravity_number()
        check = rms_error(chk.state, ref.state)
        fps = scene.frame_rate
        frames = cfg["stiff_frames_s"] * fps
        for level in LEVELS:
            walls, err = [], math.nan
            for _ in range(cfg["repeats"]):  # each run: the study's time (its error), then the rest
                w0, long = run_once(scene, level, T)
                err = rms_error(long.state, ref.state)
                t1 = time.perf_counter()
                long.advance(cfg["stiff_frames_s"] - T)
                walls.append(w0 + time.perf_counter() - t1)
            rows.append({"family": family, "variant": label, "k_a_over_k_r":
                         scene.foam.k_a / scene.foam.k_r, "gravity_number": g.number,
                         "level": level, "ref_steps": ref.stats["steps"], "check_err": check,
                         "steps_per_frame": long.stats["steps"] / frames,
                         "wall_per_frame_s": statistics.median(walls) / frames,
                         "rms_err": err})
        say(f"  stiffness {family} {label}: N_g {g.number:.3g}, reference "
            f"{ref.stats['steps']} steps (check {check:.2g} r); steps a frame "
            + ", ".join(f"{r['level']} {r['steps_per_frame']:.2f}" for r in rows[-3:])
            + f" ({time.perf_counter() - t0:.0f} s)")
    return rows


def _upsample(img, shape):
    fy, fx = shape[0] // img.shape[0], shape[1] // img.shape[1]
    return np.repeat(np.repeat(img, fy, axis=0), fx, axis=1)


def render_study(cfg, say):
    """Samples per pixel x image size against a many-sample render at the largest size (§5)."""
    from .. import Simulator
    from ..render import render

    scene = Scene.load(os.path.join(REPO, "presets", "slide.json"))
    sim = Simulator(scene, seed=0)
    sim.advance(1.0)
    state = sim.state
    W, H = cfg["render_sizes"][-1]
    render(scene, state, width=16, height=12, samples=1)  # compile
    t0 = time.perf_counter()
    ref = render(scene, state, width=W, height=H, samples=cfg["render_ref_spp"])
    ref_wall = time.perf_counter() - t0
    ref_half = render(scene, state, width=W, height=H, samples=cfg["render_ref_spp"] // 4,
                      params={"seed": 1})
    scale = float(np.mean(ref))
    check = float(np.sqrt(np.mean((ref_half - ref) ** 2))) / scale
    say(f"  render reference {W}x{H} at {cfg['render_ref_spp']} spp: {ref_wall:.1f} s; "
        f"{cfg['render_ref_spp'] // 4} spp (other seed) differs by {check:.2g} of the mean")
    rows = []
    for (w, h) in cfg["render_sizes"]:
        for spp in cfg["render_spp"]:
            walls = []
            for _ in range(max(cfg["repeats"], 3)):
                t0 = time.perf_counter()
                img = render(scene, state, width=w, height=h, samples=spp, params={"seed": 7})
                walls.append(time.perf_counter() - t0)
            err = float(np.sqrt(np.mean((_upsample(img, ref.shape) - ref) ** 2))) / scale
            rows.append({"size": f"{w}x{h}", "samples": spp, "wall_s": statistics.median(walls),
                         "rms_err": err})
    info = {"size": f"{W}x{H}", "samples": cfg["render_ref_spp"], "wall_s": ref_wall,
            "check_err": check, "check_samples": cfg["render_ref_spp"] // 4, "n": len(state.radii)}
    return rows, info


# ---------------------------------------------------------------------------------- writing

def _atomic_text(path, text):
    from ..state import atomic_write_bytes

    atomic_write_bytes(path, text.encode())


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "yes" if x else ""
    if isinstance(x, float):
        if math.isnan(x):
            return "n/a"
        if math.isinf(x):
            return "failed"
        if x == 0:
            return "0"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        if abs(x) >= 0.1:
            return f"{x:.3g}"
        return f"{x:.2e}"
    return str(x)


def _md_table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


SIM_FIELDS = ["scene", "method", "setting", "seconds", "wall_s", "steps", "rejected", "mean_step",
              "rms_err", "residual", "overlap", "d_overlap", "contacts", "d_contacts", "pareto",
              "failed"]


def write_csv(path, results, render_rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["study"] + SIM_FIELDS + ["size", "samples"])
    for r in results:
        w.writerow(["sim"] + [r.get(f, "") for f in SIM_FIELDS] + ["", ""])
    for r in render_rows:
        row = {f: "" for f in SIM_FIELDS}
        row.update(scene="slide", method="render", setting=f"{r['size']} {r['samples']} spp",
                   wall_s=r["wall_s"], rms_err=r["rms_err"], pareto=r.get("pareto", False))
        w.writerow(["render"] + [row[f] for f in SIM_FIELDS] + [r["size"], r["samples"]])
    _atomic_text(path, buf.getvalue())


EXPLANATION = """\
### Why the measured orders are below the textbook orders

The textbook order p of a Runge-Kutta or Adams-Bashforth method (error ~ h^p) assumes a right-hand
side `v(t, p)` that is smooth (p times continuously differentiable) along the solution. The §4 velocities are not:

- **Repulsion has a kink** (§4.1): `F^r = k_r (1 - d/R) u` is continuous at contact (`d = R`) but its
  derivative jumps from `-k_r/R` to 0, so `v` is only Lipschitz (C^0) wherever a pair touches or
  separates during a step; the object repulsion (§4.2) has the same kink at `s = r`.
- **Attraction jumps** (§4.1): `F^a = -k_a c_nb c_dist u` takes the value `k_a c_nb (R - max r)/min r`
  just before separation and 0 just after, and `c_nb = (1/|NB_i| + 1/|NB_j|)/2` jumps whenever any
  neighbour of i or j gains or loses a contact: `v` itself is discontinuous.
- **The velocity system changes its matrix** (§4.4): `A = k_v L + ...` gains or loses an edge of the
  contact graph at every contact event, so the viscous coupling switches discontinuously too.

A step that crosses a discontinuity of `v` makes a local error O(h) instead of O(h^(p+1)), one that
crosses a kink O(h^2). In a foam of hundreds of bubbles there is a contact event in almost every step,
so the global error of every method is bounded by roughly first to second order, whatever its
tableau or history. The adaptive pairs (`rk23`, `rk45`) notice the events as large error estimates and reject and
shorten steps there (see the `rejected` column: often more rejected steps than accepted ones at tight
tolerances), which buys accuracy at a cost that grows much faster than the textbook order promises.
Higher order therefore does not pay here: at equal wall time the cheap low-order methods with small
steps are as accurate or more accurate (the Pareto front).

"""


def _ng(n: float) -> str:
    return "∞ (no cohesion)" if math.isinf(n) else ("0 (no gravity)" if n == 0 else _fmt(n))


def stiffness_markdown(cfg, rows) -> str:
    """The stiffness study's section of accuracy.md."""
    if not rows:
        return ""
    intro = ("A cohesive foam (larger `k_a / k_r`, foamlab/rheology.py) holds a heap where a weak one "
             "spreads, but its bubbles push and pull harder and the steps that keep each level's "
             "error bound get shorter. Each variant below is a preset with only `k_a` changed "
             "(the `slide` row \"before issue 15\" is the preset as it was: `k_a` 2, gravity 2.5 "
             "times today's, slope `k_of` 0.1). **N_g** is the gravity number at the start "
             "(docs/model.md; 4.3 is where a vertical face gives way); **steps a frame** counts "
             f"accepted steps over the first {cfg['stiff_frames_s']:g} s at the preset's frame rate, "
             f"**wall a frame** is the median over {cfg['repeats']} run(s) of that window; **rms err** "
             f"is the error after {cfg['seconds']:g} s against the variant's own reference (`rk45` "
             f"tol {cfg['stiff_tol']:g}, CG 1e-12; **check**: its difference from the same at tol "
             f"{cfg['stiff_check_tol']:g}, in mean radii).\n")
    parts = ["## Stiffness against steps\n", intro]
    parts.append(_md_table(
        ["scene", "variant", "N_g", "reference steps", "check (r)", "level", "steps a frame",
         "wall a frame, s", "rms err"],
        [[r["family"], r["variant"], _ng(r["gravity_number"]), r["ref_steps"], r["check_err"],
          r["level"], r["steps_per_frame"], r["wall_per_frame_s"], r["rms_err"]] for r in rows]))
    for family in dict.fromkeys(r["family"] for r in rows):
        bal = [r for r in rows if r["family"] == family and r["level"] == "balanced"
               and "before" not in r["variant"]]
        if len(bal) >= 2:
            lo = min(bal, key=lambda r: r["k_a_over_k_r"])
            hi = max(bal, key=lambda r: r["k_a_over_k_r"])
            parts.append(f"`{family}` at `balanced`: from `k_a / k_r` {lo['k_a_over_k_r']:g} to "
                         f"{hi['k_a_over_k_r']:g} the steps a frame go from "
                         f"{lo['steps_per_frame']:.2f} to {hi['steps_per_frame']:.2f} "
                         f"({hi['steps_per_frame'] / lo['steps_per_frame']:.2f} x) and the wall "
                         f"time a frame {hi['wall_per_frame_s'] / lo['wall_per_frame_s']:.2f} x; "
                         f"the error {lo['rms_err']:.2g} -> {hi['rms_err']:.2g}.\n")
    return "\n".join(parts)


STIFF_FIELDS = ["family", "variant", "k_a_over_k_r", "gravity_number", "level", "ref_steps",
                "check_err", "steps_per_frame", "wall_per_frame_s", "rms_err"]


def write_stiffness_csv(path, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(STIFF_FIELDS)
    for r in rows:
        w.writerow([r[f] for f in STIFF_FIELDS])
    _atomic_text(path, buf.getvalue())


def write_markdown(path, cfg, results, refs, render_rows, render_info, orders, wall_total, load,
                   stiff_rows=()):
    parts = ["# Accuracy against time\n",
             "Generated by `python -m foamlab bench accuracy" + (" --quick" if cfg is QUICK else "")
             + f"` in {wall_total:.0f} s (load average {load[0]:.2f} at start, {load[1]:.2f} at "
             f"the end; {os.cpu_count()} CPUs). Wall times are medians over {cfg['repeats']} "
             f"run(s) of {cfg['seconds']:g} s of simulated time each, after a warm-up that compiles "
             "every kernel. Every row is in `accuracy.csv`.\n",
             "Errors against the reference at the end of the run: **rms err** = RMS position error / "
             "mean radius; **residual** = `|n b - A v| / |n b|` of the run's own velocities in the "
             "exact §4.4 system (docs/model.md); **overlap** = mean `1 - d/R` over touching pairs "
             "(§4.1), **contacts** = mean `|NB_i|`, each with its difference **Δ** from the reference. "
             "Sweeps use `max_move` 1 and `cfl` 0 so that the integrator alone sets the step; "
             f"the solver and skin sweeps step with `heun`, `dt` {SOLVER_STEP['dt']:g}; "
             "★ marks the Pareto front (no other run of the scene is both faster and more accurate).\n",
             "![error against time](img/accuracy.png)\n",
             "## The references and their convergence\n"]
    parts.append(_md_table(
        ["scene", "N", "reference", "wall s", "steps", "rejected", "tol ×10 differs by (r)",
         "residual", "overlap", "contacts"],
        [[n, r["n"], f"rk45 tol {r['ref_tol']:g}, CG 1e-12", r["wall_s"], r["steps"], r["rejected"],
          r["check_err"], r["residual"], r["overlap"], r["contacts"]] for n, r in refs.items()]))
    parts.append("The difference between the reference and the same run at a ten times looser "
                 "tolerance bounds the looser run's error; the reference's own error is smaller "
                 "still. Every study error well above that figure is the method's, not the "
                 "reference's.\n")
    parts.append("## Measured convergence order\n")
    parts.append("Slope of log(rms err) against log(mean step = simulated time / accepted steps), "
                 "least squares over each method's runs; error ~ h^p.\n")
    hdr = ["method", "textbook order"] + list(refs)
    parts.append(_md_table(hdr, [[m, TEXTBOOK[m]] + [orders.get((s, m), math.nan) for s in refs]
                                 for m in TEXTBOOK]))
    parts.append(EXPLANATION)
    for name in refs:
        parts.append(f"## {name}\n")
        rows = [r for r in results if r["scene"] == name]
        parts.append(_md_table(
            ["method", "setting", "wall s", "steps", "rejected", "rms err", "residual", "overlap",
             "Δ overlap", "contacts", "Δ contacts", "★"],
            [[r["method"], r["setting"], r["wall_s"], r["steps"], r["rejected"], r["rms_err"],
              r["residual"], r["overlap"], r["d_overlap"], r["contacts"], r["d_contacts"],
              "★" if r["pareto"] else ""] for r in rows]))
    parts.append(stiffness_markdown(cfg, stiff_rows))
    if not render_rows:  # --no-render
        _atomic_text(path, "\n".join(parts))
        return
    parts.append("## Renderer: samples per pixel and image size\n")
    ri = render_info
    parts.append(f"`slide` after 1 s ({ri['n']} bubbles). Reference: {ri['size']} at "
                 f"{ri['samples']} samples per pixel ({ri['wall_s']:.1f} s); the same at "
                 f"{ri['check_samples']} samples with another seed differs from it by "
                 f"{ri['check_err']:.2g} (RMS over the mean), an upper bound of the reference's own "
                 "noise. Error: RMS difference of linear RGB over the reference's mean, a smaller "
                 "image first enlarged by pixel replication (so it also counts what the lower "
                 "resolution loses). Wall times: median of at least 3 renders.\n")
    parts.append("![render error against time](img/accuracy-render.png)\n")
    parts.append(_md_table(["size", "samples", "wall s", "rms err", "★"],
                           [[r["size"], r["samples"], r["wall_s"], r["rms_err"],
                             "★" if r["pareto"] else ""] for r in render_rows]))
    parts.append("Sampling noise falls as 1/sqrt(samples) (each halving of the error costs four "
                 "times the samples) until the error the smaller size itself makes (the edges of "
                 "films and Plateau borders that pixel replication cannot place) dominates; beyond "
                 "that, more samples at that size buy nothing and a larger image is the cheaper way "
                 "down.\n")
    _atomic_text(path, "\n".join(parts))


def _atomic_savefig(fig, path):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_charts(out, results, refs, render_rows) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    os.makedirs(os.path.join(out, "img"), exist_ok=True)
    names = list(refs)
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 4.6), squeeze=False)
    markers = {"euler": "o", "heun": "s", "ralston": "X", "ab2": "P", "rk23": "^", "rk45": "v",
               "jacobi": "D", "cg": "p", "chebyshev": "h", "skin": "x", "level": "*"}
    for ax, name in zip(axes[0], names):
        rows = [r for r in results if r["scene"] == name and math.isfinite(r["rms_err"])
                and r["rms_err"] > 0]
        for m in markers:
            pts = sorted((r["wall_s"], r["rms_err"]) for r in rows if r["method"] == m)
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, marker=markers[m], ms=5, lw=1.2 if m != "level" else 0, label=m)
        front = sorted((r["wall_s"], r["rms_err"]) for r in rows if r["pareto"])
        if front:
            x, y = zip(*front)
            ax.plot(x, y, color="k", lw=2.5, alpha=0.25, zorder=0, label="Pareto front")
            ax.scatter(x, y, s=110, facecolors="none", edgecolors="k", zorder=3)
        ce = refs[name]["check_err"]
        if ce > 0:
            ax.axhline(ce, color="grey", ls=":", lw=1, label="reference check")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{name} (N = {refs[name]['n']})")
        ax.set_xlabel("wall time, s")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("RMS position error / mean radius")
    axes[0][-1].legend(fontsize=8, loc="best")
    fig.suptitle("Simulation: error against time (§4.4)")
    fig.tight_layout()
    _atomic_savefig(fig, os.path.join(out, "img", "accuracy.png"))
    plt.close(fig)
    if not render_rows:  # --no-render: no render chart (an empty one would say nothing)
        return True

    fig, ax = plt.subplots(figsize=(6, 4.6))
    for size in dict.fromkeys(r["size"] for r in render_rows):
        pts = [(r["wall_s"], r["rms_err"], r["samples"]) for r in render_rows if r["size"] == size]
        x, y, s = zip(*pts)
        ax.plot(x, y, marker="o", label=size)
        for xi, yi, si in pts:
            ax.annotate(str(si), (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7)
    front = sorted((r["wall_s"], r["rms_err"]) for r in render_rows if r["pareto"])
    if front:
        x, y = zip(*front)
        ax.plot(x, y, color="k", lw=2.5, alpha=0.25, zorder=0, label="Pareto front")
        ax.scatter(x, y, s=110, facecolors="none", edgecolors="k", zorder=3)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time, s")
    ax.set_ylabel("RMS error / mean (vs many-sample reference)")
    ax.set_title("Render (§5): samples per pixel (labels) and size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _atomic_savefig(fig, os.path.join(out, "img", "accuracy-render.png"))
    plt.close(fig)
    return True


# ------------------------------------------------------------------------------------ command

def _parse(argv):
    ap = Parser(prog="foamlab bench accuracy", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a reduced study (about a minute)")
    ap.add_argument("--out", default=os.path.join(REPO, "docs"),
                    help="folder for accuracy.csv, accuracy.md and img/ (default docs/)")
    ap.add_argument("--no-render", action="store_true", help="skip the render study")
    ap.add_argument("--no-stiffness", action="store_true",
                    help="skip the stiffness study (k_a / k_r against steps a frame)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="run the simulation study's settings on a local Dask cluster of N worker "
                            "processes (the farm extra; each gets cores / N threads)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run them on this Dask cluster")
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        raise UsageError(f"--workers: must be a positive integer, got {a.workers}", "foamlab bench accuracy")
    check_writable_folder(a.out, "--out", "foamlab bench accuracy")
    return a


def run(argv: list[str]) -> int:
    """``foamlab bench accuracy [--quick] [--out DIR] [--no-render]``."""
    try:
        a = _parse(argv)
    except UsageError as e:
        print(e.line(), file=sys.stderr)
        return 2
    cfg = QUICK if a.quick else FULL
    load0 = os.getloadavg()
    t_start = time.perf_counter()
    say = lambda s: print(s, flush=True)  # noqa: E731
    say(f"foamlab bench accuracy{' --quick' if a.quick else ''}: load average at start "
        f"{load0[0]:.2f}, {os.cpu_count()} CPUs; {cfg['seconds']:g} s simulated per run, "
        f"{cfg['repeats']} repeat(s)")
    farm = None
    if a.workers or a.scheduler:
        from ..animation.farm import DaskFarm, FarmUnavailable

        try:
            farm = DaskFarm(workers=a.workers, address=a.scheduler)
        except FarmUnavailable as e:
            print(f"foamlab bench accuracy: {'--scheduler: ' if a.scheduler else ''}{e}", file=sys.stderr)
            return 2
        say(f"simulation study's settings on {farm.kind}: each run's wall time is that worker's, with "
            f"{farm.threads or 'its own'} numba thread(s); compare the rows of one run")
    try:
        results, refs = sim_study(cfg, say, farm)
    finally:
        if farm is not None:
            farm.close()
    orders = {}
    for name in refs:
        rows = [r for r in results if r["scene"] == name]
        front = pareto(rows)
        for i, r in enumerate(rows):
            r["pareto"] = i in front
        for m in TEXTBOOK:
            floor = 3 * refs[name]["check_err"]
            orders[(name, m)] = convergence_order(
                [r for r in rows if r["method"] == m and r["rms_err"] > floor])
    stiff_rows = [] if a.no_stiffness else stiffness_study(cfg, say)
    if a.no_render:
        render_rows, render_info = [], {"size": "-", "samples": 0, "wall_s": math.nan,
                                        "check_err": math.nan, "check_samples": 0, "n": 0}
    else:
        render_rows, render_info = render_study(cfg, say)
        front = pareto(render_rows)
        for i, r in enumerate(render_rows):
            r["pareto"] = i in front
    wall_total = time.perf_counter() - t_start
    load1 = os.getloadavg()

    # print the summary
    say("\nconvergence order (slope of log rms err vs log mean step):")
    say("  method  textbook  " + "  ".join(f"{n:>8}" for n in refs))
    for m in TEXTBOOK:
        say(f"  {m:6}  {TEXTBOOK[m]:8d}  " + "  ".join(f"{orders[(n, m)]:8.2f}" for n in refs))
    for name in refs:
        say(f"\n{name}: method setting wall_s steps rejected rms_err residual overlap contacts")
        for r in results:
            if r["scene"] == name:
                say(f"  {r['method']:6} {r['setting']:18} {_fmt(r['wall_s']):>9} {r['steps']:6} "
                    f"{r['rejected']:6} {_fmt(r['rms_err']):>9} {_fmt(r['residual']):>9} "
                    f"{_fmt(r['overlap']):>9} {_fmt(r['contacts']):>6}{' *' if r['pareto'] else ''}")
    if render_rows:
        say("\nrender: size samples wall_s rms_err")
        for r in render_rows:
            say(f"  {r['size']:8} {r['samples']:4} {_fmt(r['wall_s']):>9} {_fmt(r['rms_err']):>9}"
                f"{' *' if r['pareto'] else ''}")
    if stiff_rows:
        say("\nstiffness: scene variant N_g level steps/frame wall/frame rms_err")
        for r in stiff_rows:
            say(f"  {r['family']:5} {r['variant']:30} {_fmt(r['gravity_number']):>6} {r['level']:8} "
                f"{r['steps_per_frame']:6.2f} {_fmt(r['wall_per_frame_s']):>9} {_fmt(r['rms_err']):>9}")
        write_stiffness_csv(os.path.join(a.out, "accuracy-stiffness.csv"), stiff_rows)
    write_csv(os.path.join(a.out, "accuracy.csv"), results, render_rows)
    write_markdown(os.path.join(a.out, "accuracy.md"), cfg, results, refs, render_rows,
                   render_info, orders, wall_total, (load0[0], load1[0]), stiff_rows)
    if write_charts(a.out, results, refs, render_rows):
        say(f"\nwrote {a.out}/accuracy.csv, accuracy.md, img/accuracy.png"
            + (", img/accuracy-render.png" if render_rows else "")
            + (", accuracy-stiffness.csv" if stiff_rows else ""))
    else:
        say(f"\nwrote {a.out}/accuracy.csv{', accuracy-stiffness.csv' if stiff_rows else ''} and accuracy.md; NOTE: matplotlib is not installed, so "
            "no chart was drawn (pip install 'foamlab[chart]' or matplotlib, then run again)")
    say(f"total {wall_total:.0f} s; load average at the end {load1[0]:.2f}")
    return 0
