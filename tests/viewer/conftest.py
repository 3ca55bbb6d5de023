"""Fixtures for the viewer tests: a small preset folder and a running lab on a free port."""

import json
import time

import numpy as np
import pytest

SMALL = {
    "name": "small",
    "description": "fifty bubbles in a box",
    "frame_rate": 25.0,
    "foam": {"k_r": 1.0, "k_a": 0.1, "k_v": 0.5, "k_air": 0.2, "gravity": [0.0, 0.0, -0.3],
             "initial": {"count": 50, "box": [[-1, -1, 0.2], [1, 1, 1.4]], "radius_mean": 0.15,
                         "radius_std": 0.02, "seed": 1}},
    "objects": [{"kind": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
                {"kind": "box", "min": [-1.3, -1.3, -0.1], "max": [1.3, 1.3, 2.0]}],
    "accuracy": "draft",
    "render": {"width": 48, "height": 32, "samples": 1},
}


def small_preset(**foam_changes) -> dict:
    d = json.loads(json.dumps(SMALL))
    d["foam"].update(foam_changes)
    return d


@pytest.fixture
def presets(tmp_path):
    """presets/ with small.json, other.json (sources, 30 bubbles) and bad.json (k_air = 0)."""
    folder = tmp_path / "presets"
    folder.mkdir()
    (folder / "small.json").write_text(json.dumps(SMALL))
    other = small_preset(k_r=3.0, sources=[{"rate": 5.0, "box": [[-0.5, -0.5, 1.5], [0.5, 0.5, 1.8]],
                                            "radius_mean": 0.1}])
    other["name"] = "other"
    other["foam"]["initial"]["count"] = 30
    (folder / "other.json").write_text(json.dumps(other))
    bad = small_preset(k_air=0.0)
    (folder / "bad.json").write_text(json.dumps(bad))
    return folder


def wait_until(predicate, timeout=30.0, what="condition"):
    """Poll ``predicate`` until it is true or the deadline passes (then fail, saying what)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def make_lab(presets, tmp_path):
    from foamlab.viewer import FoamLab

    labs = []

    def make(preset="small", **options):
        options.setdefault("sphere_detail", 0)
        options.setdefault("shader_process", False)  # no compile process killed at every stop
        lab = FoamLab(presets / f"{preset}.json", port=0, presets_dir=presets,
                      snapshots_dir=tmp_path / "snapshots", log=lambda text: None, **options)
        labs.append(lab)
        assert lab.wait_for_frame(0, timeout=120) is not None
        return lab

    yield make
    for lab in labs:
        lab.stop()


def in_view(points, position, look_at, up, fov_deg, aspect=4 / 3):
    """Which of ``points`` (N, 3) lie inside a camera's view: ``fov_deg`` the vertical field of
    view, ``aspect`` the window's width over its height."""
    pos, look, up = (np.asarray(v, float) for v in (position, look_at, up))
    f = (look - pos) / np.linalg.norm(look - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.atleast_2d(np.asarray(points, float)) - pos
    z = d @ f
    th = np.tan(np.radians(fov_deg) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (z > 0) & (np.abs(d @ u / z) <= th) & (np.abs(d @ r / z) <= th * aspect)


def preset_in_view(scene, points):
    """:func:`in_view` through the preset camera a new tab of the lab gets, in a 4:3 window."""
    from foamlab.viewer.cameras import preset_camera

    cam = preset_camera(scene)
    return in_view(points, cam["position"], cam["look_at"], cam["up"], cam["fov"])

