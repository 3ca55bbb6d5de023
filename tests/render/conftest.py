"""Shared helpers for the renderer tests: hand-built scenes and states."""

import numpy as np
import pytest

from foamlab.scene import Scene
from foamlab.state import FoamState


def make_scene(objects=(), render=None):
    return Scene.from_dict({"objects": list(objects), "render": render or {}})


def make_state(centers, radii):
    return FoamState(np.array(centers, dtype=float), np.array(radii, dtype=float))


@pytest.fixture
def empty_scene():
    return make_scene()
