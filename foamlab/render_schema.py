"""The preset's ``render`` section: keys, defaults and validation (``validate_render``).

Part of the preset's schema (scene.py validates a scene's render section with it when the scene is
loaded); the renderer resolves a validated section for one frame in foamlab/render/params.py.
Every key is optional. Errors are :class:`foamlab.errors.PresetError` with the field path
(``render.camera.fov``) and what is allowed. The table of keys, defaults and ranges is in
docs/render.md and in :data:`SCHEMA_DOC`.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from .errors import PresetError

TONEMAPS = ("clamp", "reinhard", "aces")
MODES = ("paper", "path")
MAX_DEPTH = 4096
MAX_SIZE = 16384
MAX_SAMPLES = 4096
MAX_TILES = 64  # periodic_view tiles: nx ny nz at most (foamlab/geometry/tile.py)
PERIODIC_VIEWS = ("tile", "off")

DEFAULT_LIGHTS = [
    {"kind": "directional", "direction": [0.3, 0.5, -1.0], "color": [1.0, 0.97, 0.92], "intensity": 0.8},
    {"kind": "directional", "direction": [-0.6, -0.3, -0.4], "color": [0.75, 0.85, 1.0], "intensity": 0.25},
]
DEFAULT_ENVIRONMENT = {"kind": "sky", "zenith": [0.06, 0.09, 0.16], "horizon": [0.22, 0.24, 0.28],
                       "ground": [0.05, 0.05, 0.05], "up": [0.0, 0.0, 1.0], "intensity": 1.0}

# key: (default, description of what is allowed) -- for docs and messages
SCHEMA_DOC = {
    "mode": ("paper", "'paper' (the §5 local shading) or 'path' (light transport along the same "
                      "§5 reconstruction: foamlab/render/path.py)"),
    "camera": (None, "an object {position, look_at, up, fov, aperture_radius, focus_distance}; leave "
                     "position and look_at out to frame the foam; aperture_radius > 0 (scene units, "
                     "default 0: a pinhole) gives a thin lens with depth of field, in focus at "
                     "focus_distance along the view (default: the distance to look_at)"),
    "width": (800, f"an integer from 1 to {MAX_SIZE}"),
    "height": (630, f"an integer from 1 to {MAX_SIZE}"),
    "samples": (1, f"samples per pixel, an integer from 1 to {MAX_SAMPLES} (stratified, jittered)"),
    "seed": (0, "an integer >= 0"),
    "lights": (DEFAULT_LIGHTS, "a list of {kind: point|directional, position|direction, color, intensity}; "
                               "left out: two directional lights, or none under the studio environment "
                               "(its boxes light the scene; the paper mode's shader sees them as "
                               "directional lights)"),
    "environment": (DEFAULT_ENVIRONMENT, ("{kind: sky, zenith, horizon, ground, up, intensity}, "
                                          "{kind: constant, color, intensity}, "
                                          "{kind: map, path (.hdr or .exr), rotation, up, intensity} or "
                                          "{kind: studio, rotation, up, floor, backdrop, intensity} "
                                          "(the built-in procedural studio, no file)")),
    "plateau_width": (None, "the largest Plateau border width w (§5), a number > 0 in scene units; "
                            "null or left out: 0.5 times the mean bubble radius"),
    "diffusion": (0.8, "a number from 0 to 100: weight of the summed light intensities (§5.2)"),
    "cos_power": (8.0, "n in cos^n(theta), a number from 0 to 10000 (§5.2)"),
    "plateau_opacity": (0.5, "a number from 0 to 1: the alpha of a Plateau border"),
    "ior": (1.33, "the liquid's index of refraction, a number from 1 to 3 (§5.1)"),
    "glass_ior": (1.5, "the index of refraction of glass walls, a number from 1 to 3"),
    "highlight_power": (300.0, "the exponent of the lights' highlight on films and glass, 1 to 1e6"),
    "exposure": ("auto", ("in stops: the image is multiplied by 2^exposure, a number from -20 to 20, "
                          "or \"auto\": chosen from the image's luminance (foamlab/render/image.py "
                          "auto_exposure)")),
    "tonemap": ("aces", "one of " + ", ".join(TONEMAPS)),
    "min_transmittance": (1e-3, "a number from 0 to 0.5: the walk along a ray stops below it"),
    "max_depth": (64, f"path mode: the most scattering events on a path, an integer from 1 to {MAX_DEPTH}"),
    "roulette_depth": (8, f"path mode: Russian roulette from this many scattering events on, an integer "
                          f"from 0 to {MAX_DEPTH}"),
    "denoise": ("auto", "path mode: \"auto\" (denoise with Open Image Denoise when the 'denoise' extra is "
                        "installed), true or false (foamlab/render/denoise.py)"),
    "film_next_event": (True, "path mode: true (the light of the environment that the films and glass "
                              "panes a path passes reflect is estimated by a shadow ray from one of them: "
                              "less noise, foamlab/render/path.py) or false (only by the path's own "
                              "reflections)"),
    "radiance_cache": (None, "path mode: null (every sample follows one path: unbiased) or {directions, "
                             "spacing, smooth, rest, exact} (true: the defaults 1024, 5, 0.5, 0.03, 0.03): the "
                             "camera ray's films and borders composited as in §5 and the light they reflect "
                             "and scatter read from a cache of path-traced radiance on a grid of probes (directions: "
                             "paths a probe, an integer from 4 to 16384; spacing: the probes' spacing in mean "
                             "bubble radii, a number from 0.25 to 64; smooth: the weight of the neighbouring "
                             "probes' mean in each probe's light, 0 (none) to 1; rest: the camera ray's "
                             "transmittance below which the cache gives the light beyond, 0 to 1; exact: the "
                             "share of the camera's ray, transmittance times reflectance, from 0 to 1, from which a "
                             "film's mirror image is walked rather than read from the cache): a "
                             "converged-looking frame in a few samples, biased (foamlab/render/cache.py)"),
    "plateau_color": ([1.0, 1.0, 1.0], "path mode: the fraction of each colour a Plateau border passes "
                                       "on when it scatters light (the liquid's absorption), 3 numbers "
                                       "from 0 to 1"),
    "periodic_view": ("tile", "a periodic scene's picture (foamlab/geometry/tile.py): \"tile\" (one box "
                              "of the periodic foam, the bubbles and their images cut at the periodic "
                              "faces), {\"tiles\": [nx, ny, nz]} (that box repeated, integers >= 1, 1 on "
                              f"the axes that do not repeat, at most {MAX_TILES} boxes in all) or "
                              "\"off\" (the wrapped spheres as they are); no effect without a periodic box"),
    "film_thickness": (None, "null (films reflect incoherently, §5.1) or {top_nm, bottom_nm, jitter}: "
                             "interference colours, films thinning from bottom_nm at the foam's "
                             "bottom to top_nm at its top (0 to 5000 nm), each bubble's "
                             "varied by +- jitter (0 to 1) of it"),
}


def _num(v, path, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, what=None):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PresetError(path, f"must be a number ({what or _range(lo, hi, lo_open, hi_open)}), "
                          f"got {type(v).__name__}")
    x = float(v)
    if not math.isfinite(x):
        raise PresetError(path, f"must be a finite number, got {v}")
    if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise PresetError(path, f"must be {what or _range(lo, hi, lo_open, hi_open)}, got {v}")
    return x


def _range(lo, hi, lo_open, hi_open):
    parts = []
    if lo > -math.inf:
        parts.append(("> " if lo_open else ">= ") + f"{lo:g}")
    if hi < math.inf:
        parts.append(("< " if hi_open else "<= ") + f"{hi:g}")
    return "a number " + " and ".join(parts) if parts else "a finite number"


def _int(v, path, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) and not (
            isinstance(v, float) and v.is_integer()):
        raise PresetError(path, f"must be an integer from {lo} to {hi}, got {v!r}")
    x = int(v)
    if x < lo or x > hi:
        raise PresetError(path, f"must be an integer from {lo} to {hi}, got {x}")
    return x


def _vec3(v, path, nonzero=False, lo=-math.inf):
    if not isinstance(v, (list, tuple, np.ndarray)) or len(v) != 3:
        raise PresetError(path, f"must be a list of 3 numbers, got {v!r}")
    out = [_num(x, f"{path}[{i}]", lo=lo) for i, x in enumerate(v)]
    if nonzero and not math.hypot(*out) > 0:
        raise PresetError(path, "must be a non-zero vector")
    return out


def _obj(d, path, allowed):
    if not isinstance(d, dict):
        raise PresetError(path, f"must be an object, got {type(d).__name__}")
    for k in d:
        if k not in allowed:
            raise PresetError(f"{path}.{k}", f"unknown field; allowed: {', '.join(allowed)}")
    return d


RADIANCE_CACHE = {"directions": 1024, "spacing": 5.0, "smooth": 0.5, "rest": 0.03, "exact": 0.03}
MAX_PROBES = 4_000_000  # the cache's probes at most (foamlab/render/cache.py): 864 bytes each


def _radiance_cache(d, path):
    """``render.radiance_cache``: None, or the cache's settings with the defaults filled in."""
    if d is None or d is False:
        return None
    if d is True:
        return dict(RADIANCE_CACHE)
    _obj(d, path, tuple(RADIANCE_CACHE))
    v = dict(RADIANCE_CACHE, **d)
    return {"directions": _int(v["directions"], f"{path}.directions", 4, 16384),
            "spacing": _num(v["spacing"], f"{path}.spacing", 0.25, 64),
            "smooth": _num(v["smooth"], f"{path}.smooth", 0, 1),
            "rest": _num(v["rest"], f"{path}.rest", 0, 1),
            "exact": _num(v["exact"], f"{path}.exact", 0, 1)}


def _camera(d, path):
    _obj(d, path, ("position", "look_at", "up", "fov", "aperture_radius", "focus_distance"))
    out = {"fov": 40.0}
    if "fov" in d:
        out["fov"] = _num(d["fov"], path + ".fov", 0, 180, True, True,
                          "a vertical field of view in degrees, > 0 and < 180")
    # the thin lens (foamlab/render/camera.py): kept only when given, so that a pinhole camera's
    # dictionary is what it was
    if "aperture_radius" in d:
        out["aperture_radius"] = _num(d["aperture_radius"], path + ".aperture_radius", 0, 1e6,
                                      what="the lens radius in scene units, from 0 (a pinhole) to 1e6")
    if "focus_distance" in d:
        out["focus_distance"] = _num(d["focus_distance"], path + ".focus_distance", 0, 1e9, True,
                                     what="the distance of the plane in focus along the view, in "
                                          "scene units, > 0 and <= 1e9")
    if "up" in d:
        out["up"] = _vec3(d["up"], path + ".up", nonzero=True)
    has_p, has_l = "position" in d, "look_at" in d
    if has_p != has_l:
        raise PresetError(path, "position and look_at go together (leave both out to frame the foam)")
    if has_p:
        out["position"] = _vec3(d["position"], path + ".position")
        out["look_at"] = _vec3(d["look_at"], path + ".look_at")
        f = np.subtract(out["look_at"], out["position"])
        if not np.linalg.norm(f) > 0:
            raise PresetError(path + ".look_at", "must differ from position")
        up = out.setdefault("up", [0.0, 0.0, 1.0])
        if np.linalg.norm(np.cross(f / np.linalg.norm(f), up)) < 1e-6 * np.linalg.norm(up):
            raise PresetError(path + ".up", "must not be parallel to the viewing direction")
    return out


def _light(d, path):
    if not isinstance(d, dict):
        raise PresetError(path, f"must be an object, got {type(d).__name__}")
    kind = d.get("kind")
    if kind not in ("point", "directional"):
        raise PresetError(path + ".kind", f"must be 'point' or 'directional', got {kind!r}")
    key = "position" if kind == "point" else "direction"
    _obj(d, path, ("kind", key, "color", "intensity"))
    if key not in d:
        raise PresetError(f"{path}.{key}", f"required for a {kind} light")
    out = {"kind": kind, key: _vec3(d[key], f"{path}.{key}", nonzero=(kind == "directional"))}
    out["color"] = _vec3(d.get("color", [1.0, 1.0, 1.0]), path + ".color", lo=0.0)
    out["intensity"] = _num(d.get("intensity", 1.0), path + ".intensity", 0, 1e6)
    return out


def _environment(d, path):
    if not isinstance(d, dict):
        raise PresetError(path, f"must be an object, got {type(d).__name__}")
    kind = d.get("kind", "sky")
    if kind == "constant":
        _obj(d, path, ("kind", "color", "intensity"))
        out = {"kind": "constant", "color": _vec3(d.get("color", [0.5, 0.5, 0.5]), path + ".color", lo=0.0)}
    elif kind == "sky":
        _obj(d, path, ("kind", "zenith", "horizon", "ground", "up", "intensity"))
        out = {"kind": "sky"}
        for k in ("zenith", "horizon", "ground"):
            out[k] = _vec3(d.get(k, DEFAULT_ENVIRONMENT[k]), f"{path}.{k}", lo=0.0)
        out["up"] = _vec3(d.get("up", [0.0, 0.0, 1.0]), path + ".up", nonzero=True)
    elif kind == "map":
        _obj(d, path, ("kind", "path", "rotation", "up", "intensity"))
        out = {"kind": "map", "path": _map_path(d.get("path"), path + ".path")}
        out["rotation"] = _num(d.get("rotation", 0.0), path + ".rotation", -1e6, 1e6,
                               what="an angle in degrees about up, from -1e6 to 1e6")
        out["up"] = _vec3(d.get("up", [0.0, 0.0, 1.0]), path + ".up", nonzero=True)
    elif kind == "studio":  # the procedural studio, foamlab/render/studio.py
        _obj(d, path, ("kind", "rotation", "up", "floor", "backdrop", "intensity"))
        out = {"kind": "studio"}
        out["rotation"] = _num(d.get("rotation", 0.0), path + ".rotation", -1e6, 1e6,
                               what="an angle in degrees about up, from -1e6 to 1e6")
        out["up"] = _vec3(d.get("up", [0.0, 0.0, 1.0]), path + ".up", nonzero=True)
        # the defaults are studio.DEFAULT_FLOOR and DEFAULT_BACKDROP (tests/render/test_studio.py)
        for k, default in (("floor", [0.26, 0.25, 0.235]), ("backdrop", [0.2, 0.2, 0.2])):
            out[k] = _vec3(d.get(k, default), f"{path}.{k}", lo=0.0)
    else:
        raise PresetError(path + ".kind", f"must be 'sky', 'constant', 'map' or 'studio', got {kind!r}")
    out["intensity"] = _num(d.get("intensity", 1.0), path + ".intensity", 0, 1e6)
    return out


MAP_EXTENSIONS = (".hdr", ".exr")


def _map_path(v, path):
    """A map's file: a non-empty string ending in .hdr or .exr that names an existing file (a
    relative path from the current directory; ``Scene.load`` makes it the preset's folder). Reading it waits for the frame (lights.read_map)."""
    if not isinstance(v, str) or not v.strip():
        raise PresetError(path, "required: the name of an equirectangular .hdr (Radiance RGBE) or "
                          f".exr (OpenEXR) image, got {v!r}")
    if os.path.splitext(v)[1].lower() not in MAP_EXTENSIONS:
        raise PresetError(path, f"must name a .hdr (Radiance RGBE) or .exr (OpenEXR) file, got {v!r}")
    f = os.path.abspath(os.path.expanduser(v))
    if not os.path.isfile(f):
        raise PresetError(path, f"no such file: {f} (a relative path is taken from the current "
                          "directory)")
    return v


def _periodic_view(v, path):
    """``"tile"``, ``"off"`` or ``{"tiles": [nx, ny, nz]}`` (integers >= 1, at most MAX_TILES boxes);
    whether the scene's axes allow it is checked with the scene (foamlab/geometry/tile.py view_tiles)."""
    allowed = (f'"tile", "off" or {{"tiles": [nx, ny, nz]}} (integers >= 1, 1 on the axes that do not '
               f'repeat, at most {MAX_TILES} boxes in all)')
    if isinstance(v, str):
        if v not in PERIODIC_VIEWS:
            raise PresetError(path, f"must be {allowed}, got {v!r}")
        return v
    if not isinstance(v, dict):
        raise PresetError(path, f"must be {allowed}, got {v!r}")
    _obj(v, path, ("tiles",))
    t = v.get("tiles")
    if not isinstance(t, (list, tuple)) or len(t) != 3:
        raise PresetError(path + ".tiles", f"must be a list of 3 integers >= 1 ([nx, ny, nz]), got {t!r}")
    n = [_int(x, f"{path}.tiles[{i}]", 1, MAX_TILES) for i, x in enumerate(t)]
    if n[0] * n[1] * n[2] > MAX_TILES:
        raise PresetError(path + ".tiles", f"at most {MAX_TILES} boxes in all, got {n[0]} x {n[1]} x {n[2]} "
                          f"= {n[0] * n[1] * n[2]}")
    return {"tiles": n}


def validate_render(d: Any, path: str = "render") -> dict:
    """Check a ``render`` section; return it normalised (defaults filled in). Raises PresetError."""
    if d is None:
        d = {}
    if not isinstance(d, dict):
        raise PresetError(path, f"must be an object, got {type(d).__name__}")
    for k in d:
        if k not in SCHEMA_DOC:
            raise PresetError(f"{path}.{k}", f"unknown field; allowed: {', '.join(SCHEMA_DOC)}")
    p = lambda k: f"{path}.{k}"  # noqa: E731
    out: dict = {}
    mode = d.get("mode", "paper")
    if mode not in MODES:
        raise PresetError(p("mode"), f"must be one of {', '.join(MODES)}, got {mode!r}")
    out["mode"] = mode
    out["camera"] = _camera(d["camera"], p("camera")) if d.get("camera") is not None else None
    out["width"] = _int(d.get("width", 800), p("width"), 1, MAX_SIZE)
    out["height"] = _int(d.get("height", 630), p("height"), 1, MAX_SIZE)
    out["samples"] = _int(d.get("samples", 1), p("samples"), 1, MAX_SAMPLES)
    out["seed"] = _int(d.get("seed", 0), p("seed"), 0, 2**63 - 1)
    env_kind = d.get("environment", {}).get("kind") if isinstance(d.get("environment"), dict) else None
    # a studio lights the scene itself (its boxes; paper mode sees them as lights, renderer.prepare)
    lights = d.get("lights", [] if env_kind == "studio" else DEFAULT_LIGHTS)
    if not isinstance(lights, list):
        raise PresetError(p("lights"), f"must be a list of lights, got {type(lights).__name__}")
    if len(lights) > 64:
        raise PresetError(p("lights"), f"at most 64 lights, got {len(lights)}")
    out["lights"] = [_light(li, f"{path}.lights[{i}]") for i, li in enumerate(lights)]
    out["environment"] = _environment(d.get("environment", DEFAULT_ENVIRONMENT), p("environment"))
    w = d.get("plateau_width")
    out["plateau_width"] = None if w is None else _num(w, p("plateau_width"), 0, 1e12, True, False,
                                                       "a width > 0 in scene units")
    out["diffusion"] = _num(d.get("diffusion", 0.8), p("diffusion"), 0, 100)
    out["cos_power"] = _num(d.get("cos_power", 8.0), p("cos_power"), 0, 10000)
    out["plateau_opacity"] = _num(d.get("plateau_opacity", 0.5), p("plateau_opacity"), 0, 1)
    out["ior"] = _num(d.get("ior", 1.33), p("ior"), 1, 3)
    out["glass_ior"] = _num(d.get("glass_ior", 1.5), p("glass_ior"), 1, 3)
    out["highlight_power"] = _num(d.get("highlight_power", 300.0), p("highlight_power"), 1, 1e6)
    ex = d.get("exposure", "auto")  # stops, or "auto" (foamlab/render/image.py auto_exposure)
    out["exposure"] = "auto" if isinstance(ex, str) and ex == "auto" else _num(
        ex, p("exposure"), -20, 20, what='from -20 to 20 stops, or "auto"')
    tm = d.get("tonemap", "aces")
    if tm not in TONEMAPS:
        raise PresetError(p("tonemap"), f"must be one of {', '.join(TONEMAPS)}, got {tm!r}")
    out["tonemap"] = tm
    out["min_transmittance"] = _num(d.get("min_transmittance", 1e-3), p("min_transmittance"), 0, 0.5)
    out["max_depth"] = _int(d.get("max_depth", 64), p("max_depth"), 1, MAX_DEPTH)
    out["roulette_depth"] = _int(d.get("roulette_depth", 8), p("roulette_depth"), 0, MAX_DEPTH)
    dn = d.get("denoise", "auto")
    if not (isinstance(dn, bool) or dn == "auto"):
        raise PresetError(p("denoise"), f'must be "auto", true or false, got {dn!r}')
    out["denoise"] = dn
    fn = d.get("film_next_event", True)
    if not isinstance(fn, bool):
        raise PresetError(p("film_next_event"), f"must be true or false, got {fn!r}")
    out["film_next_event"] = fn
    out["radiance_cache"] = _radiance_cache(d.get("radiance_cache"), p("radiance_cache"))
    pc = _vec3(d.get("plateau_color", [1.0, 1.0, 1.0]), p("plateau_color"), lo=0.0)
    for i, x in enumerate(pc):
        if x > 1.0:
            raise PresetError(f"{p('plateau_color')}[{i}]", f"must be a number from 0 to 1, got {x:g}")
    out["plateau_color"] = pc
    out["periodic_view"] = _periodic_view(d.get("periodic_view", "tile"), p("periodic_view"))
    ft = d.get("film_thickness")
    if ft is not None:
        _obj(ft, p("film_thickness"), ("top_nm", "bottom_nm", "jitter"))
        for k in ("top_nm", "bottom_nm"):
            if k not in ft:
                raise PresetError(f"{p('film_thickness')}.{k}", "required: a thickness in nm from 0 to 5000")
        ft = {"top_nm": _num(ft["top_nm"], p("film_thickness") + ".top_nm", 0, 5000),
              "bottom_nm": _num(ft["bottom_nm"], p("film_thickness") + ".bottom_nm", 0, 5000),
              "jitter": _num(ft.get("jitter", 0.0), p("film_thickness") + ".jitter", 0, 1)}
    out["film_thickness"] = ft
    return out
