"""The contact passes where centres coincide (docs/model.md: a pair closer than 1e-12 of its
contact distance is pushed apart along a fixed direction), on foams large enough for the parallel
kernels: the full list's contact pass and the half list's owner-computes pass
(foamlab/sim/forces.py ``repulsion_owned``, rows split between threads) against the plain
reference (foamlab/sim/reference.py)."""

import numpy as np
import pytest

from foamlab import Scene
from foamlab.geometry.periodic import NOT_PERIODIC
from foamlab.sim import forces
from foamlab.sim import reference as ref
from foamlab.sim.neighbours import NeighbourList

from .helpers import random_foam

NO_G = np.zeros(3)


def _foam(n=2500, seed=3):
    st = random_foam(n, seed=seed, box=11.0)
    p = st.positions.copy()
    p[101] = p[100]                               # exactly coincident
    p[201] = p[200] + np.array([1e-13, 0.0, 0.0])  # coincident by the model's rule (d <= 1e-12 R)
    p[301] = p[300] + np.array([0.0, 1e-6, 0.0])  # close, but with a direction of its own
    return p, st.radii, st.ids


def _scene(k_a):
    return Scene.from_dict({"foam": {"k_r": 1.3, "k_a": k_a, "k_v": 0.0, "k_air": 0.1,
                                     "gravity": [0.0, 0.0, 0.0]}})


@pytest.mark.parametrize("k_a", [0.0, 0.3])
def test_full_list_pass_with_coincident_centres_matches_the_reference(k_a):
    p, r, ids = _foam()
    n = len(r)
    nl = NeighbourList(0.3)
    nl.build(p, r)
    n_nb, inv_n = np.empty(n, np.int32), np.empty(n)
    c_index, P = np.empty(len(nl.index), np.int32), np.empty((n, forces.PACK))
    forces.find_contacts(p, r, 1.0 / r, nl.start, nl.index, n_nb, inv_n, c_index, NOT_PERIODIC,
                         True, P)
    F, lam = np.empty((n, 3)), np.empty(n)
    forces.contact_forces(P, ids, nl.start, n_nb, c_index, 1.3, k_a, NO_G, F, lam, NOT_PERIODIC)
    e = ref.evaluate(_scene(k_a), p, r, ids)
    assert np.array_equal(n_nb, e.n_nb)
    scale = np.abs(e.F_ra).max()
    np.testing.assert_allclose(F, e.F_ra, rtol=0, atol=1e-11 * scale)
    for i in (100, 200):  # the coincident pairs pushed apart along the fixed direction
        u = np.asarray(ref.coincident_direction(ids[i], ids[i + 1]))
        assert np.dot(F[i] - F[i + 1], u) > 1.0


@pytest.mark.parametrize("chunks", [1, 2, 3])
def test_half_list_pass_with_coincident_centres_matches_the_reference(chunks):
    p, r, ids = _foam()
    n = len(r)
    nl = NeighbourList(0.3, half=True)
    nl.build(p, r)
    F, lam, n_nb = np.empty((n, 3)), np.empty(n), np.empty(n, np.int32)
    forces.repulsion_owned(p, r, ids, nl.start, nl.index, *nl.cross(chunks), 1.3, NO_G, F, lam, n_nb,
                           NOT_PERIODIC, True)
    e = ref.evaluate(_scene(0.0), p, r, ids)
    assert np.array_equal(n_nb, e.n_nb)
    np.testing.assert_allclose(F, e.F_ra, rtol=0, atol=1e-11 * np.abs(e.F_ra).max())
    if chunks > 1:
        assert len(nl.cross(chunks)[1]) > 0  # some pairs were split between runs
