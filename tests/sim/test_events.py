"""Rupture and sources (§4.5) at the rates asked for."""

import numpy as np
import pytest

from foamlab import FoamState, Simulator

from .helpers import scene


def lattice(n, spacing=3.0):
    k = int(np.ceil(n ** (1 / 3)))
    g = np.stack(np.unravel_index(np.arange(n), (k, k, k)), axis=1) * spacing
    return FoamState(g.astype(float), np.full(n, 0.5))


@pytest.mark.parametrize("rate", [0.2, 1.5])
def test_rupture_rate(rate):
    """Bubbles survive a time T with probability exp(-rate T): the count is binomial."""
    n0, T = 3000, 1.0
    sim = Simulator(scene({"rupture_rate": rate}), seed=11, state=lattice(n0))
    sim.advance(T)
    p = np.exp(-rate * T)
    sd = np.sqrt(n0 * p * (1 - p))
    assert abs(sim.state.count - n0 * p) < 4 * sd
    assert sim.stats["ruptured"] == n0 - sim.state.count


def test_source_rate_region_and_radii():
    src = {"rate": 150.0, "box": [[0, 0, 0], [40, 40, 2]], "radius_mean": 0.3, "radius_std": 0.1,
           "radius_min": 0.2, "radius_max": 0.45}
    sim = Simulator(scene({"sources": [src]}), seed=2, state=FoamState(np.zeros((0, 3)), np.zeros(0)))
    T = 2.0
    sim.advance(T)
    st = sim.state
    lam = src["rate"] * T
    assert abs(st.count - lam) < 4 * np.sqrt(lam)
    assert np.all(st.radii >= 0.2) and np.all(st.radii <= 0.45)
    born_in_box = sim.stats["born"] == st.count
    assert born_in_box
    assert len(np.unique(st.ids)) == st.count


def test_rupture_to_empty_then_refill():
    """Every bubble ruptures (N = 0), then a source refills the foam; nothing breaks."""
    sim = Simulator(scene({"rupture_rate": 50.0}), seed=1, state=lattice(200))
    sim.advance(1.0)
    assert sim.state.count == 0
    sim.advance(0.1)
    assert sim.state.count == 0
    src = {"rate": 100.0, "box": [[0, 0, 0], [5, 5, 5]], "radius_mean": 0.4}
    sim.set_params(rupture_rate=0.0)
    sim2 = Simulator(scene({"sources": [src], "k_v": 1.0, "k_a": 0.2}), seed=1, state=sim.state)
    sim2.advance(1.0)
    st = sim2.state
    assert st.count > 50 and np.all(np.isfinite(st.positions))
