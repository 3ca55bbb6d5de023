"""The structural forces of §4.1–4.3, one small function per term, and the kernels that sum them.

Conventions (``u_ij`` from j towards i, ``R_ij = r_i + r_j``, surfaces, coincident centres) are in
docs/model.md. Each kernel also accumulates ``lam_i``, a bound on the stiffness a bubble feels
(``sum dF/dd`` over its contacts), from which the simulator derives a stable explicit step size.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._jit import kernel, run_length, specialised

from ..geometry.periodic import is_periodic, min_image, separation
from ..geometry.surfaces import HALFSPACE, SPHERE, surface_distance

# ---------------------------------------------------------------------------------- the terms


@nb.njit(cache=True, inline="always")
def repulsion(k_r, d, inv_R):
    """§4.1: ``F^r_ij = k_r (1/d - 1/R)(p_i - p_j) = k_r (1 - d/R) u_ij``; returns its size.
    Takes ``inv_R = 1 / R``, which the kernels also need for the stiffness ``2 k_r / R``."""
    return k_r * (1.0 - d * inv_R)


@nb.njit(cache=True, inline="always")
def attraction(k_a, inv_n_i, inv_n_j, d, r_max, inv_r_min):
    """§4.1: ``F^a_ij = k_a c_nb c_dist (p_j - p_i)/d``, ``c_nb = (1/|NB_i| + 1/|NB_j|)/2``,
    ``c_dist = (d - max r)/min r``; returns its size along ``-u_ij`` (negative pushes apart).
    Takes the reciprocals ``1/|NB_i|``, ``1/|NB_j|`` and ``1/min r``, which are per bubble (the
    kernel looks them up instead of dividing for every contact)."""
    c_nb = 0.5 * (inv_n_i + inv_n_j)
    return k_a * c_nb * (d - r_max) * inv_r_min


@nb.njit(cache=True, inline="always")
def object_repulsion(k_r, s, r):
    """§4.2 (mirror-image analogy, docs/model.md): ``F^or = k_r (1 - s/r) n``; returns its size."""
    return k_r * (1.0 - s / r)


@nb.njit(cache=True, inline="always")
def object_attraction(k_a, contacts, s, r):
    """§4.2: ``F^oa = -k_a c^o_nb (2s - r)/r n`` with ``c^o_nb = 1/(|NB_i| + |NO_i|)``;
    returns its size towards the surface."""
    return k_a * (2.0 * s - r) / (r * contacts)


@nb.njit(cache=True, inline="always")
def coincident_direction(id_i, id_j):
    """A fixed, antisymmetric unit vector for a pair with coincident centres (docs/model.md)."""
    a, b = min(id_i, id_j), max(id_i, id_j)
    sgn = 1.0 if id_i < id_j else -1.0
    f1 = 0.6180339887 * (a * 7919 + b)
    f2 = 0.7548776662 * (a + b * 104729)
    phi = 2.0 * np.pi * (f1 - np.floor(f1))
    ct = 2.0 * (f2 - np.floor(f2)) - 1.0
    st = np.sqrt(max(0.0, 1.0 - ct * ct))
    return sgn * st * np.cos(phi), sgn * st * np.sin(phi), sgn * ct


@nb.njit(cache=True, inline="always")
def _contact(pos, rad, ids, i, j, k_r, box):
    """(m, d_ij, u_ij, f, s) for a listed pair: ``m`` is 1 when i and j overlap
    (``d < r_i + r_j``) and 0 otherwise, the distance and unit vector from j towards i, and,
    weighted by ``m``, the repulsion's size ``f`` (:func:`repulsion`) and the pair's stiffness
    ``s = 2 k_r / R``. The kernels either skip ``m = 0`` or, in large foams (``branchless``, see
    BRANCHLESS_MIN), add every listed pair weighted by ``m``: a third to a half of the listed
    pairs do not touch, in no predictable order, and a mispredicted branch costs more than the
    arithmetic it would skip. Coincident centres (rare) get the fixed direction of
    docs/model.md. ``box``: periodic boundaries (the minimum image, foamlab/geometry/periodic.py;
    ``NOT_PERIODIC`` for none)."""
    R = rad[i] + rad[j]
    dx, dy, dz, _ = min_image(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2],
                              box)
    d2 = dx * dx + dy * dy + dz * dz
    m = 1 if d2 < R * R else 0
    d = np.sqrt(d2)
    inv_R = 1.0 / R
    f = m * repulsion(k_r, d, inv_R)
    s = m * 2.0 * k_r * inv_R
    if d <= 1e-12 * R:
        ux, uy, uz = coincident_direction(ids[i], ids[j])
        return m, d, ux, uy, uz, f, s
    inv = 1.0 / d  # one division for the three components
    return m, d, dx * inv, dy * inv, dz * inv, f, s


# -------------------------------------------------------------------------------- the kernels

# Below this many bubbles the contact kernels branch on "touching" (a small foam's pattern of
# contacts repeats from step to step and the branch predictor learns it); above it they weight by
# the overlap instead (measured: 0.6 x the time from 1,000 bubbles up, a toss-up at 400-700).
BRANCHLESS_MIN = 1000


# A bubble's record for the contact pass, written by find_contacts: x, y, z, r, 1/r, 1/|NB| (and two
# spare numbers: 64 bytes, one cache line). contact_forces gathers one record a contact instead of
# four arrays' entries (0.81 x the pass's time at N = 10,000, docs/performance.md).
PACK = 8


def find_contacts(pos, rad, inv_r, nl_start, nl_index, n_nb, inv_n, c_index, box, branchless, P):
    """The contacts ``NB_i`` (listed pairs with ``d < r_i + r_j``, §4.1): ``n_nb[i] = |NB_i|``
    (and ``inv_n[i] = 1 / |NB_i|``, 0 without contacts), their indices stored in place in the
    list's slots ``nl_start[i] .. nl_start[i] + n_nb[i]`` of ``c_index``, and each bubble's record
    ``P[i]`` (PACK). Only the squared distance is needed here; :func:`contact_forces` then works on
    the contacts alone (fewer than half the listed pairs). ``branchless``, ``box``: see
    :func:`_contact`. Built for each kind of box and ``branchless`` or not (:func:`_find_pass`:
    numba removes the tests of both from the pair loop)."""
    _find_pass(is_periodic(box), bool(branchless))(pos, rad, inv_r, nl_start, nl_index, n_nb, inv_n,
                                                   c_index, box, P)


def _make_find_pass(periodic, branchless):
    def find_contacts_pass(pos, rad, inv_r, nl_start, nl_index, n_nb, inv_n, c_index, box, P):
        for i in nb.prange(len(rad)):
            xi, yi, zi, ri = pos[i, 0], pos[i, 1], pos[i, 2], rad[i]
            c = nl_start[i]
            for k in range(nl_start[i], nl_start[i + 1]):
                j = nl_index[k]
                R = ri + rad[j]
                dx, dy, dz = separation(xi - pos[j, 0], yi - pos[j, 1], zi - pos[j, 2], box, periodic)
                touch = dx * dx + dy * dy + dz * dz < R * R
                if branchless:
                    c_index[c] = j  # written always, kept (c advances) only for a contact
                    c += 1 if touch else 0
                elif touch:
                    c_index[c] = j
                    c += 1
            m = c - nl_start[i]
            n_nb[i] = m
            w = 1.0 / m if m > 0 else 0.0
            inv_n[i] = w
            P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5] = xi, yi, zi, ri, inv_r[i], w

    return find_contacts_pass


_find_pass = specialised(_make_find_pass)


@nb.njit(cache=True, inline="always")
def _contact_sum(P, ids, c_start, n_nb, c_index, i, k_r, k_a, box, gravity, periodic, attract):
    """``F_g + sum_{j in NB_i} (F^r_ij + F^a_ij)`` and the stiffness bound ``lam_i`` of bubble i
    over its contacts, from the bubbles' records ``P`` (PACK; the same arithmetic as
    :func:`_contact`); the attraction only with ``attract``."""
    fx, fy, fz = gravity[0], gravity[1], gravity[2]
    l = 0.0
    xi, yi, zi, ri, iri, ini = P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5]
    for k in range(c_start[i], c_start[i] + n_nb[i]):
        j = c_index[k]
        rj = P[j, 3]
        R = ri + rj
        dx, dy, dz = separation(xi - P[j, 0], yi - P[j, 1], zi - P[j, 2], box, periodic)
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        inv_R = 1.0 / R
        f = repulsion(k_r, d, inv_R)
        s = 2.0 * k_r * inv_R
        if d <= 1e-12 * R:
            ux, uy, uz = coincident_direction(ids[i], ids[j])
        else:
            inv = 1.0 / d
            ux, uy, uz = dx * inv, dy * inv, dz * inv
        if attract:
            inv_r_min = max(iri, P[j, 4])
            f -= attraction(k_a, ini, P[j, 5], d, max(ri, rj), inv_r_min)
            s += k_a * (ini + P[j, 5]) * inv_r_min
        fx += f * ux
        fy += f * uy
        fz += f * uz
        l += s
    return fx, fy, fz, l


def contact_forces(P, ids, c_start, n_nb, c_index, k_r, k_a, gravity, F, lam, box):
    """``F_i = F_g + sum_{j in NB_i} (F^r_ij + F^a_ij)`` over the contacts of
    :func:`find_contacts` (:func:`repulsion`, and :func:`attraction` when ``k_a > 0``: it needs
    every neighbour's ``|NB_j|``, hence the separate pass before), and the stiffness bound
    ``lam_i`` (:func:`_contact_sum`). Built for each kind of box and with attraction or without
    (:func:`_forces_pass`)."""
    _forces_pass(is_periodic(box), bool(k_a != 0.0))(P, ids, c_start, n_nb, c_index, k_r, k_a,
                                                     gravity, F, lam, box)


def _make_forces_pass(periodic, attract):
    def contact_forces_pass(P, ids, c_start, n_nb, c_index, k_r, k_a, gravity, F, lam, box):
        for i in nb.prange(len(P)):
            fx, fy, fz, l = _contact_sum(P, ids, c_start, n_nb, c_index, i, k_r, k_a, box, gravity,
                                         periodic, attract)
            F[i, 0] = fx
            F[i, 1] = fy
            F[i, 2] = fz
            lam[i] = l

    return contact_forces_pass


_forces_pass = specialised(_make_forces_pass)


def repulsion_owned(pos, rad, ids, nl_start, nl_index, x_start, x_a, x_b, k_r, gravity, F, lam,
                    n_nb, box, tally=True, drag=0.0, v=None):
    """``F_i = F_g + sum_j F^r_ij`` over a half list (each pair once; for pipelines that need no
    contact graph: no attraction, no viscosity), each thread writing only the rows of its own run
    (``len(x_start) - 1`` runs of ``ceil(n / runs)`` rows): a pair within a run adds to both its
    bubbles (Newton's third law), a pair across two runs is taken by each run for its own bubble
    (``x_start, x_a, x_b``: :func:`foamlab.sim.neighbours.cross_pairs`, 1-2 % of the pairs at two
    runs). So there are no per-thread copies of the forces to clear and sum afterwards: 0.97-0.98 x
    the step at N = 100,000 and 36 bytes a bubble a thread less memory (docs/performance.md). With
    ``tally`` also the stiffness bound ``lam_i`` and the contact count ``|NB_i|`` (else both 0:
    without a stable-step cap, surfaces, a periodic box or ``evaluate()`` nothing reads them, and
    the pass does four updates a pair fewer). Every listed pair is added, weighted by its contact
    flag (:func:`_pair_push`), at every size: branching on the contact, as the other passes do
    below BRANCHLESS_MIN, took 1.3-1.4 x the time here even at 300 bubbles (docs/performance.md).

    With ``v`` (where nothing adds to the forces after this pass: no surfaces, no shear flow,
    and no velocity system: ``k_v = 0``), each run also turns its rows, complete once its pairs
    across runs are in, into the §4.4 velocities ``v_i = F_i / drag`` (``drag = k_air``, every
    bubble's ``D_i`` without surfaces) and works out
    :func:`foamlab.sim.velocity.explicit_velocities_bounded`'s two figures, which it returns
    (``max_i lam_i / drag``, ``max_i |v_i| / r_i`` or ``inf``; the same numbers bit for bit): the
    velocity pass and its parallel region a step fewer. Else it returns None.

    The pass is built for each combination of a periodic box or none, ``tally`` or not and ``v``
    or not (:func:`_owned_pass`): without the tests of the box and the tally in the pair loop,
    0.87 x the time of one build testing them, without the tally (N = 10,000;
    docs/performance.md)."""
    explicit = v is not None
    s, q, bad = _owned_pass(is_periodic(box), bool(tally), explicit)(
        pos, rad, ids, nl_start, nl_index, x_start, x_a, x_b, k_r, gravity, F, lam, n_nb, box,
        float(drag), v if explicit else _NO_V)
    if not explicit:
        return None
    return float(s), (float(np.sqrt(q)) if bad == 0 else np.inf)


_NO_V = np.zeros((0, 3))


def _make_owned_pass(periodic, tally, explicit):
    """:func:`repulsion_owned`'s pass for a periodic box or none, with its tally or without, and
    with the explicit velocities or without (compile-time constants: numba removes the branches on
    them)."""

    def repulsion_owned_pass(pos, rad, ids, nl_start, nl_index, x_start, x_a, x_b, k_r, gravity, F,
                             lam, n_nb, box, drag, v):
        n = len(rad)
        chunks = len(x_start) - 1
        size = run_length(n, chunks)
        s_max, q_max, bad = 0.0, 0.0, 0
        w = 1.0 / drag if explicit else 0.0
        for c in nb.prange(chunks):
            lo, hi = c * size, min(n, (c + 1) * size)
            for i in range(lo, hi):
                F[i, 0], F[i, 1], F[i, 2] = gravity[0], gravity[1], gravity[2]
                lam[i] = 0.0  # without the tally both stay 0
                n_nb[i] = 0
            for i in range(lo, hi):
                # i's own sums in registers, written once a row (0.89 x the time of adding to F[i]
                # pair by pair)
                xi, yi, zi, ri = pos[i, 0], pos[i, 1], pos[i, 2], rad[i]
                fx = fy = fz = 0.0
                li = 0.0
                mi = 0
                for k in range(nl_start[i], nl_start[i + 1]):
                    j = nl_index[k]
                    if j >= lo and j < hi:
                        m, gx, gy, gz, s = _pair_push(pos, rad, ids, i, j, xi, yi, zi, ri, k_r, box,
                                                      periodic)
                        fx += gx
                        fy += gy
                        fz += gz
                        _add_share(F, lam, n_nb, j, -gx, -gy, -gz, s, m, tally)
                        if tally:
                            li += s
                            mi += m
                _add_share(F, lam, n_nb, i, fx, fy, fz, li, mi, tally)
            for q in range(x_start[c], x_start[c + 1]):  # pairs across runs: the own bubble's half
                a = x_a[q]
                m, gx, gy, gz, s = _pair_push(pos, rad, ids, a, x_b[q], pos[a, 0], pos[a, 1], pos[a, 2],
                                              rad[a], k_r, box, periodic)
                _add_share(F, lam, n_nb, a, gx, gy, gz, s, m, tally)
            if explicit:  # the run's rows are complete: velocities.explicit_velocities_bounded
                for i in range(lo, hi):
                    vx, vy, vz = F[i, 0] * w, F[i, 1] * w, F[i, 2] * w
                    v[i, 0], v[i, 1], v[i, 2] = vx, vy, vz
                    r2 = (vx * vx + vy * vy + vz * vz) / (rad[i] * rad[i])
                    if not np.isfinite(r2):
                        bad += 1
                    else:
                        q_max = max(q_max, r2)
                    s_max = max(s_max, lam[i] / drag)
        return s_max, q_max, bad

    return repulsion_owned_pass


_owned_pass = specialised(_make_owned_pass)


@nb.njit(cache=True, inline="always")
def _add_share(F, lam, n_nb, i, fx, fy, fz, s, m, tally):
    """Bubble i's share of the half-list pass's sums: ``F_i += f`` and, with ``tally``,
    ``lam_i += s``, ``|NB_i| += m`` (``x + (-g)`` is ``x - g`` exactly: the same sums)."""
    F[i, 0] += fx
    F[i, 1] += fy
    F[i, 2] += fz
    if tally:
        lam[i] += s
        n_nb[i] += m


@nb.njit(cache=True, inline="always")
def _pair_push(pos, rad, ids, i, j, xi, yi, zi, ri, k_r, box, periodic):
    """``(m, F^r_ij (3 components), s)`` for a listed pair, i's centre and radius given: §4.1's
    ``F^r_ij = k_r (1/d - 1/R)(p_i - p_j)`` with ``1/d - 1/R = (R - d) / (d R)``, one division
    where :func:`_contact` takes two for ``1/R`` and ``1/d`` and then forms the unit vector
    (with i's sums kept in registers: 0.75 x the half-list pass's time with the tally at
    N = 10,000, 0.86 x at 100,000; without it 0.99 x and 0.94 x: docs/performance.md); ``m`` and
    the stiffness ``s = 2 k_r / R`` as there, weighted by ``m``. Coincident centres take
    :func:`_contact`'s fixed direction. ``periodic``: whether ``box`` is one
    (:func:`foamlab.geometry.periodic.separation`)."""
    R = ri + rad[j]
    dx, dy, dz = separation(xi - pos[j, 0], yi - pos[j, 1], zi - pos[j, 2], box, periodic)
    d2 = dx * dx + dy * dy + dz * dz
    m = 1 if d2 < R * R else 0
    d = np.sqrt(d2)
    if d <= 1e-12 * R:
        ux, uy, uz = coincident_direction(ids[i], ids[j])
        f = m * repulsion(k_r, d, 1.0 / R)
        return m, f * ux, f * uy, f * uz, m * 2.0 * k_r / R
    q = 1.0 / (d * R)
    g = m * k_r * (R - d) * q
    return m, g * dx, g * dy, g * dz, m * 2.0 * k_r * d * q


@nb.njit(cache=True, inline="always")
def surface_terms(x, y, z, r, n_nb, tau, kind, geom, coef, svel):
    """The §4.2 terms of the surfaces a bubble of radius r at p touches (s < r), with ``n_nb``
    bubble neighbours, ``tau`` after the geometry ``geom`` (each surface moved by its velocity
    times ``tau``): ``(|NO|, F_x, F_y, F_z, sum k_of, sum k_of w_x, sum k_of w_y, sum k_of w_z,
    lam^o, min_k s_k)``, F the repulsion and attraction summed, ``lam^o`` their stiffness, the last
    the distance to the nearest surface (``inf`` without surfaces)."""
    touching = 0
    s_min = np.inf
    for k in range(len(kind)):
        s, _nx, _ny, _nz = surface_distance(kind, geom, k, x - svel[k, 0] * tau, y - svel[k, 1] * tau,
                                            z - svel[k, 2] * tau)
        s_min = min(s_min, s)
        if s < r:
            touching += 1
    fx, fy, fz = 0.0, 0.0, 0.0
    ko, gx, gy, gz, l = 0.0, 0.0, 0.0, 0.0, 0.0
    if touching == 0:
        return 0, fx, fy, fz, ko, gx, gy, gz, l, s_min
    contacts = n_nb + touching
    for k in range(len(kind)):
        s, nx, ny, nz = surface_distance(kind, geom, k, x - svel[k, 0] * tau, y - svel[k, 1] * tau,
                                         z - svel[k, 2] * tau)
        if s >= r:
            continue
        f = object_repulsion(coef[k, 0], s, r)
        if coef[k, 1] != 0.0:
            f -= object_attraction(coef[k, 1], contacts, s, r)
            l += 2.0 * coef[k, 1] / (r * contacts)
        fx += f * nx
        fy += f * ny
        fz += f * nz
        l += coef[k, 0] / r
        ko += coef[k, 2]
        gx += coef[k, 2] * svel[k, 0]
        gy += coef[k, 2] * svel[k, 1]
        gz += coef[k, 2] * svel[k, 2]
    return touching, fx, fy, fz, ko, gx, gy, gz, l, s_min


# A bubble's clearance: ``clear[i] = (x, y, z, t, c)`` records that at the point (x, y, z) and time
# t the nearest surface was ``c + r_i`` away (``c = min_k s_k - r_i``; ``-inf``: nothing recorded).
# A surface's distance changes by at most as much as the centre moves (a half-space's and a sphere's
# distance are 1-Lipschitz in p), and a surface moves at most ``speed |t' - t|`` (its constant
# velocity), so ``c - |p - (x, y, z)| - speed |t' - t|`` bounds ``min_k s_k - r_i`` at p and t' from
# below. The kernels below skip the surfaces of a bubble this bound proves clear of all of them
# (most of a foam's bubbles, far from the walls) and refresh the record wherever they evaluate
# the surfaces: no list to build or keep valid, and a bubble that moves is simply looked at again.
CLEAR_EPS = 1e-9  # of the radius: what the bound must clear by (rounding)


@nb.njit(cache=True, inline="always")
def clearance_bound(clear, i, x, y, z, t, speed):
    """The lower bound on ``min_k s_k - r_i`` at p and t from bubble i's record (see above)."""
    dx, dy, dz = x - clear[i, 0], y - clear[i, 1], z - clear[i, 2]
    return clear[i, 4] - np.sqrt(dx * dx + dy * dy + dz * dz) - speed * abs(t - clear[i, 3])


@nb.njit(cache=True, inline="always")
def _record(clear, i, x, y, z, t, c):
    clear[i, 0], clear[i, 1], clear[i, 2], clear[i, 3], clear[i, 4] = x, y, z, t, c


@nb.njit(cache=True, inline="always")
def _surface_row(x, y, z, r, n_nb_i, i, kind, geom, coef, svel, clear, t, speed):
    """:func:`surface_terms` of bubble i at p (time ``t`` of ``geom``), unless its clearance
    record proves it clear of every surface (then no surface touches it); the record is refreshed
    wherever the surfaces are evaluated."""
    if clearance_bound(clear, i, x, y, z, t, speed) > CLEAR_EPS * r:
        return 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    touching, fx, fy, fz, ko, gx, gy, gz, l, s_min = surface_terms(x, y, z, r, n_nb_i, 0.0, kind, geom,
                                                                   coef, svel)
    _record(clear, i, x, y, z, t, s_min - r)
    return touching, fx, fy, fz, ko, gx, gy, gz, l


@kernel
def object_forces(pos, rad, n_nb, kind, geom, coef, svel, F, D, n_obj, lam, lam_obj, clear, t, speed):
    """Adds the object repulsion and attraction of every touching surface (s < r), and the
    friction terms of §4.2 over the touching surfaces: ``g_i = mean k_of w`` (the surfaces'
    velocities ``w``) into ``F`` and ``kof_i = mean k_of`` into the drag ``D``
    (:func:`surface_terms`). ``lam_obj[i]``: the surfaces' share of the stiffness ``lam[i]`` (for
    :func:`rigid_stiffest`). ``clear``: the bubbles' clearance records (above; ``t`` the time of
    ``geom``, ``speed`` the fastest surface's), read and refreshed. Returns ``max_i lam^o_i / D_i``,
    the bound on any cluster's rigid rate that decides whether :func:`rigid_stiffest` is needed."""
    m = 0.0
    for i in nb.prange(len(rad)):
        touching, fx, fy, fz, ko, gx, gy, gz, l = _surface_row(pos[i, 0], pos[i, 1], pos[i, 2], rad[i],
                                                               n_nb[i], i, kind, geom, coef, svel,
                                                               clear, t, speed)
        n_obj[i] = touching
        lam_obj[i] = l
        if touching == 0:
            continue
        F[i, 0] += fx + gx / touching
        F[i, 1] += fy + gy / touching
        F[i, 2] += fz + gz / touching
        d = D[i] + ko / touching
        D[i] = d
        lam[i] += l
        m = max(m, l / d)
    return m


@kernel
def keep_free(pos, kind, geom, rad, clear, t, speed):
    """Puts a centre that has crossed an object surface (``s < 0``) back on it, for every surface,
    three sweeps (a corner needs more than one); sphere obstacles first and half-spaces (planes,
    container faces) last, so that where they conflict (an obstacle pressing into a wall) the
    container wins. The springs of §4.2 are soft: an over-filled container would otherwise let
    bubbles through. A centre whose clearance record (:func:`object_forces`) proves it on the
    free side of every surface is passed over. Returns how many centres were moved."""
    moved = 0
    m = len(kind)
    spheres = 0
    for k in range(m):
        spheres += kind[k] == SPHERE
    for i in nb.prange(len(pos)):
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        if clearance_bound(clear, i, x, y, z, t, speed) + rad[i] > CLEAR_EPS * rad[i]:
            continue
        hit = 0
        for sweep in range(3):
            clean = True
            for group in range(1 if spheres == 0 else 0, 2):  # spheres, then half-spaces
                want = SPHERE if group == 0 else HALFSPACE
                for k in range(m):
                    if kind[k] != want:
                        continue
                    s, nx, ny, nz = surface_distance(kind, geom, k, x, y, z)
                    if s < 0.0:
                        x -= s * nx
                        y -= s * ny
                        z -= s * nz
                        clean = False
                        hit = 1
            if clean:
                break
        if hit:
            pos[i, 0], pos[i, 1], pos[i, 2] = x, y, z
        moved += hit
    return moved


@kernel
def pair_energy(pos, rad, nl_start, nl_index, k_r, half, box):
    """``sum over overlapping pairs k_r R/2 (1 - d/R)^2`` (each pair once: a full list's from
    its lower index, a half list's as listed)."""
    e = 0.0
    for i in nb.prange(len(rad)):
        for k in range(nl_start[i], nl_start[i + 1]):
            j = nl_index[k]
            if not half and j <= i:
                continue
            R = rad[i] + rad[j]
            dx, dy, dz, _ = min_image(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1],
                                      pos[i, 2] - pos[j, 2], box)
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d < R:
                e += 0.5 * k_r * R * (1.0 - d / R) ** 2
    return e


@kernel
def object_energy(pos, rad, kind, geom, coef):
    """``sum over touching surfaces k_r r/2 (1 - s/r)^2``."""
    e = 0.0
    for i in nb.prange(len(rad)):
        for k in range(len(kind)):
            s, nx, ny, nz = surface_distance(kind, geom, k, pos[i, 0], pos[i, 1], pos[i, 2])
            if s < rad[i]:
                e += 0.5 * coef[k, 0] * rad[i] * (1.0 - s / rad[i]) ** 2
    return e


@kernel(allocates=True)
def pair_virial(pos, rad, inv_r, ids, c_start, n_nb, inv_n, c_index, k_r, k_a, box):
    """``W_ab = sum over contacts, each pair once, of (p_i - p_j)_a F_ij,b`` (the minimum image in
    a periodic box; ``F_ij`` repulsion plus attraction on i from j, as :func:`contact_forces`):
    the contact part of the virial. The elastic stress is ``sigma = -W / V`` (foamlab/sim/stress.py)."""
    n = len(rad)
    W = np.zeros((n, 9))
    for i in nb.prange(n):
        for k in range(c_start[i], c_start[i] + n_nb[i]):
            j = c_index[k]
            if j <= i:
                continue
            m, d, ux, uy, uz, f, s = _contact(pos, rad, ids, i, j, k_r, box)
            if m == 0:
                continue
            if k_a != 0.0:
                inv_r_min = max(inv_r[i], inv_r[j])
                f -= attraction(k_a, inv_n[i], inv_n[j], d, max(rad[i], rad[j]), inv_r_min)
            # p_i - p_j = d u: the pair's virial d u (f u)
            u0, u1, u2 = ux, uy, uz
            W[i, 0] += d * u0 * f * u0
            W[i, 1] += d * u0 * f * u1
            W[i, 2] += d * u0 * f * u2
            W[i, 3] += d * u1 * f * u0
            W[i, 4] += d * u1 * f * u1
            W[i, 5] += d * u1 * f * u2
            W[i, 6] += d * u2 * f * u0
            W[i, 7] += d * u2 * f * u1
            W[i, 8] += d * u2 * f * u2
    return W.sum(axis=0).reshape(3, 3)


@kernel
def shear_flow(pos, c_start, n_nb, c_index, box, shear_rate, y_mid, k_air, k_v, F):
    """Lees-Edwards shear (docs/model.md "Periodic boxes"): adds to ``b_i`` the x force of the
    imposed flow. Air resistance acts against the bubble's velocity relative to the streaming
    flow ``u(y) = gamma (y - y_mid)``: ``+k_air u(y_i)``; and a neighbour seen across y as its
    image ``k_y`` boxes up moves at ``v_j + k_y gamma L_y``, so the viscosity's mean of the
    neighbours' velocities gains ``k_v gamma L_y (sum_j k_y,ij) / |NB_i|``."""
    for i in nb.prange(len(n_nb)):
        fx = k_air * shear_rate * (pos[i, 1] - y_mid)
        if k_v != 0.0 and n_nb[i] > 0:
            ky_sum = 0.0
            for k in range(c_start[i], c_start[i] + n_nb[i]):
                j = c_index[k]
                _, _, _, ky = min_image(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1],
                                        pos[i, 2] - pos[j, 2], box)
                ky_sum += ky
            fx += k_v * shear_rate * box[1] * ky_sum / n_nb[i]
        F[i, 0] += fx


@nb.njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(cache=True)
def rigid_stiffest(c_start, n_nb, c_index, lam_obj, D):
    """``max_c sum_{i in c} lam^o_i / sum_{i in c} D_i`` over the clusters ``c`` of more than one
    bubble (connected components of the contact graph) that touch a surface. :func:`stiffest`
    divides a bubble's stiffness by its drag plus ``k_v``, which holds for motion relative to its
    neighbours; a cluster moving against a surface as one body is not damped by viscosity at
    all, only by the air and the surfaces' friction (``D_i``), while the surfaces push it with
    their stiffness ``lam^o_i`` (the share of ``lam_i`` that :func:`object_forces` adds). This is
    the rigid mode's rate (an upper bound of it: the normals are taken as aligned). Serial
    union-find, one pass over the contacts."""
    n = len(D)
    parent = np.arange(n)
    for i in range(n):
        for k in range(c_start[i], c_start[i] + n_nb[i]):
            a, b = _root(parent, i), _root(parent, c_index[k])
            if a != b:
                parent[max(a, b)] = min(a, b)
    num = np.zeros(n)
    den = np.zeros(n)
    size = np.zeros(n, np.int64)
    for i in range(n):
        r = _root(parent, i)
        num[r] += lam_obj[i]
        den[r] += D[i]
        size[r] += 1
    m = 0.0
    for r in range(n):
        if size[r] > 1 and num[r] > 0.0:
            m = max(m, num[r] / den[r])
    return m


@nb.njit(cache=True, inline="always")
def stiffness_and_rate(lam, D, n_nb, k_v, n_obj, skip_lone, v, rad, i):
    """Bubble i's terms of :func:`stiffest`: ``(lam_i / drag_i``, or 0 where a lone bubble is left
    out, ``|v_i|^2 / r_i^2)``."""
    w = (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]) / (rad[i] * rad[i])
    if skip_lone and n_nb[i] == 0 and n_obj[i] > 0:
        return 0.0, w
    return lam[i] / (D[i] + (k_v if n_nb[i] > 0 else 0.0)), w


@kernel
def stiffest(lam, D, n_nb, k_v, n_obj, skip_lone, v, rad):
    """``max_i lam_i / (D_i + k_v [|NB_i| > 0])``, the stiffness over the drag each bubble feels
    (air, friction, and viscosity when it has neighbours): the stable explicit step is ``2 /``
    this. With ``skip_lone``, over the bubbles that have neighbours or touch no surface only (the
    others take substeps of their own: foamlab/sim/subcycle.py). In the same pass, for the
    integrator's move limit, ``max_i |v_i| / r_i`` of the velocities ``v`` (``inf`` when any is
    not finite). Returns both. Without viscosity the velocity pass works both out itself
    (velocity.explicit_velocities_bounded)."""
    m = 0.0
    q = 0.0
    bad = 0
    for i in nb.prange(len(lam)):
        s, w = stiffness_and_rate(lam, D, n_nb, k_v, n_obj, skip_lone, v, rad, i)
        if not np.isfinite(w):
            bad += 1
        else:
            q = max(q, w)
        m = max(m, s)
    return m, (np.sqrt(q) if bad == 0 else np.inf)
