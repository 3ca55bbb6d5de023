"""Random numbers and warps shared by the image loops (renderer.py) and the path tracer (path.py).

Every random number is a hash of (seed, pixel index, counter): SplitMix64 (Steele, Lea and Flood
2014) of their mix, so a pixel's value does not depend on the thread, tile or band that computed
it, and the same seed gives the same image.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .camera import camera_ray, lens_ray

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


_MASK32 = np.uint64(0xFFFFFFFF)


@njit(cache=True, _nrt=False)
def permute(i, n, p):
    """Element ``i`` of a random permutation of ``0 .. n - 1`` chosen by the 32-bit key ``p``
    (Kensler 2013, "Correlated multi-jittered sampling", its ``permute``: a hash that is a bijection
    on the next power of two, cycle-walked into ``[0, n)``)."""
    m = _MASK32
    w = np.uint64(n - 1)
    w |= w >> np.uint64(1)
    w |= w >> np.uint64(2)
    w |= w >> np.uint64(4)
    w |= w >> np.uint64(8)
    w |= w >> np.uint64(16)
    x = np.uint64(i)
    p = p & m
    while True:
        x ^= p
        x = (x * np.uint64(0xE170893D)) & m
        x ^= p >> np.uint64(16)
        x ^= (x & w) >> np.uint64(4)
        x ^= p >> np.uint64(8)
        x = (x * np.uint64(0x0929EB3F)) & m
        x ^= p >> np.uint64(23)
        x ^= (x & w) >> np.uint64(1)
        x = (x * (np.uint64(1) | (p >> np.uint64(27)))) & m
        x = (x * np.uint64(0x6935FA69)) & m
        x ^= (x & w) >> np.uint64(11)
        x = (x * np.uint64(0x74DCB303)) & m
        x ^= (x & w) >> np.uint64(2)
        x = (x * np.uint64(0x9E501CC3)) & m
        x ^= (x & w) >> np.uint64(2)
        x = (x * np.uint64(0xC860A3DF)) & m
        x &= w
        x ^= x >> np.uint64(5)
        if x < np.uint64(n):
            break
    return int((x + p) % np.uint64(n))


_LENS = 1 << 38  # counters of the lens numbers (the pixel jitter uses 2s, 2s+1; path.py starts above)


@njit(cache=True, _nrt=False)
def pixel_ray(cam, seed, pix, s, sa, sb, x, y, width, height):
    """Origin and unit direction ``(ox, oy, oz, dx, dy, dz)`` of sample ``s`` of pixel (x, y)
    (index ``pix``): one uniformly jittered point in stratum ``(s % sa, s // sa)`` of the pixel's
    ``sa x sb`` grid. With a thin lens (camera.py, lens radius ``cam[14]`` > 0) the lens point is
    stratified the same way over the pixel's samples, the lens strata in a per-pixel random order
    (:func:`permute`: paired with the pixel's strata by a shift instead, the lens's x stratum would
    follow the pixel's and an edge out of focus came out a few hundredths off its profile) and
    jittered; without a lens no lens number is drawn and the ray is the pinhole's."""
    u = (s % sa + hash_uniform(seed, pix, 2 * s)) / sa
    v = (s // sa + hash_uniform(seed, pix, 2 * s + 1)) / sb
    if cam[14] <= 0.0:
        dx, dy, dz = camera_ray(cam, x + u, y + v, width, height)
        return cam[0], cam[1], cam[2], dx, dy, dz
    spp = sa * sb
    key = np.uint64(int(hash_uniform(seed, pix, _LENS - 1) * 4294967296.0))
    t = permute(s, spp, key)
    lu = (t % sa + hash_uniform(seed, pix, _LENS + 2 * s)) / sa
    lv = (t // sa + hash_uniform(seed, pix, _LENS + 2 * s + 1)) / sb
    return lens_ray(cam, x + u, y + v, width, height, lu, lv)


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
