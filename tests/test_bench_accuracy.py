"""bench accuracy's simulation study spread over a Dask cluster (--workers): the same rows as in
this process, and its options checked."""

import importlib.util
import os

import pytest

from foamlab import cli
from foamlab.bench import accuracy
from foamlab.scene import Scene

needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="dask.distributed not installed (pip install -e '.[farm]')")

SMALL = dict(accuracy.QUICK, seconds=0.04, repeats=1, dts=(0.02, 0.01), tols=(1e-2,), sweeps=(4,),
             cg_tols=(1e-3,), skins=(0.6,), ref_tol=1e-5, check_tol=1e-4)


@needs_dask
def test_settings_on_a_local_cluster_give_the_rows_of_this_process(monkeypatch):
    from foamlab.animation.farm import DaskFarm

    monkeypatch.setattr(accuracy, "study_scenes", lambda: {"dry": _dry()})
    here, refs = accuracy.sim_study(SMALL, lambda s: None)
    farm = DaskFarm(workers=2)
    try:
        there, refs2 = accuracy.sim_study(SMALL, lambda s: None, farm)
    finally:
        farm.close()
    assert [(r["method"], r["setting"]) for r in here] == [(r["method"], r["setting"]) for r in there]
    assert len(here) == len(accuracy.settings(SMALL))
    for a, b in zip(here, there):
        assert a["steps"] == b["steps"] and a["failed"] == b["failed"]
        assert b["rms_err"] == pytest.approx(a["rms_err"], rel=1e-6, abs=1e-12)
        assert b["wall_s"] > 0


def _dry():
    return Scene.load(os.path.join(accuracy.REPO, "presets", "dry.json"))


@pytest.mark.parametrize("argv, word", [(["--workers", "0"], "--workers"),
                                        (["--workers", "2", "--scheduler", "tcp://x:1"], "--scheduler")])
def test_bad_farm_options_one_line_and_exit_2(argv, word, capsys):
    assert cli.main(["bench", "accuracy", "--quick", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err


def test_stiffness_variants_change_only_the_attraction_and_keep_the_presets():
    import json

    variants = accuracy.stiffness_variants()
    for family in ("slide", "dry"):
        with open(os.path.join(accuracy.REPO, "presets", f"{family}.json")) as f:
            preset = json.load(f)
        mine = [(label, s) for fam, label, s in variants if fam == family]
        marked = [s for label, s in mine if "(preset)" in label]
        assert len(marked) == 1 and marked[0].to_dict()["foam"] == Scene.from_dict(preset).to_dict()["foam"]
        for label, s in mine:
            d = s.to_dict()
            if "before" in label:
                continue
            assert {k: v for k, v in d["foam"].items() if k != "k_a"} == \
                {k: v for k, v in Scene.from_dict(preset).to_dict()["foam"].items() if k != "k_a"}
            assert label.startswith(f"k_a/k_r {d['foam']['k_a'] / d['foam']['k_r']:g}")
    before = [s for fam, label, s in variants if "before" in label]
    assert len(before) == 1
    foam = before[0].to_dict()["foam"]
    assert foam["k_a"] == 2.0 and abs(sum(g * g for g in foam["gravity"]) - 1.0) < 1e-5


def test_stiffness_study_rows_and_section():
    dry = _dry()
    d = dry.to_dict()
    d["foam"]["k_a"] = 8.0
    cfg = dict(SMALL, stiff_tol=1e-5, stiff_check_tol=1e-4, stiff_frames_s=0.12)
    rows = accuracy.stiffness_study(cfg, lambda s: None,
                                    [("dry", "k_a/k_r 0.8", Scene.from_dict(d)),
                                     ("dry", "k_a/k_r 6.4 (preset)", dry)])
    assert [(r["variant"], r["level"]) for r in rows] == [
        (v, lv) for v in ("k_a/k_r 0.8", "k_a/k_r 6.4 (preset)") for lv in accuracy.LEVELS]
    for v in ("k_a/k_r 0.8", "k_a/k_r 6.4 (preset)"):
        by = {r["level"]: r for r in rows if r["variant"] == v}
        # the levels' own contract (foamlab.sim.accuracy): tighter control, more steps, less error
        assert by["draft"]["steps_per_frame"] < by["accurate"]["steps_per_frame"]
        assert by["accurate"]["rms_err"] < by["draft"]["rms_err"]
        assert by["draft"]["gravity_number"] == 0.0  # dry has no gravity
        # a frame's steps are whole steps over the window's frames
        frames = cfg["stiff_frames_s"] * dry.frame_rate
        assert abs(by["balanced"]["steps_per_frame"] * frames - round(by["balanced"]["steps_per_frame"] * frames)) < 1e-9
    md = accuracy.stiffness_markdown(cfg, rows)
    assert "## Stiffness against steps" in md and md.count("| dry |") == 6
    assert "from `k_a / k_r` 0.8 to 6.4" in md
