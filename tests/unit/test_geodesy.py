"""iso.geometry.geodesy: WGS84 closed forms against pyproj, CRS handling, convergence sign, axis order and handedness."""

import numpy as np
import pyproj
import pytest

from iso.geometry import geodesy
from iso.errors import InputError
from iso.geometry.frames import LocalFrame
from iso.geometry.geodesy import (
    R_crs2enu, R_l2e, R_n2e, crs_from_geodetic, ecef_from_geodetic, geodetic_from_crs, geodetic_from_ecef,
    meridian_convergence_deg, parse_crs, scale_factor,
)
from iso.geometry.rotations import T_NED_ENU, check_rotation
from tests.tolerances import COORD_ATOL_M

#: Metres per radian of latitude/longitude used to express angle errors as distances (upper bound).
M_PER_RAD = geodesy.WGS84_A
#: Below this height PROJ's ECEF -> geodetic agrees with the exact inverse to better than 1e-6 m.
PROJ_INVERSE_EXACT_BELOW_M = 1e4
#: Finite-difference step for the numerical Jacobian of a projection, metres.
FD_STEP_M = 1.0
#: Direction agreement of the numerical Jacobian with R_crs2l (FD error ~1e-9, anisotropy h/R ~1e-7 at most).
JACOBIAN_DIR_ATOL = 1e-7
#: Spherical convergence atan(tan(dlon) sin(lat)) vs the ellipsoidal one, degrees (e'^2 terms, < 3 deg from CM).
SPHERICAL_GAMMA_ATOL_DEG = 0.01


def _pyproj(src, dst):
    return pyproj.Transformer.from_crs(src, dst, always_xy=True)


def _worldwide(rng, n):
    lat = np.concatenate([[90.0, -90.0, 0.0, 89.9999999], rng.uniform(-90.0, 90.0, n)])
    lon = np.concatenate([[0.0, 180.0, -180.0, 179.9999], rng.uniform(-180.0, 180.0, n)])
    h = np.concatenate([[0.0, 100.0, -50.0, 1e4], rng.uniform(-1000.0, 1e5, n)])
    return lat, lon, h


# ---------------------------------------------------------------------------------------------- ECEF
def test_ecef_from_geodetic_against_pyproj():
    lat, lon, h = _worldwide(np.random.default_rng(2024), 5000)
    want = np.column_stack(_pyproj("EPSG:4979", "EPSG:4978").transform(lon, lat, h))
    assert np.abs(ecef_from_geodetic(lat, lon, h) - want).max() < COORD_ATOL_M


def _geodetic_error_m(lat_a, lon_a, h_a, lat_b, lon_b, h_b):
    """Largest of the north, east and up differences between two sets of geodetic coordinates, metres."""
    dlat = np.abs(np.radians(lat_a - lat_b)) * M_PER_RAD
    dlon = np.abs(np.radians((lon_a - lon_b + 180.0) % 360.0 - 180.0) * np.cos(np.radians(lat_b))) * M_PER_RAD
    return max(dlat.max(), dlon.max(), np.abs(h_a - h_b).max())


def test_geodetic_from_ecef_against_pyproj():
    lat, lon, h = _worldwide(np.random.default_rng(2025), 5000)
    xyz = np.column_stack(_pyproj("EPSG:4979", "EPSG:4978").transform(lon, lat, h))
    assert _geodetic_error_m(*geodetic_from_ecef(xyz), lat, lon, h) < COORD_ATOL_M
    # PROJ's inverse is one Bowring step, whose error grows as h^2 (1e-4 m at 100 km): compare below 10 km.
    low = h < PROJ_INVERSE_EXACT_BELOW_M
    lon_p, lat_p, h_p = _pyproj("EPSG:4978", "EPSG:4979").transform(*xyz[low].T)
    lat2, lon2, h2 = geodetic_from_ecef(xyz[low])
    assert _geodetic_error_m(lat2, lon2, h2, lat_p, lon_p, h_p) < COORD_ATOL_M


def test_scalars_give_scalars_and_shapes_broadcast():
    lat, lon, h = geodetic_from_ecef(ecef_from_geodetic(26.25, 105.93, 1400.0))
    assert all(isinstance(v, float) for v in (lat, lon, h))
    assert ecef_from_geodetic(26.25, 105.93, 1400.0).shape == (3,)
    assert ecef_from_geodetic([1.0, 2.0], 105.93, 0.0).shape == (2, 3)
    assert R_n2e(10.0, 20.0).shape == (3, 3) and R_n2e([10.0, 11.0], 20.0).shape == (2, 3, 3)
    with pytest.raises(InputError):
        geodetic_from_ecef(np.zeros((5, 2)))
    with pytest.raises(InputError):
        ecef_from_geodetic(np.nan, 0.0, 0.0)


def test_R_n2e_and_R_l2e_are_rotations_differing_by_T():
    rng = np.random.default_rng(3)
    lat, lon = rng.uniform(-90, 90, 50), rng.uniform(-180, 180, 50)
    check_rotation(R_n2e(lat, lon))
    check_rotation(R_l2e(lat, lon))
    assert np.abs(R_n2e(lat, lon) - R_l2e(lat, lon) @ T_NED_ENU).max() < 1e-15
    # The up column is the ellipsoid normal: the direction in which ECEF moves with h.
    d = ecef_from_geodetic(lat, lon, 1.0) - ecef_from_geodetic(lat, lon, 0.0)
    assert np.abs(d - R_l2e(lat, lon)[:, :, 2]).max() < 1e-8


# ----------------------------------------------------------------------------------------------- CRS
def test_parse_crs_and_cache():
    assert parse_crs("EPSG:32648").to_epsg() == 32648
    assert parse_crs(4544).to_epsg() == 4544
    assert parse_crs(parse_crs("EPSG:4979")).to_epsg() == 4979
    for bad in ["EPSG:999999", "not a crs", "", None]:
        with pytest.raises(InputError):
            parse_crs(bad)
    assert geodesy._info("EPSG:32648") is geodesy._info("EPSG:32648")  # transformers are built once


def test_geoid_heights_without_grid_are_refused():
    with pytest.raises(InputError, match="geoid grid"):
        crs_from_geodetic("EPSG:32648+5773", 26.25, 105.93, 1400.0)
    with pytest.raises(InputError, match="vertical CRS"):
        crs_from_geodetic("EPSG:5773", 26.25, 105.93, 1400.0)


def test_two_d_crs_carry_ellipsoidal_height():
    for crs in ("EPSG:4326", "EPSG:32648", "EPSG:4544"):
        xyz = crs_from_geodetic(crs, 26.25, 105.93, 1234.5)
        assert abs(xyz[2] - 1234.5) < COORD_ATOL_M
        assert abs(geodetic_from_crs(crs, xyz)[2] - 1234.5) < COORD_ATOL_M
    lon, lat, h = crs_from_geodetic("EPSG:4326", 26.25, 105.93, 10.0)
    assert (lon, lat) == (105.93, 26.25)


def test_gk_is_stored_east_north_although_its_authority_order_is_north_east():
    E, N, _ = crs_from_geodetic("EPSG:4544", 26.25, 105.93, 0.0)
    x_auth, y_auth = pyproj.Transformer.from_crs("EPSG:4490", "EPSG:4544").transform(26.25, 105.93)
    assert abs(E - y_auth) < COORD_ATOL_M and abs(N - x_auth) < COORD_ATOL_M
    assert abs(E - 500000.0) < 100e3 and N > 2.5e6  # CM 105E: false easting 500 km


def test_out_of_domain_and_impossible_latitudes_are_input_errors():
    with pytest.raises(InputError, match="domain"):
        crs_from_geodetic("EPSG:32648", 0.0, 195.0, 0.0)
    with pytest.raises(InputError, match="latitude"):
        geodetic_from_crs("EPSG:4979", [26.25, 105.93, 0.0])  # (lat, lon) given instead of (lon, lat)


# -------------------------------------------------------------------------------- convergence, scale
CENTRAL_MERIDIANS = {"EPSG:32648": 105.0, "EPSG:4544": 105.0, "EPSG:32756": 153.0, "EPSG:32634": 21.0,
                     "EPSG:32632": 9.0, "EPSG:32613": -105.0, "EPSG:32631": 3.0}


@pytest.mark.parametrize("crs", sorted(CENTRAL_MERIDIANS))
def test_convergence_sign_follows_gauss_bomford(crs):
    """gamma ~ atan(tan(dlon) sin(lat)): > 0 east of the CM in the north, and west of it in the south."""
    rng = np.random.default_rng(5)
    lam0 = CENTRAL_MERIDIANS[crs]
    lat = rng.uniform(-60.0, -5.0, 100) if crs == "EPSG:32756" else rng.uniform(5.0, 70.0, 100)
    lon = lam0 + rng.uniform(-2.9, 2.9, 100)
    gamma = meridian_convergence_deg(crs, lon, lat)
    spherical = np.degrees(np.arctan(np.tan(np.radians(lon - lam0)) * np.sin(np.radians(lat))))
    assert np.abs(gamma - spherical).max() < SPHERICAL_GAMMA_ATOL_DEG
    assert np.all(np.sign(gamma) == np.sign((lon - lam0) * lat))


def test_convergence_anshun_and_scale():
    for crs, k in (("EPSG:32648", 0.999707), ("EPSG:4544", 1.000107)):
        assert abs(meridian_convergence_deg(crs, 105.93, 26.25) - 0.411358) < 1e-6  # CONVENTIONS §2c
        assert abs(scale_factor(crs, 105.93, 26.25) - k) < 1e-6
    assert meridian_convergence_deg("EPSG:4326", 105.93, 26.25) == 0.0
    assert np.all(meridian_convergence_deg("EPSG:4979", [1.0, 2.0], [3.0, 4.0]) == 0.0)
    with pytest.raises(InputError, match="no map scale"):
        scale_factor("EPSG:4979", 105.93, 26.25)


def test_grids_without_east_north_axes_have_no_grid_rotation():
    for crs in ("EPSG:2053", "EPSG:3413", "EPSG:4978"):  # west/south, polar south/south, geocentric
        with pytest.raises(InputError, match="grid"):
            meridian_convergence_deg(crs, 20.0, -30.0)


# ------------------------------------------------------------------------- R_crs2l, handedness
def _jacobian_l_to_crs(frame, crs_text, xyz_l0, always_xy=True):
    """d(crs coordinates)/d(local coordinates) at xyz_l0, central differences, in the given axis order."""
    to = pyproj.Transformer.from_crs("EPSG:4979", parse_crs(crs_text).to_3d(), always_xy=always_xy)
    J = np.empty((3, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = FD_STEP_M
        out = []
        for sign in (1.0, -1.0):
            lat, lon, h = frame.geodetic_from_local(xyz_l0 + sign * step)
            out.append(np.array(to.transform(lon, lat, h) if always_xy else to.transform(lat, lon, h)))
        J[:, j] = (out[0] - out[1]) / (2.0 * FD_STEP_M)
    return J


@pytest.mark.parametrize("crs,lat0,lon0", [("EPSG:32648", 26.25, 105.93), ("EPSG:4544", 26.25, 105.93),
                                           ("EPSG:32756", -33.86, 151.2), ("EPSG:32634", 69.65, 18.96)])
def test_R_crs2l_against_pyproj_jacobian(crs, lat0, lon0):
    """Rows of d(E, N, h)/d(l), normalised, are the grid axes in l: R_crs2l^T (independent of gamma's source)."""
    frame = LocalFrame(lat0, lon0, 300.0)
    xyz_l0 = np.array([15e3, -12e3, 900.0])
    J = _jacobian_l_to_crs(frame, crs, xyz_l0)
    R_l2g = J / np.linalg.norm(J, axis=1, keepdims=True)
    R_g2l = frame.R_crs2l(crs, frame.crs_from_local(crs, xyz_l0))
    assert np.abs(R_l2g - R_g2l.T).max() < JACOBIAN_DIR_ATOL
    assert np.linalg.det(J) > 0.0  # (E, N, Up) is right-handed


def test_north_east_up_triple_is_left_handed():
    """EPSG:4544 in its authority order (X = north, Y = east, h): det -1, so no rotation matrix represents it."""
    frame = LocalFrame(26.25, 105.93, 1400.0)
    J_auth = _jacobian_l_to_crs(frame, "EPSG:4544", np.array([2e3, 3e3, 100.0]), always_xy=False)
    N_E_U = J_auth / np.linalg.norm(J_auth, axis=1, keepdims=True)
    assert np.linalg.det(N_E_U) == pytest.approx(-1.0, abs=1e-6)
    with pytest.raises(InputError, match="determinant"):
        check_rotation(N_E_U, atol=1e-6)
    assert np.linalg.det(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])) == -1.0


def test_R_crs2enu_by_kind():
    gamma = meridian_convergence_deg("EPSG:32648", 105.93, 26.25)
    R = R_crs2enu("EPSG:32648", 26.25, 105.93)
    # Grid north (0, 1, 0) in ENU lies at azimuth gamma, east of true north.
    assert np.abs(R @ [0.0, 1.0, 0.0] - [np.sin(np.radians(gamma)), np.cos(np.radians(gamma)), 0.0]).max() < 1e-15
    assert np.abs(R_crs2enu("EPSG:4326", 26.25, 105.93) - np.eye(3)).max() == 0.0
    assert np.abs(R_crs2enu("EPSG:4978", 26.25, 105.93) - R_l2e(26.25, 105.93).T).max() == 0.0
