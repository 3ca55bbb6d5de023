"""The built-in procedural studio (``render.environment`` kind ``studio``): a photographer's
product set at infinity that needs no file.

It is a function of direction baked once into an equirectangular float32 texture (``H x W = 512 x
1024``, 0.35 degrees a texel, enough for sharp reflections in films) in the same convention as a
``map`` (foamlab/render/lights.py): the texture is the studio in its own frame (``y`` = ``up``), and
``lights.map_frame(up, rotation)`` turns it into the world; from then on it is a map (kind
``ENV_MAP`` in the walk's tuple), so foamlab's lookup, Mitsuba's ``envmap`` and any importance
sampling of a map see the same pixels.

Directions below are given as (azimuth, elevation) in degrees for ``up`` = +z and ``rotation`` 0:
the azimuth is measured from world +x towards world +y, the elevation from the horizon towards
``up`` (``rotation`` adds to the azimuth). The set is arranged for a camera on the -y side looking
towards +y, as foamlab's automatic framing (which looks from azimuth 295, 30 degrees up) and the
``glass`` preset do: the backdrop lies behind the subject, towards +y (azimuth 90).

| part | centre (az, el) | size (half-angles w x h) | radiance (linear RGB) | why |
| --- | --- | --- | --- | --- |
| key box | 240, 50 | 16 x 12 (0.23 sr) | 10 x (1.0, 0.97, 0.92) | front-left, above: where the default key light comes from (azimuth 239, elevation 60), so films and glass show one soft highlight where the lights put their specular one; bright and moderate in size, so in an integrating renderer (the reference) diffuse surfaces are lit mostly by it |
| fill box | 325, 15 | 20 x 14 (0.33 sr) | 2.4 x (0.96, 1.0, 1.04) | front-right, low, a quarter of the key, slightly cool: opens the other side; the ``glass`` preset's front facets show it as two soft columns |
| two strips | 55 and 125, 24 | 5 x 24 (0.14 sr each) | 6 (white) | behind the subject on either side, standing on the horizon (elevation 0 to 48), tall and narrow and outside a 40-degree view towards +y: bubble films and glass walls reflect them near their silhouettes, at grazing angles where the Fresnel reflectance is high, as long bright edge highlights (at 90 +- 35 degrees they light both edges of the ``glass`` preset's 24-sided glass) |
| backdrop | upper hemisphere | | ``backdrop`` x g x h | a grey sweep: ``g = 0.15 + 0.85 (1 - sin el)^2`` falls from 1 at the horizon to 0.15 at the zenith, ``h = 0.4 + 0.6 ((1 + d . back) / 2)^1.5`` from 1 behind the subject (azimuth 90, at the horizon) to 0.4 in front, so the background is not flat and the top stays dark |
| floor | lower hemisphere | | ``floor`` x (0.5 + 0.5 (1 - abs(sin el))^2) x (0.6 + 0.4 max(d . back, 0)^2) | a neutral warm grey, brighter towards the horizon (at every azimuth) and behind the subject, so a camera looking down on the foam sees it darken towards the bottom of the picture |

Floor and backdrop are blended with a smoothstep over +-4 degrees around the horizon (a seamless
cyclorama rather than a line). Every box is a rectangle facing the subject, bounded in the two
angles ``atan2(d . a, d . c)`` and ``atan2(d . b, d . c)`` (``c`` its centre direction, ``a``
horizontal, ``b`` towards ``up``), with a smoothstep edge 1.5 degrees wide (about four texels, so
bilinear lookup and importance sampling see no step) and a gentle fall-off inside, like a diffusion
panel's: 90 % at the middle of its sides, 80 % at its corners. The texture is finite and
non-negative. A bake takes 0.07-0.12 s on a 2-core machine (vectorised numpy, only the cone around
each box evaluated); textures are cached per (``floor``, ``backdrop``), as they do not depend on
``rotation`` or ``up``.
``intensity`` multiplies everything (in lights.environment_map, as for a map).

In foamlab's §5 picture an opaque object takes the environment in its normal's direction,
``E(n)`` (docs/render.md), so a diffuse object shows the boxes as bright patches with the boxes'
edges; the reference integrates them. The presets with opaque objects (``slide``, ``slide-3000``)
keep the sky for that reason.
"""

from __future__ import annotations

import math
import threading

import numpy as np

ROWS, COLS = 512, 1024
DEFAULT_FLOOR = (0.26, 0.25, 0.235)
DEFAULT_BACKDROP = (0.2, 0.2, 0.2)
EDGE_DEG = 1.5  # width of a box's smooth edge
HORIZON_DEG = 4.0  # floor and backdrop blend over +- this around the horizon

# (name, azimuth, elevation, half-width, half-height in degrees, RGB radiance)
BOXES = (
    ("key", 240.0, 50.0, 16.0, 12.0, (10.0, 9.7, 9.2)),
    ("fill", 325.0, 15.0, 20.0, 14.0, (2.3, 2.4, 2.5)),  # 2.4 x (0.96, 1.0, 1.04)
    ("strip_right", 55.0, 24.0, 5.0, 24.0, (6.0, 6.0, 6.0)),
    ("strip_left", 125.0, 24.0, 5.0, 24.0, (6.0, 6.0, 6.0)),
)
BACK_AZIMUTH = 90.0  # the backdrop's brightest side, behind the subject
FRONT, TOP = 0.4, 0.15  # the backdrop in front of the subject and at the zenith, as a fraction
NADIR, FLOOR_FRONT = 0.5, 0.6  # the floor straight down, and away from behind the subject, as a fraction


def local_direction(azimuth_deg, elevation_deg) -> np.ndarray:
    """The studio-frame (map-frame: ``y`` = up) unit direction of an (azimuth, elevation) in the
    module's convention; with ``lights.map_frame(up, rotation)``: ``frame.T @ local`` in the world
    (for up +z, rotation 0: ``(cos az cos el, sin az cos el, sin el)``)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.stack(np.broadcast_arrays(np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)), axis=-1)


def texel_directions(rows: int = ROWS, cols: int = COLS, dtype=np.float32) -> np.ndarray:
    """(rows, cols, 3) studio-frame unit directions of the texel centres: row ``j`` at polar angle
    ``pi j / (rows - 1)`` from up, column ``i`` at Mitsuba azimuth ``phi = 2 pi (i + 0.5) / cols``,
    ``(sin phi sin theta, cos theta, -cos phi sin theta)`` (lights.py's convention)."""
    th = (np.pi * np.arange(rows) / (rows - 1)).astype(dtype)
    ph = (2 * np.pi * (np.arange(cols) + 0.5) / cols).astype(dtype)
    st, ct = np.sin(th)[:, None], np.cos(th)[:, None]
    return np.stack(np.broadcast_arrays(np.sin(ph)[None] * st, ct, -np.cos(ph)[None] * st), axis=-1)


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def radiance(dirs, floor=DEFAULT_FLOOR, backdrop=DEFAULT_BACKDROP, boxes: bool = True) -> np.ndarray:
    """(..., 3) radiance of the studio (before ``intensity``) in studio-frame unit directions
    ``dirs`` (..., 3), the function the texture samples (``boxes=False``: the set without its
    boxes, what paper mode's diffuse objects take besides the boxes as lights)."""
    d = np.asarray(dirs)
    dt = d.dtype if d.dtype in (np.float32, np.float64) else np.float64
    d = d.astype(dt, copy=False)
    up = d[..., 1]
    el = np.arcsin(np.clip(up, -1.0, 1.0))
    # backdrop: a sweep, bright behind the subject at the horizon, dark at the top and in front
    # (d . back, back horizontal: largest behind at the horizon, smooth through the poles)
    towards_back = 0.5 + 0.5 * (d @ local_direction(BACK_AZIMUTH, 0.0).astype(dt))
    h = FRONT + (1.0 - FRONT) * towards_back ** 1.5
    g = TOP + (1.0 - TOP) * (1.0 - np.maximum(up, 0.0)) ** 2
    sky = (g * h)[..., None] * np.asarray(backdrop, dt)
    # floor: warm grey, a little brighter towards the horizon (and behind, as the backdrop)
    f = (NADIR + (1.0 - NADIR) * (1.0 - np.abs(np.minimum(up, 0.0))) ** 2) * (
        FLOOR_FRONT + (1.0 - FLOOR_FRONT) * np.maximum(2.0 * towards_back - 1.0, 0.0) ** 2)
    ground = f[..., None] * np.asarray(floor, dt)
    w = _smoothstep((np.degrees(el) + HORIZON_DEG) / (2 * HORIZON_DEG))[..., None]
    out = ground + w * (sky - ground)
    for _, az, el_c, hw, hh, rgb in BOXES if boxes else ():
        out += _box(d, az, el_c, hw, hh)[..., None] * np.asarray(rgb, dt)
    return out


def _box(d, az, el, half_w, half_h):
    """The weight (0 to 1) of one box in directions ``d`` (..., 3): smooth edges, 80 % at the
    corners."""
    c = local_direction(az, el)
    a = np.cross(c, [0.0, 1.0, 0.0])  # horizontal, perpendicular to c
    a /= np.linalg.norm(a)
    b = np.cross(a, c)  # towards up
    m = np.stack([c, a, b], axis=1).astype(d.dtype)
    p = (d @ m).reshape(-1, 3)
    # only the cone around c that holds the box and its soft edge (its corners' angle from c)
    ta, tb = math.tan(math.radians(half_w + EDGE_DEG)), math.tan(math.radians(half_h + EDGE_DEG))
    near = np.flatnonzero(p[:, 0] > 1.0 / math.sqrt(1.0 + ta * ta + tb * tb) - 1e-6)
    q = p[near]
    u = np.degrees(np.arctan2(q[:, 1], q[:, 0]))
    v = np.degrees(np.arctan2(q[:, 2], q[:, 0]))
    edge = _smoothstep((half_w - np.abs(u)) / EDGE_DEG + 0.5) * _smoothstep((half_h - np.abs(v)) / EDGE_DEG + 0.5)
    inner = 1.0 - 0.2 * np.minimum((u / half_w) ** 2 + (v / half_h) ** 2, 2.0) / 2.0
    out = np.zeros(len(p), d.dtype)
    out[near] = edge * inner
    return out.reshape(d.shape[:-1])


_CACHE: dict = {}
_LOCK = threading.Lock()
_CACHE_SIZE = 4


def texture(floor=DEFAULT_FLOOR, backdrop=DEFAULT_BACKDROP, rows: int = ROWS, cols: int = COLS,
            boxes: bool = True) -> np.ndarray:
    """The baked studio, (rows, cols, 3) float32, read-only, in the map convention; cached per
    (floor, backdrop, size, boxes)."""
    key = (tuple(float(x) for x in floor), tuple(float(x) for x in backdrop), int(rows), int(cols), bool(boxes))
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is not None:
        return hit
    tex = np.ascontiguousarray(np.maximum(radiance(texel_directions(rows, cols), key[0], key[1], key[4]), 0.0),
                               dtype=np.float32)
    tex.setflags(write=False)
    with _LOCK:
        while len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = tex
    return tex


def solid_angle_sr(half_w_deg: float, half_h_deg: float) -> float:
    """Solid angle of a box bounded by the two angles ``+-half_w``, ``+-half_h`` (sharp edges):
    ``4 asin(sin a sin b)`` for the rectangle whose gnomonic half-sides are ``tan a``, ``tan b``."""
    a, b = math.radians(half_w_deg), math.radians(half_h_deg)
    return 4.0 * math.asin(math.sin(a) * math.sin(b))


_LIGHTS_CACHE: dict = {}


def _box_solid_angle(az, el, half_w, half_h, rows: int = 1024, cols: int = 2048) -> float:
    """``integral of the box's weight over the sphere`` (its soft edges and fall-off included), by
    the texel rule of a fine lat-long grid."""
    key = (az, el, half_w, half_h, rows, cols)
    if key not in _LIGHTS_CACHE:
        d = texel_directions(rows, cols, np.float64)
        th = np.pi * np.arange(rows) / (rows - 1)
        half = 0.5 * np.pi / (rows - 1)
        omega = (2 * np.pi / cols) * (np.cos(np.clip(th - half, 0, np.pi)) - np.cos(np.clip(th + half, 0, np.pi)))
        _LIGHTS_CACHE[key] = float((_box(d, az, el, half_w, half_h) * omega[:, None]).sum())
    return _LIGHTS_CACHE[key]


def box_lights(env: dict) -> list[dict]:
    """The studio's boxes as directional lights, for the paper's §5 shader (its films' highlights and
    its Plateau borders, §5.1 and §5.2, are lit only by light sources): one per box, travelling from
    the box's centre (turned by ``up`` and ``rotation`` as the texture is), with the irradiance the
    box gives a surface facing it, ``E = radiance x solid angle``, expressed as foamlab's
    ``color x intensity = E / pi`` (a light of intensity ``I`` gives the irradiance ``pi I``)."""
    from .lights import map_frame

    frame = map_frame(env.get("up", (0.0, 0.0, 1.0)), env.get("rotation", 0.0))
    s = float(env.get("intensity", 1.0))
    out = []
    for _, az, el, hw, hh, rgb in BOXES:
        c = frame.T @ local_direction(az, el)
        e = np.asarray(rgb) * _box_solid_angle(az, el, hw, hh) * s / math.pi
        peak = float(e.max())
        if peak <= 0.0:
            continue
        out.append({"kind": "directional", "direction": [float(x) for x in -c],
                    "color": [float(x) / peak for x in e], "intensity": peak})
    return out
