"""A periodic scene's picture (render key ``periodic_view``, foamlab/geometry/tile.py): one box of the
periodic foam cut at its periodic faces, a block of boxes, or the wrapped spheres as they are.

Expectations from outside the renderer: the box's faces (nothing drawn beyond them), where a
bubble's image must be (the opposite face, slid by ``delta(t)`` across y under Lees-Edwards), the
films the periodic foam has across a face (the two bubbles' separating film, found by §5 rule 5),
the translation invariance of a block (the view one box along x is the same picture), the framing
(the box's corners in view), the preset's errors, and a scene without a box rendering bit for bit
as before the key existed (tests/render/data/nonperiodic.npz, rendered at commit c1d661a).
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.geometry.periodic import PeriodicBox
from foamlab.geometry.tile import periodic_tile
from foamlab.render import read_png_metadata, render, resolve, shading_points
from foamlab.render.camera import camera_array
from foamlab.render.params import validate_render
from foamlab.render.renderer import prepare
from foamlab.scene import Scene
from foamlab.state import FoamState

DATA = Path(__file__).parent / "data"
BOX = [[0.0, 0.0, 0.0], [4.0, 4.0, 4.0]]
FOAM_KEYS = {"k_r": 1.0, "k_a": 0.0, "k_v": 0.0, "k_air": 0.1}


def periodic_scene(axes=(True, True, True), shear_rate=0.0, box=BOX, objects=(), strain=0.0,
                   **render_section):
    per = {"box": box, "axes": list(axes), "shear_rate": shear_rate}
    if strain:
        per["strain"] = strain
    return Scene.from_dict({"foam": FOAM_KEYS, "objects": list(objects), "periodic": per,
                            "render": {"exposure": 0, **render_section}})


def random_foam(n=40, seed=4, box=BOX, radius=0.55, spill=0.0, time=0.0):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(box[0]) - spill, np.array(box[1]) + spill
    return FoamState(lo + rng.random((n, 3)) * (hi - lo), rng.uniform(0.8, 1.0, n) * radius, time=time)


def foam_points(scene, state, origin, direction, **params):
    """The film and border points of one ray: (kind, rule, spheres, position) tuples."""
    return [(p.kind, p.rule, p.spheres, p.position) for p in
            shading_points(scene, state, origin, direction, params=params or None)
            if p.kind in ("film", "separating_film", "plateau_border")]


# ------------------------------------------------------------------------------- the box's faces

def test_no_sphere_of_a_tile_reaches_beyond_the_box_on_a_periodic_axis():
    """Every flattened sphere that reaches over a periodic face carries that face as a clip plane
    (so it keeps only the inside), on every periodic axis and on no other; spheres whose centre
    lies beyond a face by their radius or more are not drawn at all."""
    axes = (True, False, True)
    sc = periodic_scene(axes)
    st = random_foam(spill=0.5)
    geo = prepare(sc, st, resolve(sc, st, width=8, height=6)).geometry
    lo, hi = np.array(BOX[0]), np.array(BOX[1])
    assert geo.count > st.count  # images were added
    reaching = 0
    for i in range(geo.count):
        c, r = geo.centers[i], geo.radii[i]
        planes = geo.clip_planes[geo.clip_start[i]:geo.clip_start[i + 1]]
        for a in range(3):
            e = np.eye(3)[a]
            has_lo = any(np.allclose(p, [*e, lo[a]]) for p in planes)
            has_hi = any(np.allclose(p, [*(-e), -hi[a]]) for p in planes)
            if axes[a]:
                assert lo[a] - r < c[a] < hi[a] + r
                assert has_lo == (c[a] - r < lo[a]) and has_hi == (c[a] + r > hi[a])
                reaching += has_lo + has_hi
            else:
                assert not has_lo and not has_hi
    assert reaching > 10


def test_rays_meet_the_tiles_foam_only_inside_the_box():
    """Rays across the whole scene from outside: every film or border point lies within the box
    on the periodic axes (to rounding). The wrapped spheres as they are (``off``) do stick out."""
    sc = periodic_scene()
    st = random_foam(spill=0.0)
    rng = np.random.default_rng(7)
    lo, hi = np.array(BOX[0]), np.array(BOX[1])
    worst = {"tile": 0.0, "off": 0.0}
    for _ in range(40):
        target = lo + rng.random(3) * (hi - lo)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        for view in worst:
            for _k, _r, _s, pos in foam_points(sc, st, target - 10 * d, d, periodic_view=view):
                worst[view] = max(worst[view], float(np.max(lo - pos)), float(np.max(pos - hi)))
    assert worst["tile"] < 1e-9
    assert worst["off"] > 0.1


def test_a_bubble_straddling_a_face_shows_on_both_sides_of_the_box():
    """A bubble reaching 0.6 over the face x = 4 is cut there, and its image (the copy one box
    along -x) fills the other side from x = 0; drawn as it is (``off``) there is nothing at x = 0.2
    and it sticks out at x = 4.2."""
    sc = periodic_scene(axes=(True, False, False))
    st = FoamState(np.array([[3.7, 2.0, 2.0]]), np.array([0.9]))
    down = [0.0, 0.0, -1.0]

    def hits(x, view):
        return foam_points(sc, st, [x, 2.0, 10.0], down, periodic_view=view)

    for x in (0.2, 3.8):  # both sides of the box: film in, film out, of bubble 0
        pts = hits(x, "tile")
        assert [(k, s) for k, _r, s, _p in pts] == [("film", (0,)), ("film", (0,))]
    assert hits(4.2, "tile") == []
    assert hits(0.2, "off") == [] and len(hits(4.2, "off")) == 2
    # the image is the bubble one box along -x: same height of the film points
    z_in = [p[3][2] for p in hits(0.2, "tile")]
    z_mirror = [p[3][2] for p in hits(3.2, "tile")]  # 0.5 from the centre, as 0.2 is from -0.3
    np.testing.assert_allclose(z_in, z_mirror, atol=1e-12)


def test_a_film_across_a_face_is_a_film():
    """Two bubbles that touch through the face x = 0/4 (centres 3.7 and 0.4, radii 0.9: their film
    at x = 4.05, i.e. 0.05): along x the tile shows bubble 0's cut face at x = 0, then the
    separating film between the two (rule 5, spheres 0 and 1) in the lens the cut left, bubble 1's
    far side, bubble 0's near side, and the cut face at x = 4. Drawn as they are (``off``) they are
    two separate bubbles: four outer films, two of them beyond the box."""
    sc = periodic_scene(axes=(True, False, False))
    st = FoamState(np.array([[3.7, 2.0, 2.0], [0.4, 2.0, 2.0]]), np.array([0.9, 0.9]))
    o, d = [-1.0, 2.0, 2.05], [1.0, 0.0, 0.0]
    tile = foam_points(sc, st, o, d)
    x = [p[3][0] for p in tile]
    assert tile[0][:3] == ("film", 3, (0,)) and x[0] == pytest.approx(0.0, abs=1e-9)
    assert tile[1][:3] == ("separating_film", 5, (0, 1)) and 0.0 < x[1] < 0.6  # the film: 0.05
    assert tile[2][:3] == ("film", 4, (1,)) and x[2] == pytest.approx(0.4 + 0.9, abs=1e-2)
    assert tile[3][:3] == ("film", 3, (0,)) and x[3] == pytest.approx(3.7 - 0.9, abs=1e-2)
    assert tile[-1][0] == "film" and x[-1] == pytest.approx(4.0, abs=1e-9)
    assert all(0.0 - 1e-9 <= v <= 4.0 + 1e-9 for v in x)
    off = foam_points(sc, st, o, d, periodic_view="off")
    assert [(k, s) for k, _r, s, _p in off] == [("film", (1,))] * 2 + [("film", (0,))] * 2
    assert min(p[3][0] for p in off) < -0.4 and max(p[3][0] for p in off) > 4.5


# ------------------------------------------------------------------------------------ blocks

def test_a_block_is_the_same_picture_one_box_along_x():
    """``tiles: [2, 1, 1]`` of a box periodic in x, seen straight down z by a camera far away
    (nearly parallel rays; its view one box wide): moved one box along x, the camera sees the
    block's second half exactly as it saw the first (the same pixels, the same jitter), but for
    the outermost pixel columns, whose rays see past the ends of the block by up to L/4000. With
    one box only (``tile``) the moved camera sees no foam."""
    box = [[0.0, 0.0, 0.0], [4.0, 3.0, 3.0]]
    sc = periodic_scene(axes=(True, False, False), box=box, width=32, height=24, samples=1,
                        periodic_view={"tiles": [2, 1, 1]})
    st = random_foam(n=30, box=box, radius=0.6)
    D = 4000.0
    fov = math.degrees(2 * math.atan(1.5 / D)) * 1.05  # the box's 3 in y (4 in x at 32x24) and a little

    def cam(x):
        return {"position": [x, 1.5, 1.5 + D], "look_at": [x, 1.5, 1.5], "up": [0, 1, 0], "fov": fov}

    first = render(sc, st, camera=cam(2.0))
    second = render(sc, st, camera=cam(6.0))
    assert first.std() > 0.02  # foam in view
    np.testing.assert_allclose(second[:, 1:-1], first[:, 1:-1], rtol=1e-9, atol=1e-12)
    lone = render(sc, st, camera=cam(6.0), params={"periodic_view": "tile"})
    assert lone[:, 1:-1].std() < 1e-6 * first.std() + 1e-12  # background only


@pytest.mark.parametrize("rate, strain, t", [(0.3, 0.0, 2.5), (0.0, 0.75, 0.0)])
def test_lees_edwards_block_slides_the_copy_one_box_up_by_the_offset(rate, strain, t):
    """Under shear (rate 0.3 at t = 2.5, or a static strain of 0.75: delta = 3.0 either way),
    ``tiles: [2, 2, 1]``: a vertical ray at (x, y) through the first box meets exactly what the ray
    at (x + delta, y + L_y) meets in the box above it (the same bubbles at the same heights): the
    copy one box up is the first slid by delta, with the images it needs across the seams."""
    sc = periodic_scene(axes=(True, True, True), shear_rate=rate, strain=strain,
                        periodic_view={"tiles": [2, 2, 1]})
    st = random_foam(n=40, time=t)
    delta = PeriodicBox.of(sc).offset(t)
    assert delta == pytest.approx(3.0)
    rng = np.random.default_rng(3)
    n_hits = 0
    for _ in range(12):
        x, y = rng.uniform(0.0, 4.0), rng.uniform(0.0, 4.0)
        low = foam_points(sc, st, [x, y, 10.0], [0, 0, -1])
        up = foam_points(sc, st, [x + delta, y + 4.0, 10.0], [0, 0, -1])
        assert [(k, r, s) for k, r, s, _p in low] == [(k, r, s) for k, r, s, _p in up]
        np.testing.assert_allclose([p[3][2] for p in low], [p[3][2] for p in up], atol=1e-9)
        n_hits += len(low)
    assert n_hits > 20


def test_a_block_holds_no_sphere_twice_and_each_bubble_once_per_box():
    """The block's spheres inside it: ``nx ny nz`` copies of each bubble (one in each box); with
    the images, no two spheres coincide (a duplicate would make §5's rules see a film of zero
    thickness)."""
    box = PeriodicBox.of(periodic_scene(shear_rate=0.2))
    st = random_foam(n=30, spill=0.3)
    tile = periodic_tile(box, st.positions, st.radii, 1.7, (2, 3, 1))
    inside = np.all((tile.positions >= tile.lo) & (tile.positions < tile.hi), axis=1)
    np.testing.assert_array_equal(np.bincount(tile.index[inside], minlength=30), np.full(30, 6))
    assert np.allclose(tile.hi - tile.lo, [8.0, 12.0, 4.0])
    from scipy.spatial import cKDTree

    assert not cKDTree(tile.positions).query_pairs(1e-9)


# ------------------------------------------------------------------------- framing and modes

def _corners_in_view(params, lo, hi):
    cam = camera_array(params.camera, params.width, params.height)
    pos, f, r, u, th, aspect = cam[:3], cam[3:6], cam[6:9], cam[9:12], cam[12], cam[13]
    for k in range(8):
        c = np.where([(k >> a) & 1 for a in range(3)], hi, lo) - pos
        z = c @ f
        assert z > 0
        assert abs(c @ r / z) <= th * aspect * (1 + 1e-9) and abs(c @ u / z) <= th * (1 + 1e-9)


@pytest.mark.parametrize("view, hi", [("tile", [4.0, 4.0, 4.0]), ({"tiles": [3, 2, 1]}, [12.0, 8.0, 4.0])])
def test_the_automatic_camera_frames_the_tile_or_block(view, hi):
    sc = periodic_scene(periodic_view=view)
    st = random_foam(n=10)
    p = resolve(sc, st, width=64, height=48)
    _corners_in_view(p, np.zeros(3), np.array(hi))
    assert np.allclose(p.camera["look_at"], np.array(hi) / 2)


def test_the_automatic_camera_frames_the_foam_on_axes_that_do_not_repeat():
    """Periodic in x and y between two walls in z: the box's x and y, the foam's z."""
    walls = [{"kind": "plane", "point": [0, 0, 1.0], "normal": [0, 0, 1]},
             {"kind": "plane", "point": [0, 0, 3.0], "normal": [0, 0, -1]}]
    sc = periodic_scene(axes=(True, True, False), objects=walls)
    st = FoamState(np.array([[1.0, 1.0, 1.5], [3.0, 2.0, 2.5]]), np.array([0.5, 0.5]))
    p = resolve(sc, st, width=64, height=48)
    np.testing.assert_allclose(p.camera["look_at"], [2.0, 2.0, 2.0])


@pytest.mark.parametrize("mode", ["paper", "path"])
def test_both_modes_render_a_periodic_tile(mode):
    sc = periodic_scene(mode=mode, denoise=False, width=32, height=24, samples=1)
    st = random_foam(n=20)
    img = render(sc, st)
    assert img.shape == (24, 32, 3) and np.all(np.isfinite(img)) and img.min() >= 0
    off = render(sc, st, params={"periodic_view": "off"})
    assert not np.array_equal(img, off)


def test_the_command_line_renders_a_periodic_preset(tmp_path):
    from foamlab.render.command import run

    preset = {"foam": {**FOAM_KEYS, "initial": {"count": 12, "box": BOX, "radius_mean": 0.5, "seed": 1}},
              "periodic": {"box": BOX, "axes": [True, True, False]},
              "objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}],
              "render": {"periodic_view": {"tiles": [2, 1, 1]}}}
    path = tmp_path / "periodic.json"
    path.write_text(json.dumps(preset))
    out = tmp_path / "p.png"
    assert run([str(path), "--out", str(out), "--width", "32", "--height", "24", "--quiet"]) == 0
    meta = read_png_metadata(out)
    assert meta["render"]["periodic_view"] == {"tiles": [2, 1, 1]}


# -------------------------------------------------------------------------------- validation

@pytest.mark.parametrize("value, path", [
    ("tiles", "render.periodic_view"),
    (True, "render.periodic_view"),
    ([2, 1, 1], "render.periodic_view"),
    ({"tiles": [2, 1]}, "render.periodic_view.tiles"),
    ({"tiles": [0, 1, 1]}, "render.periodic_view.tiles[0]"),
    ({"tiles": [1, 1.5, 1]}, "render.periodic_view.tiles[1]"),
    ({"tiles": [8, 8, 2]}, "render.periodic_view.tiles"),
    ({"tiles": [2, 1, 1], "gap": 1}, "render.periodic_view.gap"),
])
def test_bad_periodic_views_name_the_key_and_what_is_allowed(value, path):
    with pytest.raises(PresetError) as e:
        validate_render({"periodic_view": value}, "render")
    assert e.value.path == path
    assert ("tile" in str(e.value) and "off" in str(e.value)) or "integer" in str(e.value) \
        or "at most 64" in str(e.value) or "allowed" in str(e.value)
    with pytest.raises(PresetError, match=r"^render\.periodic_view"):
        periodic_scene(periodic_view=value)  # the preset is refused on loading


def test_tiles_must_be_one_on_axes_that_do_not_repeat_and_need_a_box():
    """Refused when the preset loads (Scene._check), and by the renderer for a scene whose render
    section was changed after loading."""
    with pytest.raises(PresetError, match=r"z is not a periodic axis") as e:
        periodic_scene(axes=(True, True, False), periodic_view={"tiles": [2, 2, 2]})
    assert e.value.path == "render.periodic_view.tiles[2]"
    with pytest.raises(PresetError, match="no 'periodic' key") as e:
        Scene.from_dict({"render": {"periodic_view": {"tiles": [2, 1, 1]}}})
    assert e.value.path == "render.periodic_view.tiles"
    st = random_foam(n=5)
    sc = periodic_scene(axes=(True, True, False))
    sc = sc.replace(render={**sc.render, "periodic_view": {"tiles": [2, 2, 2]}})  # not validated
    with pytest.raises(PresetError, match=r"z is not a periodic axis") as e:
        render(sc, st, width=8, height=6)
    plain = Scene.from_dict({}).replace(render={"periodic_view": {"tiles": [2, 1, 1]}})
    with pytest.raises(PresetError, match="no 'periodic' key") as e:
        render(plain, st, width=8, height=6)
    assert e.value.path == "render.periodic_view.tiles"
    assert validate_render({})["periodic_view"] == "tile"


# ---------------------------------------------------------------------- scenes without a box

def nonperiodic_foam():
    """36 bubbles on a jittered lattice, flattened on the floor (no random numbers)."""
    k = np.arange(36)
    ijk = np.stack([k % 4, (k // 4) % 3, k // 12], axis=1).astype(float)
    pos = 0.9 * ijk + 0.12 * np.sin(np.stack([1.3 * k, 2.1 * k + 1, 0.7 * k + 2], axis=1))
    pos[:, 2] += 0.45
    return FoamState(pos, 0.55 + 0.06 * np.sin(3.1 * k))


def nonperiodic_scene(mode, **extra):
    return Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                                         "color": [0.6, 0.55, 0.5]}],
                            "render": {"mode": mode, "width": 64, "height": 48, "samples": 1,
                                       "exposure": 0, "denoise": False, **extra}})


@pytest.mark.parametrize("mode", ["paper", "path"])
@pytest.mark.parametrize("view", [None, "tile", "off"])
def test_a_scene_without_a_box_renders_bit_for_bit_as_before(mode, view):
    """tests/render/data/nonperiodic.npz: these images (automatic camera, a floor, 36 bubbles)
    rendered by commit c1d661a, before ``periodic_view`` existed (path mode's with the path's own
    estimator, as then: ``film_next_event`` false)."""
    extra = {} if view is None else {"periodic_view": view}
    if mode == "path":
        extra["film_next_event"] = False
    img = render(nonperiodic_scene(mode, **extra), nonperiodic_foam())
    want = np.load(DATA / "nonperiodic.npz")[mode]
    assert want.std() > 0
    np.testing.assert_array_equal(img, want)


# ------------------------------------------------------------- the exact films and the reference

def test_the_exact_films_of_a_tile_are_one_box_of_the_periodic_foam():
    """``foam_films`` of a tile against the plain films of the 27 boxes around it (no periodicity,
    no cuts): per box, the periodic foam has the separating films with one or both bubbles in the
    middle box (weight 1/2 or 1), the outer films of the middle box's bubbles, and the Plateau
    borders weighted by their share of bubbles in the middle box. The tile's films, cut at its
    faces, hold exactly that; a periodic face makes no contact line."""
    from foamlab.geometry import foam_films

    sc = periodic_scene()
    st = random_foam(n=36, seed=11)
    tile = foam_films(st, sc)
    L = 4.0
    shifts = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)]) * L
    n = st.count
    big = FoamState(np.concatenate([st.positions + s for s in shifts]), np.tile(st.radii, 27))
    mid = np.zeros(27 * n, bool)
    mid[13 * n:14 * n] = True  # shift (0, 0, 0)
    ref = foam_films(big)
    w_film = mid[ref.pairs].sum(axis=1) / 2.0
    assert tile.film_area.sum() == pytest.approx(float(w_film @ ref.film_area), rel=1e-9)
    assert tile.outer_area.sum() == pytest.approx(float(ref.outer_area[mid].sum()), rel=1e-9)
    triple = sum(np.linalg.norm(seg[1] - seg[0]) * mid[list(key)].sum() / 3.0
                 for key, segs in ref.triple_segments.items() for seg in segs[:1])
    rim = sum(arc.length * mid[list(key)].sum() / 2.0 for key, arcs in ref.rims.items() for arc in arcs)
    assert tile.triple_length == pytest.approx(triple, rel=1e-9)
    assert tile.rim_length == pytest.approx(rim, rel=1e-9)
    assert tile.wall_length == 0.0 and tile.count > n and tile.index.max() == n - 1


def test_the_tiles_cut_faces_cover_the_foams_cross_section_of_each_face():
    """The cut faces (each bubble's part of a face) add up to the area of the union of the balls
    on the six faces (a 160 x 160 grid of points on each), and the film mesh the reference renders
    (reference.foam_mesh) stays in the box, cut faces included."""
    from foamlab import reference
    from foamlab.geometry import foam_films

    sc = periodic_scene()
    st = random_foam(n=36, seed=11)
    tile = foam_films(st, sc)
    u = (np.arange(160) + 0.5) / 160 * 4.0
    uu, vv = np.meshgrid(u, u)
    covered = 0.0
    for a in range(3):
        for x in (0.0, 4.0):
            pts = np.zeros((uu.size, 3))
            pts[:, a] = x
            pts[:, [b for b in range(3) if b != a]] = np.c_[uu.ravel(), vv.ravel()]
            d2 = ((pts[:, None, :] - tile.positions[None]) ** 2).sum(axis=2)
            covered += np.count_nonzero((d2 < tile.radii ** 2).any(axis=1)) * (4.0 / 160) ** 2
    assert covered > 10
    assert tile.cut_area.sum() == pytest.approx(covered, rel=0.02)
    p = resolve(sc, st, width=8, height=6)
    mesh = reference.foam_mesh(sc, st, p, resolution=24)
    kinds = np.asarray(mesh.face_attributes["kind"])
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[kinds != 2].ravel()]  # outer and films
    assert v.min() > -0.01 and v.max() < 4.01
    off = foam_films(st, sc, periodic_view="off")
    assert off.count == st.count and not off.cut_area.any()
