"""``iso convert`` through the command line: georef.csv rows as attitude tables, the paper's boresight, a round
trip, a calibration file, and bad input (exit 2, one line naming file, line and column)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from iso.geometry import rotations as rot
from iso.cli import main
from tests.conftest import read_vectors
from tests.tolerances import ANGLE_ATOL_DEG, COORD_ATOL_M

ROOT = Path(__file__).resolve().parents[2]
BS = ("-0.2464", "-0.5959", "0.4927")
ROUND_TRIP_DEG = 1e-9
GEOREF = read_vectors("georef.csv")
GRID_CRSS = sorted({r["grid_crs"] for r in GEOREF})
NAMES = {"opk": ("omega", "phi", "kappa"), "pok": ("phi", "omega", "kappa")}


def _ins_table(path: Path, rows, position="geodetic") -> Path:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["image", "x", "y", "z", "roll_deg", "pitch_deg", "heading_deg"])
        for r in rows:
            xy = (r["lon_deg"], r["lat_deg"]) if position == "geodetic" else (r["grid_E"], r["grid_N"])
            w.writerow([r["id"], *xy, r["h_ell_m"], r["roll_deg"], r["pitch_deg"], r["heading_deg"]])
    return path


def _read(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        lines = [s for s in fh if not s.startswith("#")]
    return {r["image"]: r for r in csv.DictReader(lines)}


def _cli(*argv) -> int:
    return main(["convert", *map(str, argv)])


def _iso(*argv):
    return subprocess.run([sys.executable, "-m", "iso", "convert", *map(str, argv)], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)


@pytest.mark.parametrize("crs", GRID_CRSS)
@pytest.mark.parametrize("position", ["geodetic", "grid"])
def test_table_reproduces_georef_grid_columns(tmp_path, crs, position):
    rows = [r for r in GEOREF if r["grid_crs"] == crs]
    pos_crs = "EPSG:4979" if position == "geodetic" else crs
    src = _ins_table(tmp_path / "ins.csv", rows, position)
    for conv in ("opk", "pok"):
        for suffix, extra in (("", ()), ("_bs", ("--boresight", *BS))):
            out = tmp_path / f"{conv}{suffix}.csv"
            assert _cli("table", src, "--from", "rph-ned", "--to", conv, "--position-crs", pos_crs,
                        "--out-crs", crs, *extra, "--out", out) == 0
            got = _read(out)
            assert len(got) == len(rows)
            for r in rows:
                g = got[r["id"]]
                ours = [float(g[f"{n}_deg"]) for n in NAMES[conv]]
                ref = [float(r[f"{conv}_g{suffix}_{n}"]) for n in NAMES[conv]]
                assert np.abs(rot.wrap_deg(np.subtract(ours, ref))).max() < ANGLE_ATOL_DEG, (r["id"], conv, suffix)
                assert abs(float(g["x"]) - float(r["grid_E"])) < COORD_ATOL_M
                assert abs(float(g["y"]) - float(r["grid_N"])) < COORD_ATOL_M
                assert abs(float(g["z"]) - float(r["h_ell_m"])) < COORD_ATOL_M


def test_table_round_trip_rph_opk_rph(tmp_path):
    rows = [r for r in GEOREF if r["grid_crs"] == "EPSG:32648"]
    src = _ins_table(tmp_path / "ins.csv", rows)
    mid, back = tmp_path / "opk.csv", tmp_path / "back.csv"
    assert _cli("table", src, "--from", "rph-ned", "--to", "opk", "--position-crs", "EPSG:4979", "--out-crs",
                "EPSG:32648", "--boresight", *BS, "--mount", 1, 0, 0, 0, -1, 0, 0, 0, -1, "--out", mid) == 0
    assert _cli("table", mid, "--from", "opk", "--to", "rph-ned", "--position-crs", "EPSG:32648", "--out-crs",
                "EPSG:4979", "--boresight", *BS, "--mount", 1, 0, 0, 0, -1, 0, 0, 0, -1, "--out", back) == 0
    got = _read(back)
    for r in rows:
        g = got[r["id"]]
        R0 = rot.rot_from_rph_deg(float(r["roll_deg"]), float(r["pitch_deg"]), float(r["heading_deg"]))
        R1 = rot.rot_from_rph_deg(float(g["roll_deg"]), float(g["pitch_deg"]), float(g["heading_deg"]))
        assert rot.geodesic_angle_deg(R0, R1) < ROUND_TRIP_DEG
        assert abs(float(g["x"]) - float(r["lon_deg"])) < 1e-9 and abs(float(g["y"]) - float(r["lat_deg"])) < 1e-9


def test_angles_subcommand(capsys):
    r = next(r for r in GEOREF if r["grid_crs"] == "EPSG:4544" and float(r["heading_deg"]) not in (0.0, 90.0))
    args = ["angles", "--from", "rph-ned", "--to", "pok", "--crs", "EPSG:4544", "--at", r["grid_E"], r["grid_N"],
            r["h_ell_m"], "--position-crs", "EPSG:4544", "--boresight", *BS,
            r["roll_deg"], r["pitch_deg"], r["heading_deg"]]
    assert _cli(*args) == 0
    header, values = capsys.readouterr().out.strip().splitlines()
    assert header == "phi_deg,omega_deg,kappa_deg"
    ours = np.array(values.split(","), dtype=float)
    ref = [float(r[f"pok_g_bs_{n}"]) for n in NAMES["pok"]]
    assert np.abs(rot.wrap_deg(ours - ref)).max() < ANGLE_ATOL_DEG


def test_angles_paper_table1_row_subprocess():
    """The paper's Table 1 row of image 158 with its boresight, pok -> pok: no position needed."""
    proc = _iso("angles", "--from", "pok", "--to", "pok", "--boresight", *BS, "-1.612115", "-0.439668", "2.813874")
    assert proc.returncode == 0, proc.stderr
    ours = np.array(proc.stdout.strip().splitlines()[1].split(","), dtype=float)
    R1 = rot.rot_from_pok_deg(-1.612115, -0.439668, 2.813874)
    expected = rot.pok_deg_from_rot(R1 @ rot.boresight_from_paper_deg(*map(float, BS)))
    assert np.abs(ours - expected).max() < ANGLE_ATOL_DEG
    assert np.abs(ours - (-2.1944, -0.7105, 3.306)).max() < 0.005  # Table 2, as printed


def test_calibration_file_equals_boresight(tmp_path):
    results = pytest.importorskip("iso.project.results")
    cal = results.Calibration(method="test", boresight_deg=np.array(BS, dtype=float),
                              boresight_cov_deg2=np.eye(3) * 1e-6, lever_arm_m=np.zeros(3),
                              lever_arm_cov_m2=np.zeros((3, 3)), sigma0=1.0, n_images=10, converged=True)
    path = tmp_path / "calibration.json"
    results.write_calibration(path, cal)
    src = _ins_table(tmp_path / "ins.csv", [r for r in GEOREF if r["grid_crs"] == "EPSG:32648"])
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ("table", src, "--from", "rph-ned", "--to", "opk", "--position-crs", "EPSG:4979", "--out-crs",
              "EPSG:32648")
    assert _cli(*common, "--calibration", path, "--out", a) == 0
    assert _cli(*common, "--boresight", *BS, "--out", b) == 0
    assert _read(a) == _read(b)


# ------------------------------------------------------------------------------------------------ bad input
def _bad_table(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_bad_value_exits_2_naming_file_line_column(tmp_path):
    src = _bad_table(tmp_path, "image,x,y,z,roll_deg,pitch_deg,heading_deg\n1,105.9,26.2,100,0,0,0\n"
                     "2,105.9,26.2,100,0,1..5,0\n")
    proc = _iso("table", src, "--from", "rph-ned", "--to", "opk", "--position-crs", "EPSG:4979",
                "--out-crs", "EPSG:32648", "--out", tmp_path / "out.csv")
    assert proc.returncode == 2
    assert f"{src}:3: column 'pitch_deg'" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("argv, message", [
    (["angles", "--from", "rph-ned", "--to", "opk", "--crs", "EPSG:99999", "--at", "105", "26", "0", "0", "0", "0"],
     "unknown CRS"),
    (["angles", "--from", "rph-ned", "--to", "opk", "--at", "105", "26", "0", "0", "0", "0"], "--crs"),
    (["angles", "--from", "rph-ned", "--to", "opk", "--crs", "EPSG:32648", "0", "0", "0"], "--at"),
    (["angles", "--from", "rph-ned", "--to", "rph-ned", "--boresight", *BS, "0", "0", "0"], "camera convention"),
    (["angles", "--from", "rph-ned", "--to", "opk", "--crs", "EPSG:32648", "--at", "105", "26", "0",
      "--mount", "0", "1", "0", "1", "0", "0", "0", "0", "1", "0", "0", "0"], "reflection"),
    (["angles", "--from", "opk", "--to", "pok", "0", "nan", "0"], "finite"),
])
def test_bad_input_exits_2(argv, message, capsys):
    assert main(["convert", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [
    ["angles", "--from", "ypr", "--to", "opk", "0", "0", "0"],
    ["angles", "--from", "opk", "--to", "pok", "0", "0"],
    ["table", "in.csv", "--from", "opk", "--to", "pok", "--out", "o.csv"],  # --position-crs is required
    ["angles", "--from", "opk", "--to", "pok", "--boresight", "1", "2", "3", "--calibration", "c.json", "0", "0", "0"],
])
def test_usage_errors_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        main(["convert", *argv])
    assert exc.value.code == 2


def test_argparse_errors_exit_2_subprocess(tmp_path):
    assert _iso("angles", "--from", "ypr", "--to", "opk", "0", "0", "0").returncode == 2
    assert _iso().returncode == 2


def test_out_may_not_overwrite_input(tmp_path):
    src = _ins_table(tmp_path / "ins.csv", GEOREF[:2])
    before = src.read_bytes()
    assert _cli("table", src, "--from", "rph-ned", "--to", "opk", "--position-crs", "EPSG:4979", "--out", src) == 2
    assert src.read_bytes() == before


def test_missing_input_file_exits_2(tmp_path, capsys):
    assert _cli("table", tmp_path / "nope.csv", "--from", "rph-ned", "--to", "opk", "--position-crs",
                "EPSG:4979", "--out", tmp_path / "o.csv") == 2
    assert "nope.csv" in capsys.readouterr().err
