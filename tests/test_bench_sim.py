"""bench sim section 2b (equal accuracy): its error figures obey what the methods promise."""

import pytest

from foamlab.bench import sim as bench


@pytest.fixture(scope="module")
def equal_accuracy_report():
    rep = bench.Report(None)
    return bench.section_equal_accuracy(rep, 400, 1), "".join(rep.parts)


@pytest.fixture(scope="module")
def equal_accuracy(equal_accuracy_report):
    return equal_accuracy_report[0]


def test_the_fastest_settings_ratio_is_timed_again_and_the_verdict_takes_it(equal_accuracy_report):
    """The fastest of several settings is picked partly for its luck on noisy repeats: its ratio is
    timed again on fresh repeats, and that figure is the one the note's verdict names."""
    r, text = equal_accuracy_report
    assert r["best"] is not None  # at N = 400 some setting is as accurate as the reference
    assert r["best"][0] in dict(bench.EQUAL_RUNS) and r["best_confirmed"] > 0
    assert f"'{r['best'][0]}' {r['best'][1]:.1f}x the warm reference, {r['best_confirmed']:.1f}x timed again" in text
    verdict = bench._verdict(r["best_confirmed"], 20, False)
    assert f"(target >= 20x: {verdict})" in text


def test_foamlab_taking_the_reference_step_follows_the_reference(equal_accuracy):
    """Euler, dt 0.01, CG to 1e-6 in foamlab and in the numpy reference: one trajectory (the
    solvers' tolerance apart), far closer to each other than to the fine solution."""
    r = equal_accuracy
    assert r["same_step_difference"] < 1e-3 * r["reference_error"]
    assert r["kept_inside"] == 0  # no containment projection the reference lacks


def test_fine_solution_is_converged_well_below_the_errors_it_measures(equal_accuracy):
    r = equal_accuracy
    assert r["fine_bound"] < 0.1 * r["reference_error"]


def test_errors_order_as_the_methods_promise(equal_accuracy):
    e = equal_accuracy["errors"]
    assert e["accurate"] < e["balanced"] < e["draft"]
    # explicit Euler is first order: twice the step, about twice the error
    ratio = e["euler 0.02, CG 1e-3"] / e["euler 0.01, CG 1e-3"]
    assert 1.5 < ratio < 3.0
    # a looser solve adds error at the same step
    assert e["euler 0.01, CG 1e-2"] > e["euler 0.01, CG 1e-3"]


@pytest.mark.parametrize("level, dt", [("draft", 0.04), ("balanced", 1 / 60)])
def test_a_timed_repeat_takes_the_asked_number_of_the_levels_own_steps(level, dt):
    """Section 1 times each level over the same number of its own steps (not the same simulated
    time), so that a repeat at every level holds neighbour builds in proportion."""
    res = bench.time_simulator(bench.foam_scene(300, level), repeats=2, steps=12, warmup_s=0.0)
    assert res["sim"].accuracy.dt == dt
    assert res["steps"] == 12
    assert res["sim"].time == pytest.approx(2 * 12 * dt)


def test_the_window_against_lammps_keeps_simulated_time():
    """Given a unit, a repeat covers steps * unit seconds whatever the level's own step."""
    res = bench.time_simulator(bench.foam_scene(300, "draft"), repeats=1, steps=8, warmup_s=0.0,
                               unit=bench.DT)
    assert res["sim"].time == pytest.approx(8 * bench.DT)
    assert res["steps"] == 2  # 0.08 s at draft's 0.04 s step


def test_warm_and_cold_reference_agree_to_the_solver_tolerance(equal_accuracy):
    """The baseline's warm start changes only where CG starts: both runs follow one trajectory."""
    r = equal_accuracy
    assert abs(r["cold_error"] - r["reference_error"]) < 1e-2 * r["reference_error"]


def test_reference_warm_start_needs_fewer_iterations_and_cold_equals_step():
    import numpy as np

    from foamlab import Simulator
    from foamlab.sim import reference

    scene = bench.foam_scene(400)
    sim = Simulator(scene, seed=0)
    sim.advance(0.05)
    st = sim.state
    warm = reference.EulerCG(scene, st.radii, st.ids, warm=True)
    cold = reference.EulerCG(scene, st.radii, st.ids, warm=False)
    p_w = p_c = st.positions
    its_w, its_c = [], []
    for k in range(4):
        t = st.time + k * bench.DT
        expect = reference.step(scene, p_c, st.radii, st.ids, t, dt=bench.DT)  # from zero: cold
        p_c = cold.step(p_c, t, bench.DT)
        np.testing.assert_array_equal(p_c, expect)
        p_w = warm.step(p_w, t, bench.DT)
        its_w.append(warm.iterations)
        its_c.append(cold.iterations)
    assert its_w[0] == its_c[0]  # nothing to start from on the first step
    assert sum(its_w[1:]) < sum(its_c[1:])
    scale = np.abs(p_c - st.positions).max()
    assert np.abs(p_w - p_c).max() < 1e-3 * scale


def test_large_foam_glass_holds_its_bubbles_and_reports_frames():
    """Section 10's scene: every bubble starts inside the glass and stays in it; the table has a
    row per start with three steps a frame (balanced: Adams-Bashforth 2 at dt 1/60, 1/25 s a
    frame)."""
    import numpy as np

    from foamlab import Simulator

    scene = bench.glass_scene(300)
    glass = scene.objects[0]
    sim = Simulator(scene, seed=0)
    h = glass.halfspaces()

    def inside(st):
        return np.all(st.positions @ h[:, :3].T >= h[:, 3] - 1e-9)

    assert len(sim.state.radii) == 300 and inside(sim.state)
    assert inside(sim.advance(0.5))
    rep = bench.Report(None)
    bench.section_large(rep, 1, (300,), settle_s=0.1)
    table = rep.parts[-1]
    assert table.count("| 300 |") == 2 and "| 3 |" in table


@pytest.mark.parametrize("dynamics, same", [("overdamped", True), ("inertial", False)])
def test_lammps_overdamped_runs_foamlabs_dynamics(dynamics, same):
    """Section 8c's LAMMPS (fix brownian, noise off, gamma_t = k_air) moves the atoms as foamlab's
    massless bubbles move (the forces apart only by LAMMPS's binned radii); section 8's inertial
    LAMMPS (mass 1, fix viscous) starts from rest and moves them far less. Needs LAMMPS
    (``pip install 'lammps[mpi]'``; not a foamlab dependency)."""
    import numpy as np

    pytest.importorskip("lammps")
    from foamlab import Simulator

    n, steps = 500, 50
    scene = bench.lammps_scene(n)
    start = scene.initial_state().positions
    sim = Simulator(scene, seed=0)
    sim.advance(steps * bench.DT)
    moved = float(np.sqrt(np.mean(np.sum((sim.state.positions - start) ** 2, axis=1))))
    lmp = bench._run_python(bench._LAMMPS_CODE, [n, steps, 1, 0, dynamics],
                            env=bench._lammps_env())[0]
    if same:
        assert lmp["moved"] == pytest.approx(moved, rel=0.01)
        assert abs(lmp["builds"] - sim.stats["neighbour_rebuilds"]) <= 1
    else:
        assert lmp["moved"] < 0.2 * moved
