"""bench versus: a git revision's simulator imported beside this checkout's and stepped in turn."""

import shutil
import subprocess

import numpy as np
import pytest

from foamlab.bench import REPO, versus
from foamlab.cliutil import UsageError


def _git_ok() -> bool:
    if shutil.which("git") is None:
        return False
    r = subprocess.run(["git", "-C", REPO, "rev-parse", "--verify", "HEAD"], capture_output=True, check=False)
    return r.returncode == 0


pytestmark = pytest.mark.skipif(not _git_ok(), reason="needs git and a git checkout of foamlab")


def test_a_bad_revision_names_the_argument(tmp_path):
    with pytest.raises(UsageError, match="REV"):
        versus.checkout_package("no-such-revision-xyz", str(tmp_path))


def test_head_against_this_checkout_steps_both_and_compares_them():
    rows = versus.compare("HEAD", sizes=(60,), levels=("draft",), turns=2)
    (r,) = rows
    assert r["what"] == "foam" and r["n"] == 60 and r["level"] == "draft"
    assert np.isfinite(r["ratio"]) and r["ratio"] > 0 and r["ms"] > 0 and r["rev_ms"] > 0
    clean = subprocess.run(["git", "-C", REPO, "diff", "--quiet", "HEAD", "--", "foamlab"],
                           check=False).returncode == 0
    if clean:  # the same code on both sides: the same numbers, bubble for bubble
        assert r["apart"] == 0.0
    assert not [m for m in __import__("sys").modules if m.startswith(versus.PACKAGE)]  # unloaded


def test_the_lammps_scene_steps_beside_the_foam():
    rows = versus.compare("HEAD", sizes=(60,), levels=("draft",), turns=2, lammps=True)
    assert [(r["what"], r["level"]) for r in rows] == [("foam", "draft"), ("lammps", "same step")]
    r = rows[1]
    assert np.isfinite(r["ratio"]) and r["ms"] > 0 and r["rev_ms"] > 0
    clean = subprocess.run(["git", "-C", REPO, "diff", "--quiet", "HEAD", "--", "foamlab"],
                           check=False).returncode == 0
    if clean:
        assert r["apart"] == 0.0


def test_a_revision_before_lammps_scene_builds_it_from_foam_scene():
    from types import SimpleNamespace

    from foamlab.bench.sim import LAMMPS_SAME, foam_scene, lammps_scene

    seen = {}

    def old_foam_scene(n, accuracy, **kw):
        seen.update(kw, n=n, accuracy=accuracy)
        return foam_scene(n, accuracy, **kw)

    sc = versus._rev_scene("OLD", SimpleNamespace(foam_scene=old_foam_scene), "lammps", 50, "same step")
    assert seen == {"n": 50, "accuracy": LAMMPS_SAME, "k_a": 0.0, "k_v": 0.0, "objects": False,
                    "gravity": (0.0, 0.0, 0.0)}
    assert sc.to_dict() == lammps_scene(50).to_dict()
