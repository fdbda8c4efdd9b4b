"""``iso compare`` and ``iso georef`` on the bundled Anshun-like flights (data/anshun-*), end to end.

The tests run the methods (all of them take a few seconds on these flights), check the files, the table and the
issue's criterion on the bundled seed, and on 20 other seeds that the criterion is a property of the flight
design, not of that seed.
"""

import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from iso.cli import main
from iso.project import load_project

DATA = Path(__file__).resolve().parents[2] / "data"
CAL = DATA / "anshun-calibration"
PROD = DATA / "anshun-production"
pytestmark = pytest.mark.skipif(not (CAL / "project.toml").is_file() or not (PROD / "project.toml").is_file(),
                                reason="the bundled flights data/anshun-* are not in this tree")
#: The issue's criterion: ISO-calibrated direct georeferencing within this factor of the true boresight's RMSE.
ISO_VS_TRUTH_FACTOR = 1.5


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _rmse_3d(rows, method):
    d = np.array([[float(r[k]) for k in ("d_east_m", "d_north_m", "d_up_m")] for r in rows if r["method"] == method])
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1)))), len(d)


def test_compare_raw_and_truth(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", str(CAL), "--production", str(PROD), "--out", str(out), "--methods", "raw,direct,truth",
               "--quiet", "--no-figures"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "attitude reference: truth" in text and "raw" in text
    rows = _rows(out / "check_points.csv")
    raw, n_raw = _rmse_3d(rows, "raw")
    truth, n_truth = _rmse_3d(rows, "truth")
    assert n_raw == n_truth == 20  # the production flight's 20 check points
    assert raw > 3 * truth  # the a priori boresight (0) is 0.8 deg off: tens of metres at 1.5 km
    for name in ("report.json", "report.md", "report.html", "eo_raw.csv", "eo_truth.csv", "calibration_truth.json"):
        assert (out / name).is_file(), name
    eo = _rows(out / "eo_truth.csv")
    assert len(eo) == 96 and float(eo[0]["sigma_kappa_deg"]) > 0
    data = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert data["reference"] == "truth"
    direct = next(m for m in data["methods"] if m["name"] == "direct")
    assert (direct["failure"] is None) == (direct["check_points"] is not None)  # either it ran, or it says why


def test_compare_without_check_points_says_so(tmp_path, capsys):
    project = tmp_path / "no-checks"
    shutil.copytree(PROD, project)
    (project / "points.csv").write_text("point,role,x,y,z\n", encoding="utf-8")
    rc = main(["compare", str(CAL), "--production", str(project), "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "no check points" in err and "points.csv" in err
    assert not (tmp_path / "out").exists()  # nothing written, no empty table


def test_output_folder_must_not_be_an_input(tmp_path, capsys):
    project = tmp_path / "prod"
    shutil.copytree(PROD, project)
    rc = main(["compare", str(CAL), "--production", str(project), "--out", str(project), "--methods", "raw",
               "--quiet"])
    assert rc == 2 and "must not be an input" in capsys.readouterr().err


def test_georef_with_a_calibration_file(tmp_path, capsys):
    cal = tmp_path / "calibration.json"
    cal.write_text(json.dumps({"method": "truth", "boresight_deg": [-0.2464, -0.5959, 0.4927],
                               "boresight_cov_deg2": (np.eye(3) * 1e-4).tolist(), "lever_arm_m": [0.2, 0.0, 0.5],
                               "lever_arm_cov_m2": (np.eye(3) * 1e-4).tolist(), "sigma0": 1.0, "n_images": 92,
                               "converged": True}), encoding="utf-8")
    out = tmp_path / "georef"
    rc = main(["georef", str(PROD), "--calibration", str(cal), "--out", str(out), "--quiet", "--ply"])
    assert rc == 0
    assert "check points: 20 measured" in capsys.readouterr().out
    assert len(_rows(out / "eo.csv")) == 96 and len(_rows(out / "check_points.csv")) == 20
    assert (out / "report.html").is_file() and (out / "ply" / "cameras.ply").is_file()
    # a simulated project: the report's reference is its true attitude, and with the true boresight what remains
    # is the INS error the project declares (white per axis, and the random-walk bias: 3 axes of sigma^2 + q^2 t)
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert report["reference"] == "truth"
    err = np.array(report["attitude_error_deg"]["georef"], dtype=float)
    blk = load_project(PROD)
    gi = blk.config.gnss_ins
    t = blk.images.time_s - blk.images.time_s.min()
    expected = np.sum(np.asarray(gi.attitude_sigma_deg) ** 2) + 3 * (
        gi.attitude_bias_sigma_deg ** 2 + gi.attitude_bias_walk_deg_per_sqrt_s ** 2 * t.mean())
    assert len(err) == 96 and 0.5 < np.mean(err ** 2) / expected < 2.0, (np.mean(err ** 2), expected)
    rc = main(["report", str(out), "--no-figures"])
    assert rc == 0


def test_issue_criterion_on_the_bundled_flights(tmp_path):
    out = tmp_path / "all"
    assert main(["compare", str(CAL), "--production", str(PROD), "--out", str(out), "--quiet", "--no-figures"]) == 0
    rows = _rows(out / "check_points.csv")
    raw, direct, iso, truth = (_rmse_3d(rows, m)[0] for m in ("raw", "direct", "iso", "truth"))
    assert raw > direct > iso
    assert iso <= ISO_VS_TRUTH_FACTOR * truth


#: Seeds of the design check, and how many of them must show the strict order raw > direct > ISO. Over seeds
#: 1-30 and 2005 it held on all 31 (direct's boresight error is a draw of its ~0.012 deg sigma against ISO's
#: ~0.003 deg, so a seed where direct lands as close as ISO stays possible, if rare).
DESIGN_SEEDS = range(1, 21)
#: chi2(3) 99.9 % quantile: one boresight NEES above it is a failure of the covariance.
CHI2_3_999 = 16.27
DESIGN_ORDER_MIN = 18


def test_issue_criterion_is_a_property_of_the_flight_design():
    """Fresh calibration and production flights of the anshun preset at 20 seeds (about 1 s each): ISO within
    1.5x of the truth on every one; raw > direct > ISO on at least 18; ISO's boresight NEES below the chi2(3) 99.9 %
    quantile on each and its mean in the 95 % band of a chi2(3) mean."""
    from iso.compare import TruthRecord, compare_methods
    from iso.simulate import preset, simulate
    settings, held, nees = preset("anshun"), 0, []
    for seed in DESIGN_SEEDS:
        cal, prod = simulate(settings, seed), simulate(settings, seed, production=True)
        comp = compare_methods(cal.block, prod.block, calibration_truth=TruthRecord.from_simulation(cal),
                               production_truth=TruthRecord.from_simulation(prod),
                               methods=("raw", "direct", "iso", "truth"),
                               quiet=True)
        raw, direct, iso, truth = (comp.method(n).errors.stats["rmse_3d_m"] for n in ("raw", "direct", "iso", "truth"))
        assert iso <= ISO_VS_TRUTH_FACTOR * truth, (seed, iso, truth)
        held += raw > direct > iso
        c = comp.method("iso").calibration
        err = c.boresight_deg - np.asarray(settings.mount.boresight_deg)
        nees.append(float(err @ np.linalg.solve(c.boresight_cov_deg2, err)))
        assert nees[-1] < CHI2_3_999, (seed, err)
    assert held >= DESIGN_ORDER_MIN, held
    half = 1.96 * np.sqrt(6.0 / len(nees))
    assert 3 - half < np.mean(nees) < 3 + half, nees


def test_compare_methods_script_reports_the_spread_over_seeds(capsys):
    sys.path.insert(0, str(DATA.parent / "scripts"))
    try:
        import compare_methods
    finally:
        sys.path.remove(str(DATA.parent / "scripts"))
    assert compare_methods._seeds("1-3,7") == [1, 2, 3, 7]
    small = ["strips=2", "images_per_strip=8", "cross_strips=0", "tie_per_image=40", "gcps=30",
             "production.strips=2", "production.images_per_strip=8"]
    rc = compare_methods.main(["--seeds", "3-4"] + [arg for item in small for arg in ("--set", item)])
    out = capsys.readouterr().out.splitlines()
    assert rc in (0, 1)
    assert [line.split(":")[0] for line in out[:2]] == ["seed     3", "seed     4"]
    assert out[-1].startswith("2 seeds: raw > direct > ISO held") and "ISO/truth min" in out[-1]
    assert compare_methods.main(["--seeds", "x"]) == 2
