"""Hard cases for the §4 simulator: every one must stay finite, keep each step within the move limit,
keep bubbles in their container, end in a bounded number of steps and, where the physics gives an
answer, reach it.

Per-step checks wrap ``sim.accept`` (the integrator's commit of each step, §4.4): the new positions
``y`` are compared with the positions before the step (the same rows: rupture and sources change the
rows only inside ``accept``). Expected values come from the model of docs/model.md:

- §4.1 pair repulsion ``k_r (1 - d/R)`` vanishes at ``d = R``: separating bubbles end touching;
- §4.1 attraction of an isolated pair (``c_nb = 1``): ``k_r (1 - d/2r) = k_a (d - r)/r`` at rest;
- §4.2 object repulsion ``k_r (1 - s/r)`` against gravity ``g``: rest at ``s = r (1 - g/k_r)``;
- §4.2 friction: a bubble on a surface moving at ``w`` slides at ``k_of w / (k_of + k_air)``;
- §4.3/§4.4 a lone bubble under gravity moves at exactly ``g / k_air``;
- §4.4 with ``k_v = 0``, ``k_a = 0``, static objects and no gravity, ``U`` never increases;
- §4.5 rupture removes each bubble with probability ``1 - exp(-a h)``; a source is Poisson.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foamlab import FoamState, Scene, Simulator
from foamlab.scene import Box
from foamlab.sim.forces import coincident_direction
from foamlab.viewer.panel import param_ranges

from .helpers import random_foam, scene

PRESETS = ("slide", "slide-3000", "glass", "wet", "dry")


# ---------------------------------------------------------------------------------- the monitor

class Monitor:
    """Wraps ``sim.accept`` and checks every accepted step: finite, within ``max_move``, and inside
    the container (``box`` corners or ``halfspaces`` rows ``m . p >= o``) when given: no centre
    outside a face (docs/model.md, containment)."""

    def __init__(self, sim: Simulator, box=None, halfspaces=None):
        self.sim = sim
        if box is not None:
            halfspaces = Box(min=tuple(box[0]), max=tuple(box[1])).halfspaces()
        self.h = None if halfspaces is None else np.asarray(halfspaces, float)
        self.max_ratio = 0.0
        self.accepted = 0
        self.problems: list[str] = []
        inner = sim.accept

        def accept(t, y, h, v=None):
            before, r = sim.y, sim.radii
            self.accepted += 1
            if not np.all(np.isfinite(y)):
                self.problems.append(f"non-finite positions at t = {t}")
            elif len(r):
                ratio = float(np.max(np.linalg.norm(y - before, axis=1) / r))
                self.max_ratio = max(self.max_ratio, ratio)
                if ratio > sim.accuracy.max_move * (1 + 1e-6):
                    self.problems.append(f"moved {ratio:.4g} r in one step at t = {t} "
                                         f"(limit {sim.accuracy.max_move} r)")
            if not np.all(np.isfinite(h)) or h <= 0:
                self.problems.append(f"step length {h} at t = {t}")
            ids_before = sim.state.ids
            inner(t, y, h, v)
            if self.h is not None and len(sim.radii):  # after the step: no centre outside a face
                old = np.isin(sim.state.ids, ids_before)  # (a source may place new ones anywhere)
                p = sim.state.positions[old]
                out = np.max(self.h[:, 3][None, :] - p @ self.h[:, :3].T, axis=1)
                if np.any(out > 1e-9):
                    self.problems.append(f"{int(np.sum(out > 1e-9))} bubble(s) left the container "
                                         f"at t = {t} (worst {float(out.max()):.3g} beyond)")

        sim.accept = accept

    def run(self, seconds: float, max_steps: int):
        """Advance and check everything; ``max_steps`` bounds accepted plus rejected steps."""
        s0, r0 = self.sim.stats["steps"], self.sim.stats["rejected_steps"]
        self.sim.advance(seconds)
        st = self.sim.state
        assert not self.problems, self.problems[:5]
        assert np.all(np.isfinite(st.positions)) and np.all(np.isfinite(st.velocities))
        assert np.all(np.isfinite(st.radii)) and np.all(st.radii > 0)
        taken = self.sim.stats["steps"] - s0 + self.sim.stats["rejected_steps"] - r0
        assert taken <= max_steps, f"{taken} steps (bound {max_steps})"
        return st


def fixed_step_bound(sim: Simulator, seconds: float, speed_factor: float = 4.0) -> int:
    """A bound on the steps from the physics at the start: a fixed step (euler, heun) is at least
    ``min(dt, cfl * stable_dt, 0.9 max_move r / |v|)`` (§4.4 integrator contract); speeds and
    stiffness may grow by ``speed_factor`` during the run; adaptive pairs get 20 times more."""
    acc = sim.accuracy
    e = sim.evaluate()
    r = sim.radii
    vr = float(np.max(np.linalg.norm(e["velocities"], axis=1) / r)) if len(r) else 0.0
    rate = 1.0 / acc.dt
    if acc.cfl > 0 and math.isfinite(sim.stats["stable_dt"]):
        rate = max(rate, 1.0 / (acc.cfl * sim.stats["stable_dt"]))
    rate = max(rate, vr / (0.9 * acc.max_move))
    if acc.integrator in ("rk23", "rk45"):
        rate *= 20  # error control: non-smooth forces (§4.1) cost many shortened, rejected steps
    return int(speed_factor * seconds * rate) + 10


def box_obj(lo, hi, **kw):
    return {"kind": "box", "min": list(lo), "max": list(hi), **kw}


# ----------------------------------------------------------------------- coincident, engulfed

@pytest.mark.parametrize("level", ["draft", "balanced", "accurate"])
def test_coincident_centres_separate_to_touching_along_the_fixed_direction(level):
    """§4.1 with d = 0: u_ij is the fixed antisymmetric direction of docs/model.md; the pair
    separates along it (the centroid stays: equal drag, opposite forces) and ends touching."""
    st0 = FoamState(np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), np.array([1.0, 1.0]),
                    ids=np.array([4, 9]))
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.1}, accuracy=level), state=st0)
    m = Monitor(sim)
    st = m.run(3.0, max_steps=2000)
    d = st.positions[0] - st.positions[1]
    u = np.array(coincident_direction(4, 9))
    assert np.linalg.norm(d) == pytest.approx(2.0, rel=2e-3)
    np.testing.assert_allclose(d / np.linalg.norm(d), u, atol=1e-9)
    np.testing.assert_allclose(st.positions.mean(axis=0), [1.0, 2.0, 3.0], atol=1e-9)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(3, 12), seed=st.integers(0, 10_000))
def test_many_coincident_centres_spread_without_nan(n, seed):
    """A pile of ``n`` bubbles at one point (§4.1 coincident-centre rule for every pair): finite,
    within the move limit, and the centroid is kept (pair forces are antisymmetric, drag equal)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, 3)
    ids = rng.permutation(10 * n)[:n]
    st0 = FoamState(np.tile(c, (n, 1)), np.full(n, 0.7), ids=ids)
    sim = Simulator(scene({"k_r": 2.0, "k_air": 0.1}, accuracy="draft"), state=st0)
    m = Monitor(sim)
    st = m.run(0.5, max_steps=fixed_step_bound(sim, 0.5))
    np.testing.assert_allclose(st.positions.mean(axis=0), c, atol=1e-8)
    assert np.min(np.linalg.norm(st.positions - c, axis=1)) > 0 or n == 1


@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_engulfed_bubble_is_pushed_out_to_touching(offset):
    """A small bubble (r 0.5) inside a large one (r 3), §4.1: repulsion ``k_r (1 - d/R)`` pushes the
    pair apart until ``d = R = 3.5``; the centroid stays (equal drag)."""
    p = np.array([[0.0, 0.0, 0.0], [offset, 0.0, 0.0]])
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.1}), state=FoamState(p, np.array([3.0, 0.5])))
    m = Monitor(sim)
    st = m.run(4.0, max_steps=fixed_step_bound(sim, 4.0))
    d = np.linalg.norm(st.positions[0] - st.positions[1])
    assert d == pytest.approx(3.5, rel=2e-3)
    np.testing.assert_allclose(st.positions.mean(axis=0), p.mean(axis=0), atol=1e-9)


def test_radius_ratio_1_to_100_pair_separates_to_touching():
    """Radii 0.01 and 1 (ratio 1:100), §4.1: the pair ends touching, ``d = 1.01``; the small
    bubble's move limit (``max_move`` of its own radius) is kept in every step."""
    p = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.1}), state=FoamState(p, np.array([1.0, 0.01])))
    m = Monitor(sim)
    st = m.run(2.0, max_steps=fixed_step_bound(sim, 2.0))
    assert np.linalg.norm(st.positions[0] - st.positions[1]) == pytest.approx(1.01, rel=2e-3)


def test_radius_ratio_1_to_100_foam_in_a_box():
    """Thirty bubbles of radius 0.01 around and inside one of radius 1, in a box (§4.1, §4.2)."""
    rng = np.random.default_rng(3)
    p = np.vstack([[2.0, 2.0, 2.0], 2.0 + rng.uniform(-1.2, 1.2, (30, 3))])
    r = np.r_[1.0, np.full(30, 0.01)]
    sim = Simulator(scene({"k_r": 1.0, "k_v": 1.0, "k_a": 0.1, "k_air": 0.1},
                          objects=[box_obj((0, 0, 0), (4, 4, 4))], accuracy="balanced"),
                    state=FoamState(p, r))
    m = Monitor(sim, box=((0, 0, 0), (4, 4, 4)))
    m.run(0.5, max_steps=fixed_step_bound(sim, 0.5))


# -------------------------------------------------------------------- stiff and extreme params

@pytest.mark.parametrize("name", [p if p != "slide-3000" else pytest.param(p, marks=pytest.mark.slow)
                                  for p in PRESETS])
@pytest.mark.parametrize("level", ["draft", "balanced"])
def test_k_r_at_slider_maximum_longest_frame(name, level):
    """``k_r`` at the app's slider maximum (``param_ranges``), one whole frame ``1/frame_rate``
    (§4.4 stiffness grows with k_r; the step must shorten, never blow up)."""
    sc = Scene.load(f"presets/{name}.json")
    k_max = param_ranges(sc)["k_r"][1]
    assert k_max >= 3 * sc.foam.k_r
    sim = Simulator(sc.replace(accuracy=level), seed=0)
    sim.set_params(k_r=k_max)
    sim.advance(0.0)
    assert sim.scene.foam.k_r == k_max
    cont = [o.halfspaces() for o in sc.simulated_objects() if o.is_container]
    m = Monitor(sim, halfspaces=np.vstack(cont) if cont else None)
    frame = 1.0 / sc.frame_rate
    m.run(frame, max_steps=fixed_step_bound(sim, frame))


def test_k_air_tiny_under_gravity_bubble_rests_on_the_floor():
    """``k_air = 1e-6``, gravity 0.5 down: the bubble falls at up to g/k_air (every step capped at
    ``max_move``), lands on a plane with friction ``k_of = 1`` and rests where §4.2 repulsion
    balances gravity, ``s = r (1 - g / k_r) = 0.5``."""
    st0 = FoamState(np.array([[0.0, 0.0, 5.0]]), np.array([1.0]))
    sim = Simulator(scene({"k_r": 1.0, "k_air": 1e-6, "gravity": [0, 0, -0.5]},
                          objects=[{"kind": "plane", "k_of": 1.0}], accuracy="balanced"),
                    state=st0)
    m = Monitor(sim)
    st = m.run(12.0, max_steps=4000)
    assert st.positions[0, 2] == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_allclose(st.positions[0, :2], 0.0, atol=1e-12)


def test_k_air_tiny_under_gravity_foam_in_a_box():
    """A foam with ``k_air = 1e-6`` falling in a box container (friction 1 on its walls, §4.2):
    no escape through the floor, finite, within the move limit."""
    st0 = random_foam(60, seed=2, box=5.0, rmin=0.4, rmax=0.8)
    lo, hi = (-0.5, -0.5, -0.5), (5.5, 5.5, 8.0)
    sim = Simulator(scene({"k_r": 1.0, "k_v": 1.0, "k_air": 1e-6, "gravity": [0, 0, -1.0]},
                          objects=[box_obj(lo, hi, k_of=1.0)], accuracy="draft"), state=st0)
    m = Monitor(sim, box=(lo, hi))
    m.run(0.5, max_steps=fixed_step_bound(sim, 0.5))


@pytest.mark.parametrize("level", ["draft", "balanced", "accurate"])
def test_kv_0_ka_0_energy_never_increases(level):
    """§4.4 with ``k_v = 0``, ``k_a = 0``, no gravity, static objects: ``dU/dt <= 0``; the pipeline
    leaves out the viscosity and attraction passes. U may only fall from frame to frame."""
    st0 = random_foam(80, seed=5, box=5.0)
    sim = Simulator(scene({"k_r": 1.0, "k_a": 0.0, "k_v": 0.0, "k_air": 0.1},
                          objects=[box_obj((-1, -1, -1), (6, 6, 6))], accuracy=level), state=st0)
    assert "viscosity" not in sim.effects and "attraction" not in sim.effects
    m = Monitor(sim, box=((-1, -1, -1), (6, 6, 6)))
    u = [sim.potential_energy()]
    bound = fixed_step_bound(sim, 0.04)
    for _ in range(10):
        m.run(0.04, max_steps=bound)
        u.append(sim.potential_energy())
    assert u[-1] < u[0]
    assert all(b <= a * (1 + 1e-9) + 1e-12 for a, b in zip(u, u[1:])), u


def test_k_a_much_larger_than_k_r_pair_reaches_its_rest_distance():
    """``k_a = 100 k_r`` (§4.1): an isolated pair of radius r (``c_nb = 1``) rests where
    ``k_r (1 - d/2r) = k_a (d - r)/r``, i.e. ``d = r (k_r + k_a)/(k_r/2 + k_a)``."""
    k_r, k_a, r = 1.0, 100.0, 1.0
    p = np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    sim = Simulator(scene({"k_r": k_r, "k_a": k_a, "k_air": 0.1}, accuracy="balanced"),
                    state=FoamState(p, np.array([r, r])))
    m = Monitor(sim)
    st = m.run(1.0, max_steps=fixed_step_bound(sim, 1.0))
    d_eq = r * (k_r + k_a) / (k_r / 2 + k_a)
    assert np.linalg.norm(st.positions[0] - st.positions[1]) == pytest.approx(d_eq, rel=1e-4)


@pytest.mark.parametrize("level", ["draft", "balanced", "accurate"])
def test_k_a_much_larger_than_k_r_foam(level):
    """``k_a = 50 k_r`` with viscosity, in a box (§4.1, §4.4): stiff attraction, bounded steps."""
    st0 = random_foam(80, seed=8, box=5.0)
    sim = Simulator(scene({"k_r": 1.0, "k_a": 50.0, "k_v": 1.0, "k_air": 0.1},
                          objects=[box_obj((-1, -1, -1), (6, 6, 6))], accuracy=level), state=st0)
    m = Monitor(sim, box=((-1, -1, -1), (6, 6, 6)))
    bound = fixed_step_bound(sim, 0.2) if level != "accurate" else 20_000
    m.run(0.2, max_steps=bound)


# -------------------------------------------------------------------- outside, inside objects

def test_bubbles_outside_their_container_are_drawn_in():
    """Bubbles starting outside a box container (§4.2: each face pushes with ``k_r (1 - s/r)`` for
    every ``s < r``, also ``s < 0``) end inside it, each face at least ``r`` away (no force left)."""
    p = np.array([[-3.0, 2.0, 2.0], [2.0, 7.0, 2.0], [2.0, 2.0, -2.5], [9.0, 9.0, 9.0]])
    r = np.array([0.5, 0.4, 0.6, 0.5])
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.1}, objects=[box_obj((0, 0, 0), (4, 4, 4))],
                          accuracy="balanced"), state=FoamState(p, r))
    m = Monitor(sim)
    st = m.run(5.0, max_steps=fixed_step_bound(sim, 5.0))
    inside = np.min(np.minimum(st.positions - 0.0, 4.0 - st.positions), axis=1)
    assert np.all(inside >= r * (1 - 2e-3)), inside


@pytest.mark.parametrize("where", ["centre", "off-centre"])
def test_bubble_inside_an_obstacle_is_pushed_out(where):
    """A bubble starting inside a sphere obstacle (§4.2, ``n = +z`` at the centre) ends outside
    it, touching: ``|p - c| = R + r``."""
    c = np.array([1.0, 1.0, 1.0])
    p = c + (np.zeros(3) if where == "centre" else np.array([0.3, -0.2, 0.1]))
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.1},
                          objects=[{"kind": "sphere", "center": c.tolist(), "radius": 2.0}]),
                    state=FoamState(p[None], np.array([0.5])))
    m = Monitor(sim)
    st = m.run(4.0, max_steps=fixed_step_bound(sim, 4.0))
    assert np.linalg.norm(st.positions[0] - c) == pytest.approx(2.5, rel=2e-3)
    if where == "centre":
        np.testing.assert_allclose(st.positions[0, :2], c[:2], atol=1e-12)
        assert st.positions[0, 2] > c[2]


def test_ten_thousand_bubbles_poured_into_a_container_holding_a_fraction():
    """10,000 bubbles placed at random in a closed box that holds about a third of them at random
    close packing (§4.1, §4.2): the foam is compressed; nothing escapes, nothing is non-finite,
    every step within the move limit."""
    n, r = 10_000, 0.5
    L = (n / 3 * 4 / 3 * math.pi * r ** 3 / 0.64) ** (1 / 3)
    rng = np.random.default_rng(1)
    st0 = FoamState(rng.uniform(0, L, (n, 3)), np.full(n, r))
    sim = Simulator(scene({"k_r": 1.0, "k_v": 0.0, "k_air": 0.1, "gravity": [0, 0, -0.1]},
                          objects=[box_obj((0, 0, 0), (L, L, L), k_of=0.5)], accuracy="draft"),
                    state=st0)
    m = Monitor(sim, box=((0, 0, 0), (L, L, L)))
    m.run(0.02, max_steps=fixed_step_bound(sim, 0.02))
    assert len(sim.state.radii) == n


# ----------------------------------------------------------------------------------- events

def test_every_bubble_ruptured_then_refilled_by_a_source():
    """§4.5: at rupture rate 1000/s for 0.1 s each bubble survives with probability e^-100, so
    N reaches 0; the empty foam advances; a source of 200/s for 1 s then adds a Poisson(200) number
    of bubbles (within 6 sigma), all inside its box and the container."""
    src = {"rate": 0.0, "box": [[1, 1, 1], [3, 3, 3]], "radius_mean": 0.3, "radius_std": 0.05}
    sim = Simulator(scene({"k_r": 1.0, "k_v": 1.0, "k_air": 0.1, "rupture_rate": 1000.0,
                           "sources": [src]},
                          objects=[box_obj((0, 0, 0), (4, 4, 4))], accuracy="balanced"),
                    state=random_foam(40, seed=1, box=4.0, rmin=0.3, rmax=0.5))
    m = Monitor(sim, box=((0, 0, 0), (4, 4, 4)))
    m.run(0.1, max_steps=1000)
    assert len(sim.state.radii) == 0 and sim.stats["ruptured"] == 40
    m.run(0.5, max_steps=1000)
    assert len(sim.state.radii) == 0
    sim.set_params(rupture_rate=0.0, source_rate=200.0)
    born0 = sim.stats["born"]
    st = m.run(1.0, max_steps=5000)
    n = len(st.radii)
    assert n == sim.stats["born"] - born0
    assert abs(n - 200) <= 6 * math.sqrt(200)
    assert len(np.unique(st.ids)) == n and np.all(st.ids >= 40)


def test_empty_foam_without_sources():
    """N = 0 from the start, no events: advancing is a no-op that ends (§4.4 with no unknowns)."""
    sim = Simulator(scene({"k_r": 1.0, "gravity": [0, 0, -1]}),
                    state=FoamState(np.zeros((0, 3)), np.zeros(0)))
    st = Monitor(sim).run(1.0, max_steps=200)
    assert len(st.radii) == 0 and sim.time == pytest.approx(1.0)


# ----------------------------------------------------------------------------- lone bubbles

@pytest.mark.parametrize("integrator", ["euler", "heun", "ab2", "rk23", "rk45"])
def test_single_bubble_falls_at_terminal_speed(integrator):
    """A lone bubble (§4.3, §4.4): ``v = F_g / k_air`` exactly, so after T it is ``g T / k_air``
    further; every integrator is exact on a constant velocity."""
    g = np.array([0.3, -0.2, -1.0])
    sim = Simulator(scene({"k_r": 1.0, "k_air": 0.5, "gravity": g.tolist()},
                          accuracy={"level": "balanced", "integrator": integrator, "max_move": 1.0}),
                    state=FoamState(np.array([[1.0, 2.0, 3.0]]), np.array([0.7])))
    st = Monitor(sim).run(2.0, max_steps=fixed_step_bound(sim, 2.0))
    np.testing.assert_allclose(st.positions[0], [1.0, 2.0, 3.0] + g / 0.5 * 2.0, rtol=1e-12)
    np.testing.assert_allclose(st.velocities[0], g / 0.5, rtol=1e-9)


def test_single_bubble_at_rest_stays():
    """No force on a lone bubble without gravity or objects: it does not move (§4.4)."""
    sim = Simulator(scene({"k_r": 1.0}), state=FoamState(np.array([[1.0, 2.0, 3.0]]),
                                                          np.array([0.5])))
    st = Monitor(sim).run(1.0, max_steps=200)
    np.testing.assert_array_equal(st.positions[0], [1.0, 2.0, 3.0])


# ------------------------------------------------------------------------------ fast objects

def test_fast_moving_floor_drags_a_bubble_at_the_friction_speed():
    """A floor plane sliding at ``w = (100, 0, 0)`` under a bubble pressed on it by gravity
    (§4.2 eq. 1): the bubble rests at ``s = r (1 - g/k_r)`` and slides at ``k_of w / (k_of + k_air)``."""
    k_of, k_air, g = 1.0, 0.1, 0.5
    sim = Simulator(scene({"k_r": 1.0, "k_air": k_air, "gravity": [0, 0, -g]},
                          objects=[{"kind": "plane", "velocity": [100.0, 0, 0], "k_of": k_of}]),
                    state=FoamState(np.array([[0.0, 0.0, 0.5]]), np.array([1.0])))
    m = Monitor(sim)
    m.run(1.0, max_steps=fixed_step_bound(sim, 1.0, speed_factor=1.5))
    x0, t0 = sim.state.positions[0, 0], sim.time
    st = m.run(1.0, max_steps=fixed_step_bound(sim, 1.0, speed_factor=1.5))
    speed = (st.positions[0, 0] - x0) / (sim.time - t0)
    assert speed == pytest.approx(k_of * 100.0 / (k_of + k_air), rel=1e-6)
    assert st.positions[0, 2] == pytest.approx(1.0 * (1 - g / 1.0), abs=1e-6)


@pytest.mark.parametrize("level", ["draft", "balanced"])
def test_fast_sphere_sweeps_through_a_foam(level):
    """A sphere obstacle moving at 40 units/s through a foam in a box (§4.2 moving objects):
    finite, within the move limit, no escape from the box, bounded steps."""
    st0 = random_foam(150, seed=4, box=8.0, rmin=0.4, rmax=0.7)
    lo, hi = (-1, -1, -1), (9, 9, 9)
    objs = [box_obj(lo, hi, k_of=0.5),
            {"kind": "sphere", "center": [-6.0, 4.0, 4.0], "radius": 1.5, "velocity": [40.0, 0, 0],
             "k_of": 1.0}]
    sim = Simulator(scene({"k_r": 2.0, "k_a": 0.2, "k_v": 1.0, "k_air": 0.1}, objects=objs,
                          accuracy=level), state=st0)
    m = Monitor(sim, box=(lo, hi))
    # the sphere's speed enters through friction (g_i = k_of w): |v| <= |b| / drag grows by 40 / ...
    m.run(0.5, max_steps=fixed_step_bound(sim, 0.5) + int(0.5 * 40 / (0.9 * sim.accuracy.max_move
                                                                          * 0.4)) * 4)


# ---------------------------------------------------------------------------------- randomised

@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 40), seed=st.integers(0, 2 ** 16),
       k_r=st.sampled_from([0.1, 1.0, 50.0]), k_a=st.sampled_from([0.0, 0.5, 20.0]),
       k_v=st.sampled_from([0.0, 1.0, 10.0]), k_air=st.sampled_from([0.01, 0.1, 5.0]),
       g=st.sampled_from([0.0, 1.0]), ratio=st.sampled_from([1.5, 100.0]),
       level=st.sampled_from(["draft", "balanced"]))
def test_random_hard_foams_stay_finite_bounded_and_contained(n, seed, k_r, k_a, k_v, k_air, g,
                                                             ratio, level):
    """Random foams over the whole parameter space (§4.1-§4.4), radii up to 1:100, in a box:
    one frame; every per-step invariant holds and the step count is bounded."""
    rng = np.random.default_rng(seed)
    rmax = 0.8
    r = rmax / ratio ** rng.uniform(0, 1, n)
    p = rng.uniform(0, 4, (n, 3))
    lo, hi = (-0.5, -0.5, -0.5), (4.5, 4.5, 4.5)
    sim = Simulator(scene({"k_r": k_r, "k_a": k_a, "k_v": k_v, "k_air": k_air,
                           "gravity": [0, 0, -g]},
                          objects=[box_obj(lo, hi, k_of=0.5)], accuracy=level),
                    state=FoamState(p, r))
    m = Monitor(sim, box=(lo, hi))
    # A priori bound for fixed steps (§4.4 contract: h >= min(dt, cfl 2/max(lam/drag),
    # 0.9 max_move r/|v|)) with the worst the model allows: every bubble touching all others and
    # 6 walls (3 at once for a box, counted 6), each contact adding at most 2 k_r/R + 2 k_a/min r to
    # lam (forces.py) and at most 2 k_r + k_a to |b|; drag >= k_air.
    acc, rmin, c = sim.accuracy, float(r.min()), n - 1 + 6
    lam = c * (2 * k_r / (2 * rmin) + 2 * k_a / rmin + k_r / rmin) / k_air
    vmax = (c * (2 * k_r + k_a) + g) / k_air
    rate = max(1 / acc.dt, lam / (2 * acc.cfl), vmax / (rmin * 0.9 * acc.max_move))
    m.run(0.04, max_steps=int(0.04 * rate) + 10)
