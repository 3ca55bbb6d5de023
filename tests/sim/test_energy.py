"""The repulsion potential U (docs/model.md) under the dynamics."""

import numpy as np
import pytest

from foamlab import Simulator
from foamlab.sim import reference

from .helpers import random_foam, scene

WALLS = [{"kind": "box", "min": [-1, -1, -1], "max": [7, 7, 7]},
         {"kind": "sphere", "center": [3, 3, 3], "radius": 1.0}]


def test_energy_matches_reference():
    foam = random_foam(300, seed=4)
    sc = scene({"k_r": 1.7}, WALLS)
    sim = Simulator(sc, state=foam)
    assert sim.potential_energy() == pytest.approx(
        reference.potential_energy(sc, foam.positions, foam.radii), rel=1e-12)


@pytest.mark.parametrize("level", ["draft", "balanced", "accurate"])
def test_energy_never_rises_without_viscosity_attraction_or_gravity(level):
    """With k_v = 0, k_a = 0, static objects and no gravity, dU/dt = -sum |F|^2 / drag <= 0."""
    sim = Simulator(scene({"k_r": 2.0, "k_air": 0.3}, WALLS, accuracy=level),
                    state=random_foam(400, seed=9))
    energies = [sim.potential_energy()]
    for _ in range(40):
        sim.advance(0.02)
        energies.append(sim.potential_energy())
    e = np.array(energies)
    assert e[0] > 10.0
    assert np.all(np.diff(e) <= 1e-12 * e[0]), np.diff(e).max()
    assert e[-1] < 0.3 * e[0]


def test_energy_falls_overall_with_viscosity():
    """k_v > 0 gives no step-by-step guarantee (docs/model.md), but a packing still relaxes."""
    sim = Simulator(scene({"k_r": 2.0, "k_v": 3.0, "k_air": 0.1}, WALLS[:1]),
                    state=random_foam(400, seed=2))
    e0 = sim.potential_energy()
    sim.advance(3.0)
    assert sim.potential_energy() < 0.5 * e0  # over-packed in its box: it cannot reach 0
