"""The Levenberg-Marquardt loop: same minimum as GTSAM's optimiser, clear failures, and a tiny ISO block."""

import time

import gtsam
import numpy as np
import pytest

from iso.errors import InputError, NumericalError
from iso.adjust.factors import gcp_prior, projection_factors
from tests.unit.factor_helpers import boresight_cv_from_paper_deg, boresight_prior
from iso.adjust.factors_ins import gnss_position_factor, imu_attitude_factor, mount_cv
from iso.adjust.keys import boresight_key, insert_value, point_key, pose_key
from tests.unit.lm_reference import levenberg_marquardt
from iso.geometry.rotations import R_C2B_NADIR, T_NED_ENU, exp_so3, log_so3, rot_from_rph_deg

#: Two optimisers at the same minimum: relative agreement of the final error, and of the boresight (rad).
SAME_MINIMUM_REL = 1e-6
SAME_BORESIGHT_RAD = 1e-8
#: 99.9 % quantile of chi-square with 3 degrees of freedom (the estimation error of a 3-vector).
CHI2_3DOF_999 = 16.27

SIGMA_PX = 0.5
SIGMA_RPH_DEG = np.array([0.005, 0.005, 0.008])
SIGMA_ENU_M = np.array([0.03, 0.03, 0.06])
SIGMA_GCP_M = 0.01
LEVER_ARM_M = np.array([0.10, -0.05, -0.30])
BORESIGHT_TRUE_PAPER_DEG = (0.5, -0.3, 0.8)
CAL = gtsam.Cal3DS2(3600.0, 3600.0, 0.0, 2000.0, 1500.0, 0.0, 0.0)


def tiny_block(rng):
    """4 images (headings 0/90/180/270 deg, 150 m up) over 12 GCPs; INS, GNSS, pixels with simulated noise.

    Returns (graph, initial values, true boresight in CV axes). Initial values: poses from the INS attitude with
    a zero boresight and from GNSS, points at their surveyed coordinates.
    """
    K = mount_cv(R_C2B_NADIR)
    B_true = boresight_cv_from_paper_deg(*BORESIGHT_TRUE_PAPER_DEG)
    X = np.column_stack([rng.uniform(-40, 40, 12), rng.uniform(-40, 40, 12), rng.uniform(-3, 3, 12)])
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    img, pts, uv = [], [], []
    for i, (heading, east, north) in enumerate([(0, -10, -10), (90, 10, -10), (180, 10, 10), (270, -10, 10)]):
        R_b2l = T_NED_ENU @ rot_from_rph_deg(rng.normal(0, 1.0), rng.normal(0, 1.0), heading)
        C = np.array([east, north, 150.0])
        R_k2l = R_b2l @ K @ B_true
        R_ins = R_b2l @ exp_so3(rng.normal(0, np.radians(SIGMA_RPH_DEG)))
        p_gnss = C - R_b2l @ LEVER_ARM_M + rng.normal(0, SIGMA_ENU_M)
        graph.add(imu_attitude_factor(i, 0, R_ins, R_C2B_NADIR, SIGMA_RPH_DEG))
        graph.add(gnss_position_factor(i, 0, p_gnss, SIGMA_ENU_M, R_C2B_NADIR, lever_arm_m=LEVER_ARM_M))
        insert_value(values, pose_key(i), gtsam.Pose3(gtsam.Rot3(R_ins @ K), p_gnss + R_ins @ LEVER_ARM_M))
        camera = gtsam.PinholeCameraCal3DS2(gtsam.Pose3(gtsam.Rot3(R_k2l), C), CAL)
        for j, x in enumerate(X):
            img.append(i)
            pts.append(j)
            uv.append(camera.project(x) + rng.normal(0, SIGMA_PX, 2))
    graph.push_back(projection_factors(np.array(img), np.array(pts), np.array(uv), SIGMA_PX, CAL))
    for j, x in enumerate(X):
        surveyed = x + rng.normal(0, SIGMA_GCP_M, 3)
        graph.add(gcp_prior(j, surveyed, SIGMA_GCP_M))
        insert_value(values, point_key(j), surveyed)
    graph.add(boresight_prior(0, [0.0, 0.0, 0.0], 3.0))
    insert_value(values, boresight_key(0), gtsam.Rot3())
    return graph, values, B_true


def gtsam_lm(graph, values, **tol):
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(tol.get("rel_tol", 1e-5))
    params.setAbsoluteErrorTol(tol.get("abs_tol", 1e-5))
    params.setMaxIterations(100)
    return gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()


# ---------------------------------------------------------------------------------------------- tiny ISO block
def test_tiny_block_recovers_the_simulated_boresight():
    rng = np.random.default_rng(2024)
    graph, values, B_true = tiny_block(rng)
    result, trace = levenberg_marquardt(graph, values, max_iterations=50, rel_tol=1e-10, abs_tol=1e-10)
    assert trace.converged and trace.final_error < trace.initial_error
    B = result.atRot3(boresight_key(0)).matrix()
    err = log_so3(B_true.T @ B)  # CV camera axes, the tangent space of the marginal covariance
    cov = gtsam.Marginals(graph, result).marginalCovariance(boresight_key(0))
    sigma = np.sqrt(np.diag(cov))
    # The estimate is consistent with its own covariance, and the initial 1 deg error is gone.
    assert err @ np.linalg.solve(cov, err) < CHI2_3DOF_999
    assert np.degrees(np.abs(err)).max() < 0.02
    # Two-sided bound on the precision: no better than the INS averaged over the 4 images; no worse than one
    # image's INS and photogrammetric rotation together (the latter from the graph without the INS).
    sigma_deg = np.degrees(sigma)
    assert np.all(sigma_deg > SIGMA_RPH_DEG.min() / np.sqrt(4))
    photo_only = gtsam.NonlinearFactorGraph()
    for k in range(graph.size()):
        if not isinstance(graph.at(k), gtsam.CustomFactor):  # drop the GNSS/INS factors
            photo_only.add(graph.at(k))
    photo = gtsam.Marginals(photo_only, result)
    sigma_rot_deg = max(np.degrees(np.sqrt(np.diag(photo.marginalCovariance(pose_key(i)))[:3])).max()
                        for i in range(4))
    assert np.all(sigma_deg < np.hypot(SIGMA_RPH_DEG.max(), sigma_rot_deg))
    # Goodness of fit: 2 * error ~ chi-square with (observations - unknowns) degrees of freedom.
    dof = 4 * 12 * 2 + 4 * 3 + 4 * 3 + 12 * 3 + 3 - (4 * 6 + 12 * 3 + 3)
    assert 0.5 * dof < 2 * trace.final_error < 1.6 * dof


def test_tiny_block_same_minimum_as_gtsam_optimizer():
    graph, values, _ = tiny_block(np.random.default_rng(7))
    t0 = time.perf_counter()
    ours, trace = levenberg_marquardt(graph, values, rel_tol=1e-10, abs_tol=1e-10)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    theirs = gtsam_lm(graph, values, rel_tol=1e-10, abs_tol=1e-10)
    t_gtsam = time.perf_counter() - t0
    print(f"\ntiny block: iso LM {t_ours * 1e3:.1f} ms ({len(trace.iterations)} iterations), "
          f"gtsam LM {t_gtsam * 1e3:.1f} ms")
    assert graph.error(ours) == pytest.approx(graph.error(theirs), rel=SAME_MINIMUM_REL)
    d = log_so3(ours.atRot3(boresight_key(0)).matrix().T @ theirs.atRot3(boresight_key(0)).matrix())
    assert np.abs(d).max() < SAME_BORESIGHT_RAD


def test_builtin_graph_same_result_as_gtsam_and_input_untouched():
    """A Pose3 chain with priors and between factors, far from its minimum."""
    rng = np.random.default_rng(3)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05, 0.05, 0.05, 0.2, 0.2, 0.2]))
    graph.add(gtsam.PriorFactorPose3(pose_key(0), gtsam.Pose3(), noise))
    for i in range(5):
        step = gtsam.Pose3(gtsam.Rot3(exp_so3([0.0, 0.0, 0.3])), np.array([1.0, 0.0, 0.0]))
        graph.add(gtsam.BetweenFactorPose3(pose_key(i), pose_key(i + 1), step, noise))
    graph.add(gtsam.PriorFactorPose3(pose_key(5), gtsam.Pose3(gtsam.Rot3(), np.array([3.0, 2.0, 0.0])), noise))
    for i in range(6):
        insert_value(values, pose_key(i), gtsam.Pose3(gtsam.Rot3(exp_so3(rng.normal(0, 0.3, 3))), rng.normal(0, 2, 3)))
    before = graph.error(values)
    ours, trace = levenberg_marquardt(graph, values, rel_tol=1e-12, abs_tol=1e-12)
    theirs = gtsam_lm(graph, values, rel_tol=1e-12, abs_tol=1e-12)
    assert graph.error(values) == before  # the input Values are not modified
    assert graph.error(ours) == pytest.approx(graph.error(theirs), rel=SAME_MINIMUM_REL)
    for i in range(6):
        assert ours.atPose3(pose_key(i)).equals(theirs.atPose3(pose_key(i)), 1e-6)
    diag, _ = levenberg_marquardt(graph, values, rel_tol=1e-12, abs_tol=1e-12, diagonal_damping=True)
    assert graph.error(diag) == pytest.approx(graph.error(theirs), rel=SAME_MINIMUM_REL)


def test_callback_sees_decreasing_errors():
    graph, values, _ = tiny_block(np.random.default_rng(8))
    seen = []
    _, trace = levenberg_marquardt(graph, values, callback=lambda rec, v: seen.append((rec.iteration, rec.error)))
    assert [s[0] for s in seen] == list(range(1, len(seen) + 1))
    errors = [trace.initial_error] + [s[1] for s in seen]
    assert all(b < a for a, b in zip(errors, errors[1:]))


# ----------------------------------------------------------------------------------------------------- failures
def test_not_converged_is_a_numerical_error_unless_allowed():
    graph, values, _ = tiny_block(np.random.default_rng(9))
    with pytest.raises(NumericalError, match="1 iterations without convergence"):
        levenberg_marquardt(graph, values, max_iterations=1, rel_tol=1e-12, abs_tol=1e-12)
    _, trace = levenberg_marquardt(graph, values, max_iterations=1, rel_tol=1e-12, abs_tol=1e-12,
                                   require_convergence=False)
    assert not trace.converged and len(trace.iterations) == 1


def test_non_finite_error_names_the_factor():
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gcp_prior(0, [0.0, 0.0, 0.0], 0.01))
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(1), [point_key(0)],
                                 lambda this, v, H: np.array([np.nan])))
    values = gtsam.Values()
    insert_value(values, point_key(0), [1.0, 2.0, 3.0])
    with pytest.raises(NumericalError, match=r"factor 1 on ground point 0 \(p0\)"):
        levenberg_marquardt(graph, values)


def test_missing_key_is_an_input_error_naming_it():
    graph, values, _ = tiny_block(np.random.default_rng(10))
    graph.add(imu_attitude_factor(9, 0, np.eye(3), R_C2B_NADIR, SIGMA_RPH_DEG))
    with pytest.raises(InputError, match=r"pose of image 9 \(x9\)"):
        levenberg_marquardt(graph, values)


def test_bad_max_iterations_is_an_input_error():
    graph, values, _ = tiny_block(np.random.default_rng(11))
    with pytest.raises(InputError, match="max_iterations"):
        levenberg_marquardt(graph, values, max_iterations=0)
