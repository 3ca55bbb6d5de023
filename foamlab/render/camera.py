"""The camera: position, look-at point, up, vertical field of view, and an optional thin lens.

Pixel ``(x, y)`` (x right, y down, the image's row-major order) at sub-pixel offset ``(u, v)`` in
[0, 1) looks along ``normalise(f + a tan(fov/2) (2 (x + u)/W - 1) r + tan(fov/2) (1 - 2 (y + v)/H) u')``
with ``f`` the unit forward direction, ``r = f x up`` normalised, ``u' = r x f``, ``a = W / H``.

**Depth of field** (``aperture_radius`` > 0, :func:`lens_ray`): a thin lens of that radius at the
camera's position, in the plane of ``r`` and ``u'``, focused on the plane ``focus_distance`` in front
of it along ``f`` (default: the distance to the look-at point). The pinhole ray through a pixel
point meets that plane at ``P``; the lens ray starts at a point ``L`` of the lens disk drawn
uniformly (Shirley and Chiu's concentric map, 1997) and goes towards ``P``. So every point of the
focus plane is sharp and a point at distance ``z`` along ``f`` is spread over a disk of radius
``A |z - F| / z`` in the focus plane (``A`` the aperture radius, ``F`` the focus distance), as in
pbrt's and Mitsuba's ``thinlens`` cameras (the reference, foamlab/reference.py, uses Mitsuba's).
With ``aperture_radius`` 0 the camera is the pinhole above, and the image is what it was, bit for
bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..scene import Box, Convex, Prism, Sphere


def camera_array(cam: dict, width: int, height: int) -> np.ndarray:
    """(16,) float64: position, forward, right, true up, tan(fov/2), aspect, the lens radius (0: a
    pinhole) and the focus distance along forward."""
    pos = np.asarray(cam["position"], float)
    f = np.asarray(cam["look_at"], float) - pos
    f /= np.linalg.norm(f)
    up = np.asarray(cam.get("up", (0.0, 0.0, 1.0)), float)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    aperture, focus = lens(cam)
    return np.concatenate([pos, f, r, u, [math.tan(math.radians(cam["fov"]) / 2), width / height,
                                          aperture, focus]])


def lens(cam: dict) -> tuple[float, float]:
    """The resolved camera's thin lens: (aperture radius, 0 for a pinhole; focus distance along the
    view, by default the look-at point's, which lies on the view's axis)."""
    focus = cam.get("focus_distance")
    if focus is None:
        focus = np.linalg.norm(np.subtract(cam["look_at"], cam["position"]))
    return float(cam.get("aperture_radius", 0.0)), float(focus)


@njit(cache=True, _nrt=False)
def camera_ray(cam, px, py, width, height):
    """Unit direction of the ray through image point (px, py) in pixels (see module docstring)."""
    th = cam[12]
    a = (2.0 * px / width - 1.0) * th * cam[13]
    b = (1.0 - 2.0 * py / height) * th
    dx = cam[3] + a * cam[6] + b * cam[9]
    dy = cam[4] + a * cam[7] + b * cam[10]
    dz = cam[5] + a * cam[8] + b * cam[11]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@njit(cache=True, _nrt=False)
def concentric_disk(u1, u2):
    """A point of the unit disk from two uniform numbers, uniform in area (Shirley and Chiu 1997,
    "A low distortion map between disk and square")."""
    a = 2.0 * u1 - 1.0
    b = 2.0 * u2 - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0
    if abs(a) > abs(b):
        r, phi = a, 0.25 * math.pi * (b / a)
    else:
        r, phi = b, 0.5 * math.pi - 0.25 * math.pi * (a / b)
    return r * math.cos(phi), r * math.sin(phi)


@njit(cache=True, _nrt=False)
def lens_ray(cam, px, py, width, height, u1, u2):
    """Origin and unit direction ``(ox, oy, oz, dx, dy, dz)`` of the ray through image point (px,
    py) and lens point ``(u1, u2)`` in [0, 1)^2 (module docstring; the pinhole ray when the lens
    radius ``cam[14]`` is 0)."""
    dx, dy, dz = camera_ray(cam, px, py, width, height)
    lr = cam[14]
    if lr <= 0.0:
        return cam[0], cam[1], cam[2], dx, dy, dz
    s = cam[15] / (dx * cam[3] + dy * cam[4] + dz * cam[5])  # the focus plane along the pinhole ray
    fx, fy, fz = cam[0] + s * dx, cam[1] + s * dy, cam[2] + s * dz
    a, b = concentric_disk(u1, u2)
    a *= lr
    b *= lr
    ox = cam[0] + a * cam[6] + b * cam[9]
    oy = cam[1] + a * cam[7] + b * cam[10]
    oz = cam[2] + a * cam[8] + b * cam[11]
    ex, ey, ez = fx - ox, fy - oy, fz - oz
    n = math.sqrt(ex * ex + ey * ey + ez * ez)
    return ox, oy, oz, ex / n, ey / n, ez / n


def scene_up(scene) -> np.ndarray:
    """Up for framing: against gravity when the foam has gravity, else +z."""
    g = np.asarray(scene.foam.gravity, float)
    n = np.linalg.norm(g)
    return -g / n if n > 0 else np.array([0.0, 0.0, 1.0])


def _framed_block(scene, periodic_view):
    """The periodic block a picture of ``scene`` shows (a :class:`PeriodicBox`), or None."""
    from ..geometry.periodic import PeriodicBox
    from ..geometry.tile import block_box, view_tiles

    if PeriodicBox.of(scene) is None:
        return None
    if periodic_view is None:
        sec = scene.render if isinstance(scene.render, dict) else {}
        periodic_view = sec.get("periodic_view", "tile")
    tiles = view_tiles(scene, periodic_view)
    return None if tiles is None else block_box(PeriodicBox.of(scene), tiles)


def auto_frame(scene, state, fov: float, aspect: float, up=None, periodic_view=None) -> dict:
    """A camera that frames the foam (and the sphere obstacles and closed containers that are
    drawn): it looks at the centre of their bounding box from the front, 30 degrees above the
    horizontal and 25 degrees to the side, far enough that the bounding sphere fits the view.

    A periodic scene drawn as a tile or a block (``periodic_view``, default the scene's own
    ``render.periodic_view``; foamlab/geometry/tile.py) frames the tile or block: its bounds on the
    periodic axes, the foam's on the others."""
    lo, hi = [], []
    box = _framed_block(scene, periodic_view)
    if state is not None and len(state.radii):
        p, r = np.asarray(state.positions), np.asarray(state.radii)
        lo.append(np.min(p - r[:, None], axis=0))
        hi.append(np.max(p + r[:, None], axis=0))
        if box is not None:
            on = np.asarray(box.axes, bool)
            lo[-1] = np.where(on, box.lo, lo[-1])
            hi[-1] = np.where(on, box.hi, hi[-1])
    elif box is not None:
        lo.append(np.asarray(box.lo, float))
        hi.append(np.asarray(box.hi, float))
    for obj in scene.objects:
        if obj.surface_appearance() == "hidden":
            continue
        if isinstance(obj, Sphere):
            c = np.asarray(obj.center, float) + np.asarray(obj.velocity, float) * (state.time if state else 0)
            lo.append(c - obj.radius)
            hi.append(c + obj.radius)
        elif isinstance(obj, Box):
            lo.append(np.asarray(obj.min, float))
            hi.append(np.asarray(obj.max, float))
        elif isinstance(obj, Prism):
            c = np.asarray(obj.center, float)
            lo.append(c - [obj.radius, obj.radius, 0])
            hi.append(c + [obj.radius, obj.radius, obj.height])
        elif isinstance(obj, Convex) and not lo:
            pass
    if lo:
        lo, hi = np.min(lo, axis=0), np.max(hi, axis=0)
    else:
        lo, hi = -np.ones(3), np.ones(3)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    up_v = np.asarray(up, float) if up is not None else scene_up(scene)
    up_v = up_v / np.linalg.norm(up_v)
    side = np.cross(up_v, [1.0, 0.0, 0.0])
    if np.linalg.norm(side) < 1e-3:
        side = np.cross(up_v, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)  # for up = +z: +y
    front = np.cross(side, up_v)  # for up = +z: +x
    el, az = math.radians(30), math.radians(25)
    back = -side * math.cos(el) * math.cos(az) + front * math.cos(el) * math.sin(az) + up_v * math.sin(el)
    half = math.radians(fov) / 2
    half_min = min(half, math.atan(math.tan(half) * aspect))
    dist = radius / math.sin(half_min) * 1.02
    return {"position": (centre + back * dist).tolist(), "look_at": centre.tolist(),
            "up": up_v.tolist(), "fov": float(fov)}
