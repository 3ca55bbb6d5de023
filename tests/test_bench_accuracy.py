"""bench accuracy's simulation study spread over a Dask cluster (--workers): the same rows as in
this process, and its options checked."""

import importlib.util

import pytest

from foamlab import cli
from foamlab.bench import accuracy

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
    import os

    from foamlab.scene import Scene

    return Scene.load(os.path.join(accuracy.REPO, "presets", "dry.json"))


@pytest.mark.parametrize("argv, word", [(["--workers", "0"], "--workers"),
                                        (["--workers", "2", "--scheduler", "tcp://x:1"], "--scheduler")])
def test_bad_farm_options_one_line_and_exit_2(argv, word, capsys):
    assert cli.main(["bench", "accuracy", "--quick", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err
