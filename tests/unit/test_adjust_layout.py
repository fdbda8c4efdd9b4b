"""What enters the ISO graph and how it is numbered: check points never, weak tie points left out and listed,
strips and bias states, the a priori mount from the project or a calibration."""

from dataclasses import replace

import numpy as np
import pytest

from iso.adjust.layout import make_layout
from iso.adjust.options import AdjustOptions
from iso.project.block import Observations, Points
from iso.errors import InputError
from iso.project.results import Calibration

from tests.unit.adjust_synthetic import make_iso_flight


@pytest.fixture(scope="module")
def flight():
    return make_iso_flight(np.random.default_rng(11), n_strips=3, images_per_strip=5, obs_per_image=30,
                           lever_arm_sigma_m=0.02)


def _with_observations(block, image_index, point_id, uv):
    obs = block.observations
    new = Observations(np.concatenate([obs.image_index, image_index]),
                       np.concatenate([obs.point_id, np.array(point_id, dtype=object)]),
                       np.vstack([obs.uv_px, uv]), np.concatenate([obs.sigma_px, np.full(len(image_index), 0.5)]))
    return replace(block, observations=new)


def test_check_points_never_enter(flight):
    block = flight.block
    layout = make_layout(block, AdjustOptions())
    role = block.observation_role()
    assert (role == "check").sum() > 0
    assert not np.any(role[layout.obs_rows] == "check")
    assert layout.excluded["check_observations"] == int((role == "check").sum())
    checks = set(block.points.ids[block.points.mask("check")].tolist())
    assert not checks & set(layout.point_ids.tolist())
    # every other observation enters, each measuring the point it names
    assert len(layout.obs_rows) == int((role != "check").sum())
    np.testing.assert_array_equal(layout.point_ids[layout.obs_point], block.observations.point_id[layout.obs_rows])
    gcp_ids = block.points.ids[layout.gcp_row[layout.is_gcp]]
    np.testing.assert_array_equal(gcp_ids, layout.point_ids[layout.is_gcp])


def test_tie_points_seen_in_one_image_and_unobserved_gcps_are_listed(flight):
    block = _with_observations(flight.block, np.array([0, 2, 2]), ["LONE", "TWICE", "TWICE"],
                               np.array([[100.0, 100.0], [200.0, 200.0], [201.0, 201.0]]))
    pts = block.points
    far = Points(np.append(pts.ids, "FAR"), np.append(pts.role, "gcp"), np.vstack([pts.xyz_l, [5e3, 5e3, 0.0]]),
                 np.vstack([pts.xyz_crs, pts.xyz_crs[:1]]), np.vstack([pts.sigma_m, pts.sigma_m[:1]]))
    layout = make_layout(replace(block, points=far), AdjustOptions())
    assert layout.excluded["tie_points_single_view"] == ["LONE", "TWICE"]
    assert "LONE" not in layout.point_ids.tolist() and "TWICE" not in layout.point_ids.tolist()
    assert "FAR" in layout.excluded["gcps_unobserved"] and "FAR" not in layout.point_ids.tolist()


def test_dropped_points_leave_with_their_observations(flight):
    full = make_layout(flight.block, AdjustOptions())
    ties = full.point_ids[~full.is_gcp][:3].tolist()
    layout = make_layout(flight.block, AdjustOptions(), drop_points=ties)
    assert layout.n_points == full.n_points - 3
    assert layout.excluded["tie_points_dropped"] == sorted(ties)
    assert not set(ties) & set(flight.block.observations.point_id[layout.obs_rows].tolist())
    np.testing.assert_array_equal(layout.point_ids[layout.obs_point],
                                  flight.block.observations.point_id[layout.obs_rows])


def test_strips_in_order_of_first_appearance_and_bias_states(flight):
    block = flight.block
    strips = block.images.strip.tolist()
    layout = make_layout(block, AdjustOptions(bias="strip"))
    first_seen = list(dict.fromkeys(strips))
    assert layout.strip_names.tolist() == first_seen
    np.testing.assert_array_equal(layout.strip_names[layout.strip_of_image], strips)
    np.testing.assert_array_equal(layout.bias_of_image, layout.strip_of_image)
    assert make_layout(block, AdjustOptions(bias="none")).bias_of_image is None

    rw = make_layout(block, AdjustOptions(bias="random-walk"))
    t = block.images.time_s
    assert rw.n_bias == len(np.unique(t))
    np.testing.assert_allclose(rw.bias_times_s[rw.bias_of_image], t)
    assert np.all(np.diff(rw.bias_times_s) > 0)

    coarse = make_layout(block, AdjustOptions(bias="random-walk", bias_knot_interval_s=7.0))
    k = coarse.bias_of_image
    assert coarse.n_bias < rw.n_bias
    for state in range(coarse.n_bias):  # a knot holds images of one 7 s interval, at their mean time
        ts = t[k == state]
        assert ts.max() - ts.min() < 7.0
        assert coarse.bias_times_s[state] == pytest.approx(ts.mean())


def test_bias_model_defaults_to_the_project(flight):
    assert make_layout(flight.block, AdjustOptions()).bias_model == flight.block.config.gnss_ins.attitude_bias


def test_mount_priors_from_the_project_and_from_a_calibration(flight):
    block = flight.block
    mount = block.config.mount
    prior = make_layout(block, AdjustOptions()).mounts[0]
    np.testing.assert_array_equal(prior.boresight_deg, mount.boresight_deg)
    np.testing.assert_allclose(prior.boresight_cov_deg2, np.eye(3) * mount.boresight_sigma_deg ** 2)
    np.testing.assert_allclose(prior.lever_arm_cov_m2, np.eye(3) * mount.lever_arm_sigma_m ** 2)
    assert make_layout(block, AdjustOptions(lever_arm="fixed")).mounts[0].lever_arm_cov_m2 is None

    cov_b = np.array([[4e-6, 1e-6, 0.0], [1e-6, 9e-6, 0.0], [0.0, 0.0, 1e-5]])
    cal = Calibration("iso", [0.1, -0.2, 0.3], cov_b, [0.2, 0.0, -0.1], np.eye(3) * 1e-6, 1.0, 10, True)
    p = make_layout(block, AdjustOptions(), calibration=cal).mounts[0]
    np.testing.assert_array_equal(p.boresight_deg, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(p.boresight_cov_deg2, cov_b)
    np.testing.assert_array_equal(p.lever_arm_m, [0.2, 0.0, -0.1])
    assert p.source == "calibration (iso)"
    singular = replace(cal, lever_arm_cov_m2=np.zeros((3, 3)))
    with pytest.raises(InputError, match="singular lever_arm_cov_m2"):
        make_layout(block, AdjustOptions(), calibration=singular)
    assert make_layout(block, AdjustOptions(lever_arm="fixed"), calibration=singular).mounts[0].lever_arm_cov_m2 is None


def test_lever_arm_estimate_needs_a_prior_sigma():
    known = make_iso_flight(np.random.default_rng(1), n_strips=2, images_per_strip=4, obs_per_image=20,
                            lever_arm_sigma_m=0.0)
    assert make_layout(known.block, AdjustOptions()).mounts[0].lever_arm_cov_m2 is None
    with pytest.raises(InputError, match="lever_arm_sigma_m > 0"):
        make_layout(known.block, AdjustOptions(lever_arm="estimate"))


@pytest.mark.parametrize("bad", [dict(bias="drift"), dict(lever_arm="free"), dict(attitude_noise="euler-ish"),
                                 dict(robust="tukey"), dict(gnss_shift_sigma_m=0.0), dict(bias_knot_interval_s=-1.0),
                                 dict(max_iterations=0), dict(quiet="yes")])
def test_bad_options_are_input_errors(bad):
    with pytest.raises(InputError):
        AdjustOptions(**bad)
