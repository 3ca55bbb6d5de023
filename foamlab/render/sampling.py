"""Random numbers and warps shared by the image loops (renderer.py) and the path tracer (path.py).

Every random number is a hash of (seed, pixel index, counter): SplitMix64 (Steele, Lea and Flood
2014) of their mix, so a pixel's value does not depend on the thread, tile or band that computed
it, and the same seed gives the same image.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .camera import camera_ray

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, _nrt=False)
def _mix64(z):
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, _nrt=False)
def hash_uniform(seed, pixel, k):
    """A uniform number in [0, 1) from (seed, pixel index, counter): SplitMix64 of their mix."""
    z = _mix64(np.uint64(seed) * _GOLD + np.uint64(pixel))
    z = _mix64(z + np.uint64(k) * _GOLD + np.uint64(1))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, _nrt=False)
def orthonormal(x, y, z):
    """Two unit vectors completing the unit ``(x, y, z)`` to a right-handed frame (Duff et al. 2017,
    "Building an orthonormal basis, revisited")."""
    sign = 1.0 if z >= 0.0 else -1.0
    a = -1.0 / (sign + z)
    b = x * y * a
    return (1.0 + sign * x * x * a, sign * b, -sign * x,
            b, sign + y * y * a, -y)


@njit(cache=True, _nrt=False)
def cosine_hemisphere(u1, u2, nx, ny, nz):
    """A direction about the unit normal n with density ``cos / pi`` (Malley's method); returns
    (x, y, z, cos)."""
    r = math.sqrt(u1)
    phi = 2.0 * math.pi * u2
    a = r * math.cos(phi)
    b = r * math.sin(phi)
    c = math.sqrt(max(0.0, 1.0 - u1))
    t1x, t1y, t1z, t2x, t2y, t2z = orthonormal(nx, ny, nz)
    return (a * t1x + b * t2x + c * nx, a * t1y + b * t2y + c * ny, a * t1z + b * t2z + c * nz, c)


@njit(cache=True, _nrt=False)
def pixel_ray(cam, seed, pix, s, sa, sb, x, y, width, height):
    """The unit direction of sample ``s`` of pixel (x, y) (index ``pix``): one uniformly jittered
    point in stratum ``(s % sa, s // sa)`` of the pixel's ``sa x sb`` grid."""
    u = (s % sa + hash_uniform(seed, pix, 2 * s)) / sa
    v = (s // sa + hash_uniform(seed, pix, 2 * s + 1)) / sb
    return camera_ray(cam, x + u, y + v, width, height)


@njit(cache=True, _nrt=False)
def scattered(k, n):
    """The row a band's loop index ``k`` of ``n`` renders: ``k P mod n`` for a prime ``P`` that does
    not divide ``n`` (a permutation of ``0 .. n - 1``). numba's ``prange`` hands each thread one
    contiguous run of indices; a band's rows differ in cost (foam, sky, a glass), so contiguous runs
    can leave one thread idle; scattered, each thread's run samples the whole band (measured on 2
    threads, alternating with the contiguous order in one process: 0.90-0.93 x paper mode's frame,
    0.93-1.00 x path mode's; the same pixels)."""
    p = 7919 if n % 7919 else 7907
    return (k * p) % n
