"""The whole ISO adjustment on seeded flights: estimates within their own σ, honest covariances (NEES), sigma0,
the bias models against a gyro drift, lever arm, self-calibration, robust kernel, check points, calibration prior."""

from dataclasses import replace

import numpy as np
import pytest

from iso.adjust import AdjustOptions, adjust_block, calibrate_iso

from iso.errors import InputError
from iso.project.results import read_calibration, write_calibration

from tests.unit.adjust_synthetic import CAMERA, make_iso_flight

#: Two-sided 95% band of the mean of n chi²(3) draws: 3 ± 1.96 sqrt(6 / n).
def chi2_3_mean_band(n: int) -> tuple[float, float]:
    half = 1.96 * np.sqrt(6.0 / n)
    return 3.0 - half, 3.0 + half


#: sigma0 of one adjustment with the stochastic model of the simulation: 1 ± 3/sqrt(2 dof) (dof > 900 here).
SIGMA0_ONE_RUN = (0.9, 1.1)
#: Estimates within this many of their own σ (per component).
K_SIGMA = 3.0
QUIET = AdjustOptions(quiet=True)
TINY = dict(n_strips=2, images_per_strip=6, cross_strips=1, obs_per_image=40)
#: A gyro drift: the INS attitude error starts near zero after alignment and walks (0.005 deg/sqrt(s), 1-2 s per
#: exposure, 60 s turns); the project declares the same (start σ, walk).
DRIFT = dict(obs_per_image=60, bias_start_sigma_deg=0.002, bias_walk_deg_per_sqrt_s=0.005, attitude_bias="random-walk",
             model_bias_sigma_deg=0.002, model_walk_deg_per_sqrt_s=0.005)


def _nees(result, truth_deg) -> float:
    e = result.boresight_deg - truth_deg
    return float(e @ np.linalg.solve(result.boresight_cov_deg2, e))


def test_calibration_recovers_the_boresight_within_its_sigma():
    flight = make_iso_flight(np.random.default_rng(101), obs_per_image=80)
    r = calibrate_iso(flight.block, QUIET)
    assert r.converged and r.method == "iso"
    err = r.boresight_deg - flight.boresight_deg
    assert np.all(np.abs(err) <= K_SIGMA * r.sigma_boresight_deg), (err, r.sigma_boresight_deg)
    assert SIGMA0_ONE_RUN[0] < r.sigma0 < SIGMA0_ONE_RUN[1]
    # the a priori boresight was zero with 3 deg: the data, not the prior, made the estimate
    assert np.all(r.sigma_boresight_deg < 0.01)
    m = r.mount()
    np.testing.assert_allclose(m.sigma_boresight_arcsec, m.sigma_boresight_deg * 3600.0)
    np.testing.assert_allclose(m.sigma_boresight_mrad, np.radians(m.sigma_boresight_deg) * 1000.0)
    # timing of every stage; the boresight marginal is nearly free next to the solve
    assert {"build", "solve", "marginal", "total"} <= set(r.timing_s)
    assert r.timing_s["marginal"] < 0.05 * r.timing_s["solve"]


def test_mean_nees_and_sigma0_over_seeds():
    n = 30
    runs = [calibrate_iso(make_iso_flight(np.random.default_rng(seed), **TINY).block, QUIET) for seed in range(n)]
    truth = np.array([0.4, -0.7, 0.9])
    nees = [_nees(r, truth) for r in runs]
    lo, hi = chi2_3_mean_band(n)
    assert lo < np.mean(nees) < hi, np.mean(nees)
    assert all(SIGMA0_ONE_RUN[0] < r.sigma0 < SIGMA0_ONE_RUN[1] for r in runs)


#: Every declared sigma of the project is this fraction of the simulated one (sigma0 becomes 1 / it).
DECLARED_FRACTION = 0.5


def _declared_sigmas_times(block, k):
    """``block`` with every declared sigma (pixels, GNSS, INS attitude, GCP survey) multiplied by ``k``."""
    return replace(block, observations=replace(block.observations, sigma_px=block.observations.sigma_px * k),
                   images=replace(block.images, sigma_position_m=block.images.sigma_position_m * k,
                                  sigma_attitude_deg=block.images.sigma_attitude_deg * k),
                   points=replace(block.points, sigma_m=block.points.sigma_m * k))


def test_a_posteriori_covariances_are_honest_when_every_sigma_is_off_by_one_factor():
    """Declared sigmas half the true ones: sigma0 about 2 and the declared-sigma covariance 4x optimistic (mean
    NEES about 12); scaled by sigma0^2 (``a_posteriori``) the NEES is back in the chi2(3) band."""
    n = 30
    truth = np.array([0.4, -0.7, 0.9])
    blocks = [_declared_sigmas_times(make_iso_flight(np.random.default_rng(seed), **TINY).block, DECLARED_FRACTION)
              for seed in range(n)]
    plain = [calibrate_iso(b, QUIET) for b in blocks]
    scaled = [calibrate_iso(b, QUIET.with_(a_posteriori=True)) for b in blocks]
    lo, hi = chi2_3_mean_band(n)
    assert all(abs(r.sigma0 * DECLARED_FRACTION - 1.0) < 0.1 for r in plain)
    assert np.mean([_nees(r, truth) for r in plain]) > hi
    assert lo < np.mean([_nees(r, truth) for r in scaled]) < hi
    r, q = plain[0], scaled[0]
    assert q.a_posteriori and not r.a_posteriori
    np.testing.assert_allclose(q.mounts[0].boresight_cov_deg2, r.mounts[0].boresight_cov_deg2 * r.sigma0 ** 2,
                               rtol=1e-12)
    np.testing.assert_allclose(q.boresight_deg, r.boresight_deg, rtol=0, atol=1e-12)
    assert q.to_calibration().extra["covariance"].startswith("a-posteriori")
    assert q.scaled_by_sigma0() is q


@pytest.mark.slow
def test_mean_nees_over_many_seeds():
    n = 200
    truth = np.array([0.4, -0.7, 0.9])
    runs = [calibrate_iso(make_iso_flight(np.random.default_rng(1000 + s), **TINY).block, QUIET) for s in range(n)]
    lo, hi = chi2_3_mean_band(n)
    assert lo < np.mean([_nees(r, truth) for r in runs]) < hi
    assert 0.99 < np.mean([r.sigma0 for r in runs]) < 1.01


def test_random_walk_bias_removes_the_gyro_drift():
    err = {"none": [], "random-walk": []}
    inside = []
    for seed in range(3):
        flight = make_iso_flight(np.random.default_rng(200 + seed), **DRIFT)
        for model in err:
            r = calibrate_iso(flight.block, QUIET.with_(bias=model))
            err[model].append(np.linalg.norm(r.boresight_deg - flight.boresight_deg))
            if model == "random-walk":
                assert _nees(r, flight.boresight_deg) < 16.27  # chi²(3) 99.9%
                b = r.bias
                e = b.bias_deg[b.state_of_image] - np.degrees(flight.bias_rad)
                inside.append(np.abs(e) <= K_SIGMA * b.sigma_deg[b.state_of_image])
                assert b.corr_with_boresight.shape == (len(b.times_s), 3, 3)
    rms = {m: np.sqrt(np.mean(np.square(v))) for m, v in err.items()}
    assert rms["none"] >= 3.0 * rms["random-walk"], rms
    assert np.mean(np.concatenate(inside)) >= 0.95  # the bias trajectory follows the true one within its σ


def test_strip_bias_and_gnss_shifts():
    flight = make_iso_flight(np.random.default_rng(301), obs_per_image=60, bias_strip_sigma_deg=0.01,
                             gnss_strip_sigma_m=0.2, attitude_bias="strip", model_bias_sigma_deg=0.01)
    r = calibrate_iso(flight.block, QUIET.with_(gnss_shift=True, gnss_shift_sigma_m=0.2))
    assert r.bias.model == "strip" and len(r.bias.times_s) == len(r.strip_names)
    states = r.to_calibration().extra["bias_states"]
    np.testing.assert_allclose(states["bias_deg"], r.bias.bias_deg)
    assert np.all(np.abs(r.boresight_deg - flight.boresight_deg) <= K_SIGMA * r.sigma_boresight_deg)
    z_bias = (r.bias.bias_deg - np.degrees(flight.bias_strip_rad)) / r.bias.sigma_deg
    assert np.all(np.abs(z_bias) <= K_SIGMA)
    s_shift = np.sqrt(np.einsum("sii->si", r.gnss_shift_cov_m2))
    assert np.all(np.abs(r.gnss_shift_m - flight.gnss_shift_m) <= K_SIGMA * s_shift)
    assert np.all(s_shift < 0.05)  # the data determine the shifts (prior 0.2 m)
    labels, corr = r.correlations
    assert any(lab.startswith("bias[") for lab in labels) and any(lab.startswith("gnss_shift[") for lab in labels)
    np.testing.assert_allclose(np.diag(corr), 1.0)
    # the strip biases share the boresight's role: their mean is what the prior separates (strong correlation)
    ax = labels.index("synthetic:boresight_ax")
    assert max(abs(corr[ax, j]) for j, lab in enumerate(labels) if lab.startswith("bias[")) > 0.3


def test_lever_arm_estimated_from_a_wrong_prior():
    flight = make_iso_flight(np.random.default_rng(401), obs_per_image=80, lever_arm_sigma_m=0.1,
                             lever_arm_prior_m=(0.0, 0.0, 0.0))
    r = calibrate_iso(flight.block, QUIET)
    m = r.mount()
    assert m.lever_arm_estimated
    assert np.all(np.abs(m.lever_arm_m - flight.lever_arm_m) <= K_SIGMA * m.sigma_lever_arm_m)
    assert np.all(m.sigma_lever_arm_m < 0.1 / 3)  # determined by the data, not the 0.1 m prior
    assert np.all(np.abs(r.boresight_deg - flight.boresight_deg) <= K_SIGMA * r.sigma_boresight_deg)


def test_self_calibration_of_focal_length_and_principal_point():
    cam = replace(CAMERA, focal_px=CAMERA.focal_px + 8.0, cx_px=CAMERA.cx_px - 6.0, cy_px=CAMERA.cy_px + 5.0)
    flight = make_iso_flight(np.random.default_rng(402), obs_per_image=100, camera_prior=cam)
    r = calibrate_iso(flight.block, QUIET.with_(self_calibration=True, calibration_sigma_px=50.0))
    m = r.mount()
    got = np.array([m.camera_model.focal_px, m.camera_model.cx_px, m.camera_model.cy_px])
    true = np.array([CAMERA.focal_px, CAMERA.cx_px, CAMERA.cy_px])
    s = np.sqrt(np.diag(m.intrinsics_cov_px2))
    assert np.all(np.abs(got - true) <= K_SIGMA * s), (got - true, s)
    assert np.all(s < 2.0)  # determined by the data, not the 50 px prior
    assert (m.camera_model.k1, m.camera_model.p2) == pytest.approx((CAMERA.k1, CAMERA.p2), abs=1e-4)  # held
    assert np.all(np.abs(r.boresight_deg - flight.boresight_deg) <= K_SIGMA * r.sigma_boresight_deg)
    labels = r.correlations[0]
    assert "synthetic:focal_px" in labels and "synthetic:cx_px" in labels


def test_robust_kernel_against_blunders():
    flight = make_iso_flight(np.random.default_rng(501), obs_per_image=60, blunder_fraction=0.02, blunder_px=40.0)
    plain = calibrate_iso(flight.block, QUIET)
    robust = calibrate_iso(flight.block, QUIET.with_(robust="cauchy", robust_threshold_px=1.5))
    assert plain.sigma0 > 3.0  # 40 px blunders spoil the plain least squares
    assert np.all(np.abs(robust.boresight_deg - flight.boresight_deg) <= K_SIGMA * robust.sigma_boresight_deg)
    assert robust.residuals["projection_tie"].max_abs > 20.0  # the blunders stay visible in the residuals


def test_check_points_do_not_change_the_result():
    flight = make_iso_flight(np.random.default_rng(601), **TINY)
    block = flight.block
    obs = block.observations
    keep = block.observation_role() != "check"
    assert not keep.all()
    without = replace(block, observations=replace(obs, image_index=obs.image_index[keep], point_id=obs.point_id[keep],
                                                  uv_px=obs.uv_px[keep], sigma_px=obs.sigma_px[keep]))
    a, b = calibrate_iso(block, QUIET), calibrate_iso(without, QUIET)
    np.testing.assert_allclose(a.boresight_deg, b.boresight_deg, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.C_l, b.C_l, rtol=0, atol=1e-9)
    assert a.excluded["check_observations"] == int((~keep).sum()) and b.excluded["check_observations"] == 0


def test_a_calibration_as_prior_for_a_flight_without_gcps(tmp_path):
    cal_flight = make_iso_flight(np.random.default_rng(701), obs_per_image=60)
    cal = calibrate_iso(cal_flight.block, QUIET).to_calibration()
    path = write_calibration(tmp_path / "calibration.json", cal)
    back = read_calibration(path)
    assert back.method == "iso" and back.extra["bias_model"] == "none" and back.n_images == len(cal_flight.block.images)
    np.testing.assert_allclose(back.boresight_cov_deg2, cal.boresight_cov_deg2)
    # a second flight, no GCPs: the calibration is the prior; its boresight comes out consistent with it
    prod = make_iso_flight(np.random.default_rng(702), n_strips=3, images_per_strip=8, obs_per_image=60, check_every=1)
    assert prod.block.points.mask("gcp").sum() == 0
    r = adjust_block(prod.block, back, QUIET.with_(pose_sigmas=True))
    assert r.mount().boresight_estimated
    assert np.all(r.sigma_boresight_deg <= back.sigma_boresight_deg * (1 + 1e-9))
    assert np.all(np.abs(r.boresight_deg - prod.boresight_deg) <= K_SIGMA * r.sigma_boresight_deg)
    # pose sigmas: a few cm and thousandths of a degree, about what GNSS and INS give
    s = r.pose_sigma()
    assert s.shape == (len(prod.block.images), 6)
    assert np.all(s[:, :3] < 0.02) and np.all(s[:, 3:] < 0.05)


def test_calibrate_iso_needs_an_unknown_boresight():
    flight = make_iso_flight(np.random.default_rng(1), **TINY)
    cfg = flight.block.config
    fixed = replace(flight.block, config=replace(cfg, mount=replace(cfg.mount, boresight_sigma_deg=0.0)))
    with pytest.raises(InputError, match="boresight_sigma_deg > 0"):
        calibrate_iso(fixed, QUIET)
    r = adjust_block(fixed, None, QUIET)  # a block adjustment with the boresight held is fine
    assert not r.mount().boresight_estimated
    np.testing.assert_array_equal(r.boresight_cov_deg2, np.zeros((3, 3)))


def _two_cameras(block):
    """``block`` with every other image taken by a second camera of the same model, named 'second'."""
    camera = block.images.camera.copy()
    camera[1::2] = 1
    return replace(block, config=replace(block.config, cameras=(CAMERA, replace(CAMERA, name="second"))),
                   images=replace(block.images, camera=camera))


def test_two_cameras_have_a_boresight_each():
    flight = make_iso_flight(np.random.default_rng(3), obs_per_image=60)
    block = flight.block
    two = _two_cameras(block)
    r = calibrate_iso(two, QUIET)
    assert [m.camera for m in r.mounts] == ["synthetic", "second"]
    assert sum(m.n_images for m in r.mounts) == len(block.images)
    for m in r.mounts:  # same true boresight, estimated separately from half the images each
        assert np.all(np.abs(m.boresight_deg - flight.boresight_deg) <= K_SIGMA * m.sigma_boresight_deg)
    with pytest.raises(InputError, match="2 cameras"):
        r.to_calibration()
    assert r.to_calibration("second").extra["camera"] == "second"


def test_iso_adjust_command_with_two_cameras_says_why_it_writes_no_report(tmp_path, capsys):
    from iso.cli import main
    from iso.project import write_project

    write_project(tmp_path / "two", _two_cameras(make_iso_flight(np.random.default_rng(3), obs_per_image=60).block))
    assert main(["adjust", str(tmp_path / "two"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "no report.html for a project with 2 cameras" in capsys.readouterr().err
    assert not (tmp_path / "out" / "report.html").exists()
    assert (tmp_path / "out" / "calibration_second.json").is_file()
