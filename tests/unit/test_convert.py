"""Tests of iso/geometry/convert.py: attitude conversions against georef.csv, oracles from iso.geometry.frames, round
trips, the
boresight direction, and the attitude-table reader's errors."""

from __future__ import annotations

import numpy as np
import pytest

from iso.geometry import convert as cv
from iso.project import attitudes
from iso.geometry import frames
from iso.geometry import rotations as rot
from iso.errors import InputError
from tests.conftest import read_vectors
from tests.tolerances import ANGLE_ATOL_DEG

PAPER_BORESIGHT_DEG = (-0.2464, -0.5959, 0.4927)
#: Round trips through ENU at the point: rounding only (geodesic angle, degrees).
ROUND_TRIP_DEG = 1e-9
#: NovAtel's "conventional" mount: x forward, y left, z up (CONVENTIONS.md §2d).
R_C2B_FORWARD_X = np.diag([1.0, -1.0, -1.0])
GEOREF = read_vectors("georef.csv")
BORESIGHT = read_vectors("boresight_synthetic.csv")
NAMES = {"opk": ("omega", "phi", "kappa"), "pok": ("phi", "omega", "kappa")}


def _f(row, key):
    return float(row[key])


def _angles(row, prefix, conv):
    return np.array([_f(row, f"{prefix}_{n}") for n in NAMES[conv]])


def _rph(row):
    return np.array([_f(row, "roll_deg"), _f(row, "pitch_deg"), _f(row, "heading_deg")])


def _miss(a, b):
    return float(np.abs(rot.wrap_deg(np.asarray(a) - np.asarray(b))).max())


# ------------------------------------------------------------------------------------- georef.csv vectors
@pytest.mark.parametrize("row", GEOREF, ids=[f"{r['id']}-{r['site']}" for r in GEOREF])
def test_georef_grid_columns(row):
    """rph-ned at (lat, lon) -> opk/pok in the grid CRS: opk_g_*, pok_g_*, and with the boresight *_g_bs_*."""
    where = dict(lat_deg=_f(row, "lat_deg"), lon_deg=_f(row, "lon_deg"), to_crs=row["grid_crs"])
    for conv in ("opk", "pok"):
        for prefix, bs in ((f"{conv}_g", None), (f"{conv}_g_bs", PAPER_BORESIGHT_DEG)):
            out = cv.convert_angles_deg(_rph(row), "rph-ned", conv, boresight_deg=bs, **where)
            assert _miss(out, _angles(row, prefix, conv)) < ANGLE_ATOL_DEG, prefix
            # and back: the camera in the grid (boresight removed) -> the INS attitude
            back = cv.convert_angles_deg(out, conv, "rph-ned", boresight_deg=bs, lat_deg=where["lat_deg"],
                                         lon_deg=where["lon_deg"], from_crs=row["grid_crs"])
            assert rot.geodesic_angle_deg(rot.rot_from_rph_deg(*back), rot.rot_from_rph_deg(*_rph(row))) \
                < ROUND_TRIP_DEG


@pytest.mark.parametrize("row", GEOREF[::7], ids=[f"{r['id']}-{r['site']}" for r in GEOREF[::7]])
def test_georef_geographic_crs_is_enu_at_the_point(row):
    """A geographic CRS has no convergence: its camera angles are the 'noconv' grid columns."""
    out = cv.convert_angles_deg(_rph(row), "rph-ned", "opk", lat_deg=_f(row, "lat_deg"), lon_deg=_f(row, "lon_deg"),
                                to_crs="EPSG:4979")
    assert _miss(out, _angles(row, "opk_g_noconv", "opk")) < ANGLE_ATOL_DEG
    # camera -> camera between CRSs: grid angles -> geographic angles
    out2 = cv.convert_angles_deg(_angles(row, "opk_g", "opk"), "opk", "opk", lat_deg=_f(row, "lat_deg"),
                                 lon_deg=_f(row, "lon_deg"), from_crs=row["grid_crs"], to_crs="EPSG:4979")
    assert _miss(out2, _angles(row, "opk_g_noconv", "opk")) < ANGLE_ATOL_DEG


def test_georef_utm_to_gauss_krueger():
    """The same attitude at the same point, UTM 48N rows -> the CGCS2000 GK (EPSG:4544) rows' grid angles."""
    gk = {(r["site"].removesuffix("_gk"), r["roll_deg"], r["pitch_deg"], r["heading_deg"]): r
          for r in GEOREF if r["grid_crs"] == "EPSG:4544"}
    pairs = [(r, gk[(r["site"], r["roll_deg"], r["pitch_deg"], r["heading_deg"])]) for r in GEOREF
             if (r["site"], r["roll_deg"], r["pitch_deg"], r["heading_deg"]) in gk]
    assert len(pairs) >= 20
    for utm, g in pairs:
        out = cv.convert_angles_deg(_angles(utm, "opk_g", "opk"), "opk", "pok", lat_deg=_f(utm, "lat_deg"),
                                    lon_deg=_f(utm, "lon_deg"), from_crs="EPSG:32648", to_crs="EPSG:4544")
        assert _miss(out, _angles(g, "pok_g", "pok")) < ANGLE_ATOL_DEG
        # the input as the nominal camera: the boresight is added on the way (camera -> camera)
        out_bs = cv.convert_angles_deg(_angles(utm, "opk_g", "opk"), "opk", "pok", lat_deg=_f(utm, "lat_deg"),
                                       lon_deg=_f(utm, "lon_deg"), from_crs="EPSG:32648", to_crs="EPSG:4544",
                                       boresight_deg=PAPER_BORESIGHT_DEG)
        assert _miss(out_bs, _angles(g, "pok_g_bs", "pok")) < ANGLE_ATOL_DEG


def test_vectorised_matches_frames_oracle():
    """Against iso.geometry.frames.camera_rotation_grid (R_c^g = Rz(gamma) T R_b^n M B), N points at once, another mount."""
    rng = np.random.default_rng(5)
    n = 200
    lat, lon = rng.uniform(-60, 60, n), rng.uniform(102.1, 107.9, n)
    rph = np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-30, 30, n), rng.uniform(-180, 180, n)])
    B = rot.boresight_from_paper_deg(*PAPER_BORESIGHT_DEG)
    out = cv.convert_angles_deg(rph, "rph-ned", "opk", lat_deg=lat, lon_deg=lon, to_crs="EPSG:32648",
                                R_c2b=R_C2B_FORWARD_X, boresight_deg=PAPER_BORESIGHT_DEG)
    assert out.shape == (n, 3)
    R_ref = frames.camera_rotation_grid("EPSG:32648", lat, lon, *rph.T, R_c2b=R_C2B_FORWARD_X, B=B)
    assert np.max(rot.geodesic_angle_deg(rot.rot_from_opk_deg(*out.T), R_ref)) < ROUND_TRIP_DEG


# ------------------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("crs", ["EPSG:32648", "EPSG:4544", "EPSG:4979", "EPSG:4978"])
@pytest.mark.parametrize("mount", ["nadir", "forward-x"])
def test_round_trip_rph_camera_rph(crs, mount):
    rng = np.random.default_rng(17)
    n = 100
    lat, lon = rng.uniform(24, 28, n), rng.uniform(103, 107, n)
    rph = np.column_stack([rng.uniform(-45, 45, n), rng.uniform(-89, 89, n), rng.uniform(-180, 180, n)])
    M = rot.R_C2B_NADIR if mount == "nadir" else R_C2B_FORWARD_X
    for conv in ("opk", "pok"):
        cam = cv.convert_angles_deg(rph, "rph-ned", conv, lat_deg=lat, lon_deg=lon, to_crs=crs, R_c2b=M,
                                    boresight_deg=PAPER_BORESIGHT_DEG)
        back = cv.convert_angles_deg(cam, conv, "rph-ned", lat_deg=lat, lon_deg=lon, from_crs=crs, R_c2b=M,
                                     boresight_deg=PAPER_BORESIGHT_DEG)
        assert np.max(rot.geodesic_angle_deg(rot.rot_from_rph_deg(*back.T), rot.rot_from_rph_deg(*rph.T))) \
            < ROUND_TRIP_DEG


def test_level_flight_kappa():
    """CONVENTIONS.md §2d: level flight, nadir mount: kappa = gamma - psi in the grid, -psi in ENU; x-forward
    mount: kappa = 90 - psi (ENU)."""
    lat, lon = 26.25, 105.93
    gamma = frames.meridian_convergence_deg("EPSG:32648", lon, lat)
    assert abs(gamma - 0.411358) < 1e-6
    for psi in (0.0, 37.0, 90.0, -135.0):
        grid = cv.convert_angles_deg([0, 0, psi], "rph-ned", "opk", lat_deg=lat, lon_deg=lon, to_crs="EPSG:32648")
        enu = cv.convert_angles_deg([0, 0, psi], "rph-ned", "opk", lat_deg=lat, lon_deg=lon, to_crs="EPSG:4979")
        fwd = cv.convert_angles_deg([0, 0, psi], "rph-ned", "opk", lat_deg=lat, lon_deg=lon, to_crs="EPSG:4979",
                                    R_c2b=R_C2B_FORWARD_X)
        assert _miss(grid, (0, 0, gamma - psi)) < ANGLE_ATOL_DEG
        assert _miss(enu, (0, 0, -psi)) < ANGLE_ATOL_DEG
        assert _miss(fwd, (0, 0, 90 - psi)) < ANGLE_ATOL_DEG


# ------------------------------------------------------------------------------------------------ boresight
@pytest.mark.parametrize("row", BORESIGHT, ids=[r["id"] for r in BORESIGHT])
def test_camera_to_camera_applies_boresight_on_the_right(row):
    """pok -> pok in one frame with the boresight: the paper's Table 1 -> Table 2 (boresight_synthetic t1 -> t2);
    no position is needed."""
    t1 = [_f(row, f"t1_{a}") for a in ("phi", "omega", "kappa")]
    t2 = [_f(row, f"t2_{a}") for a in ("phi", "omega", "kappa")]
    assert _miss(cv.convert_angles_deg(t1, "pok", "pok", boresight_deg=PAPER_BORESIGHT_DEG), t2) < ANGLE_ATOL_DEG
    wrong = [_f(row, f"wrong_BR1_{a}") for a in ("phi", "omega", "kappa")]
    assert _miss(cv.convert_angles_deg(t1, "pok", "pok", boresight_deg=PAPER_BORESIGHT_DEG), wrong) > 0.01


def test_apply_and_implied_boresight():
    rng = np.random.default_rng(2)
    R1 = rot.exp_so3(rng.normal(size=(20, 3)))
    B = rot.boresight_from_paper_deg(*PAPER_BORESIGHT_DEG)
    R2 = cv.apply_boresight(R1, B)
    np.testing.assert_allclose(R2, R1 @ B, rtol=0, atol=1e-15)
    implied = cv.implied_boresight_deg(R1, R2)
    assert implied.shape == (20, 3)
    np.testing.assert_allclose(implied, np.tile(PAPER_BORESIGHT_DEG, (20, 1)), rtol=0, atol=ANGLE_ATOL_DEG)
    with pytest.raises(InputError):
        cv.apply_boresight(R1, rot.boresight_first_order_from_paper_deg(*PAPER_BORESIGHT_DEG))  # not a rotation


# --------------------------------------------------------------------------------------------------- errors
def test_conversion_errors():
    with pytest.raises(InputError, match="convention"):
        cv.convert_angles_deg([0, 0, 0], "ypr", "opk")
    with pytest.raises(InputError, match="camera convention"):
        cv.convert_angles_deg([0, 0, 0], "rph-ned", "rph-ned", boresight_deg=PAPER_BORESIGHT_DEG)
    with pytest.raises(InputError, match="to_crs"):
        cv.convert_angles_deg([0, 0, 0], "rph-ned", "opk", lat_deg=26.0, lon_deg=105.0)
    with pytest.raises(InputError, match="position"):
        cv.convert_angles_deg([0, 0, 0], "rph-ned", "opk", to_crs="EPSG:32648")
    with pytest.raises(InputError, match="finite"):
        cv.convert_angles_deg([0, np.nan, 0], "opk", "pok")
    with pytest.raises(InputError, match="boresight"):
        cv.convert_angles_deg([0, 0, 0], "opk", "pok", boresight_deg=(1, 2))
    with pytest.raises(InputError, match="reflection"):
        cv.convert_angles_deg([0, 0, 0], "rph-ned", "opk", lat_deg=26.0, lon_deg=105.0, to_crs="EPSG:32648",
                              R_c2b=np.diag([1.0, 1.0, -1.0]))


# --------------------------------------------------------------------------------------------------- tables
HEADER = "image,x,y,z,roll_deg,pitch_deg,heading_deg"


def _write(tmp_path, text, name="att.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_table_round_trip_and_passthrough(tmp_path):
    src = _write(tmp_path, "# a comment line\nimage,time_s,x,y,z,roll_deg,pitch_deg,heading_deg,strip\n"
                 "0154,1002.5,105.9312,26.2547,2912.4,0.41,-1.20,91.8,3\n"
                 "0155,1007.5,105.9330,26.2547,2912.9,-0.3,1.5,-88.0,3\n")
    before = src.read_bytes()
    table = attitudes.read_attitude_table(src, "rph-ned", "EPSG:4979")
    assert list(table.image) == ["0154", "0155"] and list(table.extra) == ["time_s", "strip"]
    out = attitudes.convert_table(table, "opk", "EPSG:32648", boresight_deg=PAPER_BORESIGHT_DEG)
    assert out.xyz[0, 0] > 500000 and out.crs == "EPSG:32648"
    dst = tmp_path / "out.csv"
    attitudes.write_attitude_table(dst, out, comments=["test"])
    again = attitudes.read_attitude_table(dst, "opk", "EPSG:32648")
    np.testing.assert_array_equal(again.angles_deg, out.angles_deg)  # shortest round-trip text: exact
    np.testing.assert_array_equal(again.xyz, out.xyz)
    assert list(again.extra["time_s"]) == ["1002.5", "1007.5"]
    back = attitudes.convert_table(again, "rph-ned", "EPSG:4979", boresight_deg=PAPER_BORESIGHT_DEG)
    np.testing.assert_allclose(back.xyz, table.xyz, rtol=0, atol=1e-8)  # degrees and metres
    assert np.max(rot.geodesic_angle_deg(rot.rot_from_rph_deg(*back.angles_deg.T),
                                         rot.rot_from_rph_deg(*table.angles_deg.T))) < ROUND_TRIP_DEG
    assert src.read_bytes() == before  # the input is never modified


@pytest.mark.parametrize("text, line, column", [
    (HEADER + "\n1,105.9,26.2,100,0,abc,0\n", 2, "pitch_deg"),
    (HEADER + "\n1,105.9,26.2,100,0,0,0\n2,105.9,26.2,,0,0,0\n", 3, "z"),
    (HEADER + "\n1,105.9,26.2,100,0,0,0\n1,105.9,26.2,100,0,0,0\n", 3, "image"),
    (HEADER + "\n1,105.9,26.2,100,0,95,0\n", 2, "pitch_deg"),
    (HEADER + "\n1,105.9,96.2,100,0,0,0\n", 2, "y"),
    ("image,x,y,z,roll_deg,pitch_deg\n1,105.9,26.2,100,0,0\n", 1, "heading_deg"),
    (HEADER + ",sigma_roll_deg\n1,105.9,26.2,100,0,0,0,0.01\n", 1, "sigma_roll_deg"),
])
def test_table_errors_name_file_line_column(tmp_path, text, line, column):
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        attitudes.read_attitude_table(path, "rph-ned", "EPSG:4979")
    assert err.value.file == str(path) and err.value.line == line and err.value.column == column


def test_table_wrong_convention_columns(tmp_path):
    path = _write(tmp_path, HEADER + "\n1,105.9,26.2,100,0,0,0\n")
    with pytest.raises(InputError) as err:
        attitudes.read_attitude_table(path, "opk", "EPSG:4979")
    assert err.value.line == 1 and err.value.column in ("roll_deg", "omega_deg")
