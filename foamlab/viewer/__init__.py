"""The foam lab in the browser (viser): ``python app.py`` or :func:`serve`; see :class:`FoamLab`."""

from .lab import FoamLab
from .serve import serve

__all__ = ["FoamLab", "serve"]
