"""Integrated sensor orientation (ISO): the one-step GTSAM factor-graph adjustment of a block (docs/DESIGN.md).

* :func:`adjust_block` -- adjust any flight, with or without GCPs, optionally with a known calibration as prior;
* :func:`adjust_checked` -- the same with data snooping and variance components when the options ask for them;
* :func:`calibrate_iso` -- the one-step boresight (and lever-arm) calibration of a calibration flight;
* :class:`AdjustOptions` -- bias model, GNSS shifts, lever arm, self-calibration, robust kernel, solver;
* :class:`AdjustmentResult` -- poses, points, boresight/lever arm with covariances, bias states, residuals,
  sigma0, correlations, trace and timing.

Modules: ``layout`` (what enters and how it is numbered), ``values`` (the one Block <-> gtsam.Values boundary),
``graph`` (factors by kind), ``init`` (initial values without truth), ``solve`` (LM keeping the final
factorisation), ``marginals``, ``residuals``, ``result``, ``export`` (EO in the output CRS), ``pipeline``.
"""

from iso.adjust.options import AdjustOptions
from iso.adjust.pipeline import adjust_block, adjust_checked, calibrate_iso
from iso.adjust.result import AdjustmentResult, BiasEstimate, MountEstimate

__all__ = ["AdjustOptions", "AdjustmentResult", "BiasEstimate", "MountEstimate", "adjust_block", "adjust_checked",
           "calibrate_iso"]
