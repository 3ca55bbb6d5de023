"""Periodic boxes and Lees-Edwards boundaries (docs/model.md "Periodic boxes").

Expectations from outside the kernels: the analytic repulsion of one pair, the brute-force
nearest-image reference (foamlab/sim/reference.py ``periodic_contacts``, 27 images a pair), the
repulsion energy's gradient flow, and the invariances a periodic space must have (which image of a
bubble the arrays hold does not matter; a translation of the whole foam changes nothing).
"""

import numpy as np
import pytest

from foamlab import FoamState, PresetError, Scene, Simulator
from foamlab.geometry.periodic import PeriodicBox
from foamlab.sim import reference
from foamlab.sim.neighbours import NeighbourList

TIGHT = {"level": "accurate", "solver": "cg", "solver_tol": 1e-12, "cg_max_iter": 5000}
BOX = [[0.0, 0.0, 0.0], [9.0, 8.0, 10.0]]


def periodic_scene(foam=None, axes=(True, True, True), shear_rate=0.0, objects=(), box=BOX,
                   accuracy=TIGHT):
    return Scene.from_dict({
        "foam": {"k_r": 1.0, "k_a": 0.0, "k_v": 0.0, "k_air": 0.1, **(foam or {})},
        "objects": list(objects), "accuracy": accuracy,
        "periodic": {"box": box, "axes": list(axes), "shear_rate": shear_rate}})


def packing(n=220, seed=3, box=BOX, spill=1.0):
    """Random centres in (and a little beyond) the box: the simulator must not care which image
    it is handed."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(box[0]) - spill, np.array(box[1]) + spill
    pos = lo + rng.random((n, 3)) * (hi - lo)
    return FoamState(pos, rng.uniform(0.8, 1.2, n), ids=rng.permutation(n) * 2 + 5)


def test_a_pair_across_the_boundary_feels_the_force_of_the_same_pair_inside():
    """Two bubbles 1.5 apart through the x faces of the box push each other apart exactly as two
    bubbles 1.5 apart in the middle do: ``k_r (1 - d/R)`` along the line between them (§4.1)."""
    sc = periodic_scene({"k_r": 2.0}, axes=(True, False, False))
    across = FoamState(np.array([[0.5, 4.0, 5.0], [8.0, 4.0, 5.0]]), np.array([1.0, 1.0]))
    inside = FoamState(np.array([[5.25, 4.0, 5.0], [3.75, 4.0, 5.0]]), np.array([1.0, 1.0]))
    b_across = Simulator(sc, state=across).evaluate()["b"]
    b_inside = Simulator(sc, state=inside).evaluate()["b"]
    expected = 2.0 * (1.0 - 1.5 / 2.0)
    np.testing.assert_allclose(b_across, [[expected, 0, 0], [-expected, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(b_inside, b_across, atol=1e-12)
    # and without the periodic x they do not touch at all
    plain = Scene.from_dict({"foam": {"k_r": 2.0, "k_v": 0.0, "k_air": 0.1}})
    np.testing.assert_allclose(Simulator(plain, state=across).evaluate()["b"], 0.0)


@pytest.mark.parametrize("axes, shear, walls", [
    ((True, True, True), 0.0, False),
    ((True, True, False), 0.0, True),
    ((False, True, False), 0.0, False),
    ((True, True, True), 0.4, False),
    ((True, True, False), 0.25, True),
])
@pytest.mark.parametrize("k_a, k_v", [(0.0, 0.0), (0.3, 1.0), (0.0, 2.0)])
def test_periodic_foam_matches_the_brute_force_reference(axes, shear, walls, k_a, k_v):
    """Contacts, the right-hand side and the velocities of a periodic foam against the reference's
    brute-force nearest images (and its own Lees-Edwards terms), after some motion so that
    bubbles have crossed faces."""
    objects = [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
               {"kind": "plane", "point": [0, 0, 10], "normal": [0, 0, -1], "velocity": [0.3, 0, 0]}
               ] if walls else []
    sc = periodic_scene({"k_a": k_a, "k_v": k_v, "gravity": [0.01, 0.0, -0.02]}, axes, shear, objects)
    foam = packing()
    if walls:
        foam = FoamState(np.c_[foam.positions[:, :2], np.clip(foam.positions[:, 2], 0.5, 9.5)],
                         foam.radii, ids=foam.ids)
    sim = Simulator(sc, state=foam)
    sim.advance(0.2)
    st = sim.state
    got = sim.evaluate()
    ref = reference.evaluate(sc, st.positions, st.radii, st.ids, st.time)
    np.testing.assert_array_equal(got["n_nb"], ref.n_nb)
    np.testing.assert_allclose(got["b"], ref.b, rtol=1e-10, atol=1e-12)
    scale = np.abs(ref.velocities).max()
    np.testing.assert_allclose(got["velocities"], ref.velocities, rtol=0, atol=1e-8 * scale)
    assert sim.potential_energy() == pytest.approx(
        reference.potential_energy(sc, st.positions, st.radii, st.time), rel=1e-12)


def test_positions_are_reported_wrapped_into_the_box():
    sc = periodic_scene({"k_v": 1.0}, shear_rate=0.5, accuracy="draft")
    sim = Simulator(sc, state=packing(spill=3.0))
    for _ in range(3):
        st = sim.advance(0.5)
        lo, hi = np.array(BOX[0]), np.array(BOX[1])
        assert np.all(st.positions >= lo) and np.all(st.positions < hi)


def test_which_image_the_arrays_hold_does_not_matter():
    """Moving some bubbles by whole boxes (under shear: one box up in y also slides them by the
    images' offset in x, and their velocity gains gamma L_y) changes no reported quantity."""
    sc = periodic_scene({"k_v": 1.5, "k_a": 0.2}, shear_rate=0.3)
    foam = packing(seed=8, spill=0.0)
    t = 0.7
    box = PeriodicBox.of(sc)
    L = box.length
    moved = foam.positions.copy()
    pick = np.arange(0, len(moved), 3)
    moved[pick] += [L[0], 0.0, -L[2]]
    up = np.arange(1, len(moved), 5)
    moved[up] += [box.offset(t), L[1], 0.0]
    a = Simulator(sc, state=FoamState(foam.positions, foam.radii, ids=foam.ids, time=t)).evaluate()
    b = Simulator(sc, state=FoamState(moved, foam.radii, ids=foam.ids, time=t)).evaluate()
    np.testing.assert_array_equal(a["n_nb"], b["n_nb"])
    np.testing.assert_allclose(b["b"], a["b"], atol=1e-10)
    np.testing.assert_allclose(b["velocities"], a["velocities"], atol=1e-8)


def test_translating_the_whole_periodic_foam_changes_nothing():
    sc = periodic_scene({"k_v": 1.0, "k_a": 0.3})
    foam = packing(seed=11)
    shifted = FoamState(foam.positions + [3.3, -2.1, 7.7], foam.radii, ids=foam.ids)
    a = Simulator(sc, state=foam).evaluate()
    b = Simulator(sc, state=shifted).evaluate()
    np.testing.assert_allclose(b["b"], a["b"], atol=1e-10)
    np.testing.assert_allclose(b["velocities"], a["velocities"], atol=1e-8)


def test_lees_edwards_at_zero_rate_is_plain_periodic_and_tends_to_it():
    """At shear rate 0 the sliding boundaries are the plain periodic box; at small rates the
    trajectory differs from it in proportion to the rate (a smooth perturbation, without
    viscosity: with it, |NB_i| jumps when a contact forms, and a contact that forms one
    evaluation earlier in one run than in the other is a difference of its own)."""
    foam = packing(seed=5)
    runs = {}
    for rate in (None, 0.0, 1e-4, 2e-4):
        d = {"box": BOX}
        if rate is not None:
            d["shear_rate"] = rate
        sc = Scene.from_dict({"foam": {"k_r": 1.0, "k_v": 0.0, "k_air": 0.1}, "periodic": d,
                              "accuracy": {**TIGHT, "integrator": "heun", "dt": 0.01}})
        sim = Simulator(sc, state=foam)
        sim.advance(0.5)
        runs[rate] = sim.state.positions
    np.testing.assert_array_equal(runs[0.0], runs[None])
    box = PeriodicBox.of(sc)
    e1 = np.abs(box.min_image(runs[1e-4] - runs[None], 0.0)).max()
    e2 = np.abs(box.min_image(runs[2e-4] - runs[None], 0.0)).max()
    assert 0 < e1 < 1e-3
    assert e2 / e1 == pytest.approx(2.0, rel=0.05)


def test_steady_shear_gives_the_imposed_velocity_profile():
    """Under Lees-Edwards shear at rate gamma the foam's x velocity grows with y at gamma on
    average (the images' slide drives it; nothing else does)."""
    rate = 0.2
    sc = periodic_scene({"k_v": 1.0}, shear_rate=rate, accuracy="draft")
    sim = Simulator(sc, state=packing(400, seed=2, spill=0.0))
    sim.advance(3.0)
    st = sim.state
    slope = np.polyfit(st.positions[:, 1], st.velocities[:, 0], 1)[0]
    assert slope == pytest.approx(rate, rel=0.15)


def test_energy_flows_down_its_gradient_in_a_periodic_box():
    """k_v = 0, k_a = 0, no gravity: dU/dt = -sum |F_i|^2 / k_air (docs/model.md "Energy"), each
    force a sum over nearest images."""
    sc = periodic_scene({"k_r": 1.5, "k_air": 0.2}, accuracy={"level": "accurate", "integrator": "rk45",
                                                                "tol": 1e-9})
    sim = Simulator(sc, state=packing(seed=1))
    sim.advance(0.05)
    F = sim.evaluate()["b"]
    u0 = sim.potential_energy()
    h = 1e-4
    sim.advance(h)
    rate = (sim.potential_energy() - u0) / h
    assert rate == pytest.approx(-np.sum(F * F) / 0.2, rel=2e-3)
    e = [sim.potential_energy()]
    for _ in range(10):
        sim.advance(0.05)
        e.append(sim.potential_energy())
    assert np.all(np.diff(e) < 0)


def test_periodic_neighbour_list_holds_every_pair_within_reach():
    """Against the brute-force nearest images: every pair closer than r_i + r_j + skin is listed,
    from both sides in a full list and once in a half list, and no pair twice."""
    box = PeriodicBox(tuple(BOX[0]), tuple(BOX[1]), (True, True, False), 0.3)
    foam = packing(300, seed=4)
    skin = 0.3
    for half in (False, True):
        nl = NeighbourList(skin, half=half, box=box)
        nl.build(foam.positions, foam.radii, t=1.3)
        listed = set()
        for i in range(len(foam.radii)):
            row = nl.index[nl.start[i]:nl.start[i + 1]]
            assert len(set(row.tolist())) == len(row)
            assert i not in row
            listed |= {(min(i, j), max(i, j)) for j in row.tolist()}
        count = len(nl.index)
        assert count == (len(listed) if half else 2 * len(listed))
        grown = foam.radii + skin / 2  # r_i + r_j + skin = (r_i + s/2) + (r_j + s/2)
        pairs, _, _ = reference.periodic_contacts(box, foam.positions, grown, 1.3)
        assert {tuple(p) for p in pairs.tolist()} <= listed


def test_the_same_seed_gives_the_same_periodic_foam():
    sc = Scene.from_dict({"foam": {"k_r": 1.0, "k_v": 1.0, "k_air": 0.1, "rupture_rate": 0.05,
                                   "sources": [{"rate": 20, "box": [[1, 1, 1], [8, 7, 9]],
                                                "radius_mean": 0.9}]},
                          "periodic": {"box": BOX, "shear_rate": 0.2}, "accuracy": "draft"})
    a = Simulator(sc, seed=4, state=packing(seed=6)).advance(1.0)
    b = Simulator(sc, seed=4, state=packing(seed=6)).advance(1.0)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.ids, b.ids)


def test_virial_stress_against_the_pair_forces():
    """The elastic stress of a small sheared periodic foam against a direct sum over the
    reference's pairs: sigma = -(1/V) sum (p_i - p_j) (x) F_ij."""
    sc = periodic_scene({"k_v": 1.0, "k_a": 0.25}, shear_rate=0.1, accuracy="draft")
    sim = Simulator(sc, state=packing(260, seed=9, spill=0.0))
    sim.advance(1.0)
    st = sim.state
    got = sim.stress()
    ev = reference.evaluate(sc, st.positions, st.radii, st.ids, st.time)
    pairs, delta, _ = reference.periodic_contacts(PeriodicBox.of(sc), st.positions, st.radii, st.time)
    i, j = pairs.T
    d = np.linalg.norm(delta, axis=1)
    R = st.radii[i] + st.radii[j]
    c_nb = 0.5 * (1.0 / ev.n_nb[i] + 1.0 / ev.n_nb[j])
    f = (1.0 - d / R) - 0.25 * c_nb * (d - np.maximum(st.radii[i], st.radii[j])) \
        / np.minimum(st.radii[i], st.radii[j])
    sigma = -np.einsum("pa,pb->ab", delta, (f / d)[:, None] * delta) / np.prod(np.subtract(*BOX[::-1]))
    np.testing.assert_allclose(got["sigma"], sigma, rtol=1e-10, atol=1e-14)
    assert got["contacts"] == len(pairs)
    assert got["pressure"] == pytest.approx(-np.trace(sigma) / 3)
    np.testing.assert_allclose(got["sigma"], got["sigma"].T, atol=1e-14)  # central forces


def test_a_box_too_small_for_its_bubbles_is_refused():
    sc = periodic_scene(box=[[0, 0, 0], [3.0, 10, 10]], accuracy="draft")
    foam = FoamState(np.array([[1.0, 2, 2], [2.0, 5, 5]]), np.array([1.0, 1.0]))
    with pytest.raises(PresetError, match=r"periodic\.box.*along x"):
        Simulator(sc, state=foam).advance(0.1)


@pytest.mark.parametrize("periodic, objects, path", [
    ({"box": BOX, "axes": [False, False, False]}, [], "periodic.axes"),
    ({"box": BOX, "axes": [True, False, True], "shear_rate": 1.0}, [], "periodic.shear_rate"),
    ({"box": [[0, 0, 0], [1, -1, 1]]}, [], "periodic.box"),
    ({"box": BOX, "wrap": True}, [], "periodic.wrap"),
    ({"box": BOX}, [{"kind": "sphere", "center": [1, 1, 1], "radius": 1}], "objects[0].kind"),
    ({"box": BOX, "axes": [True, True, False]}, [{"kind": "plane", "normal": [0, 1, 1]}],
     "objects[0].normal"),
    ({"axes": [True, True, True]}, [], "periodic.box"),
])
def test_bad_periodic_settings_name_the_field(periodic, objects, path):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"periodic": periodic, "objects": objects})
    assert e.value.path == path, str(e.value)


def test_a_static_strain_slides_the_images_by_strain_times_the_height():
    """``strain`` offsets the image one box up by ``strain L_y`` in x: a pair facing each other
    across the y faces at x 4.0 and 4.0 - strain L_y touches head-on (the force along y only), and
    a strain of L_x / L_y is no strain at all."""
    box = [[0.0, 0.0, 0.0], [8.0, 8.0, 8.0]]
    foam = FoamState(np.array([[4.0, 7.6, 4.0], [4.0 - 0.25 * 8.0, 0.4, 4.0]]), np.array([0.5, 0.5]))

    def b(strain):
        sc = Scene.from_dict({"foam": {"k_r": 1.0, "k_v": 0.0, "k_air": 0.1},
                              "periodic": {"box": box, "strain": strain}})
        return Simulator(sc, state=foam).evaluate()["b"]

    head_on = b(0.25)  # the image of bubble 2 one box up sits at (4.0, 8.4, 4.0): 0.8 above bubble 1
    np.testing.assert_allclose(head_on, [[0, -(1 - 0.8), 0], [0, 1 - 0.8, 0]], atol=1e-12)
    np.testing.assert_allclose(b(0.0), 0.0)  # 2.0 apart along x as well: no contact
    np.testing.assert_allclose(b(1.0 + 0.25), head_on, atol=1e-12)  # a whole L_x more: the same
