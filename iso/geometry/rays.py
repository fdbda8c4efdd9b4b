"""Rays in the local frame and their least-squares intersection, grouped by point and vectorised.

A ray is ``C + s d`` (centre C, unit direction d, s > 0). The point nearest to a group of rays in the least-squares
sense solves ``sum_i w_i (I - d_i d_i^T) (X - C_i) = 0``; :func:`ray_normal_equations` assembles that system for
every group at once (a bincount per entry, no Python loop per point), :func:`triangulate_rays` solves it and says
which points it cannot determine. The data start's weighted intersection (:mod:`iso.adjust.start`), the
initial tie points (:mod:`iso.adjust.init`) and the plausibility checks (:mod:`iso.project.plausibility`) all
intersect here; the intersection of check points with a covariance is :mod:`iso.georef.intersect`.
"""

from __future__ import annotations

import numpy as np

#: Smallest intersection angle (deg) that gives a point a usable depth.
MIN_RAY_ANGLE_DEG = 0.5


def ray_normal_equations(C: np.ndarray, d: np.ndarray, point: np.ndarray, n_points: int, weights=None):
    """-> (A (P, 3, 3), b (P, 3)): ``A = sum w (I - d d^T)``, ``b = sum w (I - d d^T) C`` over the rays of each point.

    ``C``, ``d`` (M, 3) centres and unit directions; ``point`` (M,) the group of each ray in ``0 .. n_points - 1``;
    ``weights`` (M,) or None (unit weights)."""
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    if weights is not None:
        P = P * np.asarray(weights, dtype=float)[:, None, None]
    Pc = np.einsum("nij,nj->ni", P, C)
    A = np.stack([np.bincount(point, weights=P[:, i, j], minlength=n_points)
                  for i in range(3) for j in range(3)], -1).reshape(n_points, 3, 3)
    b = np.stack([np.bincount(point, weights=Pc[:, i], minlength=n_points) for i in range(3)], -1)
    return A, b


def triangulate_rays(C_obs: np.ndarray, d_obs: np.ndarray, point: np.ndarray, n_points: int):
    """Least-squares intersection of rays ``C + s d`` grouped by ``point`` -> (X (P, 3), ok (P,) bool).

    ``ok`` is False where the rays are too close to parallel (smallest eigenvalue of ``sum (I - d d^T)`` below
    ``1 - cos(MIN_RAY_ANGLE_DEG)``, the value for two rays at that angle) or the point lies behind a ray.
    """
    A, b = ray_normal_equations(C_obs, d_obs, point, n_points)
    ok = np.linalg.eigvalsh(A)[:, 0] > 1.0 - np.cos(np.radians(MIN_RAY_ANGLE_DEG))
    X = np.zeros((n_points, 3))
    X[ok] = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
    ahead = np.einsum("ni,ni->n", X[point] - C_obs, d_obs) > 0
    behind = np.bincount(point, weights=~ahead, minlength=n_points) > 0
    return X, ok & ~behind
