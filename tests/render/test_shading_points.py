"""§5 shading points for hand-built sphere configurations (rules as in docs/render.md)."""

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import shading_points
from .conftest import make_scene, make_state

W = 0.3  # plateau_width used below
P = {"plateau_width": W}


def kinds(pts):
    return [p.kind for p in pts]


def rules(pts):
    return [p.rule for p in pts]


def test_figure6_two_overlapping_spheres():
    """Figure 6: film, separating film, film (then the environment)."""
    st = make_state([[0, 0, 0], [1.5, 0, 0]], [1.0, 1.0])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "separating_film", "film", "background"]
    assert rules(pts)[:3] == [3, 5, 4]
    film_in, sep, film_out = pts[:3]
    assert film_in.t == pytest.approx(4.0) and film_out.t == pytest.approx(7.5)
    # averaged position: entry into sphere 1 (x = 0.5) and exit from sphere 0 (x = 1)
    np.testing.assert_allclose(sep.position, [0.75, 0, 0], atol=1e-12)
    assert sep.t == pytest.approx(5.75)
    # both normals turned towards the ray before averaging: (-1,0,0), not a cancelled zero
    np.testing.assert_allclose(sep.normal, [-1, 0, 0], atol=1e-12)
    assert sep.spheres == (0, 1)
    np.testing.assert_allclose(film_in.normal, [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(film_out.normal, [1, 0, 0], atol=1e-12)


def test_separating_film_normal_is_average_of_oriented_normals():
    """Off-axis ray: the averaged normal is the normalised mean of the two facing normals."""
    st = make_state([[0, 0, 0], [1.2, 0, 0]], [1.0, 0.7])
    y = 0.3
    pts = shading_points(make_scene(), st, [-5, y, 0], [1, 0, 0], params=P)
    assert kinds(pts)[:3] == ["film", "separating_film", "film"]
    x_in2 = 1.2 - np.sqrt(0.7**2 - y**2)  # entry into the small sphere
    x_out1 = np.sqrt(1 - y**2)  # exit from the first
    sep = pts[1]
    np.testing.assert_allclose(sep.position, [(x_in2 + x_out1) / 2, y, 0], atol=1e-12)
    n_a = np.array([x_in2 - 1.2, y, 0]) / 0.7  # outward at the entry, faces the ray already
    n_b = -np.array([x_out1, y, 0])  # outward at the exit, turned to face the ray
    m = (n_a + n_b) / np.linalg.norm(n_a + n_b)
    np.testing.assert_allclose(sep.normal, m, atol=1e-12)


@pytest.mark.parametrize("gap", [0.1, 0.29])
def test_gap_narrower_than_plateau_width_is_a_plateau_border(gap):
    """Rule 1: entering from free space less than w after the last exit; rule 4's look-ahead
    drops the film where the ray left the first sphere just before the gap."""
    st = make_state([[0, 0, 0], [2 + gap, 0, 0]], [1.0, 1.0])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "plateau_border", "film", "background"]
    assert rules(pts)[:3] == [3, 1, 4]
    pb = pts[1]
    assert pb.t == pytest.approx(5 + 1 + gap)
    assert pb.spheres == (0, 1)
    assert abs(np.linalg.norm(pb.direction) - 1) < 1e-12


@pytest.mark.parametrize("gap", [0.31, 1.0])
def test_gap_wider_than_plateau_width_gives_films(gap):
    st = make_state([[0, 0, 0], [2 + gap, 0, 0]], [1.0, 1.0])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "film", "film", "film", "background"]
    assert rules(pts)[:4] == [3, 4, 3, 4]
    assert [p.t for p in pts[:4]] == pytest.approx([4, 6, 6 + gap, 8 + gap])


def test_leaving_into_free_space_just_before_a_gap_shades_nothing_there():
    """Three spheres in a row: the second gap is narrow, the first wide. The exit before the narrow
    gap is not a film (look-ahead), the exit before the wide one is."""
    st = make_state([[0, 0, 0], [2.5, 0, 0], [4.6, 0, 0]], [1.0, 1.0, 1.0])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "film", "film", "plateau_border", "film", "background"]
    assert rules(pts)[:5] == [3, 4, 3, 1, 4]
    assert [p.t for p in pts[:5]] == pytest.approx([4, 6, 6.5, 8.6, 10.6])


def test_ray_through_common_part_of_three_spheres():
    """Rule 2 at the exit from the first-entered sphere while in exactly three; then rule 5 for
    the remaining two; then the film leaving."""
    rho = 0.5
    cs = [[0.1 * k, rho * np.cos(2 * np.pi * k / 3), rho * np.sin(2 * np.pi * k / 3)] for k in range(3)]
    st = make_state(cs, [1.0, 1.0, 1.0])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "plateau_border", "separating_film", "film", "background"]
    assert rules(pts)[:4] == [3, 2, 5, 4]
    h = np.sqrt(1 - rho**2)
    film, pb, sep, out = pts[:4]
    assert film.t == pytest.approx(5 - h)
    assert pb.t == pytest.approx(5 + h)  # the exit from sphere 0, entered first
    assert pb.spheres == (0, 1, 2)
    # principal direction: perpendicular to the three films (c_i - c_j): the centres' plane normal
    c = np.array(cs)
    nrm = np.cross(c[1] - c[0], c[2] - c[0])
    nrm /= np.linalg.norm(nrm)
    assert abs(abs(pb.direction @ nrm) - 1) < 1e-9
    # separating film of spheres 1 and 2: entry into sphere 2 and exit from sphere 1
    assert sep.t == pytest.approx(((5 - h + 0.2) + (5 + h + 0.1)) / 2)
    assert sep.spheres == (1, 2)
    assert out.t == pytest.approx(5 + h + 0.2)


def test_inside_three_but_leaving_a_later_sphere_shades_nothing():
    """In three spheres, leaving one that was not entered first: no shading point."""
    st = make_state([[0, 0, 0], [0.5, 0, 0], [0.6, 0, 0]], [2.0, 1.0, 0.3])
    pts = shading_points(make_scene(), st, [-5, 0, 0], [1, 0, 0], params=P)
    # enter 0 (film), enter 1, enter 2, exit 2 (3 inside, not first: nothing), exit 1 (2 inside,
    # not first: nothing), exit 0 (film)
    assert kinds(pts) == ["film", "film", "background"]
    assert [p.t for p in pts[:2]] == pytest.approx([3, 7])


def test_camera_inside_the_foam():
    """The camera at the centre of sphere 0 of Figure 6: it is inside it, the separating film and
    the leaving film remain."""
    st = make_state([[0, 0, 0], [1.5, 0, 0]], [1.0, 1.0])
    pts = shading_points(make_scene(), st, [0, 0, 0], [1, 0, 0], params=P)
    assert kinds(pts) == ["separating_film", "film", "background"]
    assert pts[0].t == pytest.approx(0.75)
    assert pts[1].t == pytest.approx(2.5)


def test_sphere_flattened_by_a_plane_shows_a_flat_face():
    """§4.6: a wall x >= 0 (hidden) cuts the sphere centred at x = 0.5: the ray enters through the
    flat face at x = 0 with the wall's outward normal (-1, 0, 0)."""
    wall = {"kind": "plane", "point": [0, 0, 0], "normal": [1, 0, 0], "appearance": "hidden"}
    st = make_state([[0.5, 0, 0]], [1.0])
    pts = shading_points(make_scene([wall]), st, [-5, 0.3, 0.1], [1, 0, 0], params=P)
    assert kinds(pts) == ["film", "film", "background"]
    np.testing.assert_allclose(pts[0].position, [0, 0.3, 0.1], atol=1e-12)
    np.testing.assert_allclose(pts[0].normal, [-1, 0, 0], atol=1e-12)
    assert pts[1].t == pytest.approx(5 + 0.5 + np.sqrt(1 - 0.1))
    # without the wall the ray would enter the round sphere before x = 0
    pts_round = shading_points(make_scene(), st, [-5, 0.3, 0.1], [1, 0, 0], params=P)
    assert pts_round[0].position[0] < -0.4
    # a ray in the cut-off part (x < 0) misses the bubble
    miss = shading_points(make_scene([wall]), st, [-0.2, -5, 0], [0, 1, 0], params=P)
    assert kinds(miss) == ["background"]


def test_sphere_flattened_by_an_obstacle_tangent_plane():
    """A bubble pressed onto a sphere obstacle is cut by the obstacle's tangent plane."""
    obst = {"kind": "sphere", "center": [0, 0, 0], "radius": 2.0, "appearance": "hidden"}
    st = make_state([[0, 0, 2.6]], [1.0])
    pts = shading_points(make_scene([obst]), st, [0, 0, 10], [0, 0, -1], params=P)
    assert kinds(pts) == ["film", "film", "background"]
    assert pts[1].position[2] == pytest.approx(2.0)  # the flat face on the tangent plane z = 2
    np.testing.assert_allclose(pts[1].normal, [0, 0, -1], atol=1e-12)


def test_opaque_object_ends_the_ray_and_glass_pane_is_an_object_point():
    floor = {"kind": "plane", "point": [0, 0, -3], "normal": [0, 0, 1]}
    glass = {"kind": "box", "min": [-4, -4, -4], "max": [4, 4, 4], "appearance": "glass"}
    st = make_state([[0, 0, 0]], [1.0])
    pts = shading_points(make_scene([floor]), st, [0, 0, 10], [0, 0, -1], params=P)
    assert kinds(pts) == ["film", "film", "object"]
    assert pts[-1].rule == 7 and pts[-1].t == pytest.approx(13) and pts[-1].alpha == 1
    pts = shading_points(make_scene([glass]), st, [0, 0, 10], [0, 0, -1], params=P)
    assert kinds(pts) == ["object", "film", "film", "object", "background"]
    assert [p.rule for p in pts] == [6, 3, 4, 6, 8]
    assert [p.t for p in pts[:4]] == pytest.approx([6, 9, 11, 14])


def test_shading_points_rejects_bad_rays():
    st = make_state([[0, 0, 0]], [1.0])
    with pytest.raises(PresetError, match="direction"):
        shading_points(make_scene(), st, [0, 0, 5], [0, 0, 0])
    with pytest.raises(PresetError, match="origin"):
        shading_points(make_scene(), st, [0, np.nan, 5], [0, 0, 1])
