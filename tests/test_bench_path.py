"""bench path: the cost and convergence study of path mode writes its table (and chart)."""

import importlib.util
import re

import pytest

from foamlab import cli


@pytest.mark.skipif(importlib.util.find_spec("flip_evaluator") is None, reason="needs the reference extra")
def test_quick_bench_path_writes_its_table(tmp_path, capsys):
    argv = ["bench", "path", "--quick", "--width", "64", "--height", "48", "--window", "24x16",
            "--spp", "1,16", "--ref-samples", "64", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    md = (tmp_path / "path.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("| 1 |") or line.startswith("| 16 |")]
    assert len(rows) == 2
    flip1, flip16 = (float(r.split("|")[2]) for r in rows)
    assert 0 < flip16 < flip1 < 1  # more samples, closer to the converged image
    assert "µs per sample per pixel" in md
    # the floor: another 64-sample image against the 64-sample converged one, below the 1-spp error
    m = re.search(r"The floor: another 64-sample image \(seed 2\) scores FLIP ([0-9.]+)", md)
    assert m is not None and 0 < float(m.group(1)) < flip1
    if importlib.util.find_spec("matplotlib") is not None:
        assert (tmp_path / "img" / "path-convergence.png").stat().st_size > 1000


@pytest.mark.parametrize("args,msg", [
    (["--window", "9x9x9"], "--window"),
    (["--window", "2000x10"], "--window"),
    (["--spp", "0,4"], "--spp"),
    (["--target", "2"], "--target"),
])
def test_bad_options_one_line_exit_2(args, msg, capsys):
    assert cli.main(["bench", "path", "--quick", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
