"""Periodic boxes and Lees-Edwards sliding boundaries: the space a periodic foam lives in.

A scene's ``periodic`` key (foamlab/scene.py, docs/model.md "Periodic boxes") makes any of the three
axes of a box ``[lo, hi]`` periodic: a bubble near one face interacts with the images of the bubbles
near the opposite face, as if the box were repeated along that axis without end. With
``shear_rate`` (needs x and y periodic) the images above and below in y slide along x, Lees-Edwards
boundaries (Lees and Edwards 1972; LAMMPS ``fix deform ... remap v``, jax-md
``space.periodic_general``): the image of bubble j one box up in y sits at
``p_j + (delta(t), L_y, 0)`` and moves at ``v_j + (gamma L_y, 0, 0)``, with ``gamma`` the shear
rate and ``delta(t) = (strain + gamma t) L_y`` (modulo ``L_x``) the images' offset (``strain``:
a fixed shear to start from, or to hold with no rate). The foam then shears
steadily at ``gamma`` (the x velocity gained per unit of y) with no walls at all.

Conventions (every kernel follows them):

- the displacement between two bubbles is the *minimum image*: across y first (``k_y =
  round(dy / L_y)``, ``dy -= k_y L_y``, ``dx -= k_y delta``), then across x and z (``round``); so the
  box must be at least twice the longest interaction range on each periodic axis (checked:
  :meth:`PeriodicBox.check_fits`);
- the simulator keeps positions unwrapped (any image is as good as another: every displacement is
  a minimum image) and reports them wrapped into the box (:meth:`PeriodicBox.wrap`), a bubble
  wrapped across y under shear also shifted by ``-k_y delta`` in x and its velocity by
  ``-k_y gamma L_y``;
- :meth:`PeriodicBox.images` copies the bubbles near the faces across them (the neighbour list's
  ghosts, and the renderer's tiles).

``box_array(t)`` packs the box for the numba kernels: ``[L_x, L_y, L_z, 1/L_x, 1/L_y, 1/L_z,
delta(t), on]`` with ``1/L = 0`` on an axis that is not periodic and ``on = 0`` for a scene that is
not periodic at all (:func:`min_image` then returns the plain difference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import PresetError

NOT_PERIODIC = np.zeros(8)  # box_array of a scene without periodic boundaries


@nb.njit(cache=True, inline="always")
def min_image(dx, dy, dz, box):
    """The minimum-image displacement (docs/model.md "Periodic boxes") of a plain difference
    ``p_i - p_j``, and ``k_y``, how many boxes up in y the image of j lies (0 without a periodic
    y): the Lees-Edwards velocity shift of that image is ``k_y gamma L_y``."""
    if box[7] == 0.0:
        return dx, dy, dz, 0.0
    ky = np.floor(dy * box[4] + 0.5)
    dy -= ky * box[1]
    dx -= ky * box[6]
    dx -= box[0] * np.floor(dx * box[3] + 0.5)
    dz -= box[2] * np.floor(dz * box[5] + 0.5)
    return dx, dy, dz, ky


@nb.njit(cache=True, inline="always")
def separation(dx, dy, dz, box, periodic):
    """:func:`min_image`'s displacement when ``periodic``, else the plain difference (``box``
    unread). The pair kernels built for each kind of box (foamlab/sim/_jit.py ``specialised``)
    pass a compile-time constant, so a build for no box has no test of it in its pair loop."""
    if periodic:
        dx, dy, dz, _ = min_image(dx, dy, dz, box)
    return dx, dy, dz


def is_periodic(box: np.ndarray) -> bool:
    """Whether a :meth:`PeriodicBox.box_array` is a periodic box (``NOT_PERIODIC`` is not)."""
    return bool(box[7] != 0.0)


@dataclass(frozen=True)
class PeriodicBox:
    """The box ``[lo, hi]``, which of its axes are periodic, and the Lees-Edwards shear rate."""

    lo: tuple
    hi: tuple
    axes: tuple
    shear_rate: float = 0.0
    strain: float = 0.0  # the Lees-Edwards strain at t = 0 (a static shear when the rate is 0)

    @classmethod
    def of(cls, scene) -> PeriodicBox | None:
        """The scene's box, or None when the scene has no ``periodic`` key."""
        p = getattr(scene, "periodic", None)
        if p is None:
            return None
        return cls(tuple(float(x) for x in p.box[0]), tuple(float(x) for x in p.box[1]),
                   tuple(bool(a) for a in p.axes), float(p.shear_rate), float(p.strain))

    @property
    def length(self) -> np.ndarray:
        return np.subtract(self.hi, self.lo)

    @property
    def periodic(self) -> np.ndarray:
        return np.array(self.axes, bool)

    @property
    def volume(self) -> float:
        return float(np.prod(self.length))

    @property
    def sliding(self) -> bool:
        """Lees-Edwards: the images across y are offset in x (a shear rate or a strain)."""
        return self.shear_rate != 0.0 or self.strain != 0.0

    def offset(self, t: float) -> float:
        """``delta(t) = (strain + gamma t) L_y``: how far along x the image one box up in y has
        slid, in ``[0, L_x)``."""
        if not self.sliding:
            return 0.0
        L = self.length
        return float(np.mod((self.strain + self.shear_rate * t) * L[1], L[0]))

    def streaming(self, y) -> np.ndarray:
        """The imposed flow's x velocity at heights ``y``: ``gamma (y - y_c)``, ``y_c`` the box's
        middle (so the box as a whole does not move)."""
        yc = 0.5 * (self.lo[1] + self.hi[1])
        return self.shear_rate * (np.asarray(y, float) - yc)

    def box_array(self, t: float) -> np.ndarray:
        L = self.length
        inv = np.where(self.periodic, 1.0 / L, 0.0)
        return np.array([L[0], L[1], L[2], inv[0], inv[1], inv[2], self.offset(t), 1.0])

    def check_fits(self, reach: float, path: str = "periodic.box") -> None:
        """Every periodic side must be at least ``2 reach`` long (``reach``: the longest distance
        at which two bubbles interact or are listed), so that each pair has one nearest image."""
        L = self.length
        for a in range(3):
            if self.axes[a] and L[a] < 2.0 * reach:
                raise PresetError(path, f"the box is {L[a]:.4g} long along {'xyz'[a]}, less than "
                                  f"twice the interaction range ({2.0 * reach:.4g}: two largest "
                                  "radii plus the neighbour skin, twice over); make it larger or "
                                  "the bubbles smaller")

    def min_image(self, d: np.ndarray, t: float) -> np.ndarray:
        """numpy version of :func:`min_image` for (M, 3) differences ``p_i - p_j``."""
        d = np.array(d, dtype=float, copy=True).reshape(-1, 3)
        L = self.length
        if self.axes[1]:
            ky = np.floor(d[:, 1] / L[1] + 0.5)
            d[:, 1] -= ky * L[1]
            d[:, 0] -= ky * self.offset(t)
        for a in (0, 2):
            if self.axes[a]:
                d[:, a] -= L[a] * np.floor(d[:, a] / L[a] + 0.5)
        return d

    def wrap(self, pos: np.ndarray, t: float, vel: np.ndarray | None = None):
        """Positions (and velocities) with every centre moved into the box along the periodic
        axes (y first, with the Lees-Edwards shift of x and of the x velocity, then x and z).
        Returns ``(pos, vel)`` copies (``vel`` None when not given)."""
        p = np.array(pos, dtype=float, copy=True).reshape(-1, 3)
        v = None if vel is None else np.array(vel, dtype=float, copy=True).reshape(-1, 3)
        L, lo = self.length, np.asarray(self.lo)
        if self.axes[1]:
            ky = np.floor((p[:, 1] - lo[1]) / L[1])
            p[:, 1] -= ky * L[1]
            p[:, 0] -= ky * self.offset(t)
            if v is not None:
                v[:, 0] -= ky * self.shear_rate * L[1]
        for a in (0, 2):
            if self.axes[a]:
                p[:, a] -= L[a] * np.floor((p[:, a] - lo[a]) / L[a])
        for a in range(3):  # rounding can leave x == hi: fold it back to lo
            if self.axes[a]:
                p[:, a] = np.where(p[:, a] >= self.hi[a], p[:, a] - L[a], p[:, a])
        return p, v

    def images(self, pos: np.ndarray, t: float, depth: float):
        """Copies of the (wrapped) centres ``pos`` across every periodic face they lie within
        ``depth`` of, corners and edges included: ``(positions (G, 3), source index (G,))``.
        y first (an image across y slides by ``delta(t)`` in x and is folded back into the box
        along x), then x of everything so far, then z; so with ``depth`` at most half a side each
        point within ``depth`` of the box has exactly one copy per image it needs."""
        p = np.asarray(pos, dtype=float).reshape(-1, 3)
        src = np.arange(len(p))
        L, lo, hi = self.length, np.asarray(self.lo), np.asarray(self.hi)
        all_p, all_s = [p], [src]
        for a in (1, 0, 2):
            if not self.axes[a]:
                continue
            cp, cs = np.concatenate(all_p), np.concatenate(all_s)
            for sign, near in ((1.0, cp[:, a] < lo[a] + depth), (-1.0, cp[:, a] >= hi[a] - depth)):
                q = cp[near].copy()
                q[:, a] += sign * L[a]
                if a == 1 and self.sliding:
                    q[:, 0] += sign * self.offset(t)
                    if self.axes[0]:
                        q[:, 0] = lo[0] + np.mod(q[:, 0] - lo[0], L[0])
                all_p.append(q)
                all_s.append(cs[near])
        return np.concatenate(all_p[1:]) if len(all_p) > 1 else np.zeros((0, 3)), \
            np.concatenate(all_s[1:]) if len(all_s) > 1 else np.zeros(0, np.int64)
