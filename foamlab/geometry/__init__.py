"""Geometry both stages use: scene objects as surfaces (``surfaces``), the spheres flattened where
they cut objects (§4.6, ``flatten``), periodic boxes (``periodic``) and a periodic foam's tile as the
pictures show it (``tile``), and the exact film geometry of the foam (``films``, with its triangle
mesh in ``mesh``). The simulator, the renderer and the reference renderer import it; it imports
neither of them.

    foam_films(state, scene=None, periodic_view=None) -> FoamFilms     # docs/geometry.md
"""

from .films import MESH_KINDS, Arc, FoamFilms, default_plateau_width, foam_films, planar_region, sphere_region

__all__ = ["MESH_KINDS", "Arc", "FoamFilms", "default_plateau_width", "foam_films", "planar_region",
           "sphere_region"]
