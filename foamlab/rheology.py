"""The model's measured yield behaviour, and the gravity number a scene can be steered by.

``python -m foamlab bench rheology`` (docs/rheology.md) measures, in periodic boxes under athermal
quasi-static shear, that the model's foam yields like a cohesive-frictional solid: its shear stress at
yield is ``sigma_y = c + mu P`` with a friction coefficient ``mu`` of about 0.08 (as for any
frictionless jammed packing, about 0.1) and a cohesion ``c`` that the attraction ``k_a`` gives it (with
``k_a = 0`` there is none). Forces between bubbles depend on overlaps relative to their radii
only, so stresses scale as ``k_r / r^2``: ``c = c~(k_a / k_r) k_r / r^2``.

**Gravity number** (docs/model.md "Gravity number"). A foam of ``n`` bubbles per unit volume, each
pulled by the force ``F_g`` (``foam.gravity``), weighs ``w = n |F_g|`` per unit volume; a column of
height ``H`` puts ``w H`` on its base. The number

    N_g = w H / c

compares that with the cohesion. A block with vertical sides stands while ``H`` is below Rankine's
critical height of a vertical cut in a cohesive-frictional material,
``H_c = 4 (c / w) tan(45 deg + atan(mu) / 2)`` (Rankine 1857; Terzaghi, *Theoretical Soil
Mechanics*, 1943, §67), that is while ``N_g < N_c = 4 tan(45 deg + atan(mu) / 2)`` (4.3 for
``mu = 0.079``); well above it the foam slumps and spreads, and without attraction it can keep no
height at all beyond a slope of ``atan(mu)`` (about 4.5 degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# bench rheology, section 4 (docs/rheology.md, 2026-12-16: 128 bubbles, phi 0.66-0.80, the cohesion
# with mu held at the frictionless foam's): cohesion c~ in k_r / r_s^2 at each k_a / k_r, for the
# bench's 50:50 mixture of radii r_s and 1.4 r_s (mean radius 1.2 r_s)
COHESION = ((0.0, 0.0), (0.1, 0.000325), (0.2, 0.000754), (0.4, 0.0017), (0.8, 0.00383),
            (1.6, 0.00646))
MU = 0.079               # sigma_y / P of the model's foam without attraction (the same section)
BENCH_MEAN_RADIUS = 1.2  # the bench mixture's mean radius in units of its small radius
CRITICAL = 4.0 * math.tan(math.radians(45.0) + 0.5 * math.atan(MU))  # Rankine's N_c (vertical face)


def cohesion(k_r: float, k_a: float, mean_radius: float) -> float:
    """The cohesion ``c`` of a foam of these coefficients and mean bubble radius (force per
    area), interpolated linearly in ``k_a / k_r`` through :data:`COHESION` (and continued along its
    last segment beyond it)."""
    kappa = k_a / k_r
    xs = np.array([p[0] for p in COHESION])
    ys = np.array([p[1] for p in COHESION])
    if kappa <= xs[-1]:
        c_t = float(np.interp(kappa, xs, ys))
    else:
        slope = (ys[-1] - ys[-2]) / (xs[-1] - xs[-2])
        c_t = float(ys[-1] + slope * (kappa - xs[-1]))
    # c~ is in k_r / r_s^2 with the bench's mean radius 1.2 r_s: in k_r / rbar^2 it is 1.2^2 c~
    return c_t * BENCH_MEAN_RADIUS ** 2 * k_r / mean_radius ** 2


@dataclass(frozen=True)
class GravityNumber:
    """``number`` = N_g (inf without cohesion, 0 without gravity); ``height`` the foam's height
    along gravity, ``weight`` w, ``cohesion`` c, ``hold_height`` Rankine's ``H_c`` (inf without
    gravity, 0 without cohesion), ``critical`` N_c, and ``hint``: the verdict in plain words."""

    number: float
    height: float
    weight: float
    cohesion: float
    hold_height: float
    critical: float
    hint: str


def hint_for(number: float, critical: float = CRITICAL) -> str:
    if number == 0.0:
        return "no gravity: the foam keeps any shape"
    if math.isinf(number):
        return "this foam will flow like a liquid (no attraction, so no cohesion to hold a shape)"
    if number < 0.5 * critical:
        return "this foam holds its shape"
    if number < critical:
        return "this foam holds its shape, close to slumping"
    if number < 4.0 * critical:
        return "this foam will slump into a lower heap"
    return "this foam will flow like a liquid"


def foam_extent(positions, radii, gravity) -> tuple[float, float]:
    """``(height along gravity, bubbles per unit volume)`` of a foam: the centres' extent along
    ``gravity`` plus a mean diameter, and the number of bubbles over the volume of their centres'
    convex hull grown by a mean radius all round (a box's volume when the hull is flat)."""
    p = np.asarray(positions, float).reshape(-1, 3)
    r = np.asarray(radii, float)
    if len(r) == 0:
        return 0.0, 0.0
    rbar = float(r.mean())
    g = np.asarray(gravity, float)
    gn = float(np.linalg.norm(g))
    axis = g / gn if gn > 0 else np.array([0.0, 0.0, -1.0])
    proj = p @ axis
    height = float(proj.max() - proj.min()) + 2.0 * rbar
    vol = None
    if len(r) >= 8:
        try:
            from scipy.spatial import ConvexHull

            hull = ConvexHull(p)
            vol = hull.volume + hull.area * rbar + 4.0 / 3.0 * math.pi * rbar ** 3  # grown by rbar
        except Exception:  # noqa: BLE001 - flat or degenerate: the box below
            vol = None
    if vol is None or vol <= 0:
        vol = float(np.prod(np.ptp(p, axis=0) + 2.0 * rbar))
    return height, len(r) / vol


def gravity_number(foam, positions, radii) -> GravityNumber:
    """N_g of a foam (``foam``: a scene's ``Foam``, for ``k_r``, ``k_a`` and ``gravity``) with
    these bubbles."""
    r = np.asarray(radii, float)
    g = float(np.linalg.norm(foam.gravity))
    if len(r) == 0 or g == 0.0:
        return GravityNumber(0.0, 0.0, 0.0, math.nan, math.inf, CRITICAL, hint_for(0.0))
    height, n = foam_extent(positions, r, foam.gravity)
    w = n * g
    c = cohesion(foam.k_r, foam.k_a, float(r.mean()))
    number = w * height / c if c > 0 else math.inf
    hold = CRITICAL * c / w if c > 0 else 0.0
    return GravityNumber(number, height, w, c, hold, CRITICAL, hint_for(number))
