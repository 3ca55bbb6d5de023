"""The Mitsuba reference (foamlab/reference.py): camera, environment, Lambert and thin-film radiometry
against foamlab's renderer and closed forms; the foam mesh; the command line; the missing extra."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from foamlab import reference
from foamlab.errors import PresetError
from foamlab.render import read_png_metadata, render, resolve
from foamlab.render.camera import camera_array
from foamlab.render.shading import film_reflectance
from foamlab.scene import Scene
from foamlab.state import FoamState

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
NO_FOAM = FoamState(np.zeros((0, 3)), np.zeros(0))
BLACK = {"kind": "constant", "color": [0.0, 0.0, 0.0]}
WHITE = {"kind": "constant", "color": [1.0, 1.0, 1.0]}


@pytest.fixture(scope="module")
def mi():
    return pytest.importorskip("mitsuba", reason="the reference extra (pip install -e '.[reference]') "
                                                 "is not installed")


def scene(objects=(), **render_section):
    """These tests compare radiance (foamlab's, Mitsuba's, the formulas'): the linear image,
    exposure 0, unless a test says otherwise."""
    return Scene.from_dict({"objects": list(objects), "render": {"exposure": 0, **render_section}})


def mitsuba_fresnel(cos_i, n):
    """Mitsuba's thindielectric reflectance: 2R/(1+R) of the polarisation-averaged R."""
    c = abs(cos_i)
    ct = math.sqrt(1 - (1 - c * c) / (n * n))
    rs = ((c - n * ct) / (c + n * ct)) ** 2
    rp = ((n * c - ct) / (n * c + ct)) ** 2
    r = 0.5 * (rs + rp)
    return 2 * r / (1 + r)


def sheet(half=100.0):
    """A stand-in foam mesh: one square film in the plane z = 0."""
    import trimesh

    v = half * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    m = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    m.face_attributes["kind"] = np.array([1, 1])
    return m


# ------------------------------------------------------------------------------------ camera

def test_objects_land_on_the_same_pixels(mi):
    """Three lit spheres under an oblique camera (tilted up, 4:3): their centroids agree to a tenth of
    a pixel, and their Lambert radiance (one directional light along the view) agrees."""
    cam = {"position": [4.0, -6.0, 3.0], "look_at": [0.0, 0.0, 0.5], "up": [0.2, 0.0, 1.0], "fov": 30.0}
    centres = np.array([[0.0, 0.0, 0.5], [0.9, 0.3, 1.3], [-1.0, 0.2, -0.1]])
    fwd = np.subtract(cam["look_at"], cam["position"])
    objs = [{"kind": "sphere", "center": c.tolist(), "radius": 0.25, "k_of": 0.0} for c in centres]
    sc = scene(objs, camera=cam, environment=BLACK,
               lights=[{"kind": "directional", "direction": fwd.tolist(), "intensity": 1.0}])
    W, H = 64, 48
    a = render(sc, NO_FOAM, width=W, height=H, samples=16).sum(axis=2)
    b = reference.render_reference(sc, NO_FOAM, width=W, height=H, samples=16).sum(axis=2)
    # the pinhole projection of each centre (foamlab's camera model), to split the image by sphere
    c = camera_array(cam, W, H)
    rel = centres - c[:3]
    z = rel @ c[3:6]
    px = (rel @ c[6:9] / z / (c[12] * c[13]) + 1) * W / 2
    py = (1 - rel @ c[9:12] / z / c[12]) * H / 2
    yy, xx = np.mgrid[0:H, 0:W] + 0.5
    near = np.argmin((xx[..., None] - px) ** 2 + (yy[..., None] - py) ** 2, axis=2)
    for k in range(3):
        sel = near == k
        wa, wb = a * sel, b * sel
        assert wa.sum() > 1 and wb.sum() > 1
        ca = np.array([(wa * xx).sum(), (wa * yy).sum()]) / wa.sum()
        cb = np.array([(wb * xx).sum(), (wb * yy).sum()]) / wb.sum()
        assert np.linalg.norm(ca - [px[k], py[k]]) < 1.0  # the sphere is where the camera model says
        assert np.linalg.norm(ca - cb) < 0.1, (k, ca, cb)
        assert wb.sum() == pytest.approx(wa.sum(), rel=0.03)
    assert np.abs(b).max() > 0.5


# ------------------------------------------------------------------------------- environment

@pytest.mark.parametrize("env", [{"kind": "sky", "up": [-0.4226, 0.0, 0.9063]},
                                 {"kind": "constant", "color": [0.3, 0.5, 0.7], "intensity": 2.0}])
@pytest.mark.parametrize("look", ["up", "down"])
def test_background_is_foamlabs_environment(mi, env, look):
    """No geometry: a camera looking along the sky's up and down (and the constant environment)
    sees, pixel by pixel, what foamlab's environment() gives."""
    up = np.array([-0.4226, 0.0, 0.9063])
    d = up if look == "up" else -up
    sc = scene(camera={"position": [0, 0, 0], "look_at": d.tolist(), "up": [0, 1, 0], "fov": 60},
               environment=env)
    a = render(sc, NO_FOAM, width=40, height=30, samples=16)
    b = reference.render_reference(sc, NO_FOAM, width=40, height=30, samples=16)
    np.testing.assert_allclose(b, a, rtol=0.01, atol=1e-4)
    if env["kind"] == "sky":  # and the two ends of the gradient are told apart
        zenith, ground = np.array([0.06, 0.09, 0.16]), np.array([0.05, 0.05, 0.05])
        centre = b[13:17, 18:22].mean(axis=(0, 1))
        np.testing.assert_allclose(centre, zenith if look == "up" else ground, rtol=0.03)


def test_sky_envmap_rows_hold_one_height_each():
    bmp, rot = reference.sky_envmap({"kind": "sky", "zenith": [0.1, 0.2, 0.3], "horizon": [0.5, 0.5, 0.5],
                                     "ground": [0.0, 0.0, 0.0], "up": [1.0, 0.0, 0.0], "intensity": 2.0},
                                    rows=9, cols=4)
    np.testing.assert_allclose(rot @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(bmp, bmp[:, :1].repeat(4, axis=1), atol=1e-7)  # no azimuth
    np.testing.assert_allclose(bmp[0, 0], [0.2, 0.4, 0.6], rtol=1e-6)  # row 0: the zenith
    np.testing.assert_allclose(bmp[4, 0], [1.0, 1.0, 1.0], rtol=1e-6)  # the middle row: horizon
    np.testing.assert_allclose(bmp[-1, 0], [0.0, 0.0, 0.0], atol=1e-7)  # the last: the ground


# ----------------------------------------------------------------------------------- Lambert

LIGHT = {"kind": "directional", "direction": [0.3, -0.2, -1.0], "color": [1.0, 0.9, 0.8], "intensity": 1.5}
ALBEDO = np.array([0.6, 0.5, 0.4])


def plane_scene(lights, env, fov=8.0):
    cam = {"position": [0.0, -3.0, 6.0], "look_at": [0.0, 0.0, 0.0], "fov": fov}
    return scene([{"kind": "plane", "color": ALBEDO.tolist()}], camera=cam, lights=lights, environment=env)


def test_lambert_plane_directional_and_constant(mi):
    """albedo (E + I cos): the same in both renderers (Mitsuba's irradiance is pi I)."""
    env = {"kind": "constant", "color": [0.2, 0.25, 0.3]}
    d = np.array(LIGHT["direction"]) / np.linalg.norm(LIGHT["direction"])
    want = ALBEDO * (np.array(env["color"]) + 1.5 * np.array(LIGHT["color"]) * -d[2])
    sc = plane_scene([LIGHT], env)
    a = render(sc, NO_FOAM, width=24, height=24, samples=4)
    b = reference.render_reference(sc, NO_FOAM, width=24, height=24, samples=64)
    np.testing.assert_allclose(a, np.broadcast_to(want, a.shape), rtol=1e-9)
    np.testing.assert_allclose(b.mean(axis=(0, 1)), want, rtol=0.01)


def test_lambert_plane_point_light_matches_at_the_foam_centre(mi):
    """A point light is scaled by d_c^2 (d_c: light to the foam's centre, here the look-at point), so
    the plane under it has foamlab's radiance albedo I cos there."""
    light = {"kind": "point", "position": [0.0, 0.0, 5.0], "color": [1.0, 0.5, 0.25], "intensity": 2.0}
    sc = plane_scene([light], BLACK, fov=1.0)
    a = render(sc, NO_FOAM, width=8, height=8, samples=4)
    b = reference.render_reference(sc, NO_FOAM, width=8, height=8, samples=16)
    want = ALBEDO * 2.0 * np.array(light["color"])
    np.testing.assert_allclose(a.mean(axis=(0, 1)), want, rtol=1e-3)
    np.testing.assert_allclose(b.mean(axis=(0, 1)), want, rtol=0.01)


def test_lambert_plane_under_the_sky_is_the_documented_mean(mi):
    """Under the sky, Mitsuba integrates: horizon + 0.8 (zenith - horizon) for an upward plane, where
    foamlab takes the zenith, E(n)."""
    sky = {"kind": "sky"}
    z, h = np.array([0.06, 0.09, 0.16]), np.array([0.22, 0.24, 0.28])
    sc = plane_scene([], sky)
    a = render(sc, NO_FOAM, width=24, height=24, samples=4)
    b = reference.render_reference(sc, NO_FOAM, width=24, height=24, samples=64)
    np.testing.assert_allclose(a.mean(axis=(0, 1)), ALBEDO * z, rtol=1e-9)
    np.testing.assert_allclose(b.mean(axis=(0, 1)), ALBEDO * (h + 0.8 * (z - h)), rtol=0.02)


def test_plane_reaches_the_horizon(mi):
    """A black plane under the sky, seen from 1.5 above it looking level: the horizon is on the same
    pixel row in both renderers (the square is large enough)."""
    cam = {"position": [0.0, 0.0, 1.5], "look_at": [1.0, 0.3, 1.5], "fov": 20.0}
    sc = scene([{"kind": "plane", "color": [0.0, 0.0, 0.0]}], camera=cam, lights=[])
    a = render(sc, NO_FOAM, width=32, height=64, samples=16).sum(axis=2)
    b = reference.render_reference(sc, NO_FOAM, width=32, height=64, samples=16).sum(axis=2)
    rows_a, rows_b = (a < 1e-6).sum(axis=0), (b < 1e-6).sum(axis=0)  # black pixels a column
    assert np.all(rows_a > 20) and np.all(rows_a < 40)
    assert np.all(np.abs(rows_a - rows_b) <= 1), (rows_a, rows_b)


def test_opaque_container_is_cut_away_glass_is_whole(mi):
    """An opaque box keeps the walls that camera rays leave through (three, seen from a corner), a
    glass box all six; the opaque one looks the same (its silhouette) in both renderers."""
    mi.set_variant("scalar_rgb")
    box = {"kind": "box", "min": [-1, -1, 0], "max": [1, 1, 2], "color": [0.7, 0.7, 0.7], "k_of": 0.0}
    cam_pos = np.array([5.0, -6.0, 4.0])
    centre = np.array([0.0, 0.0, 1.0])
    for app, faces in (("opaque", 3), ("glass", 6)):
        sc = scene([{**box, "appearance": app}])
        shapes = reference.object_shapes(mi, sc, 0.0, cam_pos, centre, 10.0, 1.5)
        m = shapes["object_0"]
        assert m.face_count() == 2 * faces
        v = np.array(mi.traverse(m)["vertex_positions"]).reshape(-1, 3)
        assert np.all(v >= [-1 - 1e-5, -1 - 1e-5, -1e-5]) and np.all(v <= [1 + 1e-5, 1 + 1e-5, 2 + 1e-5])
    kept = reference.convex_faces(Scene.from_dict({"objects": [box]}).objects[0].halfspaces(), centre, 10.0)
    assert len(kept) == 6
    cam = {"position": cam_pos.tolist(), "look_at": centre.tolist(), "fov": 40.0}
    sc = scene([{**box, "appearance": "opaque"}], camera=cam, environment=WHITE, lights=[])
    a = np.abs(render(sc, NO_FOAM, width=40, height=30, samples=4) - 1).sum(axis=2) > 1e-3
    b = reference.render_reference(sc, NO_FOAM, width=40, height=30, samples=16)
    b = np.abs(b - 1).sum(axis=2) > 1e-3
    assert a.sum() > 100 and (a & b).sum() / (a | b).sum() > 0.95


# --------------------------------------------------------------------------------- thin films

@pytest.mark.parametrize("what", ["glass pane", "foam film"])
@pytest.mark.parametrize("angle", [10.0, 60.0])
def test_thin_sheet_reflects_and_transmits_as_fresnel_says(mi, monkeypatch, what, angle):
    """A sheet at z = 0 in a white constant environment: with a black floor below it, the camera sees
    the reflection, R; with a black ceiling above the camera instead, the transmission, 1 - R. R is
    Mitsuba's thindielectric formula, up to 5% (water) or 8.4% (glass) above foamlab's
    per-polarisation film formula (the documented difference)."""
    n = 1.5 if what == "glass pane" else 1.33
    th = math.radians(angle)
    cam = {"position": [0.0, -10 * math.sin(th), 10 * math.cos(th)], "look_at": [0, 0, 0], "fov": 2.0}
    objs = []
    if what == "glass pane":
        objs.append({"kind": "plane", "appearance": "glass", "k_of": 0.0})
    else:
        monkeypatch.setattr(reference, "foam_mesh", lambda *a, **k: sheet())
    black = {"color": [0.0, 0.0, 0.0], "k_of": 0.0}
    W, S = 24, 256
    R = mitsuba_fresnel(math.cos(th), n)
    sigma = math.sqrt(R * (1 - R) / (W * W * S))  # a sample is reflected or transmitted
    got = {}
    for side, z in (("R", -1.0), ("T", 20.0)):
        sc = scene(objs + [{"kind": "plane", "point": [0, 0, z], **black}], camera=cam, environment=WHITE,
                   lights=[], glass_ior=1.5, ior=1.33)
        got[side] = reference.render_reference(sc, NO_FOAM, width=W, height=W, samples=S).mean()
    assert abs(got["R"] - R) < 5 * sigma, (got, R, sigma)
    assert abs(got["T"] - (1 - R)) < 5 * sigma, (got, R, sigma)
    ratio = R / film_reflectance(math.cos(th), n)
    assert 1.0 <= ratio < (1.05 if n == 1.33 else 1.085)


# ---------------------------------------------------------------------------------- the foam

def _tube(r=0.2, length=2.0, sections=12):
    import trimesh

    t = trimesh.creation.cylinder(radius=r, height=length, sections=sections)
    t.face_attributes["kind"] = np.full(len(t.faces), 2)
    return t


def test_foam_shapes_give_films_and_borders_their_bsdfs(mi):
    import trimesh

    mi.set_variant("scalar_rgb")
    ball = trimesh.creation.icosphere(2, radius=1.0)
    ball.face_attributes["kind"] = np.zeros(len(ball.faces), int)
    tube = _tube()
    tube.apply_translation([2.0, 0.0, 0.0])
    foam = trimesh.util.concatenate([ball, tube])
    foam.face_attributes["kind"] = np.concatenate([ball.face_attributes["kind"],
                                                   tube.face_attributes["kind"]])
    shapes = reference.foam_shapes(foam, 1.4)
    assert set(shapes) == {"foam_films", "foam_borders"}
    assert shapes["foam_films"].face_count() == len(ball.faces)
    assert shapes["foam_borders"].face_count() == len(tube.faces)
    assert "ThinDielectric" in str(shapes["foam_films"].bsdf())
    assert "SmoothDielectric" in str(shapes["foam_borders"].bsdf())
    assert "1.4" in str(shapes["foam_borders"].bsdf()) or "eta = 1.4" in str(shapes["foam_borders"].bsdf())
    assert reference.foam_shapes(None, 1.33) == {}


def test_inward_borders_are_turned_outward(mi):
    mi.set_variant("scalar_rgb")
    tube = _tube()
    assert reference.signed_volume(tube.vertices, tube.faces) > 0
    inward = tube.copy()
    inward.faces = inward.faces[:, ::-1]
    inward.face_attributes["kind"] = tube.face_attributes["kind"]
    assert reference.signed_volume(inward.vertices, inward.faces) < 0
    m = reference.foam_shapes(inward, 1.33)["foam_borders"]
    p = mi.traverse(m)
    v = np.array(p["vertex_positions"]).reshape(-1, 3)
    f = np.array(p["faces"]).reshape(-1, 3)
    assert reference.signed_volume(v, f) == pytest.approx(tube.volume, rel=1e-4)


def test_same_seed_same_image(mi, monkeypatch):
    import trimesh

    ball = trimesh.creation.icosphere(2, radius=1.0)
    ball.face_attributes["kind"] = np.zeros(len(ball.faces), int)
    monkeypatch.setattr(reference, "foam_mesh", lambda *a, **k: ball)
    sc = scene([{"kind": "plane", "point": [0, 0, -1]}],
               camera={"position": [0, -5, 2], "look_at": [0, 0, 0], "fov": 40})
    a = reference.render_reference(sc, NO_FOAM, width=24, height=16, samples=4)
    b = reference.render_reference(sc, NO_FOAM, width=24, height=16, samples=4)
    c = reference.render_reference(sc, NO_FOAM, width=24, height=16, samples=4, params={"seed": 5})
    assert a.shape == (16, 24, 3) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0
    d = reference.render_reference(sc, NO_FOAM, width=24, height=16, samples=4, params={"exposure": 1.0})
    np.testing.assert_allclose(d, 2 * a, rtol=1e-6)


def test_a_few_bubbles(mi):
    """The real film mesh of three bubbles: the reference draws them where foamlab does (with tubes
    of diameter w, which fill the rims as the shader's rim borders do; the default, matched tubes
    are thin here: §5 finds a border on 2 of the 768 rays)."""
    st = FoamState(np.array([[0.0, 0.0, 0.0], [1.2, 0.0, 0.0], [0.6, 1.0, 0.2]]), np.array([0.8, 0.7, 0.75]))
    sc = scene(environment={"kind": "sky", "intensity": 2.0})
    kw = {"width": 48, "height": 36, "samples": 8}
    pr = resolve(sc, st, **kw)
    _img, matched = reference.render_reference_resolved(sc, st, pr)
    assert matched.border_match is not None and 0 < matched.border_width < pr.plateau_width
    img, info = reference.render_reference_resolved(sc, st, pr, border_width=pr.plateau_width)
    assert img.shape == (36, 48, 3) and np.all(np.isfinite(img)) and img.min() >= 0
    assert info.triangles > 1000 and info.max_depth == reference.DEFAULT_MAX_DEPTH
    assert info.border_width == pr.plateau_width and info.border_match is None
    p = resolve(sc, st, **kw).camera
    bg = reference.render_reference(sc, NO_FOAM, camera=p, **kw)
    fl = render(sc, st, **kw) - render(sc, NO_FOAM, camera=p, **kw)
    ours, theirs = np.abs(img - bg).sum(axis=2) > 0.01, np.abs(fl).sum(axis=2) > 0.01
    assert ours.sum() > 50
    assert (ours & theirs).sum() / (ours | theirs).sum() > 0.7  # the same silhouette


# ------------------------------------------------------------------------------- API and CLI

def test_variant_choice(mi):
    v = reference.choose_variant()
    assert v in ("scalar_rgb", "llvm_ad_rgb")
    assert reference.choose_variant("scalar_rgb") == "scalar_rgb"
    with pytest.raises(PresetError, match="variant"):
        reference.choose_variant("mono")
    with pytest.raises(PresetError, match="max_depth"):
        reference.render_reference(scene(), NO_FOAM, width=4, height=4, max_depth=0)


def test_llvm_library_search(mi, monkeypatch):
    """Dr.Jit's own libLLVM first; if that one fails, the others newest first, and the one that
    works is set as DRJIT_LIBLLVM_PATH; none working: scalar_rgb."""
    if "llvm_ad_rgb" not in mi.variants():
        pytest.skip("this Mitsuba has no llvm_ad_rgb")
    monkeypatch.setattr(reference, "llvm_candidates", lambda: ["/x/libLLVM-20.so", "/x/libLLVM-19.so"])
    tried = []
    for good, want in ((set(), "scalar_rgb"), ({"/x/libLLVM-19.so"}, "llvm_ad_rgb")):
        tried.clear()
        monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
        monkeypatch.setattr(reference, "_llvm_checked", {})
        monkeypatch.setattr(reference, "_probe_llvm", lambda lib, good=good: tried.append(lib) or lib in good)
        assert reference.choose_variant() == want
        assert tried == [None, "/x/libLLVM-20.so", "/x/libLLVM-19.so"]
    assert os.environ["DRJIT_LIBLLVM_PATH"] == "/x/libLLVM-19.so"
    monkeypatch.setattr(reference, "_llvm_checked", {"ok": False})
    with pytest.raises(reference.ReferenceUnavailable, match="libllvm19"):
        reference.choose_variant("llvm_ad_rgb")
    assert reference._llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1") == 19
    assert reference._llvm_version("/usr/lib/llvm-15/lib/libLLVM.so") == 15
    assert reference._llvm_version("/usr/lib/x86_64-linux-gnu/libLLVM-14.0.6.so.1") == 14


def test_forced_scalar_variant_renders(mi):
    sc = scene(environment={"kind": "constant", "color": [0.25, 0.5, 1.0]})
    p = resolve(sc, NO_FOAM, width=6, height=4)
    img, info = reference.render_reference_resolved(sc, NO_FOAM, p, variant="scalar_rgb", max_depth=3)
    assert info.variant == "scalar_rgb" and info.max_depth == 3
    np.testing.assert_allclose(img, np.broadcast_to([0.25, 0.5, 1.0], (4, 6, 3)), rtol=1e-6)


def _preset(tmp_path):
    p = tmp_path / "ref.json"
    scene([{"kind": "plane"}, {"kind": "sphere", "center": [0, 0, 1], "radius": 1, "color": [0.8, 0.3, 0.2]}],
          camera={"position": [6, -8, 4], "look_at": [0, 0, 1], "fov": 35}).save(p)
    return p


def test_cli_reference_writes_a_png(mi, tmp_path):
    out = tmp_path / "ref.png"
    r = subprocess.run([sys.executable, "-m", "foamlab", "render", str(_preset(tmp_path)), "--reference",
                        "--out", str(out), "--width", "16", "--height", "12", "--samples", "2",
                        "--max-depth", "8", "--border-width", "0.05"], capture_output=True, text=True,
                       cwd=ROOT, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    meta = read_png_metadata(out)
    assert meta["reference"]["renderer"] == "mitsuba"
    assert meta["reference"]["variant"] in ("scalar_rgb", "llvm_ad_rgb")
    assert meta["reference"]["max_depth"] == 8
    assert meta["reference"]["border_width"] == 0.05 and meta["reference"]["border_match"] is None
    assert meta["render"]["width"] == 16 and "Mitsuba reference" in r.stderr


def test_cli_reference_flags_need_reference(tmp_path):
    from foamlab.render import command

    r = subprocess.run([sys.executable, "-m", "foamlab", "render", str(_preset(tmp_path)), "--out",
                        str(tmp_path / "x.png"), "--max-depth", "8"], capture_output=True, text=True,
                       cwd=ROOT, timeout=300, check=False)
    assert r.returncode == 2 and "--max-depth needs --reference" in r.stderr
    assert command.run([str(_preset(tmp_path)), "--out", str(tmp_path / "x.png"), "--reference",
                        "--max-depth", "0"]) == 2
    assert command.run([str(_preset(tmp_path)), "--out", str(tmp_path / "x.png"),
                        "--border-width", "0.1"]) == 2  # needs --reference
    for bad in ("-1", "wide", "nan"):
        assert command.run([str(_preset(tmp_path)), "--out", str(tmp_path / "x.png"), "--reference",
                            "--border-width", bad]) == 2


def test_without_mitsuba_a_clear_error(monkeypatch, tmp_path, capsys):
    from foamlab.render import command

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # import mitsuba now raises ImportError
    with pytest.raises(reference.ReferenceUnavailable, match=r"pip install -e '\.\[reference\]'"):
        reference.render_reference(scene(), NO_FOAM, width=4, height=4)
    assert isinstance(reference.ReferenceUnavailable("x"), RuntimeError)
    rc = command.run([str(_preset(tmp_path)), "--reference", "--out", str(tmp_path / "x.png"), "--quiet"])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 2 and len(err) == 1 and reference.EXTRA in err[0], err
    assert "Traceback" not in err[0] and not (tmp_path / "x.png").exists()


# ------------------------------------------------------------------ how thick the borders are

def cluster():
    """27 overlapping bubbles on a jittered grid: gaps, rims and triple lines."""
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3) * 1.3
    return FoamState(g + rng.normal(0, 0.05, g.shape), 0.8 + rng.uniform(-0.05, 0.05, len(g)))


@pytest.mark.parametrize("variant", ["chosen", "scalar_rgb"])
def test_tube_entries_of_a_cylinder(mi, variant):
    """Rays across a closed tube enter it once; rays past it never; a ray stopped inside it has
    crossed half of it (one of its two surfaces). Both of tube_entries' paths: arrays of rays (the
    LLVM variant, where it works) and one ray at a time (scalar)."""
    import trimesh

    mi.set_variant(reference.choose_variant() if variant == "chosen" else variant)
    tube = trimesh.creation.cylinder(radius=0.5, height=10.0, sections=32)  # along z
    tube.face_attributes["kind"] = np.full(len(tube.faces), 2)  # MESH_KINDS: outer, film, border
    o = np.array([[-5.0, 0.0, 0.0], [-5.0, 0.2, 1.0], [-5.0, 2.0, 0.0], [-5.0, 0.0, 3.0]])
    d = np.tile([1.0, 0.0, 0.0], (4, 1))
    assert reference.tube_entries(mi, tube, o, d, np.full(4, np.inf)) == 3.0
    assert reference.tube_entries(mi, tube, o[:1], d[:1], np.array([5.0])) == 0.5  # stops at x = 0
    assert reference.tube_entries(mi, tube, o[:1], d[:1], np.array([4.0])) == 0.0  # before the tube


def test_plateau_border_counts_are_shading_points(mi):
    """The batch count is the number of plateau_border points shading_points gives on each ray."""
    from foamlab.render import shading_points
    from foamlab.render.renderer import plateau_border_counts

    st = cluster()
    sc = scene()
    p = resolve(sc, st, width=32, height=24)
    o, d = reference.camera_rays(p, grid=(12, 9))
    counts, stops = plateau_border_counts(sc, st, p, o, d)
    slow = [sum(q.kind == "plateau_border" for q in shading_points(sc, st, o[k], d[k])) for k in range(len(o))]
    assert counts.tolist() == slow and sum(slow) > 5
    assert np.all(np.isinf(stops))  # nothing opaque in the scene


def test_matched_borders_are_met_as_often_as_paper_borders(mi):
    """The matched diameter: the camera rays enter the reference's tubes about as often as §5's
    rules find Plateau borders on them, with tubes thinner than w (which §5 caps borders at)."""
    mi.set_variant(reference.choose_variant())
    st = cluster()
    sc = scene()
    p = resolve(sc, st, width=64, height=48)
    m = reference.matched_border_width(sc, st, p, mi)
    assert m["borders"] > 30 and m["entries_at_w"] > m["borders"]
    assert 0 < m["width"] < p.plateau_width
    films = reference.foam_films(sc, st, p)
    o, d = reference.camera_rays(p)
    from foamlab.render.renderer import plateau_border_counts

    _c, stops = plateau_border_counts(sc, st, p, o, d)
    got = reference.tube_entries(mi, films.mesh(kinds=("border",), border_width=m["width"]), o, d, stops)
    assert abs(got - m["borders"]) <= 0.1 * m["borders"] + 2


def test_border_width_is_checked(mi):
    st = cluster()
    for bad in (-1.0, "wide", float("nan"), True):
        with pytest.raises(PresetError, match="border_width"):
            reference.render_reference(scene(), st, width=4, height=4, samples=1, border_width=bad)
