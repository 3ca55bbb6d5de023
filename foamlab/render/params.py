"""The renderer's parameters for one frame: the preset's ``render`` section (its schema and
validation live in foamlab/render_schema.py, part of the preset format) resolved with the API's
arguments, the camera framed and ``w`` chosen (``resolve``), and packed for the kernel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import default_plateau_width
from ..render_schema import (  # noqa: F401  (re-exported: the section's names as the renderer uses them)
    DEFAULT_ENVIRONMENT, DEFAULT_LIGHTS, MAX_SAMPLES, MAX_SIZE, SCHEMA_DOC, TONEMAPS, _camera, _int,
    validate_render)


# ------------------------------------------------------------------------------- resolution

@dataclass
class RenderParams:
    """The render section with every value decided for one frame (camera framed, w chosen)."""

    camera: dict
    width: int
    height: int
    samples: int
    seed: int
    lights: list
    environment: dict
    plateau_width: float
    diffusion: float
    cos_power: float
    plateau_opacity: float
    ior: float
    glass_ior: float
    highlight_power: float
    exposure: float | str  # stops, or "auto" (image.resolve_exposure gives the stops used)
    tonemap: str
    min_transmittance: float
    film_thickness: dict | None
    mode: str = "paper"
    max_depth: int = 64
    roulette_depth: int = 8
    plateau_color: list = field(default_factory=lambda: [1.0, 1.0, 1.0])
    denoise: bool | str = "auto"
    film_next_event: bool = True  # path mode: the films' next event (foamlab/render/path.py)
    radiance_cache: dict | None = None  # path mode: the cached estimator's settings (render/cache.py)
    periodic_view: str | dict = "tile"  # a periodic scene's picture (foamlab/geometry/tile.py)
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in SCHEMA_DOC}
        return d

    def denoised(self) -> bool:
        """Whether this frame's image goes through the denoiser (path mode and ``denoise``)."""
        if self.mode != "path":
            return False
        from .denoise import wanted

        return wanted(self.denoise)


def resolve(scene, state, *, width=None, height=None, samples=None, camera=None, overrides=None) -> RenderParams:
    """The parameters for rendering ``state`` of ``scene``: the preset's section, then the API
    arguments (validated with the same rules, paths ``width``, ``camera.fov``...)."""
    sec = dict(scene.render or {})
    if overrides:
        sec.update(overrides)
    v = validate_render(sec, "render")
    if width is not None:
        v["width"] = _int(width, "width", 1, MAX_SIZE)
    if height is not None:
        v["height"] = _int(height, "height", 1, MAX_SIZE)
    if samples is not None:
        v["samples"] = _int(samples, "samples", 1, MAX_SAMPLES)
    if camera is not None:
        if hasattr(camera, "to_dict"):
            camera = camera.to_dict()
        v["camera"] = _camera(camera, "camera")
    from ..geometry.tile import view_tiles

    view_tiles(scene, v["periodic_view"])  # the axes the scene repeats allow it (PresetError)
    cam = v["camera"] or {"fov": 40.0}
    if "position" not in cam:
        from .camera import auto_frame

        lens = {k: cam[k] for k in ("aperture_radius", "focus_distance") if k in cam}
        cam = auto_frame(scene, state, cam["fov"], v["width"] / v["height"], cam.get("up"),
                         periodic_view=v["periodic_view"])
        cam.update(lens)  # a framed camera keeps its lens (focus by default on the look-at point)
    v["camera"] = cam
    if v["plateau_width"] is None:
        v["plateau_width"] = default_plateau_width(state.radii)
    return RenderParams(**v)


def kernel_params(p: RenderParams, scale: float) -> np.ndarray:
    """The float64 array ``walk_ray`` reads (see shading.P_*)."""
    from . import shading as S

    a = np.zeros(S.N_PARAMS)
    a[S.P_WIDTH] = p.plateau_width
    a[S.P_DIFFUSION] = p.diffusion
    a[S.P_COS_POWER] = p.cos_power
    a[S.P_PB_OPACITY] = p.plateau_opacity
    a[S.P_IOR] = p.ior
    a[S.P_GLASS_IOR] = p.glass_ior
    a[S.P_HIGHLIGHT] = p.highlight_power
    a[S.P_HIGHLIGHT_MIN] = S.HIGHLIGHT_FLOOR ** (1.0 / p.highlight_power)  # c^h < floor below it
    a[S.P_MIN_T] = p.min_transmittance
    a[S.P_FILM_TMAX] = 1.0
    a[S.P_EPS] = 1e-7 * max(scale, 1e-12)
    a[S.P_MAX_DEPTH] = p.max_depth
    a[S.P_RR_DEPTH] = p.roulette_depth
    from .path import phase_norm

    a[S.P_PHASE_NORM] = phase_norm(p.cos_power)
    a[S.P_PC_R:S.P_PC_R + 3] = p.plateau_color
    return a
