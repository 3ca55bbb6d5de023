"""A render within a time limit (foamlab/render/renderer.py ``time_limited``): passes of the
preset's samples with seeds seed, seed + 1, ..., averaged; the stopping rule; bad limits."""

from dataclasses import replace

import numpy as np
import pytest

from foamlab.errors import PresetError
from foamlab.render import renderer
from foamlab.render.params import resolve
from foamlab.scene import Scene
from foamlab.state import FoamState


@pytest.fixture(scope="module")
def frame():
    sc = Scene.from_dict({"render": {"exposure": 0, "mode": "path", "denoise": False}})
    rng = np.random.default_rng(3)
    st = FoamState(rng.uniform(-1.5, 1.5, (25, 3)), rng.uniform(0.5, 0.8, 25))
    return renderer.prepare(sc, st, resolve(sc, st, width=20, height=14, samples=2))


def test_one_pass_is_the_plain_render_bit_for_bit(frame):
    img, passes = renderer.time_limited(frame, 1e-9)
    assert passes == 1
    assert np.array_equal(img, renderer.render_frame(frame))


def test_the_image_is_the_mean_of_its_passes_with_the_next_seeds(frame):
    img, passes = renderer.time_limited(frame, 0.3)  # passes of milliseconds each
    assert passes >= 2
    total = None
    for j in range(passes):
        one = renderer.render_frame(replace(frame, params=replace(frame.params, seed=frame.params.seed + j)))
        total = one if total is None else total + one
    assert np.array_equal(img, total * (1.0 / passes))
    # and it is not the one-pass image: more samples, another picture
    assert not np.array_equal(img, renderer.render_frame(frame))


def test_passes_stop_when_the_next_would_end_past_the_limit(frame, monkeypatch):
    """On a clock where each pass takes 1 s: 3.5 s allow three (the third ends at 3 s, a fourth
    would end at 4), 4.0 s four, and a limit shorter than a pass still renders one."""
    clock = [0.0]

    def one_second_pass(f, window=None, **kw):
        if window is not None:  # the one-pixel call that loads the kernels: before the clock starts
            return np.ones((1, 1, 3))
        clock[0] += 1.0
        return np.ones((f.params.height, f.params.width, 3))

    monkeypatch.setattr(renderer, "render_frame", one_second_pass)
    monkeypatch.setattr(renderer.time, "perf_counter", lambda: clock[0])
    seen = []
    for limit, want in ((3.5, 3), (4.0, 4), (0.2, 1)):
        img, passes = renderer.time_limited(frame, limit, progress=seen.append)
        assert passes == want and np.allclose(img, 1.0)
    assert seen[-1] == 1.0 and all(0 < f <= 1 for f in seen)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "10", True])
def test_bad_time_limits_are_refused(frame, bad):
    with pytest.raises(PresetError) as e:
        renderer.time_limited(frame, bad)
    assert e.value.path == "time_limit" and "seconds" in str(e.value)
