"""The paper's two-step direct method: resection per image, then the boresight from the INS and resection attitudes.

* :mod:`~iso.direct.resection` -- single-image resection from GCPs (OpenCV start, GTSAM refinement, covariance);
* :mod:`~iso.direct.calibration` -- :func:`calibrate_direct`: the paper's small-angle least squares and the
  rigorous SO(3) average, with honest covariances (GCP survey errors shared, the declared INS bias);
* :mod:`~iso.direct.gls` -- generalised least squares over stacked per-image vectors with shared errors;
* :mod:`~iso.direct.leverarm` -- the two-step lever arm and its combination with the mount's prior;
* :mod:`~iso.direct.insbias` -- the declared INS-bias model as a kernel between images (also used by georef).

May import: :mod:`iso.geometry`, :mod:`iso.project`, :mod:`iso.adjust.keys` (the resection's GTSAM keys),
:mod:`iso.errors`.
"""

from iso.direct.calibration import (ESTIMATORS, LEVER_ARM_MODES, P_PAPER, BoresightEstimate, DirectCalibration,
                                    RotationPairs, boresight_rigorous, boresight_small_angle, calibrate_direct,
                                    chordal_mean, paper_equations)
from iso.direct.insbias import ins_bias_nuisance

__all__ = ["ESTIMATORS", "LEVER_ARM_MODES", "P_PAPER", "BoresightEstimate", "DirectCalibration", "RotationPairs",
           "boresight_rigorous", "boresight_small_angle", "calibrate_direct", "chordal_mean", "ins_bias_nuisance",
           "paper_equations"]
