"""Direct georeferencing: the chain at the truth, eo.csv against the grid chain of iso.geometry.frames, honest sigmas."""

import csv
import dataclasses

import numpy as np
import pytest

from iso.geometry.frames import camera_rotation_grid
from iso.georef import EO, calibration_from_mount, eo_table, georeference, write_eo
from iso.project.results import Calibration
from iso.geometry.rotations import (angle_jacobian_deg, boresight_from_paper_deg, exp_so3, log_so3, opk_deg_from_rot,
                                    rotvec_jacobian_deg)
from tests.tolerances import ANGLE_ATOL_DEG, COORD_ATOL_M, MATRIX_ATOL
from tests.unit.dg_synthetic import POINTS_CRS, make_dg_flight

#: Monte Carlo samples for the covariance checks, and the allowed deviation of the mean NEES (standard errors).
MC_SAMPLES = 400
NEES_SIGMAS = 3.5
#: Relative agreement of sampled and propagated angle sigmas (400 samples: 3.5% standard error of a sigma).
SIGMA_RTOL = 0.15


def _calibration(boresight_deg, lever_arm_m, sigma_b_deg=0.01, sigma_l_m=0.02):
    return Calibration(method="test", boresight_deg=boresight_deg, boresight_cov_deg2=sigma_b_deg**2 * np.eye(3),
                       lever_arm_m=lever_arm_m, lever_arm_cov_m2=sigma_l_m**2 * np.eye(3), sigma0=1.0, n_images=10,
                       converged=True)


def test_noise_free_records_give_the_true_eo():
    flight = make_dg_flight(np.random.default_rng(1), noise=False)
    eo = georeference(flight.block, _calibration(flight.boresight_deg, flight.lever_arm_m))
    np.testing.assert_allclose(eo.R_c2l, flight.R_c2l_true, atol=MATRIX_ATOL)
    np.testing.assert_allclose(eo.C_l, flight.C_true, atol=COORD_ATOL_M)
    assert eo.valid.all() and eo.method == "test"


def test_boresight_does_not_rotate_the_lever_arm():
    flight = make_dg_flight(np.random.default_rng(2), noise=False, lever_arm_m=(0.3, -0.2, 1.5))
    a = georeference(flight.block, _calibration((0.0, 0.0, 0.0), flight.lever_arm_m))
    b = georeference(flight.block, _calibration((2.5, -2.0, 2.9), flight.lever_arm_m))
    np.testing.assert_allclose(a.C_l, b.C_l, atol=1e-12)
    wrong = flight.block.images.position_l + b.R_c2l @ flight.block.config.mount.R_c2b.T @ flight.lever_arm_m
    assert np.abs(wrong - b.C_l).max() > 0.03  # rotating it by the camera would move the centre by cm


def test_eo_csv_agrees_with_the_grid_chain(tmp_path):
    """eo.csv goes l -> grid through R_crs2l; frames.camera_rotation_grid goes NED -> grid through Rz(gamma) T."""
    flight = make_dg_flight(np.random.default_rng(3), noise=True, lever_arm_m=(0.0, 0.0, 0.0))
    blk = flight.block
    cal = _calibration(flight.boresight_deg, flight.lever_arm_m)
    eo = georeference(blk, cal)
    path = write_eo(tmp_path / "eo.csv", blk, eo)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["image"] for r in rows] == list(blk.images.ids)
    lat, lon = blk.images.lat_lon_h[:, 0], blk.images.lat_lon_h[:, 1]
    R_c2g = camera_rotation_grid(POINTS_CRS, lat, lon, *blk.images.angles_deg.T, blk.config.mount.R_c2b,
                                 boresight_from_paper_deg(*flight.boresight_deg))
    opk = np.column_stack(opk_deg_from_rot(R_c2g))
    got = np.array([[float(r[k]) for k in ("omega_deg", "phi_deg", "kappa_deg")] for r in rows])
    # No lever arm, so that both are evaluated at the same point (ENU turns by 1e-5 deg per metre).
    np.testing.assert_allclose(got, opk, atol=ANGLE_ATOL_DEG)
    xyz = np.array([[float(r[k]) for k in ("x", "y", "z")] for r in rows])
    np.testing.assert_allclose(xyz, blk.frame.crs_from_local(POINTS_CRS, eo.C_l), atol=COORD_ATOL_M)
    sig = np.array([[float(r[k]) for k in ("sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg")] for r in rows])
    assert np.all(sig > 0) and np.all(sig < 0.1)


def _perturbed_block(block, n_body_rad, d_pos):
    """The INS attitude turned by Exp(n) in body axes (the ISO factors' noise model), the positions moved."""
    imgs = block.images
    pos = imgs.position_l + d_pos
    lat, lon, h = block.frame.geodetic_from_local(pos)
    R = imgs.R_b2l @ exp_so3(n_body_rad)
    new = dataclasses.replace(imgs, position_l=pos, R_b2l=R, lat_lon_h=np.column_stack([lat, lon, h]))
    return dataclasses.replace(block, images=new)


def test_covariance_is_honest_monte_carlo():
    """Perturb every input by its stated sigma (INS angles, GNSS, boresight angles, lever arm) and compare the EO
    change with the propagated covariance: mean NEES over images and samples near 6."""
    rng = np.random.default_rng(4)
    flight = make_dg_flight(rng, noise=True, images_per_strip=4)
    blk = flight.block
    cal = _calibration(flight.boresight_deg, flight.lever_arm_m, sigma_b_deg=0.02, sigma_l_m=0.05)
    eo0 = georeference(blk, cal)
    cov = eo0.cov_marginal
    Winv = np.linalg.inv(cov)
    s_att, s_pos = blk.images.sigma_attitude_deg, blk.images.sigma_position_m
    values = []
    for _ in range(MC_SAMPLES):
        b = rng.multivariate_normal(cal.boresight_deg, cal.boresight_cov_deg2)
        lvr = rng.multivariate_normal(cal.lever_arm_m, cal.lever_arm_cov_m2)
        pert = _perturbed_block(blk, np.radians(rng.normal(size=s_att.shape) * s_att),
                                rng.normal(size=s_pos.shape) * s_pos)
        eo = georeference(pert, dataclasses.replace(cal, boresight_deg=b, lever_arm_m=lvr))
        e_rot = log_so3(np.swapaxes(eo0.R_c2l, -1, -2) @ eo.R_c2l)
        e = np.hstack([e_rot, eo.C_l - eo0.C_l])
        values.append(np.einsum("ni,nij,nj->n", e, Winv, e))
    values = np.concatenate(values)
    # Samples within one draw share the calibration error: use the number of draws for the standard error.
    assert abs(values.mean() - 6.0) < NEES_SIGMAS * np.sqrt(12.0 / MC_SAMPLES), values.mean()


def test_shared_part_is_the_calibration():
    flight = make_dg_flight(np.random.default_rng(5), noise=False)
    cal = _calibration(flight.boresight_deg, flight.lever_arm_m, sigma_b_deg=0.05, sigma_l_m=0.0)
    eo = georeference(flight.block, cal)
    Jb = rotvec_jacobian_deg("boresight", cal.boresight_deg)
    np.testing.assert_allclose(eo.cov_shared[:3, :3], Jb @ cal.boresight_cov_deg2 @ Jb.T)
    # Zero GNSS/INS sigma would leave only the shared part; here the independent part is the INS and GNSS.
    np.testing.assert_allclose(eo.cov_marginal[:, :3, :3] - eo.cov_pose[:, :3, :3],
                               np.broadcast_to(eo.cov_shared[:3, :3], (len(eo), 3, 3)), atol=1e-18)
    # The small-angle Jacobian is about diag(1, -1, 1) deg -> rad (CONVENTIONS.md §2f)
    np.testing.assert_allclose(Jb, np.radians(np.diag([1.0, -1.0, 1.0])), atol=2e-4)


def test_angle_sigmas_match_sampling():
    flight = make_dg_flight(np.random.default_rng(6), noise=True, images_per_strip=3)
    blk = flight.block
    eo = georeference(blk, _calibration(flight.boresight_deg, flight.lever_arm_m, sigma_b_deg=0.03))
    table = eo_table(blk, eo)
    rng = np.random.default_rng(60)
    i = 0
    e = rng.multivariate_normal(np.zeros(3), eo.cov_marginal[i, :3, :3], MC_SAMPLES)
    opk0 = table["opk_deg"][i]
    R_g2l = blk.frame.R_crs2l(POINTS_CRS, table["xyz"][i])
    R_c2g = R_g2l.T @ eo.R_c2l[i]
    samples = np.column_stack(opk_deg_from_rot(R_c2g @ exp_so3(e)))
    dev = (samples - opk0 + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(dev.std(axis=0), table["sigma_opk_deg"][i], rtol=SIGMA_RTOL)
    J = angle_jacobian_deg("opk", R_c2g[None])[0]
    assert np.all(np.isfinite(J))


def test_raw_calibration_from_mount():
    flight = make_dg_flight(np.random.default_rng(7), noise=False, mount_boresight_deg=(0.1, 0.2, 0.3))
    cal = calibration_from_mount(flight.block)
    np.testing.assert_allclose(cal.boresight_deg, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(np.sqrt(np.diag(cal.boresight_cov_deg2)), 1.0)
    eo = georeference(flight.block, cal)
    assert eo.method == "a-priori"
    angle = np.degrees(np.linalg.norm(log_so3(np.swapaxes(eo.R_c2l, -1, -2) @ flight.R_c2l_true), axis=1))
    assert np.all(angle > 0.3)  # the a priori boresight is far from the true one


def test_eo_validation():
    with pytest.raises(Exception, match="shape"):
        EO("x", ["a"], np.eye(3)[None], np.zeros((2, 3)), np.zeros((1, 6, 6)))
    assert ANGLE_ATOL_DEG > 0


@pytest.mark.parametrize("model", ["strip", "random-walk"])
def test_attitude_bias_couples_images(model):
    flight = make_dg_flight(np.random.default_rng(8), noise=False, images_per_strip=3)
    blk = flight.block
    gi = dataclasses.replace(blk.config.gnss_ins, attitude_bias=model, attitude_bias_sigma_deg=0.02,
                             attitude_bias_walk_deg_per_sqrt_s=0.001)
    blk = dataclasses.replace(blk, config=dataclasses.replace(blk.config, gnss_ins=gi))
    eo = georeference(blk, _calibration(flight.boresight_deg, flight.lever_arm_m))
    idx = np.arange(len(eo))
    S = eo.joint_cov(idx)
    for i in idx:  # the diagonal blocks are the marginals
        np.testing.assert_allclose(S[6 * i:6 * i + 6, 6 * i:6 * i + 6], eo.cov_marginal[i], rtol=1e-12, atol=1e-20)
    assert np.all(np.linalg.eigvalsh(S) > -1e-18)
    strip = blk.images.strip
    same, other = 1, 3  # image 0 and 1 share strip 0; image 3 is in strip 1
    assert strip[0] == strip[same] and strip[0] != strip[other]
    rot = lambda i, j: S[6 * i:6 * i + 3, 6 * j:6 * j + 3]  # noqa: E731
    shared_only = eo.cov_shared[:3, :3]
    assert np.abs(rot(0, same) - shared_only).max() > 0.5 * np.radians(0.02) ** 2  # the bias couples them
    if model == "strip":
        np.testing.assert_allclose(rot(0, other), shared_only, atol=1e-20)
    else:  # random walk: correlated across strips too (sigma^2 + q^2 min(t))
        assert np.abs(rot(0, other) - shared_only).max() > 0.5 * np.radians(0.02) ** 2
