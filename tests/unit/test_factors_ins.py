"""The GNSS/INS CustomFactors: zero at the truth, analytic Jacobians = numerical ones, signs and an oracle."""

import gtsam
import numpy as np
import pytest

from iso.errors import InputError
from iso.adjust.factors_ins import gnss_position_factor, imu_attitude_factor, mount_cv, reference_point, rig_factor
from tests.unit.factor_helpers import attitude_cov_body_rad2, boresight_cv_from_paper_deg
from iso.adjust.keys import bias_key, boresight_key, gnss_shift_key, insert_value, lever_arm_key, pose_key
from iso.geometry.rotations import (F_CV_PHOTO, R_C2B_NADIR, T_NED_ENU, exp_so3, geodesic_angle_deg, log_so3,
                           rot_from_rph_deg)

#: An exact model at its truth: rounding only (rad, or m for coordinates of ~100 m: 1e-13 m).
ZERO_ATOL = 1e-12
#: Central-difference step in every tangent space (rad, m).
JACOBIAN_STEP = 1e-6
#: Analytic vs numerical Jacobians: truncation ~h^2 = 1e-12, rounding ~eps |C| / h ~ 3e-8 at |C| ~ 150 m.
JACOBIAN_ATOL = 1e-7

SIGMA_RPH_DEG = np.array([0.005, 0.005, 0.008])
SIGMA_ENU_M = np.array([0.03, 0.03, 0.06])
# A tilted mount (not the nadir one) so that no axis swap hides a transpose.
MOUNT_TILTED = R_C2B_NADIR @ exp_so3([0.2, -0.1, 0.3])


def simulate(rng, mount=R_C2B_NADIR):
    """Truth of one exposure, built from the body attitude as DESIGN.md states the chain."""
    R_b2l = T_NED_ENU @ rot_from_rph_deg(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-180, 180))
    B_cv = boresight_cv_from_paper_deg(0.8, -0.6, 0.5)
    K = mount_cv(mount)
    g = np.array([0.01, -0.02, 0.015])
    lever = np.array([0.3, -0.1, -0.8])
    C = np.array([120.0, -80.0, 150.0])
    R_k2l = R_b2l @ K @ B_cv  # R_b2l = R_i (K B)^T
    return dict(R_b2l=R_b2l, B_cv=B_cv, K=K, g=g, lever=lever, C=C, R_k2l=R_k2l, mount=mount,
                pose=gtsam.Pose3(gtsam.Rot3(R_k2l), C), R_ins=R_b2l @ exp_so3(g), p=C - R_b2l @ lever)


def values_of(t, **extra):
    v = gtsam.Values()
    insert_value(v, pose_key(0), t["pose"])
    insert_value(v, boresight_key(0), gtsam.Rot3(t["B_cv"]))
    insert_value(v, bias_key(0), t["g"])
    insert_value(v, lever_arm_key(0), t["lever"])
    insert_value(v, gnss_shift_key(0), extra.get("shift", np.zeros(3)))
    return v


def attitude_variants(t):
    return {
        "bias": imu_attitude_factor(0, 0, t["R_ins"], t["mount"], SIGMA_RPH_DEG, bias=0),
        "no-bias": imu_attitude_factor(0, 0, t["R_b2l"], t["mount"], SIGMA_RPH_DEG),
        "fixed-boresight": imu_attitude_factor(0, 0, t["R_ins"], t["mount"], SIGMA_RPH_DEG, bias=0,
                                               fixed_boresight_cv=t["B_cv"]),
    }


def gnss_variants(t, shift=np.zeros(3)):
    p = t["p"] + shift
    return {
        "all": gnss_position_factor(0, 0, p, SIGMA_ENU_M, t["mount"], shift_strip=0),
        "fixed-lever": gnss_position_factor(0, 0, p, SIGMA_ENU_M, t["mount"], lever_arm_m=t["lever"],
                                            shift_strip=0),
        "fixed-boresight": gnss_position_factor(0, 0, p, SIGMA_ENU_M, t["mount"], fixed_boresight_cv=t["B_cv"],
                                                shift_strip=0),
        "pose-only": gnss_position_factor(0, 0, t["p"], SIGMA_ENU_M, t["mount"], lever_arm_m=t["lever"],
                                          fixed_boresight_cv=t["B_cv"]),
    }


def unwhitened_jacobians(factor, values):
    """The factor's analytic Jacobians, unwhitened, split per key."""
    A, _ = factor.linearize(values).jacobian()
    H = np.linalg.solve(factor.noiseModel().R(), A)
    out, col = {}, 0
    for k in factor.keys():
        d = values.zeroVectors().at(k).size
        out[k] = H[:, col:col + d]
        col += d
    return out


def numerical_jacobian(factor, values, key, h=JACOBIAN_STEP):
    """Central differences of the unwhitened error w.r.t. the retract of ``key``'s value."""
    d = values.zeroVectors().at(key).size
    J = np.zeros((factor.dim(), d))
    for c in range(d):
        cols = []
        for s in (h, -h):
            x = np.zeros(d)
            x[c] = s
            delta = gtsam.VectorValues()
            delta.insert(key, x)
            cols.append(factor.unwhitenedError(values.retract(delta)))
        J[:, c] = (cols[0] - cols[1]) / (2 * h)
    return J


def random_values(rng):
    """A point far from any truth: large rotations, large bias, lever arm of metres."""
    v = gtsam.Values()
    insert_value(v, pose_key(0), gtsam.Pose3(gtsam.Rot3(exp_so3(rng.normal(size=3))), rng.normal(size=3) * 100))
    insert_value(v, boresight_key(0), gtsam.Rot3(exp_so3(rng.normal(size=3) * 0.3)))
    insert_value(v, bias_key(0), rng.normal(size=3) * 0.3)
    insert_value(v, lever_arm_key(0), rng.normal(size=3))
    insert_value(v, gnss_shift_key(0), rng.normal(size=3))
    return v


# ------------------------------------------------------------------------------------------------ at the truth
@pytest.mark.parametrize("mount", [R_C2B_NADIR, MOUNT_TILTED], ids=["nadir", "tilted"])
def test_zero_at_truth(mount):
    rng = np.random.default_rng(11)
    for _ in range(5):
        t = simulate(rng, mount)
        v = values_of(t)
        for name, f in {**attitude_variants(t), **gnss_variants(t)}.items():
            assert np.abs(f.unwhitenedError(v)).max() < ZERO_ATOL, name


def test_gnss_zero_at_truth_with_a_strip_shift():
    t = simulate(np.random.default_rng(12))
    shift = np.array([0.2, -0.3, 0.5])
    v = values_of(t, shift=shift)
    for name, f in gnss_variants(t, shift).items():
        if name != "pose-only":
            assert np.abs(f.unwhitenedError(v)).max() < ZERO_ATOL, name


# ------------------------------------------------------------------------------------------------- Jacobians
@pytest.mark.parametrize("seed", range(6))
def test_analytic_jacobians_match_numerical(seed):
    rng = np.random.default_rng(100 + seed)
    t = simulate(rng, MOUNT_TILTED)
    # Measurements far from the prediction too, so that Log and its derivative work at large angles.
    t["R_ins"] = exp_so3(rng.normal(size=3))
    t["R_b2l"] = exp_so3(rng.normal(size=3))
    t["p"] = rng.normal(size=3) * 100
    v = random_values(rng)
    worst = 0.0
    for name, f in {**attitude_variants(t), **gnss_variants(t)}.items():
        analytic = unwhitened_jacobians(f, v)
        for key, H in analytic.items():
            err = np.abs(H - numerical_jacobian(f, v, key)).max()
            worst = max(worst, err)
            assert err < JACOBIAN_ATOL, (name, key, err)
    assert worst > 0.0  # the comparison really ran


def test_attitude_jacobians_are_plus_minus_identity_blocks_at_truth():
    """DESIGN.md: at the truth the Jacobians are +-I-like: -R~^T R_i, +R~^T R_i and -I for the bias."""
    t = simulate(np.random.default_rng(3))
    f = attitude_variants(t)["bias"]
    v = values_of(t)
    H = unwhitened_jacobians(f, v)
    R_i_in_body = t["R_ins"].T @ t["R_k2l"]
    np.testing.assert_allclose(H[pose_key(0)][:, :3], -R_i_in_body, atol=1e-12)
    np.testing.assert_allclose(H[pose_key(0)][:, 3:], 0.0, atol=0)
    np.testing.assert_allclose(H[boresight_key(0)], R_i_in_body, atol=1e-12)
    # de/dg = -E^T Jr(g) with E = I: -Jr(g), which is I to first order in |g| = 0.027 rad.
    np.testing.assert_allclose(H[bias_key(0)], -gtsam.Rot3.ExpmapDerivative(t["g"]), atol=1e-12)
    assert np.abs(H[bias_key(0)] + np.eye(3)).max() < 0.02


# --------------------------------------------------------------------------------------------- conventions
def test_attitude_error_is_the_known_perturbation():
    t = simulate(np.random.default_rng(4))
    eta = np.array([0.0012, -0.0021, 0.0034])  # rad, body axes
    R_meas = t["R_b2l"] @ exp_so3(eta)
    f = imu_attitude_factor(0, 0, R_meas, t["mount"], SIGMA_RPH_DEG)
    v = values_of(t)
    e = f.unwhitenedError(v)
    np.testing.assert_allclose(e, eta, atol=ZERO_ATOL)
    assert np.degrees(np.linalg.norm(e)) == pytest.approx(geodesic_angle_deg(t["R_b2l"], R_meas), abs=1e-10)
    # Its noise model is in radians: the whitened error is eta / sigma_rad.
    np.testing.assert_allclose(f.whitenedError(v), eta / np.radians(SIGMA_RPH_DEG), rtol=1e-12)


@pytest.mark.parametrize("delta_deg", [0.5, -1.0])
def test_boresight_about_cv_x_is_a_pitch_error_with_the_nadir_mount(delta_deg):
    """Boresight +d about the CV camera x axis (image right = right wing): the body seems pitched by +d."""
    t = simulate(np.random.default_rng(5))
    t["B_cv"] = np.eye(3)
    t["R_k2l"] = t["R_b2l"] @ t["K"]
    t["pose"] = gtsam.Pose3(gtsam.Rot3(t["R_k2l"]), t["C"])
    f = imu_attitude_factor(0, 0, t["R_b2l"], R_C2B_NADIR, SIGMA_RPH_DEG)
    v = values_of(t)
    assert np.abs(f.unwhitenedError(v)).max() < ZERO_ATOL
    v.update(boresight_key(0), gtsam.Rot3(exp_so3([np.radians(delta_deg), 0.0, 0.0])))
    np.testing.assert_allclose(f.unwhitenedError(v), [0.0, np.radians(delta_deg), 0.0], atol=ZERO_ATOL)
    # The paper's ax is the same rotation: F Rx(ax) F = Rx(ax).
    np.testing.assert_allclose(boresight_cv_from_paper_deg(delta_deg, 0, 0), exp_so3([np.radians(delta_deg), 0, 0]),
                               atol=1e-15)


def test_boresight_perturbation_in_general_is_K_B_x_in_body_axes():
    t = simulate(np.random.default_rng(6), MOUNT_TILTED)
    f = imu_attitude_factor(0, 0, t["R_b2l"], t["mount"], SIGMA_RPH_DEG)
    v = values_of(t)
    d = np.radians(0.7)
    v.update(boresight_key(0), gtsam.Rot3(t["B_cv"] @ exp_so3([d, 0.0, 0.0])))
    expected = d * (t["K"] @ t["B_cv"] @ np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(f.unwhitenedError(v), expected, atol=ZERO_ATOL)


def test_bias_absorbs_a_constant_ins_error():
    """With R~ = R_b2l Exp(g), the bias state equal to g zeroes the error; without it the error is g."""
    t = simulate(np.random.default_rng(7))
    v = values_of(t)
    np.testing.assert_allclose(attitude_variants(t)["bias"].unwhitenedError(v), 0.0, atol=ZERO_ATOL)
    f = imu_attitude_factor(0, 0, t["R_ins"], t["mount"], SIGMA_RPH_DEG)
    np.testing.assert_allclose(f.unwhitenedError(v), t["g"], atol=ZERO_ATOL)


def test_attitude_noise_options():
    t = simulate(np.random.default_rng(8))
    cov = attitude_cov_body_rad2(SIGMA_RPH_DEG, 0.0, 0.0)
    np.testing.assert_allclose(cov, np.diag(np.radians(SIGMA_RPH_DEG) ** 2), atol=1e-20)
    f = imu_attitude_factor(0, 0, t["R_b2l"] @ exp_so3([1e-4, 2e-4, -3e-4]), t["mount"], cov_body_rad2=cov)
    g = imu_attitude_factor(0, 0, t["R_b2l"] @ exp_so3([1e-4, 2e-4, -3e-4]), t["mount"], SIGMA_RPH_DEG)
    v = values_of(t)
    assert f.error(v) == pytest.approx(g.error(v), rel=1e-12)
    with pytest.raises(InputError, match="exactly one"):
        imu_attitude_factor(0, 0, t["R_b2l"], t["mount"], SIGMA_RPH_DEG, cov_body_rad2=cov)
    with pytest.raises(InputError, match="exactly one"):
        imu_attitude_factor(0, 0, t["R_b2l"], t["mount"])
    with pytest.raises(InputError, match="R_b2l_measured"):
        imu_attitude_factor(0, 0, 2 * np.eye(3), t["mount"], SIGMA_RPH_DEG)


def test_prechecked_rotations_give_the_same_factors():
    # checked=True skips the per-factor rotation check (the block's arrays are validated once by the caller)
    t = simulate(np.random.default_rng(9))
    v = random_values(np.random.default_rng(10))
    R = t["R_b2l"] @ exp_so3([1e-4, 2e-4, -3e-4])
    for checked in (False, True):
        f = imu_attitude_factor(0, 0, R, t["mount"], SIGMA_RPH_DEG, bias=0, checked=checked)
        g = gnss_position_factor(0, 0, t["p"], SIGMA_ENU_M, t["mount"], shift_strip=0, checked=checked)
        if not checked:
            ref = (f.unwhitenedError(v), g.unwhitenedError(v))
    np.testing.assert_array_equal(f.unwhitenedError(v), ref[0])
    np.testing.assert_array_equal(g.unwhitenedError(v), ref[1])
    with pytest.raises(InputError, match="mount"):
        imu_attitude_factor(0, 0, R, 2 * t["mount"], SIGMA_RPH_DEG)


def test_euler_kinematic_covariance_matches_a_numerical_propagation():
    """attitude_cov_body_rad2 = J diag(sigma^2) J^T with J = d Log(R0^T R(angles)) / d angles, numerically."""
    r, p, h = 4.0, -6.0, 130.0
    R0 = rot_from_rph_deg(r, p, h)
    J = np.zeros((3, 3))
    step = 1e-5
    for c in range(3):
        d = np.zeros(3)
        d[c] = step
        J[:, c] = (log_so3(R0.T @ rot_from_rph_deg(*(np.array([r, p, h]) + d)))
                   - log_so3(R0.T @ rot_from_rph_deg(*(np.array([r, p, h]) - d)))) / (2 * np.radians(step))
    s = np.radians(SIGMA_RPH_DEG)
    np.testing.assert_allclose(attitude_cov_body_rad2(SIGMA_RPH_DEG, r, p), J @ np.diag(s**2) @ J.T,
                               rtol=1e-8, atol=1e-20)


# -------------------------------------------------------------------------------------------------- GNSS
def test_gnss_matches_gtsam_gps_factor_arm():
    """Oracle: GPSFactorArm on the body pose (R_b2l, C) with lever arm -l (reference point = C - R_b2l l)."""
    rng = np.random.default_rng(9)
    for _ in range(5):
        t = simulate(rng, MOUNT_TILTED)
        v = random_values(rng)
        pose = v.atPose3(pose_key(0))
        B = t["B_cv"]
        lever = v.atPoint3(lever_arm_key(0))
        p_meas = rng.normal(size=3) * 100
        ours = gnss_position_factor(0, 0, p_meas, SIGMA_ENU_M, t["mount"], lever_arm_m=lever,
                                    fixed_boresight_cv=B)
        X = gtsam.Pose3(gtsam.Rot3((t["K"] @ B).T), np.zeros(3))  # camera -> body
        body = gtsam.Values()
        body.insert(1, pose.compose(X))
        body.insert(2, -lever)
        model = gtsam.noiseModel.Diagonal.Sigmas(SIGMA_ENU_M)
        arm = gtsam.GPSFactorArm(1, p_meas, -lever, model)
        np.testing.assert_allclose(ours.unwhitenedError(v), arm.unwhitenedError(body), atol=1e-11)
        # Jacobians: the body pose is the camera pose composed with X, so H_camera = H_body Ad(X^-1).
        A_arm, _ = arm.linearize(body).jacobian()
        H_ours = unwhitened_jacobians(ours, v)[pose_key(0)]
        H_arm = np.linalg.solve(model.R(), A_arm) @ X.inverse().AdjointMap()
        np.testing.assert_allclose(H_ours, H_arm, atol=1e-9)
        # Lever arm as a variable: GPSFactorArmCalib's derivative w.r.t. its arm (-l) is minus ours.
        calib = gtsam.GPSFactorArmCalib(1, 2, p_meas, model)
        A_cal, _ = calib.linearize(body).jacobian()
        ours_l = gnss_position_factor(0, 0, p_meas, SIGMA_ENU_M, t["mount"], fixed_boresight_cv=B)
        np.testing.assert_allclose(ours_l.unwhitenedError(v), calib.unwhitenedError(body), atol=1e-11)
        np.testing.assert_allclose(unwhitened_jacobians(ours_l, v)[lever_arm_key(0)],
                                   -np.linalg.solve(model.R(), A_cal)[:, 6:], atol=1e-12)


def test_one_metre_lever_arm_and_one_degree_boresight_move_the_reference_by_1_7_cm():
    """The boresight enters through the lever arm: 2 sin(0.5 deg) = 17.45 mm per metre (axis perpendicular)."""
    K = mount_cv(R_C2B_NADIR)
    R_k2l = T_NED_ENU @ rot_from_rph_deg(1.0, -2.0, 40.0) @ K
    C = np.array([10.0, 20.0, 150.0])
    lever = np.array([1.0, 0.0, 0.0])  # forward; the CV x axis is the right wing, perpendicular
    p0 = reference_point(R_k2l, C, np.eye(3), K, lever)
    p1 = reference_point(R_k2l, C, exp_so3([np.radians(1.0), 0, 0]), K, lever)
    moved = np.linalg.norm(p1 - p0)
    assert moved == pytest.approx(2 * np.sin(np.radians(0.5)), abs=1e-12)
    assert 0.017 < moved < 0.018


def test_lever_arm_turns_with_the_body_not_the_camera():
    t = simulate(np.random.default_rng(10))
    p = reference_point(t["R_k2l"], t["C"], t["B_cv"], t["K"], t["lever"])
    np.testing.assert_allclose(p, t["C"] - t["R_b2l"] @ t["lever"], atol=1e-12)
    camera_only = t["C"] - t["R_k2l"] @ F_CV_PHOTO @ t["lever"]  # the mistake: R_c2l instead of R_b2l
    assert np.linalg.norm(p - camera_only) > 0.1


def test_gnss_input_errors():
    with pytest.raises(InputError, match="p_l_measured"):
        gnss_position_factor(0, 0, [1.0, 2.0], SIGMA_ENU_M, R_C2B_NADIR)
    with pytest.raises(InputError, match="sigma"):
        gnss_position_factor(0, 0, [1.0, 2.0, 3.0], [0.1, 0.0, 0.1], R_C2B_NADIR)
    with pytest.raises(InputError, match="mount"):
        gnss_position_factor(0, 0, [1.0, 2.0, 3.0], SIGMA_ENU_M, np.diag([1.0, 1.0, -1.0]))


# ------------------------------------------------------------------------------------------------------- rigs
def _rig_truth(rng):
    """One exposure of a two-camera rig: a nadir and a 45 deg forward oblique camera on one body, each with its own
    boresight and lever arm; the poses built from the body as the simulator builds them."""
    R_b2l = T_NED_ENU @ rot_from_rph_deg(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-180, 180))
    p = np.array([50.0, 20.0, 300.0])
    mounts = [R_C2B_NADIR, exp_so3([0.0, np.radians(45.0), 0.0]) @ R_C2B_NADIR]
    B = [boresight_cv_from_paper_deg(0.8, -0.6, 0.5), boresight_cv_from_paper_deg(-1.5, 1.2, 2.0)]
    lever = [np.array([0.3, -0.1, -0.8]), np.array([0.5, 0.2, -0.7])]
    poses = [gtsam.Pose3(gtsam.Rot3(R_b2l @ mount_cv(M) @ b), p + R_b2l @ l) for M, b, l in zip(mounts, B, lever)]
    v = gtsam.Values()
    for c in range(2):
        insert_value(v, pose_key(c), poses[c])
        insert_value(v, boresight_key(c), gtsam.Rot3(B[c]))
        insert_value(v, lever_arm_key(c), lever[c])
    return v, mounts, B, lever


def _rig_variants(mounts, B, lever):
    return {"all": rig_factor(0, 0, 1, 1, mounts[0], mounts[1]),
            "fixed": rig_factor(0, 0, 1, 1, mounts[0], mounts[1], fixed_boresight_ref_cv=B[0], lever_arm_m=lever[1])}


def test_rig_constraint_is_zero_on_a_rigid_rig_and_its_jacobians_are_right():
    rng = np.random.default_rng(5)
    v, mounts, B, lever = _rig_truth(rng)
    for name, f in _rig_variants(mounts, B, lever).items():
        assert np.abs(f.unwhitenedError(v)).max() < ZERO_ATOL, name
    far = gtsam.Values()  # Jacobians far from the truth: every key moved
    for k in v.keys():
        if k in (pose_key(0), pose_key(1)):
            insert_value(far, k, gtsam.Pose3(gtsam.Rot3(exp_so3(rng.normal(size=3))), rng.normal(size=3) * 100))
        elif k in (boresight_key(0), boresight_key(1)):
            insert_value(far, k, gtsam.Rot3(exp_so3(rng.normal(size=3) * 0.3)))
        else:
            insert_value(far, k, rng.normal(size=3))
    for name, f in _rig_variants(mounts, B, lever).items():
        H = unwhitened_jacobians(f, far)
        for k in f.keys():
            np.testing.assert_allclose(H[k], numerical_jacobian(f, far, k), atol=JACOBIAN_ATOL, rtol=0, err_msg=name)


def test_rig_constraint_sees_a_turned_camera_and_a_moved_one():
    rng = np.random.default_rng(6)
    v, mounts, B, lever = _rig_truth(rng)
    f = _rig_variants(mounts, B, lever)["all"]
    turned = gtsam.Values(v)
    turned.update(pose_key(1), v.atPose3(pose_key(1)).compose(gtsam.Pose3(gtsam.Rot3(exp_so3([0, 0, 1e-4])),
                                                                          np.zeros(3))))
    e = f.unwhitenedError(turned)
    assert np.linalg.norm(e[:3]) == pytest.approx(1e-4, rel=1e-6)
    # the implied reference point turns with the camera about its lever arm: |w x l| <= 1e-4 rad |l|
    assert 0.0 < np.linalg.norm(e[3:]) <= 1e-4 * np.linalg.norm(lever[1]) * (1 + 1e-6)
    moved = gtsam.Values(v)
    moved.update(pose_key(1), gtsam.Pose3(v.atPose3(pose_key(1)).rotation(), v.atPose3(pose_key(1)).translation()
                                          + np.array([0.0, 0.0, 0.01])))
    np.testing.assert_allclose(f.unwhitenedError(moved)[3:], [0.0, 0.0, -0.01], atol=1e-9)


def test_a_rig_constraint_between_images_of_one_camera_is_refused():
    with pytest.raises(InputError, match="same camera"):
        rig_factor(0, 1, 1, 1, R_C2B_NADIR, R_C2B_NADIR)
