"""A slow, plain numpy/scipy reference of the §4 simulation model: the oracle for the numba kernels.

Everything here follows ``docs/model.md`` literally and is written to be read, not to be fast:
``scipy.spatial.cKDTree`` finds the overlapping pairs, ``np.bincount`` / ``np.add.at`` sum the
per-bubble terms, ``scipy.sparse`` holds the velocity matrix. Notation (Kück, Vogelgsang, Greiner,
GI 2002, §4):

- ``d_ij = |p_i - p_j|``, ``R_ij = r_i + r_j``, ``u_ij = (p_i - p_j) / d_ij``; ``j in NB_i`` when
  ``d_ij < R_ij``; ``n_i = |NB_i|``.
- Object surfaces (§4.2): signed distance ``s`` (positive on the free side) and unit normal ``n``
  into the free side; bubble i touches surface k (``k in NO_i``) when ``s_k < r_i``.
- ``F^ra_i`` (§4.4): repulsion + attraction from bubbles and from object surfaces.
- The massless velocity system (§4.4): ``A v = rhs`` with
  ``A = k_v L + diag(max(n_i, 1) (kof_i + k_air))``, ``rhs_i = max(n_i, 1) b_i``,
  ``b_i = F^ra_i + g_i + F_g``.

Public functions: :func:`contacts`, :func:`object_contacts`, :func:`evaluate`,
:func:`potential_energy`, :func:`velocities_cg`, :func:`step`, :class:`EulerCG`. The last is the
"straightforward cKDTree + scipy.sparse Jacobi-preconditioned CG" baseline that the benchmark
(``foamlab/bench/sim.py``) measures foamlab against, warm-started as a competent user would.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from ..geometry.periodic import PeriodicBox
from ..scene import Box, Convex, Plane, Prism, Scene, Sphere

__all__ = [
    "EulerCG", "Evaluation", "ObjectContacts", "contacts", "coincident_direction", "object_contacts",
    "periodic_contacts",
    "evaluate", "potential_energy", "velocity_matrix", "velocities_cg", "step",
]

COINCIDENT = 1e-12  # d_ij <= COINCIDENT * R_ij counts as coincident centres (docs/model.md)


# ------------------------------------------------------------------------------ bubble contacts

def contacts(positions, radii) -> np.ndarray:
    """All pairs ``(i, j)``, ``i < j``, with ``d_ij < r_i + r_j`` (§4.1: ``j in NB_i``).

    A cKDTree ``query_pairs`` at ``2 max(r)`` gives candidates, filtered by ``d_ij < r_i + r_j``.
    Returns a (P, 2) int64 array sorted by ``i``, then ``j``.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(len(p))
    if len(p) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    # scipy documents the pairs as i < j
    cand = cKDTree(p).query_pairs(2.0 * float(r.max()), output_type="ndarray").astype(np.int64)
    i, j = cand[:, 0], cand[:, 1]
    d2 = np.einsum("ij,ij->i", p[i] - p[j], p[i] - p[j])
    pairs = cand[d2 < (r[i] + r[j]) ** 2]
    return pairs[np.argsort(pairs[:, 0] * len(p) + pairs[:, 1], kind="stable")]


def periodic_contacts(box: PeriodicBox, positions, radii, time: float = 0.0):
    """Contacts in a periodic box, by brute force: every pair ``i < j`` and, for it, the nearest
    of the images of j (``j`` moved by ``a L_x`` in x, ``b`` boxes in y with the Lees-Edwards
    slide ``b delta(t)`` in x, ``c L_z`` in z; each count searched over the three values around
    the rough one, on the periodic axes only). Returns ``(pairs (P, 2), delta (P, 3) = p_i -
    image of p_j, k_y (P,) = b)`` for the pairs with ``|delta| < r_i + r_j``. Written to be
    checked by eye, not fast: O(N^2) pairs times 27 images."""
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(len(p))
    n = len(p)
    if n < 2:
        return np.zeros((0, 2), np.int64), np.zeros((0, 3)), np.zeros(0)
    L = box.length
    off = box.offset(time)
    i, j = np.triu_indices(n, 1)
    d0 = p[i] - p[j]
    best = np.full(len(i), np.inf)
    delta = np.zeros_like(d0)
    kys = np.zeros(len(i))
    rough_b = np.round(d0[:, 1] / L[1]) if box.axes[1] else np.zeros(len(i))
    for db in ((-1, 0, 1) if box.axes[1] else (0,)):
        b = rough_b + db
        dx = d0[:, 0] - b * off
        dy = d0[:, 1] - b * L[1]
        rough_a = np.round(dx / L[0]) if box.axes[0] else np.zeros(len(i))
        rough_c = np.round(d0[:, 2] / L[2]) if box.axes[2] else np.zeros(len(i))
        for da in ((-1, 0, 1) if box.axes[0] else (0,)):
            for dc in ((-1, 0, 1) if box.axes[2] else (0,)):
                e = np.stack([dx - (rough_a + da) * L[0], dy, d0[:, 2] - (rough_c + dc) * L[2]],
                             axis=1)
                dist = np.einsum("ij,ij->i", e, e)
                better = dist < best
                best[better] = dist[better]
                delta[better] = e[better]
                kys[better] = b[better]
    touch = best < (r[i] + r[j]) ** 2
    pairs = np.stack([i[touch], j[touch]], axis=1).astype(np.int64)
    return pairs, delta[touch], kys[touch]


def _pair_data(scene: Scene, p, r, time):
    """``(pairs, p_i - p_j per pair, k_y per pair)``: plain, or through the periodic box."""
    box = PeriodicBox.of(scene)
    if box is None:
        pairs = contacts(p, r)
        return pairs, p[pairs[:, 0]] - p[pairs[:, 1]], np.zeros(len(pairs))
    return periodic_contacts(box, p, r, time)


def coincident_direction(id_i, id_j) -> np.ndarray:
    """The fixed unit ``u_ij`` for coincident centres (docs/model.md, §4.1's division by zero).

    ``u_ij = s e(min id, max id)`` with ``s = +1`` when ``id_i < id_j`` else ``-1``, and ``e(a, b)``
    the unit vector with ``phi = 2 pi frac(0.6180339887 (7919 a + b))`` and
    ``cos(theta) = 2 frac(0.7548776662 (a + 104729 b)) - 1``. Antisymmetric: ``u_ji = -u_ij``.
    Vectorised over arrays of ids; returns (..., 3).
    """
    id_i = np.asarray(id_i, dtype=np.int64)
    id_j = np.asarray(id_j, dtype=np.int64)
    a = np.minimum(id_i, id_j)
    b = np.maximum(id_i, id_j)
    phi = 2.0 * np.pi * _frac(0.6180339887 * (a * 7919 + b).astype(float))
    cos_t = 2.0 * _frac(0.7548776662 * (a + b * 104729).astype(float)) - 1.0
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    e = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=-1)
    sign = np.where(id_i < id_j, 1.0, -1.0)
    return sign[..., None] * e


def _frac(x):
    return x - np.floor(x)


def _pair_geometry(positions, radii, ids, pairs, delta=None):
    """``d_ij``, ``R_ij`` and ``u_ij`` for each pair (coincident centres: :func:`coincident_direction`);
    ``delta``: the pairs' ``p_i - p_j`` when given (a periodic box's nearest images)."""
    i, j = pairs[:, 0], pairs[:, 1]
    if delta is None:
        delta = positions[i] - positions[j]
    d = np.linalg.norm(delta, axis=1)
    R = radii[i] + radii[j]
    coincident = d <= COINCIDENT * R
    u = np.empty_like(delta)
    ok = ~coincident
    u[ok] = delta[ok] / d[ok, None]
    if coincident.any():
        u[coincident] = coincident_direction(ids[i[coincident]], ids[j[coincident]])
    return d, R, u


# ----------------------------------------------------------------------------- object surfaces

@dataclass
class ObjectContacts:
    """The touching (bubble, surface) pairs, ``s_k < r_i`` (§4.2; docs/model.md "Objects").

    One row per contact: ``bubble`` index, signed distance ``s``, unit ``normal`` into the free side,
    and the surface's object coefficients ``k_r``, ``k_a``, ``k_of`` and velocity ``w``.
    """

    bubble: np.ndarray   # (C,) int64
    s: np.ndarray        # (C,)
    normal: np.ndarray   # (C, 3)
    k_r: np.ndarray      # (C,)
    k_a: np.ndarray      # (C,)
    k_of: np.ndarray     # (C,)
    w: np.ndarray        # (C, 3)


def _surfaces(scene: Scene, positions: np.ndarray, time: float):
    """Every contact surface of every object, evaluated at all bubbles: a list of
    ``(s (N,), n (N, 3), object)`` (docs/model.md "Objects"; moving objects at ``preset + w t``).

    - plane and containers: per half-space row ``(m, o)``: ``s = m . p - (o + m . w t)``, ``n = m``;
    - sphere obstacle (centre ``c + w t``, radius R): ``s = |p - c| - R``, ``n = (p - c)/|p - c|``,
      ``n = +z`` when ``p = c``.
    """
    out = []
    n_b = len(positions)
    for obj in scene.simulated_objects():
        w = np.asarray(obj.velocity, dtype=float)
        if isinstance(obj, Sphere):
            c = np.asarray(obj.center, dtype=float) + w * time
            delta = positions - c
            dist = np.linalg.norm(delta, axis=1)
            n = np.tile([0.0, 0.0, 1.0], (n_b, 1))
            ok = dist > 0
            n[ok] = delta[ok] / dist[ok, None]
            out.append((dist - obj.radius, n, obj))
        elif isinstance(obj, (Plane, Box, Prism, Convex)):
            for row in obj.halfspaces():
                m, o = np.asarray(row[:3], dtype=float), float(row[3])
                o_t = o + float(m @ w) * time
                out.append((positions @ m - o_t, np.broadcast_to(m, (n_b, 3)), obj))
        else:  # pragma: no cover - the scene schema has no other kinds
            raise TypeError(f"unknown object kind {type(obj).__name__}")
    return out


def object_contacts(scene: Scene, positions, radii, time: float = 0.0) -> ObjectContacts:
    """All (bubble, surface) contacts with ``s_k < r_i``, sorted by bubble, then surface order.

    Each surface's ``k_r`` and ``k_a`` are the object's own, or the foam's when the preset leaves
    them out (§4.2).
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(len(p))
    foam = scene.foam
    parts = {f: [] for f in ("bubble", "surface", "s", "normal", "k_r", "k_a", "k_of", "w")}
    for k, (s, n, obj) in enumerate(_surfaces(scene, p, time)):
        hit = np.flatnonzero(s < r)
        m = len(hit)
        parts["bubble"].append(hit)
        parts["surface"].append(np.full(m, k))
        parts["s"].append(s[hit])
        parts["normal"].append(np.asarray(n)[hit].reshape(m, 3))
        parts["k_r"].append(np.full(m, foam.k_r if obj.k_r is None else obj.k_r, dtype=float))
        parts["k_a"].append(np.full(m, foam.k_a if obj.k_a is None else obj.k_a, dtype=float))
        parts["k_of"].append(np.full(m, obj.k_of, dtype=float))
        parts["w"].append(np.tile(np.asarray(obj.velocity, dtype=float), (m, 1)))
    empty = {"bubble": np.zeros(0, np.int64), "surface": np.zeros(0, np.int64),
             "normal": np.zeros((0, 3)), "w": np.zeros((0, 3))}
    cat = {f: np.concatenate(v) if v else empty.get(f, np.zeros(0)) for f, v in parts.items()}
    order = np.lexsort((cat.pop("surface"), cat["bubble"]))
    cat["bubble"] = cat["bubble"].astype(np.int64)
    return ObjectContacts(**{f: v[order] for f, v in cat.items()})


# ------------------------------------------------------------------------------------- forces

@dataclass
class Evaluation:
    """Everything the model derives from one configuration (docs/model.md, §4.1-§4.4)."""

    pairs: np.ndarray        # (P, 2) bubble contacts, i < j
    n_nb: np.ndarray         # (N,) |NB_i|
    n_obj: np.ndarray        # (N,) |NO_i|
    F_ra: np.ndarray         # (N, 3) repulsion + attraction, bubbles and object surfaces
    kof: np.ndarray          # (N,) mean_{k in NO_i} k_of,k (0 if NO_i is empty)
    g: np.ndarray            # (N, 3) mean_{k in NO_i} k_of,k w_k (0 if NO_i is empty)
    b: np.ndarray            # (N, 3) F_ra + g + F_g
    A: sp.csr_matrix         # (N, N) k_v L + diag(max(n_i, 1) (kof_i + k_air))
    rhs: np.ndarray          # (N, 3) max(n_i, 1) b_i
    velocities: np.ndarray   # (N, 3) the solution of A v = rhs


def _forces(scene: Scene, positions, radii, ids, time, timings=None):
    """Contacts and right-hand side of §4.4 (no solve). Returns a dict of the Evaluation fields
    except ``A``, ``rhs`` and ``velocities``.

    Bubble pairs (§4.1), with ``c_nb = (1/n_i + 1/n_j)/2``, ``c_dist = (d - max r)/min r``:
        ``F^r_ij = k_r (1 - d_ij / R_ij) u_ij``,  ``F^a_ij = -k_a c_nb c_dist u_ij``
    (``F_ji = -F_ij``). Object surfaces (§4.2, mirror-image analogy), ``c^o_nb = 1/(n_i + |NO_i|)``:
        ``F^or_ik = k_r,k (1 - s_k/r_i) n_k``,  ``F^oa_ik = -k_a,k c^o_nb (2 s_k - r_i)/r_i n_k``.
    Friction (§4.2, eq. 1) enters as ``kof_i`` (matrix) and ``g_i`` (right-hand side).
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(len(p))
    ids = np.asarray(ids, dtype=np.int64).reshape(len(p))
    foam = scene.foam
    N = len(p)

    t0 = _time.perf_counter()
    pairs, delta, ky = _pair_data(scene, p, r, time)
    oc = object_contacts(scene, p, r, time)
    t1 = _time.perf_counter()

    i, j = pairs[:, 0], pairs[:, 1]
    n_nb = np.bincount(i, minlength=N) + np.bincount(j, minlength=N)
    n_obj = np.bincount(oc.bubble, minlength=N)

    # §4.1 bubble - bubble: repulsion and attraction along u_ij
    d, R, u = _pair_geometry(p, r, ids, pairs, delta)
    f = foam.k_r * (1.0 - d / R)
    if foam.k_a > 0:
        c_nb = 0.5 * (1.0 / n_nb[i] + 1.0 / n_nb[j])
        c_dist = (d - np.maximum(r[i], r[j])) / np.minimum(r[i], r[j])
        f = f - foam.k_a * c_nb * c_dist
    F_pair = f[:, None] * u
    F_ra = _scatter(i, F_pair, N) - _scatter(j, F_pair, N)

    # §4.2 object surfaces: repulsion, attraction, friction
    kb = oc.bubble
    if len(kb):
        rk = r[kb]
        c_o = 1.0 / (n_nb[kb] + n_obj[kb])
        fo = oc.k_r * (1.0 - oc.s / rk) - oc.k_a * c_o * (2.0 * oc.s - rk) / rk
        F_ra += _scatter(kb, fo[:, None] * oc.normal, N)
    touched = np.maximum(n_obj, 1)
    kof = np.bincount(kb, weights=oc.k_of, minlength=N).astype(float) / touched
    g = _scatter(kb, oc.k_of[:, None] * oc.w, N) / touched[:, None]

    b = F_ra + g + np.asarray(foam.gravity, dtype=float)
    box = PeriodicBox.of(scene)
    if box is not None and box.shear_rate != 0.0:
        # Lees-Edwards (docs/model.md): air drag against the streaming flow, and the neighbours'
        # images across y moving at v_j + k_y gamma L_y (k_y of j seen from i; -k_y from j)
        b[:, 0] += foam.k_air * box.streaming(p[:, 1])
        if foam.k_v > 0:
            shift = box.shear_rate * box.length[1]
            ky_sum = np.bincount(i, weights=ky, minlength=N) - np.bincount(j, weights=ky, minlength=N)
            b[:, 0] += foam.k_v * shift * ky_sum / np.maximum(n_nb, 1)
    if timings is not None:
        t2 = _time.perf_counter()
        timings["contacts"] = timings.get("contacts", 0.0) + (t1 - t0)
        timings["forces"] = timings.get("forces", 0.0) + (t2 - t1)
    return dict(pairs=pairs, n_nb=n_nb, n_obj=n_obj, F_ra=F_ra, kof=kof, g=g, b=b)


def _scatter(index, values, n) -> np.ndarray:
    """``out[k] = sum of values[m] over index[m] == k`` for (M, 3) values: ``np.bincount`` per axis."""
    cols = [np.bincount(index, weights=values[:, a], minlength=n) for a in range(3)]
    return np.stack(cols, axis=1).astype(float)  # (bincount of nothing is int)


def velocity_matrix(k_v: float, k_air: float, pairs, n_nb, kof) -> sp.csr_matrix:
    """``A = k_v L + diag(max(n_i, 1) (kof_i + k_air))`` (§4.4 multiplied row-wise by ``n_i``).

    ``L = D - W`` is the Laplacian of the contact graph (``W_ij = 1`` for each pair, ``D = diag(n)``).
    Symmetric positive definite when ``k_air > 0``.
    """
    N = len(n_nb)
    i, j = pairs[:, 0], pairs[:, 1]
    diag = k_v * n_nb + np.maximum(n_nb, 1) * (kof + k_air)
    rows = np.concatenate([i, j, np.arange(N)])
    cols = np.concatenate([j, i, np.arange(N)])
    vals = np.concatenate([np.full(2 * len(i), -k_v), diag])
    return sp.csr_matrix((vals, (rows, cols)), shape=(N, N))


def evaluate(scene: Scene, positions, radii, ids=None, time: float = 0.0) -> Evaluation:
    """Evaluate the whole §4 model at one configuration and solve the velocities directly.

    The velocities solve ``A v = rhs`` (§4.4) with a sparse LU (``scipy.sparse.linalg.splu``), or
    explicitly ``v_i = b_i / (kof_i + k_air)`` when ``k_v = 0``. ``ids`` default to ``0..N-1``.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if ids is None:
        ids = np.arange(len(p))
    foam = scene.foam
    e = _forces(scene, p, radii, ids, time)
    A = velocity_matrix(foam.k_v, foam.k_air, e["pairs"], e["n_nb"], e["kof"])
    rhs = np.maximum(e["n_nb"], 1)[:, None] * e["b"]
    if len(p) == 0:
        v = np.zeros((0, 3))
    elif foam.k_v == 0:
        v = e["b"] / (e["kof"] + foam.k_air)[:, None]
    else:
        v = spla.splu(A.tocsc()).solve(rhs)
    return Evaluation(A=A, rhs=rhs, velocities=v, **e)


# ------------------------------------------------------------------------------------- energy

def potential_energy(scene: Scene, positions, radii, time: float = 0.0) -> float:
    """``U = sum_pairs k_r R_ij/2 (1 - d_ij/R_ij)^2 + sum_{i, k in NO_i} k_r,k r_i/2 (1 - s_k/r_i)^2``.

    Its negative gradient is the total repulsion (bubbles §4.1 and object surfaces §4.2), not the
    attraction (docs/model.md "Energy").
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.asarray(radii, dtype=float).reshape(len(p))
    k_r = scene.foam.k_r
    pairs, delta, _ = _pair_data(scene, p, r, time)
    d = np.linalg.norm(delta, axis=1)
    R = r[pairs[:, 0]] + r[pairs[:, 1]]
    U = float(np.sum(k_r * R / 2 * (1 - d / R) ** 2))
    oc = object_contacts(scene, p, r, time)
    rk = r[oc.bubble]
    U += float(np.sum(oc.k_r * rk / 2 * (1 - oc.s / rk) ** 2))
    return U


# --------------------------------------------------------------------- the benchmark baseline

def velocities_cg(scene: Scene, positions, radii, ids=None, time: float = 0.0, rtol: float = 1e-6,
                  x0=None, timings=None, info=None) -> np.ndarray:
    """The §4.4 velocities by Jacobi-preconditioned conjugate gradients, one solve per component.

    ``scipy.sparse.linalg.cg`` on ``A v = rhs`` to relative residual ``rtol`` (``k_v = 0``: the
    explicit ``b / (kof + k_air)``). ``x0`` (N, 3) warm-starts; ``timings`` (a dict) accumulates
    seconds under ``contacts``, ``forces`` and ``solve``; ``info`` (a dict) gets ``iterations``.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if ids is None:
        ids = np.arange(len(p))
    foam = scene.foam
    e = _forces(scene, p, radii, ids, time, timings)
    t0 = _time.perf_counter()
    if foam.k_v == 0 or len(p) == 0:
        v = e["b"] / (e["kof"] + foam.k_air)[:, None]
        iters = 0
    else:
        A = velocity_matrix(foam.k_v, foam.k_air, e["pairs"], e["n_nb"], e["kof"])
        rhs = np.maximum(e["n_nb"], 1)[:, None] * e["b"]
        M = sp.diags(1.0 / A.diagonal())
        v = np.empty_like(rhs)
        iters = 0
        count = [0]

        def cb(_):
            count[0] += 1

        for c in range(3):
            start = None if x0 is None else np.asarray(x0, float)[:, c]
            v[:, c], status = spla.cg(A, rhs[:, c], x0=start, rtol=rtol, atol=0.0, M=M,
                                      maxiter=10 * len(p) + 100, callback=cb)
        iters = count[0]
    if timings is not None:
        timings["solve"] = timings.get("solve", 0.0) + (_time.perf_counter() - t0)
    if info is not None:
        info["iterations"] = iters
    return v


def step(scene: Scene, positions, radii, ids=None, time: float = 0.0, dt: float = 0.01,
         solver: str = "cg", timings=None, x0=None) -> np.ndarray:
    """One explicit Euler step ``p(t + dt) = p(t) + dt v(p(t))`` (§4.4: ``v = dp/dt``).

    ``solver`` is ``"cg"`` (:func:`velocities_cg`, rtol 1e-6, from ``x0`` or, without it, from
    zero: the *cold* start) or ``"direct"`` (:func:`evaluate`'s sparse LU). Returns the new
    positions (N, 3). The benchmark's baseline is :class:`EulerCG`, which warm-starts.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    if solver == "cg":
        v = velocities_cg(scene, p, radii, ids, time, timings=timings, x0=x0)
    elif solver == "direct":
        v = evaluate(scene, p, radii, ids, time).velocities
    else:
        raise ValueError(f"solver must be 'cg' or 'direct', got {solver!r}")
    return p + dt * v


class EulerCG:
    """The benchmark baseline as a competent numpy/scipy user writes it: explicit Euler steps
    (:func:`step`) whose CG solves start from the previous step's velocities (the velocities of a
    massless foam change little between steps, so the solve starts close to its answer).
    ``warm=False`` starts every solve from zero instead: the *cold* start, kept for comparison.

    ``stepper = EulerCG(scene, radii, ids); p = stepper.step(p, t, dt)``; ``last_velocities``
    holds the last solve's answer, ``iterations`` its CG iterations (all three components).
    """

    def __init__(self, scene: Scene, radii, ids=None, rtol: float = 1e-6, warm: bool = True):
        self.scene, self.radii, self.ids = scene, np.asarray(radii, float), ids
        self.rtol, self.warm = float(rtol), bool(warm)
        self.last_velocities = None
        self.iterations = 0

    def velocities(self, positions, time: float, timings=None) -> np.ndarray:
        info = {}
        x0 = self.last_velocities if self.warm else None
        v = velocities_cg(self.scene, positions, self.radii, self.ids, time, rtol=self.rtol, x0=x0,
                          timings=timings, info=info)
        self.last_velocities, self.iterations = v, info.get("iterations", 0)
        return v

    def step(self, positions, time: float, dt: float, timings=None) -> np.ndarray:
        p = np.asarray(positions, dtype=float).reshape(-1, 3)
        return p + dt * self.velocities(p, time, timings)
