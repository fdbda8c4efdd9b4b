"""Data snooping and variance components on simulated calibration flights (iso.simulate), the "Done when" of
issue 12 parts 1 and 2:

* with 1 % blunders of 5-50 px, snooping removes (or leaves out, a tie point whose other measurement went) at least
  95 % of the blunders of the measurements that enter the adjustment, loses less than 0.5 % of the good ones, and
  the boresight NEES is back within chi2(3);
* with the declared sigma of one group 2x too small, the iterated variance components find the factor 2 and leave
  the other groups at 1, and the boresight NEES with the estimated sigmas is in band.

Times on the 2-core development machine: an anshun snoop about 14 s, an anshun 'apply' about 25 s (about 10
adjustments), a uav-rtk snoop about 105 s. The default suite runs anshun only (about 60 s); the presets x seeds study
is ``-m slow``.
"""

from dataclasses import replace

import numpy as np
import pytest

from iso.adjust.export import checks_text, flagged_rows
from iso.adjust.options import AdjustOptions
from iso.adjust.pipeline import calibrate_iso
from iso.adjust.reliability import ALPHA
from iso.adjust.variance import MIN_GROUP_REDUNDANCY
from iso.simulate import apply_overrides, preset, simulate

#: The issue's blunders: 1 % of the image measurements moved by 5 to 50 px (0.5 px noise: 10 to 100 sigma).
BLUNDERS = ["observations.blunder_fraction=0.01", "observations.blunder_min_px=5", "observations.blunder_max_px=50"]
#: Share of the blunders (of measurements that enter the adjustment) snooping must remove or leave out.
MIN_FOUND = 0.95
#: Share of the good measurements it may lose (removed, or left out with a removed partner).
MAX_GOOD_LOST = 0.005
#: chi2(3) 99.9 % quantile: one flight's boresight NEES above it is a failure of the covariance.
CHI2_3_999 = 16.27
#: The mean NEES of N flights within 3 +- z sqrt(6 / N) (a 99 % band: the seeds are fixed, but a 95 % band would
#: fail one study in twenty by chance).
MEAN_NEES_Z = 2.576
#: A variance factor within this many of its sigma_of_factor of the truth.
K_SIGMA = 3.0
#: The mean factor of the doubled group over the seeds within this of the truth (the issue: 10 %).
MEAN_FACTOR_REL = 0.10
#: The factor by which one group's declared sigma is too small.
OFF_BY = 2.0
SNOOP = AdjustOptions(quiet=True, snoop=True)
APPLY = AdjustOptions(quiet=True, estimate_sigmas="apply")


def _nees(result, truth) -> float:
    e = result.boresight_deg - np.asarray(truth, dtype=float)
    return float(e @ np.linalg.solve(result.boresight_cov_deg2, e))


def _mean_nees_band(n: int) -> tuple[float, float]:
    half = MEAN_NEES_Z * np.sqrt(6.0 / n)
    return 3.0 - half, 3.0 + half


def _blunder_flight(name: str, seed: int):
    return simulate(apply_overrides(preset(name), BLUNDERS), seed)


def snooping_score(flight, result) -> dict:
    """What snooping did to ``flight``'s blunders: counts over the measurements that enter the adjustment (a check
    point's measurements never do: their blunders are not for snooping to find)."""
    block = flight.block
    obs = block.observations
    blunder = np.asarray(flight.truth.blunder, dtype=bool)
    assert len(blunder) == len(obs)
    pid = obs.point_id.astype(str)
    check = set(block.points.ids[block.points.role == "check"].astype(str).tolist())
    used = ~np.isin(pid, sorted(check))
    removed = np.zeros(len(obs), dtype=bool)
    rows = [r.row for r in result.snooping.removed if r.kind.startswith("projection")]
    removed[rows] = True
    assert len(set(rows)) == len(rows)  # no measurement removed twice
    left = np.isin(pid, [str(p) for p in result.excluded.get("tie_points_single_view", [])])
    gone = removed | left
    return {"blunders": int((blunder & used).sum()), "found": int((blunder & used & gone).sum()),
            "good": int((~blunder & used).sum()), "good_removed": int((~blunder & removed).sum()),
            "good_lost": int((~blunder & used & gone).sum()), "removed": int(removed.sum()),
            "check_removed": int((removed & ~used).sum())}


def check_snooping(flight, result, truth):
    """The issue's criteria for one flight; returns (score, NEES)."""
    s = snooping_score(flight, result)
    assert s["check_removed"] == 0  # check points never enter, so snooping never sees them
    assert s["found"] >= MIN_FOUND * s["blunders"], s
    assert s["good_lost"] < MAX_GOOD_LOST * s["good"], s
    assert result.snooping.clean and result.snooping.stopped is None
    nees = _nees(result, truth)
    assert nees < CHI2_3_999, (nees, result.boresight_deg, truth)
    return s, nees


# -------------------------------------------------------------------------------------------- snooping
@pytest.mark.parametrize("seed", [1, 2])
def test_snooping_removes_the_blunders_of_a_calibration_flight(seed):
    flight = _blunder_flight("anshun", seed)
    r = calibrate_iso(flight.block, SNOOP)
    s, nees = check_snooping(flight, r, flight.truth.cameras[0].boresight_deg)
    # every removal went by the test, and each is a row of flagged.csv and counted in the summary
    for x in r.snooping.removed:
        assert x.p_value < ALPHA and x.round >= 1
        assert x.point == str(flight.block.observations.point_id[x.row])
    assert len(flagged_rows(r)) == len(r.snooping.removed) + len(r.snooping.flagged_records)
    text = "\n".join(checks_text(r))
    assert f"data snooping: {s['removed']} image measurements removed in {r.snooping.rounds} rounds" in text
    assert "reliability:" in text
    # the final adjustment's tests reject no image measurement
    mt = r.measurement_tests
    assert not (mt.rejected & np.char.startswith(mt.kind.astype(str), "projection")).any()


# ------------------------------------------------------------------------------------ variance components
def _declared_off(block, group: str, by: float = OFF_BY):
    """``block`` with the declared sigma of one group ``by`` times too small (its estimated factor is then ``by``)."""
    im = block.images
    if group == "image":
        return replace(block, observations=replace(block.observations, sigma_px=block.observations.sigma_px / by))
    if group == "gnss:up":
        s = np.array(im.sigma_position_m, dtype=float)
        s[:, 2] /= by
        return replace(block, images=replace(im, sigma_position_m=s))
    if group == "ins:heading_deg":
        assert block.config.gnss_ins.attitude == "rph-ned"
        s = np.array(im.sigma_attitude_deg, dtype=float)
        s[:, 2] /= by
        return replace(block, images=replace(im, sigma_attitude_deg=s))
    raise ValueError(group)


def _image_group(block) -> str:
    return f"image:{block.config.cameras[0].name}"


#: Groups whose factor the test checks against 1 beside the doubled one: those whose redundancy numbers are large
#: enough that sigma_of_factor (1 / sqrt(2 r)) is the factor's standard error. The INS roll and pitch of anshun (and
#: the GCPs) have redundancy numbers of about 0.2-0.4 per measurement; their factors scatter about twice as far as
#: sigma_of_factor says: they are not estimated (iso.adjust.variance.MIN_MEAN_REDUNDANCY).
WELL_CHECKED_MEAN_REDUNDANCY = 0.5


@pytest.fixture(scope="module")
def gnss_up_off():
    """anshun seed 1 (no blunders) with the GNSS heights declared 2x too precise: the flight, the block, the
    result with the estimated sigmas applied."""
    flight = simulate(preset("anshun"), 1)
    block = _declared_off(flight.block, "gnss:up")
    return flight, block, calibrate_iso(block, APPLY)


def test_variance_components_find_the_group_declared_too_precise(gnss_up_off):
    flight, block, r = gnss_up_off
    v = r.variance
    assert v.applied and v.converged and r.snooping is None
    comps = {c.name: c for c in v.components}
    assert {"gnss:east", "gnss:north", "gnss:up", "ins:roll_deg", "ins:pitch_deg", "ins:heading_deg", "gcp",
            _image_group(block)} <= set(comps)
    up = comps["gnss:up"]
    assert up.estimated_ok and abs(up.factor - OFF_BY) < K_SIGMA * up.sigma_of_factor, up
    assert up.declared == pytest.approx(float(np.median(block.images.sigma_position_m[:, 2])))
    assert up.estimated == pytest.approx(up.declared * up.factor)
    checked = [c for c in comps.values() if c.estimated_ok and c.name != "gnss:up"
               and c.redundancy / c.n >= WELL_CHECKED_MEAN_REDUNDANCY]
    assert {_image_group(block), "gnss:east", "gnss:north", "ins:heading_deg"} <= {c.name for c in checked}
    for c in checked:
        assert abs(c.factor - 1.0) < K_SIGMA * c.sigma_of_factor, c
    # the block carries the estimated sigmas: the GNSS heights' sigma is the declared one times the factor
    ratio = v.block.images.sigma_position_m[:, 2] / block.images.sigma_position_m[:, 2]
    np.testing.assert_allclose(ratio, up.factor, rtol=1e-9)
    # and the covariances that follow from them are honest
    assert _nees(r, flight.truth.cameras[0].boresight_deg) < CHI2_3_999
    text = "\n".join(checks_text(r))
    assert "variance components (estimated and applied)" in text and "gnss:up" in text


def test_reported_variance_components_leave_the_adjustment_alone(gnss_up_off):
    """'report': one round from the adjustment with the declared sigmas, not applied. A first-order estimate: it
    moves the factor of the group that is off most of the way (by the group's redundancy numbers), not all of it."""
    flight, block, applied = gnss_up_off
    r = calibrate_iso(block, AdjustOptions(quiet=True, estimate_sigmas="report"))
    v = r.variance
    assert not v.applied and v.iterations == 1 and v.result is None
    up = {c.name: c for c in v.components}["gnss:up"]
    iterated = {c.name: c for c in applied.variance.components}["gnss:up"]
    assert 1.5 < up.factor <= iterated.factor + K_SIGMA * iterated.sigma_of_factor
    assert v.block is block  # the declared sigmas stay
    assert not np.allclose(r.boresight_cov_deg2, applied.boresight_cov_deg2)
    assert "not applied" in "\n".join(checks_text(r))


def test_weakly_checked_groups_within_their_sigma(gnss_up_off):
    _, _, r = gnss_up_off
    for c in r.variance.components:
        if not c.estimated_ok or c.name == "gnss:up":
            continue
        assert c.redundancy >= MIN_GROUP_REDUNDANCY, c
        assert abs(c.factor - 1.0) < K_SIGMA * c.sigma_of_factor, c


# ------------------------------------------------------------------------------------------------ slow
#: The study of the issue's "Done when": presets x seeds.
SLOW_PRESETS = ("anshun", "uav-rtk")
SLOW_SEEDS = range(1, 6)


@pytest.mark.slow
def test_snooping_over_presets_and_seeds():
    """anshun and uav-rtk, 5 seeds each, 1 % blunders of 5-50 px: the criteria per flight, and the mean boresight
    NEES of all flights in the chi2(3) band (about 70 s for anshun, 9 min for uav-rtk on 2 cores)."""
    nees, lines = [], []
    for name in SLOW_PRESETS:
        for seed in SLOW_SEEDS:
            flight = _blunder_flight(name, seed)
            r = calibrate_iso(flight.block, SNOOP)
            s, n = check_snooping(flight, r, flight.truth.cameras[0].boresight_deg)
            nees.append(n)
            lines.append(f"{name} {seed}: {s} NEES {n:.2f}")
    lo, hi = _mean_nees_band(len(nees))
    print("\n".join(lines + [f"mean NEES {np.mean(nees):.2f} (band {lo:.2f}-{hi:.2f})"]))  # with -s
    assert lo < np.mean(nees) < hi, (np.mean(nees), lines)


@pytest.mark.slow
@pytest.mark.parametrize("group", ["image", "gnss:up", "ins:heading_deg"])
def test_variance_components_over_seeds(group):
    """anshun, 5 seeds, one group's declared sigma 2x too small: each estimate within 3 sigma of 2, their mean
    within 10 %, the boresight NEES of each flight below the chi2(3) 99.9 % bound (about 2.5 min per group)."""
    factors, nees, lines = [], [], []
    for seed in SLOW_SEEDS:
        flight = simulate(preset("anshun"), seed)
        block = _declared_off(flight.block, group)
        r = calibrate_iso(block, APPLY)
        name = _image_group(block) if group == "image" else group
        c = {c.name: c for c in r.variance.components}[name]
        assert c.estimated_ok and abs(c.factor - OFF_BY) < K_SIGMA * c.sigma_of_factor, (seed, c)
        factors.append(c.factor)
        nees.append(_nees(r, flight.truth.cameras[0].boresight_deg))
        lines.append(f"{group} seed {seed}: factor {c.factor:.3f} +- {c.sigma_of_factor:.3f}, NEES {nees[-1]:.2f}")
        print(lines[-1])  # with -s
        assert nees[-1] < CHI2_3_999, (seed, nees[-1])
    assert abs(np.mean(factors) - OFF_BY) < MEAN_FACTOR_REL * OFF_BY, factors
