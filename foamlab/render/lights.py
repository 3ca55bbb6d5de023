"""Lights and the environment the films reflect.

Lights (``render.lights``): ``point`` (``position``) and ``directional`` (``direction``, the way
the light travels); each has ``color`` (RGB) and ``intensity``; its RGB power is
``color * intensity``. Point lights have no distance fall-off (scene units are arbitrary; §5.2 sums
"the intensities of all light sources"), so a light's intensity means the same thing everywhere.

Environment (``render.environment``): ``sky``, a gradient over ``u = dir . up``: from ``horizon``
(u = 0) to ``zenith`` (u = 1) as ``sqrt(u)``, and from ``horizon`` to ``ground`` (u = -1) as
``sqrt(-u)``; or ``constant`` (``color``). Both are scaled by ``intensity``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LIGHT_POINT = 0
LIGHT_DIRECTIONAL = 1
ENV_SKY = 0
ENV_CONSTANT = 1


def pack_lights(lights: list[dict]):
    """(kind (L,) int64, vec (L, 3): position or unit travel direction, rgb (L, 3))."""
    n = len(lights)
    kind = np.zeros(n, dtype=np.int64)
    vec = np.zeros((n, 3))
    rgb = np.zeros((n, 3))
    for i, li in enumerate(lights):
        rgb[i] = np.asarray(li["color"], float) * float(li["intensity"])
        if li["kind"] == "point":
            kind[i] = LIGHT_POINT
            vec[i] = li["position"]
        else:
            kind[i] = LIGHT_DIRECTIONAL
            v = np.asarray(li["direction"], float)
            vec[i] = v / np.linalg.norm(v)
    return kind, vec, rgb


def pack_environment(env: dict):
    """(kind (1,) int64, colours (3, 3): zenith, horizon, ground (or the constant three times),
    up (3,))."""
    s = float(env.get("intensity", 1.0))
    if env["kind"] == "constant":
        c = np.asarray(env["color"], float) * s
        cols = np.stack([c, c, c])
        kind = ENV_CONSTANT
    else:
        cols = np.stack([np.asarray(env[k], float) * s for k in ("zenith", "horizon", "ground")])
        kind = ENV_SKY
    up = np.asarray(env.get("up", (0.0, 0.0, 1.0)), float)
    return np.array([kind], dtype=np.int64), np.ascontiguousarray(cols), up / np.linalg.norm(up)


@njit(cache=True, _nrt=False)
def environment(env_kind, env_cols, env_up, dx, dy, dz, out):
    """Radiance of the environment seen in direction d (unit), written to ``out[0:3]``."""
    if env_kind[0] == ENV_CONSTANT:
        for c in range(3):
            out[c] = env_cols[0, c]
        return
    u = dx * env_up[0] + dy * env_up[1] + dz * env_up[2]
    if u >= 0.0:
        w = math.sqrt(min(u, 1.0))
        for c in range(3):
            out[c] = env_cols[1, c] + w * (env_cols[0, c] - env_cols[1, c])
    else:
        w = math.sqrt(min(-u, 1.0))
        for c in range(3):
            out[c] = env_cols[1, c] + w * (env_cols[2, c] - env_cols[1, c])


@njit(cache=True, _nrt=False)
def light_travel(light_kind, light_vec, k, px, py, pz):
    """Unit direction light ``k`` travels at point p, and the distance to it (inf if directional)."""
    if light_kind[k] == LIGHT_DIRECTIONAL:
        return light_vec[k, 0], light_vec[k, 1], light_vec[k, 2], np.inf
    lx = px - light_vec[k, 0]
    ly = py - light_vec[k, 1]
    lz = pz - light_vec[k, 2]
    dist = math.sqrt(lx * lx + ly * ly + lz * lz)
    if dist == 0.0:
        return 0.0, 0.0, -1.0, 0.0
    return lx / dist, ly / dist, lz / dist, dist
