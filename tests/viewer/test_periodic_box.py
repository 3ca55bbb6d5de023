"""The lab's 3D view draws a periodic scene's box as a wireframe (foamlab/viewer/scene_view.py): on
a viser server of its own, and in a lab running a periodic preset (no browser)."""

import json

import numpy as np
import pytest

from foamlab.scene import Scene
from foamlab.viewer.scene_view import SceneView, box_edges

from .conftest import wait_until

BOX = [[-1.0, 0.0, 0.5], [3.0, 5.0, 6.5]]


@pytest.fixture
def server():
    viser = pytest.importorskip("viser")
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def scene(periodic=True):
    d = {"foam": {"initial": {"count": 10, "box": BOX, "radius_mean": 0.4}},
         "objects": [{"kind": "plane", "point": [0, 0, 0.5], "normal": [0, 0, 1]}]}
    if periodic:
        d["periodic"] = {"box": BOX, "axes": [True, True, False]}
    return Scene.from_dict(d)


def lines(view):
    return [h for h in view._static_handles if type(h).__name__ == "LineSegmentsHandle"]


def test_box_edges_are_the_twelve_edges_of_the_box():
    e = box_edges(*BOX)
    assert e.shape == (12, 2, 3)
    lo, hi = np.array(BOX[0]), np.array(BOX[1])
    for a, b in e:
        assert np.all((np.isclose(a, lo) | np.isclose(a, hi)) & (np.isclose(b, lo) | np.isclose(b, hi)))
        d = np.abs(b - a)
        assert np.count_nonzero(d) == 1 and np.isclose(d.max(), (hi - lo)[np.argmax(d)])
    dirs = np.argmax(np.abs(e[:, 1] - e[:, 0]), axis=1)
    assert np.bincount(dirs).tolist() == [4, 4, 4]
    assert len({tuple(np.round(np.sort(s, axis=0).ravel(), 9)) for s in e}) == 12


def test_a_periodic_scene_shows_its_box_as_thin_lines_and_a_plain_one_does_not(server):
    view = SceneView(server, sphere_detail=0)
    view.show_objects(scene())
    (h,) = lines(view)
    np.testing.assert_allclose(np.asarray(h.points), box_edges(*BOX))
    view.show_objects(scene())  # a preset loaded again: replaced, not drawn twice
    assert len(lines(view)) == 1
    view.show_objects(scene(periodic=False))
    assert lines(view) == []


def test_the_lab_runs_a_periodic_preset_shows_its_box_and_renders_its_tile(make_lab, presets):
    """A lab (no browser) on a periodic preset: the box drawn, Render makes a picture of the tile."""
    d = {"name": "periodic", "frame_rate": 25.0,
         "foam": {"k_r": 1.0, "k_a": 0.1, "k_v": 0.5, "k_air": 0.2,
                  "initial": {"count": 40, "box": [[0, 0, 0], [3, 3, 3]], "radius_mean": 0.3, "seed": 1}},
         "periodic": {"box": [[0, 0, 0], [3, 3, 3]]}, "accuracy": "draft",
         "render": {"width": 48, "height": 32, "samples": 1}}
    (presets / "periodic.json").write_text(json.dumps(d))
    lab = make_lab("periodic")
    (h,) = lines(lab.view)
    np.testing.assert_allclose(np.asarray(h.points), box_edges([0, 0, 0], [3, 3, 3]))
    lab.panel.render_button.value = True
    wait_until(lambda: lab.render_result is not None, timeout=120, what="the render")
    img = lab.render_result.image
    assert img.shape == (32, 48, 3) and np.all(np.isfinite(img)) and img.std() > 0
