"""The half-list pass (foamlab/sim/forces.py ``repulsion_owned``) with and without its tally:
where nothing reads the stiffness bound or the contact counts (no stable-step cap, no surfaces, no
periodic box, not inside ``evaluate``), the pass sums the forces alone. The forces must be the ones
the tallying pass sums, bit for bit, and the ones the full list's contact pass sums (to rounding,
pairs summed in another order), however the rows are split between threads; ``evaluate`` must
still report every bubble's contacts (against a brute-force count); and a run must move its
bubbles exactly as the same run with the tally on."""

import numpy as np
import pytest

from foamlab import Simulator
from foamlab.geometry.periodic import NOT_PERIODIC
from foamlab.sim import forces
from foamlab.sim.neighbours import NeighbourList, cross_pairs

from .helpers import random_foam, scene

G = np.array([0.0, 0.0, -0.1])


def _pass(st, tally, chunks):
    nl = NeighbourList(0.3, half=True)
    nl.build(st.positions, st.radii)
    n = len(st.radii)
    F = np.full((n, 3), np.nan)
    lam = np.full(n, np.nan)
    n_nb = np.full(n, -7, np.int32)
    forces.repulsion_owned(st.positions, st.radii, st.ids, nl.start, nl.index, *nl.cross(chunks),
                           1.3, G, F, lam, n_nb, NOT_PERIODIC, tally)
    return F, lam, n_nb


def _full_pass(st):
    """The same forces from the full list's contact pass (k_a = 0)."""
    nl = NeighbourList(0.3, half=False)
    nl.build(st.positions, st.radii)
    n = len(st.radii)
    n_nb, inv_n = np.empty(n, np.int32), np.empty(n)
    c_index, P = np.empty(len(nl.index), np.int32), np.empty((n, forces.PACK))
    forces.find_contacts(st.positions, st.radii, 1.0 / st.radii, nl.start, nl.index, n_nb, inv_n,
                         c_index, NOT_PERIODIC, True, P)
    F, lam = np.empty((n, 3)), np.empty(n)
    forces.contact_forces(P, st.ids, nl.start, n_nb, c_index, 1.3, 0.0, G, F, lam, NOT_PERIODIC)
    return F, lam, n_nb


@pytest.mark.parametrize("chunks", [1, 2, 3])
def test_forces_without_the_tally_are_the_full_pass_forces_bit_for_bit(chunks):
    st = random_foam(3000, seed=4, box=12.0)
    F1, lam1, n1 = _pass(st, True, chunks)
    F0, lam0, n0 = _pass(st, False, chunks)
    assert np.array_equal(F0, F1)
    assert np.all(lam0 == 0.0) and np.all(n0 == 0)
    assert lam1.max() > 0 and n1.sum() > 0  # the full pass did tally
    Ff, lamf, nf = _full_pass(st)
    assert np.array_equal(n1, nf)
    np.testing.assert_allclose(lam1, lamf, rtol=1e-12)
    np.testing.assert_allclose(F1, Ff, rtol=0, atol=1e-12 * np.abs(Ff).max())


def test_cross_pairs_are_the_pairs_between_runs_from_each_side():
    st = random_foam(1500, seed=7, box=10.0)
    nl = NeighbourList(0.3, half=True)
    nl.build(st.positions, st.radii)
    n = len(st.radii)
    for chunks in (1, 2, 3, 4):
        size = -(-n // chunks)
        want = [set() for _ in range(chunks)]
        for i in range(n):
            for j in nl.index[nl.start[i]:nl.start[i + 1]]:
                if i // size != j // size:
                    want[i // size].add((i, int(j)))
                    want[j // size].add((int(j), i))
        x_start, x_a, x_b = cross_pairs(nl.start, nl.index, chunks)
        got = [list(zip(x_a[x_start[c]:x_start[c + 1]].tolist(), x_b[x_start[c]:x_start[c + 1]].tolist()))
               for c in range(chunks)]
        assert [sorted(g) for g in got] == [sorted(w) for w in want]
    assert sum(len(w) for w in want) > 0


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
