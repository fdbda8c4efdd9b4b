"""The ISO calibration converges on flights unlike the presets, and its boresight covariance stays honest (issue 10).

Flights from :mod:`tests.integration.hard_flights`: a priori boresight 0 (σ 3 deg) against true boresights of up to
2.5 deg per axis, headings and sites drawn, a lever arm up to 0.5 m off, per-strip INS drift or a random walk, INS
errors drawn on the roll/pitch/heading angles; navigation-grade and MEMS (0.5-1 deg white noise) INS; a 10 m GNSS
height offset estimated as a block shift; a five-camera oblique rig; 1 % blunders of 5-50 px under robust kernels.
Three seeds per case run by default, twenty in the slow suite (``-m slow``), where the mean NEES must lie in the
chi²(3) band of that many draws.
"""

from __future__ import annotations

import numpy as np
import pytest

from iso.adjust import AdjustOptions, calibrate_iso
from iso.simulate import preset, simulate

from tests.integration.hard_flights import hard_flight

#: The issue's bound on the iterations of one solve.
MAX_ITERATIONS = 25
#: chi²(3) 99.9% quantile: a single boresight NEES above it is a failure of the covariance.
CHI2_3_999 = 16.27
#: Estimates within this many of their own σ (per component).
K_SIGMA = 3.0
QUIET = AdjustOptions(quiet=True)
DEFAULT_SEEDS = (0, 1, 2)
SLOW_SEEDS = tuple(range(20))


def chi2_3_mean_band(n: int) -> tuple[float, float]:
    """95% band of the mean of n chi²(3) draws (normal approximation: 3 ± 1.96 sqrt(6 / n))."""
    half = 1.96 * np.sqrt(6.0 / n)
    return 3.0 - half, 3.0 + half


def _nees(error, cov) -> float:
    return float(error @ np.linalg.solve(cov, error))


def _calibrate(settings, flight, options=QUIET):
    r = calibrate_iso(flight.block, options)
    assert r.converged and len(r.trace.iterations) <= MAX_ITERATIONS, r.trace.reason
    e = r.boresight_deg - np.asarray(settings.mount.boresight_deg)
    return r, e, _nees(e, r.boresight_cov_deg2)


def _check_flights(seeds, grade, drift, extra=(), options=QUIET):
    nees = []
    for seed in seeds:
        settings, flight = hard_flight(seed, grade, drift, extra)
        r, e, n = _calibrate(settings, flight, options)
        assert n < CHI2_3_999, (seed, e, r.sigma_boresight_deg)
        nees.append(n)
    return np.array(nees)


@pytest.mark.parametrize("grade, drift", [("navigation", "strip"), ("mems", "strip")])
def test_converges_from_a_zero_a_priori_boresight(grade, drift):
    _check_flights(DEFAULT_SEEDS, grade, drift)


@pytest.mark.slow
@pytest.mark.parametrize("grade, drift", [("navigation", "strip"), ("navigation", "walk"), ("mems", "strip"),
                                          ("mems", "walk")])
def test_converges_and_nees_in_band_over_20_flights(grade, drift):
    nees = _check_flights(SLOW_SEEDS, grade, drift)
    lo, hi = chi2_3_mean_band(len(nees))
    assert lo < nees.mean() < hi, nees


def _block_offset(seeds, grade, within_3_sigma: bool = True):
    """Per flight (boresight NEES, GNSS shift NEES) with a 10 m height offset estimated as a block shift."""
    out = []
    for seed in seeds:
        settings, flight = hard_flight(seed, grade, "strip", ["gnss.offset_m=[0,0,10]"])
        r, e, n = _calibrate(settings, flight, QUIET.with_(gnss_shift="block"))
        shift = r.gnss_shifts
        assert shift.mode == "block" and shift.names.tolist() == ["block"]
        # the simulated offset is east/north/up at each antenna; the estimate is in the local ENU frame at the
        # project origin: over a few km the two differ by well under a millimetre per metre
        err = shift.offset_m[0] - np.array([0.0, 0.0, 10.0])
        if within_3_sigma:
            assert np.all(np.abs(err) <= K_SIGMA * shift.sigma_m[0]), (seed, err, shift.sigma_m)
        n_shift = _nees(err, shift.cov_m2[0])
        assert n < CHI2_3_999 and n_shift < CHI2_3_999, (seed, e, err)
        out.append((n, n_shift))
    return np.array(out)


@pytest.mark.parametrize("grade, seeds", [("navigation", DEFAULT_SEEDS), ("mems", DEFAULT_SEEDS[:1])])
def test_a_10_m_gnss_height_offset_is_estimated_as_a_block_shift(grade, seeds):
    _block_offset(seeds, grade)


@pytest.mark.slow
@pytest.mark.parametrize("grade", ["navigation", "mems"])
def test_block_shift_over_20_flights(grade):
    """Boresight and shift NEES over 20 flights, each mean in the chi²(3) band (over 60 components one beyond 3
    sigma is an ordinary draw: the single-flight tests above check each component)."""
    nees = _block_offset(SLOW_SEEDS, grade, within_3_sigma=False)
    lo, hi = chi2_3_mean_band(len(nees))
    assert np.all((lo < nees.mean(axis=0)) & (nees.mean(axis=0) < hi)), nees.mean(axis=0)


@pytest.mark.parametrize("lever_arm_sigma_m", [0.3, 0.01])
def test_without_the_shift_the_gnss_offset_is_named(lever_arm_sigma_m):
    """With a loose lever-arm prior the lever arm absorbs the offset (the two look alike in level flight), with a
    tight one the GNSS residuals show it: either way the warning names --gnss-shift block."""
    settings, flight = hard_flight(0, "navigation", "strip", ["gnss.offset_m=[0,0,10]",
                                                             f"mount.lever_arm_sigma_m={lever_arm_sigma_m}"])
    r = calibrate_iso(flight.block, QUIET)
    assert any("--gnss-shift block" in w for w in r.warnings), r.warnings


def test_a_clean_flight_gets_no_gnss_warning():
    settings, flight = hard_flight(1, "navigation", "strip")
    warnings = calibrate_iso(flight.block, QUIET).warnings
    # the strip bias with its declared prior and the boresight may be named as weakly separated (a body-axes INS
    # offset is a boresight); nothing about the GNSS or the priors
    assert [w for w in warnings if not w.startswith("weak geometry:")] == []


def _rig(seed: int, within_3_sigma: bool = True):
    settings = preset("oblique-rig")
    flight = simulate(settings, seed)
    r = calibrate_iso(flight.block, QUIET)
    assert r.converged and len(r.trace.iterations) <= MAX_ITERATIONS
    assert r.residuals["attitude"].n == flight.block.images.n_exposures  # one INS record counts once
    nees = []
    for truth in flight.truth.cameras:
        m = r.mount(truth.name)
        e = m.boresight_deg - np.asarray(truth.boresight_deg)
        if within_3_sigma:
            assert np.all(np.abs(e) <= K_SIGMA * m.sigma_boresight_deg), (truth.name, e, m.sigma_boresight_deg)
        nees.append(_nees(e, m.boresight_cov_deg2))
    return np.array(nees)


def test_a_five_camera_oblique_rig_returns_each_boresight_within_3_sigma():
    nees = _rig(1)
    assert np.all(nees < CHI2_3_999)


@pytest.mark.slow
def test_rig_nees_over_20_flights():
    """The cameras of a rig share the INS bias of each flight, so the five NEES of one flight are correlated: the
    band is that of the 20 independent flights' mean NEES (over the cameras). (Each component within 3 sigma is
    the single flight's test above: over 300 components one beyond 3 sigma is an ordinary draw.)"""
    per_flight = np.array([_rig(seed, within_3_sigma=False).mean() for seed in SLOW_SEEDS])
    assert np.all(per_flight < CHI2_3_999)
    lo, hi = chi2_3_mean_band(len(per_flight))
    assert lo < per_flight.mean() < hi, per_flight


@pytest.mark.parametrize("kernel", ["huber", "cauchy"])
def test_robust_kernels_converge_on_one_percent_blunders(kernel):
    settings, flight = hard_flight(2, "navigation", "strip",
                                   ["observations.blunder_fraction=0.01", "observations.blunder_min_px=5",
                                    "observations.blunder_max_px=50"])
    r, e, n = _calibrate(settings, flight, QUIET.with_(robust=kernel))
    assert n < CHI2_3_999, e
    assert 0.8 < r.sigma0 < 2.5  # the robust cost's sigma0: the down-weighted blunders barely count


def test_tight_attitude_priors_against_degrees_of_boresight_do_not_freeze_the_solve():
    """Without the data start (start='prior'): INS attitudes declared to 0.004 deg against a 2.5 deg boresight the
    a priori value does not know. Marquardt-scaled damping keeps the solve moving; it converges to the same optimum
    as from the data start."""
    settings, flight = hard_flight(3, "navigation", "strip", ["ins.sigma_deg=[0.004,0.004,0.004]"])
    assert np.abs(np.asarray(settings.mount.boresight_deg)).max() > 2.0
    r_prior, e_prior, n_prior = _calibrate(settings, flight, QUIET.with_(start="prior"))
    r_data, e_data, _ = _calibrate(settings, flight, QUIET)
    assert n_prior < CHI2_3_999
    assert np.abs(e_prior - e_data).max() < 0.01 * r_data.sigma_boresight_deg.min()  # the same minimum
