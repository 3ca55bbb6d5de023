"""foamlab.sim.limits: the bytes-per-step model and the bandwidth yardstick of bench sim section 11."""

import numpy as np

from foamlab import Simulator
from foamlab.bench import sim as bench
from foamlab.sim import limits, reference


def test_triad_computes_the_triad():
    b, c = np.arange(1000.0), np.full(1000, 2.0)
    a = np.zeros(1000)
    limits.triad(a, b, c, 3.0)
    np.testing.assert_array_equal(a, b + 6.0)


def test_one_bubble_one_evaluation_counted_by_hand():
    """One bubble, no list, no contacts, Euler, no CG iteration, no objects, no build: the contact
    pass (pos 24, rad 8, 1/r 8, start 8; n_nb 4, 1/n 8, the record's six numbers 48 = 108), the
    force pass (the record 48, start 8, n_nb 4; F, lam 32 = 92), CG's start pass (b 24, D 8, n_nb
    4, start 8, x0 24; 1/diag and diag 16, x, r, z, p, Ap 120 = 204) and the update (y, v in, y
    out: 72)."""
    m = limits.step_bytes(n=1, listed=0, contacts=0, evaluations=1, iterations=0, rebuilds=0, objects=False)
    assert m["contacts"] == 108 and m["forces"] == 92 and m["solver"] == 204 and m["integrator"] == 72
    assert m["objects"] == 0 and m["neighbours"] == 0
    two = limits.step_bytes(n=1, listed=0, contacts=0, evaluations=2, iterations=0, rebuilds=0, objects=False)
    assert sum(two.values()) == 2 * sum(m.values())


def test_foam_counts_match_the_reference_contacts():
    scene = bench.foam_scene(500)
    sim = Simulator(scene, seed=0)
    st = sim.advance(0.05)
    c = limits.foam_counts(sim)
    pairs = reference.contacts(st.positions, st.radii)
    assert c["n"] == 500 and c["contacts"] == 2 * len(pairs)  # the graph holds both directions
    assert c["listed"] >= c["contacts"] and c["objects"] > 0  # the box touches the outer bubbles
