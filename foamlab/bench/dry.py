"""``python -m foamlab bench dry [--quick]``: how dry the model's foam gets as attraction grows.

A dry foam is one of polyhedral cells: its films meet three at a time along Plateau borders at
120 degrees and the liquid between the cells is almost gone (§3.2). The model's bubbles are spheres
that overlap; how close they come to that depends on ``k_a / k_r`` (two equal bubbles settle at
``d = r (k_r + k_a) / (k_r / 2 + k_a)``, docs/model.md, which reaches Plateau's ``d = r`` only as
``k_a / k_r`` grows without bound). For the ``dry`` preset's foam (400 bubbles, radii 0.6 +- 0.12,
``k_r = 10``, no gravity) at each ``k_a / k_r`` this measures, after ``seconds`` of simulated time:

- ``d / (r_i + r_j)``: the mean over the contacts (1 just touching; Plateau's 120 degrees for two
  equal bubbles at 0.5);
- the rim angle: where two bubbles' surfaces meet, the angle between them on the outside,
  ``180 - beta`` with ``cos beta = (r_i^2 + r_j^2 - d^2) / (2 r_i r_j)`` (0 for bubbles just
  touching, 120 at Plateau's rule for the films meeting at a rim);
- triples: of the triples of mutually touching bubbles, the share whose three spheres have a
  common region (only there do three films meet along a Plateau border, §3.2). Test: the point of
  the three radical planes' common line nearest the centres' plane has negative power (it lies in
  all three spheres), or one of the lens centres of a pair lies in the third sphere;
- the border angle: at the triples with a common region, the angles between the three films
  (radical planes) around their common line, ``180`` minus the angles of the centres' triangle;
  the mean absolute difference from 120;
- the union's volume fraction: the share of random points in the foam's core (a ball of 0.6 of
  the cluster's radius) that lie in at least one bubble (1 for a dry foam: no liquid left between
  the cells);
- the cost: steps and wall seconds of the run at the preset's ``balanced`` accuracy.

Output (``--out DIR``, default docs/; ``--quick``: a temporary folder): ``dry.md``.
"""

from __future__ import annotations

import datetime
import math
import os
import tempfile
import time

import numpy as np

from ..cliutil import Parser, check_writable_folder
from . import REPO, shown_command

PROG = "foamlab bench dry"
FULL = dict(ratios=(0.2, 0.4, 0.8, 1.6, 3.2, 6.4, 12.8), seconds=(1.0, 4.0), n=400)
QUICK = dict(ratios=(0.2, 0.8, 3.2), seconds=(0.5,), n=120)


def dry_scene(k_a_ratio: float, n: int):
    """The ``dry`` preset's foam with ``k_a = ratio k_r`` (and ``n`` bubbles in a box of the same
    packing), rendering settings dropped."""
    from .. import Scene

    d = Scene.load(os.path.join(REPO, "presets", "dry.json")).to_dict()
    d["foam"]["k_a"] = float(k_a_ratio) * d["foam"]["k_r"]
    ini = d["foam"]["initial"]
    side = (400 / n) ** (-1.0 / 3.0) * (ini["box"][1][0] - ini["box"][0][0])
    ini["count"] = int(n)
    ini["box"] = [[-side / 2] * 3, [side / 2] * 3]
    d["render"] = {}
    d["name"] = f"dry k_a/k_r {k_a_ratio:g}"
    return Scene.from_dict(d)


def contacts(pos, rad):
    """Pairs ``i < j`` with ``d < r_i + r_j`` (a cKDTree), and their distances."""
    from scipy.spatial import cKDTree

    if len(rad) < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    cand = cKDTree(pos).query_pairs(2.0 * float(rad.max()), output_type="ndarray")
    d = np.linalg.norm(pos[cand[:, 0]] - pos[cand[:, 1]], axis=1)
    keep = d < rad[cand[:, 0]] + rad[cand[:, 1]]
    return cand[keep].astype(np.int64), d[keep]


def rim_angles(d, ri, rj) -> np.ndarray:
    """Degrees between two touching spheres' surfaces where they meet, on the outside."""
    cos_beta = np.clip((ri ** 2 + rj ** 2 - d ** 2) / (2.0 * ri * rj), -1.0, 1.0)
    return 180.0 - np.degrees(np.arccos(cos_beta))


def triples(pairs, n):
    """Every triple (a < b < c) of mutually touching bubbles."""
    nb = [set() for _ in range(n)]
    for i, j in pairs.tolist():
        nb[i].add(j)
        nb[j].add(i)
    out = []
    for i, j in pairs.tolist():
        for k in nb[i] & nb[j]:
            if k > j:
                out.append((i, j, k))
    return np.array(out, np.int64).reshape(-1, 3)


def common_region(c, r) -> bool:
    """Whether three pairwise-overlapping spheres (centres ``c`` (3, 3), radii ``r``) share a
    point: the radical line's point in the centres' plane inside all three, or a pair's lens centre
    (on the line of centres, in their radical plane) inside the third."""
    # radical plane of spheres a, b: 2 (c_b - c_a) . x = |c_b|^2 - r_b^2 - |c_a|^2 + r_a^2
    A = np.array([2.0 * (c[1] - c[0]), 2.0 * (c[2] - c[0]), np.cross(c[1] - c[0], c[2] - c[0])])
    b = np.array([c[1] @ c[1] - r[1] ** 2 - c[0] @ c[0] + r[0] ** 2,
                  c[2] @ c[2] - r[2] ** 2 - c[0] @ c[0] + r[0] ** 2, np.cross(c[1] - c[0], c[2] - c[0]) @ c[0]])
    try:
        x = np.linalg.solve(A, b)
        if np.sum((x - c[0]) ** 2) < r[0] ** 2:
            return True
    except np.linalg.LinAlgError:
        pass
    for a, bb, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        e = c[bb] - c[a]
        dd = float(np.linalg.norm(e))
        t = (dd * dd + r[a] ** 2 - r[bb] ** 2) / (2.0 * dd * dd)  # radical plane along the line
        p = c[a] + t * e
        if np.sum((p - c[a]) ** 2) < r[a] ** 2 and np.sum((p - c[k]) ** 2) < r[k] ** 2:
            return True
    return False


def border_angles(c) -> np.ndarray:
    """The three angles between the films (radical planes) of a triple around their common line:
    180 minus the angles of the triangle of centres."""
    out = []
    for a, b, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        u, v = c[b] - c[a], c[k] - c[a]
        ang = math.degrees(math.acos(max(-1.0, min(1.0, float(u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))))))
        out.append(180.0 - ang)
    return np.array(out)


def union_fraction(pos, rad, rng, points=20000) -> float:
    """The share of random points in the foam's core (a ball of 0.6 of its radius about its centre)
    that lie in at least one bubble."""
    from scipy.spatial import cKDTree

    cm = pos.mean(axis=0)
    R = 0.6 * math.sqrt(5.0 / 3.0 * float(np.mean(np.sum((pos - cm) ** 2, axis=1))))
    u = rng.normal(size=(points, 3))
    u *= (R * rng.random(points) ** (1.0 / 3.0) / np.linalg.norm(u, axis=1))[:, None]
    q = cm + u
    tree = cKDTree(pos)
    near = tree.query_ball_point(q, float(rad.max()))
    inside = 0
    for k, idx in enumerate(near):
        if idx and np.any(np.sum((pos[idx] - q[k]) ** 2, axis=1) < rad[idx] ** 2):
            inside += 1
    return inside / points


def measure(state, rng) -> dict:
    pos, rad = state.positions, state.radii
    pairs, d = contacts(pos, rad)
    i, j = pairs[:, 0], pairs[:, 1]
    tr = triples(pairs, len(rad))
    common = [t for t in tr if common_region(pos[t], rad[t])]
    angles = np.concatenate([border_angles(pos[t]) for t in common]) if common else np.zeros(0)
    return {"contacts": len(pairs), "d_ratio": float(np.mean(d / (rad[i] + rad[j]))) if len(d) else math.nan,
            "rim": float(np.mean(rim_angles(d, rad[i], rad[j]))) if len(d) else math.nan,
            "triples": len(tr), "common": len(common),
            "share": len(common) / len(tr) if len(tr) else math.nan,
            "border_dev": float(np.mean(np.abs(angles - 120.0))) if len(angles) else math.nan,
            "union": union_fraction(pos, rad, rng)}


def run_ratio(ratio, cfg, rng, say) -> list[dict]:
    from .. import Simulator

    sim = Simulator(dry_scene(ratio, cfg["n"]), seed=0)
    rows, t_prev = [], 0.0
    wall = 0.0
    for sec in cfg["seconds"]:
        t0 = time.perf_counter()
        sim.advance(sec - t_prev)
        wall += time.perf_counter() - t0
        t_prev = sec
        m = measure(sim.state, rng)
        m.update(ratio=ratio, seconds=sec, steps=sim.stats["steps"], wall=wall,
                 bubbles=len(sim.state.radii))
        rows.append(m)
        say(f"  k_a/k_r {ratio:g} after {sec:g} s: d/(r_i+r_j) {m['d_ratio']:.3f}, rim {m['rim']:.1f} deg, "
            f"triples {m['common']}/{m['triples']}, union {m['union']:.3f}, {m['steps']} steps")
    return rows


def write_markdown(path, rows, info):
    from ..state import atomic_write_bytes

    head = ["k_a / k_r", "simulated s", "bubbles", "contacts", "mean d / (r_i + r_j)",
            "two equal bubbles' d / 2r", "rim angle deg (Plateau 120)", "triples with a common region",
            "border angle: mean abs deviation from 120 deg", "union's volume fraction (core)",
            "steps", "wall s"]
    lines = ["# How dry the model's foam gets\n\n",
             f"Generated by `python -m foamlab {info['cmd']}` on {info['date']} in {info['wall']:.0f} s "
             f"({info['machine']}). The `dry` preset's foam at each `k_a / k_r`, `balanced` accuracy; "
             "measures and their definitions: foamlab/bench/dry.py.\n\n",
             "| " + " | ".join(head) + " |\n", "| " + " | ".join("---" for _ in head) + " |\n"]
    for r in rows:
        k = r["ratio"]
        pair = (1.0 + k) / (0.5 + k) / 2.0  # d / 2r for two equal bubbles (docs/model.md)
        lines.append("| " + " | ".join([
            f"{k:g}", f"{r['seconds']:g}", str(r["bubbles"]), str(r["contacts"]), f"{r['d_ratio']:.3f}",
            f"{pair:.3f}", f"{r['rim']:.1f}", f"{r['common']} of {r['triples']} ({100 * r['share']:.0f} %)"
            if r["triples"] else "none", "n/a" if math.isnan(r["border_dev"]) else f"{r['border_dev']:.1f}",
            f"{r['union']:.3f}", str(r["steps"]), f"{r['wall']:.2f}"]) + " |\n")
    atomic_write_bytes(path, "".join(lines).encode())


def run(argv: list[str]) -> int:
    p = Parser(prog=PROG, description="How dry the model's foam gets as k_a / k_r grows (docs/dry.md).")
    p.add_argument("--quick", action="store_true", help="fewer bubbles and ratios (seconds)")
    p.add_argument("--out", default=None, help="folder for dry.md (default docs/; --quick: a temporary folder)")
    a = p.parse_args(argv)
    cfg = QUICK if a.quick else FULL
    out = a.out or (tempfile.mkdtemp(prefix="foamlab-dry-") if a.quick else os.path.join(REPO, "docs"))
    check_writable_folder(out, "--out", PROG)
    from .rheology import machine

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    rows = []
    for ratio in cfg["ratios"]:
        rows.extend(run_ratio(ratio, cfg, rng, lambda s: print(s, flush=True)))
    info = {"cmd": shown_command(["bench", "dry", *argv]), "machine": machine(),
            "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"), "wall": time.perf_counter() - t0}
    path = os.path.join(out, "dry.md")
    write_markdown(path, rows, info)
    print(f"wrote {path}")
    return 0
