"""``python -m foamlab bench rheology [--quick]``: the model's mechanics against the literature.

Everything runs in periodic boxes (docs/model.md "Periodic boxes") on a 50:50 bidisperse foam of
radii 1 and 1.4 (O'Hern, Silbert, Liu, Nagel, PRE 68, 011306 (2003): the standard mixture that does
not crystallise), random centres, seeded. Units: lengths in the small radius, forces in ``k_r``,
times in seconds with ``k_r = 1`` (stress in ``k_r / r^2``). ``phi`` is the bubbles' volume
fraction counted with their overlaps, ``sum (4/3) pi r^3 / V``, as in the jamming literature.

1. **Jamming** (``k_a = 0``, ``k_v = 0``, ``k_air = 1``: the dynamics is steepest descent on the
   repulsion energy, docs/model.md "Energy"): each packing is quenched until the largest force is
   below ``force_tol`` (or a time limit); then the pressure ``P`` (foamlab/sim/stress.py) and the
   mean contact number ``Z`` of the bubbles left after removing rattlers (fewer than 4 contacts,
   repeatedly). Fit: ``P = p_0 (phi - phi_J)`` over the jammed packings (``P > 0``) gives ``phi_J``;
   ``Z - 6 = z_0 (phi - phi_J)^(1/2)`` its prefactor. O'Hern et al. 2003: ``phi_J`` about 0.64-0.65
   for this mixture in 3D, ``Z`` jumps to 6 (isostatic), ``P`` rises linearly (harmonic repulsion),
   ``Z - 6 ~ (phi - phi_J)^0.5``.
2. **Static shear modulus**: each jammed packing is sheared affinely by a small strain (the
   Lees-Edwards ``strain``), quenched again, and ``G = (sigma_xy(strain) - sigma_xy(0)) / strain``.
   O'Hern et al. 2003: ``G ~ (phi - phi_J)^0.5`` for harmonic repulsion; the fit gives the exponent
   with its standard error.
3. **Flow curve**: steady Lees-Edwards shear (``k_v = 1``, ``k_air = 0.1``) at rates over at least
   three decades at ``phi_flow``; ``sigma_xy`` averaged over the strain after ``transient`` (blocks
   of ``block`` strain: the mean and its standard error over the blocks). Fit of Herschel-Bulkley
   ``sigma = sigma_y + K rate^n`` (``scipy.optimize.curve_fit`` weighted by the errors; parameter
   errors from its covariance), free and with ``sigma_y`` fixed by athermal quasi-static shear
   (:func:`aqs`: strain steps each followed by a quench, the limit of vanishing rate). The
   Durian-model literature (Durian PRL 75, 4780 (1995) and PRE 55,
   1739 (1997); Langlois, Hutzler, Weaire, PRE 78, 021401 (2008)) reports a yield stress and ``n``
   between about 0.3 and 0.6.
4. **Attraction: cohesion and friction.** At each ``k_a / k_r`` in ``attraction`` and each
   ``phi`` in ``cohesion_phis``, athermal quasi-static shear gives the yield stress and the
   pressure; a straight line ``sigma = c + mu P`` through them (a Mohr-Coulomb yield
   criterion) gives the cohesion ``c`` (the shear stress the foam bears at zero pressure: what lets
   a heap stand) and the friction coefficient ``mu``. Frictionless jammed packings have ``mu``
   about 0.1 and no cohesion (Peyneau and Roux, PRE 78, 011307 (2008)); the attraction of the
   model (§4.1) gives it a cohesion that grows with ``k_a / k_r``. The table of ``c`` is what
   foamlab/rheology.py's gravity number uses.

Outputs (``--out DIR``, default docs/; with ``--quick`` a temporary folder): ``rheology.md`` (every
table, the fits, the comparison) and, with matplotlib (the ``chart`` extra),
``img/rheology.png``. Written atomically. No figure here is asserted by a test; the tests run
``--quick`` and check the tables' consistency.
"""

from __future__ import annotations

import datetime
import math
import os
import platform
import tempfile
import time

import numpy as np

from ..cliutil import Parser, check_writable_folder
from . import REPO, shown_command

PROG = "foamlab bench rheology"
RADII = (1.0, 1.4)

FULL = dict(n=512, seeds=(11, 12, 13), phis=(0.60, 0.62, 0.64, 0.65, 0.66, 0.68, 0.70, 0.75, 0.80, 0.90),
            force_tol=1e-10, quench_t=4e5, strain=1e-4,
            flow_n=256, phi_flow=0.80, rates=(1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1),
            strain_total=4.0, transient=1.0, block=0.5, attraction=(0.0, 0.1, 0.2, 0.4, 0.8, 1.6),
            cohesion_phis=(0.66, 0.72, 0.80), cohesion_n=128, aqs_step=0.01, aqs_strain=0.6,
            aqs_tol=1e-6)
QUICK = dict(n=64, seeds=(1,), phis=(0.62, 0.70, 0.80, 0.90), force_tol=1e-8, quench_t=3e4,
             strain=1e-3, flow_n=64, phi_flow=0.80, rates=(1e-2, 3e-2, 1e-1), strain_total=1.0,
             transient=0.25, block=0.125, attraction=(0.0, 0.8), cohesion_phis=(0.72, 0.80),
             cohesion_n=48, aqs_step=0.02, aqs_strain=0.3, aqs_tol=1e-5)

# the literature's figures the tables are compared with
LIT_PHI_J = (0.64, 0.65)   # O'Hern et al. 2003, 3D bidisperse 1:1.4, harmonic
LIT_G_EXPONENT = 0.5       # O'Hern et al. 2003, harmonic
LIT_Z_EXPONENT = 0.5
LIT_HB_N = (0.3, 0.6)      # Durian 1995/1997; Langlois, Hutzler, Weaire 2008
LIT_MU = 0.1               # Peyneau and Roux 2008: sigma_y / P of frictionless packings


# ---------------------------------------------------------------------------------- packings

def packing(n: int, phi: float, seed: int):
    """``n`` bubbles, half of radius 1 and half 1.4, at uniformly random centres in a cube whose
    side makes their volume fraction ``phi``: ``(FoamState, side)``."""
    from .. import FoamState

    rng = np.random.default_rng(seed)
    r = np.where(np.arange(n) % 2 == 0, RADII[0], RADII[1])
    side = float(((4.0 / 3.0) * np.pi * np.sum(r ** 3) / phi) ** (1.0 / 3.0))
    return FoamState(rng.random((n, 3)) * side, r.astype(float)), side


def periodic_scene(side: float, foam: dict, shear_rate: float = 0.0, strain: float = 0.0,
                   dt: float = 1.0):
    """A cube ``[0, side]^3`` periodic on all axes; fixed Euler steps of at most ``dt`` and at most
    0.9 of the stable step (the stiffness, not the accuracy, limits them here)."""
    from .. import Scene

    return Scene.from_dict({
        "name": "rheology", "foam": {"k_r": 1.0, **foam},
        "periodic": {"box": [[0.0, 0.0, 0.0], [side, side, side]], "shear_rate": shear_rate,
                     "strain": strain},
        "accuracy": {"level": "draft", "integrator": "euler", "dt": dt, "cfl": 0.9,
                     "max_move": 0.1, "solver": "cg", "solver_tol": 1e-6}})


QUENCH = {"k_a": 0.0, "k_v": 0.0, "k_air": 1.0}


def quench(state, side: float, force_tol: float, t_max: float, strain: float = 0.0):
    """Steepest descent on the repulsion energy until ``max |F_i| < force_tol`` or ``t_max``
    simulated seconds: ``(simulator, largest force, seconds)``."""
    from .. import Simulator

    sim = Simulator(periodic_scene(side, QUENCH, strain=strain), state=state)
    chunk = 10.0
    while True:
        F = np.linalg.norm(sim.evaluate()["b"], axis=1)
        fmax = float(F.max()) if len(F) else 0.0
        if fmax < force_tol or sim.time >= t_max:
            return sim, fmax, sim.time
        sim.advance(min(chunk, t_max - sim.time))
        chunk = min(2.0 * chunk, 4000.0)


def contact_numbers(sim):
    """``(Z over all bubbles, Z over the non-rattlers, rattler fraction)``: rattlers are bubbles
    with fewer than 4 contacts, removed repeatedly (with them gone, others may fall below 4)."""
    from ..geometry.periodic import PeriodicBox
    from ..sim.reference import periodic_contacts

    st = sim.state
    pairs, _, _ = periodic_contacts(PeriodicBox.of(sim.scene), st.positions, st.radii, st.time)
    n = len(st.radii)
    alive = np.ones(n, bool)
    while True:
        keep = alive[pairs[:, 0]] & alive[pairs[:, 1]]
        z = np.bincount(pairs[keep].ravel(), minlength=n)
        drop = alive & (z < 4)
        if not drop.any():
            break
        alive &= ~drop
    z_all = 2.0 * len(pairs) / n
    z_nr = float(z[alive].mean()) if alive.any() else 0.0
    return z_all, z_nr, 1.0 - alive.mean()


# ---------------------------------------------------------------------------------- studies

def jamming(cfg, say) -> list[dict]:
    rows = []
    for phi in cfg["phis"]:
        for seed in cfg["seeds"]:
            t0 = time.perf_counter()
            st, side = packing(cfg["n"], phi, seed)
            sim, fmax, t = quench(st, side, cfg["force_tol"], cfg["quench_t"])
            s = sim.stress()
            z_all, z_nr, rat = contact_numbers(sim)
            rows.append({"phi": phi, "seed": seed, "side": side, "P": s["pressure"],
                         "contacts": s["contacts"],
                         "z_all": z_all, "z": z_nr, "rattlers": rat, "fmax": fmax, "t": t,
                         "sigma_xy": s["shear"], "wall": time.perf_counter() - t0, "sim": sim})
            say(f"  jamming phi {phi:.3f} seed {seed}: P {s['pressure']:.3g}, Z {z_nr:.2f}, "
                f"max force {fmax:.1e} after {t:.0f} s ({rows[-1]['wall']:.1f} s)")
    return rows


def fit_jamming(rows, p_min: float = 1e-6) -> dict:
    """``phi_J`` and ``p_0`` from a straight line through ``(phi, P)`` of the jammed packings
    (each packing with ``P > p_min`` one point), with standard errors; ``z_0`` from
    ``Z - 6 = z_0 (phi - phi_J)^(1/2)`` by least squares over the same packings."""
    phis = np.array([r["phi"] for r in rows], float)
    P = np.array([r["P"] for r in rows], float)
    Z = np.array([r["z"] for r in rows], float)
    jam = P > p_min
    out = {"phi_J": math.nan, "phi_J_err": math.nan, "p0": math.nan, "p0_err": math.nan,
           "z0": math.nan, "jammed": int(jam.sum())}
    if jam.sum() >= 3 and len(set(phis[jam].tolist())) >= 2:
        A = np.c_[phis[jam], np.ones(jam.sum())]
        coef, *_ = np.linalg.lstsq(A, P[jam], rcond=None)
        slope, icpt = coef
        dof = max(jam.sum() - 2, 1)
        s2 = float(np.sum((A @ coef - P[jam]) ** 2)) / dof
        cov = s2 * np.linalg.inv(A.T @ A)
        phi_j = -icpt / slope
        # error of -b/a by propagation
        g = np.array([icpt / slope ** 2, -1.0 / slope])
        out.update(phi_J=float(phi_j), phi_J_err=float(np.sqrt(g @ cov @ g)), p0=float(slope),
                   p0_err=float(np.sqrt(cov[0, 0])))
        above = jam & (phis > phi_j)
        x = np.sqrt(phis[above] - phi_j)
        if len(x):
            out["z0"] = float(np.sum(x * (Z[above] - 6.0)) / np.sum(x * x))
    return out


def shear_modulus(rows, cfg, phi_j, say) -> list[dict]:
    """G from a small static shear of each jammed packing (see the module docstring)."""
    out = []
    eps = cfg["strain"]
    for r in rows:
        if not (r["P"] > 1e-6 and r["phi"] > phi_j):
            continue
        t0 = time.perf_counter()
        st = r["sim"].state
        side = r["side"]
        pos = st.positions.copy()
        pos[:, 0] += eps * (pos[:, 1] - 0.5 * side)  # affine, about the box's middle
        from .. import FoamState

        sheared = FoamState(pos, st.radii, ids=st.ids)
        sim, fmax, _ = quench(sheared, side, cfg["force_tol"], cfg["quench_t"], strain=eps)
        s1 = sim.stress()
        G = (s1["shear"] - r["sigma_xy"]) / eps
        # a packing that rearranged under the strain (its stress fell, or its contact network
        # changed by more than the odd contact at its threshold) measures a plastic event, not the
        # modulus: kept in the table, left out of the fit
        moved = G <= 0.0 or abs(s1["contacts"] - r["contacts"]) > max(2, 0.005 * r["contacts"])
        out.append({"phi": r["phi"], "seed": r["seed"], "dphi": r["phi"] - phi_j, "G": G,
                    "P": r["P"], "fmax": fmax, "rearranged": bool(moved),
                    "wall": time.perf_counter() - t0})
        say(f"  modulus phi {r['phi']:.3f} seed {r['seed']}: G {G:.3g}{' (rearranged)' if moved else ''} "
            f"({out[-1]['wall']:.1f} s)")
    return out


def modulus_points(mod):
    """``(phi - phi_J, G)`` of the packings that did not rearrange under the strain."""
    keep = [m for m in mod if not m.get("rearranged", False)]
    return [m["dphi"] for m in keep], [m["G"] for m in keep]


def power_law(x, y) -> tuple[float, float, float]:
    """Least squares of ``log y = log a + b log x`` over ``y > 0``: ``(a, b, error of b)``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0)
    if ok.sum() < 3:
        return math.nan, math.nan, math.nan
    A = np.c_[np.log(x[ok]), np.ones(ok.sum())]
    coef, *_ = np.linalg.lstsq(A, np.log(y[ok]), rcond=None)
    s2 = float(np.sum((A @ coef - np.log(y[ok])) ** 2)) / max(ok.sum() - 2, 1)
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(np.exp(coef[1])), float(coef[0]), float(np.sqrt(cov[0, 0]))


def flow_point(state, side, rate, k_a, cfg) -> dict:
    """Steady shear at ``rate``: the mean ``sigma_xy`` after the transient and its standard error
    over blocks of ``cfg['block']`` strain."""
    from .. import Simulator

    t0 = time.perf_counter()
    sim = Simulator(periodic_scene(side, {"k_a": k_a, "k_v": 1.0, "k_air": 0.1}, shear_rate=rate),
                    state=state)
    per_block = 4
    dt = cfg["block"] / rate / per_block
    n = round(cfg["strain_total"] / (cfg["block"] / per_block))
    skip = round(cfg["transient"] / (cfg["block"] / per_block))
    samples = []
    for k in range(n):
        sim.advance(dt)
        if k >= skip:
            samples.append(sim.stress()["shear"])
    s = np.array(samples)
    blocks = s[: len(s) // per_block * per_block].reshape(-1, per_block).mean(axis=1)
    err = float(blocks.std(ddof=1) / np.sqrt(len(blocks))) if len(blocks) > 1 else math.nan
    return {"rate": rate, "k_a": k_a, "sigma": float(s.mean()), "err": err, "blocks": len(blocks),
            "steps": sim.stats["steps"], "wall": time.perf_counter() - t0}


def herschel_bulkley(rows) -> dict:
    """Fit ``sigma = sigma_y + K rate^n`` weighted by the errors: values and standard errors."""
    from scipy.optimize import curve_fit

    x = np.array([r["rate"] for r in rows])
    y = np.array([r["sigma"] for r in rows])
    e = np.array([r["err"] for r in rows])
    e = np.where(np.isfinite(e) & (e > 0), e, max(float(np.nanmax(e)) if np.isfinite(e).any() else 1e-3, 1e-9))
    out = {"sigma_y": math.nan, "sigma_y_err": math.nan, "K": math.nan, "K_err": math.nan,
           "n": math.nan, "n_err": math.nan, "chi2_dof": math.nan}
    if len(x) < 3:
        return out

    def hb(r, sy, K, n):
        return sy + K * r ** n

    try:
        p, cov = curve_fit(hb, x, y, p0=(max(y.min() * 0.7, 1e-6), (y.max() - y.min()) * 3.0, 0.5),
                           sigma=e, absolute_sigma=True, maxfev=20000,
                           bounds=([-np.inf, 0.0, 0.01], [np.inf, np.inf, 2.0]))
    except (RuntimeError, ValueError):
        return out
    perr = np.sqrt(np.diag(cov))
    chi2 = float(np.sum(((hb(x, *p) - y) / e) ** 2)) / max(len(x) - 3, 1)
    out.update(sigma_y=float(p[0]), sigma_y_err=float(perr[0]), K=float(p[1]), K_err=float(perr[1]),
               n=float(p[2]), n_err=float(perr[2]), chi2_dof=chi2)
    return out


def flow_packing(cfg):
    """The flow curves' packing: quenched at ``phi_flow`` first (the same start for every rate)."""
    st, side = packing(cfg["flow_n"], cfg["phi_flow"], 7)
    sim, _, _ = quench(st, side, 1e-5, cfg["quench_t"] / 10)
    return sim.state, side


def aqs(state, side, k_a, cfg) -> dict:
    """Athermal quasi-static shear (Maloney and Lemaitre 2006; Peyneau and Roux 2008): the
    Lees-Edwards strain in steps of ``aqs_step``, each applied affinely and then quenched (``k_v =
    0``: the force balance the steady state of every rate tends to) to a largest force below
    ``aqs_tol``; over the last two thirds of ``aqs_strain``: the mean shear stress (the yield
    stress in the limit of vanishing rate), the mean pressure, and their standard errors over four
    blocks."""
    from .. import FoamState, Simulator

    t0 = time.perf_counter()
    eps, st = 0.0, state
    sig, P, steps = [], [], 0
    n = round(cfg["aqs_strain"] / cfg["aqs_step"])
    for k in range(n):
        eps += cfg["aqs_step"]
        pos = st.positions.copy()
        pos[:, 0] += cfg["aqs_step"] * (pos[:, 1] - 0.5 * side)
        sim = Simulator(periodic_scene(side, {"k_a": k_a, "k_v": 0.0, "k_air": 1.0}, strain=eps),
                        state=FoamState(pos, st.radii, ids=st.ids))
        chunk = 10.0
        while sim.time < cfg["quench_t"] / 20:
            if np.linalg.norm(sim.evaluate()["b"], axis=1).max() < cfg["aqs_tol"]:
                break
            sim.advance(chunk)
            chunk = min(2.0 * chunk, 200.0)
        steps += sim.stats["steps"]
        st = sim.state
        if k >= n // 3:
            s = sim.stress()
            sig.append(s["shear"])
            P.append(s["pressure"])

    def mean_err(x):
        x = np.asarray(x)
        b = np.array([blk.mean() for blk in np.array_split(x, 4) if len(blk)])
        return float(x.mean()), (float(b.std(ddof=1) / np.sqrt(len(b))) if len(b) > 1 else math.nan)

    (sm, se), (pm, pe) = mean_err(sig), mean_err(P)
    return {"sigma": sm, "err": se, "P": pm, "P_err": pe, "steps": steps,
            "wall": time.perf_counter() - t0}


def cohesion(cfg, say) -> list[dict]:
    """Section 4: at each ``k_a / k_r``, the quasi-static yield stress and pressure (:func:`aqs`)
    at each ``phi``, and the line ``sigma = c + mu P`` through them (weighted by the points'
    standard errors; parameter errors from the fit's covariance)."""
    out = []
    for k_a in cfg["attraction"]:
        pts = []
        for phi in cfg["cohesion_phis"]:
            st, side = packing(cfg["cohesion_n"], phi, 7)
            q, _, _ = quench(st, side, cfg["aqs_tol"], cfg["quench_t"] / 10)
            r = aqs(q.state, side, k_a, cfg)
            r["phi"] = phi
            pts.append(r)
            say(f"  cohesion k_a {k_a:g} phi {phi:.2f}: sigma_y {r['sigma']:.4g} +- {r['err']:.2g}, "
                f"P {r['P']:.4g} ({r['wall']:.1f} s)")
        x = np.array([p["P"] for p in pts])
        y = np.array([p["sigma"] for p in pts])
        e = np.array([p["err"] if np.isfinite(p["err"]) and p["err"] > 0 else 1e-4 for p in pts])
        fit = {"c": math.nan, "c_err": math.nan, "mu": math.nan, "mu_err": math.nan}
        if len(pts) >= 2 and np.ptp(x) > 0:
            A = np.c_[np.ones(len(x)), x] / e[:, None]
            coef, *_ = np.linalg.lstsq(A, y / e, rcond=None)
            cov = np.linalg.inv(A.T @ A)
            fit = {"c": float(coef[0]), "c_err": float(np.sqrt(cov[0, 0])), "mu": float(coef[1]),
                   "mu_err": float(np.sqrt(cov[1, 1]))}
        out.append({"k_a": k_a, "points": pts, **fit})
        say(f"  k_a/k_r {k_a:g}: cohesion {fit['c']:.3g} +- {fit['c_err']:.2g}, mu {fit['mu']:.3g}")
    return with_fixed_friction(out)


def with_fixed_friction(rows) -> list[dict]:
    """Adds ``c_fixed``: the cohesion with the friction coefficient held at the frictionless foam's
    (``mu_0``, the ``k_a = 0`` row's fit): the weighted mean of ``sigma_y - mu_0 P`` over the points,
    with its standard error. Where attraction keeps the pressure of every packing near the same
    value the free line cannot tell ``c`` from ``mu``; friction comes from the packing's geometry
    and attraction adds cohesion, so this is the robust figure (foamlab/rheology.py's table)."""
    base = next((r for r in rows if r["k_a"] == 0.0 and np.isfinite(r["mu"])), None)
    mu0 = base["mu"] if base is not None else LIT_MU
    for r in rows:
        v = np.array([p["sigma"] - mu0 * p["P"] for p in r["points"]])
        e = np.array([p["err"] if np.isfinite(p["err"]) and p["err"] > 0 else 1e-4 for p in r["points"]])
        w = 1.0 / e ** 2
        r["mu0"] = float(mu0)
        r["c_fixed"] = float(np.sum(w * v) / np.sum(w)) if len(v) else math.nan
        # the larger of the propagated error and the points' scatter about their mean
        spread = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0
        r["c_fixed_err"] = max(float(1.0 / np.sqrt(np.sum(w))) if len(v) else math.nan, spread)
    return rows


def herschel_bulkley_fixed(rows, sigma_y: float) -> dict:
    """``sigma - sigma_y = K rate^n`` with the yield stress given (from :func:`aqs`): ``K``, ``n``
    and their standard errors, a straight line in log-log weighted by the errors."""
    x = np.array([r["rate"] for r in rows])
    y = np.array([r["sigma"] for r in rows]) - sigma_y
    e = np.array([r["err"] for r in rows])
    ok = y > 0
    out = {"K": math.nan, "K_err": math.nan, "n": math.nan, "n_err": math.nan, "used": int(ok.sum())}
    if ok.sum() < 2:
        return out
    w = y[ok] / np.where(np.isfinite(e[ok]) & (e[ok] > 0), e[ok], 0.05 * y[ok])  # 1 / error of log y
    A = np.c_[np.ones(ok.sum()), np.log(x[ok])] * w[:, None]
    coef, *_ = np.linalg.lstsq(A, np.log(y[ok]) * w, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    out.update(K=float(np.exp(coef[0])), K_err=float(np.exp(coef[0]) * np.sqrt(cov[0, 0])),
               n=float(coef[1]), n_err=float(np.sqrt(cov[1, 1])))
    return out


# --------------------------------------------------------------------------------- writing

def _f(x, digits=3):
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    x = float(x)
    if math.isnan(x):
        return "n/a"
    return f"{x:.{digits}g}"


def table(headers, rows) -> str:
    out = ["| " + " | ".join(headers) + " |", "| " + " | ".join("---" for _ in headers) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def verdict(ok) -> str:
    return "agrees" if ok else "differs"


def write_markdown(path, cfg, info, jam, jfit, mod, gfit, flow, hb, attr, plot_name, static, hbf):
    lines = ["# The model's rheology, measured\n",
             f"Generated by `python -m foamlab {info['cmd']}` on {info['date']} in {info['wall']:.0f} s; "
             f"{info['machine']}; load average {info['load'][0]:.2f} at start, {info['load'][1]:.2f} "
             "at the end.\n",
             ("Periodic cubes (all three axes), a 50:50 mixture of radii 1 and 1.4 at random centres; "
             "lengths in the small radius, forces in `k_r` (= 1), so stresses are in `k_r / r^2` and "
             "times in seconds. `phi` is the spheres' volume fraction counted with their overlaps. "
             "Protocols and fits: foamlab/bench/rheology.py (its docstring).\n"),
             f"\n## 1. Jamming (k_a = 0, steepest descent to max force < {cfg['force_tol']:g})\n\n"]
    rows = [[_f(r["phi"]), r["seed"], _f(r["P"]), _f(r["z_all"]), _f(r["z"]), _f(r["rattlers"], 2),
             f"{r['fmax']:.1e}", _f(r["t"], 4), _f(r["wall"])] for r in jam]
    lines.append(table(["phi", "seed", "pressure P", "Z (all)", "Z (no rattlers)", "rattlers",
                        "max force", "quench s (simulated)", "wall s"], rows))
    lo, hi = LIT_PHI_J
    ok_j = (not math.isnan(jfit["phi_J"])) and lo - 0.02 <= jfit["phi_J"] <= hi + 0.02
    lines.append(
        f"\nFit `P = p_0 (phi - phi_J)` over the {jfit['jammed']} jammed packings: "
        f"**phi_J = {_f(jfit['phi_J'], 4)} +- {_f(jfit['phi_J_err'], 2)}**, p_0 = {_f(jfit['p0'])} +- "
        f"{_f(jfit['p0_err'], 2)}; `Z - 6 = z_0 (phi - phi_J)^0.5` with z_0 = {_f(jfit['z0'])}. "
        f"O'Hern et al. (2003) find phi_J = {lo}-{hi} for this mixture, Z = 6 at jamming rising as "
        f"(phi - phi_J)^0.5 and P linear in phi - phi_J for harmonic repulsion: foamlab "
        f"{verdict(ok_j)} on phi_J (within 0.02 of their range).\n")
    lines.append(f"\n## 2. Static shear modulus (strain {cfg['strain']:g}, quenched again)\n\n")
    lines.append(table(["phi", "seed", "phi - phi_J", "G", "P", "max force", "rearranged (left out)", "wall s"],
                       [[_f(m["phi"]), m["seed"], _f(m["dphi"]), _f(m["G"]), _f(m["P"]),
                         f"{m['fmax']:.1e}", "yes" if m.get("rearranged") else "", _f(m["wall"])]
                        for m in mod]))
    ok_g = (not math.isnan(gfit[1])) and abs(gfit[1] - LIT_G_EXPONENT) <= max(0.15, 2 * gfit[2])
    lines.append(f"\nFit `G = g_0 (phi - phi_J)^b`: **b = {_f(gfit[1])} +- {_f(gfit[2], 2)}**, "
                 f"g_0 = {_f(gfit[0])}. O'Hern et al. (2003): b = 0.5 for harmonic repulsion; foamlab "
                 f"{verdict(ok_g)} (the test: within 0.15 of it, or within two standard errors). "
                 + (f"The fit's exponent lies {abs(gfit[1] - LIT_G_EXPONENT) / gfit[2]:.1f} standard "
                    "errors from 0.5: the scaling is a law near phi_J, and far from it (phi 0.8-0.9) G "
                    "grows more slowly, which flattens a fit over the whole range; more packings near "
                    "jamming would tell. "
                    if ok_g and abs(gfit[1] - LIT_G_EXPONENT) > 2 * gfit[2] else "")
                 + ("" if ok_g else
                    f"Why, most likely: {cfg['n']} bubbles and {len(cfg['seeds'])} packings a volume "
                    "fraction, where O'Hern et al. averaged many packings of up to 1,024; close to "
                    "jamming the packings differ most, and the exponent moves with phi_J itself "
                    "(a shift of 0.005 in phi_J moves the lowest points' phi - phi_J by half).")
                 + " Packings whose stress fell or whose contact network changed by more than 0.5 % "
                 "under the strain (a rearrangement: a plastic event, not the modulus) are in the "
                 "table and left out of the fit.\n")
    lines.append(f"\n## 3. Flow curve (Lees-Edwards, phi = {cfg['phi_flow']}, {cfg['flow_n']} bubbles, "
                 f"k_v = 1, k_air = 0.1; strain {cfg['strain_total']:g}, averaged after "
                 f"{cfg['transient']:g}, blocks of {cfg['block']:g})\n\n")
    f0 = [r for r in flow if r["k_a"] == 0.0]
    lines.append(table(["shear rate 1/s", "sigma_xy", "standard error", "blocks", "steps", "wall s"],
                       [[_f(r["rate"]), _f(r["sigma"], 4), _f(r["err"], 2), r["blocks"], r["steps"],
                         _f(r["wall"])] for r in f0]))
    decades = math.log10(max(r["rate"] for r in f0) / min(r["rate"] for r in f0)) if f0 else 0.0
    q = static
    by_rate = sorted(f0, key=lambda r: r["rate"])
    slow_drop = 100.0 * (1.0 - by_rate[0]["sigma"] / by_rate[1]["sigma"]) if len(by_rate) > 1 else math.nan
    lines.append(
        f"\nThe limit of vanishing rate, by athermal quasi-static shear (steps of {cfg['aqs_step']:g} "
        f"to {cfg['aqs_strain']:g}, each quenched to max force < {cfg['aqs_tol']:g}; the same "
        f"packing): **sigma_y = {_f(q['sigma'])} +- {_f(q['err'], 2)}** at pressure {_f(q['P'])} "
        f"(sigma_y / P = {_f(q['sigma'] / q['P'] if q['P'] else math.nan)}; {q['steps']:,} steps, "
        f"{q['wall']:.0f} s).\n")
    ok_n = (not math.isnan(hbf["n"])) and LIT_HB_N[0] - 2 * hbf["n_err"] <= hbf["n"] <= LIT_HB_N[1] + 2 * hbf["n_err"]
    ok_y = (not math.isnan(hb["sigma_y"])) and hb["sigma_y"] > 2 * hb["sigma_y_err"]
    lines.append(
        f"\nHerschel-Bulkley `sigma = sigma_y + K rate^n` over {decades:.0f} decades of rate, two ways. "
        f"With sigma_y from the quasi-static shear: **K = {_f(hbf['K'])} +- {_f(hbf['K_err'], 2)}, "
        f"n = {_f(hbf['n'])} +- {_f(hbf['n_err'], 2)}** ({hbf['used']} rates). All three free: "
        f"sigma_y = {_f(hb['sigma_y'])} +- {_f(hb['sigma_y_err'], 2)}, K = {_f(hb['K'])} +- "
        f"{_f(hb['K_err'], 2)}, n = {_f(hb['n'])} +- {_f(hb['n_err'], 2)} (chi^2 per degree of freedom "
        f"{_f(hb['chi2_dof'], 2)}); the free fit {'resolves' if ok_y else 'does not resolve'} the yield "
        f"stress on its own: between the two slowest rates the stress still falls by {slow_drop:.0f} %, "
        "and a free three-parameter fit trades sigma_y against a smaller n. The "
        f"Durian-model literature reports a yield stress and n between {LIT_HB_N[0]} and {LIT_HB_N[1]}: "
        f"with the measured yield stress foamlab's n {verdict(ok_n)} (within two standard errors of "
        "that range).\n")
    lines.append(f"\n## 4. Attraction: cohesion and friction (sigma_y = c + mu P, quasi-static shear, "
                 f"{cfg['cohesion_n']} bubbles, phi {', '.join(f'{p:g}' for p in cfg['cohesion_phis'])})\n\n")
    rows4 = []
    for a in attr:
        pts = "; ".join(f"phi {p['phi']:g}: {p['sigma']:.3g} at P {p['P']:.3g}" for p in a["points"])
        rows4.append([_f(a["k_a"]), _f(a.get("c_fixed", math.nan)), _f(a.get("c_fixed_err", math.nan), 2),
                      _f(a["c"]), _f(a["c_err"], 2), _f(a["mu"]), _f(a["mu_err"], 2), pts])
    mu0 = attr[0].get("mu0", math.nan) if attr else math.nan
    lines.append(table(["k_a / k_r", f"**cohesion c (mu = {_f(mu0, 2)})**", "error", "c (free line)", "error",
                        "mu (free line)", "error", "points (sigma_y at pressure P)"], rows4))
    lines.append(
        f"\nThe cohesion in bold holds the friction coefficient at the frictionless foam's (mu = "
        f"{_f(mu0, 2)}, the first row's free line): friction comes from the packing's geometry and "
        "attraction adds cohesion, and where the attraction keeps every packing's pressure near the "
        "same value the free line cannot tell the two apart (its large errors). Its error is the larger "
        "of the propagated one and the points' scatter. Tewari and coworkers (2016) find this model's "
        "threshold rising linearly with attraction; compare the bold column's growth with k_a / k_r.\n")
    lines.append(
        "\nThe stresses are in `k_r / r_s^2` with `r_s` the small radius (the mixture's mean radius is "
        "1.2 r_s). Frictionless jammed packings yield at `sigma / P` about 0.1 with no cohesion "
        "(Peyneau and Roux 2008); the model's attraction adds a cohesion, the shear stress the foam "
        "bears at zero pressure, which is what lets a heap stand (foamlab/rheology.py, docs/model.md "
        "\"Gravity number\").\n")
    if plot_name:
        lines.append(f"\n![jamming, modulus and flow curve](img/{plot_name})\n")
    from ..state import atomic_write_bytes

    atomic_write_bytes(path, "".join(lines).encode())


def plot(path, jam, jfit, mod, gfit, flow, hb, static=None, hbf=None) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(1, 4, figsize=(16, 3.8))
    phis = np.array([r["phi"] for r in jam])
    ax[0].plot(phis, [r["z"] for r in jam], "o", label="Z (no rattlers)")
    ax[0].axhline(6.0, color="grey", lw=0.8, ls="--", label="isostatic 6")
    if not math.isnan(jfit["phi_J"]):
        ax[0].axvline(jfit["phi_J"], color="C3", lw=0.8, label=f"phi_J {jfit['phi_J']:.3f}")
    ax[0].set_xlabel("phi")
    ax[0].set_ylabel("Z")
    ax[0].legend(fontsize=7)
    ax[1].plot(phis, [r["P"] for r in jam], "o")
    if not math.isnan(jfit["phi_J"]):
        x = np.linspace(jfit["phi_J"], phis.max(), 20)
        ax[1].plot(x, jfit["p0"] * (x - jfit["phi_J"]), "-", color="C3", label="p0 (phi - phi_J)")
        ax[1].legend(fontsize=7)
    ax[1].set_xlabel("phi")
    ax[1].set_ylabel("pressure P")
    if mod:
        d, G = (np.array(v) for v in modulus_points(mod))
        ok = (d > 0) & (G > 0)
        ax[2].loglog(d[ok], G[ok], "o")
        if not math.isnan(gfit[1]):
            x = np.geomspace(d[ok].min(), d[ok].max(), 20)
            ax[2].loglog(x, gfit[0] * x ** gfit[1], "-", color="C3", label=f"slope {gfit[1]:.2f}")
            ax[2].loglog(x, gfit[0] * x[0] ** (gfit[1] - 0.5) * x ** 0.5, ":", color="grey", label="slope 0.5")
            ax[2].legend(fontsize=7)
    ax[2].set_xlabel("phi - phi_J")
    ax[2].set_ylabel("G")
    for k_a in sorted({r["k_a"] for r in flow}):
        rs = [r for r in flow if r["k_a"] == k_a]
        ax[3].errorbar([r["rate"] for r in rs], [r["sigma"] for r in rs], yerr=[r["err"] for r in rs],
                       fmt="o", label=f"k_a {k_a:g}")
    f0 = [r for r in flow if r["k_a"] == 0.0]
    if f0 and static is not None:
        ax[3].axhline(static["sigma"], color="grey", lw=0.8, ls="--", label="quasi-static sigma_y")
        if hbf is not None and not math.isnan(hbf["n"]):
            x = np.geomspace(min(r["rate"] for r in f0), max(r["rate"] for r in f0), 40)
            ax[3].plot(x, static["sigma"] + hbf["K"] * x ** hbf["n"], "-", color="C3",
                       label=f"sigma_y + K rate^n, n {hbf['n']:.2f}")
    ax[3].set_xscale("log")
    ax[3].set_xlabel("shear rate 1/s")
    ax[3].set_ylabel("sigma_xy")
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    from ..state import atomic_write_bytes

    atomic_write_bytes(path, buf.getvalue())
    return True


def machine() -> str:
    import numba

    cpu = platform.processor() or platform.machine()
    return (f"{os.cpu_count()} CPUs ({cpu}), Python {platform.python_version()}, numba "
            f"{numba.__version__} with {numba.get_num_threads()} threads")


# ------------------------------------------------------------------------------------- CLI

def parse(argv):
    p = Parser(prog=PROG, description="The model's jamming, shear modulus and flow curve in "
               "periodic boxes, against the literature (docs/rheology.md).")
    p.add_argument("--quick", action="store_true", help="small foams, few points (seconds to a minute)")
    p.add_argument("--out", default=None, help="folder for rheology.md and img/ (default docs/; "
                   "--quick: a new temporary folder)")
    p.add_argument("--from-json", default=None, metavar="FILE",
                   help="write rheology.md and the plot again from a run's rheology.json (no simulation)")
    return p.parse_args(argv)


def run(argv: list[str]) -> int:
    a = parse(argv)
    cfg = dict(QUICK if a.quick else FULL)
    out = a.out or (tempfile.mkdtemp(prefix="foamlab-rheology-") if a.quick else os.path.join(REPO, "docs"))
    check_writable_folder(out, "--out", PROG)
    os.makedirs(os.path.join(out, "img"), exist_ok=True)

    def say(text):
        print(text, flush=True)

    if a.from_json:
        return rewrite(a.from_json, out, say)
    load0 = os.getloadavg()
    t_start = time.perf_counter()
    say(f"{PROG}: {'quick' if a.quick else 'full'} run, writing to {out}")
    jam = jamming(cfg, say)
    jfit = fit_jamming(jam)
    say(f"  phi_J = {jfit['phi_J']:.4f} +- {jfit['phi_J_err']:.2g}")
    phi_j = jfit["phi_J"] if not math.isnan(jfit["phi_J"]) else LIT_PHI_J[0]
    mod = shear_modulus(jam, cfg, phi_j, say)
    gfit = power_law(*modulus_points(mod))
    state, side = flow_packing(cfg)
    flow = []
    for rate in cfg["rates"]:
        flow.append(flow_point(state, side, rate, 0.0, cfg))
        r = flow[-1]
        say(f"  flow k_a 0 rate {rate:g}: sigma {r['sigma']:.4g} +- {r['err']:.2g} ({r['wall']:.1f} s)")
    hb = herschel_bulkley(flow)
    say(f"  Herschel-Bulkley: sigma_y {hb['sigma_y']:.3g} +- {hb['sigma_y_err']:.2g}, n {hb['n']:.3g}")
    static = aqs(state, side, 0.0, cfg)
    hbf = herschel_bulkley_fixed(flow, static["sigma"])
    say(f"  quasi-static yield stress {static['sigma']:.4g} +- {static['err']:.2g} ({static['wall']:.1f} s); "
        f"with it K {hbf['K']:.3g}, n {hbf['n']:.3g} +- {hbf['n_err']:.2g}")
    attr = cohesion(cfg, say)
    for r in jam:
        r.pop("sim", None)
    info = {"cmd": shown_command(["bench", "rheology", *argv]),
            "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
            "wall": time.perf_counter() - t_start, "machine": machine(),
            "load": (load0[0], os.getloadavg()[0])}
    plot_name = "rheology.png" if plot(os.path.join(out, "img", "rheology.png"), jam, jfit, mod, gfit,
                                       flow, hb, static, hbf) else None
    md = os.path.join(out, "rheology.md")
    write_markdown(md, cfg, info, jam, jfit, mod, gfit, flow, hb, attr, plot_name, static, hbf)
    import json

    from ..state import atomic_write_bytes

    raw = {"config": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items()}, "info": info,
           "jamming": jam, "jamming_fit": jfit, "modulus": mod, "modulus_fit": list(gfit), "flow": flow,
           "herschel_bulkley": hb, "quasi_static": static, "herschel_bulkley_fixed": hbf,
           "cohesion": attr}
    atomic_write_bytes(os.path.join(out, "rheology.json"),
                       json.dumps(raw, indent=1, default=float).encode())
    say(f"wrote {md}" + (f" and img/{plot_name}" if plot_name else ""))
    return 0


def rewrite(path: str, out: str, say) -> int:
    """``--from-json``: the tables, fits and plot of a saved run again (the fits are recomputed)."""
    import json

    from ..cliutil import UsageError

    try:
        with open(path, encoding="utf-8") as f:
            raw = json.load(f)
        cfg, info = raw["config"], raw["info"]
        jam, mod, flow, static = raw["jamming"], raw["modulus"], raw["flow"], raw["quasi_static"]
        attr = raw["cohesion"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise UsageError(f"--from-json: cannot read a bench rheology result from {path}: {e}", PROG) from None
    jfit = fit_jamming(jam)
    gfit = power_law(*modulus_points(mod))
    hb = herschel_bulkley([r for r in flow if r["k_a"] == 0.0])
    hbf = herschel_bulkley_fixed([r for r in flow if r["k_a"] == 0.0], static["sigma"])
    attr = with_fixed_friction(attr)
    plot_name = "rheology.png" if plot(os.path.join(out, "img", "rheology.png"), jam, jfit, mod, gfit,
                                       flow, hb, static, hbf) else None
    md = os.path.join(out, "rheology.md")
    write_markdown(md, cfg, info, jam, jfit, mod, gfit, flow, hb, attr, plot_name, static, hbf)
    say(f"wrote {md} from {path}")
    return 0
