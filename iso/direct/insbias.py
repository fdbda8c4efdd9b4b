"""The declared INS attitude-bias model (FORMAT.md ``[gnss_ins].attitude_bias``) as a covariance between images.

One definition serves every method that propagates it: the direct method (:func:`ins_bias_nuisance`, shared
states of its least squares) and direct georeferencing (:class:`iso.georef.AttitudeBias`, the kernel
between the images of a flight). Per body axis, in rad^2:

* 'strip': ``sigma^2`` between two images of the same strip, 0 across strips (an offset redrawn per strip);
* 'random-walk': ``sigma^2 + q^2 (min(t_i, t_j) - t0)`` (start spread sigma at ``t0``, then a walk of q);
* 'none': no bias.

The ISO adjustment models the same declaration as states in its factor graph (:mod:`iso.adjust.factors_ins`).
"""

from __future__ import annotations

import numpy as np

from iso.project.block import BIAS_MODELS
from iso.errors import InputError


def bias_kernel(model: str, sigma_rad: float, walk_rad_per_sqrt_s: float, time_s, strip, t0_s: float) -> np.ndarray:
    """(k, k) per-axis covariance (rad^2) of the bias between k images with exposure times ``time_s`` (s) and
    strip labels ``strip``; ``t0_s`` is the start of the walk (the flight's first exposure)."""
    time_s = np.asarray(time_s, dtype=float)
    if model == "none":
        return np.zeros((len(time_s), len(time_s)))
    if model == "strip":
        s = np.asarray(strip).astype(str)
        return float(sigma_rad) ** 2 * (s[:, None] == s[None, :])
    if model == "random-walk":
        if np.any(time_s < t0_s):
            raise InputError(f"an exposure time precedes the start of the bias walk ({float(np.min(time_s))} s < "
                             f"{t0_s} s)")
        return float(sigma_rad) ** 2 + float(walk_rad_per_sqrt_s) ** 2 * (np.minimum.outer(time_s, time_s) - t0_s)
    raise InputError(f"unknown attitude bias model {model!r} (expected one of {BIAS_MODELS})")


def ins_bias_nuisance(model: str, sigma_deg: float, walk_deg_per_sqrt_s: float, time_s, strip, t0_s: float):
    """The declared INS attitude-bias model (FORMAT.md ``[gnss_ins]``) as shared states: ``(gain (N, 3, s), cov
    (s, s))`` in body axes, rad, or ``(None, None)`` for 'none'.

    'strip': one offset per strip, ``N(0, sigma^2)`` per axis. 'random-walk': one state per image with
    ``Cov(b_i, b_j) = sigma^2 + q^2 (min(t_i, t_j) - t0)`` per axis (start spread sigma at t0, q the walk).
    """
    time_s = np.asarray(time_s, dtype=float)
    n = len(time_s)
    s_rad, q_rad = np.radians(sigma_deg), np.radians(walk_deg_per_sqrt_s)
    if model == "none" or (s_rad == 0.0 and q_rad == 0.0):
        return None, None
    if model == "strip":  # one state per strip rather than per image: the same kernel, fewer states
        names, which = np.unique(np.asarray(strip).astype(str), return_inverse=True)
        cov_t = bias_kernel("strip", s_rad, q_rad, np.zeros(len(names)), names, 0.0)
    else:
        which = np.arange(n)
        cov_t = bias_kernel(model, s_rad, q_rad, time_s, strip, t0_s)
    gain = np.zeros((n, 3, 3 * len(cov_t)))
    for i, k in enumerate(which):
        gain[i, :, 3 * k:3 * k + 3] = np.eye(3)
    return gain, np.kron(cov_t, np.eye(3))
