"""Single-image resection (iso/direct/resection.py): recovers simulated EO within its covariance, reports bad geometry.

The data come from tests/unit/direct_synthetic.py (OpenCV projection as the oracle, seeded generators).
"""

import gtsam
import numpy as np
import pytest

from iso.geometry.camera import Camera
from iso.errors import InputError, NumericalError
from iso.direct.resection import resect_block, resect_image
from iso.geometry.rotations import log_so3
from tests.unit.direct_synthetic import CAMERA, make_flight, project_cv2

#: Trials of the covariance consistency test, and the two-sided 95 % band of a chi-square mean for them.
N_TRIALS = 40
#: A finite-difference GCP shift (m): small for linearity (central differences), large against the LM tolerance.
GCP_SHIFT_M = 1e-2
#: Relative agreement of the gain with a central finite difference on exact data (nonlinear at third order only).
GAIN_RTOL = 1e-5


def _band(dim: int, n: int) -> tuple[float, float]:
    half = 1.96 * np.sqrt(2.0 * dim / n)
    return dim - half, dim + half


def _single_image(seed: int, camera: Camera = CAMERA, **kw):
    flight = make_flight(np.random.default_rng(seed), n_strips=1, images_per_strip=1, cross_strip=False,
                         camera=camera, **kw)
    uv, X, _, ids = flight.image_obs(0)
    return flight, uv, X, ids


def _resect(flight, uv, X, ids, **kw):
    return resect_image(flight.camera, uv, flight.sigma_px, X, flight.sigma_gcp_m, point_ids=ids, **kw)


def _errors(res, flight, i=0):
    """Pose error as the right perturbation from the estimate to the truth (Pose3 tangent, CV axes), rotation error
    in photo axes, centre error in l."""
    truth = gtsam.Pose3(gtsam.Rot3(flight.R_c2l_true[i] @ np.diag([1.0, -1.0, -1.0])), flight.C_true[i])
    xi = gtsam.Pose3.Logmap(res.pose3().between(truth))
    rot_photo = log_so3(res.R_c2l.T @ flight.R_c2l_true[i])
    return xi, rot_photo, flight.C_true[i] - res.C_l


def test_resection_recovers_eo_within_its_covariance():
    """Mean NEES over independent images (fresh pixel and survey noise each) in the 95 % band of chi2 means:
    6 for the pose, 3 for the rotation (photo axes) and 3 for the centre (local axes)."""
    nees = {"pose": [], "rot": [], "centre": []}
    for seed in range(N_TRIALS):
        flight, uv, X, ids = _single_image(seed)
        res = _resect(flight, uv, X, ids)
        xi, rot, dC = _errors(res, flight)
        nees["pose"].append(xi @ np.linalg.solve(res.cov_pose, xi))
        nees["rot"].append(rot @ np.linalg.solve(res.cov_rot_photo, rot))
        nees["centre"].append(dC @ np.linalg.solve(res.cov_centre_l, dC))
        assert res.dof == 2 * res.n_points - 6
        assert np.all(np.abs(res.residuals_px) < 6 * flight.sigma_px)
    for key, dim in (("pose", 6), ("rot", 3), ("centre", 3)):
        lo, hi = _band(dim, N_TRIALS)
        mean = float(np.mean(nees[key]))
        print(f"mean NEES {key}: {mean:.3f} (band {lo:.2f}..{hi:.2f})")
        assert lo < mean < hi, (key, mean)


def test_camera_with_k3_goes_through_ideal_pixels():
    cam = Camera("k3", 4000, 3000, 3500.0, 1999.5, 1499.5, k1=-0.08, k2=0.02, k3=0.01, p1=2e-4, p2=-1e-4)
    nees = []
    for seed in range(20):
        flight, uv, X, ids = _single_image(100 + seed, camera=cam)
        res = _resect(flight, uv, X, ids)
        xi = _errors(res, flight)[0]
        nees.append(xi @ np.linalg.solve(res.cov_pose, xi))
    lo, hi = _band(6, 20)
    assert lo < np.mean(nees) < hi


def test_gcp_gain_matches_a_finite_difference():
    """gain_rot_photo / gain_centre_l = Cov[pose, X_j] Sigma_j^-1 predicts how the estimate moves with GCP j.

    Exact data (zero residuals at the solution), where the Gauss-Newton gain is the exact derivative; with
    noisy pixels the second-order (residual x curvature) terms change it by ~1e-3 relative.
    """
    flight, _, X, ids = _single_image(7)
    uv = project_cv2(flight.camera, flight.R_c2l_true[0], flight.C_true[0], X)
    res = _resect(flight, uv, X, ids)
    for j in (0, len(ids) // 2):
        for axis in range(3):
            plus, minus = X.copy(), X.copy()
            plus[j, axis] += GCP_SHIFT_M
            minus[j, axis] -= GCP_SHIFT_M
            res_p, res_m = _resect(flight, uv, plus, ids), _resect(flight, uv, minus, ids)
            d_rot = log_so3(res_m.R_c2l.T @ res_p.R_c2l)
            d_centre = res_p.C_l - res_m.C_l
            pred_rot = res.gain_rot_photo[j][:, axis] * 2 * GCP_SHIFT_M
            pred_centre = res.gain_centre_l[j][:, axis] * 2 * GCP_SHIFT_M
            np.testing.assert_allclose(d_rot, pred_rot, atol=GAIN_RTOL * np.abs(pred_rot).max())
            np.testing.assert_allclose(d_centre, pred_centre, atol=GAIN_RTOL * np.abs(pred_centre).max())
    # the pixel-only part is what remains of the marginal: positive definite and smaller
    assert np.linalg.eigvalsh(res.cov_rot_photo_pixels)[0] > 0
    assert np.linalg.eigvalsh(res.cov_rot_photo - res.cov_rot_photo_pixels)[0] > -1e-18


def test_three_gcps_are_an_input_error():
    flight, uv, X, ids = _single_image(3)
    with pytest.raises(InputError, match="only 3 GCP"):
        _resect(flight, uv[:3], X[:3], ids[:3], image_id="I3")


def test_collinear_gcps_are_an_input_error():
    flight, _, _, _ = _single_image(4, hilly=False)
    line = np.column_stack([np.linspace(-50, 50, 8), 0.3 * np.linspace(-50, 50, 8), np.zeros(8)])
    uv = project_cv2(flight.camera, flight.R_c2l_true[0], flight.C_true[0], line)
    with pytest.raises(InputError, match="collinear"):
        resect_image(flight.camera, uv, 0.5, line, 0.02)


def test_clustered_gcps_are_a_numerical_error():
    """Five points within a metre at 150 m: the rotation is undetermined to degrees."""
    flight, _, _, _ = _single_image(5, hilly=False)
    rng = np.random.default_rng(0)
    cluster = np.column_stack([rng.uniform(-0.5, 0.5, 5), rng.uniform(-0.5, 0.5, 5), rng.uniform(0, 0.3, 5)])
    uv = project_cv2(flight.camera, flight.R_c2l_true[0], flight.C_true[0], cluster)
    with pytest.raises(NumericalError, match="geometry|failed"):
        resect_image(flight.camera, uv + rng.normal(0, 0.5, uv.shape), 0.5, cluster, 0.02)


def test_block_skips_images_with_reasons_and_ignores_check_points():
    flight = make_flight(np.random.default_rng(11), n_strips=2, images_per_strip=3, cross_strip=False)
    block = flight.to_block(drop={0: 3, 2: 0})
    res = resect_block(block)
    skipped = {s.image_id: s for s in res.skipped}
    assert set(skipped) == {"I000", "I002"}
    assert skipped["I000"].n_gcps == 3 and "only 3 GCP" in skipped["I000"].reason
    assert skipped["I002"].n_gcps == 0
    assert res.image_index.tolist() == [1, 3, 4, 5]
    # a tight rotation limit turns every image into a reported skip, never a silent drop
    res_tight = resect_block(block, max_sigma_rot_deg=1e-4)
    assert len(res_tight) == 0 and len(res_tight.skipped) == flight.n_images
    assert all("weak GCP geometry" in s.reason for s in res_tight.skipped if s.n_gcps >= 4)


def test_a_blunder_is_reported_not_used():
    flight, uv, X, ids = _single_image(8)
    bad = uv.copy()
    bad[2] += (25.0, -10.0)
    with pytest.raises(NumericalError, match=f"inconsistent GCP measurements: GCP {ids[2]}"):
        _resect(flight, bad, X, ids, image_id="I8")


def test_a_start_pose_is_used_and_gives_the_same_solution():
    flight, uv, X, ids = _single_image(9)
    free = _resect(flight, uv, X, ids)
    started = _resect(flight, uv, X, ids, start=(flight.R_c2l_true[0], flight.C_true[0] + 3.0))
    assert np.linalg.norm(log_so3(free.R_c2l.T @ started.R_c2l)) < 1e-9
    assert np.abs(free.C_l - started.C_l).max() < 1e-6
