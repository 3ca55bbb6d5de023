"""Adams-Bashforth 2 (``balanced``) keeps its last evaluation through the foam's own changes:
rupture drops the ruptured bubbles' rows, newborns get rows that step with Euler's step, and
reordering moves the rows with the bubbles (foamlab/sim/simulator.py ``_carry_history``)."""

import numpy as np
import pytest

from foamlab import Simulator

from .helpers import random_foam, scene


class Recording(Simulator):
    """Records each evaluation's bubble ids and velocities."""

    def rhs(self, t, y):
        v = super().rhs(t, y)
        self.calls = getattr(self, "calls", []) + [(self._ids.copy(), v.copy())]
        return v


def _last_step_first_evaluation(sim):
    """The recorded evaluation the last accepted step started from: the one before its end."""
    # ab2 takes one evaluation a step after the starting step (two)
    return sim.calls[sim.stats["evaluations"] - 1]


@pytest.mark.parametrize("foam, born, ruptured", [
    ({"rupture_rate": 0.4}, False, True),
    ({"sources": [{"rate": 40.0, "box": [[0, 0, 0], [6, 6, 6]], "radius_mean": 0.6}]}, True, False),
])
def test_events_carry_the_last_evaluation_over(foam, born, ruptured):
    sc = scene({"k_r": 1.0, "k_v": 1.0, "k_a": 0.2, **foam})
    sim = Recording(sc, state=random_foam(150, seed=3), seed=1)
    for _ in range(10):
        sim.advance(0.1)
        k, h, version, rows = sim.ab_last
        assert version == sim.version and len(k) == len(sim._rad)
        # each row is the bubble's velocity at the last step's start, by id; newborns: none
        ids_then, v_then = _last_step_first_evaluation(sim)
        where = {int(x): i for i, x in enumerate(ids_then)}
        new = [i for i, x in enumerate(sim._ids) if int(x) not in where]
        old = [i for i, x in enumerate(sim._ids) if int(x) in where]
        np.testing.assert_array_equal(k[old], v_then[[where[int(sim._ids[i])] for i in old]])
        assert set(new) <= set([] if rows is None else rows.tolist())
        np.testing.assert_array_equal(k[new], 0.0)
    assert (sim.stats["born"] > 0) == born and (sim.stats["ruptured"] > 0) == ruptured
    # the events never restarted the method: one evaluation a step, the starting step's two
    assert sim.stats["evaluations"] == sim.stats["steps"] + 1


def test_newborns_step_with_euler_then_join_the_method():
    """A newborn has no last evaluation: its first step is ``p + h v`` from its own velocity."""
    sc = scene({"k_r": 1.0, "k_v": 0.0, "gravity": [0, 0, -1.0],
                "sources": [{"rate": 30.0, "box": [[20, 20, 20], [40, 40, 40]], "radius_mean": 0.5}]})
    sim = Simulator(sc, state=random_foam(40, seed=2), seed=4)
    sim.advance(0.2)
    born = sim.stats["born"]
    assert born > 0
    before = sim.state
    sim.advance(1 / 60)  # one step
    after = sim.state
    # far apart in the big source box, newborns fall freely at g / k_air from the first step on
    ids = set(before.ids.tolist()) & set(after.ids.tolist())
    for x in ids:
        i, j = int(np.where(before.ids == x)[0][0]), int(np.where(after.ids == x)[0][0])
        if before.positions[i, 2] > 19:  # born in the source box
            np.testing.assert_allclose(after.positions[j] - before.positions[i],
                                       [0, 0, -1.0 / 0.1 / 60], rtol=1e-9, atol=1e-12)


def test_reordering_carries_the_last_evaluation_over():
    """A large foam is reordered at its first step: the method does not start again."""
    from foamlab.sim.simulator import REORDER_MIN

    rng = np.random.default_rng(0)
    n = REORDER_MIN + 200
    st = random_foam(n, seed=5, box=24.0, rmin=0.6, rmax=0.9)
    # a scattered order, so that the first step reorders
    perm = rng.permutation(n)
    from foamlab import FoamState
    st = FoamState(st.positions[perm], st.radii[perm], ids=st.ids[perm])
    sim = Simulator(scene({"k_r": 1.0, "k_v": 1.0}), state=st)
    sim.advance(0.1)
    assert sim.stats["reorders"] >= 1
    assert sim.stats["evaluations"] == sim.stats["steps"] + 1
