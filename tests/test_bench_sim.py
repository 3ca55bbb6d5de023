"""bench sim section 2b (equal accuracy): its error figures obey what the methods promise."""

import pytest

from foamlab.bench import sim as bench


@pytest.fixture(scope="module")
def equal_accuracy():
    return bench.section_equal_accuracy(bench.Report(None), 400, 1)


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
