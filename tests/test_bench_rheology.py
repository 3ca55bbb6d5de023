"""bench rheology: its fits against synthetic data with known answers, and its quick run."""

import itertools
import math

import numpy as np
import pytest

from foamlab.bench import rheology as rh


def test_herschel_bulkley_fit_recovers_known_parameters():
    rng = np.random.default_rng(0)
    rates = np.geomspace(1e-4, 1e-1, 7)
    true = (0.004, 0.05, 0.45)
    sigma = true[0] + true[1] * rates ** true[2]
    err = 0.02 * sigma
    rows = [{"rate": r, "sigma": s + e * rng.standard_normal(), "err": e}
            for r, s, e in zip(rates, sigma, err)]
    fit = rh.herschel_bulkley(rows)
    for key, value in zip(("sigma_y", "K", "n"), true):
        assert abs(fit[key] - value) < 4 * fit[key + "_err"] + 1e-12, (key, fit)
    assert 0 < fit["chi2_dof"] < 5


def test_jamming_fit_recovers_phi_j_from_a_linear_pressure():
    rows = [{"phi": p, "P": max(0.0, 0.12 * (p - 0.645)), "z": 6.0 + 8.0 * math.sqrt(max(p - 0.645, 0))}
            for p in (0.60, 0.62, 0.66, 0.70, 0.75, 0.80)]
    fit = rh.fit_jamming(rows)
    assert fit["phi_J"] == pytest.approx(0.645, abs=1e-9)
    assert fit["p0"] == pytest.approx(0.12, rel=1e-9)
    assert fit["z0"] == pytest.approx(8.0, rel=1e-9)
    assert fit["jammed"] == 4
    # one packing of two at a volume fraction jammed: only it counts, not the mean of the two
    rows += [{"phi": 0.65, "P": 0.12 * 0.005, "z": 6.0 + 8.0 * math.sqrt(0.005)},
             {"phi": 0.65, "P": 1e-12, "z": 0.0}]
    assert rh.fit_jamming(rows)["phi_J"] == pytest.approx(0.645, abs=1e-9)


def test_power_law_fit_recovers_the_exponent():
    x = np.geomspace(0.01, 0.3, 6)
    a, b, err = rh.power_law(x, 0.3 * x ** 0.5)
    assert b == pytest.approx(0.5, abs=1e-9) and a == pytest.approx(0.3, rel=1e-9) and err < 1e-9


def test_packing_has_the_asked_volume_fraction_and_mixture():
    st, side = rh.packing(200, 0.7, 3)
    assert np.sum(4 / 3 * np.pi * st.radii ** 3) / side ** 3 == pytest.approx(0.7)
    assert sorted(set(st.radii.tolist())) == [1.0, 1.4] and (st.radii == 1.0).sum() == 100
    assert st.positions.min() >= 0 and st.positions.max() <= side


def test_quick_run_writes_consistent_tables(tmp_path, capsys):
    assert rh.run(["--quick", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "rheology.md").read_text()
    for heading in ("## 1. Jamming", "## 2. Static shear modulus", "## 3. Flow curve",
                    "## 4. Attraction"):
        assert heading in md
    # the jammed packings' pressure grows with phi, the loosest is (nearly) unjammed: a real
    # quench, not numbers made up
    rows = [line.split("|")[1:-1] for line in md.splitlines() if line.startswith("| 0.")]
    jam = [(float(r[0]), float(r[2])) for r in rows if len(r) == 9]
    assert len(jam) == len(rh.QUICK["phis"])
    P = [p for _, p in sorted(jam)]
    assert all(b > a for a, b in itertools.pairwise(P))
    assert (tmp_path / "img" / "rheology.png").exists()
    # the saved raw results give the same page again without simulating
    again = tmp_path / "again"
    (again / "img").mkdir(parents=True)
    assert rh.run(["--from-json", str(tmp_path / "rheology.json"), "--out", str(again)]) == 0
    assert (again / "rheology.md").read_text() == md


def test_bad_out_folder_is_refused(tmp_path):
    from foamlab.cliutil import UsageError

    with pytest.raises((UsageError, SystemExit)):
        rh.run(["--quick", "--out", str(tmp_path / "missing")])
