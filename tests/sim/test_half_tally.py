"""The half-list pass without its tally (foamlab/sim/forces.py ``repulsion_half(..., tally=False)``):
where nothing reads the stiffness bound or the contact counts (no stable-step cap, no surfaces, no
periodic box, not inside ``evaluate``), the pass sums the forces alone. The forces must be the ones
the full pass sums, bit for bit; the skipped buffers must be left alone; ``evaluate`` must still
report every bubble's contacts (against a brute-force count); and a run must move its bubbles
exactly as the same run with the tally on."""

import numpy as np
import pytest

from foamlab import Simulator
from foamlab.geometry.periodic import NOT_PERIODIC
from foamlab.sim import forces
from foamlab.sim.neighbours import NeighbourList

from .helpers import random_foam, scene


def _pass(st, tally, chunks):
    nl = NeighbourList(0.3, half=True)
    nl.build(st.positions, st.radii)
    n = len(st.radii)
    Fb = np.full((chunks, n, 3), np.nan)
    lb = np.full((chunks, n), np.nan)
    cb = np.full((chunks, n), -7, np.int32)
    forces.repulsion_half(st.positions, st.radii, st.ids, nl.start, nl.index, 1.3, chunks, Fb, lb, cb,
                          NOT_PERIODIC, True, tally)
    F = np.empty((n, 3))
    lam = np.empty(n)
    n_nb = np.empty(n, np.int32)
    forces.reduce_chunks(F, lam, n_nb, np.array([0.0, 0.0, -0.1]), Fb, lb, cb, tally)
    return F, lam, n_nb, lb, cb


@pytest.mark.parametrize("chunks", [1, 3])
def test_forces_without_the_tally_are_the_full_pass_forces_bit_for_bit(chunks):
    st = random_foam(3000, seed=4, box=12.0)
    F1, lam1, n1, _, _ = _pass(st, True, chunks)
    F0, lam0, n0, lb0, cb0 = _pass(st, False, chunks)
    assert np.array_equal(F0, F1)
    assert np.all(np.isnan(lb0)) and np.all(cb0 == -7)  # neither written nor read
    assert np.all(lam0 == 0.0) and np.all(n0 == 0)
    assert lam1.max() > 0 and n1.sum() > 0  # the full pass did tally


def _brute_contacts(pos, rad):
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    touch = d < rad[:, None] + rad[None, :]
    np.fill_diagonal(touch, False)
    return touch.sum(axis=1)


def test_evaluate_reports_the_contacts_where_the_step_skips_them():
    sc = scene(accuracy={"level": "draft", "integrator": "euler", "dt": 0.01, "cfl": 0.0})
    sim = Simulator(sc, state=random_foam(400, seed=2, box=7.0), seed=0)
    sim.advance(0.05)
    assert not sim._tally()  # the step itself does not tally here
    ev = sim.evaluate()
    st = sim.state
    assert np.array_equal(ev["n_nb"], _brute_contacts(st.positions, st.radii))
    assert ev["n_nb"].sum() > 0


def test_a_run_without_the_tally_moves_as_one_with_it(monkeypatch):
    sc = scene(accuracy={"level": "draft", "integrator": "euler", "dt": 0.01, "cfl": 0.0})
    runs = []
    for force_tally in (False, True):
        sim = Simulator(sc, state=random_foam(2500, seed=5, box=11.0), seed=0)
        if force_tally:
            monkeypatch.setattr(sim, "_tally", lambda: True)
        sim.advance(0.3)
        runs.append(sim.state.positions)
    assert np.array_equal(runs[0], runs[1])
    assert np.abs(runs[0] - random_foam(2500, seed=5, box=11.0).positions).max() > 0.01  # it moved
