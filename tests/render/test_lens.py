"""The thin-lens camera (foamlab/render/camera.py): depth of field against geometric optics, the
pinhole unchanged, the lens's sampling, validation, and Mitsuba's ``thinlens`` as the reference."""

import math

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import render, resolve
from foamlab.render.camera import camera_array, concentric_disk, lens_ray
from foamlab.render.sampling import permute
from foamlab.scene import Scene
from foamlab.state import FoamState

NO_FOAM = FoamState(np.zeros((0, 3)), np.zeros(0))
W, H, FOV = 64, 16, 30.0
CAM = {"position": [0, -10, 0], "look_at": [0, 0, 0], "up": [0, 0, 1], "fov": FOV}


def edge_scene(y0, aperture=0.0, focus=None, mode="paper", **cam):
    """A black sheet filling x > 0 at depth ``10 + y0`` in front of a white constant environment:
    the picture of a straight vertical edge (the sheet is 1e-4 thick, so that lens points off the
    axis do not see a side face)."""
    c = dict(CAM, **cam)
    if aperture:
        c["aperture_radius"] = aperture
    if focus is not None:
        c["focus_distance"] = focus
    sheet = {"kind": "box", "min": [0, y0, -50], "max": [50, y0 + 1e-4, 50], "appearance": "opaque",
             "color": [0, 0, 0], "k_of": 0.0}
    r = {"camera": c, "environment": {"kind": "constant", "color": [1, 1, 1], "intensity": 1},
         "lights": [], "exposure": 0, "mode": mode, "denoise": False}
    return Scene.from_dict({"objects": [sheet], "render": r})


def blur_radius_px(z, aperture, focus):
    """Geometric optics of a thin lens: a point at depth z is spread over a disk of radius
    ``A |z - F| / z`` in the focus plane, which the image shows at ``(H / 2) / (F tan(fov / 2))``
    pixels a unit."""
    return aperture * abs(z - focus) / z * (H / 2) / (focus * math.tan(math.radians(FOV) / 2))


def edge_profile(c):
    """The radiance across the image's columns of a black half-plane edge at the centre column
    blurred by a uniform disk of radius ``c`` pixels (the part of the disk left uncovered), each
    pixel averaged over its width (the box filter of jittered samples)."""
    out = []
    for x in np.arange(W) + 0.5 - W / 2:
        sub = np.linspace(x - 0.5, x + 0.5, 401)
        if c < 1e-9:
            cov = (sub > 0).astype(float)
        else:
            t = np.clip(sub / c, -1.0, 1.0)
            cov = 0.5 + (t * np.sqrt(1.0 - t * t) + np.arcsin(t)) / math.pi
        out.append(1.0 - cov.mean())
    return np.array(out)


@pytest.mark.parametrize("mode", ["paper", "path"])
@pytest.mark.parametrize("y0, aperture, focus", [
    (0.0, 0.5, None),   # the edge on the focus plane (the look-at point's): sharp
    (-4.0, 2.0, 10.0),  # in front of it: 4 pixels of blur
    (5.0, 2.0, 10.0),   # behind it: 2 pixels
    (20.0, 3.0, 10.0),  # far behind: 6 pixels
    (5.0, 1.0, 15.0),   # focused on the sheet itself
])
def test_edge_blur_is_the_thin_lens_circle_of_confusion(mode, y0, aperture, focus):
    img = render(edge_scene(y0, aperture, focus, mode), NO_FOAM, width=W, height=H, samples=256)
    got = img[:, :, 0].mean(axis=0)
    want = edge_profile(blur_radius_px(10.0 + y0, aperture, 10.0 if focus is None else focus))
    assert np.abs(got - want).max() < 0.02, (np.round(got[24:40], 3), np.round(want[24:40], 3))


def test_the_blur_is_not_a_pinhole_image():
    """The comparison above can fail: the pinhole's sharp edge is far from a blurred one."""
    img = render(edge_scene(-4.0), NO_FOAM, width=W, height=H, samples=16)
    want = edge_profile(blur_radius_px(6.0, 2.0, 10.0))
    assert np.abs(img[:, :, 0].mean(axis=0) - want).max() > 0.2


@pytest.mark.parametrize("mode", ["paper", "path"])
def test_aperture_zero_is_the_pinhole_bit_for_bit(mode):
    """A lens of radius 0 draws no lens numbers: the image is the pinhole camera's."""
    pin = render(edge_scene(-4.0, mode=mode), NO_FOAM, width=W, height=H, samples=4)
    zero = render(edge_scene(-4.0, mode=mode, aperture_radius=0.0, focus_distance=3.0), NO_FOAM,
                  width=W, height=H, samples=4)
    assert np.array_equal(pin, zero)


def test_lens_rays_start_on_the_disk_and_meet_on_the_focus_plane():
    cam = camera_array({**CAM, "aperture_radius": 0.7, "focus_distance": 12.0}, W, H)
    rng = np.random.default_rng(1)
    px, py = 20.3, 5.7
    ends = []
    for u1, u2 in rng.random((200, 2)):
        ox, oy, oz, dx, dy, dz = lens_ray(cam, px, py, W, H, u1, u2)
        assert abs(math.hypot(dx, dy, dz) - 1.0) < 1e-12
        assert abs(oy + 10.0) < 1e-12 and math.hypot(ox, oz) <= 0.7 + 1e-12  # on the lens disk
        s = (12.0 - (oy + 10.0)) / dy  # along the ray to the plane y = 2 (12 in front of the lens)
        ends.append((ox + s * dx, oz + s * dz))
    ends = np.array(ends)
    assert np.ptp(ends, axis=0).max() < 1e-9  # every lens ray of the pixel point meets there
    o = camera_array(CAM, W, H)
    ox, oy, oz, dx, dy, dz = lens_ray(o, px, py, W, H, 0.3, 0.9)  # the pinhole: through its centre
    s = 12.0 / dy
    np.testing.assert_allclose([ox + s * dx, oz + s * dz], ends[0], atol=1e-9)


def test_concentric_disk_is_uniform_over_the_disk():
    u = np.random.default_rng(2).random((20000, 2))
    p = np.array([concentric_disk(a, b) for a, b in u])
    r2 = (p ** 2).sum(axis=1)
    assert r2.max() <= 1.0 + 1e-12
    # uniform in area: r^2 uniform on [0, 1], the angle uniform
    np.testing.assert_allclose(np.histogram(r2, 10, (0, 1))[0] / len(p), 0.1, atol=0.01)
    ang = np.arctan2(p[:, 1], p[:, 0])
    np.testing.assert_allclose(np.histogram(ang, 8, (-math.pi, math.pi))[0] / len(p), 0.125, atol=0.01)


@pytest.mark.parametrize("n", [1, 2, 3, 16, 100, 1024])
def test_permute_is_a_permutation_that_depends_on_its_key(n):
    keys = [np.uint64(k) for k in (0, 7, 123456789, 4294967295)]
    perms = [[permute(i, n, k) for i in range(n)] for k in keys]
    for p in perms:
        assert sorted(p) == list(range(n))
    if n >= 16:
        assert len({tuple(p) for p in perms}) == len(perms)


def test_focus_defaults_to_the_look_at_point_and_a_framed_camera_keeps_its_lens():
    cam = camera_array({**CAM, "look_at": [0, 4, 0], "aperture_radius": 0.5}, W, H)
    assert cam[14] == 0.5 and abs(cam[15] - 14.0) < 1e-12
    sc = Scene.from_dict({"render": {"camera": {"aperture_radius": 0.25, "focus_distance": 7.0}}})
    state = FoamState(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.array([0.6, 0.6]))
    p = resolve(sc, state)
    assert "position" in p.camera  # framed on the foam
    assert p.camera["aperture_radius"] == 0.25 and p.camera["focus_distance"] == 7.0


@pytest.mark.parametrize("cam, path, words", [
    ({"aperture_radius": -0.1}, "render.camera.aperture_radius", "from 0"),
    ({"aperture_radius": "wide"}, "render.camera.aperture_radius", "lens radius"),
    ({"focus_distance": 0}, "render.camera.focus_distance", "> 0"),
    ({"focus_distance": float("inf")}, "render.camera.focus_distance", "finite"),
    ({"f_stop": 2.8}, "render.camera.f_stop", "aperture_radius"),
])
def test_bad_lens_fields_name_their_path(cam, path, words):
    with pytest.raises(PresetError) as e:
        Scene.from_dict({"render": {"camera": cam}})
    assert e.value.path == path and words in str(e.value), str(e.value)


def test_the_api_camera_argument_is_checked_the_same_way():
    with pytest.raises(PresetError) as e:
        render(edge_scene(0.0), NO_FOAM, width=8, height=8, camera={**CAM, "aperture_radius": -1})
    assert e.value.path == "camera.aperture_radius"


def test_mitsuba_thinlens_agrees(tmp_path):
    """Against an outside renderer: Mitsuba 3's ``thinlens`` camera (the reference extra) on the
    blurred edge in front of the focus plane and one behind it."""
    pytest.importorskip("mitsuba", reason="the reference extra is not installed")
    from foamlab import reference

    for y0, focus in ((-4.0, 10.0), (5.0, 8.0)):
        sc = edge_scene(y0, 2.0, focus)
        ref, _info = reference.render_reference_resolved(sc, NO_FOAM, resolve(sc, NO_FOAM, width=W, height=H,
                                                                              samples=256))
        ours = render(sc, NO_FOAM, width=W, height=H, samples=256)
        a, b = ref[:, :, 0].mean(axis=0), ours[:, :, 0].mean(axis=0)
        assert np.abs(a - b).max() < 0.03, (np.round(a[24:40], 3), np.round(b[24:40], 3))
        assert np.abs(a - edge_profile(blur_radius_px(10.0 + y0, 2.0, focus))).max() < 0.03
