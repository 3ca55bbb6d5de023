"""The numba kernels against the plain numpy reference (foamlab/sim/reference.py) on random foams."""

import numpy as np
import pytest

from foamlab import FoamState, Simulator
from foamlab.sim import reference

from .helpers import random_foam, scene

OBJECTS = [
    {"kind": "plane", "point": [0, 0, 0.5], "normal": [0.1, 0.2, 1.0], "k_of": 0.7},
    {"kind": "sphere", "center": [3, 3, 3], "radius": 1.5, "k_of": 0.3, "k_a": 0.05},
    {"kind": "box", "min": [-0.5, -0.5, -0.5], "max": [6.2, 6.1, 6.3], "k_of": 0.2,
     "velocity": [0.1, 0, 0], "k_r": 2.0},
]

TIGHT = {"level": "accurate", "solver": "cg", "solver_tol": 1e-12, "cg_max_iter": 5000}


def _matches_reference(sc, foam):
    """The simulator's §4.4 quantities at ``foam`` against the numpy reference's; returns the
    contact counts."""
    got = Simulator(sc, state=foam).evaluate()
    ref = reference.evaluate(sc, foam.positions, foam.radii, foam.ids, time=0.0)
    np.testing.assert_array_equal(got["n_nb"], ref.n_nb)
    np.testing.assert_array_equal(got["n_obj"], ref.n_obj)
    np.testing.assert_allclose(got["b"], ref.b, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(got["drag"], ref.kof + sc.foam.k_air, rtol=1e-12)
    scale = np.abs(ref.velocities).max()
    np.testing.assert_allclose(got["velocities"], ref.velocities, rtol=0, atol=1e-8 * scale)
    return got["n_nb"]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("k_a,k_v", [(0.0, 0.0), (0.4, 0.0), (0.0, 1.5), (0.4, 1.5)])
def test_velocities_match_reference(seed, k_a, k_v):
    foam = random_foam(300, seed=seed)
    sc = scene({"k_a": k_a, "k_v": k_v, "gravity": [0.0, 0.05, -0.3]}, OBJECTS, accuracy=TIGHT)
    n_nb = _matches_reference(sc, foam)
    assert n_nb.sum() > 300, "the foam must be dense enough to test contacts"


@pytest.mark.parametrize("k_a,k_v", [(0.0, 0.0), (0.4, 1.5)])
def test_large_foam_kernels_match_reference(k_a, k_v):
    """2,500 bubbles: the parallel, branch-free kernels (PARALLEL_MIN, BRANCHLESS_MIN) and the
    uniform neighbour grid, which the 300-bubble cases above do not reach."""
    from foamlab.sim import _jit, forces

    n = 2500
    assert n >= _jit.PARALLEL_MIN and n >= forces.BRANCHLESS_MIN
    side = 6.0 * (n / 300) ** (1 / 3)
    foam = random_foam(n, seed=11, box=side, rmin=0.7, rmax=1.2)
    objs = [{"kind": "box", "min": [-0.5] * 3, "max": [side + 0.5] * 3, "k_of": 0.2},
            {"kind": "sphere", "center": [side / 2] * 3, "radius": 2.0, "k_of": 0.3}]
    sc = scene({"k_a": k_a, "k_v": k_v, "gravity": [0.0, 0.05, -0.3]}, objs, accuracy=TIGHT)
    n_nb = _matches_reference(sc, foam)
    assert n_nb.mean() > 2, "the foam must be dense enough to test contacts"


def test_moving_objects_match_reference_at_later_time():
    foam = random_foam(200, seed=5)
    objs = [dict(OBJECTS[1], velocity=[0.5, -0.2, 0.1]), OBJECTS[2]]
    sc = scene({"k_a": 0.2, "k_v": 1.0}, objs, accuracy=TIGHT)
    foam.time = 1.7
    sim = Simulator(sc, state=foam)
    got = sim.evaluate()
    ref = reference.evaluate(sc, foam.positions, foam.radii, foam.ids, time=1.7)
    np.testing.assert_allclose(got["b"], ref.b, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(got["velocities"], ref.velocities, atol=1e-8 * np.abs(ref.velocities).max())


@pytest.mark.parametrize("solver,tol", [("jacobi", 2e-1), ("cg", 1e-5), ("chebyshev", 1e-5)])
def test_cheap_solvers_report_their_residual(solver, tol):
    foam = random_foam(300, seed=3)
    acc = {"level": "balanced", "solver": solver, "solver_tol": 1e-6, "jacobi_sweeps": 6}
    sc = scene({"k_v": 2.0, "k_a": 0.2}, OBJECTS[:1], accuracy=acc)
    got = Simulator(sc, state=foam).evaluate()
    ref = reference.evaluate(sc, foam.positions, foam.radii, foam.ids)
    res = np.linalg.norm(ref.rhs - ref.A @ got["velocities"]) / np.linalg.norm(ref.rhs)
    assert got["residual"] == pytest.approx(res, rel=1e-6, abs=1e-12)
    assert res < tol


CHEBYSHEV = dict(TIGHT, solver="chebyshev")


@pytest.mark.parametrize("n,seed", [(300, 4), (2500, 12)])
def test_chebyshev_velocities_match_reference(n, seed):
    """The Chebyshev solver to 1e-12 (serial below PARALLEL_MIN, parallel above) gives the
    reference's velocities, with friction in the drag (its Gershgorin bound uses D_i)."""
    side = 6.0 * (n / 300) ** (1 / 3)
    foam = random_foam(n, seed=seed, box=side, rmin=0.6, rmax=1.2)
    objs = [{"kind": "box", "min": [-0.5] * 3, "max": [side + 0.5] * 3, "k_of": 0.7}]
    sc = scene({"k_a": 0.3, "k_v": 3.0, "gravity": [0.0, 0.05, -0.3]}, objs, accuracy=CHEBYSHEV)
    assert _matches_reference(sc, foam).sum() > n


def test_chebyshev_without_contacts_is_the_explicit_solution():
    """No bubble touches another: the system is diagonal and the solver returns b / D at once."""
    foam = FoamState(np.array([[0.0, 0, 0], [5.0, 0, 0], [0, 7.0, 0]]), np.array([1.0, 1.2, 0.8]))
    sc = scene({"k_v": 2.0, "k_air": 0.25, "gravity": [0.0, 0.0, -1.0]}, accuracy=CHEBYSHEV)
    sim = Simulator(sc, state=foam)
    got = sim.evaluate()
    np.testing.assert_allclose(got["velocities"], [[0, 0, -4.0]] * 3, rtol=1e-14)
    assert sim.stats["solver_iterations"] == 0


def test_euler_step_matches_reference_step():
    foam = random_foam(250, seed=8)
    sc = scene({"k_a": 0.3, "k_v": 1.0, "gravity": [0, 0, -0.2]}, OBJECTS[:2],
               accuracy={**TIGHT, "integrator": "euler", "dt": 0.004, "cfl": 0.0, "max_move": 1.0})
    sim = Simulator(sc, state=foam)
    sim.advance(0.004)
    expect = reference.step(sc, foam.positions, foam.radii, foam.ids, time=0.0, dt=0.004,
                            solver="direct")
    # centres that the step takes across a surface are put back on it (docs/model.md,
    # containment); the reference has no such rule, so compare the others
    n = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    free = ((expect - [0, 0, 0.5]) @ n > 0) & (np.linalg.norm(expect - [3, 3, 3], axis=1) > 1.5)
    assert free.sum() > 150 and sim.stats["kept_inside"] == (~free).sum()
    np.testing.assert_allclose(sim.state.positions[free], expect[free], atol=1e-9)
