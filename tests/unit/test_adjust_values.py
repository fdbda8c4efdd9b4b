"""The one Block <-> gtsam.Values boundary: exact round trip, keys and types per family, fixed parts untouched."""

import gtsam
import numpy as np
import pytest

from iso.adjust.init import initial_state
from iso.adjust.layout import make_layout
from iso.adjust.options import AdjustOptions
from iso.adjust.values import camera_from_cal3ds2, cal3ds2_from_camera, state_from_values, values_from_state
from iso.geometry.camera import Camera
from iso.errors import InputError
from iso.adjust.keys import (bias_key, boresight_key, calibration_key, gnss_shift_key, insert_value,
                      lever_arm_key, point_key, pose_key)
from iso.geometry.rotations import F_CV_PHOTO, boresight_from_paper_deg, exp_so3

from tests.unit.adjust_synthetic import make_iso_flight

#: A round trip through gtsam.Values only re-normalises rotations: matrices agree to rounding.
ROUND_TRIP_ATOL = 1e-12


def _random_state(rng, state, layout):
    """The initial state with every estimated part changed to random values (a non-trivial round trip)."""
    n, p = layout.n_images, layout.n_points
    R = state.R_c2l @ exp_so3(rng.normal(0, 0.1, (n, 3)))
    cams = tuple(Camera(c.name, c.width_px, c.height_px, c.focal_px + 3.0, c.cx_px - 2.0, c.cy_px + 1.0, k1=c.k1 + 1e-3,
                        k2=c.k2, p1=c.p1, p2=c.p2) for c in state.cameras)
    return state.with_(R_c2l=R, C_l=state.C_l + rng.normal(0, 1, (n, 3)), X_l=state.X_l + rng.normal(0, 1, (p, 3)),
                       boresight=np.stack([boresight_from_paper_deg(0.5, -1.0, 2.0)]),
                       lever_arm_m=np.array([[0.3, -0.2, 0.1]]), bias_rad=rng.normal(0, 1e-3, state.bias_rad.shape),
                       gnss_shift_m=rng.normal(0, 0.1, state.gnss_shift_m.shape), cameras=cams)


@pytest.fixture(scope="module")
def flight():
    return make_iso_flight(np.random.default_rng(7), n_strips=2, images_per_strip=5, obs_per_image=30,
                           lever_arm_sigma_m=0.02)


@pytest.mark.parametrize("bias", ["none", "strip", "random-walk"])
def test_round_trip_is_exact_for_every_family(flight, bias):
    layout = make_layout(flight.block, AdjustOptions(bias=bias, gnss_shift=True, self_calibration=True))
    state0, _ = initial_state(flight.block, layout)
    state = _random_state(np.random.default_rng(1), state0, layout)
    values = values_from_state(layout, state)
    back = state_from_values(layout, values, state0)
    for name in ("R_c2l", "C_l", "X_l", "boresight", "lever_arm_m", "bias_rad", "gnss_shift_m"):
        np.testing.assert_allclose(getattr(back, name), getattr(state, name), rtol=0, atol=ROUND_TRIP_ATOL,
                                   err_msg=name)
    for a, b in zip(back.cameras, state.cameras):
        assert (a.focal_px, a.cx_px, a.cy_px, a.k1, a.k2, a.p1, a.p2) == pytest.approx(
            (b.focal_px, b.cx_px, b.cy_px, b.k1, b.k2, b.p1, b.p2), abs=ROUND_TRIP_ATOL)
    # the keys are the layout's, one per variable, each of its family's type
    expected = layout.n_images + layout.n_points + 3 + layout.n_bias + len(layout.strip_names)
    assert values.size() == expected
    assert values.exists(boresight_key(0)) and values.exists(lever_arm_key(0)) and values.exists(calibration_key(0))
    assert values.exists(bias_key(layout.n_bias - 1)) if layout.n_bias else not values.exists(bias_key(0))
    assert values.exists(gnss_shift_key(len(layout.strip_names) - 1))


def test_pose_is_cv_camera_to_local_and_boresight_is_f_b_f(flight):
    layout = make_layout(flight.block, AdjustOptions())
    state, _ = initial_state(flight.block, layout)
    values = values_from_state(layout, state)
    pose = values.atPose3(pose_key(3))
    np.testing.assert_allclose(pose.rotation().matrix(), state.R_c2l[3] @ F_CV_PHOTO, atol=ROUND_TRIP_ATOL)
    np.testing.assert_allclose(pose.translation(), state.C_l[3], atol=ROUND_TRIP_ATOL)
    np.testing.assert_allclose(values.atPoint3(point_key(2)), state.X_l[2], atol=ROUND_TRIP_ATOL)
    np.testing.assert_allclose(values.atRot3(boresight_key(0)).matrix(), F_CV_PHOTO @ state.boresight[0] @ F_CV_PHOTO,
                               atol=ROUND_TRIP_ATOL)


def test_fixed_parts_are_not_variables_and_come_from_the_template(flight):
    # lever_arm_sigma_m > 0 but 'fixed': no lever-arm key, and the template's lever arm is kept
    layout = make_layout(flight.block, AdjustOptions(lever_arm="fixed"))
    state, _ = initial_state(flight.block, layout)
    values = values_from_state(layout, state)
    assert not values.exists(lever_arm_key(0)) and not values.exists(calibration_key(0))
    back = state_from_values(layout, values, state.with_(lever_arm_m=np.array([[9.0, 9.0, 9.0]])))
    np.testing.assert_array_equal(back.lever_arm_m, [[9.0, 9.0, 9.0]])


def test_calibration_conversion_keeps_what_cal3ds2_cannot_hold():
    cam = Camera("k3", 2000, 1000, 1500.0, 999.5, 499.5, k1=-0.1, k2=0.02, k3=0.003)
    cal = cal3ds2_from_camera(cam)  # ideal pixels: no distortion in the graph
    assert cal.k() == pytest.approx(np.zeros(4))
    moved = gtsam.Cal3DS2(1510.0, 1510.0, 0.0, 1001.0, 498.0, 0.0, 0.0, 0.0, 0.0)
    back = camera_from_cal3ds2(cam, moved)
    assert (back.focal_px, back.cx_px, back.cy_px) == (1510.0, 1001.0, 498.0)
    assert (back.k1, back.k2, back.k3) == (cam.k1, cam.k2, cam.k3)


def test_a_duplicated_key_is_a_clear_error(flight):
    layout = make_layout(flight.block, AdjustOptions())
    state, _ = initial_state(flight.block, layout)
    values = values_from_state(layout, state)
    with pytest.raises(InputError, match=r"duplicated key: pose of image 0 \(x0\)"):
        insert_value(values, pose_key(0), gtsam.Pose3())
