"""foamlab.render: the §5 CPU ray tracer that turns overlapping spheres into foam.

Layout (pbrt-like): ``params`` (the preset's ``render`` section), ``camera``, ``accel`` (§4.6
flattened spheres and the uniform grid), ``objects`` (plane, obstacles, container walls),
``lights`` (lights, environment), ``shading`` (§5 rules, §5.1 films, §5.2 Plateau borders, the
walk along a ray), ``renderer`` (image loop, ``shading_points``), ``image`` (tone mapping, PNG),
``command`` and ``bench`` (the command line). How it works: docs/render.md.
"""

from .image import read_png_metadata, save_png, to_srgb8, tonemap
from .params import RenderParams, resolve, validate_render
from .renderer import RenderCancelled, ShadingPoint, prepare, render, render_frame, shading_points
from .shading import film_reflectance

__all__ = ["render", "render_frame", "prepare", "resolve", "shading_points", "ShadingPoint",
           "film_reflectance", "to_srgb8", "tonemap", "save_png", "read_png_metadata",
           "validate_render", "RenderParams", "RenderCancelled"]
