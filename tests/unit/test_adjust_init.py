"""Initial values without truth: poses from GNSS/INS and the a priori mount, tie points by multi-ray intersection."""

import numpy as np
import pytest

from iso.adjust.init import initial_poses, initial_state
from iso.geometry.rays import MIN_RAY_ANGLE_DEG, triangulate_rays
from iso.adjust.layout import make_layout
from iso.adjust.options import AdjustOptions
from iso.project.results import Calibration

from tests.unit.adjust_synthetic import make_iso_flight

#: Exact inputs reproduce exact outputs up to rounding (m).
EXACT_M = 1e-6


@pytest.fixture(scope="module")
def exact_flight():
    return make_iso_flight(np.random.default_rng(8), n_strips=2, images_per_strip=5, obs_per_image=40,
                           white_noise=False)


def _calibration_of(flight):
    return Calibration("truth", flight.boresight_deg, np.eye(3) * 1e-6, flight.lever_arm_m, np.eye(3) * 1e-6, 1.0,
                       1, True)


def test_poses_from_gnss_ins_with_the_true_mount_are_the_true_poses(exact_flight):
    layout = make_layout(exact_flight.block, AdjustOptions(lever_arm="fixed"), _calibration_of(exact_flight))
    R, C = initial_poses(exact_flight.block, layout)
    np.testing.assert_allclose(R, exact_flight.R_c2l, atol=1e-12)
    np.testing.assert_allclose(C, exact_flight.C_l, atol=EXACT_M)


def test_tie_points_from_true_poses_are_the_true_points(exact_flight):
    layout = make_layout(exact_flight.block, AdjustOptions(lever_arm="fixed"), _calibration_of(exact_flight))
    state, dropped = initial_state(exact_flight.block, layout)
    assert dropped == []
    where = {p: j for j, p in enumerate(exact_flight.point_ids.tolist())}
    truth = exact_flight.point_xyz_l[[where[p] for p in layout.point_ids.tolist()]]
    tie = ~layout.is_gcp
    np.testing.assert_allclose(state.X_l[tie], truth[tie], atol=EXACT_M)
    # GCPs start at their surveyed coordinates, bias and shifts at zero, intrinsics as the project says
    gcp = layout.is_gcp
    np.testing.assert_array_equal(state.X_l[gcp], exact_flight.block.points.xyz_l[layout.gcp_row[gcp]])
    assert state.cameras == exact_flight.block.config.cameras


def test_the_a_priori_mount_is_what_initialises(exact_flight):
    # the project's a priori boresight is zero: the initial rotations are R_b2l M, off the truth by the boresight
    layout = make_layout(exact_flight.block, AdjustOptions())
    R, C = initial_poses(exact_flight.block, layout)
    M = exact_flight.block.config.mount.R_c2b
    np.testing.assert_allclose(R, exact_flight.block.images.R_b2l @ M, atol=1e-12)
    lever = exact_flight.block.config.mount.lever_arm_m
    np.testing.assert_allclose(C, exact_flight.block.images.position_l + exact_flight.block.images.R_b2l @ lever,
                               atol=EXACT_M)


def test_triangulation_flags_parallel_rays_and_points_behind():
    C = np.array([[0.0, 0.0, 100.0], [0.1, 0.0, 100.0],     # 0.06 deg apart at the point: too parallel
                  [0.0, 0.0, 100.0], [50.0, 0.0, 100.0],    # a good intersection
                  [0.0, 0.0, 100.0], [40.0, 0.0, 100.0]])   # the second ray points away: behind
    X_true = np.array([[0.0, 0.0, 0.0], [10.0, 5.0, 2.0], [0.0, 0.0, 0.0]])
    point = np.array([0, 0, 1, 1, 2, 2])
    d = X_true[point] - C
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[5] *= -1.0
    assert np.degrees(np.arccos(d[0] @ d[1])) < MIN_RAY_ANGLE_DEG
    X, ok = triangulate_rays(C, d, point, 3)
    np.testing.assert_array_equal(ok, [False, True, False])
    np.testing.assert_allclose(X[1], X_true[1], atol=EXACT_M)
