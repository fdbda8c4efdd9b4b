"""The ISO graph of a block: the factors of each kind, zero error at the truth, the INS noise model, fixed parts."""

import gtsam
import numpy as np
import pytest

from iso.adjust.graph import FACTOR_KINDS, attitude_cov_body, build_graph
from iso.adjust.layout import make_layout
from iso.adjust.options import AdjustOptions
from iso.adjust.values import values_from_state
from tests.unit.factor_helpers import attitude_cov_body_rad2
from iso.adjust.keys import bias_key, boresight_key, calibration_key, gnss_shift_key, lever_arm_key, pose_key
from iso.geometry.rotations import R_C2B_NADIR

from tests.unit.adjust_synthetic import make_iso_flight, truth_state

#: Graph error (half chi²) at the truth of a flight without white noise: rounding only.
TRUTH_ERROR_MAX = 1e-12
#: Covariances compared with an oracle (rad², relative to their size).
COV_RTOL = 1e-6


@pytest.fixture(scope="module")
def exact_flight():
    """Systematic errors on (bias walk with strip offsets, GNSS strip shifts), white noise off."""
    return make_iso_flight(np.random.default_rng(5), n_strips=3, images_per_strip=5, obs_per_image=30,
                           lever_arm_sigma_m=0.02, bias_start_sigma_deg=0.01, bias_walk_deg_per_sqrt_s=0.002,
                           gnss_strip_sigma_m=0.1, white_noise=False)


@pytest.fixture(scope="module")
def plain_exact_flight():
    """No systematic errors, white noise off."""
    return make_iso_flight(np.random.default_rng(6), n_strips=3, images_per_strip=5, obs_per_image=30,
                           lever_arm_sigma_m=0.02, white_noise=False)


@pytest.mark.parametrize("systematic, options", [
    (False, AdjustOptions(bias="none")),
    (False, AdjustOptions(bias="none", robust="huber", lever_arm="fixed")),
    (True, AdjustOptions(bias="random-walk", gnss_shift=True)),
    (True, AdjustOptions(bias="random-walk", gnss_shift=True, self_calibration=True, lever_arm="estimate")),
])
def test_every_factor_is_zero_at_the_truth(exact_flight, plain_exact_flight, systematic, options):
    flight = exact_flight if systematic else plain_exact_flight
    layout = make_layout(flight.block, options)
    graph, spans = build_graph(flight.block, layout)
    values = values_from_state(layout, truth_state(flight, layout))
    for kind in FACTOR_KINDS:
        if kind in ("boresight_prior", "lever_arm_prior", "bias_prior", "bias_walk", "gnss_shift_prior"):
            continue  # priors sit at their a priori values, not at the truth
        worst = max((graph.at(i).error(values) for i in spans.indices(kind)), default=0.0)
        assert worst < TRUTH_ERROR_MAX, kind


def test_factor_counts_and_keys(exact_flight):
    block = exact_flight.block
    opts = AdjustOptions(bias="random-walk", gnss_shift=True, self_calibration=True)
    layout = make_layout(block, opts)
    graph, spans = build_graph(block, layout)
    n = len(block.images)
    role = block.observation_role()
    assert spans.count("projection_gcp") == int((role == "gcp").sum())
    assert spans.count("projection_tie") == len(layout.obs_rows) - int((role == "gcp").sum())
    assert spans.count("attitude") == spans.count("gnss") == n
    assert spans.count("gcp_prior") == int(layout.is_gcp.sum())
    assert spans.count("boresight_prior") == spans.count("lever_arm_prior") == 1
    assert spans.count("bias_prior") == 1 and spans.count("bias_walk") == layout.n_bias - 1
    assert spans.count("gnss_shift_prior") == len(layout.strip_names)
    assert spans.count("calibration_prior") == 2  # the prior and fy = fx
    assert sum(spans.count(k) for k in FACTOR_KINDS) == graph.size()
    # the INS factor of image 4 uses its pose, the boresight and its bias state; GNSS the lever arm and strip shift
    att = graph.at(spans.indices("attitude")[4])
    assert list(att.keys()) == [pose_key(4), boresight_key(0), bias_key(int(layout.bias_of_image[4]))]
    gnss = graph.at(spans.indices("gnss")[4])
    assert list(gnss.keys()) == [pose_key(4), boresight_key(0), lever_arm_key(0),
                                 gnss_shift_key(int(layout.strip_of_image[4]))]
    proj = graph.at(spans.indices("projection_tie")[0])
    assert calibration_key(0) in list(proj.keys())


def test_robust_kernel_on_projections_only(exact_flight):
    layout = make_layout(exact_flight.block, AdjustOptions(robust="cauchy", robust_threshold_px=1.5))
    graph, spans = build_graph(exact_flight.block, layout)
    model = graph.at(spans.indices("projection_tie")[0]).noiseModel()
    assert isinstance(model, gtsam.noiseModel.Robust)
    assert not isinstance(graph.at(spans.indices("gcp_prior")[0]).noiseModel(), gtsam.noiseModel.Robust)


def test_a_zero_boresight_sigma_fixes_the_boresight(exact_flight):
    from dataclasses import replace

    block = exact_flight.block
    fixed = replace(block, config=replace(block.config, mount=replace(block.config.mount, boresight_sigma_deg=0.0)))
    layout = make_layout(fixed, AdjustOptions())
    graph, spans = build_graph(fixed, layout)
    assert spans.count("boresight_prior") == 0
    assert boresight_key(0) not in {int(k) for k in graph.keyVector()}


def test_attitude_noise_axes_and_euler():
    flight = make_iso_flight(np.random.default_rng(2), n_strips=2, images_per_strip=4, obs_per_image=20,
                             wander_deg=(3.0, 3.0, 1.0), sigma_att_deg=(0.01, 0.02, 0.05))
    block = flight.block
    axes = attitude_cov_body(block, make_layout(block, AdjustOptions(attitude_noise="axes")))
    np.testing.assert_allclose(axes[0], np.diag(np.radians([0.01, 0.02, 0.05]) ** 2))
    euler = attitude_cov_body(block, make_layout(block, AdjustOptions(attitude_noise="euler")))
    r, p, _ = block.images.angles_deg.T
    oracle = np.stack([attitude_cov_body_rad2([0.01, 0.02, 0.05], r[i], p[i]) for i in range(len(r))])
    np.testing.assert_allclose(euler, oracle, rtol=COV_RTOL, atol=COV_RTOL * oracle.max())
    assert np.abs(euler - axes).max() > 0.01 * axes.max()  # with a few degrees of roll and pitch they differ


@pytest.mark.parametrize("convention, columns", [("opk", [0, 1, 2]), ("pok", [1, 0, 2])])
def test_attitude_noise_of_camera_conventions_goes_through_the_mount(convention, columns):
    from dataclasses import replace

    flight = make_iso_flight(np.random.default_rng(2), n_strips=2, images_per_strip=4, obs_per_image=20,
                             sigma_att_deg=(0.01, 0.02, 0.05))
    block = flight.block
    cfg = replace(block.config, gnss_ins=replace(block.config.gnss_ins, attitude=convention))
    cov = attitude_cov_body(replace(block, config=cfg), make_layout(block, AdjustOptions()))
    s_cam = np.zeros(3)
    s_cam[columns] = np.radians([0.01, 0.02, 0.05])  # camera axis each column turns about
    np.testing.assert_allclose(cov[0], R_C2B_NADIR @ np.diag(s_cam ** 2) @ R_C2B_NADIR.T)
