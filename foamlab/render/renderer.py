"""The image loop: a prepared frame, numba-parallel rows, stratified jittered samples; and the
single-ray inspection ``shading_points``. Both run :func:`foamlab.render.shading.walk_ray`.

Sampling: ``samples = S`` per pixel on an ``a x b`` grid of strata (``a`` the largest divisor of
``S`` not above ``sqrt(S)``), one uniformly jittered point per stratum. The jitter comes from a
hash (SplitMix64) of the seed, the pixel index and the sample index, so a pixel's value does not
depend on the thread, tile or band that computed it: the same seed gives the same image.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numba import njit, prange

from ..errors import PresetError
from ..geometry.flatten import FoamGeometry, flatten_spheres
from ..geometry.tile import scene_tile
from .accel import Grid, build_grid
from .camera import camera_array, scene_up
from .image import apply_exposure
from .interference import film_thicknesses, shader_table
from .lights import environment_tuple, pack_lights
from .objects import pack_objects
from .params import RenderParams, kernel_params, resolve
from .sampling import hash_uniform, pixel_ray, scattered  # noqa: F401  (hash_uniform re-exported)
from .shading import (KIND_NAMES, OBJECT, P_FILM_TMAX, P_NEE_THETA, PLATEAU_BORDER, RULE_OPAQUE, make_record,
                      make_record_nb, make_work, mailboxes, thread_work_nb, walk_ray)


class RenderCancelled(Exception):
    """Raised by :func:`render` when its ``cancel`` callback returned true."""


@dataclass
class Frame:
    """Everything the kernel needs for one state of a scene."""

    params: RenderParams
    geometry: FoamGeometry
    grid: Grid
    objs: tuple
    lights: tuple
    env: tuple
    prm: np.ndarray
    cam: np.ndarray
    film_nm: np.ndarray  # per flattened sphere (empty: incoherent films)
    film_rgb: np.ndarray  # the colour table (thickness x cos x 3)
    envd: tuple | None = None  # path mode: the environment's sampling tables (path.env_distribution)
    cache: object = None  # path mode with render.radiance_cache: its cache.RadianceCache

    def kernel_args(self):
        g = self.geometry
        return ((g.centers, g.radii, g.clip_start, g.clip_planes, self.film_nm, self.film_rgb),
                self.grid.as_tuple(), self.objs,
                self.lights, self.env, self.prm)


def check_state(state) -> None:
    p = np.asarray(state.positions)
    r = np.asarray(state.radii)
    if p.ndim != 2 or p.shape[1] != 3 or r.shape != (len(p),):
        raise PresetError("state", f"positions must be (N, 3) and radii (N,), got {p.shape} and {r.shape}")
    if not np.all(np.isfinite(p)):
        raise PresetError("state.positions", "must be finite numbers")
    if not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise PresetError("state.radii", "must be finite numbers > 0")


def prepare(scene, state, params: RenderParams) -> Frame:
    """§4.6 geometry, the grid, objects, lights and camera for one frame; a periodic scene's
    spheres are its tile (``params.periodic_view``, foamlab/geometry/tile.py)."""
    check_state(state)
    t = float(state.time)
    tile = scene_tile(scene, state, params.periodic_view)
    if tile is None:
        geo = flatten_spheres(scene, state.positions, state.radii, t)
    else:  # a periodic scene: its tile or block, cut at the periodic faces (foamlab/geometry/tile.py)
        geo = flatten_spheres(scene, tile.positions, tile.radii, t, clip=tile.halfspaces)
        geo.index = tile.index[geo.index]  # state rows: an image shades as its bubble
    grid = build_grid(geo)
    objs = pack_objects(scene, t)
    lights = params.lights
    if params.mode == "paper" and params.environment["kind"] == "studio":
        # §5.1's highlights and §5.2's borders are lit by light sources only: the boxes become lights
        from .studio import box_lights

        lights = lights + box_lights(params.environment)
    lights = pack_lights(lights)
    env = environment_tuple(params.environment)  # reads a map's file (cached)
    ext = [np.ptp(state.positions, axis=0).max() + 2 * state.radii.max()] if len(state.radii) else [1.0]
    scale = max(float(ext[0]), float(np.linalg.norm(params.camera["position"])), 1.0)
    prm = kernel_params(params, scale)
    cam = camera_array(params.camera, params.width, params.height)
    film_nm, film_rgb = np.zeros(0), np.zeros((2, 2, 3))
    if params.film_thickness is not None and len(geo.index):
        t = film_thicknesses(params.film_thickness, state.positions, state.ids, scene_up(scene))
        film_nm = np.ascontiguousarray(t[geo.index])
        t_max = max(100.0, 100.0 * math.ceil(float(film_nm.max()) / 100.0))
        table = shader_table(params.ior, t_max)
        film_rgb, prm[P_FILM_TMAX] = table.rgb, table.t_max_nm
    envd = None
    if params.mode == "path":
        from .path import env_distribution, env_mean_luminance

        envd = env_distribution(env)
        if params.film_next_event:  # its roulette's scale (path.py); 0 switches it off
            prm[P_NEE_THETA] = max(0.25 * float(env_mean_luminance(env)), 1e-12)
    frame = Frame(params, geo, grid, objs, lights, env, prm, cam, film_nm, film_rgb, envd)
    if params.mode == "path" and params.radiance_cache is not None:  # foamlab/render/cache.py
        from .cache import build

        frame.cache = build(frame, params.radiance_cache)
    return frame


# ------------------------------------------------------------------------------------ sampling

def strata(samples: int) -> tuple[int, int]:
    a = int(math.isqrt(samples))
    while samples % a:
        a -= 1
    return a, samples // a


@njit(cache=True, parallel=True)
def render_rows(row0, nrows, x0, width, height, sa, sb, s0, s1, seed, cam, geo, grid, objs, lights, env, prm,
                out, mbox):
    """Rows ``row0 .. row0 + nrows``, columns ``x0 .. x0 + out.shape[1]`` of the image (``width`` x
    ``height``): samples ``s0 .. s1`` of the pixel's ``sa x sb`` added, in order, to the sums in
    ``out`` (the caller divides by ``sa sb`` at the end: in batches or at once, the same sums in the
    same order, so a progressive render ends on the one-shot image bit for bit); rows in parallel,
    each thread walking with its own row of ``mbox`` (shading.mailboxes)."""
    no_rec = np.bool_(False)  # a plain bool, as from Python: walk_ray compiles once (see _emit)
    for kk in prange(nrows):
        k = scattered(kk, nrows)  # out's row; rows of unequal cost spread over the threads
        y = row0 + k
        work = thread_work_nb(mbox, len(geo[1]))
        rec = make_record_nb(1)
        acc = work[11]
        for i in range(out.shape[1]):
            x = x0 + i
            pix = y * width + x
            r = out[k, i, 0]
            g = out[k, i, 1]
            b = out[k, i, 2]
            for s in range(s0, s1):
                ox, oy, oz, dx, dy, dz = pixel_ray(cam, seed, pix, s, sa, sb, x, y, width, height)
                walk_ray(ox, oy, oz, dx, dy, dz, 0.0, np.inf, geo, grid, objs, lights, env, prm, work, rec, no_rec,
                         None)
                r += acc[0]
                g += acc[1]
                b += acc[2]
            out[k, i, 0] = r
            out[k, i, 1] = g
            out[k, i, 2] = b


# ----------------------------------------------------------------------------------- the API

def _cancelled(cancel) -> bool:
    if cancel is None:
        return False
    if hasattr(cancel, "is_set"):
        return bool(cancel.is_set())
    return bool(cancel())


def render(scene, state, *, width=None, height=None, samples=None, camera=None, progress=None,
           cancel=None, params: dict | None = None, preview=None,
           time_limit: float | None = None) -> np.ndarray:
    """Render ``state`` of ``scene`` with the §5 foam shader: linear RGB floats (H, W, 3), already
    multiplied by ``2^exposure``. ``width``, ``height``, ``samples``, ``camera`` (a dict like the
    preset's ``render.camera``) override the preset; ``params`` overrides other render keys.
    ``progress(fraction)`` is called as rows finish; ``cancel`` (a callable, or an object with
    ``is_set()``) is polled between bands of rows and stops the render with :class:`RenderCancelled`;
    ``preview(image, samples_done)`` makes the render progressive; ``time_limit`` (seconds) renders
    passes of ``samples`` for as long as that allows (:func:`render_frame`).
    """
    p = resolve(scene, state, width=width, height=height, samples=samples, camera=camera,
                overrides=params)
    frame = prepare(scene, state, p)
    return render_frame(frame, progress=progress, cancel=cancel, preview=preview, time_limit=time_limit)


PREVIEW_EVERY_S = 1.0  # a progressive render's batches: about this long each, after a first sample


def sample_batches(seconds_per_sample=None) -> int:
    """The next batch of a progressive render: 1 sample first, then as many as take about
    :data:`PREVIEW_EVERY_S` at the measured ``seconds_per_sample``, at least 1."""
    if seconds_per_sample is None:
        return 1
    return max(1, int(PREVIEW_EVERY_S / max(seconds_per_sample, 1e-9)))


def _rows(frame: Frame, args, row0, nrows, x0, W, H, sa, sb, s0, s1, out, mbox):
    """Samples ``s0 .. s1`` of rows ``row0 ..`` of a ``W`` x ``H`` image added to ``out`` by the
    frame's estimator: paper mode's §5 shader, plain path mode, or path mode with its radiance
    cache (foamlab/render/cache.py). ``args``: ``frame.kernel_args()``."""
    seed = frame.params.seed
    if frame.params.mode != "path":
        render_rows(row0, nrows, x0, W, H, sa, sb, s0, s1, seed, frame.cam, *args, out, mbox)
    elif frame.cache is not None:
        from . import cache as rc

        rc.render_rows(frame.cache, frame, row0, nrows, x0, W, H, sa, sb, s0, s1, seed, out, mbox)
    else:
        from .path import render_rows_path

        render_rows_path(row0, nrows, x0, W, H, sa, sb, s0, s1, seed, frame.cam, *args[:5], frame.envd, args[5],
                         out, mbox)


def render_frame(frame: Frame, progress=None, cancel=None, band: int | None = None,
                 window=None, preview=None, time_limit: float | None = None) -> np.ndarray:
    """The frame's image (H, W, 3); ``window = (x0, y0, w, h)`` renders only those pixels (each
    pixel's samples depend only on the seed and its index, so they equal the full image's).

    ``time_limit`` (seconds): render passes of ``samples`` each, pass ``j`` with seed ``seed + j``
    (each a whole stratified set, so the mean of any number of them is an unbiased image), for as
    long as the next pass is expected to end within the limit (the mean time of the passes so far),
    at least one; the image is their mean and :func:`time_limited` runs it and says how many passes
    it took (the same seed and number of passes give the same image). The denoiser, when on, runs
    after the limit. ``progress`` then reports the time used; ``preview`` is not used.

    ``preview(image, samples_done)``: progressive. The samples go in batches, one sample first,
    then about :data:`PREVIEW_EVERY_S` of them a batch; after each batch but the last ``preview``
    gets the image of the samples so far (exposed, not denoised). In path mode a one-sample look at
    half the size comes first (``samples_done = 0``), as its full-size sample takes seconds. Each
    pixel's sums are carried from batch to batch in the one-shot order, so the final image is the
    one-shot render's, bit for bit."""
    if time_limit is not None:
        return time_limited(frame, time_limit, progress=progress, cancel=cancel, band=band,
                            window=window)[0]
    p = frame.params
    W, H = p.width, p.height
    x0, y0, w, h = (0, 0, W, H) if window is None else (int(v) for v in window)
    if not (0 <= x0 and 0 <= y0 and w >= 1 and h >= 1 and x0 + w <= W and y0 + h <= H):
        raise PresetError("window", f"must be (x0, y0, w, h) inside the {W}x{H} image, got {window!r}")
    sa, sb = strata(p.samples)
    spp = sa * sb
    img = np.zeros((h, w, 3))
    args = frame.kernel_args()
    mbox = mailboxes(frame.geometry.count)  # each thread's, for the whole render
    if band is None:
        band = max(8, min(64, (200_000 // max(1, W * (p.samples if preview is None else 1))) or 8))
    if preview is not None and p.mode == "path" and window is None and spp > 1 and W >= 2 and H >= 2:
        # path mode's first sample of a full frame takes seconds: a one-sample look at half the
        # size first (a quarter of a sample's cost), shown enlarged, as samples_done = 0
        hw, hh = W // 2, H // 2
        small = np.zeros((hh, hw, 3))
        _rows(frame, args, 0, hh, 0, hw, hh, 1, 1, 0, 1, small, mbox)
        if _cancelled(cancel):
            raise RenderCancelled("render cancelled")
        big = np.repeat(np.repeat(small, 2, axis=0), 2, axis=1)  # an odd last row or column: repeated
        look = np.pad(big, ((0, H - big.shape[0]), (0, W - big.shape[1]), (0, 0)), mode="edge")
        preview(apply_exposure(look, p.exposure), 0)
    done, per_sample = 0, None
    while done < spp:
        s1 = spp if preview is None else min(spp, done + sample_batches(per_sample))
        t0 = time.perf_counter()
        for r0 in range(0, h, band):
            if _cancelled(cancel):
                raise RenderCancelled("render cancelled")
            n = min(band, h - r0)
            row0 = y0 + r0
            _rows(frame, args, row0, n, x0, W, H, sa, sb, done, s1, img[r0:r0 + n], mbox)
            if progress is not None:
                progress((done + (s1 - done) * (r0 + n) / h) / spp)
        per_sample = (time.perf_counter() - t0) / (s1 - done)
        done = s1
        if preview is not None and done < spp:
            preview(apply_exposure(img * (1.0 / done), p.exposure), done)
    img *= 1.0 / spp
    if p.denoised():
        from .denoise import denoise

        img = denoise(img)
    return apply_exposure(img, p.exposure)


def time_limited(frame: Frame, seconds: float, progress=None, cancel=None, band: int | None = None,
                 window=None) -> tuple[np.ndarray, int]:
    """:func:`render_frame` with ``time_limit = seconds``: (image, passes)."""
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (
            math.isfinite(seconds) and seconds > 0):
        raise PresetError("time_limit", f"must be a number of seconds > 0, got {seconds!r}")
    p = frame.params
    raw = replace(frame, params=replace(p, exposure=0.0, denoise=False))
    render_frame(raw, window=(0, 0, 1, 1))  # loads the kernels (numba's cache) before the clock starts
    total, passes, t0 = None, 0, time.perf_counter()
    while True:
        one = replace(raw, params=replace(raw.params, seed=p.seed + passes))
        img = render_frame(one, cancel=cancel, band=band, window=window)
        total = img if total is None else total + img
        passes += 1
        used = time.perf_counter() - t0
        if progress is not None:
            progress(min(1.0, used / seconds))
        if used + used / passes > seconds:
            break
    img = total * (1.0 / passes)
    if p.denoised():
        from .denoise import denoise

        img = denoise(img)
    return apply_exposure(img, p.exposure), passes


@dataclass
class ShadingPoint:
    """One shading point on a ray (§5): ``kind`` is film, separating_film, plateau_border, object or
    background; ``rule`` the rule that made it (1-5 as in docs/render.md; 6 glass pane, 7 opaque
    object, 8 environment); ``direction`` a Plateau border's principal direction (§5.2);
    ``spheres`` the state rows involved (objects: the object's index among the drawn objects);
    ``color`` and ``alpha`` what it contributes before compositing."""

    t: float
    kind: str
    position: np.ndarray
    normal: np.ndarray
    rule: int
    direction: np.ndarray | None
    spheres: tuple
    color: np.ndarray
    alpha: float


def shading_points(scene, state, origin, direction, *, params: dict | None = None,
                   max_points: int = 4096) -> list[ShadingPoint]:
    """The shading points of one ray from ``origin`` along ``direction`` (normalised here), in the
    order the shader composites them, with the same rules and parameters as :func:`render` (the
    walk does not stop early on transmittance here unless ``params`` sets ``min_transmittance``)."""
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    d = np.asarray(direction, dtype=np.float64).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise PresetError("origin", "must be 3 finite numbers")
    if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
        raise PresetError("direction", "must be 3 finite numbers, not all zero")
    d = d / np.linalg.norm(d)
    over = {"min_transmittance": 0.0}
    over.update(params or {})
    cam = {"position": o.tolist(), "look_at": (o + d).tolist(), "fov": 40.0,
           "up": [0.0, 0.0, 1.0] if abs(d[2]) < 0.99 else [1.0, 0.0, 0.0]}
    p = resolve(scene, state, width=1, height=1, camera=cam, overrides=over)
    frame = prepare(scene, state, p)
    work = make_work(frame.geometry.count)
    rec = make_record(int(max_points))
    n = walk_ray(o[0], o[1], o[2], d[0], d[1], d[2], 0.0, np.inf, *frame.kernel_args(), work, rec, True,
                 None)
    rec_t, rec_kind, rec_rule, rec_pos, rec_n, rec_dir, rec_sph, rec_rgb = rec
    index = frame.geometry.index
    out = []
    for i in range(n):
        kind = KIND_NAMES[rec_kind[i]]
        if kind == "object":
            sph = (int(rec_sph[i, 0]),)
        else:
            sph = tuple(int(index[s]) for s in rec_sph[i] if s >= 0)
        out.append(ShadingPoint(float(rec_t[i]), kind, rec_pos[i].copy(), rec_n[i].copy(),
                                int(rec_rule[i]), rec_dir[i].copy() if kind == "plateau_border" else None,
                                sph, rec_rgb[i, :3].copy(), float(rec_rgb[i, 3])))
    return out


def plateau_border_counts(scene, state, params: RenderParams, origins, directions,
                          max_points: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """For each ray ``origins[k] + t directions[k]`` (unit directions, (N, 3) each) with the
    resolved ``params``: how many Plateau borders §5's rules 1 and 2 find along it (the whole
    walk, as :func:`shading_points` sees it, not stopped by transmittance), and where an opaque
    object ends it (``inf`` where none does). ``foamlab.reference`` gives its tubes the diameter
    at which rays meet them as often."""
    frame = prepare(scene, state, replace(params, min_transmittance=0.0))
    work = make_work(frame.geometry.count)
    rec = make_record(int(max_points))
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    counts = np.zeros(len(o), np.int64)
    stops = np.full(len(o), np.inf)
    args = frame.kernel_args()
    for k in range(len(o)):
        n = walk_ray(o[k, 0], o[k, 1], o[k, 2], d[k, 0], d[k, 1], d[k, 2], 0.0, np.inf, *args, work, rec,
                     True, None)
        kinds, rules, ts = rec[1][:n], rec[2][:n], rec[0][:n]
        counts[k] = int(np.count_nonzero(kinds == PLATEAU_BORDER))
        opaque = np.nonzero((kinds == OBJECT) & (rules == RULE_OPAQUE))[0]
        if len(opaque):
            stops[k] = float(ts[opaque[0]])
    return counts, stops
