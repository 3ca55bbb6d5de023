"""Subcycling: a bubble alone against the scene's objects takes steps of its own (§4.2, §4.4).

A bubble with no bubble neighbours (``|NB_i| = 0``) has a row of the §4.4 velocity system that no
other bubble enters: it moves with

    ``v_i = (F_g + sum_o (F^or_io + F^oa_io) + g_i) / (k_air + kof_i)``

(gravity, the repulsion and attraction of the surfaces it touches with ``c^o_nb = 1 / |NO_i|``, the
friction terms ``g_i = mean k_of w``, ``kof_i = mean k_of``; foamlab/sim/forces.py
``object_forces`` with no bubble contacts). Without viscosity its drag is small, so its stiffness
against a surface over its drag, ``mu_i = lam_i / D_i``, can be twenty times the foam's: in
``slide-3000``'s first frames one to three bubbles resting alone on the slope had ``mu`` 2,500
against at most 150 for the other 3,000, and set an explicit step of a fortieth of the one the
foam needs (docs/model.md, "What cohesion costs in steps").

With a fixed-step integrator (``euler``, ``heun``, ``ralston``, ``ab2``; the accuracy's
``subcycle``) the step is therefore chosen for the bubbles that have neighbours or touch nothing,
and each lone bubble whose ``mu_i h`` exceeds the stable ``2 cfl`` (``cfl`` for ``ab2``,
foamlab/sim/integrators.py), and each that is close to a
surface but not yet touching it (it may land within the step), is advanced over the step by Heun
substeps of its own, each at most ``2 cfl / mu`` and ``0.9 max_move r / |v|`` long, against
the same surfaces (a moving surface where its constant velocity puts it at each substep). In every
stage of the step its velocity is its mean velocity over the step, so the other bubbles' stages see
it where its substeps put it. Over the step the bubble is taken to stay alone: a neighbour it meets
is seen at the next step, as every contact is under an explicit step.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..geometry.surfaces import surface_distance
from ._jit import kernel
from .forces import clearance_bound, surface_terms

MAX_SUBSTEPS = 100_000  # per bubble and step: a guard, far above what a stable substep needs


@nb.njit(cache=True)
def lone_velocity(x, y, z, r, tau, kind, geom, coef, svel, gx, gy, gz, k_air):
    """``(v_x, v_y, v_z, mu)`` of a bubble with no bubble neighbours at ``p`` and time ``tau`` after
    the geometry ``geom`` (surfaces moving with ``svel``): the module docstring's ``v_i`` (the
    terms of foamlab/sim/forces.py ``surface_terms``) and its stiffness over its drag."""
    touching, fx, fy, fz, ko, wx, wy, wz, lam, _s = surface_terms(x, y, z, r, 0, tau, kind, geom, coef, svel)
    if touching == 0:
        return gx / k_air, gy / k_air, gz / k_air, 0.0
    inv = 1.0 / (k_air + ko / touching)
    return ((gx + fx + wx / touching) * inv, (gy + fy + wy / touching) * inv,
            (gz + fz + wz / touching) * inv, lam * inv)


@kernel
def subcycle(rows, pos, rad, h, kind, geom, coef, svel, gravity, k_air, cfl, max_move, k_out):
    """Advance each bubble ``rows[m]`` from ``pos`` over ``(0, h)`` by Heun substeps of
    :func:`lone_velocity` (module docstring) and write its mean velocity over the step into
    ``k_out[rows[m]]``. Returns the number of substeps taken."""
    total = 0
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for m in nb.prange(len(rows)):
        i = rows[m]
        r = rad[i]
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        tau = 0.0
        n = 0
        while h - tau > 1e-12 * h and n < MAX_SUBSTEPS:
            v1x, v1y, v1z, mu = lone_velocity(x, y, z, r, tau, kind, geom, coef, svel, gx, gy, gz, k_air)
            hs = h - tau
            if mu > 0.0:
                hs = min(hs, 2.0 * cfl / mu)
            speed = math.sqrt(v1x * v1x + v1y * v1y + v1z * v1z)
            if speed * hs > 0.9 * max_move * r:
                hs = 0.9 * max_move * r / speed
            if n == MAX_SUBSTEPS - 1:
                hs = h - tau
            x1, y1, z1 = x + hs * v1x, y + hs * v1y, z + hs * v1z
            v2x, v2y, v2z, _mu = lone_velocity(x1, y1, z1, r, tau + hs, kind, geom, coef, svel, gx, gy, gz,
                                               k_air)
            x += 0.5 * hs * (v1x + v2x)
            y += 0.5 * hs * (v1y + v2y)
            z += 0.5 * hs * (v1z + v2z)
            tau += hs
            n += 1
        inv = 1.0 / h
        k_out[i, 0] = (x - pos[i, 0]) * inv
        k_out[i, 1] = (y - pos[i, 1]) * inv
        k_out[i, 2] = (z - pos[i, 2]) * inv
        total += n
    return total


@nb.njit(cache=True)
def lone_rates(pos, rad, lam, D, n_nb, n_obj, kind, geom, margin, clear, t, speed):
    """``(rows, mu)``: the bubbles with no bubble neighbours that touch a surface or are within
    ``margin r`` of touching one (no step moves a bubble further: ``max_move``), and their
    ``lam_i / D_i``; ``inf`` for one not yet touching, which may meet the surface within the step
    and so is always subcycled (an explicit stage would see the contact only at its end, deep and
    stiff). New arrays: the evaluation's buffers are reused. One serial pass (most bubbles have
    neighbours and are passed over at once; a lone one that its clearance record, ``clear`` at
    ``t``, proves far from every surface too: foamlab/sim/forces.py ``clearance_bound``)."""
    n = len(rad)
    rows = np.empty(n, np.int64)
    mu = np.empty(n)
    m = 0
    for i in range(n):
        if n_nb[i] != 0:
            continue
        if n_obj[i] > 0:
            rows[m] = i
            mu[m] = lam[i] / D[i]
            m += 1
            continue
        if clearance_bound(clear, i, pos[i, 0], pos[i, 1], pos[i, 2], t, speed) >= margin * rad[i]:
            continue
        for k in range(len(kind)):
            s, _nx, _ny, _nz = surface_distance(kind, geom, k, pos[i, 0], pos[i, 1], pos[i, 2])
            if s < (1.0 + margin) * rad[i]:
                rows[m] = i
                mu[m] = np.inf
                m += 1
                break
    return rows[:m].copy(), mu[:m].copy()
