"""The step limits of the fixed-step levels against surfaces: subcycling (foamlab/sim/subcycle.py),
where a lone bubble against a stiff surface takes substeps of its own, so it no longer sets the step
of the whole foam, and moves as a fine solution says; and the rigid modes of clusters
(forces.rigid_stiffest), which viscosity does not damp."""

import numpy as np
import pytest

from foamlab import FoamState, PresetError, Simulator

from .helpers import scene

PLANE = {"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}


R_LONE = 0.1


def _foam_and_lone(z_lone=0.2):
    """A viscous cluster of four bubbles (radius 1) resting on the plane, which sets the foam's
    step, and far from it one small bubble falling alone onto the plane."""
    pos = np.array([[0.0, 0.0, 0.9], [1.6, 0.0, 0.9], [0.8, 1.4, 0.9], [0.8, 0.5, 2.2],
                    [12.0, 0.0, z_lone]])
    return FoamState(pos, np.array([1.0, 1.0, 1.0, 1.0, R_LONE]))


def _stiff(accuracy):
    # little drag (air 0.05, friction 0.02): the small bubble's mu = lam / D on the plane is
    # (k_r + 2 k_a) / (r D) = 3 / 0.007 = 429, the cluster's at most (k_r + ...) / (1 D) ~ 40
    return scene({"k_r": 2.0, "k_a": 0.5, "k_v": 2.0, "k_air": 0.05, "gravity": [0, 0, -0.2]},
                 [{**PLANE, "k_of": 0.02}], accuracy=accuracy)


def _run(accuracy, times):
    sim = Simulator(_stiff(accuracy), state=_foam_and_lone())
    out = []
    for t in times:
        sim.advance(t - sim.time)
        out.append(sim.state.positions.copy())
    return sim, np.array(out)


TIMES = (0.2, 0.5, 1.0, 2.0)


@pytest.mark.parametrize("level", ["draft", "balanced"])
def test_lone_bubble_no_longer_sets_the_foams_step(level):
    _fine, ref = _run({"level": "accurate", "integrator": "rk45", "tol": 1e-9, "max_move": 0.01}, TIMES)
    on, got = _run({"level": level}, TIMES)
    off, plain = _run({"level": level, "subcycle": False}, TIMES)
    assert on.stats["subcycled"] > 0 and off.stats["subcycled"] == 0
    # the cluster is stepped as it is without the lone bubble (the same steps; the positions
    # within what the solver's tolerance lets the lone bubble's row change)
    st = _foam_and_lone()
    alone = Simulator(_stiff({"level": level}), state=FoamState(st.positions[:4], st.radii[:4]))
    for k, t in enumerate(TIMES):
        alone.advance(t - alone.time)
        np.testing.assert_allclose(got[k, :4], alone.state.positions, rtol=0, atol=1e-3)
    # (a few more while the small bubble falls: no step moves it further than max_move r)
    assert alone.stats["steps"] <= on.stats["steps"] <= alone.stats["steps"] + 6
    assert on.stats["steps"] * 4 < off.stats["steps"]  # without subcycling it cut every step
    # ... and the lone bubble moves as the fine solution does, as closely as it did with the
    # foam's step cut down to its own
    err_on = np.abs(got[:, 4] - ref[:, 4]).max()
    err_off = np.abs(plain[:, 4] - ref[:, 4]).max()
    assert err_on < max(1.5 * err_off, 1e-3)
    # it lands and rests where the analytic balance puts it: k_r (1 - s/r) - k_a (2s - r)/r = g
    k_r, k_a, g, r = 2.0, 0.5, 0.2, R_LONE
    assert got[-1, 4, 2] == pytest.approx(r * (k_r + k_a - g) / (k_r + 2 * k_a), rel=1e-6)


def test_stable_step_leaves_the_lone_bubble_out():
    sc = _stiff("balanced")
    with_lone = Simulator(sc, state=_foam_and_lone(z_lone=0.08))
    s = with_lone.state
    alone = Simulator(sc, state=FoamState(s.positions[:4], s.radii[:4]))
    for sim in (with_lone, alone):
        sim.rhs(sim.t, sim.y)
    assert with_lone.stats["stable_dt"] == pytest.approx(alone.stats["stable_dt"], rel=1e-12)
    off = Simulator(_stiff({"level": "balanced", "subcycle": False}), state=_foam_and_lone(z_lone=0.08))
    off.rhs(off.t, off.y)
    # without subcycling the lone bubble on the plane sets it: 2 / mu, mu = (k_r + 2 k_a) / (r D)
    assert off.stats["stable_dt"] == pytest.approx(2.0 / (3.0 / (R_LONE * 0.07)), rel=1e-12)


def test_subcycled_bubble_on_a_moving_plane_is_dragged_along():
    """§4.2 friction: a plane moving at w drags a resting bubble at k_of w / (k_of + k_air), also
    when the bubble is stepped by substeps (mu = (k_r / r) / (k_of + k_air) = 333 here, h mu = 6.7)."""
    w, k_of, k_air = 0.8, 0.05, 0.01
    sc = scene({"k_r": 10.0, "k_air": k_air, "gravity": [0, 0, -1]},
               [{**PLANE, "velocity": [w, 0, 0], "k_of": k_of}])
    sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 0.45]]), np.array([0.5])))
    sim.advance(2.0)
    assert sim.stats["subcycled"] > 0
    assert sim.state.velocities[0, 0] == pytest.approx(k_of * w / (k_of + k_air), rel=1e-9)
    # resting on the plane: k_r (1 - s/r) = g
    assert sim.state.positions[0, 2] == pytest.approx(0.5 * (1 - 1 / 10.0), rel=1e-9)


def test_adaptive_levels_do_not_subcycle():
    sim = Simulator(_stiff("accurate"), state=_foam_and_lone())
    sim.advance(0.2)
    assert not sim.subcycling and sim.stats["subcycled"] == 0


def test_subcycle_setting_is_validated():
    with pytest.raises(PresetError, match="accuracy.subcycle"):
        scene(accuracy={"level": "balanced", "subcycle": "yes"})


@pytest.mark.parametrize("level", ["draft", "balanced"])
@pytest.mark.parametrize("k_r_plane", [10.0, 40.0])
def test_pair_on_a_stiff_plane_rests_where_the_balance_says(level, k_r_plane):
    """Two touching bubbles on a stiff, nearly frictionless plane: their motion against it as one
    body is damped by the air and the friction alone (k_v acts only between them), so the stable
    step is 2 / (sum lam^o / sum D). With the per-bubble estimate (lam / (D + k_v)) the pair stayed
    0.01 r clear of the plane (k_r 10) or bounced by 0.2 r (k_r 40). Each bubble's balance, with
    c^o_nb = 1 / (|NB| + |NO|) = 1/2: k_r (1 - s/r) - k_a (2s - r) / (2r) = g."""
    k_a, g, r = 0.5, 0.2, 1.0
    sc = scene({"k_r": 1.0, "k_a": k_a, "k_v": 2.0, "k_air": 0.05, "gravity": [0, 0, -g]},
               [{**PLANE, "k_of": 0.02, "k_r": k_r_plane}], accuracy=level)
    sim = Simulator(sc, state=FoamState(np.array([[0.0, 0.0, 0.98], [1.8, 0.0, 0.98]]), np.ones(2)))
    sim.advance(2.0)
    expect = r * (k_r_plane + k_a / 2 - g) / (k_r_plane + k_a)
    for _ in range(4):  # at rest, every step
        sim.advance(0.01)
        np.testing.assert_allclose(sim.state.positions[:, 2], expect, rtol=1e-6)
    sim.rhs(sim.t, sim.y)  # a step's first stage, then the limits the integrator asks for
    sim.step_limits()
    lam_o = k_r_plane / r + 2 * k_a / (r * 2)
    assert sim.stable_dt == pytest.approx(2.0 / (2 * lam_o / (2 * 0.07)), rel=1e-9)
