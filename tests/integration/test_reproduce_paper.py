"""scripts/reproduce_paper.py, run as a user runs it: Zhao & Qi Table 1 x the paper's boresight vs Table 2."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "reproduce_paper.py"

#: The two printed values that disagree (CONVENTIONS.md §4), as (image, column) -> |printed - computed| deg.
DISAGREEING = {("157", "omega_deg"): 0.168, ("155", "kappa_deg"): 0.268}
#: How close our deviations must be to CONVENTIONS.md §4's (printed there to 3 decimals).
DEVIATION_ATOL_DEG = 0.002
#: The median boresight implied row by row (CONVENTIONS.md §4, printed to 4 decimals).
MEDIAN_BORESIGHT_DEG = (-0.2450, -0.5984, 0.4938)
MEDIAN_ATOL_DEG = 0.00005 + 1e-9


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=cwd or ROOT,
                          timeout=120)


@pytest.fixture(scope="module")
def result():
    proc = _run("--json", cwd="/")  # from anywhere: the script finds its checkout
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_eight_of_ten_rows_agree(result):
    assert result["n_rows"] == 10
    assert result["n_agree"] == 8
    assert result["agreement_deg"] == 0.005
    assert result["boresight_deg"] == [-0.2464, -0.5959, 0.4927]


def test_the_two_disagreeing_values(result):
    found = {(d["image"], d["column"]): abs(d["difference_deg"]) for d in result["disagreeing"]}
    assert set(found) == set(DISAGREEING)
    for key, expected in DISAGREEING.items():
        assert abs(found[key] - expected) < DEVIATION_ATOL_DEG, key
    bad_rows = {r["image"] for r in result["rows"] if not r["agrees"]}
    assert bad_rows == {"157", "155"}


def test_agreeing_rows_are_close_and_computed_rows_are_not_copies(result):
    for r in result["rows"]:
        diff = np.abs(r["difference_deg"])
        if r["agrees"]:
            assert diff.max() <= 0.005
        # the computed values are ours, not the printed ones
        assert np.abs(np.subtract(r["computed_deg"], r["printed_deg"])).max() > 1e-6


def test_implied_boresights(result):
    np.testing.assert_allclose(result["implied_boresight_median_deg"], MEDIAN_BORESIGHT_DEG, rtol=0,
                               atol=MEDIAN_ATOL_DEG)
    by_image = {r["image"]: np.abs(r["implied_minus_median_deg"]) for r in result["rows"]}
    assert abs(by_image["157"][0] - 0.17) < 0.005  # ax absorbs image 157's omega
    assert abs(by_image["155"][2] - 0.27) < 0.005  # az absorbs image 155's kappa


#: Small-angle and rigorous estimates from the same ten sub-degree pairs differ at second order only.
SMALL_VS_RIGOROUS_ATOL_DEG = 0.01
#: An independent first-order estimate (mean rotation vector) agrees with the unit-weight least squares to
#: second order in the spread of the pairs (~0.3 deg): (0.3 deg)^2 in radians is ~0.0016 deg.
MEAN_ROTVEC_ATOL_DEG = 0.005


def test_least_squares_boresight_from_the_ten_pairs(result):
    from iso.geometry.rotations import log_so3, rot_from_pok_deg

    table1 = np.loadtxt(ROOT / "data" / "paper" / "table1.csv", delimiter=",", skiprows=1, usecols=(1, 2, 3))
    table2 = np.loadtxt(ROOT / "data" / "paper" / "table2.csv", delimiter=",", skiprows=1, usecols=(4, 5, 6))
    # Independent oracle: the mean first-order rotation vector of B_i = R1^T R_resection, photo axes (ax, -ay, az).
    rho = np.mean([log_so3(a.T @ b) for a, b in zip(rot_from_pok_deg(*table1.T), rot_from_pok_deg(*table2.T))],
                  axis=0)
    oracle = np.degrees([rho[0], -rho[1], rho[2]])
    ls = result["least_squares_boresight_deg"]
    small, rigorous = (np.array(ls[k]["boresight_deg"]) for k in ("small_angle", "rigorous"))
    np.testing.assert_allclose(small, oracle, rtol=0, atol=MEAN_ROTVEC_ATOL_DEG)
    np.testing.assert_allclose(rigorous, small, rtol=0, atol=SMALL_VS_RIGOROUS_ATOL_DEG)
    # The paper's whole-flight value lies within 3 sigma of what its ten printed pairs give, but is not equal to it.
    sigma = np.array(ls["rigorous"]["sigma_deg"])
    paper = np.array(result["boresight_deg"])
    assert np.all(np.abs(rigorous - paper) < 3 * sigma)
    assert np.abs(rigorous - paper).max() > 0.05


def test_text_output_names_the_rows():
    proc = _run()
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "8 of 10 rows agree within 0.005 deg" in out
    assert "paper's least squares, eq. (1)-(4)" in out and "paper, whole flight" in out
    for (image, column), expected in DISAGREEING.items():
        m = re.search(rf"image {image}: printed {column} differs by ([-+0-9.]+) deg", out)
        assert m, (image, column)
        assert abs(abs(float(m.group(1))) - expected) < DEVIATION_ATOL_DEG
    assert "median" in out


def test_bad_table_exits_2(tmp_path):
    src = ROOT / "data" / "paper"
    (tmp_path / "table1.csv").write_text((src / "table1.csv").read_text().replace("-0.439668", "-0.43x"))
    (tmp_path / "table2.csv").write_text((src / "table2.csv").read_text())
    proc = _run("--data", str(tmp_path))
    assert proc.returncode == 2
    assert "table1.csv:2: column 'omega_deg'" in proc.stderr
