"""Scene objects as surfaces: the contact surfaces of the simulation (§4.2, §6; conventions in
docs/model.md), which the renderer's flattening (flatten.py) and the exact films (films.py) clip by.

Every object becomes one or more surfaces, each with a signed distance ``s`` from a bubble centre
(positive on the free side) and a unit normal ``n`` into the free side:

- a plane: one half-space ``m . p >= o``;
- a box, prism or convex container: one half-space per face (free side: inside all of them);
- a sphere obstacle: ``s = |p - c| - R`` (free side: outside).

A moving object (constant ``velocity`` w) is at its preset place plus ``w t`` at time t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..scene import Sphere

HALFSPACE, SPHERE = 0, 1


@dataclass
class Surfaces:
    """Flat arrays the kernels read: ``geom`` (S, 4) = (m, o) or (c, R) at t = 0, ``kind`` (S,),
    ``coef`` (S, 3) = (k_r, k_a, k_of), ``velocity`` (S, 3), ``owner`` (S,) object index."""

    kind: np.ndarray
    geom: np.ndarray
    coef: np.ndarray
    velocity: np.ndarray
    owner: np.ndarray

    def __post_init__(self):
        self.moving = bool(self.velocity.any())  # asked twice a step: worked out once
        # the fastest surface's speed: no surface's distance from a point changes faster
        self.speed = float(np.sqrt((self.velocity ** 2).sum(axis=1)).max()) if self.count else 0.0

    @property
    def count(self) -> int:
        return len(self.kind)

    def at(self, t: float) -> np.ndarray:
        """The geometry at time t: half-space offsets move by ``m . w t``, sphere centres by ``w t``.
        Static surfaces return ``geom`` itself (read-only for the kernels)."""
        if not self.moving:
            return self.geom
        g = self.geom.copy()
        if t != 0 and self.count:
            hs = self.kind == HALFSPACE
            g[hs, 3] += np.einsum("ij,ij->i", g[hs, :3], self.velocity[hs]) * t
            g[~hs, :3] += self.velocity[~hs] * t
        return g


def compile_surfaces(objects, k_r: float, k_a: float) -> Surfaces:
    """Turn scene objects into :class:`Surfaces`; an object's own k_r / k_a default to the foam's."""
    kind, geom, coef, vel, owner = [], [], [], [], []
    for idx, o in enumerate(objects):
        c = (o.k_r if o.k_r is not None else k_r, o.k_a if o.k_a is not None else k_a, o.k_of)
        if isinstance(o, Sphere):
            rows, kinds = [[*o.center, o.radius]], [SPHERE]
        else:
            rows = o.halfspaces().tolist()
            kinds = [HALFSPACE] * len(rows)
        for r, k in zip(rows, kinds):
            kind.append(k)
            geom.append(r)
            coef.append(c)
            vel.append(o.velocity)
            owner.append(idx)
    return Surfaces(np.array(kind, np.int64), np.array(geom, float).reshape(-1, 4),
                    np.array(coef, float).reshape(-1, 3), np.array(vel, float).reshape(-1, 3),
                    np.array(owner, np.int64))


@nb.njit(cache=True, inline="always")
def surface_distance(kind, geom, k, x, y, z):
    """(s, nx, ny, nz) of surface ``k`` (``kind[k]``, ``geom[k]``): the signed distance from
    (x, y, z) and the unit normal into the free side. Takes the whole arrays and the index rather
    than a row view made per bubble and surface."""
    if kind[k] == HALFSPACE:
        return (geom[k, 0] * x + geom[k, 1] * y + geom[k, 2] * z - geom[k, 3], geom[k, 0],
                geom[k, 1], geom[k, 2])
    dx, dy, dz = x - geom[k, 0], y - geom[k, 1], z - geom[k, 2]
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if d <= 1e-300:
        return -geom[k, 3], 0.0, 0.0, 1.0
    return d - geom[k, 3], dx / d, dy / d, dz / d
