"""Tests of iso.project.results: calibration.json round trip and validation, eo.csv, check_points.csv."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from iso.errors import InputError
from iso.project.results import (Calibration, read_calibration, write_calibration, write_check_points_csv,
                                 write_eo_csv)
from iso.geometry.rotations import boresight_from_paper_deg


def _cal(**changes) -> Calibration:
    A = np.array([[2.0, 0.3, -0.1], [0.3, 1.0, 0.2], [-0.1, 0.2, 3.0]])
    values = dict(method="iso", boresight_deg=np.array([-0.2464, -0.5959, 0.4927]),
                  boresight_cov_deg2=A * 1e-6, lever_arm_m=np.array([0.1, -0.2, 0.3]),
                  lever_arm_cov_m2=np.diag([1e-4, 2e-4, 4e-4]), sigma0=1.0312, n_images=42, converged=True,
                  extra={"bias_model": "strip", "sigma_strip_bias_deg": [0.001, 0.002]})
    values.update(changes)
    return Calibration(**values)


def test_calibration_round_trip(tmp_path):
    cal = _cal()
    path = write_calibration(tmp_path / "calibration.json", cal)
    data = json.loads(path.read_text())
    assert data["boresight_deg"] == [-0.2464, -0.5959, 0.4927] and data["converged"] is True
    assert data["bias_model"] == "strip"  # extra keys are top-level, as FORMAT.md's "..."
    back = read_calibration(path)
    assert back.method == cal.method and back.n_images == 42 and back.converged is True
    for name in ("boresight_deg", "boresight_cov_deg2", "lever_arm_m", "lever_arm_cov_m2"):
        assert np.array_equal(getattr(back, name), getattr(cal, name))  # repr precision: exact
    assert back.sigma0 == cal.sigma0 and back.extra == cal.extra
    assert np.array_equal(back.boresight_R, boresight_from_paper_deg(-0.2464, -0.5959, 0.4927))
    assert np.allclose(back.sigma_boresight_deg, np.sqrt([2e-6, 1e-6, 3e-6]), rtol=1e-15, atol=0)


def test_calibration_numpy_extra_is_written(tmp_path):
    cal = _cal(extra={"residuals_px": np.array([0.1, 0.2]), "n_iter": np.int64(7)})
    back = read_calibration(write_calibration(tmp_path / "c.json", cal))
    assert back.extra == {"residuals_px": [0.1, 0.2], "n_iter": 7}


@pytest.mark.parametrize("key, value, fragment", [
    ("boresight_deg", [1.0, 2.0], "3 finite numbers"),
    ("boresight_cov_deg2", [[1, 0, 0], [0, 1, 0]], "3x3"),
    ("boresight_cov_deg2", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "not symmetric"),
    ("lever_arm_cov_m2", [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "positive semi-definite"),
    ("lever_arm_m", [0.1, "x", 0.2], "3 numbers"),
    ("sigma0", -1.0, ">= 0"),
    ("n_images", 3.5, "integer"),
    ("converged", "yes", "true or false"),
    ("method", "", "non-empty"),
])
def test_read_calibration_rejects(tmp_path, key, value, fragment):
    path = write_calibration(tmp_path / "c.json", _cal())
    data = json.loads(path.read_text())
    data[key] = value
    path.write_text(json.dumps(data, indent=2))
    with pytest.raises(InputError) as info:
        read_calibration(path)
    err = info.value
    assert err.file == str(path) and err.column == key and fragment in err.message
    expected_line = next(i for i, s in enumerate(path.read_text().split("\n"), 1) if f'"{key}"' in s)
    assert err.line == expected_line


def test_read_calibration_missing_key_nan_and_syntax(tmp_path):
    path = tmp_path / "c.json"
    data = json.loads(write_calibration(path, _cal()).read_text())
    del data["sigma0"]
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match="missing key") as info:
        read_calibration(path)
    assert info.value.column == "sigma0"
    path.write_text(path.read_text().replace('"n_images": 42', '"n_images": 42, "sigma0": NaN'))
    with pytest.raises(InputError, match="NaN"):
        read_calibration(path)
    path.write_text('{\n  "method": "iso",\n  oops\n}')
    with pytest.raises(InputError, match="invalid JSON") as info:
        read_calibration(path)
    assert info.value.line == 3
    with pytest.raises(InputError, match="missing"):
        read_calibration(tmp_path / "none.json")


def test_calibration_record_validates():
    with pytest.raises(InputError, match="repeats"):
        _cal(extra={"sigma0": 2.0})
    with pytest.raises(InputError):
        _cal(boresight_deg=np.array([np.nan, 0, 0]))
    cal = _cal()
    with pytest.raises(ValueError):
        cal.boresight_deg[0] = 1.0  # frozen arrays


def test_eo_csv(tmp_path):
    ids = ["0154", "0155"]
    xyz = np.array([[623402.115123456789, 2904410.87, 2912.4], [623500.0, 2904411.0, 2913.0]])
    opk = np.array([[0.41, -1.2, -91.8], [1.0, 2.0, 3.0]])
    sxyz, sopk = np.full((2, 3), 0.05), np.full((2, 3), 0.004)
    path = write_eo_csv(tmp_path / "eo.csv", ids, xyz, opk, sxyz, sopk)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["image", "x", "y", "z", "omega_deg", "phi_deg", "kappa_deg", "sigma_x_m", "sigma_y_m",
                             "sigma_z_m", "sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg"]
    assert rows[0]["image"] == "0154" and float(rows[0]["x"]) == xyz[0, 0]  # full precision
    assert float(rows[1]["kappa_deg"]) == 3.0 and float(rows[1]["sigma_phi_deg"]) == 0.004
    path = write_eo_csv(tmp_path / "eo2.csv", ids, xyz, opk)
    assert path.read_text().split("\n")[0] == "image,x,y,z,omega_deg,phi_deg,kappa_deg"
    with pytest.raises(InputError, match="shape"):
        write_eo_csv(tmp_path / "eo3.csv", ids, xyz[:1], opk)


def test_check_points_csv(tmp_path):
    rows = [dict(point="C07", method="raw", d_east_m=0.1, d_north_m=-0.2, d_up_m=0.35),
            dict(point="C07", method="iso", d_east_m=0.01, d_north_m=-0.02, d_up_m=0.03, n_images=5)]
    path = write_check_points_csv(tmp_path / "check_points.csv", rows)
    with open(path, newline="", encoding="utf-8") as fh:
        back = list(csv.DictReader(fh))
    assert list(back[0]) == ["point", "method", "d_east_m", "d_north_m", "d_up_m", "n_images"]
    assert back[0]["n_images"] == "" and back[1]["n_images"] == "5"
    assert float(back[1]["d_up_m"]) == 0.03
    with pytest.raises(InputError, match="lacks d_up_m"):
        write_check_points_csv(tmp_path / "x.csv", [dict(point="C1", method="m", d_east_m=0, d_north_m=0)])
