"""Tests of iso.geometry.camera: the projection vectors by three routes, GTSAM and OpenCV as oracles for the distortion
model, round trips, the k3 path for GTSAM, and the [camera] TOML table."""

from __future__ import annotations

import math
import tomllib

import cv2
import gtsam
import numpy as np
import pytest

from iso.geometry.camera import Camera, photo_from_pose3, pose3_from_photo
from iso.errors import InputError, NumericalError
from iso.geometry.rotations import F_CV_PHOTO, exp_so3, rot_from_opk_deg
from tests.conftest import read_vectors
from tests.tolerances import MATRIX_ATOL, PHOTO_ATOL_MM, PIXEL_ATOL_PX

#: Our distortion model against GTSAM Cal3DS2.uncalibrate and cv2.projectPoints (both double precision), px.
ORACLE_ATOL_PX = 1e-9
#: Undistortion inverts distortion to this, in normalised coordinates (1e-12 = 4e-9 px at f = 3600 px).
UNDISTORT_ATOL = 1e-12
#: Pixel -> ray -> pixel round trip, px.
ROUND_TRIP_ATOL_PX = 1e-9
#: Central-difference Jacobian check (step 1e-6 in normalised units gives truncation ~1e-12, rounding ~1e-10).
JACOBIAN_ATOL = 1e-8
#: A projection "differs" from the grid approximation when it is further than this from it, px.
GRID_DIFFERENCE_PX = 1e-3

#: Realistic lenses: a metric aerial camera, a consumer UAV camera (barrel), and one with pincushion and k3.
LENSES = [dict(k1=-0.01, k2=0.002, k3=0.0, p1=1e-5, p2=-2e-5),
          dict(k1=-0.12, k2=0.09, k3=0.0, p1=8e-4, p2=-5e-4),
          dict(k1=0.05, k2=-0.02, k3=0.004, p1=-3e-4, p2=6e-4)]


def _camera(**distortion) -> Camera:
    return Camera("uav", 5472, 3648, 3600.0, 2736.0, 1824.0, pixel_mm=0.0024, **distortion)


def _row_case(row):
    R = np.array([float(row[f"Rc2l_{i}{j}"]) for i in range(3) for j in range(3)]).reshape(3, 3)
    C = np.array([float(row[k]) for k in ("C_e", "C_n", "C_u")])
    X = np.array([float(row[k]) for k in ("X_e", "X_n", "X_u")])
    cx, cy = float(row["cx"]), float(row["cy"])
    cam = Camera(row["site"], int(round(2 * cx)), int(round(2 * cy)), float(row["f_px"]), cx, cy,
                 pixel_mm=float(row["pixel_mm"]))
    xy = np.array([float(row["x_mm"]), float(row["y_mm"])])
    uv = np.array([float(row["u_px"]), float(row["v_px"])])
    uv_grid = np.array([float(row["u_px_grid_approx"]), float(row["v_px_grid_approx"])])
    return cam, R, C, X, xy, uv, uv_grid


PROJECTION_ROWS = read_vectors("projection.csv")


# ----------------------------------------------------------------------------------------- projection.csv
def test_projection_vectors_are_all_there():
    assert len(PROJECTION_ROWS) == 32


@pytest.mark.parametrize("row", PROJECTION_ROWS, ids=lambda r: r["id"])
def test_projection_collinearity_route(row):
    cam, R, C, X, xy, uv, _ = _row_case(row)
    d = R.T @ (X - C)                          # the collinearity equations, written out here independently
    f_mm = cam.focal_px * cam.pixel_mm
    assert np.abs(np.array([-f_mm * d[0] / d[2], -f_mm * d[1] / d[2]]) - xy).max() <= PHOTO_ATOL_MM
    uv_ours, in_front = cam.project(R, C, X[None])
    assert in_front.tolist() == [True]
    assert np.abs(uv_ours[0] - uv).max() <= PIXEL_ATOL_PX
    assert np.abs(cam.photo_mm_from_pixel(uv_ours[0]) - xy).max() <= PHOTO_ATOL_MM


@pytest.mark.parametrize("row", PROJECTION_ROWS, ids=lambda r: r["id"])
def test_projection_photo_to_pixel_route(row):
    cam, _, _, _, xy, uv, _ = _row_case(row)
    assert np.abs(cam.pixel_from_photo_mm(xy) - uv).max() <= PIXEL_ATOL_PX
    assert np.abs(cam.photo_mm_from_pixel(uv) - xy).max() <= PHOTO_ATOL_MM


@pytest.mark.parametrize("row", PROJECTION_ROWS, ids=lambda r: r["id"])
def test_projection_gtsam_route(row):
    cam, R, C, X, _, uv, _ = _row_case(row)
    pose = pose3_from_photo(R, C)
    assert np.abs(pose.rotation().matrix() - R @ F_CV_PHOTO).max() <= MATRIX_ATOL
    uv_gtsam = gtsam.PinholeCameraCal3DS2(pose, cam.to_cal3ds2()).project(X)
    assert np.abs(uv_gtsam - uv).max() <= PIXEL_ATOL_PX


def test_projection_differs_from_grid_approximation():
    """Projecting in l gives u_px, not the grid frame's u_px_grid_approx, wherever the vectors say they differ."""
    n_differ = 0
    for row in PROJECTION_ROWS:
        cam, R, C, X, _, uv, uv_grid = _row_case(row)
        uv_ours = cam.project(R, C, X[None])[0][0]
        if np.abs(uv_grid - uv).max() > GRID_DIFFERENCE_PX:
            n_differ += 1
            assert np.abs(uv_ours - uv_grid).max() > GRID_DIFFERENCE_PX
            assert np.abs(uv_ours - uv).max() <= PIXEL_ATOL_PX
        else:   # the principal ray: there the grid approximation is exact too
            assert np.abs(uv_ours - uv_grid).max() <= PIXEL_ATOL_PX
    assert n_differ >= len(PROJECTION_ROWS) // 2


def test_dropping_F_puts_points_behind_or_mirrors_them():
    cam, R, C, X, _, uv, _ = _row_case(PROJECTION_ROWS[1])     # an off-centre point, nadir camera
    wrong_pose = gtsam.Pose3(gtsam.Rot3(R), C)                   # R_c2l used as if it were R_k2l
    with pytest.raises(RuntimeError, match="Cheirality"):
        gtsam.PinholeCameraCal3DS2(wrong_pose, cam.to_cal3ds2()).project(X)
    uv_wrong, in_front = cam.project(R @ F_CV_PHOTO, C, X[None])  # R_k2l used as if it were R_c2l
    assert in_front.tolist() == [False] and np.all(np.isnan(uv_wrong))
    d_k = R.T @ (X - C)                                          # a projection that ignores the sign of z
    uv_mirror = cam.focal_px * d_k[:2] / abs(d_k[2]) + [cam.cx_px, cam.cy_px]
    assert abs((uv_mirror[1] - cam.cy_px) + (uv[1] - cam.cy_px)) <= PIXEL_ATOL_PX   # v mirrored
    assert abs(uv_mirror[1] - uv[1]) > 100.0


def test_pose3_round_trip():
    rng = np.random.default_rng(7)
    for _ in range(20):
        R_c2l = exp_so3(rng.normal(size=3))
        C = rng.normal(scale=100.0, size=3)
        R_back, C_back = photo_from_pose3(pose3_from_photo(R_c2l, C))
        assert np.abs(R_back - R_c2l).max() <= MATRIX_ATOL
        assert np.abs(C_back - C).max() <= 1e-12 * 100.0


# ----------------------------------------------------------------------------------- distortion vs oracles
@pytest.mark.parametrize("lens", LENSES[:2])
def test_distortion_matches_gtsam_cal3ds2(lens):
    cam = _camera(**lens)
    cal = cam.to_cal3ds2()
    xn = np.random.default_rng(11).uniform(-0.8, 0.8, size=(500, 2))
    ours = cam.focal_px * cam.distort_normalized(xn) + [cam.cx_px, cam.cy_px]
    theirs = np.array([cal.uncalibrate(p) for p in xn])
    assert np.abs(ours - theirs).max() <= ORACLE_ATOL_PX
    D_gtsam = np.zeros((2, 2), order="F")
    for p in xn[:20]:
        cal.uncalibrate(p, None, D_gtsam)
        assert np.abs(cam.focal_px * cam.distort_jacobian_normalized(p) - D_gtsam).max() <= 1e-6
    assert np.allclose(cal.vector(), [3600, 3600, 0, 2736, 1824, lens["k1"], lens["k2"], lens["p1"], lens["p2"]],
                       rtol=0, atol=0)


@pytest.mark.parametrize("lens", LENSES)
def test_projection_matches_opencv(lens):
    """Full chain (pose, F, distortion with k1 k2 p1 p2 k3) against cv2.projectPoints."""
    rng = np.random.default_rng(12)
    cam = _camera(**lens)
    R_c2l = rot_from_opk_deg(2.0, -3.0, 35.0)
    C = np.array([10.0, -20.0, 150.0])
    X = np.column_stack([rng.uniform(-120, 120, 300), rng.uniform(-80, 80, 300), rng.uniform(-5, 20, 300)])
    uv, in_front = cam.project(R_c2l, C, X)
    assert np.all(in_front)
    R_l2k = (R_c2l @ F_CV_PHOTO).T
    dist = np.array([lens["k1"], lens["k2"], lens["p1"], lens["p2"], lens["k3"]])
    uv_cv, _ = cv2.projectPoints(X.reshape(-1, 1, 3), cv2.Rodrigues(R_l2k)[0], -R_l2k @ C, cam.K, dist)
    assert np.abs(uv - uv_cv.reshape(-1, 2)).max() <= ORACLE_ATOL_PX


def test_tangential_terms_have_the_opencv_meaning():
    """p1 alone moves a point on the +y axis along +y by 3 p1 r^2, and a point on the x axis along +y by p1 r^2."""
    cam = _camera(p1=1e-3)
    xd = cam.distort_normalized(np.array([[0.0, 0.5], [0.5, 0.0]]))
    assert np.abs(xd - [[0.0, 0.5 + 3e-3 * 0.25], [0.5, 1e-3 * 0.25]]).max() <= 1e-15


@pytest.mark.parametrize("lens", LENSES)
def test_distort_jacobian_is_the_derivative(lens):
    cam = _camera(**lens)
    xn = np.random.default_rng(13).uniform(-0.8, 0.8, size=(50, 2))
    h = 1e-6
    numeric = np.stack([(cam.distort_normalized(xn + h * e) - cam.distort_normalized(xn - h * e)) / (2 * h)
                        for e in np.eye(2)], -1)
    assert np.abs(cam.distort_jacobian_normalized(xn) - numeric).max() <= JACOBIAN_ATOL


@pytest.mark.parametrize("lens", LENSES)
def test_undistort_inverts_distort(lens):
    cam = _camera(**lens)
    rng = np.random.default_rng(14)
    half = np.array([cam.width_px, cam.height_px]) / 2 / cam.focal_px     # to the image corners
    xn = rng.uniform(-1.0, 1.0, size=(2000, 2)) * half
    assert np.abs(cam.undistort_normalized(cam.distort_normalized(xn)) - xn).max() <= UNDISTORT_ATOL
    xd = rng.uniform(-1.0, 1.0, size=(2000, 2)) * half
    assert np.abs(cam.distort_normalized(cam.undistort_normalized(xd)) - xd).max() <= UNDISTORT_ATOL


def test_undistort_keeps_shape_and_nan():
    cam = _camera(**LENSES[1])
    assert cam.undistort_normalized([0.1, 0.2]).shape == (2,)
    out = cam.undistort_normalized([[np.nan, 0.0], [0.1, 0.2]])
    assert np.all(np.isnan(out[0])) and np.all(np.isfinite(out[1]))


def test_undistort_beyond_the_fold_raises():
    cam = _camera(k1=-0.5)       # r (1 - 0.5 r^2) peaks at 0.544 (r = 0.816): 0.7 has no preimage
    with pytest.raises(NumericalError):
        cam.undistort_normalized([[0.7, 0.0]])


# ---------------------------------------------------------------------------------------------- rays
@pytest.mark.parametrize("lens", LENSES)
def test_pixel_ray_pixel_round_trip(lens):
    rng = np.random.default_rng(15)
    cam = _camera(**lens)
    R_c2l = rot_from_opk_deg(-4.0, 1.5, 120.0)
    C = np.array([100.0, 200.0, 300.0])
    uv = np.column_stack([rng.uniform(-0.5, cam.width_px - 0.5, 1000), rng.uniform(-0.5, cam.height_px - 0.5, 1000)])
    rays = cam.ray_l_from_pixel(R_c2l, uv)
    assert np.abs(np.linalg.norm(rays, axis=1) - 1.0).max() <= 1e-14
    assert np.all(rays @ -R_c2l[:, 2] > 0.7)             # within the field of view, around the viewing axis
    assert np.all(rays[:, 2] < 0.0)                      # a near-nadir camera looks down
    X = C + rng.uniform(50.0, 500.0, size=(1000, 1)) * rays
    uv_back, in_front = cam.project(R_c2l, C, X)
    assert np.all(in_front)
    assert np.abs(uv_back - uv).max() <= ROUND_TRIP_ATOL_PX


def test_principal_point_ray_is_the_camera_axis():
    cam = _camera(**LENSES[1])
    R_c2l = rot_from_opk_deg(3.0, -2.0, 47.0)
    ray = cam.ray_l_from_pixel(R_c2l, [cam.cx_px, cam.cy_px])
    assert np.abs(ray - (-R_c2l[:, 2])).max() <= 1e-15


def test_contains():
    cam = _camera()
    w, h = cam.width_px, cam.height_px
    uv = np.array([[-0.5, -0.5], [w - 0.5, h - 0.5], [-0.50001, 10], [10, h - 0.49999], [np.nan, 5], [5.0, 5.0]])
    assert cam.contains(uv).tolist() == [True, True, False, False, False, True]
    assert cam.contains(uv, margin_px=10).tolist() == [False, False, False, False, False, False]
    assert cam.contains(uv, margin_px=5.5).tolist()[-1]


# ------------------------------------------------------------------------------------------- k3 and GTSAM
def test_k3_to_cal3ds2_raises():
    with pytest.raises(InputError, match="calibration_for_graph"):
        _camera(**LENSES[2]).to_cal3ds2()


def test_calibration_for_graph_without_k3_is_the_camera():
    cam = _camera(**LENSES[1])
    cal, undistort = cam.calibration_for_graph()
    assert undistort is None
    assert np.array_equal(cal.vector(), cam.to_cal3ds2().vector())


def test_calibration_for_graph_with_k3_gives_ideal_pixels():
    rng = np.random.default_rng(16)
    cam = _camera(**LENSES[2])
    cal, undistort = cam.calibration_for_graph()
    assert np.array_equal(cal.vector(), [3600, 3600, 0, 2736, 1824, 0, 0, 0, 0])
    R_c2l, C = rot_from_opk_deg(1.0, 2.0, -60.0), np.array([0.0, 0.0, 150.0])
    X = np.column_stack([rng.uniform(-60, 60, 200), rng.uniform(-40, 40, 200), rng.uniform(-3, 3, 200)])
    measured, in_front = cam.project(R_c2l, C, X)
    assert np.all(in_front) and np.all(cam.contains(measured))
    ideal = undistort(measured)
    camera_gtsam = gtsam.PinholeCameraCal3DS2(pose3_from_photo(R_c2l, C), cal)
    predicted = np.array([camera_gtsam.project(x) for x in X])
    assert np.abs(predicted - ideal).max() <= ROUND_TRIP_ATOL_PX
    assert np.abs(ideal - measured).max() > 1.0          # the distortion is real: k3 was not dropped
    h = 1e-4                                             # the Jacobian that scales the sigmas
    numeric = np.stack([(undistort(measured[:20] + h * e) - undistort(measured[:20] - h * e)) / (2 * h)
                        for e in np.eye(2)], -1)
    J = undistort.jacobian(measured[:20])
    assert np.abs(J - numeric).max() <= 1e-7
    cov = undistort.cov_ideal_px2(measured[:20], 0.5)
    assert np.abs(cov - 0.25 * J @ np.swapaxes(J, -1, -2)).max() <= 1e-15


# ---------------------------------------------------------------------------------------- construction
def test_from_focal_mm_and_focal_mm():
    cam = Camera.from_focal_mm("m", 7000, 5000, 83.112, 0.006, 3499.5, 2499.5, k1=1e-3)
    assert math.isclose(cam.focal_px, 13852.0, rel_tol=1e-15)
    assert math.isclose(cam.focal_mm, 83.112, rel_tol=1e-15)
    assert cam.k1 == 1e-3 and cam.pixel_mm == 0.006
    with pytest.raises(InputError, match="pixel_mm"):
        Camera("m", 10, 10, 100.0, 4.5, 4.5).focal_mm
    with pytest.raises(InputError, match="pixel_mm"):
        Camera("m", 10, 10, 100.0, 4.5, 4.5).photo_mm_from_pixel([1.0, 2.0])


@pytest.mark.parametrize("changes, column", [
    (dict(name=""), "name"), (dict(width_px=0), "width_px"), (dict(height_px=10.0), "height_px"),
    (dict(width_px=True), "width_px"), (dict(focal_px=-1.0), "focal_px"), (dict(focal_px=math.inf), "focal_px"),
    (dict(cx_px=5472.0), "cx_px"), (dict(cy_px=-0.6), "cy_px"), (dict(k2=math.nan), "k2"),
    (dict(p1="0"), "p1"), (dict(pixel_mm=0.0), "pixel_mm"), (dict(pixel_mm=2.4), "pixel_mm"),
    (dict(pixel_mm=2.4e-6), "pixel_mm"), (dict(focal_px=24.0), "focal_px"), (dict(focal_px=3.6e6), "focal_px")])
def test_camera_validation(changes, column):
    args = dict(name="c", width_px=5472, height_px=3648, focal_px=3600.0, cx_px=2736.0, cy_px=1824.0)
    with pytest.raises(InputError) as err:
        Camera(**{**args, **changes})
    assert err.value.column == column


# ------------------------------------------------------------------------------- values cameras do not have
#: The Anshun camera of the paper: 7216 px across at 6.8 um, f = 83.112 mm.
ANSHUN_TABLE = {"width_px": 7216, "height_px": 5412, "focal_mm": 83.112, "pixel_mm": 0.0068, "cx_px": 3607.5,
                "cy_px": 2705.5}


@pytest.mark.parametrize("changes, key, fragments", [
    (dict(pixel_mm=6.8), "camera.pixel_mm",
     ("pixel_mm = 6.8 is 6.8 mm", "camera pixels are 0.0005-0.05 mm", "did you mean pixel_mm = 0.0068 (6.8 um)")),
    (dict(pixel_mm=6.8e-6), "camera.pixel_mm", ("did you mean pixel_mm = 0.0068 (6.8e-06 m)",)),
    (dict(focal_mm=83112.0), "camera.focal_mm",
     ("focal_mm = 83112 is 83112 mm", "0.3-2000 mm", "did you mean focal_mm = 83.112 (83112 um)")),
    (dict(focal_mm=0.083112), "camera.focal_mm", ("did you mean focal_mm = 83.112 (0.083112 m)",)),
    (dict(focal_mm=0.5), "camera.focal_mm", ("field of view of 178 deg", "1-170 deg", "in m or cm")),
])
def test_a_length_in_the_wrong_unit_is_named_with_the_likely_mistake(changes, key, fragments):
    with pytest.raises(InputError) as info:
        Camera.from_toml_table({**ANSHUN_TABLE, **changes}, file="project.toml")
    err = info.value
    assert (err.file, err.column) == ("project.toml", key), str(err)
    for fragment in fragments:
        assert fragment in err.message, str(err)


def test_a_focal_length_in_pixels_with_an_impossible_field_of_view():
    table = {k: v for k, v in ANSHUN_TABLE.items() if k != "focal_mm"}
    with pytest.raises(InputError) as info:  # the focal length in mm, given as focal_px
        Camera.from_toml_table({**table, "focal_px": 83.112})
    assert info.value.column == "camera.focal_px" and "field of view of 177 deg" in info.value.message
    assert "focal_mm = 83.112" in info.value.message
    with pytest.raises(InputError) as info:  # 0.017 deg: in um
        Camera.from_toml_table({**table, "focal_px": 12222352.9})
    assert info.value.column == "camera.focal_px" and "1-170 deg" in info.value.message
    for focal_px in (7216 / (2 * math.tan(math.radians(84.9))), 7216 / (2 * math.tan(math.radians(0.51)))):
        Camera.from_toml_table({**table, "focal_px": focal_px})  # 169.8 and 1.02 deg: real (extreme) lenses


def test_the_simulator_presets_cameras_are_real_cameras():
    from iso.simulate import PRESETS, preset
    from iso.simulate.flight import camera_from_settings

    for name in PRESETS:
        cam = camera_from_settings(preset(name))
        assert 0.0005 <= cam.pixel_mm <= 0.05 and 0.3 <= cam.focal_mm <= 2000.0


FORMAT_EXAMPLE = """
name = "main"
width_px = 7000
height_px = 5000
focal_px = 13852.0
pixel_mm = 0.006
cx_px = 3499.5
cy_px = 2499.5
k1 = 0.0
k2 = 0.0
k3 = 0.0
p1 = 0.0
p2 = 0.0
"""


def test_from_toml_table_format_example_and_round_trip():
    cam = Camera.from_toml_table(tomllib.loads(FORMAT_EXAMPLE), file="project.toml")
    assert (cam.name, cam.width_px, cam.height_px, cam.focal_px, cam.cx_px) == ("main", 7000, 5000, 13852.0, 3499.5)
    lens = _camera(**LENSES[2])
    assert Camera.from_toml_table(lens.intrinsics_dict()) == lens
    table = {"width_px": 7000, "height_px": 5000, "focal_mm": 83.112, "pixel_mm": 0.006, "cx_px": 3499.5,
             "cy_px": 2499.5}
    assert math.isclose(Camera.from_toml_table(table).focal_px, 13852.0, rel_tol=1e-15)


@pytest.mark.parametrize("edit, column", [
    (lambda t: t.update(fcoal_px=1.0), "camera.fcoal_px"),
    (lambda t: t.pop("width_px"), "camera.width_px"),
    (lambda t: t.pop("cy_px"), "camera.cy_px"),
    (lambda t: t.pop("focal_px"), "camera.focal_px"),
    (lambda t: t.update(focal_mm=83.0), "camera.focal_px"),
    (lambda t: (t.pop("focal_px"), t.pop("pixel_mm"), t.update(focal_mm=83.0)), "camera.pixel_mm"),
    (lambda t: t.update(width_px=7000.5), "camera.width_px"),
    (lambda t: t.update(focal_px="13852"), "camera.focal_px"),
    (lambda t: t.update(cx_px=7000.0), "camera.cx_px"),
    (lambda t: t.update(name=3), "camera.name"),
    (lambda t: (t.pop("focal_px"), t.update(focal_mm=-83.0)), "camera.focal_mm"),
])
def test_from_toml_table_errors(edit, column):
    table = tomllib.loads(FORMAT_EXAMPLE)
    edit(table)
    with pytest.raises(InputError) as err:
        Camera.from_toml_table(table, file="flight/project.toml")
    assert err.value.column == column
    assert err.value.file == "flight/project.toml"
    assert str(err.value).startswith(f"flight/project.toml: column '{column}': ")


def test_from_toml_table_key_prefix_and_not_a_table():
    with pytest.raises(InputError) as err:
        Camera.from_toml_table({**tomllib.loads(FORMAT_EXAMPLE), "k4": 0.0}, key_prefix="cameras[2]")
    assert err.value.column == "cameras[2].k4"
    with pytest.raises(InputError) as err:
        Camera.from_toml_table([1, 2], key_prefix="camera")
    assert err.value.column == "camera"


def test_one_pose_per_point_matches_a_loop():
    rng = np.random.default_rng(17)
    cam = _camera(**LENSES[1])
    R = np.stack([rot_from_opk_deg(*rng.uniform(-5, 5, 2), rng.uniform(-180, 180)) for _ in range(10)])
    C = np.column_stack([rng.uniform(-50, 50, (10, 2)), np.full(10, 150.0)])
    X = np.column_stack([rng.uniform(-30, 30, (10, 2)), np.zeros(10)])
    uv, in_front = cam.project(R, C, X)
    loop = np.array([cam.project(R[i], C[i], X[i:i + 1])[0][0] for i in range(10)])
    assert np.all(in_front) and np.abs(uv - loop).max() <= ROUND_TRIP_ATOL_PX
    rays = cam.ray_l_from_pixel(R, uv)
    assert np.abs(rays - (X - C) / np.linalg.norm(X - C, axis=1, keepdims=True)).max() <= 1e-12


def test_import_stays_light():
    import subprocess
    import sys

    code = "import sys, iso.geometry.camera; print('gtsam' in sys.modules, 'cv2' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
