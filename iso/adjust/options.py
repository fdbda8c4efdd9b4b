"""Options of the integrated sensor orientation (ISO) adjustment: the stochastic model and the solver settings.

Defaults come from the project where it has a say (``[mount]``, ``[gnss_ins]``): a field left at None means "as
the project says". Everything is validated on construction (InputError naming the option).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from iso.project.block import BIAS_MODELS
from iso.errors import InputError

LEVER_ARM_MODES = ("auto", "estimate", "fixed")
ATTITUDE_NOISE_MODELS = ("axes", "euler")
ROBUST_KERNELS = ("huber", "cauchy")
#: How variance components are used: not at all, reported beside the declared sigmas, or applied.
SIGMA_ESTIMATION = (None, "report", "apply")
START_MODES = ("data", "prior")
GNSS_SHIFT_MODES = ("block", "strip")
#: Prior σ of the GNSS shifts when not given: a strip shift (m), a block offset (m, "unknown": a non-RTK datum or
#: antenna-height error reaches tens of metres), a drift (m/s).
DEFAULT_SHIFT_SIGMA_M = {"strip": 1.0, "block": 100.0}
DEFAULT_DRIFT_SIGMA_M_PER_S = 0.01


@dataclass(frozen=True)
class AdjustOptions:
    """How to adjust a block.

    * ``bias``: attitude-bias model 'none' | 'strip' (one state per strip, prior σ = attitude_bias_sigma_deg) |
      'random-walk' (knots in time, zero-order hold; prior on the first knot, walk σ = q sqrt(Δt) between
      knots); None: ``[gnss_ins].attitude_bias``. ``bias_knot_interval_s``: None = one knot per exposure time,
      else one knot per interval of that many seconds (images in it share the knot).
    * ``gnss_shift``: None (no GNSS shift), 'block' (one 3D offset of every GNSS position of the flight: a datum
      or antenna-height error; needs GCPs, which alone separate it from the ground) or 'strip' (one per strip);
      ``True`` means 'strip' (as before). Measured ``p~ = p + s + d (t - t0) + noise`` with ``t0`` the mean
      exposure time of the unit. Prior σ ``gnss_shift_sigma_m`` (None: 100 m for 'block', i.e. unknown; 1 m for
      'strip'); ``gnss_drift`` adds a linear drift ``d`` per unit with prior σ ``gnss_drift_sigma_m_per_s``.
    * ``lever_arm``: 'auto' (unknown with a prior of ``mount.lever_arm_sigma_m`` unless that is 0), 'estimate'
      (unknown; needs σ > 0), 'fixed' (the mount's value).
    * ``attitude_noise``: how the project's attitude σ map to the body-axes rotation error of the INS factor.
      'axes' (as docs/DESIGN.md and the direct method take them): roll/pitch/heading σ are those of body x/y/z; for
      'opk'/'pok' the angle σ are those of the camera axes each angle turns about, mapped by the mount.
      'euler': σ of the Euler angles themselves, propagated through the convention's Jacobian at each image.
    * ``self_calibration``: estimate focal length and principal point (prior σ ``calibration_sigma_px``); the
      distortion, skew and fy = fx are held by tight priors.
    * ``robust``: None, 'huber' or 'cauchy' on the projection factors, threshold ``robust_threshold_px``.
    * ``pose_sigmas``: also compute each image's pose covariance (costs a full marginal computation).
    * ``measurement_tests``: Baarda's test, redundancy numbers and reliability of every measurement
      (:mod:`iso.adjust.reliability`; least squares only, costs a covariance recovery over the whole Bayes tree).
    * ``snoop``: data snooping (:func:`iso.adjust.reliability.snoop`): adjust, test, remove the rejected image
      measurements by its rule, adjust again until none is rejected; every removal is listed in the result.
    * ``estimate_sigmas``: None; 'report' (one round of variance components from the final adjustment, shown
      beside the declared sigmas; free with ``snoop`` or ``measurement_tests``); 'apply' (iterated, and the result
      uses the estimated sigmas: :mod:`iso.adjust.variance`).
    * ``a_posteriori``: scale every covariance of the result by sigma0^2 (the a-posteriori covariances). Right when
      all the declared sigmas are off by one common factor; by default the covariances follow the declared sigmas
      and sigma0 is reported beside them.
    * Solver (:mod:`iso.adjust.solve`): ``max_iterations``; it stops when the error (half the chi²) still to be
      gained is below ``abs_tol`` or ``rel_tol`` times the error: as promised by the linear model before a step, or
      after a step, as its decrease extrapolated at the observed convergence rate (a remaining step below
      ``sqrt(2 abs_tol)`` standard deviations, 0.045 by default).
    * ``start``: where the solve starts. 'data' (default): the GNSS/INS and the a priori mount, then the image
      rotations, ground points and boresights made consistent with the image rays (:mod:`iso.adjust.start`), so
      that a boresight of degrees or a MEMS INS is no obstacle. 'prior': the GNSS/INS and the a priori mount as
      they are, tie points intersected from them.
    * ``quiet``: no progress on stderr.
    """

    bias: str | None = None
    bias_knot_interval_s: float | None = None
    gnss_shift: str | bool | None = None
    gnss_shift_sigma_m: float | None = None
    gnss_drift: bool = False
    gnss_drift_sigma_m_per_s: float = DEFAULT_DRIFT_SIGMA_M_PER_S
    lever_arm: str = "auto"
    attitude_noise: str = "axes"
    self_calibration: bool = False
    calibration_sigma_px: float = 100.0
    robust: str | None = None
    robust_threshold_px: float = 2.0
    pose_sigmas: bool = False
    measurement_tests: bool = False
    snoop: bool = False
    estimate_sigmas: str | None = None
    a_posteriori: bool = False
    max_iterations: int = 50
    rel_tol: float = 1e-9
    abs_tol: float = 1e-3
    start: str = "data"
    quiet: bool = False

    def __post_init__(self):
        if self.bias is not None and self.bias not in BIAS_MODELS:
            raise InputError(f"bias model must be one of {BIAS_MODELS}, got {self.bias!r}", column="bias")
        if self.lever_arm not in LEVER_ARM_MODES:
            raise InputError(f"lever_arm must be one of {LEVER_ARM_MODES}, got {self.lever_arm!r}",
                             column="lever_arm")
        if self.attitude_noise not in ATTITUDE_NOISE_MODELS:
            raise InputError(f"attitude_noise must be one of {ATTITUDE_NOISE_MODELS}, got {self.attitude_noise!r}",
                             column="attitude_noise")
        if self.estimate_sigmas not in SIGMA_ESTIMATION:
            raise InputError(f"estimate_sigmas must be one of {SIGMA_ESTIMATION}, got {self.estimate_sigmas!r}",
                             column="estimate_sigmas")
        if (self.snoop or self.estimate_sigmas) and self.robust is not None:
            raise InputError("data snooping and variance components are least-squares methods: they cannot be "
                             f"combined with a robust kernel ({self.robust!r}); drop --robust (snooping removes the "
                             "blunders a kernel would down-weight)", column="robust")
        if self.start not in START_MODES:
            raise InputError(f"start must be one of {START_MODES}, got {self.start!r}", column="start")
        if self.robust is not None and self.robust not in ROBUST_KERNELS:
            raise InputError(f"robust must be None or one of {ROBUST_KERNELS}, got {self.robust!r}", column="robust")
        if self.gnss_shift is True:
            object.__setattr__(self, "gnss_shift", "strip")
        elif self.gnss_shift is False:
            object.__setattr__(self, "gnss_shift", None)
        if self.gnss_shift is not None and self.gnss_shift not in GNSS_SHIFT_MODES:
            raise InputError(f"gnss_shift must be None or one of {GNSS_SHIFT_MODES}, got {self.gnss_shift!r}",
                             column="gnss_shift")
        if self.gnss_drift and self.gnss_shift is None:
            raise InputError("gnss_drift needs a gnss_shift ('block' or 'strip'): the drift is per shift unit",
                             column="gnss_drift")
        if self.gnss_shift_sigma_m is not None:
            _positive(self, "gnss_shift_sigma_m")
        for name in ("gnss_drift_sigma_m_per_s", "calibration_sigma_px", "robust_threshold_px", "rel_tol",
                     "abs_tol"):
            _positive(self, name)
        if self.bias_knot_interval_s is not None:
            _positive(self, "bias_knot_interval_s")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise InputError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}",
                             column="max_iterations")
        for name in ("gnss_drift", "self_calibration", "pose_sigmas", "a_posteriori", "quiet"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"{name} must be true or false, got {getattr(self, name)!r}", column=name)

    def with_(self, **changes) -> "AdjustOptions":
        """A copy with some options changed (validated again)."""
        return replace(self, **changes)

    def shift_sigma_m(self) -> float | None:
        """The prior σ of the GNSS shifts in force (None without shifts)."""
        if self.gnss_shift is None:
            return None
        return self.gnss_shift_sigma_m if self.gnss_shift_sigma_m is not None else \
            DEFAULT_SHIFT_SIGMA_M[self.gnss_shift]

    def bias_model(self, block) -> str:
        """The bias model in force for ``block``: this option, else the project's."""
        return self.bias if self.bias is not None else block.config.gnss_ins.attitude_bias

    def estimate_lever_arm(self, block, camera: int = 0) -> bool:
        """Whether the lever arm of ``camera`` is an unknown (InputError for 'estimate' with a zero prior σ)."""
        mount_of = getattr(block.config, "mount_of", None)
        sigma = (mount_of(camera) if mount_of is not None else block.config.mount).lever_arm_sigma_m
        if self.lever_arm == "estimate" and sigma <= 0:
            raise InputError("lever_arm 'estimate' needs mount.lever_arm_sigma_m > 0 (its prior σ)",
                             column="lever_arm")
        return self.lever_arm == "estimate" or (self.lever_arm == "auto" and sigma > 0)


def _positive(options, name: str) -> None:
    v = getattr(options, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a finite number > 0, got {v!r}", column=name)
