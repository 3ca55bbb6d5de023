"""Cases with a known answer: two-bubble equilibrium, terminal velocity, resting and sliding on planes."""

import numpy as np
import pytest

from foamlab import FoamState, Simulator

from .helpers import scene


def pair(d, r=1.0):
    return FoamState(np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]]), np.array([r, r]))


@pytest.mark.parametrize("k_a", [0.0, 0.25, 1.0, 4.0])
@pytest.mark.parametrize("level", ["draft", "balanced", "accurate"])
def test_two_bubble_equilibrium(k_a, level):
    """docs/model.md: k_r (1 - d/2r) = k_a (d - r)/r, so d = r (k_r + k_a)/(k_r/2 + k_a)."""
    r, k_r = 1.0, 1.0
    sim = Simulator(scene({"k_r": k_r, "k_a": k_a, "k_v": 0.5}, accuracy=level), state=pair(1.3 * r))
    sim.advance(20.0)
    d = np.linalg.norm(np.diff(sim.state.positions, axis=0))
    expect = r * (k_r + k_a) / (k_r / 2 + k_a)
    assert d == pytest.approx(expect, rel=1e-3)
    if k_a == 0:
        assert d <= 2 * r * (1 + 2e-4)  # without attraction they end just touching (to tol)


@pytest.mark.parametrize("integrator", ["euler", "heun", "ralston", "ab2", "rk23", "rk45"])
def test_lone_bubble_terminal_velocity(integrator):
    """A lone massless bubble moves at F_g / k_air (§4.3, §4.4)."""
    g = np.array([0.3, -0.2, -1.0])
    sc = scene({"k_air": 0.25, "gravity": g.tolist()}, accuracy={"level": "balanced", "integrator": integrator})
    sim = Simulator(sc, state=FoamState(np.zeros((1, 3)), np.ones(1)))
    sim.advance(2.0)
    np.testing.assert_allclose(sim.state.positions[0], 2.0 * g / 0.25, rtol=1e-12)
    np.testing.assert_allclose(sim.state.velocities[0], g / 0.25, rtol=1e-12)
    assert sim.time == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("k_a", [0.0, 0.5])
def test_bubble_resting_on_a_plane(k_a):
    """Gravity g into a plane: k_r (1 - s/r) - k_a (2s - r)/r = g, s = r (k_r + k_a - g)/(k_r + 2 k_a)."""
    r, k_r, g = 0.5, 4.0, 1.0
    sc = scene({"k_r": k_r, "k_a": k_a, "gravity": [0, 0, -g]},
               [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}])
    sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 2.0]]), np.array([r])))
    sim.advance(30.0)
    s = sim.state.positions[0, 2]
    assert s == pytest.approx(r * (k_r + k_a - g) / (k_r + 2 * k_a), rel=1e-6)
    np.testing.assert_allclose(sim.state.velocities[0], 0.0, atol=1e-8)


def test_bubble_sliding_down_a_slope():
    """On a slope at angle a a touching bubble slides at g sin(a) / (k_of + k_air) (§4.2 friction)."""
    a, g, k_of, k_air = np.radians(30), 1.0, 0.4, 0.1
    n = [np.sin(a), 0.0, np.cos(a)]
    sc = scene({"k_r": 10.0, "k_air": k_air, "gravity": [0, 0, -g]},
               [{"kind": "plane", "point": [0, 0, 0], "normal": n, "k_of": k_of}])
    p0 = np.array([[0.0, 0.0, 0.45 / np.cos(a)]])
    sim = Simulator(sc, state=FoamState(p0, np.array([0.5])))
    sim.advance(3.0)
    v = sim.state.velocities[0]
    tangent = np.array([np.cos(a), 0.0, -np.sin(a)])
    assert v @ tangent == pytest.approx(g * np.sin(a) / (k_of + k_air), rel=1e-6)


def test_moving_plane_drags_a_bubble():
    """A plane moving at w drags a resting bubble at k_of w / (k_of + k_air) (§4.2, eq. 1)."""
    w, k_of, k_air = 0.8, 0.6, 0.2
    sc = scene({"k_r": 10.0, "k_air": k_air, "gravity": [0, 0, -1]},
               [{"kind": "plane", "normal": [0, 0, 1], "velocity": [w, 0, 0], "k_of": k_of}])
    sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 0.45]]), np.array([0.5])))
    sim.advance(2.0)
    assert sim.state.velocities[0, 0] == pytest.approx(k_of * w / (k_of + k_air), rel=1e-9)


def test_container_holds_bubbles_and_obstacle_keeps_them_out():
    sc = scene({"k_r": 5.0, "k_v": 1.0, "gravity": [0.2, 0.1, -1.0]},
               [{"kind": "box", "min": [0, 0, 0], "max": [4, 4, 4]},
                {"kind": "sphere", "center": [2, 2, 0.5], "radius": 1.0}])
    rng = np.random.default_rng(1)
    st = FoamState(rng.uniform(0.6, 3.4, (60, 3)), rng.uniform(0.3, 0.5, 60))
    sim = Simulator(sc, state=st)
    sim.advance(10.0)
    p = sim.state.positions
    assert np.all(p > 0) and np.all(p < 4)
    assert np.all(np.linalg.norm(p - [2, 2, 0.5], axis=1) > 1.0)


def test_overfilled_container_keeps_every_centre_inside():
    """Three times more bubbles than the box holds: soft walls alone would yield; none escapes."""
    sc = scene({"k_r": 5.0, "k_v": 1.0, "gravity": [0, 0, -2.0],
                "initial": {"count": 800, "box": [[0, 0, 0], [4, 4, 4]], "radius_mean": 0.5}},
               [{"kind": "box", "min": [0, 0, 0], "max": [4, 4, 4]}])
    sim = Simulator(sc)
    sim.advance(1.0)
    p = sim.state.positions
    assert np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p <= 4)
    assert sim.stats["kept_inside"] > 0  # the correction did act


@pytest.mark.parametrize("k_a,k_v", [(0.0, 0.0), (0.0, 0.5), (0.5, 0.5), (0.5, 0.0)])
def test_stable_step_of_an_overlapping_pair(k_a, k_v):
    """The explicit stability limit the step control uses, ``2 / max_i (lam_i / drag_i)``: for two
    touching bubbles of radius 1 the stiffness is ``2 k_r / R`` (repulsion) plus
    ``k_a (1/|NB_i| + 1/|NB_j|) / min r`` (attraction), the drag ``k_air`` plus ``k_v`` (a
    bubble with a neighbour, §4.4)."""
    k_r, k_air = 2.0, 0.1
    sim = Simulator(scene({"k_r": k_r, "k_a": k_a, "k_v": k_v, "k_air": k_air}), state=pair(1.5))
    sim.evaluate()
    lam = 2 * k_r / 2.0 + k_a * (1 + 1) / 1.0
    assert sim.stats["stable_dt"] == pytest.approx(2.0 / (lam / (k_air + k_v)), rel=1e-12)
