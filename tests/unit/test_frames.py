"""iso.geometry.frames: every row of georef.csv, the wrong variants it exposes, and round trips through the local frame."""

import numpy as np
import pytest

from iso.errors import InputError
from iso.geometry.frames import (
    LocalFrame, R_l2e, body_rotation_local, camera_centre_local, camera_rotation_grid, camera_rotation_local,
    crs_from_geodetic, ecef_from_geodetic, grid_heading_deg, meridian_convergence_deg, reference_point_local,
    scale_factor,
)
from iso.geometry.rotations import (
    F_CV_PHOTO, R_C2B_NADIR, T_NED_ENU, boresight_first_order_from_paper_deg, boresight_from_paper_deg,
    geodesic_angle_deg, opk_deg_from_rot, pok_deg_from_rot, rot_from_rph_deg, rz, wrap_deg,
)
from tests.conftest import read_vectors
from tests.tolerances import ANGLE_ATOL_DEG, COORD_ATOL_M, MATRIX_ATOL

ROWS = read_vectors("georef.csv")
ROW_IDS = [f"{r['id']}-{r['site']}" for r in ROWS]
#: The paper's boresight (ax, ay, az), degrees; the *_bs_* columns apply it exactly: R_c^m = R_b^m M B.
PAPER_BORESIGHT_DEG = (-0.2464, -0.5959, 0.4927)
B_PAPER = boresight_from_paper_deg(*PAPER_BORESIGHT_DEG)
#: Mean Earth radius for the curvature-rotation bound (the angle between the normals at O and P is ~ d / R).
EARTH_RADIUS_M = 6371e3
#: The curvature rotation left out must cost at least this fraction of d / R (it is ~1.0 of it).
CURVATURE_FRACTION = 0.8
#: Rows farther than this from their origin must show the curvature rotation.
FAR_FROM_ORIGIN_M = 500.0
#: Rows with |gamma| above this must show the convergence (equator_cm sits on its central meridian: gamma = 0).
GAMMA_VISIBLE_DEG = 0.01


def f(row, key):
    return float(row[key])


def matrix(row, prefix):
    return np.array([[f(row, f"{prefix}_{i}{j}") for j in range(3)] for i in range(3)])


def angles(row, prefix, names):
    return np.array([f(row, f"{prefix}_{n}") for n in names])


def frame_of(row):
    return LocalFrame(f(row, "lat0_deg"), f(row, "lon0_deg"), f(row, "h0_m"))


def position(row):
    return f(row, "lat_deg"), f(row, "lon_deg"), f(row, "h_ell_m")


def attitude(row):
    return f(row, "roll_deg"), f(row, "pitch_deg"), f(row, "heading_deg")


def assert_angles(got, want, what):
    err = np.abs(wrap_deg(np.asarray(got) - want))
    assert err.max() < ANGLE_ATOL_DEG, f"{what}: {got} vs {want} (error {err.max():.3g} deg)"


def assert_matrix(got, want, what):
    err = np.abs(got - want).max()
    assert err < MATRIX_ATOL, f"{what}: max element error {err:.3g}"


def distance_from_origin_m(row):
    return float(np.hypot(f(row, "enu_e"), f(row, "enu_n")))


rows = pytest.mark.parametrize("row", ROWS, ids=ROW_IDS)


def test_every_row_is_parametrised():
    assert len(ROWS) == 84


# ----------------------------------------------------------------------------------------- local frame l
@rows
def test_body_rotation_from_ins(row):
    assert_matrix(rot_from_rph_deg(*attitude(row)), matrix(row, "Rb2n"), "Rb2n")


@rows
def test_local_coordinates(row):
    enu = frame_of(row).local_from_geodetic(*position(row))
    want = [f(row, "enu_e"), f(row, "enu_n"), f(row, "enu_u")]
    assert np.abs(enu - want).max() < COORD_ATOL_M


@rows
def test_R_n2l_with_curvature(row):
    lat, lon, _ = position(row)
    assert_matrix(frame_of(row).R_n2l(lat, lon), matrix(row, "Rn2l"), "Rn2l")


@rows
def test_camera_rotation_local(row):
    lat, lon, _ = position(row)
    R_c2l = camera_rotation_local(frame_of(row), lat, lon, *attitude(row))
    assert_matrix(R_c2l, matrix(row, "Rc2l"), "Rc2l")
    assert_angles(opk_deg_from_rot(R_c2l), angles(row, "opk_l", ("omega", "phi", "kappa")), "opk_l")
    assert_angles(pok_deg_from_rot(R_c2l), angles(row, "pok_l", ("phi", "omega", "kappa")), "pok_l")
    assert_matrix(R_c2l @ F_CV_PHOTO, matrix(row, "Rk2l"), "Rk2l")


@rows
def test_camera_rotation_local_with_paper_boresight(row):
    lat, lon, _ = position(row)
    R_c2l = camera_rotation_local(frame_of(row), lat, lon, *attitude(row), R_c2b=R_C2B_NADIR, B=B_PAPER)
    assert_angles(opk_deg_from_rot(R_c2l), angles(row, "opk_l_bs", ("omega", "phi", "kappa")), "opk_l_bs")
    assert_angles(pok_deg_from_rot(R_c2l), angles(row, "pok_l_bs", ("phi", "omega", "kappa")), "pok_l_bs")


@rows
def test_naive_local_rotation_is_the_column_and_is_wrong_away_from_origin(row):
    lat, lon, _ = position(row)
    R_naive = T_NED_ENU @ rot_from_rph_deg(*attitude(row)) @ R_C2B_NADIR
    assert_angles(opk_deg_from_rot(R_naive), angles(row, "opk_l_naive", ("omega", "phi", "kappa")), "naive")
    error_deg = geodesic_angle_deg(R_naive, matrix(row, "Rc2l"))
    d = distance_from_origin_m(row)
    if d > FAR_FROM_ORIGIN_M:
        assert error_deg > CURVATURE_FRACTION * np.degrees(d / EARTH_RADIUS_M), (d, error_deg)
    else:  # at the origin R_n^l = T exactly
        assert error_deg < 1e-9


@rows
def test_lever_arm_in_body_axes(row):
    frame = frame_of(row)
    lat, lon, h = position(row)
    X_A = frame.local_from_geodetic(lat, lon, h)
    R_b2l = body_rotation_local(frame, lat, lon, *attitude(row))
    lever = np.array([f(row, "lever_fwd"), f(row, "lever_right"), f(row, "lever_down")])
    C = camera_centre_local(X_A, R_b2l, lever)
    want = [f(row, "cam_enu_e"), f(row, "cam_enu_n"), f(row, "cam_enu_u")]
    assert np.abs(C - want).max() < COORD_ATOL_M
    assert np.abs(reference_point_local(C, R_b2l, lever) - X_A).max() < 1e-9
    # The mistake of adding the lever arm in world axes is off by decimetres (CONVENTIONS §3 #12).
    assert np.linalg.norm(X_A + lever - want) > 0.1


# ---------------------------------------------------------------------------------------------- grid g
@rows
def test_grid_coordinates(row):
    E, N, h = crs_from_geodetic(row["grid_crs"], *position(row))
    assert abs(E - f(row, "grid_E")) < COORD_ATOL_M and abs(N - f(row, "grid_N")) < COORD_ATOL_M
    assert abs(h - f(row, "h_ell_m")) < COORD_ATOL_M  # z stays the ellipsoidal height


@rows
def test_convergence_scale_and_grid_heading(row):
    lat, lon, _ = position(row)
    crs = row["grid_crs"]
    gamma = meridian_convergence_deg(crs, lon, lat)
    assert abs(gamma - f(row, "gamma_deg")) < ANGLE_ATOL_DEG
    assert abs(gamma - f(row, "gamma_pyproj_deg")) < ANGLE_ATOL_DEG
    assert abs(scale_factor(crs, lon, lat) - f(row, "k")) < MATRIX_ATOL
    assert_angles(grid_heading_deg(crs, lat, lon, f(row, "heading_deg")), f(row, "heading_grid_deg"), "heading")


@rows
def test_camera_rotation_grid(row):
    lat, lon, _ = position(row)
    crs = row["grid_crs"]
    R_c2g = camera_rotation_grid(crs, lat, lon, *attitude(row))
    assert_matrix(R_c2g, matrix(row, "Rc2g"), "Rc2g")
    assert_angles(opk_deg_from_rot(R_c2g), angles(row, "opk_g", ("omega", "phi", "kappa")), "opk_g")
    assert_angles(pok_deg_from_rot(R_c2g), angles(row, "pok_g", ("phi", "omega", "kappa")), "pok_g")
    R_bs = camera_rotation_grid(crs, lat, lon, *attitude(row), R_c2b=R_C2B_NADIR, B=B_PAPER)
    assert_angles(opk_deg_from_rot(R_bs), angles(row, "opk_g_bs", ("omega", "phi", "kappa")), "opk_g_bs")
    assert_angles(pok_deg_from_rot(R_bs), angles(row, "pok_g_bs", ("phi", "omega", "kappa")), "pok_g_bs")


@rows
def test_grid_without_convergence_is_the_column_and_is_wrong(row):
    R_noconv = T_NED_ENU @ rot_from_rph_deg(*attitude(row)) @ R_C2B_NADIR
    assert_angles(opk_deg_from_rot(R_noconv), angles(row, "opk_g_noconv", ("omega", "phi", "kappa")), "noconv")
    gamma = f(row, "gamma_deg")
    # Rz(gamma) on the left: the rotation left out is exactly |gamma|.
    assert abs(geodesic_angle_deg(R_noconv, matrix(row, "Rc2g")) - abs(gamma)) < ANGLE_ATOL_DEG
    if abs(gamma) > GAMMA_VISIBLE_DEG:
        assert geodesic_angle_deg(R_noconv, matrix(row, "Rc2g")) > GAMMA_VISIBLE_DEG


@rows
def test_flipped_convergence_sign_is_off_by_twice_gamma(row):
    gamma = f(row, "gamma_deg")
    R_flipped = rz(np.radians(-gamma)) @ T_NED_ENU @ rot_from_rph_deg(*attitude(row)) @ R_C2B_NADIR
    error_deg = geodesic_angle_deg(R_flipped, matrix(row, "Rc2g"))
    assert abs(error_deg - 2.0 * abs(gamma)) < ANGLE_ATOL_DEG
    if abs(gamma) > GAMMA_VISIBLE_DEG:
        assert error_deg > 2.0 * GAMMA_VISIBLE_DEG


@rows
def test_R_crs2l_maps_the_grid_rotation_to_the_local_one(row):
    frame = frame_of(row)
    lat, lon, h = position(row)
    crs = row["grid_crs"]
    xyz_g = crs_from_geodetic(crs, lat, lon, h)
    R_g2l = frame.R_crs2l(crs, xyz_g)
    assert_matrix(R_g2l @ matrix(row, "Rc2g"), matrix(row, "Rc2l"), "R_g2l Rc2g vs Rc2l")
    # Geographic 3D at the same point: the ENU frame at P.
    R_enu2l = frame.R_crs2l("EPSG:4979", [lon, lat, h])
    assert_matrix(R_enu2l @ T_NED_ENU, matrix(row, "Rn2l"), "R_enu2l T vs Rn2l")


# -------------------------------------------------------------------------- wrong variants, far rows
FAR_ROWS = [r for r in ROWS if r["site"].startswith("anshun_20km")]


@pytest.mark.parametrize("row", FAR_ROWS, ids=[f"{r['id']}-{r['site']}" for r in FAR_ROWS])
def test_wrong_variants_fail_on_the_far_rows(row):
    """Dropping R_n^l's curvature or flipping gamma is far outside the tolerances at 20 km (CONVENTIONS §3 #8-#9)."""
    frame = frame_of(row)
    lat, lon, _ = position(row)
    R_right = camera_rotation_local(frame, lat, lon, *attitude(row))
    R_no_curvature = T_NED_ENU @ rot_from_rph_deg(*attitude(row)) @ R_C2B_NADIR
    assert geodesic_angle_deg(R_no_curvature, R_right) > 0.15                    # ~0.18 deg at 20 km
    assert np.abs(R_no_curvature - matrix(row, "Rc2l")).max() > 1e4 * MATRIX_ATOL
    gamma = meridian_convergence_deg(row["grid_crs"], lon, lat)
    R_flipped = rz(np.radians(-gamma)) @ T_NED_ENU @ rot_from_rph_deg(*attitude(row)) @ R_C2B_NADIR
    assert geodesic_angle_deg(R_flipped, matrix(row, "Rc2g")) > 0.5              # 2 gamma ~ 0.6 deg here


def test_first_order_boresight_is_rejected():
    B1 = boresight_first_order_from_paper_deg(*PAPER_BORESIGHT_DEG)
    with pytest.raises(InputError, match="orthonormal"):
        camera_rotation_local(LocalFrame(26.25, 105.93, 1400.0), 26.25, 105.93, 0.0, 0.0, 0.0, B=B1)


# ------------------------------------------------------------------------------------ vectorisation
def test_chain_is_vectorised_over_rows():
    lat = np.array([f(r, "lat_deg") for r in ROWS[:48]])
    lon = np.array([f(r, "lon_deg") for r in ROWS[:48]])
    roll, pitch, heading = (np.array([f(r, k) for r in ROWS[:48]]) for k in ("roll_deg", "pitch_deg", "heading_deg"))
    frame = frame_of(ROWS[0])  # the first 48 rows share the Anshun origin
    R_c2l = camera_rotation_local(frame, lat, lon, roll, pitch, heading)
    assert R_c2l.shape == (48, 3, 3)
    assert_matrix(R_c2l, np.stack([matrix(r, "Rc2l") for r in ROWS[:48]]), "vectorised Rc2l")
    R_c2g = camera_rotation_grid("EPSG:4544", lat, lon, roll, pitch, heading, B=np.stack([B_PAPER] * 48))
    assert R_c2g.shape == (48, 3, 3)
    R_b2l = body_rotation_local(frame, lat, lon, roll, pitch, heading)
    C = camera_centre_local(np.zeros((48, 3)), R_b2l, [0.05, -0.02, 0.3])
    assert C.shape == (48, 3)


# ------------------------------------------------------------------------------------- local frame
def test_local_frame_validation():
    for bad in [(90.5, 0.0, 0.0), (float("nan"), 0.0, 0.0), (0.0, float("inf"), 0.0), (0.0, 0.0, "high")]:
        with pytest.raises(InputError):
            LocalFrame(*bad)
    frame = LocalFrame(26.25, 105.93, 1400)
    assert isinstance(frame.h0_m, float)
    with pytest.raises(InputError):
        frame.local_from_geodetic(91.0, 105.0, 0.0)
    with pytest.raises(InputError):
        frame.geodetic_from_local(np.zeros((4, 2)))


def test_origin_maps_to_zero_and_R_n2l_is_T_there():
    frame = LocalFrame(-33.86, 151.2, 200.0)
    assert np.abs(frame.local_from_geodetic(-33.86, 151.2, 200.0)).max() < 1e-9
    assert np.abs(frame.R_n2l(-33.86, 151.2) - T_NED_ENU).max() < 1e-15


def test_auto_frame_is_the_ecef_centroid():
    rng = np.random.default_rng(20240611)
    lat = 26.25 + rng.uniform(-0.1, 0.1, 200)
    lon = 105.93 + rng.uniform(-0.1, 0.1, 200)
    h = rng.uniform(1200.0, 1600.0, 200)
    frame = LocalFrame.auto(lat, lon, h)
    # Local coordinates are affine in ECEF, so the centroid's own coordinates sum to zero.
    assert np.abs(frame.local_from_geodetic(lat, lon, h).mean(axis=0)).max() < 1e-6
    one = LocalFrame.auto(10.0, 20.0, 30.0)
    assert abs(one.lat0_deg - 10.0) < 1e-12 and abs(one.lon0_deg - 20.0) < 1e-12 and abs(one.h0_m - 30.0) < 1e-8


def test_curvature_rotation_matches_its_first_order_form():
    """R_n^l T ~ I + [rho]x with rho = (-dlat, dlon cos(lat), dlon sin(lat)) (CONVENTIONS §2b)."""
    frame = LocalFrame(26.25, 105.93, 1400.0)
    lat, lon = 26.30, 105.98
    R = frame.R_n2l(lat, lon) @ T_NED_ENU
    dlat, dlon, phi = np.radians(lat - 26.25), np.radians(lon - 105.93), np.radians(lat)
    rho = np.array([-dlat, dlon * np.cos(phi), dlon * np.sin(phi)])
    rho_got = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    assert np.abs(rho_got - rho).max() < 1e-2 * np.abs(rho).max()  # second order in a 7 km offset


# ---------------------------------------------------------------------------------- round trips
ROUND_TRIP_CASES = [  # (CRS, origin lat, lon, h)
    ("EPSG:4979", 26.25, 105.93, 1400.0),
    ("EPSG:4326", 52.38, 9.72, 60.0),
    ("EPSG:4978", 69.65, 18.96, 300.0),
    ("EPSG:32648", 26.25, 105.93, 1400.0),
    ("EPSG:4544", 26.25, 105.93, 1400.0),
    ("EPSG:32756", -33.86, 151.2, 200.0),
    ("EPSG:32613", 40.01, -105.25, 1650.0),
]


@pytest.mark.parametrize("crs,lat0,lon0,h0", ROUND_TRIP_CASES, ids=[c[0] for c in ROUND_TRIP_CASES])
def test_round_trips_local_geodetic_crs(crs, lat0, lon0, h0):
    rng = np.random.default_rng(7)
    frame = LocalFrame(lat0, lon0, h0)
    xyz_l = np.column_stack([rng.uniform(-30e3, 30e3, 500), rng.uniform(-30e3, 30e3, 500),
                             rng.uniform(-500.0, 3000.0, 500)])
    lat, lon, h = frame.geodetic_from_local(xyz_l)
    assert np.abs(frame.local_from_geodetic(lat, lon, h) - xyz_l).max() < COORD_ATOL_M
    xyz_crs = frame.crs_from_local(crs, xyz_l)
    assert np.abs(frame.local_from_crs(crs, xyz_crs) - xyz_l).max() < COORD_ATOL_M
    assert np.abs(crs_from_geodetic(crs, lat, lon, h) - xyz_crs).max() < COORD_ATOL_M
    # Scalars in, (3,) out, equal to the vectorised result.
    one = frame.local_from_crs(crs, xyz_crs[0])
    assert one.shape == (3,) and np.abs(one - xyz_l[0]).max() < COORD_ATOL_M


def test_local_through_pyproj_geocentric_matches_own_ecef():
    rng = np.random.default_rng(11)
    frame = LocalFrame(-33.86, 151.2, 200.0)
    lat = -33.86 + rng.uniform(-0.3, 0.3, 300)
    lon = 151.2 + rng.uniform(-0.3, 0.3, 300)
    h = rng.uniform(0.0, 2000.0, 300)
    via_pyproj = frame.local_from_crs("EPSG:4978", crs_from_geodetic("EPSG:4978", lat, lon, h))
    via_own = (ecef_from_geodetic(lat, lon, h) - frame.origin_ecef) @ R_l2e(-33.86, 151.2)
    assert np.abs(via_pyproj - via_own).max() < COORD_ATOL_M
    R = frame.R_crs2l("EPSG:4978", crs_from_geodetic("EPSG:4978", lat[:3], lon[:3], h[:3]))
    assert np.abs(R - R_l2e(-33.86, 151.2).T).max() < 1e-15
