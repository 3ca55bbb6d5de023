"""Tests of the numpy reference of the §4 model (foamlab/sim/reference.py) against expectations
derived outside the code: analytic equilibria, linear algebra facts and physical conservation laws
(docs/model.md)."""

import math

import msgspec
import numpy as np
import pytest
from scipy.optimize import brentq

from foamlab.scene import Scene
from foamlab.sim import reference as ref


def make_scene(objects=(), **foam):
    base = dict(k_r=1.0, k_a=0.0, k_v=1.0, k_air=0.1, gravity=(0.0, 0.0, 0.0))
    base.update(foam)
    return Scene.from_dict({"foam": base, "objects": list(objects)})


def without_attraction(objects):
    """The objects with their own k_a removed (so that they take the foam's k_a = 0)."""
    return [{k: v for k, v in o.items() if k != "k_a"} for o in objects]


def random_foam(n=200, seed=1, box=6.0):
    """A polydisperse random foam in [0, box]^3 (radii 0.3 .. 0.9)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, (n, 3)), rng.uniform(0.3, 0.9, n), rng.permutation(n) * 3 + 5


OBJECTS = [
    {"kind": "box", "min": [0.2, 0.2, 0.2], "max": [5.8, 5.8, 5.8], "k_of": 0.7},
    {"kind": "sphere", "center": [3, 3, 3], "radius": 1.0, "k_of": 2.0, "k_r": 1.5, "k_a": 0.1},
    {"kind": "plane", "point": [0, 0, 1.0], "normal": [0.2, 0.1, 1.0], "k_of": 0.3,
     "velocity": [0.1, 0.0, 0.05]},
]


# ------------------------------------------------------------------------------------ contacts

def test_contacts_match_brute_force():
    p, r, _ = random_foam(150)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    want = np.argwhere(np.triu(d < r[:, None] + r[None], k=1))
    got = ref.contacts(p, r)
    assert got.dtype.kind == "i" and got.shape == want.shape
    np.testing.assert_array_equal(got, want)  # np.argwhere is row-major sorted
    assert len(ref.contacts(p[:1], r[:1])) == 0


# ---------------------------------------------------------------------------- two-bubble cases

@pytest.mark.parametrize("k_a", [0.1, 0.3, 1.0])
def test_two_bubbles_reach_the_analytic_equilibrium(k_a):
    """k_r (1 - d/2r) = k_a (d - r)/r  =>  d = r (k_r + k_a) / (k_r/2 + k_a)  (docs/model.md)."""
    r, k_r = 1.3, 1.0
    scene = make_scene(k_r=k_r, k_a=k_a)
    want = r * (k_r + k_a) / (k_r / 2 + k_a)
    radii = np.array([r, r])

    def force(d):
        return ref.evaluate(scene, [[0, 0, 0], [d, 0, 0]], radii).F_ra[1, 0]

    assert brentq(force, 1.01 * r, 1.99 * r, xtol=1e-13) == pytest.approx(want, rel=1e-10)

    p = np.array([[0.0, 0, 0], [1.9 * r, 0.01, 0]])  # start far from it, slightly off-axis
    for _ in range(3000):
        p = ref.step(scene, p, radii, None, 0.0, 0.05)
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(want, rel=1e-6)


def test_lone_bubble_under_gravity_moves_at_terminal_velocity():
    g = (0.02, -0.03, -0.1)
    for k_v in (0.0, 1.0):
        scene = make_scene(k_v=k_v, k_air=0.25, gravity=g)
        e = ref.evaluate(scene, [[0, 0, 0]], [1.0])
        np.testing.assert_allclose(e.velocities[0], np.array(g) / 0.25, rtol=1e-12)
        np.testing.assert_allclose(ref.velocities_cg(scene, [[0, 0, 0]], [1.0])[0],
                                   np.array(g) / 0.25, rtol=1e-10)
        assert e.n_nb[0] == 0 and e.n_obj[0] == 0


@pytest.mark.parametrize("k_r,weight", [(1.0, 0.1), (2.0, 0.5)])
def test_bubble_resting_on_a_plane_pushes_in_until_repulsion_balances_gravity(k_r, weight):
    """k_a = 0: at rest k_r (1 - s/r) = |F_g . n|, so s = r (1 - |F_g . n| / k_r)."""
    r = 0.8
    scene = make_scene([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}],
                       k_r=k_r, gravity=(0.0, 0.0, -weight))
    p = np.array([[0.0, 0.0, 0.99 * r]])
    for _ in range(2000):
        p = ref.step(scene, p, [r], None, 0.0, 0.05)
    assert p[0, 2] == pytest.approx(r * (1 - weight / k_r), rel=1e-9)
    v = ref.evaluate(scene, p, [r]).velocities
    np.testing.assert_allclose(v, 0.0, atol=1e-10)


def test_bubble_on_a_tilted_plane_slides_with_friction_and_air_drag():
    """Normal balance as above; along the plane v = F_g,t / (k_of + k_air) (§4.2 eq. 1, §4.3)."""
    r, weight, k_of, k_air = 1.0, 0.2, 0.6, 0.1
    n = np.array([0.0, math.sin(0.3), math.cos(0.3)])
    n_list = [float(x) for x in n]
    Fg = np.array([0.0, 0.0, -weight])
    scene = make_scene([{"kind": "plane", "point": [0, 0, 0], "normal": n_list, "k_of": k_of}],
                       gravity=(0.0, 0.0, -weight), k_air=k_air)
    p = np.array([[0.0, 0.0, 0.9]])
    for _ in range(1000):
        p = ref.step(scene, p, [r], None, 0.0, 0.05)
    assert p[0] @ n == pytest.approx(r * (1 - abs(Fg @ n)), rel=1e-9)
    v = ref.evaluate(scene, p, [r]).velocities[0]
    np.testing.assert_allclose(v, (Fg - (Fg @ n) * n) / (k_of + k_air), atol=1e-10)


def test_moving_objects_sit_at_preset_plus_velocity_times_time_and_drag_bubbles():
    w = np.array([0.3, -0.2, 0.1])
    k_of, k_air, t = 0.5, 0.1, 2.0
    scene = make_scene([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "k_of": k_of,
                         "velocity": [0.3, -0.2, 0.1]}], k_v=0.0, k_air=k_air)
    # plane at z = w_z t = 0.2; a bubble at z = 0.7, r = 1 has s = 0.5
    oc = ref.object_contacts(scene, [[1.0, 2.0, 0.7]], [1.0], time=t)
    assert oc.s[0] == pytest.approx(0.5) and list(oc.normal[0]) == [0, 0, 1]
    e = ref.evaluate(scene, [[1.0, 2.0, 0.7]], [1.0], time=t)
    np.testing.assert_allclose(e.g[0], k_of * w)
    want = (np.array([0, 0, 0.5]) + k_of * w) / (k_of + k_air)  # F^or = 1 * (1 - 0.5) n
    np.testing.assert_allclose(e.velocities[0], want, rtol=1e-12)

    sph = make_scene([{"kind": "sphere", "center": [0, 0, 0], "radius": 1.0,
                       "velocity": [1.0, 0, 0]}])
    oc = ref.object_contacts(sph, [[3.0, 0.0, 1.0]], [1.0], time=3.0)  # centre now at (3, 0, 0)
    assert oc.s[0] == pytest.approx(0.0, abs=1e-15) and oc.normal[0] == pytest.approx([0, 0, 1])


def test_bubble_at_a_sphere_centre_is_pushed_along_plus_z():
    scene = make_scene([{"kind": "sphere", "center": [1, 2, 3], "radius": 0.5}])
    e = ref.evaluate(scene, [[1, 2, 3]], [1.0])
    np.testing.assert_allclose(e.F_ra[0], [0, 0, 1.5])  # k_r (1 - s/r), s = -0.5


def test_object_coefficients_default_to_the_foams():
    scene = make_scene([{"kind": "box", "min": [0, 0, 0], "max": [10, 10, 10]},
                        {"kind": "plane", "point": [0, 0, 9], "normal": [0, 0, -1],
                         "k_r": 3.0, "k_a": 0.0}], k_r=2.0, k_a=0.4)
    oc = ref.object_contacts(scene, [[5, 5, 0.5], [5, 5, 9.5]], [1.0, 1.0])
    # bubble 0 touches the box floor; bubble 1 touches the box ceiling and the plane
    assert list(oc.bubble) == [0, 1, 1]
    np.testing.assert_allclose(oc.k_r, [2.0, 2.0, 3.0])
    np.testing.assert_allclose(oc.k_a, [0.4, 0.4, 0.0])
    e = ref.evaluate(scene, [[5, 5, 0.5], [5, 5, 9.5]], [1.0, 1.0])
    # bubble 0: F^or = 2 (1 - 0.5) = 1, F^oa = -0.4 * 1/1 * (1 - 1)/1 = 0
    np.testing.assert_allclose(e.F_ra[0], [0, 0, 1.0])
    # bubble 1: ceiling s = 0.5 (n = -z), plane s = -0.5 (n = -z), c^o_nb = 1/2:
    # 2 (0.5) + 0.4/2 * 0 = 1 ; 3 (1.5) - 0 = 4.5 -> total -5.5 z
    np.testing.assert_allclose(e.F_ra[1], [0, 0, -5.5])


# ------------------------------------------------------------------------ the velocity system

@pytest.fixture(scope="module")
def polydisperse():
    p, r, ids = random_foam(200)
    scene = make_scene(OBJECTS, k_r=1.0, k_a=0.3, k_v=0.8, k_air=0.05, gravity=(0, 0, -0.1))
    return scene, p, r, ids, ref.evaluate(scene, p, r, ids, time=1.5)


def test_velocity_matrix_is_symmetric_positive_definite(polydisperse):
    _, _, _, _, e = polydisperse
    A = e.A.toarray()
    assert e.n_nb.sum() > 400 and e.n_obj.sum() > 20  # a real test: many contacts of both kinds
    np.testing.assert_array_equal(A, A.T)
    assert np.linalg.eigvalsh(A).min() > 0
    # A = k_v L + diag(max(n, 1) (kof + k_air))
    np.testing.assert_allclose(A.sum(axis=1), np.maximum(e.n_nb, 1) * (e.kof + 0.05), rtol=1e-12)
    np.testing.assert_allclose(np.diag(A), 0.8 * e.n_nb + np.maximum(e.n_nb, 1) * (e.kof + 0.05))


def test_velocities_solve_the_system_and_the_unscaled_balance(polydisperse):
    scene, p, r, ids, e = polydisperse
    np.testing.assert_allclose(e.A @ e.velocities, e.rhs, atol=1e-10)
    np.testing.assert_allclose(e.rhs, np.maximum(e.n_nb, 1)[:, None] * e.b)
    # the §4.4 force balance row by row, written out independently of A:
    v, k_v, k_air = e.velocities, 0.8, 0.05
    mean_nb = np.zeros_like(v)
    for i, j in e.pairs:
        mean_nb[i] += v[j]
        mean_nb[j] += v[i]
    has = e.n_nb > 0
    mean_nb[has] /= e.n_nb[has, None]
    total = e.b - (k_v * has + e.kof + k_air)[:, None] * v + k_v * mean_nb
    np.testing.assert_allclose(total, 0.0, atol=1e-10)
    np.testing.assert_allclose(e.b, e.F_ra + e.g + np.array([0, 0, -0.1]))
    # CG agrees with the direct solve
    v_cg = ref.velocities_cg(scene, p, r, ids, time=1.5, rtol=1e-10)
    np.testing.assert_allclose(v_cg, v, atol=1e-7)


def test_k_v_zero_gives_explicit_velocities(polydisperse):
    scene, p, r, ids, _ = polydisperse
    s0 = scene.replace(foam=msgspec.structs.replace(scene.foam, k_v=0.0))
    e = ref.evaluate(s0, p, r, ids, time=1.5)
    np.testing.assert_allclose(e.velocities, e.b / (e.kof + 0.05)[:, None], rtol=1e-14)
    np.testing.assert_allclose(ref.velocities_cg(s0, p, r, ids, time=1.5), e.velocities)


# ------------------------------------------------------------------------ forces and energy

def test_negative_energy_gradient_is_the_repulsion():
    p, r, ids = random_foam(60, seed=4, box=4.0)
    scene = make_scene(without_attraction(OBJECTS), k_a=0.0, k_r=1.3)
    t = 0.7
    F = ref.evaluate(scene, p, r, ids, time=t).F_ra
    h = 1e-6
    grad = np.zeros_like(p)
    for i in range(len(p)):
        for a in range(3):
            q = p.copy()
            q[i, a] += h
            up = ref.potential_energy(scene, q, r, time=t)
            q[i, a] -= 2 * h
            grad[i, a] = (up - ref.potential_energy(scene, q, r, time=t)) / (2 * h)
    assert np.abs(F).max() > 0.5
    np.testing.assert_allclose(-grad, F, atol=1e-6)


def test_energy_falls_at_the_dissipation_rate_with_k_v_zero():
    """k_v = 0, k_a = 0, static objects, no gravity: dU/dt = -sum |F_i|^2 / (kof_i + k_air)."""
    p, r, ids = random_foam(80, seed=5, box=4.0)
    scene = make_scene(without_attraction(OBJECTS[:2]), k_v=0.0, k_a=0.0, k_air=0.2)
    e = ref.evaluate(scene, p, r, ids)
    rate = -np.sum(np.sum(e.F_ra ** 2, axis=1) / (e.kof + 0.2))
    h = 1e-7
    dU = (ref.potential_energy(scene, p + h * e.velocities, r)
          - ref.potential_energy(scene, p - h * e.velocities, r)) / (2 * h)
    assert rate < -1.0
    assert dU == pytest.approx(rate, rel=1e-5)


def test_coincident_centres_give_finite_antisymmetric_forces():
    for k_a in (0.0, 0.5):
        scene = make_scene(k_a=k_a)
        p = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [1.5, 2.0, 3.0]])
        r = np.array([1.0, 0.7, 0.6])
        ids = np.array([17, 4, 9])
        e = ref.evaluate(scene, p, r, ids)
        assert np.isfinite(e.F_ra).all() and np.isfinite(e.velocities).all()
        np.testing.assert_allclose(e.F_ra.sum(axis=0), 0.0, atol=1e-12)
        # the pair (0, 1) alone: direction from docs/model.md, written out here
        two = ref.evaluate(scene, p[:2], r[:2], ids[:2])
        a, b = 4, 17
        phi = 2 * math.pi * ((0.6180339887 * (a * 7919 + b)) % 1.0)
        ct = 2 * ((0.7548776662 * (a + b * 104729)) % 1.0) - 1
        st = math.sqrt(1 - ct * ct)
        e_ab = np.array([st * math.cos(phi), st * math.sin(phi), ct])
        u01 = -e_ab  # s = -1 because id_0 = 17 > id_1 = 4
        # |F| = k_r (1 - 0) - k_a c_nb c_dist, c_nb = 1, c_dist = (0 - 1)/0.7
        size = 1.0 + k_a / 0.7
        np.testing.assert_allclose(two.F_ra[0], size * u01, rtol=1e-12)
        np.testing.assert_allclose(two.F_ra[1], -size * u01, rtol=1e-12)
        # swapping the ids flips it
        flipped = ref.evaluate(scene, p[:2], r[:2], ids[:2][::-1])
        np.testing.assert_allclose(flipped.F_ra, -two.F_ra, rtol=1e-12)


@pytest.mark.parametrize("k_a", [0.0, 0.3])
def test_pairwise_bubble_forces_sum_to_zero(k_a):
    """Newton's third law for §4.1 (c_nb and c_dist are symmetric in i, j)."""
    p, r, ids = random_foam(300, seed=7)
    scene = make_scene(k_a=k_a, k_v=1.0, gravity=(0, 0, -1))
    e = ref.evaluate(scene, p, r, ids)
    assert np.abs(e.F_ra).sum() > 50
    np.testing.assert_allclose(e.F_ra.sum(axis=0), 0.0, atol=1e-10)


def test_attraction_uses_neighbour_counts():
    """Three equal bubbles in a row: the middle one has two neighbours (§4.1's c_nb)."""
    r, k_a = 1.0, 0.4
    scene = make_scene(k_r=1.0, k_a=k_a)
    d = 1.6
    e = ref.evaluate(scene, [[0, 0, 0], [d, 0, 0], [2 * d, 0, 0]], [r, r, r])
    np.testing.assert_array_equal(e.n_nb, [1, 2, 1])
    c_nb = (1 / 1 + 1 / 2) / 2
    f = 1.0 * (1 - d / 2) - k_a * c_nb * (d - r) / r  # along u_01 = -x on bubble 0
    np.testing.assert_allclose(e.F_ra[0], [-f, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(e.F_ra[1], [0, 0, 0], atol=1e-15)


def test_step_rejects_unknown_solver():
    with pytest.raises(ValueError):
        ref.step(make_scene(), [[0, 0, 0]], [1.0], solver="magic")


def test_object_attraction_counts_bubble_and_object_neighbours():
    """F^oa = -k_a c^o_nb (2s - r)/r n with c^o_nb = 1/(|NB_i| + |NO_i|) (docs/model.md)."""
    k_a = 0.4
    scene = make_scene([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}], k_a=k_a)
    # bubble 0 touches the floor (s = 0.7) and bubble 1 (to its side, along x)
    e = ref.evaluate(scene, [[0, 0, 0.7], [1.5, 0, 3.0]], [1.0, 2.0])
    assert list(e.n_nb) == [1, 1] and list(e.n_obj) == [1, 0]
    d = math.hypot(1.5, 2.3)
    u01 = np.array([-1.5, 0, -2.3]) / d
    pair = (1 - d / 3) - k_a * 1.0 * (d - 2.0) / 1.0
    want = pair * u01 + np.array([0, 0, (1 - 0.7) - k_a / 2 * (1.4 - 1)])
    np.testing.assert_allclose(e.F_ra[0], want, rtol=1e-12)


def test_friction_is_the_mean_over_touched_surfaces():
    """kof_i = mean k_of,k and g_i = mean k_of,k w_k over NO_i (§4.2 eq. 1)."""
    w1, w2 = [0.2, 0.0, 0.0], [0.0, 0.4, -0.1]
    scene = make_scene([
        {"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "k_of": 0.5, "velocity": w1},
        {"kind": "plane", "point": [0, 0, 0], "normal": [1, 0, 0], "k_of": 1.5, "velocity": w2},
    ], k_v=0.0)
    e = ref.evaluate(scene, [[0.5, 5, 0.5], [0.5, 9, 5]], [1.0, 1.0])
    np.testing.assert_allclose(e.kof, [1.0, 1.5])
    np.testing.assert_allclose(e.g[0], (0.5 * np.array(w1) + 1.5 * np.array(w2)) / 2)
    np.testing.assert_allclose(e.g[1], 1.5 * np.array(w2))
    np.testing.assert_allclose(e.velocities[0], (e.F_ra[0] + e.g[0]) / 1.1)
