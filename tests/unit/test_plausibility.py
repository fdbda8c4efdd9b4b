"""Tests of iso.project.plausibility: input that is valid file by file but cannot be right is refused (points in a
wrong CRS, attitudes in radians) or flagged (a few far points, a GNSS offset) before any solving, and the
unmodified simulated flights of every preset raise nothing.

Projects are simulated flights written as folders and broken the way a user would break them: a wrong
``[points].crs``, x and y swapped, angles converted to radians, 15 m added to every GNSS height.
"""

from __future__ import annotations

import dataclasses
import re
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pyproj
import pytest

from iso.project.block import Observations
from iso.errors import InputError, NumericalError
from iso.project import load_project
from iso.project.plausibility import check_plausible
from iso.simulate import apply_overrides, preset, simulate, write_flight

#: A GNSS offset the check must find, and how close (m): the intersections carry pixel noise and the first-order
#: model of the attitude errors (measured: within 0.1 m on the three presets).
GNSS_OFFSET_M = 15.0
GNSS_OFFSET_ATOL_M = 1.0
#: The distance from the images of points read in the wrong UTM hemisphere: their latitude changes sign and
#: loses 90 deg, so they lie ~9,000 km away (the chord of a quarter of the Earth).
WRONG_HEMISPHERE_KM = (8000.0, 10000.0)
#: The check on a 600-image block (92,000 observations) must take less than this (s): it runs on every load.
CHECK_MAX_S = 2.0
#: A flight of one strip heading north, level: every angle within the radian ranges, yet degrees.
NORTH_STRIP = ["strips=1", "cross_strips=0", "plan.heading_deg=0", "dynamics.pitch_deg=0.3", "dynamics.wind_m_s=0",
               "dynamics.attitude_sigma_deg=[0.3, 0.3, 0.3]"]
PRESETS = ("anshun", "uav-rtk", "survey")


@lru_cache(maxsize=None)
def _flight(name: str, seed: int = 1, overrides: tuple[str, ...] = (), production: bool = False):
    return simulate(apply_overrides(preset(name), list(overrides)), seed, production=production)


def _project(tmp_path: Path, name: str = "anshun", seed: int = 1, overrides: tuple[str, ...] = ()) -> Path:
    return write_flight(tmp_path / f"{name}-{seed}", _flight(name, seed, overrides))


# --------------------------------------------------------------------------------------------- file edits
def _edit_csv(folder: Path, file: str, edit) -> None:
    """Rewrite ``folder/file`` with ``edit(header, rows)`` changing the split data rows in place; comment lines
    (the first ones, as the writer puts them) are kept."""
    lines = (folder / file).read_text(encoding="utf-8").split("\n")
    k = next(i for i, s in enumerate(lines) if s and not s.startswith("#"))
    header = lines[k].split(",")
    rows = [s.split(",") for s in lines[k + 1:] if s]
    edit(header, rows)
    (folder / file).write_text("\n".join(lines[:k] + [",".join(header)] + [",".join(r) for r in rows]) + "\n",
                               encoding="utf-8")


def _map_columns(columns, fn):
    def edit(header, rows):
        idx = [header.index(c) for c in columns]
        for r in rows:
            values = fn(np.array([float(r[j]) for j in idx]))
            for j, v in zip(idx, values):
                r[j] = repr(float(v))
    return edit


def _set_points_crs(folder: Path, crs: str) -> None:
    text = (folder / "project.toml").read_text(encoding="utf-8")
    section = text.index("[points]")
    start = text.index("crs = ", section)
    end = text.index("\n", start)
    (folder / "project.toml").write_text(text[:start] + f'crs = "{crs}"' + text[end:], encoding="utf-8")


def _error(folder: Path) -> InputError:
    with pytest.raises(InputError) as info:
        load_project(folder)
    assert "\n" not in str(info.value)
    return info.value


def _offset_m(warning: str) -> float:
    found = re.search(r"GNSS heights are ~([\d.]+) m (above|below)", warning)
    assert found, warning
    return float(found.group(1)) * (1.0 if found.group(2) == "above" else -1.0)


# ------------------------------------------------------------------------------------------ no false alarms
@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_unmodified_flights_raise_nothing(name, seed):
    for production in (False, True):
        assert check_plausible(_flight(name, seed, production=production).block) == []


def test_bundled_and_imported_kinds_of_project_load(tmp_path):
    """The project folders iso ships or writes load without a plausibility error or warning."""
    root = Path(__file__).resolve().parents[2]
    for folder in (root / "data" / "anshun-calibration", root / "data" / "anshun-production",
                   root / "tests" / "data" / "projects" / "anshun_small", _project(tmp_path, "survey", 2)):
        assert check_plausible(load_project(folder)) == [], folder


def test_a_single_strip_heading_north_is_not_taken_for_radians():
    """All its angles are within +/-1.2 (degrees, and they would be radians too); the rays decide: degrees."""
    for name in PRESETS:
        block = _flight(name, 1, tuple(NORTH_STRIP)).block
        assert np.abs(block.images.angles_deg).max() < np.pi / 2
        assert check_plausible(block) == []


# ---------------------------------------------------------------------------------------- wrong CRS or order
def test_northern_utm_coordinates_declared_southern_name_the_zone_that_fits(tmp_path):
    folder = _project(tmp_path)
    _set_points_crs(folder, "EPSG:32748")  # the file holds EPSG:32648 numbers
    err = _error(folder)
    assert Path(err.file).name == "points.csv" and err.line is None
    assert "with EPSG:32648 instead of EPSG:32748 they fall inside the footprints" in err.message, str(err)
    km = float(re.search(r"lie ~([\d,]+) km", err.message).group(1).replace(",", ""))
    assert WRONG_HEMISPHERE_KM[0] < km < WRONG_HEMISPHERE_KM[1], str(err)


def test_points_converted_to_the_southern_zone_and_declared_so_are_fine(tmp_path):
    """The other reading of the case above: coordinates converted with pyproj to EPSG:32748 and declared so are a
    consistent file (false northing and all), and load."""
    folder = _project(tmp_path)
    to_south = pyproj.Transformer.from_crs("EPSG:32648", "EPSG:32748", always_xy=True)
    _edit_csv(folder, "points.csv", _map_columns(("x", "y"), lambda xy: to_south.transform(*xy)))
    _set_points_crs(folder, "EPSG:32748")
    block = load_project(folder)
    assert block.config.points_crs == "EPSG:32748" and check_plausible(block) == []


def test_the_neighbouring_utm_zone_is_named(tmp_path):
    folder = _project(tmp_path, "uav-rtk")
    _set_points_crs(folder, "EPSG:32647")
    err = _error(folder)
    assert "with EPSG:32648 instead of EPSG:32647" in err.message and "599 km" in err.message, str(err)


def test_x_and_y_swapped_in_a_grid(tmp_path):
    folder = _project(tmp_path)
    _edit_csv(folder, "points.csv", _map_columns(("x", "y"), lambda xy: xy[::-1]))
    err = _error(folder)
    assert Path(err.file).name == "points.csv" and "with x and y swapped they fall inside" in err.message, str(err)


def test_latitude_first_in_a_geographic_crs(tmp_path):
    """Near 47 N 8 E both orders are valid coordinates (at 26 N 106 E the reader refuses latitude 106 already)."""
    overrides = ("site.lat_deg=47.0", "site.lon_deg=8.0", "site.points_crs=EPSG:4979", "site.output_crs=EPSG:4979")
    folder = _project(tmp_path, "uav-rtk", 1, overrides)
    _edit_csv(folder, "points.csv", _map_columns(("x", "y"), lambda xy: xy[::-1]))
    err = _error(folder)
    assert "with x and y swapped (x is the longitude) they fall inside" in err.message, str(err)


def test_no_alternative_fits_says_what_to_check(tmp_path):
    folder = _project(tmp_path)
    _edit_csv(folder, "points.csv", _map_columns(("x", "y"), lambda xy: xy + [250_000.0, -400_000.0]))
    err = _error(folder)
    assert "no obvious alternative" in err.message and "[points].crs" in err.message, str(err)


def test_a_few_mislabelled_points_are_a_warning_naming_them(tmp_path):
    """Two GCPs with each other's coordinates (the two farthest apart, 4 km): a warning, not an error."""
    folder = _project(tmp_path)
    moved = []

    def swap_farthest(header, rows):
        x, y = header.index("x"), header.index("y")
        xy = np.array([[float(r[x]), float(r[y])] for r in rows])
        i, j = np.unravel_index(np.argmax(np.linalg.norm(xy[:, None] - xy[None], axis=2)), (len(rows),) * 2)
        for c in (x, y, header.index("z")):
            rows[i][c], rows[j][c] = rows[j][c], rows[i][c]
        moved.extend([rows[i][0], rows[j][0]])

    _edit_csv(folder, "points.csv", swap_farthest)
    [warning] = check_plausible(load_project(folder))
    assert warning.startswith("points.csv: 2 of 55 measured surveyed points lie far outside"), warning
    assert all(p in warning for p in moved) and "mislabelled" in warning


# -------------------------------------------------------------------------------------------------- radians
@pytest.mark.parametrize("name, overrides, columns", [
    ("anshun", (), ("roll_deg", "pitch_deg", "heading_deg")),
    ("uav-rtk", (), ("roll_deg", "pitch_deg", "heading_deg")),
    ("survey", ("ins.attitude=opk",), ("omega_deg", "phi_deg", "kappa_deg")),
])
def test_attitudes_in_radians_are_refused(tmp_path, name, overrides, columns):
    folder = _project(tmp_path, name, 1, overrides)
    _edit_csv(folder, "images.csv", _map_columns(columns, np.radians))
    err = _error(folder)
    assert Path(err.file).name == "images.csv" and "look like radians" in err.message, str(err)
    assert ", ".join(columns) in err.message


def test_radian_headings_without_measurements_are_a_warning():
    """No rays to decide by: strips heading pi apart (when read as radians) are only a hint."""
    block = _flight("anshun", 1).block
    a = np.radians(block.images.angles_deg)
    from iso.project.plausibility import _other_reading

    images = dataclasses.replace(block.images, angles_deg=a, R_b2l=_other_reading(block, a))
    none = Observations(image_index=np.zeros(0, dtype=np.int64), point_id=np.zeros(0, dtype=object),
                        uv_px=np.zeros((0, 2)), sigma_px=np.zeros(0))
    [warning] = check_plausible(dataclasses.replace(block, images=images, observations=none))
    assert "may be radians" in warning and "heading_deg" in warning


# -------------------------------------------------------------------------------------------- GNSS offsets
@pytest.mark.parametrize("name", PRESETS)
def test_a_gnss_height_offset_is_a_warning_with_its_size(tmp_path, name):
    folder = _project(tmp_path, name)
    _edit_csv(folder, "images.csv", _map_columns(("z",), lambda z: z + GNSS_OFFSET_M))
    block = load_project(folder)  # a warning, not an error: the adjustment can estimate a shift
    [warning] = check_plausible(block)
    assert abs(_offset_m(warning) - GNSS_OFFSET_M) <= GNSS_OFFSET_ATOL_M, warning
    assert "--gnss-shift block" in warning


def test_gnss_heights_below_the_ground_are_an_offset_not_a_crs_error(tmp_path):
    """150 m too low on a drone flying 120 m above ground: the cameras are under the GCPs, which stay inside the
    footprints the rays give."""
    folder = _project(tmp_path, "uav-rtk")
    _edit_csv(folder, "images.csv", _map_columns(("z",), lambda z: z - 150.0))
    [warning] = check_plausible(load_project(folder))
    assert abs(_offset_m(warning) + 150.0) <= GNSS_OFFSET_ATOL_M, warning


def test_a_large_horizontal_gnss_offset_is_a_warning():
    block = _flight("uav-rtk", 2).block
    shifted = dataclasses.replace(block.images, position_l=block.images.position_l + [40.0, -25.0, 0.0])
    [warning] = check_plausible(dataclasses.replace(block, images=shifted))
    found = re.search(r"GNSS positions are ~([\d.]+) m east and ~([\d.]+) m south", warning)
    assert found and abs(float(found.group(1)) - 40.0) < 1.0 and abs(float(found.group(2)) - 25.0) < 1.0, warning


# ----------------------------------------------------------------------------------------- cost, and after
def test_the_check_is_fast_on_a_large_block():
    block = _flight("uav-rtk", 1, ("plan.strips=20",)).block
    assert len(block.observations) > 90_000
    start = time.perf_counter()
    check_plausible(block)
    assert time.perf_counter() - start < CHECK_MAX_S


def test_the_direct_method_says_why_no_gcp_could_be_used():
    """With the check bypassed (a block built in memory), points in the wrong hemisphere: the resections that
    run disagree with the INS, and the message counts them instead of quoting an image without GCPs."""
    from iso.direct import calibrate_direct

    block = _flight("anshun", 1).block
    pts = block.points
    far = block.frame.local_from_crs("EPSG:32748", pts.xyz_crs)
    block = dataclasses.replace(block, points=dataclasses.replace(pts, xyz_l=far))
    with pytest.raises(InputError):
        check_plausible(block)
    with pytest.raises(NumericalError) as info:
        calibrate_direct(block)
    message = str(info.value)
    assert "see >= 4 GCPs and every one was rejected" in message and "wrong CRS" in message, message
    assert "only 0 GCP(s)" not in message
