"""Generalised least squares over stacked per-image vectors with errors shared between images.

N stacked m-vectors ``u_i + sum_k G_ik z_k``: an independent part per image (covariance C_i) and shared errors z_k
(GCP survey errors seen by several images, INS bias states) entering each image through a gain G_ik. Used by the
direct method's boresight (:mod:`iso.direct`) and lever arm (:mod:`iso.direct.leverarm`). Dense: O((Nm)^3), fine for
calibration flights of hundreds of images.
"""

from __future__ import annotations

import numpy as np

from iso.errors import NumericalError


def is_diagonal(cov: np.ndarray) -> bool:
    return np.count_nonzero(cov - np.diag(np.diag(cov))) == 0


def sandwich(G: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``G_i cov G_i^T`` for G (N, m, q): the per-image part of shared errors (fast for a diagonal cov)."""
    if is_diagonal(cov):
        return (G * np.diag(cov)) @ np.swapaxes(G, -1, -2)
    return G @ cov @ np.swapaxes(G, -1, -2)


def stacked_covariance(C: np.ndarray, shared) -> np.ndarray:
    """Covariance (Nm, Nm) of N stacked m-vectors ``u_i + sum_k G_ik z_k``: block-diagonal independent parts C
    (N, m, m) plus the shared errors ``shared = [(G (N, m, q), cov_z (q, q)), ...]`` (diagonal cov_z fast)."""
    n, m = C.shape[:2]
    S = np.zeros((n * m, n * m))
    for i in range(n):
        S[i * m:(i + 1) * m, i * m:(i + 1) * m] = C[i]
    for G, cov_z in shared:
        Gs = G.reshape(n * m, -1)
        if is_diagonal(cov_z):
            S += (Gs * np.diag(cov_z)) @ Gs.T
        else:
            S += Gs @ cov_z @ Gs.T
    return 0.5 * (S + S.T)


class Whitener:
    """Cholesky factor L of a stacked covariance, ``Sigma = L L^T``: ``white(x) = L^-1 x`` for vectors/matrices."""

    def __init__(self, S: np.ndarray, what: str = "per-image boresights"):
        try:
            self.L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            raise NumericalError(f"the covariance of the {what} is not positive definite") from None

    def white(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.solve(self.L, x)


def gls(r: np.ndarray, H: np.ndarray, whitener: "Whitener | None", what: str = "boresight"):
    """Gauss-Newton step of ``min |r + H dx|^2_{Sigma^-1}``: r (Nm,), H (Nm, p). Returns (dx, cov_x, chi2)."""
    rw, Hw = (r, H) if whitener is None else (whitener.white(r), whitener.white(H))
    N = Hw.T @ Hw
    try:
        cov = np.linalg.inv(N)
    except np.linalg.LinAlgError:
        raise NumericalError(f"the {what} normal equations are singular") from None
    return -cov @ (Hw.T @ rw), 0.5 * (cov + cov.T), float(rw @ rw)
