"""The two-step lever arm of the direct method, and its combination with the mount's prior.

Per image ``l = R~_b^l^T (C_resection - X_gnss)`` (body axes), averaged by generalised least squares with the
resection centre covariance (its GCP part shared between images), the GNSS sigma and the INS attitude noise
through ``[l]x`` (:mod:`iso.direct.gls`). :func:`combine_with_prior` merges it with a surveyed value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.direct.gls import Whitener, gls, sandwich, stacked_covariance
from iso.geometry.rotations import skew


@dataclass(frozen=True)
class LeverArmEstimate:
    """The two-step lever arm (body axes, m), its covariance (m^2), residuals per image (m, body axes)."""

    lever_arm_m: np.ndarray
    cov_m2: np.ndarray
    residuals_m: np.ndarray
    sigma0: float
    dof: int


def lever_arm_two_step(R_b2l, C_l, X_gnss_l, cov_centre_l, cov_gnss_l, cov_ins_body, *, gain_gcp=None,
                       cov_gcp=None, ins_bias_gain=None, cov_ins_bias=None) -> LeverArmEstimate:
    """Lever arm ``l = R~_b^l^T (C - X_gnss)`` averaged over N images by generalised least squares (body axes).

    ``cov_centre_l`` (N, 3, 3): resection centre covariance (local axes, the marginal); ``cov_gnss_l`` (N, 3, 3);
    ``cov_ins_body`` (N, 3, 3) rad^2 (enters through ``[l]x``). Shared errors, as in :class:`iso.direct.RotationPairs`:
    ``gain_gcp`` (N, 3, q) / ``cov_gcp``, the centres' response to the GCP survey errors (taken out of
    ``cov_centre_l``), and the INS bias states ``ins_bias_gain`` / ``cov_ins_bias``.
    """
    R = np.asarray(R_b2l, dtype=float)
    Rt = np.swapaxes(R, -1, -2)
    y = np.einsum("nij,nj->ni", Rt, np.asarray(C_l, dtype=float) - np.asarray(X_gnss_l, dtype=float))
    n = len(y)
    K = skew(y.mean(0))  # R~^T d = Exp(-n) R^T d ~ l + [l]x n
    D = np.asarray(cov_centre_l, dtype=float)
    shared = []
    if gain_gcp is not None:
        D = D - sandwich(gain_gcp, cov_gcp)
        shared.append((Rt @ gain_gcp, cov_gcp))
    if ins_bias_gain is not None:
        shared.append((K @ ins_bias_gain, cov_ins_bias))
    C = Rt @ (D + np.asarray(cov_gnss_l, dtype=float)) @ R + K @ np.asarray(cov_ins_body) @ K.T
    whitener = Whitener(stacked_covariance(0.5 * (C + np.swapaxes(C, -1, -2)), shared), "per-image lever arms")
    dl, cov, _ = gls(-y.ravel(), np.tile(np.eye(3), (n, 1)), whitener, "lever-arm")
    res = y - dl
    chi2 = float(np.sum(whitener.white(res.ravel()) ** 2))
    dof = 3 * n - 3
    return LeverArmEstimate(dl, cov, res, float(np.sqrt(chi2 / max(dof, 1))), dof)


def combine_with_prior(x, cov, prior, sigma_prior):
    """The estimate ``x`` (covariance ``cov``) combined with an independent prior ``prior`` of ``sigma_prior``
    per axis (information-weighted mean); returns the combined value and covariance."""
    info_prior = np.eye(3) / float(sigma_prior) ** 2
    info = np.linalg.inv(cov)
    cov_out = np.linalg.inv(info + info_prior)
    return cov_out @ (info @ np.asarray(x, float) + info_prior @ np.asarray(prior, float)), 0.5 * (cov_out + cov_out.T)
