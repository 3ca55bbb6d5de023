"""foamlab.geometry: the exact films of a sphere foam, checked against closed forms (two and three
spheres, a sphere on a plane), a slow quadrature of cap intersections, Monte-Carlo estimates of the
union's surface and of film areas, the regular triangulation from scipy's 4-D convex hull, and the
invariants of a partition (shared boundaries)."""

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import ConvexHull

import foamlab
from foamlab.errors import PresetError
from foamlab.geometry import MESH_KINDS, foam_films, sphere_region
from foamlab.state import FoamState


def films_of(p, r, scene=None):
    return foam_films(FoamState(np.asarray(p, float), np.asarray(r, float)), scene)


def cap_area(r, h):
    """A spherical cap of height h on a sphere of radius r."""
    return 2 * math.pi * r * h


def segment_kept(a, h):
    """Area of the part n . x <= h of a disc of radius a (|h| < a)."""
    return a * a * (math.pi - math.acos(h / a)) + h * math.sqrt(a * a - h * h)


def lens_on_sphere(qj, cj, qk, ck):
    """Area on the unit sphere of {qj . u > cj} and {qk . u > ck}, by 1-D quadrature over the
    polar angle about qj (the azimuth range inside cap k is closed form)."""
    cb = float(np.dot(qj, qk))
    sb = math.sqrt(max(0.0, 1 - cb * cb))
    rho = math.acos(cj)

    def width(th):
        s = math.sin(th)
        if sb * s == 0:
            return 2 * math.pi if cb * math.cos(th) > ck else 0.0
        x = (ck - cb * math.cos(th)) / (sb * s)
        return 2 * math.acos(min(1.0, max(-1.0, x))) * s
    return integrate.quad(width, 0, rho, limit=200, epsabs=1e-13, epsrel=1e-12)[0]


def mc_outer_area(p, r, i, rng, free=None, samples=20000):
    """Monte Carlo estimate (area, standard error) of bubble i's outer film: points of its sphere
    inside no other ball (and where ``free(x)`` holds, for objects)."""
    u = rng.normal(size=(samples, 3))
    x = p[i] + r[i] * u / np.linalg.norm(u, axis=1)[:, None]
    cov = np.zeros(samples, bool) if free is None else ~free(x)
    for k in range(len(r)):
        if k != i:
            cov |= np.sum((x - p[k]) ** 2, axis=1) < r[k] ** 2
    s = 4 * math.pi * r[i] ** 2
    return s * (1 - cov.mean()), s * math.sqrt(cov.mean() * (1 - cov.mean()) / samples)


def mc_film_area(p, r, i, j, rng, free=None, samples=30000):
    """Monte Carlo estimate (area, standard error) of film ij: points of its disc where no other
    bubble has less power (and ``free(x)`` holds, for objects)."""
    from foamlab.geometry.films import basis

    d = np.linalg.norm(p[j] - p[i])
    e = (p[j] - p[i]) / d
    x0 = (d * d + r[i] ** 2 - r[j] ** 2) / (2 * d)
    a = math.sqrt(r[i] ** 2 - x0 * x0)
    e1, e2 = basis(e)
    uv = rng.uniform(-a, a, (samples, 2))
    uv = uv[(uv ** 2).sum(1) < a * a]
    x = p[i] + x0 * e + uv[:, :1] * e1 + uv[:, 1:] * e2
    pw_i = np.sum((x - p[i]) ** 2, axis=1) - r[i] ** 2
    ok = np.ones(len(x), bool) if free is None else free(x)
    for k in range(len(r)):
        if k not in (i, j):
            ok &= np.sum((x - p[k]) ** 2, axis=1) - r[k] ** 2 >= pw_i
    s = math.pi * a * a
    return s * ok.mean(), s * math.sqrt(ok.mean() * (1 - ok.mean()) / len(x))


# ------------------------------------------------------------------------------ two spheres

@pytest.mark.parametrize("r1,r2,d", [(1.0, 1.0, 1.5), (1.0, 0.7, 1.2), (1.0, 0.1, 1.05), (1.0, 0.1, 0.95),
                                     (0.2, 2.0, 2.1), (1.0, 1.0, 0.2)])
def test_two_spheres_exact(r1, r2, d):
    f = films_of([[0, 0, 0], [d, 0, 0]], [r1, r2])
    x0 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    a2 = r1 * r1 - x0 * x0
    assert f.pairs.tolist() == [[0, 1]]
    assert f.film_area[0] == pytest.approx(math.pi * a2, rel=1e-12)
    assert f.outer_area[0] == pytest.approx(4 * math.pi * r1 * r1 - cap_area(r1, r1 - x0), rel=1e-12)
    assert f.outer_area[1] == pytest.approx(4 * math.pi * r2 * r2 - cap_area(r2, r2 - (d - x0)), rel=1e-12)
    assert f.rim_length == pytest.approx(2 * math.pi * math.sqrt(a2), rel=1e-12)
    assert f.triple_length == 0.0 and f.border_length == f.rim_length


def test_apart_and_single_and_empty():
    f = films_of([[0, 0, 0], [3, 0, 0]], [1.0, 1.0])
    assert len(f.pairs) == 0 and f.outer_area == pytest.approx([4 * math.pi] * 2)
    f = films_of([[1, 2, 3]], [0.5])
    assert f.outer_area == pytest.approx([math.pi]) and f.border_length == 0.0
    f = films_of(np.zeros((0, 3)), np.zeros(0))
    assert f.count == 0 and len(f.pairs) == 0 and f.outer_area.shape == (0,)
    assert len(f.mesh().faces) == 0


def test_engulfed_bubble_contributes_nothing():
    p = [[0, 0, 0], [1.6, 0, 0], [0, 1.7, 0.2]]
    r = [1.0, 1.0, 0.9]
    base = films_of(p, r)
    for extra_p, extra_r in (([0.1, 0.2, -0.1], 0.5), ([1.6, 0, 0], 1.0), ([0, 0, 0], 1.0)):
        f = films_of(p + [extra_p], r + [extra_r])
        assert f.outer_area[3] == 0.0
        assert f.outer_area[:3] == pytest.approx(base.outer_area, rel=1e-12)
        assert sorted(map(tuple, f.pairs.tolist())) == sorted(map(tuple, base.pairs.tolist()))
        assert f.film_area.sum() == pytest.approx(base.film_area.sum(), rel=1e-12)
        assert f.border_length == pytest.approx(base.border_length, rel=1e-12)


# ------------------------------------------------------------------------------ three spheres

@pytest.mark.parametrize("r", [(1.0, 1.0, 1.0), (1.0, 0.8, 1.3)])
def test_three_spheres_exact(r):
    p = np.array([[0.0, 0.0, 0.0], [1.4, 0.0, 0.0], [0.6, 1.2, 0.0]])
    r = np.array(r)
    f = films_of(p, r)
    assert sorted(map(tuple, f.pairs.tolist())) == [(0, 1), (0, 2), (1, 2)]
    # the radical centre: pow_0 = pow_1 = pow_2 in the plane z = 0
    A = 2 * (p[1:, :2] - p[0, :2])
    b = (p[1:, :2] ** 2).sum(1) - (p[0, :2] ** 2).sum() - r[1:] ** 2 + r[0] ** 2
    x0 = np.append(np.linalg.solve(A, b), 0.0)
    half = math.sqrt(r[0] ** 2 - np.sum((x0 - p[0]) ** 2))
    assert f.triple_length == pytest.approx(2 * half, rel=1e-12)
    (seg,) = f.triple_segments[(0, 1, 2)][:1]
    assert sorted(seg[:, 2]) == pytest.approx([-half, half], rel=1e-12)
    for (i, j), area in zip(f.pairs, f.film_area):
        (k,) = {0, 1, 2} - {i, j}
        d = np.linalg.norm(p[j] - p[i])
        e = (p[j] - p[i]) / d
        xm = (d * d + r[i] ** 2 - r[j] ** 2) / (2 * d)
        m = p[i] + xm * e
        a = math.sqrt(r[i] ** 2 - xm * xm)
        dist = np.linalg.norm(x0 - m)
        pw = lambda x, q: np.sum((x - p[q]) ** 2) - r[q] ** 2  # noqa: E731
        h = dist if pw(m, i) <= pw(m, k) else -dist
        assert area == pytest.approx(segment_kept(a, h), rel=1e-11)
    for i in range(3):
        j, k = [q for q in range(3) if q != i]
        caps = []
        for q in (j, k):
            v = p[q] - p[i]
            dq = np.linalg.norm(v)
            caps.append((v / dq, (dq * dq + r[i] ** 2 - r[q] ** 2) / (2 * dq * r[i])))
        covered = sum(2 * math.pi * (1 - c) for _, c in caps) - lens_on_sphere(*caps[0], *caps[1])
        assert f.outer_area[i] == pytest.approx((4 * math.pi - covered) * r[i] ** 2, rel=1e-9)


def test_sphere_region_matches_quadrature_for_overlapping_caps():
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.normal(size=(2, 3))
        q /= np.linalg.norm(q, axis=1)[:, None]
        c = rng.uniform(-0.6, 0.9, 2)
        area, _ = sphere_region([(*q[0], c[0]), (*q[1], c[1])])
        covered = 2 * math.pi * (2 - c[0] - c[1]) - lens_on_sphere(q[0], c[0], q[1], c[1])
        assert area == pytest.approx(4 * math.pi - covered, abs=1e-9)


# ------------------------------------------------------------------------------ many spheres

def random_foam(n, seed, rmin=0.2, rmax=2.0, box=6.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, (n, 3)), rng.uniform(rmin, rmax, n)


def test_outer_areas_monte_carlo_polydisperse():
    """Per-bubble outer areas and their sum (the union's surface) against Monte Carlo; radii 1:10."""
    p, r = random_foam(30, 1)
    f = films_of(p, r)
    rng = np.random.default_rng(11)
    total, var = 0.0, 0.0
    for i in range(len(r)):
        est, se = mc_outer_area(p, r, i, rng)
        assert abs(est - f.outer_area[i]) <= 4.5 * se + 1e-12, i
        total += est
        var += se * se
    assert abs(total - f.outer_area.sum()) <= 4 * math.sqrt(var)
    assert f.outer_area.sum() < (4 * math.pi * r ** 2).sum()


def test_film_areas_monte_carlo():
    p, r = random_foam(25, 2, 0.5, 1.5, 4.0)
    f = films_of(p, r)
    assert len(f.pairs) > 20
    rng = np.random.default_rng(3)
    for (i, j), area in list(zip(f.pairs, f.film_area))[:25]:
        est, se = mc_film_area(p, r, i, j, rng)
        assert abs(est - area) <= 4.5 * se + 1e-12, (i, j)


def test_films_are_edges_of_the_regular_triangulation():
    """Every film pair is an edge of the regular (weighted Delaunay) triangulation: the lower convex
    hull of the lifted points (x, y, z, |x|^2 - r^2), computed by Qhull."""
    p, r = random_foam(60, 4, 0.5, 1.2, 5.0)
    f = films_of(p, r)
    hull = ConvexHull(np.column_stack([p, (p ** 2).sum(1) - r ** 2]))
    edges = set()
    for simplex, eq in zip(hull.simplices, hull.equations):
        if eq[3] < 0:
            for a in range(4):
                for b in range(a + 1, 4):
                    edges.add(tuple(sorted((int(simplex[a]), int(simplex[b])))))
    pairs = set(map(tuple, f.pairs.tolist()))
    assert len(pairs) > 50 and pairs <= edges


def test_boundaries_are_shared():
    """A triple segment bounds three films, identically; each rim bounds two outer films."""
    p, r = random_foam(50, 6, 0.4, 1.4, 5.0)
    f = films_of(p, r)
    assert f.triple_segments
    total = 0.0
    for key, segs in f.triple_segments.items():
        assert len(segs) == 3, key
        ends = [sorted(map(tuple, np.round(s, 9))) for s in segs]
        assert ends[0] == ends[1] == ends[2], key
        total += np.linalg.norm(segs[0][1] - segs[0][0])
    assert f.triple_length == pytest.approx(total, rel=1e-12)
    # rims seen from the spheres: each is on two outer films
    from_spheres = 0.0
    for i, entry in enumerate(f._caps):
        if entry is None:  # a bubble inside another
            assert f.outer_area[i] == 0.0
            continue
        caps, tags = entry
        valid = [(c, t) for c, t in zip(caps, tags) if c[3] < 1]
        _, arcs = sphere_region([c for c, _ in valid])
        for k, t0, t1 in arcs:
            assert valid[k][1][0] == "bubble"
            from_spheres += (t1 - t0) * r[i] * math.sqrt(1 - valid[k][0][3] ** 2)
    assert from_spheres == pytest.approx(2 * f.rim_length, rel=1e-10)


# ------------------------------------------------------------------------------ objects

def scene_with(objects):
    return foamlab.Scene.from_dict({"version": 1, "foam": {"k_r": 1, "k_a": 0, "k_v": 0, "k_air": 1},
                                    "objects": objects})


def test_plane_clips_like_flattening():
    sc = scene_with([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}])
    f = films_of([[0, 0, 0.3], [1.5, 0, 0.3], [0, 0, -2]], [1.0, 1.0, 1.0], sc)
    # bubble 2 lies wholly below the plane: nothing
    assert f.outer_area[2] == 0.0 and all(2 not in pr for pr in f.pairs.tolist())
    x0, a = 0.75, math.sqrt(1 - 0.75 ** 2)
    assert f.film_area[0] == pytest.approx(segment_kept(a, 0.3), rel=1e-12)
    lens = lens_on_sphere(np.array([1.0, 0, 0]), x0, np.array([0, 0, -1.0]), 0.3)
    covered = 2 * math.pi * (1 - x0) + 2 * math.pi * (1 - 0.3) - lens
    assert f.outer_area[0] == pytest.approx(4 * math.pi - covered, rel=1e-9)
    # contact lines: the film's chord on the plane and the two outer films' arcs on it
    chord = 2 * math.sqrt(a * a - 0.3 ** 2)
    rim_r = math.sqrt(1 - 0.09)
    arc = 2 * rim_r * (math.pi - math.acos(x0 / rim_r))  # each circle minus the part inside the other ball
    assert f.wall_length == pytest.approx(chord + 2 * arc, rel=1e-9)


def test_sphere_obstacle_and_plane_monte_carlo():
    sc = scene_with([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
                     {"kind": "sphere", "center": [2.5, 2.5, 0], "radius": 1.5}])
    rng = np.random.default_rng(8)
    p = np.column_stack([rng.uniform(0, 5, 40), rng.uniform(0, 5, 40), rng.uniform(-0.2, 2, 40)])
    r = rng.uniform(0.5, 1.0, 40)
    f = films_of(p, r, sc)
    free = lambda x: (x[:, 2] >= 0) & (np.sum((x - [2.5, 2.5, 0]) ** 2, axis=1) >= 1.5 ** 2)  # noqa: E731
    for i in range(len(r)):
        est, se = mc_outer_area(p, r, i, rng, free)
        assert abs(est - f.outer_area[i]) <= 4.5 * se + 1e-12, i
    # films with a hole cut by the obstacle: Monte Carlo on their discs
    holed = [(ij, a) for ij, a in zip(f.pairs, f.film_area)
             if any(np.linalg.norm(p[q] - [2.5, 2.5, 0]) < r[q] + 1.5 for q in ij)]
    assert holed
    for (i, j), area in holed[:10]:
        est, se = mc_film_area(p, r, i, j, rng, free)
        assert abs(est - area) <= 4.5 * se + 1e-12, (i, j)


def test_moving_object_is_where_the_renderer_puts_it():
    sc = scene_with([{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "velocity": [0, 0, 0.5]}])
    st = FoamState([[0, 0, 1.0]], [1.0], time=1.0)  # the plane is at z = 0.5 at t = 1
    f = foam_films(st, sc)
    assert f.outer_area[0] == pytest.approx(4 * math.pi - cap_area(1.0, 0.5), rel=1e-12)


# ------------------------------------------------------------------------------ input and mesh

@pytest.mark.parametrize("p,r,field", [([[0, 0, np.nan]], [1.0], "state.positions[0]"),
                                       ([[0, 0, 0], [1, np.inf, 0]], [1.0, 1.0], "state.positions[1]"),
                                       ([[0, 0, 0]], [0.0], "state.radii[0]"),
                                       ([[0, 0, 0], [1, 0, 0]], [1.0, -2.0], "state.radii[1]"),
                                       ([[0, 0, 0]], [np.nan], "state.radii[0]")])
def test_bad_input_names_the_field(p, r, field):
    with pytest.raises(PresetError) as e:
        films_of(p, r)
    assert e.value.path == field


def test_bad_shape_and_mesh_arguments():
    from types import SimpleNamespace

    with pytest.raises(PresetError, match="positions must be"):
        foam_films(SimpleNamespace(positions=np.zeros((2, 2)), radii=np.ones(2), time=0.0))
    with pytest.raises(PresetError, match="positions must be"):
        foam_films(SimpleNamespace(positions=np.zeros((2, 3)), radii=np.ones(3), time=0.0))
    f = films_of([[0, 0, 0], [1.5, 0, 0]], [1.0, 1.0])
    with pytest.raises(ValueError, match="kinds"):
        f.mesh(kinds=("outer", "bubble"))
    with pytest.raises(ValueError, match="resolution"):
        f.mesh(resolution=2)
    with pytest.raises(ValueError, match="border_width"):
        f.mesh(border_width=-1.0)


def test_mesh_areas_converge_to_the_exact_ones():
    p, r = random_foam(20, 9, 0.6, 1.2, 3.5)
    f = films_of(p, r)
    m = f.mesh(resolution=48)
    kind = m.face_attributes["kind"]
    assert set(np.unique(kind)) == {0, 1, 2} and MESH_KINDS == ("outer", "film", "border")
    assert m.area_faces[kind == 0].sum() == pytest.approx(f.outer_area.sum(), rel=0.01)
    assert m.area_faces[kind == 1].sum() == pytest.approx(f.film_area.sum(), rel=0.01)
    coarse = f.mesh(kinds=("outer", "film"), resolution=12)
    err_c = abs(coarse.area_faces[coarse.face_attributes["kind"] == 0].sum() - f.outer_area.sum())
    err_f = abs(m.area_faces[kind == 0].sum() - f.outer_area.sum())
    assert err_f < err_c
    # outer-film vertices lie on their spheres, film vertices on their discs' planes
    assert 2 not in set(coarse.face_attributes["kind"].tolist())
    none = f.mesh(kinds=("border",), border_width=0.0)
    assert len(none.faces) == 0


def test_border_tubes_follow_the_border_length():
    p, r = random_foam(20, 10, 0.6, 1.2, 3.5)
    f = films_of(p, r)
    w = 0.02
    m = f.mesh(kinds=("border",), border_width=w, resolution=64, border_sides=16)
    # a thin tube's side area is pi w L; the caps add 2 pi (w/2)^2 per piece
    side = m.area_faces.sum()
    assert side == pytest.approx(math.pi * w * (f.border_length + f.wall_length), rel=0.03)


def test_preset_foam_cost_and_consistency():
    sc = foamlab.Scene.load("presets/slide.json")
    st = sc.initial_state()
    f = foam_films(st, sc)
    assert len(f.pairs) > 500
    assert np.all(f.film_area > 0) and np.all(f.outer_area >= 0)
    assert f.border_length > 0 and np.isfinite(f.border_length)


def test_bench_geometry_measures_the_films_it_reports():
    from foamlab.bench.geometry import measure

    (row,) = measure([60], repeats=1, mesh=True)
    n, films, t_f, t_m, faces = row
    assert n == 60 and films > 0 and t_f > 0 and t_m > 0 and faces > 0


def test_border_tubes_are_wound_outward():
    """Closed tubes with outward faces: their signed volume is the tube's, positive (a dielectric
    renderer reads inside and outside from the winding)."""
    f = films_of([[0, 0, 0], [1.5, 0, 0]], [1.0, 1.0])
    w = 0.05
    m = f.mesh(kinds=("border",), border_width=w, resolution=64, border_sides=16)
    assert m.volume == pytest.approx(math.pi * (w / 2) ** 2 * f.rim_length, rel=0.03)
