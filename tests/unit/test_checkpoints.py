"""Check-point measurement, errors in the output CRS axes, and the accuracy statistics."""

import csv
import dataclasses

import numpy as np
import pytest

from iso.georef.checkpoints import accuracy_stats, check_point_errors, measure_points
from iso.georef.dem import DemGrid
from iso.georef import georeference
from iso.project.results import Calibration, write_check_points_csv
from tests.unit.dg_synthetic import ground_height, make_dg_flight

#: Noise-free measurements must recover the true point to this (m).
EXACT_ATOL_M = 1e-5
#: Bilinear interpolation of the synthetic terrain on a 5 m grid is exact to about this (m).
DEM_INTERPOLATION_M = 0.01
NEES_SIGMAS = 3.5


def _calibration(boresight_deg, lever_arm_m, sigma_b_deg=0.005, sigma_l_m=0.01):
    return Calibration(method="truth", boresight_deg=boresight_deg, boresight_cov_deg2=sigma_b_deg**2 * np.eye(3),
                       lever_arm_m=lever_arm_m, lever_arm_cov_m2=sigma_l_m**2 * np.eye(3), sigma0=1.0, n_images=1,
                       converged=True)


def test_stats_by_hand():
    d = np.zeros((10, 3))
    d[:, 0] = np.arange(1, 11)  # radial errors 1..10 m
    d[:, 2] = -np.arange(1, 11) / 10.0
    s = accuracy_stats(d)
    assert s["n"] == 10
    assert s["rmse_m"][0] == pytest.approx(np.sqrt(np.mean(np.arange(1, 11) ** 2)))
    assert s["rmse_m"][1] == 0.0
    assert s["ce90_m"] == pytest.approx(9.1)  # linear interpolation between the 9th and 10th of 10
    assert s["le90_m"] == pytest.approx(0.91)
    assert s["ce90_normal_m"] == pytest.approx(2.1460 * s["rmse_m"][0] / np.sqrt(2))
    assert s["le90_normal_m"] == pytest.approx(1.6449 * s["rmse_m"][2])
    assert s["mean_m"][2] == pytest.approx(-0.55)
    assert accuracy_stats(np.zeros((0, 3)))["rmse_m"] is None


def test_noise_free_points_are_recovered():
    flight = make_dg_flight(np.random.default_rng(21), noise=False)
    blk = flight.block
    eo = georeference(blk, _calibration(flight.boresight_deg, flight.lever_arm_m))
    meas = measure_points(blk, eo)
    n_check = int(blk.points.mask("check").sum())
    assert len(meas) + len(meas.skipped) == n_check
    assert len(meas) >= n_check - 1 and np.all(meas.n_rays >= 2)
    truth = {p: x for p, x in zip(blk.points.ids, flight.point_true_l)}
    np.testing.assert_allclose(meas.xyz_l, [truth[p] for p in meas.ids], atol=EXACT_ATOL_M)
    err = check_point_errors(blk, meas, "truth")
    assert err.stats["rmse_3d_m"] < EXACT_ATOL_M


def test_errors_are_in_grid_axes():
    """A measured point moved 1 m along grid north shows d_north = 1 (not rotated by the 0.41 deg convergence)."""
    flight = make_dg_flight(np.random.default_rng(22), noise=False, n_check=3)
    blk = flight.block
    meas = measure_points(blk, georeference(blk, _calibration(flight.boresight_deg, flight.lever_arm_m)))
    crs = blk.config.report_crs
    surveyed = blk.points.xyz_crs[[list(blk.points.ids).index(p) for p in meas.ids]]
    moved_l = blk.frame.local_from_crs(crs, surveyed + np.array([0.0, 1.0, 0.0]))
    err = check_point_errors(blk, dataclasses.replace(meas, xyz_l=moved_l), "x")
    np.testing.assert_allclose(err.d_m, np.tile([0.0, 1.0, 0.0], (len(meas), 1)), atol=1e-3)


def test_covariance_is_honest_over_flights():
    """Noisy flights (INS, GNSS, pixels, survey), the true calibration with its sigma: NEES mean near 3."""
    values = []
    for seed in range(8):
        flight = make_dg_flight(np.random.default_rng(100 + seed), noise=True, n_check=15)
        blk = flight.block
        eo = georeference(blk, _calibration(flight.boresight_deg, flight.lever_arm_m, sigma_b_deg=0.0,
                                            sigma_l_m=0.0))
        values.append(check_point_errors(blk, measure_points(blk, eo), "truth").nees)
    values = np.concatenate(values)
    assert abs(values.mean() - 3.0) < NEES_SIGMAS * np.sqrt(6.0 / len(values)), (values.mean(), len(values))


def test_wrong_boresight_is_visible_on_check_points():
    flight = make_dg_flight(np.random.default_rng(23), noise=True)
    blk = flight.block
    good = check_point_errors(blk, measure_points(blk, georeference(blk, _calibration(flight.boresight_deg,
                                                                                      flight.lever_arm_m))), "good")
    raw = check_point_errors(blk, measure_points(blk, georeference(blk, _calibration((0, 0, 0), (0, 0, 0)))), "raw")
    # 0.6 deg at 1000 m is about 10 m on the ground
    assert raw.stats["rmse_horizontal_m"] > 5.0
    assert good.stats["rmse_horizontal_m"] < 0.5


def test_single_ray_points_need_terrain(tmp_path):
    flight = make_dg_flight(np.random.default_rng(24), noise=False, n_check=6)
    blk = flight.block
    obs = blk.observations
    target = "C00"
    rows = np.flatnonzero(obs.point_id == target)
    keep = np.ones(len(obs), dtype=bool)
    keep[rows[1:]] = False  # C00 is left in one image
    obs1 = dataclasses.replace(obs, image_index=obs.image_index[keep], point_id=obs.point_id[keep],
                               uv_px=obs.uv_px[keep], sigma_px=obs.sigma_px[keep])
    blk1 = dataclasses.replace(blk, observations=obs1)
    eo = georeference(blk1, _calibration(flight.boresight_deg, flight.lever_arm_m))
    meas = measure_points(blk1, eo)
    assert target not in meas.ids and dict(meas.skipped)[target].startswith("seen by one image only")
    x = np.arange(-2000.0, 2000.0, 5.0)
    dem = DemGrid(x[0], x[0], 5.0, 5.0, ground_height(x[None, :], x[:, None]), sigma_height_m=0.5)
    meas = measure_points(blk1, eo, terrain=dem)
    k = list(meas.ids).index(target)
    assert meas.how[k] == "terrain" and meas.n_rays[k] == 1
    truth = flight.point_true_l[list(blk.points.ids).index(target)]
    assert np.linalg.norm(meas.xyz_l[k] - truth) < DEM_INTERPOLATION_M
    assert np.sqrt(meas.cov_l[k][2, 2]) >= 0.5 * 0.9  # the height sigma of the DEM carries through
    err = check_point_errors(blk1, meas, "truth")
    path = write_check_points_csv(tmp_path / "check_points.csv", err.rows())
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["how"] for r in rows} == {"multi-ray", "terrain"}
    assert len(rows) == len(meas)


def test_eo_must_match_the_block():
    flight = make_dg_flight(np.random.default_rng(25), noise=False, n_check=2)
    other = make_dg_flight(np.random.default_rng(26), noise=False, n_check=2, images_per_strip=4)
    eo = georeference(other.block, _calibration(other.boresight_deg, other.lever_arm_m))
    with pytest.raises(Exception, match="does not belong"):
        measure_points(flight.block, eo)
