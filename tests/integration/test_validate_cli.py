"""``iso validate`` as a user runs it: ``python -m iso validate DIR`` in a subprocess.

A valid project exits 0 with a summary; every broken copy of the fixture exits 2 with exactly one line on stderr
naming the file, the line and the column, and no traceback.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.data.projects.broken_cases import CASES, FIXTURE, make_broken

ROOT = Path(__file__).resolve().parents[2]
#: Subprocesses run at the same time (they mostly wait on imports and disk).
PARALLEL = 4


def _start(args: list[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "iso", "validate", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _run_all(arg_lists: list[list[str]]) -> list[tuple[int, str, str]]:
    results = []
    for k in range(0, len(arg_lists), PARALLEL):
        procs = [_start(a) for a in arg_lists[k:k + PARALLEL]]
        for p in procs:
            out, err = p.communicate(timeout=120)
            results.append((p.returncode, out, err))
    return results


@pytest.fixture(scope="module")
def broken_results(tmp_path_factory):
    root = tmp_path_factory.mktemp("broken")
    folders = [make_broken(case, root) for case in CASES]
    return dict(zip([c.name for c in CASES], zip(folders, _run_all([[str(f)] for f in folders]))))


def test_valid_project_summary(tmp_path):
    (code, out, err), (jcode, jout, _) = _run_all([[str(FIXTURE)], ["--json", str(FIXTURE)]])
    assert code == 0 and err == ""
    assert "valid" in out and "6 in 2 strip(s)" in out
    assert "4 GCP(s), 2 check point(s), 10 tie point(s)" in out
    assert "EPSG:4979" in out and "EPSG:32648" in out and "origin lat 26.25" in out
    assert jcode == 0
    data = json.loads(jout)
    assert data["valid"] is True and data["images"] == 6 and data["gcps"] == 4 and data["check_points"] == 2
    assert data["observations"] == sum(data["observations_by_role"].values())
    assert data["warnings"] == []


def test_warnings_do_not_fail(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(FIXTURE, folder)
    lines = (folder / "observations.csv").read_text(encoding="utf-8").split("\n")
    keep = [s for s in lines if not (s.startswith("2003,") or s.startswith("1001,G01,"))]
    (folder / "observations.csv").write_text("\n".join(keep), encoding="utf-8")
    [(code, out, err)] = _run_all([[str(folder)]])
    assert code == 0, err
    assert "warning: 1 image(s) with no observations: 2003" in out
    assert "GCP(s) observed in only one image: G01" in out


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_broken_project_exits_2_with_one_line(broken_results, case):
    folder, (code, out, err) = broken_results[case.name]
    assert code == 2, (out, err)
    assert "Traceback" not in err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("iso validate: error: ")
    where = str(folder / case.file) + (f":{case.line}: " if case.line is not None else ": ")
    assert where in line, line
    if case.column is not None:
        assert f"column '{case.column}'" in line, line
    assert case.message in line


def test_not_a_folder_and_missing_argument(tmp_path):
    (code, _, err), (code2, _, err2) = _run_all([[str(tmp_path / "nothing")], []])
    assert code == 2 and "does not exist" in err and err.count("\n") == 1
    assert code2 == 2 and "Traceback" not in err2


# ---------------------------------------------------------------------------- input that cannot be right
#: Small simulated flights (a few seconds to write and check).
SMALL = ["strips=3", "images_per_strip=8", "tie_per_image=60"]


def _sim_project(root: Path, name: str, preset_name: str = "anshun", seed: int = 2) -> Path:
    from iso.simulate import apply_overrides, preset, simulate, write_flight

    return write_flight(root / name, simulate(apply_overrides(preset(preset_name), SMALL), seed))


def _edit_columns(folder: Path, file: str, columns: tuple[str, ...], fn) -> None:
    """Apply ``fn`` to the named numeric columns of every data row (comment lines and the header kept)."""
    lines = (folder / file).read_text(encoding="utf-8").split("\n")
    k = next(i for i, s in enumerate(lines) if s and not s.startswith("#"))
    header = lines[k].split(",")
    idx = [header.index(c) for c in columns]
    for i in range(k + 1, len(lines)):
        if lines[i]:
            fields = lines[i].split(",")
            for j in idx:
                fields[j] = repr(float(fn(float(fields[j]))))
            lines[i] = ",".join(fields)
    (folder / file).write_text("\n".join(lines), encoding="utf-8")


def _replace(folder: Path, file: str, old: str, new: str) -> None:
    text = (folder / file).read_text(encoding="utf-8")
    assert old in text
    (folder / file).write_text(text.replace(old, new, 1), encoding="utf-8")


@pytest.fixture(scope="module")
def implausible_results(tmp_path_factory):
    """Each case: (folder, (exit code, stdout, stderr)) of ``iso validate`` on a project broken one way."""
    import math

    root = tmp_path_factory.mktemp("implausible")
    cases = {}
    cases["wrong_zone"] = folder = _sim_project(root, "wrong_zone")
    _replace(folder, "project.toml", 'crs = "EPSG:32648"\nheight', 'crs = "EPSG:32748"\nheight')
    cases["xy_swapped"] = folder = _sim_project(root, "xy_swapped", "uav-rtk")
    lines = (folder / "points.csv").read_text(encoding="utf-8").split("\n")
    (folder / "points.csv").write_text("\n".join(lines[:2] + [",".join([r[0], r[1], r[3], r[2]] + r[4:])
                                                              for r in (s.split(",") for s in lines[2:] if s)]),
                                       encoding="utf-8")
    cases["radians"] = folder = _sim_project(root, "radians")
    _edit_columns(folder, "images.csv", ("roll_deg", "pitch_deg", "heading_deg"), math.radians)
    cases["gnss_up_15"] = folder = _sim_project(root, "gnss_up_15", "uav-rtk")
    _edit_columns(folder, "images.csv", ("z",), lambda z: z + 15.0)
    cases["unmodified"] = _sim_project(root, "unmodified", "survey")
    for name, old, new in (("pixel_um", "pixel_mm = 0.004", "pixel_mm = 4.0"),
                           ("focal_um", "focal_px = 1000.0", "focal_mm = 4000.0")):
        cases[name] = folder = root / name
        shutil.copytree(FIXTURE, folder)
        _replace(folder, "project.toml", old, new)
    names = list(cases)
    return dict(zip(names, zip(cases.values(), _run_all([[str(cases[n])] for n in names]))))


def _one_error_line(result) -> str:
    code, out, err = result
    assert code == 2, (out, err)
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_points_in_the_wrong_utm_hemisphere_exit_2_naming_the_zone_that_fits(implausible_results):
    folder, result = implausible_results["wrong_zone"]
    line = _one_error_line(result)
    assert f"{folder / 'points.csv'}: " in line and "km from the images" in line, line
    assert "with EPSG:32648 instead of EPSG:32748 they fall inside the footprints" in line, line


def test_points_with_x_and_y_swapped_exit_2(implausible_results):
    folder, result = implausible_results["xy_swapped"]
    line = _one_error_line(result)
    assert f"{folder / 'points.csv'}: " in line and "with x and y swapped" in line, line


def test_attitudes_in_radians_exit_2(implausible_results):
    folder, result = implausible_results["radians"]
    line = _one_error_line(result)
    assert f"{folder / 'images.csv'}: " in line and "roll_deg, pitch_deg, heading_deg look like radians" in line


@pytest.mark.parametrize("case, key, fragment", [
    ("pixel_um", "camera.pixel_mm", "did you mean pixel_mm = 0.004 (4 um)?"),
    ("focal_um", "camera.focal_mm", "did you mean focal_mm = 4 (4000 um)?"),
])
def test_camera_lengths_in_the_wrong_unit_exit_2_at_their_line(implausible_results, case, key, fragment):
    folder, result = implausible_results[case]
    line = _one_error_line(result)
    toml = (folder / "project.toml").read_text(encoding="utf-8").split("\n")
    number = next(i for i, s in enumerate(toml, start=1) if s.startswith(key.split(".")[1] + " ="))
    assert f"{folder / 'project.toml'}:{number}: column '{key}': " in line and fragment in line, line


def test_a_gnss_height_offset_is_a_warning_and_exit_0(implausible_results):
    _, (code, out, err) = implausible_results["gnss_up_15"]
    assert code == 0 and err == "", err
    found = [s for s in out.split("\n") if s.startswith("warning: GNSS heights are ~")]
    assert len(found) == 1 and "above the GCPs" in found[0] and "--gnss-shift block" in found[0], out
    assert abs(float(found[0].split("~")[1].split(" ")[0]) - 15.0) <= 1.0, found[0]


def test_an_unmodified_simulated_flight_has_no_warning(implausible_results):
    _, (code, out, err) = implausible_results["unmodified"]
    assert code == 0 and err == "" and "warning" not in out, out
