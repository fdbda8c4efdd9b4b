"""Flight plans (iso/simulate/plan.py): strips, spacing, base, directions, cross strips, heights, turns, wind."""

import math

import numpy as np
import pytest

from iso.geometry.frames import LocalFrame
from iso.simulate.plan import (GRAVITY_M_S2, curvature_drop_m, footprint_per_height, ground_speed_and_crab,
                               make_plan, turn_time_s, wind_vector_en)
from iso.simulate.presets import preset
from iso.simulate.overrides import apply_overrides

#: Positions are built from exact formulas; only rounding is allowed.
POSITION_ATOL_M = 1e-6
#: The tangent-plane curvature drop uses a mean Earth radius; against the ellipsoid it is good to 1 cm at 3 km.
CURVATURE_ATOL_M = 0.01


def _plan(*items, name="anshun"):
    s = apply_overrides(preset(name), list(items))
    return s, make_plan(s.plan, s.camera, s.mount.nominal,
                        wind_vector_en(s.dynamics.wind_m_s, s.dynamics.wind_from_deg))


def _strip_xy(plan, k):
    return plan.position_l[plan.strip_index == k, :2]


def test_time_trigger_spaces_exposures_by_ground_speed():
    s, plan = _plan("dynamics.wind_m_s=8", "cross_strips=0")
    for k, strip in enumerate(plan.strips):
        t = plan.time_s[plan.strip_index == k]
        np.testing.assert_allclose(np.diff(t), s.plan.exposure_interval_s, atol=1e-9)
        steps = np.linalg.norm(np.diff(_strip_xy(plan, k), axis=0), axis=1)
        np.testing.assert_allclose(steps, strip.ground_speed_m_s * s.plan.exposure_interval_s, atol=POSITION_ATOL_M)
    # Up- and downwind strips have different ground speeds with a wind along the track.
    speeds = {round(st.ground_speed_m_s, 6) for st in plan.strips}
    assert len(speeds) == 2


def test_forward_and_side_overlap_give_base_and_spacing():
    s, plan = _plan("plan.forward_overlap_pct=60", "plan.side_overlap_pct=25", "cross_strips=0")
    along, across = footprint_per_height(s.camera, s.mount.nominal)
    H = s.plan.height_agl_m
    steps = np.linalg.norm(np.diff(_strip_xy(plan, 0), axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.4 * along * H, atol=POSITION_ATOL_M)
    centres = np.array([_strip_xy(plan, k).mean(axis=0) for k in range(s.plan.strips)])
    np.testing.assert_allclose(np.linalg.norm(np.diff(centres, axis=0), axis=1), 0.75 * across * H,
                               atol=POSITION_ATOL_M)
    # The footprint of the anshun frame: image height (5412 px at 6.8 um) along the track at f = 83.112 mm.
    assert along == pytest.approx(5412 * 0.0068 / 83.112) and across == pytest.approx(7216 * 0.0068 / 83.112)


def test_mount_with_image_x_forward_swaps_the_footprint():
    s = preset("anshun")
    along, across = footprint_per_height(s.camera, "nadir")
    along_x, across_x = footprint_per_height(s.camera, "nadir-x-forward")
    assert (along_x, across_x) == (across, along)


def test_strips_alternate_and_cross_strips_are_perpendicular():
    s, plan = _plan("strips=5", "cross_strips=2")
    kinds = [st.kind for st in plan.strips]
    assert kinds == ["parallel"] * 5 + ["cross"] * 2
    tracks = np.array([st.track_deg for st in plan.strips])
    for a, b in zip(tracks[:4], tracks[1:5]):
        assert abs(math.remainder(b - a, 360.0)) == pytest.approx(180.0)
    for t in tracks[5:]:
        assert abs(math.remainder(t - tracks[0], 180.0)) == pytest.approx(90.0)
    # The exposures follow the track direction.
    for k, st in enumerate(plan.strips):
        d = np.diff(_strip_xy(plan, k), axis=0)
        heading = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
        np.testing.assert_allclose(np.remainder(heading - st.track_deg + 180, 360) - 180, 0, atol=1e-9)
    # Cross strips span the block across: their ends lie beyond the outer parallel strips.
    parallel = plan.position_l[plan.strip_index < 5, 0]
    cross = plan.position_l[plan.strip_index == 5, 0]
    assert cross.min() < parallel.min() and cross.max() > parallel.max()


def test_no_alternation_flies_every_strip_the_same_way():
    _, plan = _plan("plan.alternate=false", "cross_strips=0")
    assert len({st.track_deg for st in plan.strips}) == 1


def test_extra_heights_repeat_the_strips_and_times_are_monotonic():
    s, plan = _plan("plan.extra_heights_agl_m=[2500]", "plan.cross_height_agl_m=2000")
    heights = [st.height_agl_m for st in plan.strips]
    assert heights == [1500.0] * 4 + [2500.0] * 4 + [2000.0]
    assert np.all(np.diff(plan.time_s) > 0)
    # Planned heights are above the mean-ground ellipsoid: z_l = H - (x^2 + y^2) / 2R.
    H = np.array(heights)[plan.strip_index]
    np.testing.assert_allclose(plan.position_l[:, 2], H - curvature_drop_m(plan.position_l[:, :2]), atol=1e-9)
    # Spacing grows with height (same side overlap).
    gap_low = np.linalg.norm(_strip_xy(plan, 1).mean(0) - _strip_xy(plan, 0).mean(0))
    gap_high = np.linalg.norm(_strip_xy(plan, 5).mean(0) - _strip_xy(plan, 4).mean(0))
    assert gap_high / gap_low == pytest.approx(2500 / 1500)


def test_curvature_drop_matches_the_ellipsoid():
    frame = LocalFrame(26.25, 105.93, 1300.0)
    xy = np.array([[3000.0, 0.0], [0.0, -3000.0], [2000.0, 2000.0]])
    z = 1500.0 - curvature_drop_m(xy)
    _, _, h = frame.geodetic_from_local(np.column_stack([xy, z]))
    np.testing.assert_allclose(h, 1300.0 + 1500.0, atol=CURVATURE_ATOL_M)
    assert curvature_drop_m(xy).max() > 0.5  # and the drop itself is not negligible


def test_turn_time_covers_a_racetrack_turn():
    s, plan = _plan("dynamics.wind_m_s=0")
    v = s.plan.speed_kmh / 3.6
    radius = v**2 / (GRAVITY_M_S2 * math.tan(math.radians(s.plan.bank_deg)))
    gap = plan.time_s[plan.strip_index == 1][0] - plan.time_s[plan.strip_index == 0][-1]
    assert gap == pytest.approx(turn_time_s(s.plan, plan.strips[0], plan.strips[1]))
    assert gap > (math.pi * radius + 2 * s.plan.lead_in_m) / v
    # A climb longer than the turn sets the time.
    s2, plan2 = _plan("plan.extra_heights_agl_m=[4000]", "plan.climb_rate_m_s=1", "cross_strips=0")
    k = s2.plan.strips
    gap2 = plan2.time_s[plan2.strip_index == k][0] - plan2.time_s[plan2.strip_index == k - 1][-1]
    assert gap2 == pytest.approx(2500.0)


@pytest.mark.parametrize("track_deg", [0.0, 45.0, 90.0, 200.0, 300.0])
def test_wind_gives_ground_speed_and_crab(track_deg):
    airspeed, wind = 47.0, wind_vector_en(10.0, 240.0)
    v_g, crab = ground_speed_and_crab(airspeed, math.radians(track_deg), wind)
    heading = math.radians(track_deg) + crab
    air = airspeed * np.array([math.sin(heading), math.cos(heading)])
    ground = v_g * np.array([math.sin(math.radians(track_deg)), math.cos(math.radians(track_deg))])
    np.testing.assert_allclose(air + wind, ground, atol=1e-9)  # ground velocity = air velocity + wind


def test_a_wind_from_the_left_makes_the_aircraft_crab_left():
    _, crab = ground_speed_and_crab(40.0, 0.0, wind_vector_en(5.0, 270.0))  # northbound, wind from the west
    assert crab < 0
    np.testing.assert_allclose(wind_vector_en(5.0, 270.0), [5.0, 0.0], atol=1e-12)  # blowing towards the east


# ------------------------------------------------------------------------------------------- oblique mounts
#: Optical axis (camera -z) in body FRD axes of each named oblique: 45 deg from nadir towards nose, tail, wings.
_S = math.sqrt(0.5)
OPTICAL_AXES = {"forward-45": (_S, 0.0, _S), "aft-45": (-_S, 0.0, _S), "left-45": (0.0, -_S, _S),
                "right-45": (0.0, _S, _S), "nadir": (0.0, 0.0, 1.0)}


@pytest.mark.parametrize("name, axis", sorted(OPTICAL_AXES.items()))
def test_oblique_mounts_look_where_their_names_say(name, axis):
    from iso.geometry.rotations import check_rotation
    from iso.simulate.plan import MOUNT_MATRICES, mount_matrix

    M = check_rotation(MOUNT_MATRICES[name])
    np.testing.assert_allclose(M @ [0.0, 0.0, -1.0], axis, atol=1e-15)
    np.testing.assert_array_equal(mount_matrix(name), M)
    # The obliques are the nadir camera turned about a body axis: the image x axis stays horizontal for the
    # forward/aft ones (turned about the right wing), the image top (y) stays at the nose for left/right.
    if name.startswith(("forward", "aft")):
        np.testing.assert_allclose(M[:, 0], [0.0, 1.0, 0.0], atol=1e-15)
    if name.startswith(("left", "right")):
        np.testing.assert_allclose(M[:, 1], [1.0, 0.0, 0.0], atol=1e-15)


def test_other_tilts_by_name_and_bad_names():
    from iso.errors import InputError
    from iso.simulate.plan import mount_matrix, mount_problem

    t = math.radians(30.0)
    np.testing.assert_allclose(mount_matrix("forward-30") @ [0, 0, -1], (math.sin(t), 0, math.cos(t)), atol=1e-15)
    np.testing.assert_allclose(mount_matrix("left-12.5") @ [0, 0, -1],
                               (0, -math.sin(math.radians(12.5)), math.cos(math.radians(12.5))), atol=1e-15)
    np.testing.assert_allclose(mount_matrix("right-0"), mount_matrix("nadir"), atol=0)
    for bad in ("forward-61", "up-45", "forward", "forward-x", "nadir-45"):
        assert mount_problem(bad) is not None
        with pytest.raises(InputError):
            mount_matrix(bad)


def test_a_rig_plan_comes_from_its_first_camera():
    s, plan = _plan("rig.cameras=[nadir, forward-45, right-45]", "rig.focal_mm=[83.112, 120, 120]",
                    "cross_strips=0", "plan.forward_overlap_pct=60")
    _, single = _plan("cross_strips=0", "plan.forward_overlap_pct=60")
    np.testing.assert_array_equal(plan.position_l, single.position_l)  # the obliques do not change the plan
