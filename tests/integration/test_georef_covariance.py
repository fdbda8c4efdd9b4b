"""The check-point covariance of direct georeferencing, end to end on simulated production flights.

The anshun preset's production flights (INS white noise plus the declared random-walk bias, GNSS noise, image and
survey noise), georeferenced with three calibrations -- the truth (no calibration error), the direct method's and
the ISO calibration's (their covariances enter as errors shared by every image) -- and their check points measured
by multi-ray intersection. Each point's NEES ``d^T (cov_measured + cov_survey)^-1 d`` must average 3.

The check points of one flight share its INS bias and its calibration error, so they are not independent: the
band is taken from the spread of the per-flight means (a t-like band), not from chi2(3) over all points.
"""

import numpy as np
import pytest

from iso.compare import TruthRecord, compare_methods
from iso.simulate import preset, simulate

#: Production flights simulated (about 1 s each).
SEEDS = range(1, 16)
#: The mean over flights may sit this many standard errors of the per-flight means from 3 (two-sided ~99%).
NEES_STANDARD_ERRORS = 3.0
#: ... and lie in this range whatever the scatter: sigmas 22% too large give 2.0, 13% too small give 4.0.
NEES_MEAN_RANGE = (2.0, 4.0)


@pytest.fixture(scope="module")
def nees_per_flight():
    settings = preset("anshun")
    out = {"truth": [], "direct": [], "iso": []}
    for seed in SEEDS:
        cal, prod = simulate(settings, seed), simulate(settings, seed, production=True)
        comp = compare_methods(cal.block, prod.block, calibration_truth=TruthRecord.from_simulation(cal),
                               production_truth=TruthRecord.from_simulation(prod), methods=tuple(out), quiet=True)
        for name in out:
            out[name].append(float(np.mean(comp.method(name).errors.nees)))
    return {name: np.array(v) for name, v in out.items()}


@pytest.mark.parametrize("method", ["truth", "direct", "iso"])
def test_check_point_nees_averages_three_over_flights(nees_per_flight, method):
    means = nees_per_flight[method]
    se = means.std(ddof=1) / np.sqrt(len(means))
    print(f"{method}: mean check-point NEES {means.mean():.2f} over {len(means)} flights (standard error {se:.2f}; "
          f"per flight {means.min():.2f}..{means.max():.2f})")
    assert abs(means.mean() - 3.0) < NEES_STANDARD_ERRORS * se
    assert NEES_MEAN_RANGE[0] < means.mean() < NEES_MEAN_RANGE[1]
