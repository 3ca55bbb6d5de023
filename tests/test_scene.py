"""Presets: validation messages name the field and what is allowed; load -> save -> load is identity."""

import glob
import json
import os

import numpy as np
import pytest

from foamlab import PresetError, Scene

PRESETS = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "presets", "*.json")))


def test_shipped_presets_exist_and_load():
    names = {os.path.basename(p) for p in PRESETS}
    assert {"slide.json", "slide-3000.json", "glass.json", "wet.json", "dry.json"} <= names
    counts = {os.path.basename(p): Scene.load(p).initial_state().count for p in PRESETS}
    assert 600 <= counts["slide.json"] <= 800 and counts["slide-3000.json"] == 3000


@pytest.mark.parametrize("path", PRESETS)
def test_round_trip(path, tmp_path):
    s = Scene.load(path)
    out = tmp_path / "again.json"
    s.save(out)
    again = Scene.load(out)
    assert again == s
    assert json.loads(out.read_text()) == s.to_dict()


def test_glass_and_clusters_are_what_they_say():
    glass = Scene.load(next(p for p in PRESETS if p.endswith("glass.json")))
    assert any(o.__class__.__name__ == "Prism" for o in glass.objects)
    assert glass.foam.sources and glass.foam.rupture_rate > 0
    wet = Scene.load(next(p for p in PRESETS if p.endswith("wet.json")))
    dry = Scene.load(next(p for p in PRESETS if p.endswith("dry.json")))
    assert wet.foam.k_a == 0 and dry.foam.k_a / dry.foam.k_r >= 0.5


BAD = [
    ({"foam": {"k_air": 0}}, "foam.k_air", "> 0"),
    ({"foam": {"k_air": -1.0}}, "foam.k_air", "> 0"),
    ({"foam": {"k_r": "stiff"}}, "foam.k_r", "must be a number, got a string"),
    ({"foam": {"k_r": float("inf")}}, "foam.k_r", "finite"),
    ({"foam": {"gravity": [0, 0]}}, "foam.gravity", "a list of 3 numbers"),
    ({"foam": {"gravity": [0, 0, float("nan")]}}, "foam.gravity[2]", "finite"),
    ({"foam": {"k_v": -0.5}}, "foam.k_v", ">= 0"),
    ({"foam": {"rupture_rate": -1}}, "foam.rupture_rate", ">= 0"),
    ({"foam": {"viscosity": 1}}, "foam.viscosity", "allowed: k_r"),
    ({"colour": "red"}, "colour", "allowed: version"),
    ({"version": 2}, "version", "version 1"),
    ({"foam": {"initial": {"positions": [[0, 0, 0]], "radii": [0.0]}}}, "foam.initial.radii[0]", "> 0"),
    ({"foam": {"initial": {"positions": [[0, 0, 0], [1, 1, 1]], "radii": [1.0]}}}, "foam.initial.radii", "one radius per position"),
    ({"foam": {"initial": {"count": 10, "box": [[0, 0, 0], [1, 1, 1]]}}}, "foam.initial.radius_mean", "required"),
    ({"foam": {"initial": {"count": 10, "box": [[0, 0, 0], [1, -1, 1]], "radius_mean": 1}}}, "foam.initial.box", "below"),
    ({"foam": {"sources": [{"rate": 1, "box": [[0, 0, 0], [1, 1, 1]], "radius_mean": -1}]}}, "foam.sources[0].radius_mean", "> 0"),
    ({"objects": [{"kind": "cone"}]}, "objects[0].kind", "allowed kinds: plane, sphere, box, prism, convex"),
    ({"objects": [{"radius": 1}]}, "objects[0].kind", "missing"),
    ({"objects": [{"kind": "sphere", "radius": 0}]}, "objects[0].radius", "> 0"),
    ({"objects": [{"kind": "sphere", "centre": [0, 0, 0]}]}, "objects[0].centre", "unknown field"),
    ({"objects": [{"kind": "plane", "normal": [0, 0, 0]}]}, "objects[0].normal", "non-zero"),
    ({"objects": [{"kind": "box", "min": [0, 0, 0], "max": [1, 0, 1]}]}, "objects[0]", "below"),
    ({"objects": [{"kind": "prism", "sides": 2}]}, "objects[0].sides", ">= 3"),
    ({"objects": [{"kind": "plane", "k_of": -1}]}, "objects[0].k_of", ">= 0"),
    ({"objects": [{"kind": "plane", "appearance": "shiny"}]}, "objects[0].appearance", "opaque"),
    ({"objects": [{"kind": "convex", "planes": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}]}, "objects[0].planes", "at least 4"),
    ({"objects": [{"kind": "convex", "planes": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 1, 1, -1]]}]}, "objects[0].planes", "not closed"),
    ({"objects": [{"kind": "convex", "planes": [[1, 0, 0, 1], [-1, 0, 0, 0], [0, 1, 0, 0], [0, -1, 0, -1], [0, 0, 1, 0], [0, 0, -1, -1]]}]}, "objects[0].planes", "empty"),
    ({"accuracy": "fast"}, "accuracy", "draft"),
    ({"accuracy": {"integrator": "rk99"}}, "accuracy.integrator", "euler"),
    ({"accuracy": {"dt": 0}}, "accuracy.dt", "> 0"),
    ({"accuracy": {"max_move": 2}}, "accuracy.max_move", "<= 1"),
    ({"frame_rate": 0}, "frame_rate", "> 0"),
]


@pytest.mark.parametrize("d,path,allowed", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_validation_errors_name_field_and_allowed(d, path, allowed):
    with pytest.raises(PresetError) as e:
        Scene.from_dict(d)
    assert e.value.path == path
    assert str(e.value).startswith(path + ":")
    assert allowed in str(e.value)
    assert isinstance(e.value, ValueError)


def test_bad_files(tmp_path):
    with pytest.raises(PresetError, match="cannot read"):
        Scene.load(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text("{ not json")
    with pytest.raises(PresetError, match="not valid JSON"):
        Scene.load(tmp_path / "broken.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(PresetError, match="JSON object"):
        Scene.load(tmp_path / "list.json")


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    s = Scene.from_dict({"name": "first"})
    p = tmp_path / "a.json"
    s.save(p)
    before = p.read_text()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        Scene.from_dict({"name": "second"}).save(p)
    assert p.read_text() == before
    assert [f.name for f in tmp_path.iterdir()] == ["a.json"]  # no temporary left behind


def test_numpy_values_are_accepted():
    s = Scene.from_dict({"foam": {"gravity": np.array([0.0, 0.0, -1.0]), "k_r": np.float32(2.0)}})
    assert s.foam.gravity == (0.0, 0.0, -1.0) and s.foam.k_r == 2.0


def test_packing_is_seeded_and_inside_its_box():
    d = {"foam": {"initial": {"count": 500, "box": [[0, 0, 0], [10, 5, 4]], "radius_mean": 0.4,
                              "radius_std": 0.1, "seed": 3}}}
    a, b = Scene.from_dict(d).initial_state(), Scene.from_dict(d).initial_state()
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.count == 500 and np.all(a.positions >= 0) and np.all(a.positions <= [10, 5, 4])
    assert np.all(a.radii > 0)
