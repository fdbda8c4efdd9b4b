"""The declared INS attitude-bias model (FORMAT.md ``[gnss_ins].attitude_bias``) as a covariance between images.

One definition serves every method that propagates it: the direct method (:func:`iso.direct.ins_bias_nuisance`,
shared states of its least squares) and direct georeferencing (:class:`iso.georef.AttitudeBias`, the kernel
between the images of a flight). Per body axis, in rad^2:

* 'strip': ``sigma^2`` between two images of the same strip, 0 across strips (an offset redrawn per strip);
* 'random-walk': ``sigma^2 + q^2 (min(t_i, t_j) - t0)`` (start spread sigma at ``t0``, then a walk of q);
* 'none': no bias.

The ISO adjustment models the same declaration as states in its factor graph (:mod:`iso.factors_ins`).
"""

from __future__ import annotations

import numpy as np

from iso.block import BIAS_MODELS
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
