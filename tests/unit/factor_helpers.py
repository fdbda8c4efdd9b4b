"""Test support (not in the package): single factors and an analytic oracle the tests build small graphs from.

The package builds its graph in :mod:`iso.adjust.graph` from a block's layout; these make one factor at a time
from plain values, so a test can set up exactly the graph it needs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from iso.adjust.factors import _vec3, diagonal_noise, sigmas3
from iso.adjust.keys import boresight_key, lever_arm_key
from iso.geometry.rotations import F_CV_PHOTO, boresight_from_paper_deg


def boresight_cv_from_paper_deg(ax_deg: float, ay_deg: float, az_deg: float) -> np.ndarray:
    """The paper's boresight angles -> B in CV camera axes, ``F B_paper F`` (exact), the value of a boresight key.

    Its rotation vector is ``F Log(B_paper)``, to first order (ax, ay, -az) in radians (CONVENTIONS.md §2f).
    """
    return F_CV_PHOTO @ boresight_from_paper_deg(ax_deg, ay_deg, az_deg) @ F_CV_PHOTO


def boresight_prior(camera: int, boresight_paper_deg, sigma_deg):
    """Prior on the boresight of ``camera``: ``PriorFactorRot3`` at ``F B_paper F`` (CV camera axes).

    ``boresight_paper_deg``: (ax, ay, az) in the paper's convention; ``sigma_deg``: one σ or 3, per paper angle.
    GTSAM measures the prior's error as ``Log(B_prior^T B)`` in CV camera axes, whose components are to first
    order (dax, day, -daz): the paper angles' σ apply to them one for one.
    """
    import gtsam

    ax, ay, az = _vec3(boresight_paper_deg, "boresight_paper_deg")
    prior = gtsam.Rot3(boresight_cv_from_paper_deg(ax, ay, az))
    sigmas = np.radians(sigmas3(sigma_deg, "boresight sigma_deg"))
    return gtsam.PriorFactorRot3(boresight_key(camera), prior, diagonal_noise(sigmas))


def lever_arm_prior(camera: int, lever_arm_m, sigma_m):
    """Prior on the lever arm of ``camera`` (body FRD axes, m: camera centre minus GNSS/INS reference point)."""
    import gtsam

    return gtsam.PriorFactorPoint3(lever_arm_key(camera), _vec3(lever_arm_m, "lever_arm_m"),
                                   diagonal_noise(sigmas3(sigma_m, "lever arm sigma_m")))


def add_all(graph, factors: Sequence) -> None:
    """Add factors (single factors or whole graphs) to ``graph``."""
    import gtsam

    for f in factors:
        if isinstance(f, gtsam.NonlinearFactorGraph):
            graph.push_back(f)
        else:
            graph.add(f)


def attitude_cov_body_rad2(sigma_rph_deg, roll_deg: float, pitch_deg: float) -> np.ndarray:
    """INS σ of (roll, pitch, heading), degrees -> covariance (rad²) of the body-axes attitude error at (r, p).

    Exact first-order propagation through the Euler kinematic matrix E (module docstring): ``E diag(σ²) E^T``.
    """
    s = np.radians(sigmas3(sigma_rph_deg, "attitude sigma_rph_deg"))
    r, p = np.radians(roll_deg), np.radians(pitch_deg)
    E = np.array([[1.0, 0.0, -np.sin(p)],
                  [0.0, np.cos(r), np.sin(r) * np.cos(p)],
                  [0.0, -np.sin(r), np.cos(r) * np.cos(p)]])
    return E @ np.diag(s**2) @ E.T
