"""A path-traced reference: the same scene, state and render parameters rendered by Mitsuba 3.

``render_reference(scene, state, ...)`` has the contract of :func:`foamlab.render.render`: linear
RGB floats (H, W, 3), already multiplied by ``2^exposure``, with width, height, samples, camera
(auto-framed when the preset has none), lights, environment and exposure resolved by the same
:func:`foamlab.render.params.resolve`. It needs the optional extra ``reference``
(``pip install -e '.[reference]'``); without Mitsuba it raises :class:`ReferenceUnavailable`.

What the Mitsuba scene holds
----------------------------
- The foam: the exact film geometry, ``foamlab.geometry.foam_films(state, scene,
  periodic_view).mesh(kinds=("outer", "film", "border"), border_width=d)``
  (``resolution`` as that method's default unless ``mesh_resolution`` is given; a periodic scene's
  tile or block as the renderer draws it, its cut faces films), a triangle mesh passed to Mitsuba in memory (``mi.Mesh`` filled through
  ``mi.traverse``) with its vertex normals (the spheres', the film planes', the tubes' radial ones).
  Outer and separating films are thin liquid sheets, ``thindielectric`` (``int_ior`` = the render
  section's ``ior``, ``ext_ior`` 1); Plateau borders (closed tubes) are water, ``dielectric`` with the
  same indices. Mitsuba's ``dielectric`` reads inside and outside from the normals; the geometry's
  tubes face outward, and border faces wound inward throughout (negative enclosed volume) would be
  turned.
- The tubes' diameter ``d``: as much Plateau border as §5 finds (:func:`matched_border_width`).
  §5 makes a border where a ray crosses a gap between spheres shorter than ``w`` (rule 1) or leaves
  a triple overlap (rule 2), so its borders are as thick as the gaps and overlaps of the packing, up
  to ``w``; tubes of diameter ``w`` along every triple line, rim and contact line hold far more. On
  768 camera rays of the shipped presets (400x315, the frames of ``bench look``) tubes of diameter
  ``w`` are entered 4.5 (slide), 4.8 (slide-3000), 4.6 (glass) and 3.6 (dry) times as often as §5
  finds borders on the same rays (wet: 0.83 times); the matched diameters are 0.23 w, 0.23 w,
  0.22 w, 0.40 w and w (wet). ``d`` is the diameter at which the rays enter
  tubes as often as §5 finds borders (at most ``w``): the reference then draws the same amount of
  Plateau border, and the comparison is one of light transport and shading, not of how much liquid
  each renderer puts in the foam. ``border_width=`` a number overrides.
- The objects, placed by :func:`foamlab.render.objects.pack_objects` (the renderer's own placement,
  ``velocity * state.time`` included). ``opaque``: ``twosided`` ``diffuse`` with ``surface_color()``
  (foamlab turns an opaque object's normal to face the ray, so both sides are lit); ``glass``: a thin
  pane, ``thindielectric`` with the object's ``ior`` or ``glass_ior`` (foamlab's glass pane model); a
  glass sphere: a solid ball, ``dielectric`` (``int_ior`` = its index); ``liquid``: ``dielectric`` with
  an interior ``homogeneous`` medium, ``sigma_t`` = foamlab's ``sigma`` (an RGB in [0, 1] times
  ``scale``), ``albedo`` 0 (a container's faces wound so that its normals face outward, as
  ``dielectric`` reads inside from them); ``hidden``: left out; render-only objects are drawn. A
  plane is a square of half-size 1000 x the scene's size (the foam's extent or the camera's distance
  to it, the larger) around the camera's foot point, so it reaches the horizon to within 1e-3 rad.
  Spheres are Mitsuba spheres; containers are meshes of their faces (each face clipped by the other
  half-spaces, unbounded ones to the same large size). A glass container has every face; an opaque
  one only the faces whose plane has the camera on its inner side, the walls where camera rays
  *leave* it, as foamlab's cut-away draws them.
- The camera: the resolved pinhole camera as ``perspective`` (``fov_axis`` "y", the same look-at
  frame, image y down; with ``aperture_radius`` > 0 Mitsuba's ``thinlens`` with the same radius and
  focus distance, the model of foamlab/render/camera.py), ``hdrfilm`` rgb with a ``box`` reconstruction filter (each sample lands in the
  pixel it was taken in, as foamlab's jittered samples do), an ``independent`` sampler with
  ``samples`` per pixel, seeded with the render section's ``seed``: the same seed, variant, size and
  sample count give the same image. (The two renderers' sample patterns differ: foamlab's are
  stratified.)
- Lights, in foamlab's units: an opaque object's radiance is ``albedo (E(n) + sum_l I_l max(0, n . -l))``
  (shading.py, no ``1/pi``), so a white Lambert surface facing a light of power ``I = color *
  intensity`` has radiance ``I``. Mitsuba's ``diffuse`` has BRDF ``albedo / pi``, so the same radiance
  needs irradiance ``pi I``: ``directional`` gets ``irradiance = pi * color * intensity`` along the same
  travel direction. foamlab's point lights have no fall-off; a Mitsuba ``point`` light does
  (``1/d^2``), so it gets ``intensity = pi * color * intensity * d_c^2``, ``d_c`` the distance from the
  light to the foam's centre (the bounding box of the bubbles; the camera's look-at point when there
  are none): the two agree at the foam's centre, Mitsuba's is brighter nearer the light and darker
  farther away.
- The environment: ``map`` -> ``envmap`` with the map's own pixels in the same orientation (see
  ``emitters``), and so ``studio`` with its baked texture (foamlab/render/studio.py);
  ``constant`` -> ``constant`` with radiance ``color * intensity``; ``sky`` ->
  ``envmap`` whose bitmap holds foamlab's own :func:`foamlab.render.lights.environment` evaluated at
  each texel's direction in Mitsuba's latitude-longitude convention (row ``j`` of ``H`` at polar angle
  ``pi j / (H - 1)`` from the map's +y, column ``i`` of ``W`` at azimuth ``2 pi (i + 0.5) / W``), with the
  map's +y turned to the sky's ``up``, so each row is one value of ``dir . up``. Mitsuba interpolates
  bilinearly between rows (1025 rows, 0.18 degrees apart); the ``sqrt`` gradient's steep start at the
  horizon is the one place this shows (about 1% of ``zenith - horizon`` in the nearest row).
- The integrator: ``path`` (``volpath`` when a liquid, a medium, is drawn) with ``max_depth`` 128 and
  Russian roulette off (``rr_depth`` = ``max_depth``).
  In Mitsuba's counting a ray that meets ``k`` surfaces and then the environment needs depth
  ``k + 1`` (``k + 2`` to light a diffuse surface behind them). Camera rays on the foam of the shipped
  presets, one second simulated (of a 16 x 12 grid of rays, the 34 to 85 that meet it), cross these
  numbers of interfaces (films, twice the Plateau borders, glass panes, counted with
  ``shading_points``), median / 95th percentile / most:
  dry and wet 8 / 15-16 / 18-19, slide 8 / 22 / 26, glass 14 / 21 / 21, slide-3000 14 / 30 / 37. A
  path that reflects off a film (4 to 10%) crosses about as many again on its way out, and total
  internal reflection in a border can hold it longer. Measured on those foams (120x90, 32 samples,
  the mean radiance of the foam's pixels relative to depth 256): depth 32 gives 70-92%, depth 64
  94-99% (glass 94%, slide-3000 96%, dry 98%, slide 99%), depth 128 99.8-100%, at the same cost as
  64 within the runs' spread, since paths end by themselves when they leave the foam. A thin film in
  Mitsuba is lossless (every sampled event carries weight 1), so the path weight does not fall as it
  crosses films, and Russian roulette (ending at least 5% of the paths at every event beyond its depth
  and weighting the rest up) would only add noise. ``max_depth=`` overrides (``rr_depth`` follows).
- The variant: ``llvm_ad_rgb`` where a working libLLVM is present, else ``scalar_rgb``
  (:func:`choose_variant`). Dr.Jit aborts the whole process with some LLVM versions (LLVM 15 on
  Debian 12), so the LLVM variant is first tried in a child process on a tiny scene with every plugin
  used here; where Dr.Jit's own search fails, the libLLVM shared libraries found in the usual folders
  are tried, newest first, and the first that works is set as ``DRJIT_LIBLLVM_PATH``. On Debian:
  ``apt-get install libllvm19``.

What differs from foamlab's §5 shader (by design, not tuned away)
-----------------------------------------------------------------
- Films: Mitsuba's ``thindielectric`` applies ``2R / (1 + R)`` to the polarisation-averaged single-
  interface ``R``; foamlab applies it per polarisation, then averages (shading.film_R). Mitsuba's is
  higher away from normal incidence: for water (1.33) by 2% at 45 degrees, 5% at 60-70 and 2% at 80;
  for glass (1.5) by 3%, 8% (8.4% at 65) and 3% (the same below 20 degrees).
- Highlights: lights are points or directions (delta lights), and a film or a glass pane is a mirror
  (a delta BSDF): a path tracer never sees a delta light in a mirror, so films, panes and borders show
  the lights only as they light the diffuse objects. foamlab's ``cos^highlight_power`` highlight has no
  counterpart.
- Interference colours (``film_thickness``) are not rendered: Mitsuba's thin films are incoherent.
- Plateau borders are refracting water tubes, not §5.2's empirical ``diffusion`` + ``cos^n`` term with
  ``plateau_opacity``; ``diffusion``, ``cos_power``, ``plateau_opacity``, ``highlight_power`` and
  ``min_transmittance`` are not used.
- Every surface is seen: a path tracer sees every film of the mesh, in front of and behind others,
  with the interreflections between them; foamlab composites front to back and stops below
  ``min_transmittance``.
- Shadows: Mitsuba casts them and foamlab does not (except opaque objects on opaque objects). Shadow
  rays from a diffuse surface are blocked by films, panes and borders as by anything (the light that
  really passes through them, a caustic, is not found by a path tracer from delta lights), so the
  floor under a foam or inside a glass container is lit only by the environment and by light bounced
  off other diffuse surfaces. The cut-away walls of an opaque container are missing for every ray,
  not only for camera rays: light comes in, and reflected rays go out, where the front walls would
  be. foamlab's shadow rays meet a container at the wall where they leave it, so there nothing inside
  a closed opaque container is lit by a light (only by the environment term); in Mitsuba a light
  shines in through the missing walls.
- Diffuse objects see the whole environment: Mitsuba integrates it over the hemisphere (with
  occlusion and interreflection); foamlab takes the environment in the normal's direction, ``E(n)``.
  The two agree for a ``constant`` environment seen unoccluded; for the ``sky`` an upward plane gets
  ``horizon + 0.8 (zenith - horizon)`` in Mitsuba (the cosine-weighted mean of the ``sqrt`` gradient)
  and ``zenith`` in foamlab.
- Reflections: foamlab's films and panes reflect the environment in the mirror direction, ``E(r)``,
  never an object or another film; Mitsuba follows the reflected path wherever it goes.
- Point lights fall off as ``1/d^2`` (see above).
- The films are the mesh's triangles (``resolution`` segments on a circle) with interpolated normals,
  not exact spheres and planes: silhouettes are polygons and the tubes have ``border_sides`` sides.
- Sampling: both average ``samples`` jittered samples a pixel with a box filter, but with different
  random numbers (foamlab's are stratified), and the two Mitsuba variants differ from each other;
  the same seed gives the same image within one variant.
"""

from __future__ import annotations

import glob
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import PresetError
from .geometry.films import basis
from .render.lights import environment as _environment

EXTRA = "pip install -e '.[reference]'"
DEFAULT_MAX_DEPTH = 128
FALLBACK_VARIANT = "scalar_rgb"
LLVM_VARIANT = "llvm_ad_rgb"
RGB_VARIANTS = ("scalar_rgb", "llvm_ad_rgb", "llvm_rgb", "cuda_ad_rgb", "cuda_rgb")
FILM_KINDS = ("outer", "film")
BORDER_KINDS = ("border",)
PLANE_SIZE = 1e3  # half-size of a drawn plane, in units of the scene's size
ENV_ROWS = 1025
ENV_COLS = 64
LAST_INFO = None  # the ReferenceInfo of this process's last reference render (bench look reports it)


class ReferenceUnavailable(RuntimeError):
    """The reference renderer cannot run here: Mitsuba (the ``reference`` extra) is missing or the
    asked variant does not work."""


@dataclass
class ReferenceInfo:
    """How a reference image was made (the command line writes it into the PNG's metadata)."""

    variant: str
    max_depth: int
    rr_depth: int
    seed: int
    mitsuba_version: str
    triangles: int
    mesh_seconds: float  # building the film mesh (and matching its tubes' diameter)
    scene_seconds: float  # the Mitsuba scene: shapes, envmap, acceleration structure
    render_seconds: float  # mi.render
    integrator: str = "path"  # "volpath" when a liquid is drawn
    border_width: float = math.nan  # the tubes' diameter
    border_match: dict | None = None  # matched_border_width's counts, when it chose the diameter

    @property
    def seconds(self) -> float:
        return self.mesh_seconds + self.scene_seconds + self.render_seconds

    def to_dict(self) -> dict:
        return {"renderer": "mitsuba", "mitsuba_version": self.mitsuba_version,
                "variant": self.variant, "integrator": self.integrator, "max_depth": self.max_depth,
                "rr_depth": self.rr_depth, "seed": self.seed, "foam_triangles": self.triangles,
                "mesh_seconds": self.mesh_seconds, "scene_seconds": self.scene_seconds,
                "render_seconds": self.render_seconds, "border_width": self.border_width,
                "border_match": self.border_match}


# ------------------------------------------------------------------------- Mitsuba and variants

def import_mitsuba():
    """The ``mitsuba`` module, or :class:`ReferenceUnavailable` naming the extra."""
    try:
        import mitsuba as mi
    except ImportError as e:  # also raised when sys.modules["mitsuba"] is None
        raise ReferenceUnavailable(f"the reference renderer needs Mitsuba 3, which is not installed "
                                   f"({e}); install the extra: {EXTRA}") from None
    return mi


_PROBE = r"""
import numpy as np, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
T = mi.ScalarTransform4f
m = mi.Mesh("probe", 3, 1)
p = mi.traverse(m)
p["vertex_positions"] = type(p["vertex_positions"])(np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], np.float32))
p["faces"] = type(p["faces"])(np.array([0, 1, 2], np.uint32))
p.update()
sc = mi.load_dict({"type": "scene", "integrator": {"type": "path", "max_depth": 6, "rr_depth": 6},
    "sensor": {"type": "perspective", "fov": 40, "fov_axis": "y",
               "to_world": T().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
               "sampler": {"type": "independent", "sample_count": 2},
               "film": {"type": "hdrfilm", "width": 8, "height": 6, "pixel_format": "rgb",
                        "rfilter": {"type": "box"}}},
    "m": m, "s": {"type": "sphere", "bsdf": {"type": "thindielectric", "int_ior": 1.33}},
    "t": {"type": "sphere", "center": [1, 0, 0], "radius": 0.5,
          "bsdf": {"type": "dielectric", "int_ior": 1.33, "ext_ior": 1.0}},
    "r": {"type": "rectangle", "to_world": T().translate([0, 0, -2]).scale(5),
          "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse"}}},
    "e": {"type": "envmap", "bitmap": mi.Bitmap(np.ones((5, 8, 3), np.float32))},
    "c": {"type": "point", "position": [0, 0, 3]},
    "d": {"type": "directional", "direction": [0, 0, -1]}})
a = np.array(mi.render(sc, spp=2, seed=1))
assert a.shape == (6, 8, 3) and np.isfinite(a).all()
print("FOAMLAB_LLVM_OK")
"""

_llvm_checked: dict = {}


def _llvm_version(path: str) -> int:
    m = re.search(r"llvm-(\d+)", path) or re.search(r"LLVM(?:-|\.so\.)(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else 0


def llvm_candidates() -> list[str]:
    """libLLVM shared libraries in the usual folders, newest version first, one per version."""
    pats = ["/usr/lib/*-linux-gnu/libLLVM*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*",
            "/usr/lib64/libLLVM*.so*", "/usr/lib/libLLVM*.so*", "/usr/local/lib/libLLVM*.so*"]
    seen, out = set(), []
    for f in sorted({f for p in pats for f in glob.glob(p)}, key=lambda f: (-_llvm_version(f), f)):
        v = _llvm_version(f)
        key = os.path.realpath(f)
        if v in seen or key in seen or not os.path.isfile(key):
            continue
        seen.update((v, key))
        out.append(f)
    return out


def _probe_llvm(libpath: str | None, timeout: float = 120.0) -> bool:
    env = dict(os.environ)
    if libpath is not None:
        env["DRJIT_LIBLLVM_PATH"] = libpath
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                           timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0 and "FOAMLAB_LLVM_OK" in r.stdout


def llvm_works() -> bool:
    """Whether ``llvm_ad_rgb`` renders here (checked once a process, in child processes). May set
    ``DRJIT_LIBLLVM_PATH`` to the library that worked."""
    if "ok" in _llvm_checked:
        return _llvm_checked["ok"]
    mi = import_mitsuba()
    ok = False
    if LLVM_VARIANT in mi.variants():
        given = os.environ.get("DRJIT_LIBLLVM_PATH")
        if given:  # the user's choice: that library or none
            ok = _probe_llvm(given)
        elif _probe_llvm(None):  # Dr.Jit's own search
            ok = True
        else:
            for lib in llvm_candidates()[:4]:
                if _probe_llvm(lib):
                    os.environ["DRJIT_LIBLLVM_PATH"] = lib
                    ok = True
                    break
    _llvm_checked["ok"] = ok
    return ok


def choose_variant(variant: str | None = None) -> str:
    """``variant`` if given (an RGB variant this Mitsuba has; the LLVM ones only if they work), else
    ``llvm_ad_rgb`` when it works here, else ``scalar_rgb``."""
    mi = import_mitsuba()
    have = mi.variants()
    if variant is None:
        return LLVM_VARIANT if LLVM_VARIANT in have and llvm_works() else FALLBACK_VARIANT
    if variant not in RGB_VARIANTS:
        raise PresetError("variant", f"must be one of {', '.join(RGB_VARIANTS)} (or left out), "
                                     f"got {variant!r}")
    if variant not in have:
        raise ReferenceUnavailable(f"this Mitsuba has no variant {variant!r}; it has "
                                   f"{', '.join(v for v in have if v in RGB_VARIANTS)}")
    if variant.startswith("llvm") and not llvm_works():
        raise ReferenceUnavailable(f"variant {variant!r} does not work here: Dr.Jit found no working "
                                   f"libLLVM (on Debian: apt-get install libllvm19, or set "
                                   f"DRJIT_LIBLLVM_PATH); use scalar_rgb")
    return variant


# ---------------------------------------------------------------------------------- the foam

def foam_films(scene, state, params):
    """The foam's film network (``foamlab.geometry.foam_films``), a periodic scene's as the
    renderer draws it; None when the state has no bubbles."""
    if state.count == 0:
        return None
    from . import geometry

    view = getattr(params, "periodic_view", None)  # a periodic scene: the renderer's tile
    return geometry.foam_films(state, scene, periodic_view=view)


def foam_mesh(scene, state, params, resolution=None, border_width=None, films=None):
    """The foam's film mesh (a ``trimesh.Trimesh`` with ``face_attributes["kind"]``), or None when
    the state has no bubbles; its tubes of diameter ``border_width`` (default: the render
    section's ``plateau_width``)."""
    films = foam_films(scene, state, params) if films is None else films
    if films is None:
        return None
    width = float(params.plateau_width if border_width is None else border_width)
    kw = {"kinds": ("outer", "film", "border"), "border_width": width}
    if resolution is not None:
        kw["resolution"] = resolution
    return films.mesh(**kw)


# --------------------------------------------------------------- how thick the reference's borders are

BORDER_GRID = (32, 24)  # the camera rays matched_border_width counts along: one a cell, jittered


def camera_rays(params, grid=BORDER_GRID, seed: int = 0):
    """Origins and unit directions (N, 3) of camera rays through a jittered ``grid`` of the image's
    cells (the resolved camera of ``params``)."""
    from .render.camera import camera_array, camera_ray

    gx, gy = grid
    cam = camera_array(params.camera, params.width, params.height)
    rng = np.random.default_rng(seed)
    d = np.empty((gx * gy, 3))
    k = 0
    for j in range(gy):
        for i in range(gx):
            u, v = rng.random(2)
            d[k] = camera_ray(cam, (i + u) * params.width / gx, (j + v) * params.height / gy,
                              params.width, params.height)
            k += 1
    o = np.broadcast_to(np.asarray(params.camera["position"], float), d.shape).copy()
    return o, d


def tube_entries(mi, mesh, origins, directions, stops) -> float:
    """How many times the rays enter the mesh's Plateau border tubes (faces of kind ``border``,
    closed), before ``stops`` (an opaque object there): half the rays' intersections with them,
    Mitsuba's, in the variant set."""
    from .geometry import MESH_KINDS

    kinds = np.asarray(mesh.face_attributes["kind"]).reshape(-1)
    faces = np.asarray(mesh.faces)[kinds == MESH_KINDS.index("border")]
    if not len(faces) or not len(origins):
        return 0.0
    used, inv = np.unique(faces.reshape(-1), return_inverse=True)
    shape = _mi_mesh(mi, "borders", np.asarray(mesh.vertices)[used], inv.reshape(-1, 3),
                     mi.load_dict({"type": "diffuse"}))
    sc = mi.load_dict({"type": "scene", "b": shape})
    o = np.array(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    left = np.array(stops, dtype=np.float64)
    live = np.arange(len(o))
    hits = 0
    scalar = mi.variant().startswith("scalar")
    while len(live):
        if scalar:
            found = [sc.ray_intersect(mi.Ray3f(mi.Point3f(*o[k]), mi.Vector3f(*d[k]))) for k in live]
            t = np.array([float(h.t) if bool(h.is_valid()) else np.inf for h in found])
        else:
            si = sc.ray_intersect(mi.Ray3f(mi.Point3f(*[mi.Float(a) for a in o[live].T]),
                                           mi.Vector3f(*[mi.Float(a) for a in d[live].T])))
            ok = np.array(si.is_valid(), dtype=bool).reshape(-1)
            t = np.where(ok, np.array(si.t, dtype=np.float64).reshape(-1), np.inf)
        ok = t < left[live]
        hits += int(np.count_nonzero(ok))
        step = np.where(ok, t + 1e-6 * np.maximum(1.0, t), 0.0)
        o[live] += d[live] * step[:, None]
        left[live] -= step
        live = live[ok]
    return hits / 2.0


def matched_border_width(scene, state, params, mi, films=None, grid=BORDER_GRID,
                         resolution=None) -> dict:
    """The diameter of the reference's Plateau border tubes: the one at which the camera rays of
    ``grid`` (:func:`camera_rays`) enter tubes as often as §5's rules 1 and 2 find Plateau borders on
    the same rays (``foamlab.render.renderer.plateau_border_counts``; each ray up to the opaque object
    that ends it), at most ``plateau_width`` (§5's largest border width), since §5 sizes a border by
    the gap the ray crosses (rule 1: up to ``w``) or by the three spheres' overlap (rule 2), where a
    tube of diameter ``w`` along every triple line, rim and contact line holds several times more
    liquid on the shipped presets (docs/look.md). Entries are counted at ``w`` and again at the
    proportional diameter; the result is that second diameter times the ratio left (entries grow
    nearly in proportion to the diameter). Returns ``{"width", "borders", "entries_at_w",
    "entries_at_first", "rays"}`` (``width`` 0 where §5 finds no border on the rays; ``w`` where the
    tubes at ``w`` are met no more often than §5's borders). ``resolution``: the mesh's, as the
    rendered mesh's (default: the mesh's default)."""
    from .render.renderer import plateau_border_counts

    w = float(params.plateau_width)
    films = foam_films(scene, state, params) if films is None else films
    out = {"width": w, "borders": 0, "entries_at_w": None, "entries_at_first": None, "rays": 0}
    if films is None or w <= 0:
        return out
    o, d = camera_rays(params, grid)
    counts, stops = plateau_border_counts(scene, state, params, o, d)
    target = int(counts.sum())
    out.update(borders=target, rays=len(o))
    if target == 0:
        out["width"] = 0.0
        return out
    kw = {} if resolution is None else {"resolution": resolution}
    at_w = tube_entries(mi, films.mesh(kinds=("border",), border_width=w, **kw), o, d, stops)
    out["entries_at_w"] = at_w
    if at_w <= target:
        return out
    first = w * target / at_w
    at_first = tube_entries(mi, films.mesh(kinds=("border",), border_width=first, **kw), o, d, stops)
    out["entries_at_first"] = at_first
    out["width"] = min(w, first * target / at_first) if at_first > 0 else first
    return out


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """The volume a set of closed surfaces encloses, positive when the faces are wound (and so
    their normals point) outward: ``sum (a . (b x c)) / 6`` about the vertices' centroid."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        return 0.0
    c = v.mean(axis=0)
    a, b, d = (v[f[:, k]] - c for k in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, d))) / 6.0


def _mi_mesh(mi, name, vertices, faces, bsdf, normals=None, medium=None):
    props = mi.Properties()
    props["bsdf"] = bsdf
    if medium is not None:
        props["interior"] = medium
    m = mi.Mesh(name, len(vertices), len(faces), props, has_vertex_normals=normals is not None)
    p = mi.traverse(m)
    vt, ft = type(p["vertex_positions"]), type(p["faces"])
    p["vertex_positions"] = vt(np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1))
    p["faces"] = ft(np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1))
    if normals is not None:
        p["vertex_normals"] = vt(np.ascontiguousarray(normals, dtype=np.float32).reshape(-1))
    p.update()
    return m


def _submesh(vertices, normals, faces):
    used, inv = np.unique(faces.reshape(-1), return_inverse=True)
    return vertices[used], normals[used], inv.reshape(-1, 3)


def foam_shapes(mesh, ior: float, mi=None, kinds=None) -> dict:
    """Mitsuba shapes for the foam mesh (``face_attributes["kind"]`` indexing ``kinds``, default
    ``foamlab.geometry.MESH_KINDS``): ``foam_films`` (outer and separating films,
    ``thindielectric``) and ``foam_borders`` (Plateau borders, ``dielectric``), both with the mesh's
    vertex normals; a key is absent when it has no faces. Needs a variant set (``mi.set_variant``)."""
    mi = mi or import_mitsuba()
    if mesh is None or len(mesh.faces) == 0:
        return {}
    from .geometry import MESH_KINDS

    kinds = tuple(kinds) if kinds is not None else MESH_KINDS
    kind = np.asarray(mesh.face_attributes["kind"]).reshape(-1)
    if kind.shape != (len(mesh.faces),):
        raise ValueError(f"mesh.face_attributes['kind'] must have one entry a face ({len(mesh.faces)}), "
                         f"got {kind.shape}")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    n = np.asarray(mesh.vertex_normals, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    idx = {k: i for i, k in enumerate(kinds)}
    film = np.isin(kind, [idx[k] for k in FILM_KINDS if k in idx])
    border = np.isin(kind, [idx[k] for k in BORDER_KINDS if k in idx])
    out = {}
    if film.any():
        vv, nn, ff = _submesh(v, n, f[film])
        out["foam_films"] = _mi_mesh(mi, "foam_films", vv, ff, mi.load_dict(
            {"type": "thindielectric", "int_ior": float(ior), "ext_ior": 1.0}), nn)
    if border.any():
        vv, nn, ff = _submesh(v, n, f[border])
        if signed_volume(vv, ff) < 0:  # wound inward throughout: turn them out
            ff, nn = ff[:, ::-1], -nn
        out["foam_borders"] = _mi_mesh(mi, "foam_borders", vv, ff, mi.load_dict(
            {"type": "dielectric", "int_ior": float(ior), "ext_ior": 1.0}), nn)
    return out


# ------------------------------------------------------------------------------- the objects

def _clip_polygon(poly: np.ndarray, m: np.ndarray, o: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of the convex polygon (k, 3) with ``m . p >= o``."""
    if len(poly) == 0:
        return poly
    s = poly @ m - o
    out = []
    n = len(poly)
    for i in range(n):
        j = (i + 1) % n
        if s[i] >= 0:
            out.append(poly[i])
        if (s[i] >= 0) != (s[j] >= 0):
            t = s[i] / (s[i] - s[j])
            out.append(poly[i] + t * (poly[j] - poly[i]))
    return np.array(out).reshape(-1, 3)


def convex_faces(hs: np.ndarray, centre: np.ndarray, half: float) -> list[tuple[int, np.ndarray]]:
    """The faces of the region ``hs[k, :3] . p >= hs[k, 3]`` (all k) as ``(k, polygon (n, 3))``: face
    k is a square of half-size ``half`` on its plane, centred at ``centre``'s projection, clipped by
    the other half-spaces. Faces clipped away are left out."""
    out = []
    for k in range(len(hs)):
        m = np.asarray(hs[k, :3], dtype=np.float64)
        m = m / np.linalg.norm(m)
        o = float(hs[k, 3]) / float(np.linalg.norm(hs[k, :3]))
        c = centre - (centre @ m - o) * m
        u, w = basis(m)
        poly = np.array([c + half * (su * u + sw * w) for su, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        for j in range(len(hs)):
            if j != k:
                poly = _clip_polygon(poly, hs[j, :3], hs[j, 3])
        if len(poly) >= 3:
            e = np.cross(poly[1:-1] - poly[0], poly[2:] - poly[0])
            if np.linalg.norm(e.sum(axis=0)) > 1e-12 * half * half:
                out.append((k, poly))
    return out


def _polygons_mesh(polys):
    verts, faces, base = [], [], 0
    for poly in polys:
        n = len(poly)
        verts.append(poly)
        faces.extend([base, base + i, base + i + 1] for i in range(1, n - 1))
        base += n
    return np.concatenate(verts), np.array(faces, dtype=np.int64)


def _rgb(c):
    return {"type": "rgb", "value": [float(x) for x in c]}


def object_shapes(mi, scene, time_: float, camera_pos: np.ndarray, centre: np.ndarray, size: float,
                  glass_ior: float) -> dict:
    """Mitsuba shapes for the drawn objects, as :func:`foamlab.render.objects.pack_objects` places
    them (see the module docstring)."""
    from .render.objects import (APP_GLASS, APP_LIQUID, APP_OPAQUE, APP_SOLID, M_IOR, M_SIGMA, OBJ_PLANE,
                                 OBJ_SPHERE, pack_objects)

    kind, app, col, sph, hs_start, hs, mat = pack_objects(scene, time_)
    out = {}
    half = PLANE_SIZE * size
    for k in range(len(kind)):
        ior = float(mat[k, M_IOR]) if mat[k, M_IOR] > 0 else float(glass_ior)
        interior = None
        if app[k] == APP_GLASS:
            bsdf = {"type": "thindielectric", "int_ior": ior, "ext_ior": 1.0}
        elif app[k] in (APP_SOLID, APP_LIQUID):
            bsdf = {"type": "dielectric", "int_ior": ior, "ext_ior": 1.0}
            if app[k] == APP_LIQUID:
                sig = np.asarray(mat[k, M_SIGMA:M_SIGMA + 3], float)
                top = max(float(sig.max()), 1e-12)  # Mitsuba's RGB must lie in [0, 1]: sigma_t = rgb * scale
                interior = {"type": "homogeneous", "albedo": 0.0, "sigma_t": _rgb(sig / top),
                            "scale": top}
        else:
            bsdf = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(col[k])}}
        name = f"object_{k}"
        if kind[k] == OBJ_SPHERE:
            out[name] = {"type": "sphere", "center": [float(x) for x in sph[k, :3]],
                         "radius": float(sph[k, 3]), "bsdf": bsdf}
            if interior is not None:
                out[name]["interior"] = interior
            continue
        h = hs[hs_start[k]:hs_start[k + 1]]
        faces = convex_faces(h, camera_pos if kind[k] == OBJ_PLANE else centre, half)
        if kind[k] != OBJ_PLANE and app[k] == APP_OPAQUE:  # cut-away: the walls rays leave through
            faces = [(j, poly) for j, poly in faces if h[j, :3] @ camera_pos - h[j, 3] > 0]
        if not faces:
            continue
        v, f = _polygons_mesh([poly for _, poly in faces])
        if interior is not None:
            # a closed body: dielectric reads inside from the normals, which must face outward
            # (the half-space normals face inward: wind every face so its normal is -m)
            polys = []
            for j, poly in faces:
                e = np.cross(poly[1] - poly[0], poly[2] - poly[0])
                polys.append(poly[::-1] if e @ h[j, :3] > 0 else poly)
            v, f = _polygons_mesh(polys)
            out[name] = _mi_mesh(mi, name, v, f, mi.load_dict(bsdf), medium=mi.load_dict(interior))
        else:
            out[name] = _mi_mesh(mi, name, v, f, mi.load_dict(bsdf))
    return out


def has_media(scene) -> bool:
    """Whether a drawn object holds a participating medium (a liquid: the integrator is then
    ``volpath``)."""
    return any(o.surface_appearance() == "liquid" for o in scene.objects)


# ------------------------------------------------------------------------- lights, environment

@njit(cache=True)
def _env_texels(env_kind, env_cols, env_up, dirs, out):
    for i in range(dirs.shape[0]):
        _environment(env_kind, env_cols, env_up, dirs[i, 0], dirs[i, 1], dirs[i, 2], out[i])


def envmap_directions(rows: int, cols: int) -> np.ndarray:
    """(rows, cols, 3) unit directions of Mitsuba's ``envmap`` texels in the map's own frame: row j at
    polar angle ``pi j / (rows - 1)`` from +y, column i at azimuth ``phi = 2 pi (i + 0.5) / cols``,
    direction ``(sin phi sin theta, cos theta, -cos phi sin theta)``."""
    th = np.pi * np.arange(rows) / (rows - 1)
    ph = 2 * np.pi * (np.arange(cols) + 0.5) / cols
    st, ct = np.sin(th)[:, None], np.cos(th)[:, None]
    return np.stack(np.broadcast_arrays(np.sin(ph)[None] * st, ct, -np.cos(ph)[None] * st), axis=-1)


def sky_envmap(environment: dict, rows: int = ENV_ROWS, cols: int = ENV_COLS):
    """(bitmap (rows, cols, 3) float32, rotation (3, 3)): foamlab's sky at every texel's direction,
    with the map's +y along the sky's up."""
    from .render.lights import map_frame, pack_environment

    ek, ec, eu = pack_environment(environment)
    rot = map_frame(eu).T  # the map's frame -> world: +y to the sky's up
    d = envmap_directions(rows, cols) @ rot.T
    out = np.zeros((rows * cols, 3))
    _env_texels(ek, ec, eu, np.ascontiguousarray(d.reshape(-1, 3)), out)
    return out.reshape(rows, cols, 3).astype(np.float32), rot


def emitters(mi, params, centre: np.ndarray, size: float = 1.0) -> dict:
    """Mitsuba emitters for the lights and the environment (zero ones are left out, which changes
    nothing but Mitsuba's choice of which emitter to sample). A point light at the foam's centre
    itself is scaled by ``size^2`` instead of ``d_c^2 = 0``."""
    from .render.lights import pack_lights

    out = {}
    kind, vec, rgb = pack_lights(params.lights)
    for i in range(len(kind)):
        if not np.any(rgb[i] > 0):
            continue
        if params.lights[i]["kind"] == "directional":
            out[f"light_{i}"] = {"type": "directional", "direction": [float(x) for x in vec[i]],
                                 "irradiance": _rgb(math.pi * rgb[i])}
        else:
            d2 = float(np.sum((vec[i] - centre) ** 2)) or size * size
            out[f"light_{i}"] = {"type": "point", "position": [float(x) for x in vec[i]],
                                 "intensity": _rgb(math.pi * rgb[i] * d2)}
    env = params.environment
    s = float(env.get("intensity", 1.0))
    if env["kind"] == "constant":
        c = np.asarray(env["color"], float) * s
        if np.any(c > 0):
            out["environment"] = {"type": "constant", "radiance": _rgb(c)}
    elif env["kind"] in ("map", "studio"):  # the texture and frame foamlab samples (lights.map_texel)
        from .render.lights import environment_map

        tex, frame = environment_map(env)
        if np.any(tex > 0):
            m = np.eye(4)
            m[:3, :3] = frame.T  # map frame -> world
            out["environment"] = {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(tex)),
                                  "to_world": mi.ScalarTransform4f(m.tolist())}
    else:
        bmp, rot = sky_envmap(env)
        if np.any(bmp > 0):
            m = np.eye(4)
            m[:3, :3] = rot
            out["environment"] = {"type": "envmap", "bitmap": mi.Bitmap(bmp),
                                  "to_world": mi.ScalarTransform4f(m.tolist())}
    return out


# ------------------------------------------------------------------------------- the scene

def _extent(state, fallback_centre):
    if state.count:
        p, r = np.asarray(state.positions), np.asarray(state.radii)
        lo, hi = np.min(p - r[:, None], axis=0), np.max(p + r[:, None], axis=0)
        return (lo + hi) / 2, float(np.max(hi - lo))
    return np.asarray(fallback_centre, float), 0.0


def _seed32(seed: int) -> int:
    seed = int(seed)
    return (seed ^ (seed >> 32)) & 0xFFFFFFFF


def scene_dict(mi, scene, state, params, *, max_depth: int, foam=None) -> dict:
    """The Mitsuba scene (a ``mi.load_dict`` dictionary) for ``state`` of ``scene`` with resolved
    ``params``; ``foam`` the film mesh (or None)."""
    cam = params.camera
    pos = np.asarray(cam["position"], float)
    look = np.asarray(cam["look_at"], float)
    centre, ext = _extent(state, look)
    size = max(ext, float(np.linalg.norm(pos - centre)), 1e-9)
    d = {
        "type": "scene",
        "integrator": {"type": "volpath" if has_media(scene) else "path", "max_depth": int(max_depth),
                       "rr_depth": int(max_depth), "hide_emitters": False},
        "sensor": {
            "type": "perspective", "fov": float(cam["fov"]), "fov_axis": "y",
            "near_clip": 1e-4 * size, "far_clip": 1e4 * size,
            "to_world": mi.ScalarTransform4f().look_at(origin=pos.tolist(), target=look.tolist(),
                                                       up=[float(x) for x in cam.get("up", (0, 0, 1))]),
            "sampler": {"type": "independent", "sample_count": params.samples},
            "film": {"type": "hdrfilm", "width": params.width, "height": params.height,
                     "pixel_format": "rgb", "component_format": "float32", "rfilter": {"type": "box"}},
        },
    }
    from .render.camera import lens

    aperture, focus = lens(cam)
    if aperture > 0:  # the thin lens (foamlab/render/camera.py): Mitsuba's own, the same model
        d["sensor"].update(type="thinlens", aperture_radius=aperture, focus_distance=focus)
    d.update(object_shapes(mi, scene, float(state.time), pos, centre, size, params.glass_ior))
    d.update(foam_shapes(foam, params.ior, mi) if foam is not None else {})
    d.update(emitters(mi, params, centre, size))
    return d


def _check_depth(max_depth):
    if max_depth is None:
        return DEFAULT_MAX_DEPTH
    if (isinstance(max_depth, bool) or not isinstance(max_depth, (int, np.integer))
            or not 1 <= max_depth <= 100000):
        raise PresetError("max_depth", f"must be an integer from 1 to 100000, got {max_depth!r}")
    return int(max_depth)


def _check_border_width(border_width):
    if isinstance(border_width, str) and border_width == "matched":
        return border_width
    if (isinstance(border_width, bool) or not isinstance(border_width, (int, float, np.integer, np.floating))
            or not (math.isfinite(border_width) and border_width >= 0)):
        raise PresetError("border_width", f'must be "matched" or a number >= 0, got {border_width!r}')
    return float(border_width)


def render_reference_resolved(scene, state, params, *, max_depth=None, variant=None,
                              mesh_resolution=None, border_width="matched") -> tuple[np.ndarray, ReferenceInfo]:
    """:func:`render_reference` for already resolved ``params`` (a :class:`RenderParams`); returns
    the image and how it was made."""
    from .render.renderer import check_state

    check_state(state)
    depth = _check_depth(max_depth)
    bw = _check_border_width(border_width)
    mi = import_mitsuba()
    var = choose_variant(variant)
    t0 = time.perf_counter()
    mi.set_variant(var)
    films = foam_films(scene, state, params)
    match = None
    if bw == "matched":
        match = matched_border_width(scene, state, params, mi, films, resolution=mesh_resolution)
        bw = match["width"]
    foam = foam_mesh(scene, state, params, mesh_resolution, border_width=bw, films=films)
    t1 = time.perf_counter()
    sc = mi.load_dict(scene_dict(mi, scene, state, params, max_depth=depth, foam=foam))
    t2 = time.perf_counter()
    img = np.array(mi.render(sc, seed=_seed32(params.seed), spp=params.samples), dtype=np.float64)
    t3 = time.perf_counter()
    img = img.reshape(params.height, params.width, -1)[:, :, :3]
    from .render.image import apply_exposure

    img = apply_exposure(img, params.exposure)
    info = ReferenceInfo(var, depth, depth, int(params.seed), str(mi.__version__),
                         0 if foam is None else len(foam.faces), t1 - t0, t2 - t1, t3 - t2,
                         "volpath" if has_media(scene) else "path", float(bw), match)
    global LAST_INFO
    LAST_INFO = info
    return img, info


def render_reference(scene, state, *, width=None, height=None, samples=None, camera=None,
                     params: dict | None = None, max_depth=None, variant=None,
                     mesh_resolution=None, border_width="matched") -> np.ndarray:
    """Render ``state`` of ``scene`` with Mitsuba 3's path tracer: linear RGB floats (H, W, 3),
    already multiplied by ``2^exposure``, the arguments as in :func:`foamlab.render.render`.
    ``max_depth`` (default 128) caps the path length; ``variant`` forces a Mitsuba variant
    (default: ``llvm_ad_rgb`` when it works here, else ``scalar_rgb``); ``mesh_resolution`` is passed
    to the film mesh when given; ``border_width``: the Plateau border tubes' diameter,
    ``"matched"`` (default, :func:`matched_border_width`) or a number (``plateau_width`` gives
    tubes as wide as §5's widest border). Raises :class:`ReferenceUnavailable` without Mitsuba."""
    from .render.params import resolve

    import_mitsuba()
    p = resolve(scene, state, width=width, height=height, samples=samples, camera=camera,
                overrides=params)
    return render_reference_resolved(scene, state, p, max_depth=max_depth, variant=variant,
                                     mesh_resolution=mesh_resolution, border_width=border_width)[0]
