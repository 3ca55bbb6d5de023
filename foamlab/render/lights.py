"""Lights and the environment the films reflect.

Lights (``render.lights``): ``point`` (``position``) and ``directional`` (``direction``, the way
the light travels); each has ``color`` (RGB) and ``intensity``; its RGB power is
``color * intensity``. Point lights have no distance fall-off (scene units are arbitrary; §5.2 sums
"the intensities of all light sources"), so a light's intensity means the same thing everywhere.

Environment (``render.environment``): ``sky``, a gradient over ``u = dir . up``: from ``horizon``
(u = 0) to ``zenith`` (u = 1) as ``sqrt(u)``, and from ``horizon`` to ``ground`` (u = -1) as
``sqrt(-u)``; or ``constant`` (``color``); or ``map`` (``path``, ``rotation``, ``up``): an
equirectangular (latitude-longitude) HDR image, Radiance RGBE ``.hdr`` (read here, see
:func:`read_rgbe`) or OpenEXR ``.exr`` (read with the ``openexr`` package), sampled bilinearly in
Mitsuba's convention so that the reference renderer sees the same environment: in the map's frame
(``y`` along ``up``) row ``j`` of ``H`` lies at polar angle ``pi j / (H - 1)`` from ``up``, column
``i`` of ``W`` at azimuth ``phi = 2 pi (i + 0.5) / W``, the direction
``(sin phi sin theta, cos theta, -cos phi sin theta)``; the azimuth wraps around, rows clamp at the
poles. With ``rotation`` 0 the image's centre column (``phi = pi``, the map's ``+z``) faces the
world ``x`` axis made perpendicular to ``up`` (world ``y`` when ``up`` is along ``x``) and its
quarter column (``phi = pi / 2``) faces ``up x`` that; ``rotation`` turns the map about ``up``,
in degrees, right-handed; or ``studio`` (``rotation``, ``up``, ``floor``, ``backdrop``): the
built-in procedural studio of foamlab/render/studio.py, baked into such a texture (cached) and from
then on handled exactly as a map. All four are scaled by ``intensity``.
"""

from __future__ import annotations

import math
import os
import threading

import numpy as np
from numba import njit

from ..errors import PresetError
from ..render_schema import MAP_EXTENSIONS
from . import studio

LIGHT_POINT = 0
LIGHT_DIRECTIONAL = 1
ENV_SKY = 0
ENV_CONSTANT = 1
ENV_MAP = 2
MAP_PATH = "render.environment.path"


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


# Sky and constant's irradiance placeholder, read-only like the cached irradiance of a map or the
# studio (irradiance_map): numba types a read-only array apart from a writable one, so a placeholder
# of the other kind compiled every kernel that takes ``env`` twice (about a minute each for the two
# render loops on a cold cache).
_NO_IRRADIANCE = np.zeros((1, 1, 3), np.float32)
_NO_IRRADIANCE.setflags(write=False)


def environment_tuple(env: dict):
    """The walk's ``env`` tuple: ``(kind (1,) int64, cols (3, 3), up (3,), texture (H, W, 3)
    float32, irradiance (h, w, 3) float32)``. Sky and constant: :func:`pack_environment` and 1x1
    black textures that are never read. The irradiance texture (:func:`irradiance_map`) is what the
    paper mode's diffuse objects take from a map, or from the studio without its boxes (paper mode
    has those as lights, shadowed). Map and studio (kind ENV_MAP): ``cols`` holds the map's frame (rows: its x, y = up, z axes
    in world coordinates) and the texture is the image (a map's file, read here; errors are
    PresetError at ``render.environment.path``) or the baked studio, times ``intensity``."""
    if env["kind"] not in ("map", "studio"):
        return (*pack_environment(env), np.zeros((1, 1, 3), np.float32), _NO_IRRADIANCE)
    tex, frame = environment_map(env)
    irr_source = tex
    if env["kind"] == "studio":  # paper mode has the boxes as lights (renderer.prepare): the rest here
        irr_source = np.multiply(studio.texture(env.get("floor", studio.DEFAULT_FLOOR),
                                                env.get("backdrop", studio.DEFAULT_BACKDROP), boxes=False),
                                 np.float32(env.get("intensity", 1.0)), dtype=np.float32)
    return (np.array([ENV_MAP], dtype=np.int64), frame, np.ascontiguousarray(frame[1]), tex,
            irradiance_map(irr_source))


_IRR_CACHE: dict = {}
IRR_ROWS, IRR_COLS = 33, 64  # the irradiance texture (it is smooth: a cosine-weighted average)
_CELLS = (64, 128)  # the map is averaged into at most this many cells for the integral


def irradiance_map(tex: np.ndarray) -> np.ndarray:
    """(IRR_ROWS, IRR_COLS, 3) float32 in the map's convention: at each texel's direction n,
    ``(1/pi) integral of L(w) max(0, n . w) dw`` over the map, the radiance a white Lambertian
    surface facing n reflects (a constant map L gives L). The map is first averaged into cells of
    equal rows and columns (weighted by each texel's solid angle, so a small bright source keeps its
    power), each cell then counts as one direction. Cached by the pixels' hash."""
    import hashlib

    key = (tex.shape, hashlib.blake2b(np.ascontiguousarray(tex).tobytes(), digest_size=16).digest())
    with _CACHE_LOCK:
        hit = _IRR_CACHE.get(key)
    if hit is not None:
        return hit
    h, w = tex.shape[0], tex.shape[1]
    th = np.pi * np.arange(h) / max(h - 1, 1)
    half = 0.5 * np.pi / max(h - 1, 1)
    omega = (2 * np.pi / w) * (np.cos(np.clip(th - half, 0, np.pi)) - np.cos(np.clip(th + half, 0, np.pi)))
    ph = 2 * np.pi * (np.arange(w) + 0.5) / w
    st, ct = np.sin(th), np.cos(th)
    dirs = np.stack(np.broadcast_arrays(np.sin(ph)[None] * st[:, None], ct[:, None], -np.cos(ph)[None] * st[:, None]),
                    axis=-1)
    r0 = np.linspace(0, h, min(h, _CELLS[0]) + 1).astype(int)[:-1]
    c0 = np.linspace(0, w, min(w, _CELLS[1]) + 1).astype(int)[:-1]
    wgt = np.broadcast_to(omega[:, None], (h, w))
    power = np.add.reduceat(np.add.reduceat(tex.astype(np.float64) * wgt[..., None], r0, 0), c0, 1)
    dsum = np.add.reduceat(np.add.reduceat(dirs * wgt[..., None], r0, 0), c0, 1)
    norm = np.linalg.norm(dsum, axis=-1, keepdims=True)
    cell_dir = (dsum / np.maximum(norm, 1e-300)).reshape(-1, 3)
    power = power.reshape(-1, 3)
    ho, wo = IRR_ROWS, IRR_COLS
    tho = np.pi * np.arange(ho) / (ho - 1)
    pho = 2 * np.pi * (np.arange(wo) + 0.5) / wo
    n = np.stack(np.broadcast_arrays(np.sin(pho)[None] * np.sin(tho)[:, None], np.cos(tho)[:, None],
                                     -np.cos(pho)[None] * np.sin(tho)[:, None]), axis=-1).reshape(-1, 3)
    irr = (np.maximum(n @ cell_dir.T, 0.0) @ power) / np.pi
    out = np.ascontiguousarray(irr.reshape(ho, wo, 3), dtype=np.float32)
    out.setflags(write=False)
    return cache_put(_IRR_CACHE, key, out, _CACHE_LOCK)


def map_frame(up, rotation_deg: float = 0.0) -> np.ndarray:
    """(3, 3): rows are the map's x, y (= ``up``, unit) and z axes in world coordinates (a rotation:
    ``local = frame @ world``); see the module's docstring for the orientation."""
    y = np.asarray(up, float)
    y = y / np.linalg.norm(y)
    e = np.array([0.0, 1.0, 0.0]) if abs(y[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
    z = e - (e @ y) * y
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    a = math.radians(float(rotation_deg))
    c, s = math.cos(a), math.sin(a)
    # turn x and z about y by a (right-handed): the map turns with them
    x, z = c * x + s * np.cross(y, x), c * z + s * np.cross(y, z)
    return np.ascontiguousarray(np.stack([x, y, z]))


def environment_map(env: dict):
    """(texture (H, W, 3) float32 times ``intensity``, frame (3, 3) as :func:`map_frame`) of a
    validated ``map`` environment, or of a ``studio`` (its baked texture, foamlab/render/studio.py)."""
    if env["kind"] == "studio":
        pix = studio.texture(env.get("floor", studio.DEFAULT_FLOOR), env.get("backdrop", studio.DEFAULT_BACKDROP))
    else:
        pix = read_map(env["path"])
    # a fresh, writable copy: the kernel's array type stays one (the cached pixels are read-only)
    tex = np.multiply(pix, np.float32(env.get("intensity", 1.0)), dtype=np.float32)
    return tex, map_frame(env.get("up", (0.0, 0.0, 1.0)), env.get("rotation", 0.0))


# ------------------------------------------------------------------------------ map files

_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 4


def cache_put(cache: dict, key, value, lock, size: int = _CACHE_SIZE):
    """Keep ``value`` under ``key`` in ``cache`` (at most ``size`` entries, the oldest dropped
    first), holding ``lock``; returns ``value``."""
    with lock:
        while len(cache) >= size:
            cache.pop(next(iter(cache)))
        cache[key] = value
    return value


def map_file(path: str) -> str:
    """The absolute file a map's ``path`` names: ``~`` expanded, a relative path taken from the
    current directory (``Scene.load`` has already made a preset's relative path absolute, from the
    preset's folder)."""
    return os.path.abspath(os.path.expanduser(str(path)))


def read_map(path: str) -> np.ndarray:
    """The linear RGB pixels (H, W, 3) float32, read-only, of a ``.hdr`` or ``.exr`` file; kept in
    a small cache keyed by the file's name, size and modification time. Negative values (some EXR
    filters leave them) become 0; a non-finite pixel, a missing, unreadable or malformed file is a
    PresetError at ``render.environment.path``."""
    f = map_file(path)
    ext = os.path.splitext(f)[1].lower()
    if ext not in MAP_EXTENSIONS:
        raise PresetError(MAP_PATH, f"must be a .hdr (Radiance RGBE) or .exr (OpenEXR) file, got {path!r}")
    try:
        st = os.stat(f)
    except OSError as e:
        raise PresetError(MAP_PATH, f"cannot read {f}: {e.strerror or e}") from None
    key = (f, st.st_size, st.st_mtime_ns)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
    if hit is not None:
        return hit
    pix = read_rgbe(f) if ext == ".hdr" else read_exr(f)
    bad = ~np.isfinite(pix)
    if bad.any():
        r, c, _ = np.argwhere(bad)[0]
        raise PresetError(MAP_PATH, f"{f} has {int(bad.any(axis=2).sum())} non-finite pixel(s) (the "
                          f"first at row {r}, column {c}); every pixel must be a finite number")
    pix = np.ascontiguousarray(np.maximum(pix, 0.0), dtype=np.float32)
    pix.setflags(write=False)
    return cache_put(_CACHE, key, pix, _CACHE_LOCK)


def read_exr(path: str) -> np.ndarray:
    """(H, W, 3) float32 from an OpenEXR file's R, G, B channels (or Y, grey), with the ``openexr``
    package."""
    try:
        import OpenEXR
    except ImportError:
        raise PresetError(MAP_PATH, "reading .exr needs the openexr package (pip install openexr); "
                          "or give a .hdr file") from None
    try:
        with OpenEXR.File(path, separate_channels=True) as f:
            ch = {k: np.asarray(v.pixels) for k, v in f.channels().items()}
    except Exception as e:  # the binding raises RuntimeError (and others) on bad files
        raise PresetError(MAP_PATH, f"cannot read {path} as OpenEXR: {e}") from None
    names = ("R", "G", "B") if all(k in ch for k in "RGB") else ("Y",) * 3 if "Y" in ch else None
    if names is None or ch[names[0]].ndim != 2:
        raise PresetError(MAP_PATH, f"{path} must hold R, G and B (or Y) channels of one scanline or "
                          f"tiled image, found {', '.join(sorted(ch)) or 'none'}")
    return np.stack([ch[k].astype(np.float32) for k in names], axis=-1)


def read_rgbe(path: str) -> np.ndarray:
    """(H, W, 3) float32 from a Radiance RGBE (``.hdr``) file: flat, old run-length or new
    run-length scanlines, ``-Y H +X W`` (or ``+Y``, flipped) orientation; a pixel is
    ``m 2^(e - 136)`` as in Greg Ward's and Bruce Walter's readers; ``EXPOSURE`` is ignored, as
    they do."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as e:
        raise PresetError(MAP_PATH, f"cannot read {path}: {e.strerror or e}") from None

    def bad(why):
        return PresetError(MAP_PATH, f"{path} is not a Radiance RGBE file: {why}")

    if not data.startswith(b"#?"):
        raise bad("it does not start with '#?'")
    pos, fmt = 0, None
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise bad("the header does not end")
        line = data[pos:end].strip()
        pos = end + 1
        if not line:
            break
        if line.startswith(b"FORMAT="):
            fmt = line[7:].strip()
    if fmt not in (None, b"32-bit_rle_rgbe"):
        raise bad(f"FORMAT={fmt.decode(errors='replace')} (only 32-bit_rle_rgbe is read)")
    end = data.find(b"\n", pos)
    parts = data[pos:end if end >= 0 else len(data)].split()
    if len(parts) != 4 or parts[0] not in (b"-Y", b"+Y") or parts[2] != b"+X" or \
            not (parts[1].isdigit() and parts[3].isdigit()):
        raise bad("the resolution line must be '-Y H +X W' (or '+Y H +X W')")
    h, w = int(parts[1]), int(parts[3])
    if not (0 < h <= 65536 and 0 < w <= 65536):
        raise bad(f"its size {w} x {h} is not 1 to 65536 on each side")
    out = np.zeros((h, w, 4), np.uint8)
    if _rgbe_scanlines(np.frombuffer(data, np.uint8), end + 1, out) < 0:
        raise bad("its pixel data is truncated or malformed")
    if parts[0] == b"+Y":
        out = out[::-1]
    e = out[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(np.float32(1.0), e - 136), 0.0).astype(np.float32)
    return out[..., :3].astype(np.float32) * scale[..., None]


@njit(cache=True)
def _rgbe_scanlines(data, pos, out):
    """Decode the scanlines at ``data[pos:]`` into ``out`` (H, W, 4) uint8; the position after
    them, or -1 if the data end early or a run is malformed."""
    h, w = out.shape[0], out.shape[1]
    n = len(data)
    for y in range(h):
        if pos + 4 <= n and 8 <= w <= 32767 and data[pos] == 2 and data[pos + 1] == 2 \
                and data[pos + 2] < 128:
            if (int(data[pos + 2]) << 8 | int(data[pos + 3])) != w:
                return -1
            pos += 4
            for c in range(4):  # new run-length: each component on its own
                x = 0
                while x < w:
                    if pos >= n:
                        return -1
                    k = int(data[pos])
                    pos += 1
                    if k > 128:
                        k -= 128
                        if x + k > w or pos >= n:
                            return -1
                        v = data[pos]
                        pos += 1
                        for i in range(k):
                            out[y, x + i, c] = v
                    else:
                        if k == 0 or x + k > w or pos + k > n:
                            return -1
                        for i in range(k):
                            out[y, x + i, c] = data[pos + i]
                        pos += k
                    x += k
            continue
        x = 0
        shift = 0
        while x < w:  # flat pixels, with the old run-length repeats (1, 1, 1, count)
            if pos + 4 > n:
                return -1
            if data[pos] == 1 and data[pos + 1] == 1 and data[pos + 2] == 1:
                if x == 0:
                    return -1
                k = int(data[pos + 3]) << shift
                if x + k > w:
                    return -1
                for i in range(k):
                    for c in range(4):
                        out[y, x + i, c] = out[y, x - 1, c]
                x += k
                shift += 8
            else:
                for c in range(4):
                    out[y, x, c] = data[pos + c]
                x += 1
                shift = 0
            pos += 4
    return pos


# --------------------------------------------------------------------------------- lookups

@njit(cache=True, _nrt=False)
def environment_lookup(env_kind, env_cols, env_up, env_tex, dx, dy, dz, out):
    """Radiance of the environment (the walk's ``env`` tuple) in direction d (unit) into
    ``out[0:3]``: a map's bilinear texel, else :func:`environment`."""
    if env_kind[0] == ENV_MAP:
        map_texel(env_cols, env_tex, dx, dy, dz, out)
    else:
        environment(env_kind, env_cols, env_up, dx, dy, dz, out)


# Polynomial arc cosine and arc tangent for the map lookup (fitted here to the float64 functions by
# reweighted least squares; max errors 1.3e-8 and 6e-9 rad, a ten-thousandth of a texel of a 4,096-wide
# map): about a third of the libm calls' time, and the lookup runs for every film a ray passes.
_ACOS_C = (1.5707963152780515, -0.21459995623221612, 0.0890002070822235, -0.050318379718973835,
           0.03135172177987196, -0.01783350648661198, 0.007263897496157752, -0.0014469455021743974)
_ATAN_C = (0.9999998932268979, -0.33332622771213943, 0.19986210463126983, -0.14162894609722745,
           0.10503887350242938, -0.07243280789869294, 0.03986370911741953, -0.014444472576525187,
           0.0024660426509789364)


@njit(cache=True, _nrt=False)
def acos_fast(x):
    """``acos(x)`` for x in [-1, 1] (clamped), within 1.3e-8: ``sqrt(1 - |x|) P(|x|)``, degree 7."""
    a = min(abs(x), 1.0)
    c = _ACOS_C
    p = c[0] + a * (c[1] + a * (c[2] + a * (c[3] + a * (c[4] + a * (c[5] + a * (c[6] + a * c[7]))))))
    r = math.sqrt(1.0 - a) * p
    return r if x >= 0.0 else math.pi - r


@njit(cache=True, _nrt=False)
def atan2_fast(y, x):
    """``atan2(y, x)`` within 6e-9 (0 for y = x = 0): ``t Q(t^2)`` on ``t = min/max`` of |x|, |y|,
    degree 8 in t^2, then the octant."""
    ax, ay = abs(x), abs(y)
    hi = max(ax, ay)
    if hi == 0.0:
        return 0.0
    t = min(ax, ay) / hi
    s = t * t
    c = _ATAN_C
    r = t * (c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * (c[5] + s * (c[6] + s * (c[7]
                                                                                             + s * c[8]))))))))
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    return r if y >= 0.0 else -r


# compiled into its two callers (every film's environment lookup): 0.912 x paper mode's frame
@njit(cache=True, _nrt=False, inline="always")
def map_texel(frame, tex, dx, dy, dz, out):
    """Bilinear lookup of the lat-long texture ``tex`` (H, W, 3) in world direction d (unit):
    ``frame @ d`` in the map's frame, texel centres as in the module's docstring."""
    vx = frame[0, 0] * dx + frame[0, 1] * dy + frame[0, 2] * dz
    vy = frame[1, 0] * dx + frame[1, 1] * dy + frame[1, 2] * dz
    vz = frame[2, 0] * dx + frame[2, 1] * dy + frame[2, 2] * dz
    h, w = tex.shape[0], tex.shape[1]
    theta = acos_fast(vy)
    phi = atan2_fast(vx, -vz)
    u = phi * (0.5 / math.pi)
    u -= math.floor(u)
    fx = u * w - 0.5
    x0 = math.floor(fx)
    ax = fx - x0
    i0 = int(x0)  # -1 .. w - 1 (u in [0, 1)): wrapped without an integer modulo
    if i0 < 0:
        i0 += w
    i1 = i0 + 1
    if i1 >= w:
        i1 -= w
    fy = theta * (1.0 / math.pi) * (h - 1)
    j0 = min(int(fy), max(h - 2, 0))
    ay = fy - j0
    j1 = min(j0 + 1, h - 1)
    for c in range(3):
        top = tex[j0, i0, c] + ax * (tex[j0, i1, c] - tex[j0, i0, c])
        bot = tex[j1, i0, c] + ax * (tex[j1, i1, c] - tex[j1, i0, c])
        out[c] = top + ay * (bot - top)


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
