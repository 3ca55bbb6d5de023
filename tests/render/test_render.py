"""Rendered frames: slide.json, determinism, foam brighter than what is behind it, API, PNG, CLI."""

import os

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import (RenderCancelled, read_png_metadata, render, resolve, save_png,
                            shading_points, to_srgb8)
from foamlab.render.camera import camera_array, camera_ray
from foamlab.render.renderer import hash_uniform, strata
from foamlab.scene import Scene
from foamlab.state import FoamState, save_frames

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SLIDE = os.path.join(ROOT, "presets", "slide.json")
W, H = 80, 63


@pytest.fixture(scope="module")
def slide():
    if not os.path.exists(SLIDE):
        pytest.skip("presets/slide.json not there yet")
    scene = Scene.load(SLIDE)
    # the linear image (exposure 0): these tests compare radiance between renders
    scene = scene.replace(render={**scene.render, "exposure": 0})
    return scene, scene.initial_state()


@pytest.fixture(scope="module")
def slide_image(slide):
    scene, state = slide
    return render(scene, state, width=W, height=H, samples=2)


def primary_hits_foam(scene, state, width, height):
    """Pixels whose centre ray meets a bubble sphere before anything else, by numpy."""
    p = resolve(scene, state, width=width, height=height)
    cam = camera_array(p.camera, width, height)
    o = cam[:3]
    hit = np.zeros((height, width), bool)
    c, r = state.positions, state.radii
    for y in range(height):
        for x in range(width):
            d = np.array(camera_ray(cam, x + 0.5, y + 0.5, width, height))
            oc = o - c
            b = oc @ d
            disc = b * b - (np.sum(oc * oc, axis=1) - r * r)
            hit[y, x] = np.any((disc > 0) & (-b + np.sqrt(np.maximum(disc, 0)) > 0))
    return hit


def test_slide_frame_is_finite_in_range_and_deterministic(slide, slide_image):
    scene, state = slide
    img = slide_image
    assert img.shape == (H, W, 3) and img.dtype == np.float64
    assert np.all(np.isfinite(img)) and img.min() >= 0 and img.max() < 50
    again = render(scene, state, width=W, height=H, samples=2)
    assert np.array_equal(img, again)
    other = render(scene, state, width=W, height=H, samples=2, params={"seed": 5})
    assert not np.array_equal(img, other)
    # the seed only moves the jitter: the difference between seeds is sampling noise, which
    # falls as the samples per pixel grow
    diff2 = np.abs(img - other).mean()
    a8 = render(scene, state, width=W, height=H, samples=8)
    b8 = render(scene, state, width=W, height=H, samples=8, params={"seed": 5})
    assert np.abs(a8 - b8).mean() < 0.75 * diff2
    s8 = to_srgb8(img)
    assert s8.dtype == np.uint8 and s8.shape == (H, W, 3) and 0 < s8.mean() < 255


def test_foam_is_brighter_than_the_background_behind_it(slide, slide_image):
    scene, state = slide
    mask = primary_hits_foam(scene, state, W, H)
    assert 0.05 < mask.mean() < 0.95
    empty = FoamState(np.zeros((0, 3)), np.zeros(0))
    cam = resolve(scene, state, width=W, height=H).camera
    behind = render(scene, empty, width=W, height=H, samples=2, camera=cam)
    lum = lambda a: a @ [0.2126, 0.7152, 0.0722]  # noqa: E731
    assert lum(slide_image)[mask].mean() > 1.3 * lum(behind)[mask].mean()
    # away from the foam the two images agree (the same camera, objects, lights)
    far = ~mask
    far[1:] &= ~mask[:-1]
    far[:-1] &= ~mask[1:]
    assert np.abs(lum(slide_image)[far] - lum(behind)[far]).mean() < 0.02


def test_progress_cancel_and_bad_arguments(slide):
    scene, state = slide
    seen = []
    render(scene, state, width=16, height=40, progress=seen.append)
    assert seen and seen[-1] == 1.0 and seen == sorted(seen)
    with pytest.raises(RenderCancelled):
        render(scene, state, width=16, height=16, cancel=lambda: True)
    with pytest.raises(PresetError, match="width"):
        render(scene, state, width=0)
    with pytest.raises(PresetError, match="camera.fov"):
        render(scene, state, width=8, height=8, camera={"fov": 200})
    bad = FoamState(np.array([[0, 0, np.nan]]), np.array([1.0]))
    with pytest.raises(PresetError, match="state.positions"):
        render(scene, bad, width=8, height=8)


def test_pixel_matches_its_shading_points():
    """A 1x1 image with 1 sample: its value is the front-to-back composite of shading_points
    along the same (jittered) ray."""
    scene = Scene.from_dict({"objects": [{"kind": "plane", "point": [0, 0, -2], "normal": [0, 0, 1]}]})
    st = FoamState(np.array([[0, 0, 0], [1.2, 0.1, 0], [0.5, 1.0, 0.2]]), np.array([1.0, 0.9, 0.8]))
    cam = {"position": [0.3, -6, 3], "look_at": [0.3, 0, 0], "fov": 5}
    img = render(scene, st, width=1, height=1, camera=cam, params={"min_transmittance": 0, "exposure": 0})
    u, v = hash_uniform(0, 0, 0), hash_uniform(0, 0, 1)
    d = camera_ray(camera_array({**cam, "up": [0, 0, 1]}, 1, 1), u, v, 1, 1)
    pts = shading_points(scene, st, cam["position"], d)
    assert len(pts) >= 3
    T, L = 1.0, np.zeros(3)
    for p in pts:
        L += T * p.color
        T *= 1 - p.alpha
    np.testing.assert_allclose(img[0, 0], L, rtol=1e-12)


def test_strata():
    assert strata(1) == (1, 1) and strata(4) == (2, 2) and strata(6) == (2, 3) and strata(7) == (1, 7)


def test_png_metadata_roundtrip(tmp_path):
    img = np.random.default_rng(0).uniform(0, 2, (5, 7, 3))
    path = tmp_path / "a.png"
    save_png(path, img, {"scene": {"name": "x"}, "w": 0.1})
    assert read_png_metadata(path) == {"scene": {"name": "x"}, "w": 0.1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]  # no temporary file left


def test_command_line(tmp_path, slide):
    from foamlab.render import command

    out = tmp_path / "f.png"
    assert command.run([SLIDE, "--out", str(out), "--width", "24", "--height", "16", "--quiet"]) == 0
    meta = read_png_metadata(out)
    assert meta["render"]["width"] == 24 and meta["scene"]["name"] == "slide"
    scene, state = slide
    frames = tmp_path / "frames.npz"
    save_frames(frames, [state, state.copy()], scene.to_json())
    assert command.run([SLIDE, "--state", str(frames), "--frame", "1", "--out", str(out),
                        "--width", "8", "--height", "8", "--quiet"]) == 0
    for argv in ([SLIDE, "--state", str(frames), "--frame", "7", "--out", str(out)],
                 [SLIDE, "--out", str(out), "--width", "0"],
                 [SLIDE, "--out", str(tmp_path / "nope" / "x.png")],
                 [str(tmp_path / "missing.json"), "--out", str(out)],
                 [SLIDE, "--state", str(frames), "--seconds", "1", "--out", str(out)],
                 [SLIDE]):
        assert command.run(argv) == 2


@pytest.mark.parametrize("mode", ["paper", "path"])
def test_progressive_render_grows_in_samples_and_ends_on_the_one_shot_image(slide, mode, monkeypatch):
    """Render with ``preview``: batches of samples (one first), a preview after each but the last
    with the samples so far, and the final image equal bit for bit to the one-shot render (each
    pixel's sums carried in the same order)."""
    from foamlab.render import renderer

    sc, st = slide
    kw = dict(width=40, height=30, samples=6, params={"mode": mode, "denoise": False, "seed": 3})
    one = render(sc, st, **kw)
    monkeypatch.setattr(renderer, "PREVIEW_EVERY_S", 1e-9)  # one sample a batch
    seen = []
    final = render(sc, st, preview=lambda im, k: seen.append((k, im.copy())), **kw)
    quick = [0] if mode == "path" else []  # path mode: a half-size look first
    assert [k for k, _ in seen] == quick + [1, 2, 3, 4, 5]
    assert all(im.shape == one.shape for _, im in seen)
    np.testing.assert_array_equal(final, one)
    seen = [(k, im) for k, im in seen if k > 0]
    errs = [float(np.abs(im - one).mean()) for _, im in seen]
    assert errs[0] > 0 and errs[-1] < errs[0]  # more samples, closer to the final image
    monkeypatch.setattr(renderer, "PREVIEW_EVERY_S", 1e9)  # the second batch takes the rest
    seen.clear()
    np.testing.assert_array_equal(render(sc, st, preview=lambda im, k: seen.append(k), **kw), one)
    assert seen == quick + [1]


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 31, 64, 7919, 15838])
def test_scattered_rows_are_a_permutation_of_the_band(n):
    """Each of a band's rows is rendered once, whatever order the threads take them in."""
    from foamlab.render.sampling import scattered

    rows = [scattered(k, n) for k in range(n)]
    assert sorted(rows) == list(range(n))
    if n >= 8:
        assert rows[1] - rows[0] != 1  # not the contiguous order


def test_any_band_size_gives_the_same_image(slide):
    """Pixels do not depend on the band (its rows scattered over the threads) or the mode's loop."""
    from foamlab.render import renderer
    from foamlab.render.params import resolve

    scene, state = slide
    for mode in ("paper", "path"):
        p = resolve(scene, state, width=40, height=29, samples=2, overrides={"mode": mode, "denoise": False})
        frame = renderer.prepare(scene, state, p)
        images = [renderer.render_frame(frame, band=b) for b in (1, 5, 8, 29)]
        for img in images[1:]:
            assert np.array_equal(img, images[0]), mode


def test_each_thread_walks_with_its_own_mailbox(slide):
    """The per-thread mailboxes (shading.thread_work_nb): a thread's row of the render's array is
    its walks' mailbox, written through; a render's image does not depend on how many threads
    share the rows (a thread taking another's row, or stamps read across rows, would drop spheres
    from walks); a row that does not fit the spheres gives a fresh zeroed mailbox."""
    import numba

    from foamlab.render import renderer
    from foamlab.render.params import resolve
    from foamlab.render.shading import mailboxes, thread_work_nb

    boxes = mailboxes(10)
    assert boxes.shape == (numba.get_num_threads(), 11) and not boxes.any()
    w = thread_work_nb(boxes, 10)
    w[13][0] = 5
    assert boxes[0, 0] == 5  # outside a parallel region: thread 0's row
    fresh = thread_work_nb(boxes, 12)[13]
    assert fresh.shape == (13,) and not fresh.any() and boxes[0, 0] == 5
    scene, state = slide
    n0 = numba.get_num_threads()
    try:
        for mode in ("paper", "path"):
            p = resolve(scene, state, width=40, height=29, samples=2, overrides={"mode": mode, "denoise": False})
            frame = renderer.prepare(scene, state, p)
            images = []
            for n in sorted({1, n0}):
                numba.set_num_threads(n)
                images.append(renderer.render_frame(frame, band=29))
            assert all(np.array_equal(img, images[0]) for img in images), mode
            # a fresh mailbox for every row (a mailbox array that fits no geometry) renders the same
            fresh_rows = np.zeros((29, 40, 3))
            sa, sb = renderer.strata(2)
            args = frame.kernel_args()
            if mode == "paper":
                renderer.render_rows(0, 29, 0, 40, 29, sa, sb, 0, 2, p.seed, frame.cam, *args,
                                     fresh_rows, np.zeros((1, 1), np.int64))
            else:
                from foamlab.render.path import render_rows_path

                render_rows_path(0, 29, 0, 40, 29, sa, sb, 0, 2, p.seed, frame.cam, *args[:5], frame.envd,
                                 args[5], fresh_rows, np.zeros((1, 1), np.int64))
            expect = renderer.render_frame(frame, band=29)
            assert np.array_equal(images[0], expect), mode
            assert np.array_equal(renderer.apply_exposure(fresh_rows * (1.0 / 2), p.exposure),
                                  expect), mode
    finally:
        numba.set_num_threads(n0)
