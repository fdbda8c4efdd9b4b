"""Weak geometry (iso/adjust/weakness.py): pairs of shared unknowns a flight cannot separate, named; a singular
system refused; a flight with no datum refused before solving."""

from dataclasses import replace

import numpy as np
import pytest

from iso.adjust import AdjustOptions
from iso.adjust.layout import NO_GNSS_SIGMA_M
from iso.adjust.pipeline import calibrate_iso
from iso.adjust.weakness import CONDITION_SINGULAR, CORRELATION_WARN, flight_directions, weak_geometry
from iso.errors import InputError
from iso.simulate import apply_overrides, preset, simulate


@pytest.fixture(scope="module")
def anshun():
    return simulate(preset("anshun"), 1)


def _corr(labels, pairs):
    c = np.eye(len(labels))
    for (a, b), r in pairs.items():
        i, j = labels.index(a), labels.index(b)
        c[i, j] = c[j, i] = r
    return c


def test_pairs_are_named_with_their_correlation_and_cure(anshun):
    labels = ["main:boresight_ax", "main:boresight_ay", "main:boresight_az", "main:lever_arm_x", "main:lever_arm_y",
              "main:lever_arm_z", "gnss_shift[block]_e", "gnss_shift[block]_n", "gnss_shift[block]_u"]
    corr = _corr(labels, {("main:lever_arm_x", "gnss_shift[block]_e"): -0.97,
                          ("main:boresight_ax", "main:boresight_ay"): 0.99,  # within one unknown: not a pair
                          ("main:boresight_az", "gnss_shift[block]_u"): CORRELATION_WARN - 0.01})
    out = weak_geometry(anshun.block, labels, corr)
    assert len(out) == 1
    assert "GNSS shift and lever arm" in out[0] and "-0.970" in out[0] and "opposite headings" in out[0]
    assert weak_geometry(anshun.block, labels, np.eye(len(labels))) == []


def test_a_singular_system_is_refused_naming_the_pair(anshun):
    labels = ["main:lever_arm_z", "gnss_shift[block]_u"]
    r = 1.0 - 0.5 / CONDITION_SINGULAR  # condition number (1 + r) / (1 - r) = 4e12
    with pytest.raises(InputError, match="singular.*lever arm.*GNSS shift"):
        weak_geometry(anshun.block, labels, _corr(labels, {tuple(labels): r}))


def test_flight_directions(anshun):
    strips, directions = flight_directions(anshun.block)
    assert strips == 5 and directions == 2  # four parallel strips and a cross strip
    one = simulate(apply_overrides(preset("anshun"), ["plan.strips=1", "plan.cross_strips=0"]), 1)
    assert flight_directions(one.block) == (1, 1)


def test_a_single_strip_mems_flight_warns_boresight_against_attitude_bias():
    f = simulate(apply_overrides(preset("uav-rtk"), ["plan.strips=1", "plan.cross_strips=0"]), 1)
    r = calibrate_iso(f.block, AdjustOptions(quiet=True, bias="strip"))
    weak = [w for w in r.warnings if w.startswith("weak geometry")]
    assert weak and "attitude bias and boresight" in weak[0] and "1 strip in 1 line direction" in weak[0]


def test_no_gcp_and_no_gnss_is_refused_before_solving(anshun):
    b = anshun.block
    pts = replace(b.points, role=np.where(b.points.role == "gcp", "check", b.points.role).astype(object))
    imgs = replace(b.images, sigma_position_m=np.full_like(np.asarray(b.images.sigma_position_m), NO_GNSS_SIGMA_M))
    with pytest.raises(InputError, match="no datum"):
        calibrate_iso(replace(b, points=pts, images=imgs), AdjustOptions(quiet=True))
    # with either one the block has its datum: GCPs alone
    calibrate_iso(replace(b, images=imgs), AdjustOptions(quiet=True))
