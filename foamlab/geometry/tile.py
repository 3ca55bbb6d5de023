"""A periodic foam as the renderer and the exact films see it: one box of the infinite periodic foam
(a *tile*), or a block of ``nx x ny x nz`` boxes, cut out of it at the box's periodic faces.

A periodic scene (docs/model.md "Periodic boxes", foamlab/geometry/periodic.py) stands for a foam
repeated without end along its periodic axes; the simulator reports every centre wrapped into the
box. Drawn as they are, the wrapped spheres stick out of the box at one face and leave a gap at the
opposite one, and two bubbles that touch across a face (a film in the periodic foam) show as two
outer surfaces far apart. The tile instead is a cut through the infinite foam:

- the wrapped bubbles plus their images (:meth:`PeriodicBox.images`, ``depth`` = the largest radius)
  across every periodic face they reach over, so a bubble straddling a face appears on both sides
  of the box and the films between a bubble and an image across a face are films;
- every sphere clipped by the box's periodic faces as extra §4.6 half-spaces (``m . p >= o``, the
  way flatten.py clips a sphere by a plane object), so the tile has flat cut faces and nothing
  sticks out. The faces are clip half-spaces of the picture only; they are no simulation objects;
- where a ray crosses a cut face inside two overlapping spheres, §5's rules see their lens as they
  see two bubbles pressed against a glass wall (the separating film is placed halfway through what
  the cut left of the lens, and on the side of a face where the cut left the lens but not the film
  a ray can see a film that is not there). Rays that cross no face see exactly what they would see
  in the infinite foam: the cut changes nothing inside the box.

A block of tiles is the same construction for a larger box: ``lo + n L`` on each axis with the same
shear rate, a valid periodic description of the same foam (its lattice of images is a sublattice of
the box's), holding the ``nx ny nz`` copies of the wrapped bubbles, the copy ``j`` boxes up in y
shifted by ``j delta(t)`` in x under Lees-Edwards shear (and folded back into the block along x).
So the block shows the infinite foam cut to the block, with no duplicated sphere.

Render key ``periodic_view`` (foamlab/render_schema.py): ``"tile"`` (the default), ``{"tiles":
[nx, ny, nz]}`` or ``"off"`` (the wrapped spheres as they are).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import PresetError
from .periodic import PeriodicBox

MAX_TILES = 64  # nx ny nz at most


@dataclass
class PeriodicTile:
    """The spheres of a tile or block and its cut faces.

    ``positions`` (M, 3), ``radii`` (M,), ``index`` (M,) the state row each sphere is a copy of;
    ``halfspaces`` (K, 4) rows ``[mx, my, mz, o]`` (unit m, free side ``m . p >= o``), one for each
    face of the block on a periodic axis; ``lo``, ``hi`` the block (the box's own bounds on the
    axes that do not repeat); ``box`` the block as a :class:`PeriodicBox`."""

    positions: np.ndarray
    radii: np.ndarray
    index: np.ndarray
    halfspaces: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    box: PeriodicBox


def view_tiles(scene, view, path: str = "render.periodic_view") -> tuple | None:
    """The ``(nx, ny, nz)`` a validated ``periodic_view`` asks of ``scene``: ``(1, 1, 1)`` for
    ``"tile"``, None for ``"off"`` and for a scene without a periodic box (where ``"tile"`` changes
    nothing). ``{"tiles": ...}`` needs a periodic scene and 1 on every axis that does not repeat
    (a :class:`PresetError` at ``path`` otherwise)."""
    box = PeriodicBox.of(scene)
    if view is None:
        view = "tile"
    if isinstance(view, dict):
        tiles = tuple(int(n) for n in view["tiles"])
        if box is None:
            raise PresetError(path + ".tiles", "repeats the periodic box, but the scene has no "
                              "'periodic' key; use \"tile\" or \"off\" (both draw it as it is)")
        for a in range(3):
            if not box.axes[a] and tiles[a] != 1:
                raise PresetError(f"{path}.tiles[{a}]", f"must be 1: {'xyz'[a]} is not a periodic axis "
                                  f"of the box (periodic.axes {[bool(x) for x in box.axes]}), got {tiles[a]}")
        return tiles
    if box is None or view == "off":
        return None
    return (1, 1, 1)


def block_box(box: PeriodicBox, tiles=(1, 1, 1)) -> PeriodicBox:
    """The block of ``tiles`` boxes as one periodic box: ``[lo, lo + n L]``, the same axes and shear
    rate (its images one block up in y slide by ``n_y L_y`` times the strain, congruent modulo
    ``L_x`` to ``n_y delta(t)``: the same foam)."""
    lo, L = np.asarray(box.lo, float), box.length
    hi = lo + np.asarray(tiles, float) * L
    hi = np.where(np.asarray(tiles) == 1, np.asarray(box.hi, float), hi)  # the box's own bits at n = 1
    # replace: the axes, the shear and whatever else defines the images stay the box's
    return dataclasses.replace(box, lo=tuple(float(x) for x in lo), hi=tuple(float(x) for x in hi))


def face_halfspaces(box: PeriodicBox) -> np.ndarray:
    """(K, 4) the box's faces on its periodic axes as free-side half-spaces: ``x_a >= lo_a`` and
    ``-x_a >= -hi_a`` for each periodic axis ``a``."""
    rows = []
    for a in range(3):
        if box.axes[a]:
            e = np.zeros(3)
            e[a] = 1.0
            rows.append([*e, box.lo[a]])
            rows.append([*(-e), -box.hi[a]])
    return np.array(rows, float).reshape(-1, 4)


def periodic_tile(box: PeriodicBox, positions, radii, time: float, tiles=(1, 1, 1)) -> PeriodicTile:
    """The spheres of the block of ``tiles`` boxes cut out of the periodic foam (module docstring):
    the images, within the largest radius of a face of the block, of the wrapped bubbles in every
    box of the block, then those bubbles (``index`` says whose copy each sphere is). The images are
    complete when the largest radius is at most half the block's side, as the simulator's
    ``check_fits`` makes it (a quarter of the box)."""
    p = np.asarray(positions, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(-1)
    tiles = tuple(int(n) for n in tiles)
    if any(n < 1 for n in tiles) or int(np.prod(tiles)) > MAX_TILES:
        raise ValueError(f"tiles: integers >= 1, at most {MAX_TILES} boxes in all, got {tiles}")
    t = float(time)
    p, _ = box.wrap(p, t)  # the simulator's states are wrapped already (wrapping twice changes nothing)
    block = block_box(box, tiles)
    L, delta = box.length, box.offset(t)
    pos, idx = [], []
    rows = np.arange(len(r), dtype=np.int64)
    for k in range(tiles[2]):
        for j in range(tiles[1]):
            for i in range(tiles[0]):
                pos.append(p + np.array([i * L[0] + j * delta, j * L[1], k * L[2]]))
                idx.append(rows)
    core = np.concatenate(pos) if pos else np.zeros((0, 3))
    index = np.concatenate(idx) if idx else np.zeros(0, np.int64)
    core, _ = block.wrap(core, t)  # sheared copies (and any rounded onto hi) back into the block
    depth = float(r.max()) if len(r) else 0.0
    img, src = block.images(core, t, depth)
    # images first: where a ray enters an image and a bubble at the same cut face (a tie) the
    # shader takes the lower row as entered first, and the image usually leaves first (its centre
    # is beyond the face), so the film between them is seen (rule 5) rather than lost
    allpos = np.ascontiguousarray(np.concatenate([img, core]))
    index = np.concatenate([index[src], index]).astype(np.int64)
    return PeriodicTile(allpos, np.ascontiguousarray(r[index]), index, face_halfspaces(block),
                        np.asarray(block.lo, float), np.asarray(block.hi, float), block)


def scene_tile(scene, state, view, path: str = "render.periodic_view") -> PeriodicTile | None:
    """:func:`periodic_tile` of ``state`` for ``scene``'s ``periodic_view`` ``view``, or None when
    the picture shows the spheres as they are (no periodic box, or ``"off"``)."""
    tiles = view_tiles(scene, view, path)
    if tiles is None:
        return None
    return periodic_tile(PeriodicBox.of(scene), state.positions, state.radii, float(state.time), tiles)
