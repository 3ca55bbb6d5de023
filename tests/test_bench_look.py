"""bench look: FLIP and SSIM as used, the side-by-side picture, the quick run with a stand-in
reference (no Mitsuba needed), and the one-line message when the reference extra is missing."""

import importlib.util
import os
import sys

import numpy as np
import pytest

from foamlab import cli
from foamlab.bench import look


def _have(name):
    return importlib.util.find_spec(name) is not None


needs_flip = pytest.mark.skipif(not _have("flip_evaluator"),
                                reason="flip-evaluator not installed (pip install -e '.[reference]')")
needs_ssim = pytest.mark.skipif(not _have("skimage"),
                                reason="scikit-image not installed (pip install -e '.[reference]')")
needs_pil = pytest.mark.skipif(not _have("PIL"), reason="pillow not installed")


def _picture(h=64, w=80, seed=0):
    """A smooth picture with some structure (sRGB floats in [0, 1])."""
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    rng = np.random.default_rng(seed)
    img = np.stack([0.2 + 0.6 * x, 0.3 + 0.4 * y, 0.5 + 0.3 * np.sin(6 * x) * y], axis=-1)
    img += 0.02 * rng.standard_normal(img.shape)
    return np.clip(img, 0, 1).astype(np.float32)


# ----------------------------------------------------------------------------- the metrics

@needs_flip
def test_flip_of_identical_images_is_zero():
    a = _picture()
    mean, p95, err = look.flip_stats(a, a.copy())
    assert mean == 0.0 and p95 == 0.0
    assert err.shape == a.shape[:2] and np.all(err == 0)


@needs_flip
def test_flip_of_very_different_images_is_large():
    a = _picture()
    inverted = 1.0 - a
    mean, p95, _ = look.flip_stats(a, inverted)
    assert mean > 0.5 and p95 > 0.5
    small, _, _ = look.flip_stats(a, np.clip(a + 0.01, 0, 1))
    assert small < 0.1 * mean  # a slight change scores far lower


@needs_flip
def test_flip_p95_is_the_95th_percentile_and_at_least_the_mean():
    a = _picture()
    b = a.copy()
    b[10:30, 20:50] = 1.0 - b[10:30, 20:50]  # a local difference: a skewed error map
    mean, p95, err = look.flip_stats(a, b)
    assert p95 >= mean > 0
    assert p95 == pytest.approx(float(np.percentile(err, 95)))
    assert mean == pytest.approx(float(err.mean()), rel=1e-4)


@needs_ssim
def test_ssim_of_identical_images_is_one_and_of_different_ones_less():
    a = _picture()
    assert look.ssim(a, a.copy()) == pytest.approx(1.0, abs=1e-12)
    assert look.ssim(a, _picture(seed=1)) < 0.999
    assert look.ssim(a, 1.0 - a) < 0.5


def test_to_srgb_uses_the_presets_tone_map_and_the_srgb_curve():
    from foamlab.render.image import to_srgb8

    lin = np.linspace(0, 4, 60).reshape(4, 5, 3)
    for kind in ("aces", "reinhard", "clamp"):
        s = look.to_srgb(lin, kind)
        assert s.dtype == np.float32 and s.min() >= 0 and s.max() <= 1
        assert np.array_equal(look.to_uint8(s), to_srgb8(lin, kind))
    assert not np.allclose(look.to_srgb(lin, "aces"), look.to_srgb(lin, "reinhard"))


# ---------------------------------------------------------------------------- the picture

@needs_pil
def test_side_by_side_has_its_panels_of_the_right_size_in_order():
    h, w = 50, 70
    paper = np.full((h, w, 3), 0.2, np.float32)
    path = np.full((h, w, 3), 0.5, np.float32)
    ref = np.full((h, w, 3), 0.8, np.float32)
    err = np.tile(np.linspace(0, 1, w, dtype=np.float32), (h, 1))
    img = look.side_by_side([paper, path, ref], err, labels=("a", "b", "c", "d"), caption="caption")
    assert img.dtype == np.uint8
    assert img.shape == (look.LABEL_H + h + look.BAR_H, 4 * w + 3 * look.GAP, 3)
    for i, expect in enumerate((look.to_uint8(paper), look.to_uint8(path), look.to_uint8(ref), look.magma(err))):
        x0, y0, x1, y1 = look.panel_box(i, w, h)
        assert (x1 - x0, y1 - y0) == (w, h)
        assert np.array_equal(img[y0:y1, x0:x1], expect), f"panel {i}"
    assert look.magma(np.array([0.0]))[0].tolist() != look.magma(np.array([1.0]))[0].tolist()


# ------------------------------------------------------------------------- the quick bench

def test_look_table_puts_each_figure_under_its_heading():
    row = {"preset": "slide", "seconds": 2.0, "bubbles": 700, "samples": 16, "ref_samples": 64,
           "paper_flip": 0.25, "paper_ssim": 0.5, "paper_s": 2.0, "path_samples": 9, "path_s": 1.9,
           "path_flip": 0.1, "path_ssim": 0.7, "ref_s": 50.0}
    head, _, line = look.look_table([row]).splitlines()
    cells = dict(zip([c.strip() for c in head.strip("|").split("|")],
                     [c.strip() for c in line.strip("|").split("|")]))
    assert cells == {"preset": "slide", "frame s": "2", "bubbles": "700", "ref spp": "64",
                     "reference s": "50.0", "paper spp": "16", "paper s": "2", "paper FLIP": "0.25",
                     "paper SSIM": "0.5", "path spp": "9", "path s": "1.9", "path FLIP": "0.1",
                     "path SSIM": "0.7", "path / paper FLIP": "0.4"}


def test_reference_seed_goes_in_as_keyword_or_as_the_scenes_render_seed():
    from foamlab import Scene

    seen = []

    def no_seed(scene, state, width, height, samples, max_depth=None):
        seen.append(scene.render.get("seed", 0))
        return np.zeros((height, width, 3))

    def with_seed(scene, state, width, height, samples, max_depth=None, seed=0):
        seen.append(seed)
        return np.zeros((height, width, 3))

    scene = Scene.from_dict({"name": "x"})
    for fn in (no_seed, with_seed):
        look.call_reference(fn, scene, None, 4, 3, 1, None, seed=1)
    assert seen == [1, 1]
    with pytest.raises(ValueError, match="shape"):
        look.call_reference(lambda *a, **k: np.zeros((2, 2, 3)), scene, None, 4, 3, 1, None)


@needs_flip
@needs_ssim
@needs_pil
def test_quick_bench_with_a_stand_in_reference_writes_the_table_and_images(tmp_path, monkeypatch, capsys):
    from foamlab.render.params import resolve

    calls = []

    def stand_in(scene, state, width, height, samples, max_depth=None, seed=0):
        calls.append((width, height, samples, seed, scene.render.get("camera"), scene, state))
        rng = np.random.default_rng(seed)
        y = np.linspace(0.1, 0.9, height)[:, None, None]
        return np.broadcast_to(y, (height, width, 3)) + 0.05 * rng.random((height, width, 3))

    monkeypatch.setattr(look, "default_reference", lambda: stand_in)
    assert cli.main(["bench", "look", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    w, h = look.QUICK["width"], look.QUICK["height"]
    presets = look.QUICK["presets"]

    md = (tmp_path / "look.md").read_text()
    assert "| preset | frame s | bubbles |" in md and "stand-in stand_in" in md
    assert f"size {w}x{h}" in md
    for name in presets:
        row = next(line for line in md.splitlines() if line.startswith(f"| {name} | "))
        cells = row.split("|")
        for flip_mean, s in ((float(cells[8]), float(cells[9])), (float(cells[12]), float(cells[13]))):
            assert 0 < flip_mean <= 1 and -1 <= s < 1
        assert int(cells[10]) >= 1  # path mode's samples
        # paired with paper runs, the chosen path run fits paper mode's time (or has one sample)
        cost = float(md.split(f"### {name}\n")[1].split("paired paper runs' time")[0].rsplit("took ", 1)[1]
                     .split(" of")[0])
        assert cost <= 1.0 or int(cells[10]) == 1
        assert f"| {name} | " in out  # the printed table
        from PIL import Image

        with Image.open(tmp_path / "img" / f"look-{name}.png") as im:
            assert im.size == (4 * w + 3 * look.GAP, look.LABEL_H + h + look.BAR_H)
    assert "reference, seed 1 vs 0" in md
    assert not any(f.startswith(".tmp") for f in os.listdir(tmp_path))

    # the reference was asked for the bench's size and an explicit camera, the one foamlab used
    big = [c for c in calls if (c[0], c[1]) == (w, h)]
    assert {c[2] for c in big} == {look.QUICK["ref_samples"]}
    assert {c[3] for c in big} == {0, 1}
    for width, height, _, _, cam, scene, state in big:
        assert cam is not None and "position" in cam
        assert resolve(scene, state, width=width, height=height).camera["position"] == cam["position"]


# ------------------------------------------------------------------------ without the extra

@pytest.mark.parametrize("module", ["flip_evaluator", "skimage", "mitsuba"])
def test_missing_extra_one_line_and_exit_2(module, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, module, None)  # import now raises ImportError
    assert cli.main(["bench", "look", "--quick"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "pip install -e '.[reference]'" in err
    others = {"flip_evaluator", "skimage"} - {module}
    if all(_have(o) for o in others):
        assert module in err


def test_bad_option_one_line_and_exit_2(capsys):
    assert cli.main(["bench", "look", "--presets", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope" in err


@needs_flip
@needs_ssim
@needs_pil
@pytest.mark.skipif(not _have("mitsuba"), reason="Mitsuba not installed (pip install -e '.[reference]')")
def test_quick_bench_with_the_real_reference_on_a_tiny_image(tmp_path):
    """The bench with Mitsuba itself (one preset, 48x36, no sweep): the reference is found, its
    variant and depth are recorded, and it differs from foamlab's picture but not wildly in size."""
    argv = ["bench", "look", "--quick", "--presets", "dry", "--sweep-presets", "", "--width", "48",
            "--height", "36", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    md = (tmp_path / "look.md").read_text()
    assert "reference: Mitsuba" in md and "variant" in md and "stand-in" not in md
    cells = next(line for line in md.splitlines() if line.startswith("| dry | ")).split("|")
    for flip_mean, s in ((float(cells[8]), float(cells[9])), (float(cells[12]), float(cells[13]))):
        assert 0 < flip_mean <= 1 and -1 <= s < 1
    assert (tmp_path / "img" / "look-dry.png").is_file()


@needs_flip
@needs_ssim
@needs_pil
def test_reference_cache_reuses_the_same_reference_and_only_that(tmp_path, monkeypatch):
    calls = []

    def stand_in(scene, state, width, height, samples, max_depth=None, seed=0):
        calls.append((width, height, samples, seed))
        rng = np.random.default_rng(seed)
        return 0.3 + 0.1 * rng.random((height, width, 3))

    monkeypatch.setattr(look, "default_reference", lambda: stand_in)
    cache = tmp_path / "cache"
    base = ["bench", "look", "--quick", "--presets", "dry", "--width", "24", "--height", "18",
            "--sweep-presets", ""]
    runs = []

    def run(*extra, cached=True):
        runs.append(1)
        out = tmp_path / f"out{len(runs)}"
        out.mkdir()
        calls.clear()
        assert cli.main([*base, "--out", str(out), *extra, *(["--ref-cache", str(cache)] if cached else [])]) == 0
        return [c for c in calls if c[:2] == (24, 18)], (out / "look.md").read_text()

    first, md1 = run()
    assert [c[2:] for c in first] == [(look.QUICK["ref_samples"], 0)] and len(os.listdir(cache)) == 1
    again, md2 = run()
    assert again == [] and "from the cache" in md2  # the same reference: not rendered again
    row = [line for line in md2.splitlines() if line.startswith("| dry | ")][0].split("|")
    row1 = [line for line in md1.splitlines() if line.startswith("| dry | ")][0].split("|")
    assert row[5] == row1[5] and row[8] == row1[8]  # its time and paper mode's FLIP against it
    more, _ = run("--ref-samples", "2")  # other settings: another reference
    assert [c[2:] for c in more] == [(2, 0)] and len(os.listdir(cache)) == 2
    fresh, _ = run("--no-ref-cache", cached=False)
    assert len(fresh) == 1


def test_reference_cache_options_are_checked(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert cli.main(["bench", "look", "--ref-cache", str(f)]) == 2
    assert "--ref-cache" in capsys.readouterr().err
    assert cli.main(["bench", "look", "--ref-cache", str(tmp_path), "--no-ref-cache"]) == 2
    assert "choose one" in capsys.readouterr().err


# ------------------------------------------------------------------------ path mode's budget

def _costed(per_sample, setup=0.0):
    runs = []

    def run(spp):
        runs.append(spp)
        return f"img{spp}", setup + per_sample * spp, 1
    return run, runs


@pytest.mark.parametrize("first, per_sample, want", [
    (3, 0.5, 4),    # 1.5 s of 2.1: more fit, and the run with 4 (2.0 s) is kept
    (5, 0.5, 4),    # ran over (2.5 s): down to 4
    (9, 0.5, 4),    # far over: to what the time gives, 4
    (4, 0.5, 4),    # 2.0 s: fits, within 85 %
    (2, 1.9, 1),    # one sample is 1.9 s: 1 (2 ran over)
    (1, 3.0, 1),    # even one sample is over: one sample, reported as it is
])
def test_path_budget_keeps_the_most_samples_that_fit(first, per_sample, want):
    run, runs = _costed(per_sample)
    spp, img, t, _n = look.fit_budget(run, first, run(first), 2.1)
    assert spp == want and img == f"img{want}" and t == per_sample * want
    assert t <= 2.1 or want == 1
    assert len(runs) <= 4


def test_path_budget_does_not_keep_a_larger_run_over_the_budget():
    """A noisy machine: the estimate from the first run says 5 fit, but the run with 5 took longer
    than the budget; the first run, which fit, stays."""
    times = {3: 1.5, 5: 2.7}
    spp, img, t, _n = look.fit_budget(lambda s: (f"img{s}", times[s], 1), 3, ("img3", 1.5, 1), 2.6)
    assert (spp, img, t) == (3, "img3", 1.5)
