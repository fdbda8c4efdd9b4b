"""Built-in factors: priors in the right tangent spaces and units, the bias random walk, projection factors."""

import gtsam
import numpy as np
import pytest

from iso.errors import InputError
from iso.adjust.factors import bias_prior, bias_random_walk, gcp_prior, gnss_shift_prior, projection_factors
from tests.unit.factor_helpers import add_all, boresight_cv_from_paper_deg, boresight_prior, lever_arm_prior
from iso.adjust.keys import (bias_key, boresight_key, calibration_key, gnss_shift_key, insert_value, lever_arm_key,
                      point_key, pose_key)
from iso.geometry.rotations import (F_CV_PHOTO, R_K2B_NADIR, T_NED_ENU, boresight_from_paper_deg, boresight_rotvec_cv, exp_so3,
                           rot_from_rph_deg)

#: Exact relations evaluated in floating point.
EXACT_ATOL = 1e-12
#: Pixel agreement of GTSAM's projection with the closed form here, px.
PIXEL_ATOL_PX = 1e-9

PAPER_BORESIGHT_DEG = np.array([-0.2464, -0.5959, 0.4927])


# --------------------------------------------------------------------------------------------------- boresight
def test_boresight_cv_is_F_B_F_and_its_rotvec_is_ax_ay_minus_az():
    B_cv = boresight_cv_from_paper_deg(*PAPER_BORESIGHT_DEG)
    np.testing.assert_allclose(B_cv, F_CV_PHOTO @ boresight_from_paper_deg(*PAPER_BORESIGHT_DEG) @ F_CV_PHOTO,
                               atol=EXACT_ATOL)
    rotvec = gtsam.Rot3.Logmap(gtsam.Rot3(B_cv))
    np.testing.assert_allclose(rotvec, boresight_rotvec_cv(*PAPER_BORESIGHT_DEG), atol=EXACT_ATOL)
    first_order = np.radians(PAPER_BORESIGHT_DEG * [1, 1, -1])
    assert np.abs(rotvec - first_order).max() < np.radians(0.01)  # second-order terms only


def test_boresight_prior_zero_at_its_value_and_sigma_in_degrees():
    f = boresight_prior(0, PAPER_BORESIGHT_DEG, 0.5)
    v = gtsam.Values()
    B_cv = boresight_cv_from_paper_deg(*PAPER_BORESIGHT_DEG)
    insert_value(v, boresight_key(0), gtsam.Rot3(B_cv))
    assert f.error(v) < 1e-24
    # A 0.5 deg change of the paper's ay (one sigma): whitened error ~1 in the CV y component.
    v.update(boresight_key(0), gtsam.Rot3(boresight_cv_from_paper_deg(*(PAPER_BORESIGHT_DEG + [0.0, 0.5, 0.0]))))
    w = f.whitenedError(v)
    assert abs(w[1]) == pytest.approx(1.0, abs=0.01)
    assert np.abs(w[[0, 2]]).max() < 0.02


def test_boresight_prior_per_angle_sigmas_map_to_cv_components():
    f = boresight_prior(1, [0.0, 0.0, 0.0], [1.0, 2.0, 4.0])
    v = gtsam.Values()
    insert_value(v, boresight_key(1), gtsam.Rot3(boresight_cv_from_paper_deg(0.0, 0.0, 0.1)))
    w = f.whitenedError(v)
    assert w[2] == pytest.approx(-0.1 / 4.0, rel=1e-9)  # az enters the CV rotvec with a minus sign
    assert np.abs(w[:2]).max() < EXACT_ATOL


# ------------------------------------------------------------------------------------------------------ priors
def test_point_priors_whiten_by_their_sigmas():
    v = gtsam.Values()
    insert_value(v, point_key(3), [1.0, 2.0, 3.0])
    insert_value(v, lever_arm_key(0), [0.1, 0.2, 0.3])
    insert_value(v, gnss_shift_key(2), [0.05, -0.05, 0.2])
    np.testing.assert_allclose(gcp_prior(3, [1.0, 2.0, 2.0], [0.01, 0.01, 0.02]).whitenedError(v), [0, 0, 50],
                               atol=1e-9)
    np.testing.assert_allclose(lever_arm_prior(0, [0.1, 0.2, 0.0], 0.1).whitenedError(v), [0, 0, 3], atol=1e-9)
    np.testing.assert_allclose(gnss_shift_prior(2, [0.05, 0.05, 0.1]).whitenedError(v), [1, -1, 2], atol=1e-9)


def test_bias_prior_and_random_walk():
    v = gtsam.Values()
    insert_value(v, bias_key(0), [1e-3, 0.0, -2e-3])
    insert_value(v, bias_key(1), [1.5e-3, 0.0, -2e-3])
    np.testing.assert_allclose(bias_prior(0, 1e-3).whitenedError(v), [1, 0, -2], atol=1e-9)
    walk, dt = 1e-4, 25.0  # sigma = walk * sqrt(dt) = 5e-4 rad
    f = bias_random_walk(0, 1, dt, walk)
    np.testing.assert_allclose(f.whitenedError(v), [1.0, 0.0, 0.0], atol=1e-9)  # (g1 - g0) / sigma
    assert list(f.keys()) == [bias_key(0), bias_key(1)]


@pytest.mark.parametrize("args, match", [((0, 1, 0.0, 1e-4), "dt_s"), ((0, 1, -1.0, 1e-4), "dt_s"),
                                         ((0, 1, 1.0, 0.0), "walk"), ((2, 2, 1.0, 1e-4), "two different")])
def test_bias_random_walk_rejects_bad_input(args, match):
    with pytest.raises(InputError, match=match):
        bias_random_walk(*args)


@pytest.mark.parametrize("sigma", [0.0, -1.0, np.nan, [1.0, 2.0]])
def test_priors_reject_bad_sigmas(sigma):
    with pytest.raises(InputError, match="sigma"):
        gcp_prior(0, [0.0, 0.0, 0.0], sigma)


def test_add_all_takes_factors_and_graphs():
    g = gtsam.NonlinearFactorGraph()
    sub = gtsam.NonlinearFactorGraph()
    sub.add(bias_prior(0, 1e-3))
    add_all(g, [gcp_prior(0, [0.0, 0.0, 0.0], 0.01), sub])
    assert g.size() == 2


# ------------------------------------------------------------------------------------------------- projection
CAL = (3600.0, 3600.0, 0.0, 2000.0, 1500.0, -0.05, 0.01, 1e-4, -2e-4)  # fx fy s u0 v0 k1 k2 p1 p2


def project_closed_form(R_k2l, C, X, cal=CAL):
    """Brown-Conrady in normalised CV coordinates, as Cal3DS2 documents it; an independent oracle."""
    fx, fy, s, u0, v0, k1, k2, p1, p2 = cal
    d = R_k2l.T @ (X - C)
    x, y = d[0] / d[2], d[1] / d[2]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.array([fx * xd + s * yd + u0, fy * yd + v0])


def scene(rng, n_points=6):
    R_b2l = T_NED_ENU @ rot_from_rph_deg(2.0, -1.0, 35.0)
    R_k2l = R_b2l @ R_K2B_NADIR @ exp_so3([0.01, -0.02, 0.005])
    C = np.array([10.0, -20.0, 150.0])
    X = np.column_stack([rng.uniform(-60, 60, n_points) + C[0], rng.uniform(-40, 40, n_points) + C[1],
                         rng.uniform(-5, 5, n_points)])
    v = gtsam.Values()
    insert_value(v, pose_key(0), gtsam.Pose3(gtsam.Rot3(R_k2l), C))
    for j, x in enumerate(X):
        insert_value(v, point_key(j), x)
    uv = np.array([project_closed_form(R_k2l, C, x) for x in X])
    return R_k2l, C, X, v, uv


def test_projection_factors_agree_with_the_closed_form():
    rng = np.random.default_rng(21)
    _, _, X, v, uv = scene(rng)
    offset = rng.normal(size=uv.shape)
    g = projection_factors(np.zeros(len(X), dtype=int), np.arange(len(X)), uv + offset, 0.5, gtsam.Cal3DS2(*CAL))
    assert g.size() == len(X)
    for j in range(len(X)):
        f = g.at(j)
        assert list(f.keys()) == [pose_key(0), point_key(j)]
        np.testing.assert_allclose(f.unwhitenedError(v), -offset[j], atol=PIXEL_ATOL_PX)  # predicted - measured
        np.testing.assert_allclose(f.whitenedError(v), -offset[j] / 0.5, atol=PIXEL_ATOL_PX)


def test_projection_per_observation_sigmas_and_covariances():
    rng = np.random.default_rng(22)
    _, _, X, v, uv = scene(rng, 3)
    sig = np.array([0.3, 0.6, 1.2])
    g = projection_factors(np.zeros(3, dtype=int), np.arange(3), uv + 1.0, sig, gtsam.Cal3DS2(*CAL))
    for j in range(3):
        assert g.at(j).error(v) == pytest.approx(0.5 * 2 / sig[j] ** 2, rel=1e-9)
    cov = np.array([[[0.25, 0.0], [0.0, 1.0]]] * 3)
    g = projection_factors(np.zeros(3, dtype=int), np.arange(3), uv + 1.0, None, gtsam.Cal3DS2(*CAL), cov_px2=cov)
    assert g.at(0).error(v) == pytest.approx(0.5 * (1 / 0.25 + 1 / 1.0), rel=1e-9)


@pytest.mark.parametrize("bad, what", [(lambda c: c.__setitem__((2, 0, 0), np.nan), "of observation 2 is not finite"),
                                       (lambda c: c.__setitem__((1, 0, 1), 0.1), "of observation 1 is not symmetric"),
                                       (lambda c: c.__setitem__((2, 1, 1), -1.0),
                                        "of observation 2 is not positive definite"),
                                       (lambda c: c.__setitem__((0, slice(None), slice(None)),
                                                                [[1.0, 2.0], [2.0, 1.0]]),
                                        "of observation 0 is not positive definite")])
def test_projection_covariances_are_checked_all_at_once(bad, what):
    """The (N, 2, 2) pixel covariances are checked together (no Python check per measurement), naming the first
    measurement whose covariance cannot be one."""
    rng = np.random.default_rng(24)
    _, _, X, v, uv = scene(rng, 3)
    cov = np.array([[[0.25, 0.05], [0.05, 1.0]]] * 3)
    bad(cov)
    with pytest.raises(InputError, match=what):
        projection_factors(np.zeros(3, dtype=int), np.arange(3), uv, None, gtsam.Cal3DS2(*CAL), cov_px2=cov)


@pytest.mark.parametrize("kernel", ["huber", "cauchy"])
def test_projection_robust_kernel_threshold_in_pixels(kernel):
    rng = np.random.default_rng(23)
    _, _, X, v, uv = scene(rng, 1)
    sigma, threshold, residual = 0.5, 2.0, 10.0
    g = projection_factors([0], [0], uv + [residual, 0.0], sigma, gtsam.Cal3DS2(*CAL), robust=kernel,
                           robust_threshold_px=threshold)
    w, k = residual / sigma, threshold / sigma
    expected = k * (w - k / 2) if kernel == "huber" else 0.5 * k * k * np.log1p((w / k) ** 2)
    assert g.at(0).error(v) == pytest.approx(expected, rel=1e-6)
    # Below the threshold Huber is the plain quadratic.
    if kernel == "huber":
        g = projection_factors([0], [0], uv + [1.0, 0.0], sigma, gtsam.Cal3DS2(*CAL), robust=kernel,
                               robust_threshold_px=threshold)
        assert g.at(0).error(v) == pytest.approx(0.5 * (1.0 / sigma) ** 2, rel=1e-6)


def test_projection_cameras_and_self_calibration():
    rng = np.random.default_rng(24)
    _, _, X, v, uv = scene(rng, 2)
    other = gtsam.Cal3DS2(3000.0, 3000.0, 0.0, 1000.0, 800.0, 0.0, 0.0)
    g = projection_factors([0, 0], [0, 1], uv, 0.5, [other, gtsam.Cal3DS2(*CAL)], camera_of_image=[1])
    assert g.error(v) < 1e-18  # image 0 uses camera 1, whose calibration made uv
    g = projection_factors([0, 0], [0, 1], uv, 0.5, [other, gtsam.Cal3DS2(*CAL)], camera_of_image=[1],
                           self_calibration=True)
    assert list(g.at(1).keys()) == [pose_key(0), point_key(1), calibration_key(1)]
    v.insert(calibration_key(1), gtsam.Cal3DS2(*CAL))
    assert g.error(v) < 1e-18


@pytest.mark.parametrize("kwargs, match", [
    (dict(uv_px=np.zeros((2, 3))), "uv_px"),
    (dict(uv_px=[[np.nan, 0.0], [0.0, 0.0]]), "not finite"),
    (dict(sigma_px=0.0), "sigma_px"),
    (dict(point_index=[0, -1]), "point_index"),
    (dict(robust="tukey", robust_threshold_px=1.0), "robust kernel"),
    (dict(robust="huber"), "robust_threshold_px"),
    (dict(calibrations=[gtsam.Cal3DS2(*CAL)] * 2), "camera_of_image"),
    (dict(camera_of_image=[3]), "camera 3"),
])
def test_projection_rejects_bad_input(kwargs, match):
    args = dict(image_index=[0, 0], point_index=[0, 1], uv_px=np.zeros((2, 2)), sigma_px=0.5,
                calibrations=gtsam.Cal3DS2(*CAL))
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        projection_factors(**args)
