"""The two-step lever arm and its combination with the mount's prior (iso/direct/leverarm.py): covariances checked
against Monte Carlo draws of the error model they assume."""

import numpy as np

from iso.geometry.rotations import attitude_cov_body
from iso.direct.leverarm import combine_with_prior, lever_arm_two_step
from iso.geometry.rotations import R_C2B_NADIR, T_NED_ENU, exp_so3, rot_from_rph_deg
from tests.unit.test_direct import N_PAIR_SEEDS, SIGMA_GCP_M, SIGMA_INS_DEG, chi2_mean_band


def test_lever_arm_covariance_is_honest():
    lo, hi = chi2_mean_band(3, N_PAIR_SEEDS)
    vals = []
    lever = np.array([0.12, -0.05, -0.25])
    for seed in range(N_PAIR_SEEDS):
        rng = np.random.default_rng(500 + seed)
        n, k = 20, 10
        rph = np.column_stack([rng.normal(0, 2, n), rng.normal(0, 2, n), rng.uniform(-180, 180, n)])
        R_b2l = T_NED_ENU @ rot_from_rph_deg(*rph.T)
        X_A = rng.normal(0, 100, (n, 3))
        Lc = rng.normal(size=(n, 3, 3)) * 0.03
        D = Lc @ np.swapaxes(Lc, -1, -2) + 1e-4 * np.eye(3)
        G = np.zeros((n, 3, 3 * k))
        for i in range(n):
            for j in rng.choice(k, 4, replace=False):
                G[i, :, 3 * j:3 * j + 3] = rng.normal(size=(3, 3)) * 0.3
        cov_gcp = np.diag(np.tile(SIGMA_GCP_M**2, k))
        dX = rng.normal(size=3 * k) * np.sqrt(np.diag(cov_gcp))
        C_hat = X_A + R_b2l @ lever + np.einsum("nij,nj->ni", np.linalg.cholesky(D), rng.normal(size=(n, 3))) + G @ dX
        sig_gnss = np.array([0.03, 0.03, 0.05])
        X_meas = X_A + rng.normal(size=(n, 3)) * sig_gnss
        R_b2l_ins = R_b2l @ exp_so3(np.radians(rng.normal(size=(n, 3)) * SIGMA_INS_DEG))
        cov_ins = attitude_cov_body("rph-ned", np.tile(SIGMA_INS_DEG, (n, 1)), R_C2B_NADIR)
        est = lever_arm_two_step(R_b2l_ins, C_hat, X_meas,
                                 D + G @ cov_gcp @ np.swapaxes(G, -1, -2), np.tile(np.diag(sig_gnss**2), (n, 1, 1)),
                                 cov_ins, gain_gcp=G, cov_gcp=cov_gcp)
        d = est.lever_arm_m - lever
        vals.append(d @ np.linalg.solve(est.cov_m2, d))
    assert lo < np.mean(vals) < hi, np.mean(vals)


def test_lever_arm_combined_with_the_mount_prior_is_honest_and_keeps_a_surveyed_lever_arm():
    """'auto': the two-step estimate and the mount's prior, both honest, give an honest combination (NEES over
    200 draws in the chi2(3) band) that is tighter than either; a 1 cm prior beside a 30 cm estimate stays within
    1 mm of the prior, a 100 m prior beside it within 1 mm of the estimate."""
    lo, hi = chi2_mean_band(3, N_PAIR_SEEDS)
    rng = np.random.default_rng(77)
    vals = []
    for _ in range(N_PAIR_SEEDS):
        L = rng.normal(size=(3, 3)) * 0.2
        cov = L @ L.T + 0.01 * np.eye(3)
        sigma_prior = rng.uniform(0.05, 0.5)
        truth = rng.normal(size=3)
        prior = truth + rng.normal(size=3) * sigma_prior
        est = truth + np.linalg.cholesky(cov) @ rng.normal(size=3)
        x, c = combine_with_prior(est, cov, prior, sigma_prior)
        assert np.all(np.linalg.eigvalsh(cov - c) > -1e-12) and np.all(np.diag(c) < sigma_prior ** 2)
        vals.append((x - truth) @ np.linalg.solve(c, x - truth))
    assert lo < np.mean(vals) < hi, np.mean(vals)
    est, cov, prior = np.array([0.5, -0.2, 0.9]), 0.09 * np.eye(3), np.array([0.2, 0.0, 0.5])
    assert np.allclose(combine_with_prior(est, cov, prior, 0.01)[0], prior, atol=1e-3)
    assert np.allclose(combine_with_prior(est, cov, prior, 100.0)[0], est, atol=1e-3)
