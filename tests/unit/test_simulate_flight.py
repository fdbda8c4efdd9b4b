"""A whole simulated flight (iso/simulate/flight.py), in memory: the physics against independent oracles, the
visibility rules, determinism, and each error source switched off alone."""

import numpy as np
import pytest

from iso.errors import InputError
from iso.geometry.frames import reference_point_local
from iso.geometry.rotations import boresight_from_paper_deg, exp_so3, geodesic_angle_deg, log_so3
from iso.simulate import apply_overrides, preset, simulate
from iso.geometry.rotations import R_C2B_NADIR, check_rotation, opk_deg_from_rot, wrap_deg
from iso.simulate.plan import MOUNT_MATRICES
from iso.simulate.settings import MOUNTS

#: Noise-free measurements against the GTSAM projection of the true points through the true cameras, px.
REPROJECTION_ATOL_PX = 1e-6
#: Rebuilt rotations against the simulated ones, degrees.
ROTATION_ATOL_DEG = 1e-9
#: Rebuilt positions, metres.
POSITION_ATOL_M = 1e-9
#: The RMS of the simulated noise must be within this fraction of its σ (the issue's requirement).
RMS_RTOL = 0.05

SMALL = ["strips=3", "images_per_strip=8", "cross_strips=1", "tie_per_image=150", "gcps=6", "check_points=4"]


def _settings(*extra, name="anshun"):
    return apply_overrides(preset(name), SMALL + list(extra))


@pytest.fixture(scope="module")
def flight():
    return simulate(_settings(), 11)


def gtsam_project(camera, R_c2l, C_l, X_l):
    """The oracle: GTSAM's PinholeCameraCal3DS2, one observation at a time, from the CV-axes pose."""
    import gtsam

    from iso.geometry.camera import pose3_from_photo

    cal = camera.to_cal3ds2()
    out = np.empty((len(X_l), 2))
    for n, (R, C, X) in enumerate(zip(R_c2l, C_l, X_l)):
        out[n] = gtsam.PinholeCameraCal3DS2(pose3_from_photo(R, C), cal).project(gtsam.Point3(*X))
    return out


def _point_index(flight):
    index = {p: k for k, p in enumerate(flight.truth.point_ids.tolist())}
    return np.array([index[p] for p in flight.block.observations.point_id.tolist()])


def test_noise_free_observations_are_the_true_projection():
    f = simulate(_settings("observations.sigma_px=0"), 3)
    obs, truth = f.block.observations, f.truth
    np.testing.assert_array_equal(obs.uv_px, truth.uv_px)
    img, pts = obs.image_index, _point_index(f)
    oracle = gtsam_project(f.block.config.cameras[0], truth.R_c2l[img], truth.C_l[img], truth.point_xyz_l[pts])
    assert np.abs(oracle - obs.uv_px).max() < REPROJECTION_ATOL_PX
    assert f.block.config.cameras[0].has_distortion  # distortion was applied, and GTSAM undid nothing


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sigma_px", [0.3, 1.0])
def test_noisy_observations_scatter_with_their_sigma(seed, sigma_px):
    f = simulate(_settings(f"observations.sigma_px={sigma_px}"), seed)
    obs, truth = f.block.observations, f.truth
    img, pts = obs.image_index, _point_index(f)
    reprojected, _ = f.block.config.cameras[0].project(truth.R_c2l[img], truth.C_l[img], truth.point_xyz_l[pts])
    rms = np.sqrt(np.mean((obs.uv_px - reprojected) ** 2))
    assert len(obs) > 3000
    assert abs(rms / sigma_px - 1.0) < RMS_RTOL
    assert f.block.config.sigma_px == sigma_px


def test_the_camera_is_the_body_with_mount_and_boresight(flight):
    s, truth = flight.settings, flight.truth
    MB = MOUNT_MATRICES[s.mount.nominal] @ boresight_from_paper_deg(*s.mount.boresight_deg)
    assert np.max(geodesic_angle_deg(truth.R_b2l @ MB, truth.R_c2l)) < ROTATION_ATOL_DEG
    # The body is level in NED at the aircraft but for the wander: roll and pitch of a few degrees at most.
    down_l = truth.R_b2l[:, :, 2]
    assert np.all(down_l[:, 2] < -np.cos(np.radians(6.0)))


def test_ins_attitude_is_body_attitude_times_the_recorded_errors(flight):
    truth, images = flight.truth, flight.block.images
    rebuilt = truth.R_b2l @ exp_so3(np.radians(truth.attitude.bias_deg + truth.attitude.noise_deg))
    assert np.max(geodesic_angle_deg(rebuilt, images.R_b2l)) < ROTATION_ATOL_DEG
    # And the error is really there: as large as the INS model says, not zero.
    err_deg = np.degrees(np.stack([log_so3(R) for R in np.swapaxes(truth.R_b2l, 1, 2) @ images.R_b2l]))
    white = np.asarray(flight.settings.ins.sigma_deg)
    # The scatter about each axis' mean holds at least the white noise (within 30 % with ~90 images), and not
    # 10x more than the whole model (white, start bias and the walk over the flight) allows.
    ins = flight.settings.ins
    span_s = float(np.ptp(images.time_s))
    total = np.sqrt(white ** 2 + np.asarray(ins.bias_sigma_deg) ** 2
                    + np.asarray(ins.bias_walk_deg_per_sqrt_s) ** 2 * span_s)
    assert np.all(np.std(err_deg, axis=0) > 0.7 * white)
    assert np.all(np.std(err_deg, axis=0) < 10 * total)


def test_gnss_position_is_the_reference_point_plus_the_recorded_error(flight):
    truth, block = flight.truth, flight.block
    lever = np.asarray(flight.settings.mount.lever_arm_m)
    reference = reference_point_local(truth.C_l, truth.R_b2l, lever)
    np.testing.assert_allclose(reference, truth.reference_l, atol=POSITION_ATOL_M)
    lat, lon, _ = block.frame.geodetic_from_local(reference)
    err_l = np.einsum("nij,nj->ni", block.frame.R_enu2l(lat, lon), truth.gnss.total_m)
    np.testing.assert_allclose(block.images.position_l, reference + err_l, atol=POSITION_ATOL_M)
    # The lever arm is applied in body axes: the camera is not where the antenna is.
    assert np.all(np.linalg.norm(truth.C_l - truth.reference_l, axis=1) == pytest.approx(np.linalg.norm(lever)))


def test_surveyed_points_are_true_points_plus_survey_error(flight):
    truth, points = flight.truth, flight.block.points
    n = len(points)
    assert list(points.ids) == list(truth.point_ids[:n])
    diff = points.xyz_l - truth.point_xyz_l[:n]
    np.testing.assert_allclose(np.linalg.norm(diff, axis=1), np.linalg.norm(truth.survey_error_m, axis=1), atol=1e-9)
    assert np.all(np.abs(truth.survey_error_m) < 5 * np.asarray(flight.settings.points.sigma_m))


def test_measurements_obey_the_visibility_rules(flight):
    s, truth, obs = flight.settings, flight.truth, flight.block.observations
    camera = flight.block.config.cameras[0]
    assert camera.contains(truth.uv_px, s.points.edge_margin_px).all()
    img, pts = obs.image_index, _point_index(flight)
    _, in_front = camera.project(truth.R_c2l[img], truth.C_l[img], truth.point_xyz_l[pts])
    assert in_front.all()
    ties = truth.point_roles[pts] == "tie"
    views = np.bincount(pts[ties])
    assert views[views > 0].min() >= s.points.tie_min_views
    assert len(np.unique(pts[ties])) == (truth.point_roles == "tie").sum()  # every tie point is measured
    per_image = np.bincount(img[ties], minlength=len(flight.block.images))
    assert per_image.mean() == pytest.approx(s.points.tie_per_image, rel=0.1)
    # No image or point appears twice for the same pair; points lie on the terrain.
    assert len(set(zip(img.tolist(), pts.tolist()))) == len(obs)
    z = flight.terrain.height_l(truth.point_xyz_l[:, :2])
    np.testing.assert_allclose(z, truth.point_xyz_l[:, 2], atol=1e-9)


def test_every_surveyed_point_is_seen_twice(flight):
    obs = flight.block.observations
    counts = [(obs.point_id == p).sum() for p in flight.block.points.ids.tolist()]
    assert min(counts) >= 2


def test_same_seed_same_flight_other_seed_other_flight():
    a, b, c = simulate(_settings(), 5), simulate(_settings(), 5), simulate(_settings(), 6)
    for name in ("position_l", "R_b2l", "time_s"):
        np.testing.assert_array_equal(getattr(a.block.images, name), getattr(b.block.images, name))
    np.testing.assert_array_equal(a.block.observations.uv_px, b.block.observations.uv_px)
    assert not np.array_equal(a.block.images.position_l, c.block.images.position_l)


# (setting that switches the source off, truth field that must be zero then, Block fields that must not change)
SWITCHES = [
    ("gnss.sigma_m=0", lambda t: t.gnss.white_m, ("R_b2l", "uv")),
    ("gnss.strip_offset_sigma_m=0", lambda t: t.gnss.strip_offset_m, ("R_b2l", "uv")),
    ("gnss.drift_sigma_m_per_s=0", lambda t: t.gnss.drift_m_per_s, ("R_b2l", "uv")),
    ("ins.sigma_deg=0", lambda t: t.attitude.noise_deg, ("position", "uv")),
    ("ins.bias_walk_deg_per_sqrt_s=0", lambda t: t.attitude.walk_deg - t.attitude.walk_start_deg, ("position", "uv")),
    ("ins.bias_sigma_deg=0", lambda t: t.attitude.walk_start_deg, ("position", "uv")),
    ("ins.strip_offset_sigma_deg=0", lambda t: t.attitude.strip_offset_deg, ("position", "uv")),
    ("observations.sigma_px=0", lambda t: None, ("position", "R_b2l", "points")),
    ("points.survey_noise=false", lambda t: t.survey_error_m, ("position", "R_b2l", "uv")),
]


def _block_part(f, name):
    b = f.block
    return {"position": b.images.position_l, "R_b2l": b.images.R_b2l, "uv": b.observations.uv_px,
            "points": b.points.xyz_l}[name]


#: Every error source on (the anshun preset leaves the strip offsets and GNSS drifts off).
ALL_ON = ["gnss.strip_offset_sigma_m=[0.2, 0.2, 0.3]", "gnss.drift_sigma_m_per_s=0.002",
          "ins.strip_offset_sigma_deg=0.02"]


@pytest.fixture(scope="module")
def base():
    return simulate(_settings(*ALL_ON), 21)


@pytest.mark.parametrize("item, zero, unchanged", SWITCHES, ids=[s[0] for s in SWITCHES])
def test_each_error_source_switches_off_alone(base, item, zero, unchanged):
    f = simulate(_settings(*ALL_ON, item), 21)
    t, t0 = f.truth, base.truth
    if zero(t) is not None:
        assert np.all(zero(t) == 0) and np.any(zero(t0) != 0)
    else:  # image noise off: the measurements are the true pixels
        np.testing.assert_array_equal(f.block.observations.uv_px, t.uv_px)
    # Everything not fed by this source is the same realisation as before.
    np.testing.assert_array_equal(t.C_l, t0.C_l)
    np.testing.assert_array_equal(t.point_xyz_l, t0.point_xyz_l)
    np.testing.assert_array_equal(t.uv_px, t0.uv_px)
    for name in unchanged:
        np.testing.assert_array_equal(_block_part(f, name), _block_part(base, name))
    others = {"gnss": [t.gnss.white_m, t.gnss.strip_offset_m, t.gnss.drift_m_per_s],
              "ins": [t.attitude.noise_deg, t.attitude.strip_offset_deg, t.attitude.walk_start_deg]}
    base_others = {"gnss": [t0.gnss.white_m, t0.gnss.strip_offset_m, t0.gnss.drift_m_per_s],
                   "ins": [t0.attitude.noise_deg, t0.attitude.strip_offset_deg, t0.attitude.walk_start_deg]}
    for group in ("gnss", "ins"):
        if not item.startswith(group):
            for a, b in zip(others[group], base_others[group]):
                np.testing.assert_array_equal(a, b)


def test_declared_bias_spread_covers_the_walk_start_and_the_first_strips_offset():
    start, strip = (0.01, 0.03, 0.02), (0.02, 0.01, 0.0)
    f = simulate(_settings(f"ins.bias_sigma_deg={list(start)}", f"ins.strip_offset_sigma_deg={list(strip)}"), 3)
    g = f.block.config.gnss_ins
    assert g.attitude_bias == "random-walk"
    expected = max(np.hypot(a, b) for a, b in zip(start, strip))  # the first image's bias: start + offset
    assert g.attitude_bias_sigma_deg == pytest.approx(expected, rel=1e-12)
    assert g.attitude_bias_sigma_deg > max(max(start), max(strip))


def test_a_constant_bias_without_walk_is_declared_as_the_strip_model():
    f = simulate(_settings("ins.bias_walk_deg_per_sqrt_s=0", "ins.strip_offset_sigma_deg=0"), 3)
    g = f.block.config.gnss_ins
    assert g.attitude_bias == "strip" and g.attitude_bias_walk_deg_per_sqrt_s == 0
    assert g.attitude_bias_sigma_deg == pytest.approx(max(f.settings.ins.bias_sigma_deg))


def test_zero_boresight_and_lever_arm_make_camera_and_body_coincide():
    f = simulate(_settings("mount.boresight_deg=0", "mount.lever_arm_m=0"), 4)
    M = MOUNT_MATRICES["nadir"]
    assert np.max(geodesic_angle_deg(f.truth.R_b2l @ M, f.truth.R_c2l)) < ROTATION_ATOL_DEG
    np.testing.assert_array_equal(f.truth.C_l, f.truth.reference_l)


@pytest.mark.parametrize("boresight", ["[3, -3, 3]", "[-2.5, 0.7, -3]"])
def test_large_boresights_of_any_sign(boresight):
    f = simulate(_settings(f"mount.boresight_deg={boresight}"), 1)
    B = np.swapaxes(f.truth.R_b2l @ MOUNT_MATRICES["nadir"], 1, 2) @ f.truth.R_c2l
    expected = boresight_from_paper_deg(*f.settings.mount.boresight_deg)
    assert np.max(geodesic_angle_deg(B, expected)) < ROTATION_ATOL_DEG


def test_blunders_are_flagged_and_far_from_the_truth():
    f = simulate(_settings("observations.blunder_fraction=0.02", "observations.sigma_px=0"), 2)
    t, obs = f.truth, f.block.observations
    assert t.blunder.sum() == round(0.02 * len(obs))
    moved = np.linalg.norm(obs.uv_px - t.uv_px, axis=1)
    assert np.all(moved[~t.blunder] == 0)
    assert np.all(moved[t.blunder] > 0)


def test_production_flight_has_check_points_only_and_the_same_system():
    cal = simulate(_settings(), 8)
    prod = simulate(_settings(), 8, production=True)
    assert prod.block.points.mask("gcp").sum() == 0
    assert prod.block.points.mask("check").sum() == prod.settings.production.check_points
    assert prod.block.config.cameras == cal.block.config.cameras
    np.testing.assert_array_equal(prod.block.config.mount.R_c2b, cal.block.config.mount.R_c2b)
    assert len(prod.plan.strips) == prod.settings.production.strips  # no cross strip by default
    # Centred offset_m away from the calibration block.
    d = cal.block.frame.local_from_geodetic(prod.block.frame.lat0_deg, prod.block.frame.lon0_deg,
                                            prod.block.frame.h0_m)
    np.testing.assert_allclose(d[:2], prod.settings.production.offset_m, atol=0.01)
    # Another flight: other errors.
    assert not np.allclose(prod.truth.attitude.walk_start_deg, cal.truth.attitude.walk_start_deg)


def test_terrain_higher_than_the_aircraft_allows_is_refused():
    with pytest.raises(InputError) as err:
        simulate(_settings("terrain.relief_m=900"), 0)
    assert err.value.column == "terrain.relief_m"


@pytest.mark.parametrize("name", ["uav-rtk", "survey"])
def test_other_presets_simulate(name):
    f = simulate(apply_overrides(preset(name), ["strips=3", "images_per_strip=6", "cross_strips=1"]), 0)
    assert len(f.block.images) >= 18 and len(f.block.observations) > 1000
    obs = f.block.observations
    img, pts = obs.image_index, _point_index(f)
    reprojected, _ = f.block.config.cameras[0].project(f.truth.R_c2l[img], f.truth.C_l[img], f.truth.point_xyz_l[pts])
    np.testing.assert_allclose(reprojected, f.truth.uv_px, atol=REPROJECTION_ATOL_PX)


def test_mount_table_matches_the_settings_choices():
    assert tuple(MOUNT_MATRICES) == MOUNTS
    for M in MOUNT_MATRICES.values():
        check_rotation(M)
    np.testing.assert_array_equal(MOUNT_MATRICES["nadir"], R_C2B_NADIR)


#: Level flight, no boresight: kappa in l follows the heading to within the Earth-curvature rotation (< 0.05 deg
#: over this block) and rounding.
KAPPA_ATOL_DEG = 0.05


@pytest.mark.parametrize("mount, kappa_plus_heading", [("nadir", 0.0), ("nadir-top-aft", 180.0),
                                                       ("nadir-x-forward", 90.0)])
def test_kappa_follows_the_heading_through_the_mount(mount, kappa_plus_heading):
    f = simulate(_settings(f"mount.nominal={mount}", "mount.boresight_deg=0", "dynamics.attitude_sigma_deg=0",
                           "dynamics.pitch_deg=0", "dynamics.wind_m_s=0", "plan.heading_deg=30"), 0)
    _, _, kappa = opk_deg_from_rot(f.truth.R_c2l)
    np.testing.assert_allclose(wrap_deg(kappa + f.plan.heading_l_deg - kappa_plus_heading), 0.0, atol=KAPPA_ATOL_DEG)


# ------------------------------------------------------------------------------------------------------ rigs
RIG_SMALL = ["strips=2", "images_per_strip=6", "cross_strips=1", "tie_per_image=60", "gcps=6", "check_points=4"]


@pytest.fixture(scope="module")
def rig():
    return simulate(apply_overrides(preset("oblique-rig"), RIG_SMALL + ["observations.sigma_px=0"]), 7)


def test_rig_has_one_gnss_ins_record_per_exposure_on_its_camera_rows(rig):
    images, truth, s = rig.block.images, rig.truth, rig.settings
    n_cam, n_exp = len(s.rig.cameras), len(rig.plan)
    assert len(images) == n_cam * n_exp and images.n_exposures == n_exp
    assert [c.name for c in rig.block.config.cameras] == list(s.rig.names)
    np.testing.assert_array_equal(images.exposure, np.repeat(np.arange(n_exp), n_cam))
    np.testing.assert_array_equal(images.camera, np.tile(np.arange(n_cam), n_exp))
    assert images.ids[:n_cam + 1].tolist() == [f"0001_{n}" for n in s.rig.names] + [f"0002_{s.rig.names[0]}"]
    ref = images.exposure_rows[images.exposure]
    for name in ("time_s", "strip", "position_l", "R_b2l", "lat_lon_h", "angles_deg", "sigma_position_m"):
        np.testing.assert_array_equal(getattr(images, name), getattr(images, name)[ref], err_msg=name)
    np.testing.assert_array_equal(images.time_s[images.exposure_rows], rig.plan.time_s)
    # The errors are drawn once per exposure, repeated on its rows.
    np.testing.assert_array_equal(truth.gnss.total_m, truth.gnss.total_m[ref])
    np.testing.assert_array_equal(truth.attitude.noise_deg, truth.attitude.noise_deg[ref])
    np.testing.assert_array_equal(truth.exposure, images.exposure)
    np.testing.assert_array_equal(truth.camera, images.camera)


def test_rig_camera_poses_are_body_mount_boresight_and_lever_arm(rig):
    truth, s, cam = rig.truth, rig.settings, rig.truth.camera
    assert [c.name for c in truth.cameras] == list(s.rig.names)
    for k, c in enumerate(truth.cameras):
        rows = cam == k
        np.testing.assert_array_equal(c.R_c2b, MOUNT_MATRICES[s.rig.cameras[k]])
        np.testing.assert_array_equal(c.boresight_deg, s.rig.boresights_deg[k])
        MB = c.R_c2b @ boresight_from_paper_deg(*c.boresight_deg)
        assert np.max(geodesic_angle_deg(truth.R_b2l[rows] @ MB, truth.R_c2l[rows])) < ROTATION_ATOL_DEG
        centre = truth.reference_l[rows] + np.einsum("nij,j->ni", truth.R_b2l[rows], c.lever_arm_m)
        np.testing.assert_allclose(truth.C_l[rows], centre, atol=POSITION_ATOL_M)
        # Declared: the nominal mount and the lever arm as measured, one [cameras.mount] per camera.
        m = rig.block.config.mount_of(k)
        np.testing.assert_array_equal(m.R_c2b, c.R_c2b)
        np.testing.assert_array_equal(m.lever_arm_m, np.add(c.lever_arm_m, s.mount.lever_arm_error_m))
    assert rig.block.config.mount is rig.block.config.mount_of(0)
    # One reference point per exposure, and it is the one the GNSS reports (plus its error).
    ref = rig.block.images.exposure_rows[truth.exposure]
    np.testing.assert_array_equal(truth.reference_l, truth.reference_l[ref])
    # The obliques look where their mounts say: the forward camera's axis leans towards the nose.
    forward = truth.cameras[[c.mount for c in truth.cameras].index("forward-45")]
    axis_l = truth.R_c2l[cam == 1] @ np.array([0.0, 0.0, -1.0])
    nose_l = truth.R_b2l[cam == 1][:, :, 0]
    tilt = np.degrees(np.arccos(-axis_l[:, 2]))
    assert forward.name == s.rig.names[1] and np.all(np.abs(tilt - 45.0) < 4.0)
    assert np.all(np.einsum("ni,ni->n", axis_l, nose_l) > 0.6)


def test_rig_measurements_are_the_true_projections_in_every_camera(rig):
    obs, truth, config = rig.block.observations, rig.truth, rig.block.config
    img, pts = obs.image_index, _point_index(rig)
    np.testing.assert_array_equal(obs.uv_px, truth.uv_px)
    cam = rig.block.images.camera[img]
    for k, camera in enumerate(config.cameras):
        sel = cam == k
        assert sel.sum() > 100, camera.name
        oracle = gtsam_project(camera, truth.R_c2l[img[sel]], truth.C_l[img[sel]], truth.point_xyz_l[pts[sel]])
        assert np.abs(oracle - obs.uv_px[sel]).max() < REPROJECTION_ATOL_PX, camera.name
    # A tie point seen by the nadir camera and by an oblique one is one point.
    ties = truth.point_roles[pts] == "tie"
    nadir = set(pts[ties & (cam == 0)].tolist())
    assert any(len(nadir & set(pts[ties & (cam == k)].tolist())) > 10 for k in range(1, len(config.cameras)))
    # Every GCP is seen twice or more, and the obliques see GCPs too.
    gcp = truth.point_roles[pts] == "gcp"
    assert np.bincount(pts[gcp]).max() >= 2 and np.any(gcp & (cam > 0))


def test_a_one_camera_rig_is_the_single_camera_flight():
    """The rig code and the single-camera code are one definition of the poses (centre from the reference point
    and the lever arm in body axes, camera = body x mount x boresight)."""
    base = _settings()
    one = apply_overrides(base, [f"rig.cameras=[{base.mount.nominal}]", "rig.names=[main]"])
    a, b = simulate(base, 4), simulate(one, 4)
    np.testing.assert_array_equal(a.truth.R_c2l, b.truth.R_c2l)
    np.testing.assert_array_equal(a.truth.C_l, b.truth.C_l)
    np.testing.assert_array_equal(a.block.observations.uv_px, b.block.observations.uv_px)
    np.testing.assert_array_equal(a.block.images.position_l, b.block.images.position_l)
    assert b.block.images.ids[0] == "0001_main" and a.block.images.ids[0] == "0001"


def test_block_gnss_offset_is_in_every_reported_position():
    offset = (1.5, -0.5, 10.0)
    f = simulate(_settings(f"gnss.offset_m={list(offset)}"), 6)
    truth, block = f.truth, f.block
    lat, lon, _ = block.frame.geodetic_from_local(truth.reference_l)
    err_enu = np.einsum("nji,nj->ni", block.frame.R_enu2l(lat, lon), block.images.position_l - truth.reference_l)
    sigma = np.asarray(f.settings.gnss.sigma_m)
    stderr = sigma / np.sqrt(len(err_enu))
    assert np.all(np.abs(err_enu.mean(axis=0) - offset) < 5 * stderr)
    np.testing.assert_allclose(err_enu - truth.gnss.white_m, np.broadcast_to(offset, err_enu.shape), atol=1e-6)
    np.testing.assert_array_equal(truth.gnss.block_offset_m, offset)
    # Nothing else changes: the same white noise and everything the sensors did not touch.
    base = simulate(_settings(), 6)
    np.testing.assert_array_equal(truth.gnss.white_m, base.truth.gnss.white_m)
    np.testing.assert_array_equal(block.observations.uv_px, base.block.observations.uv_px)
    np.testing.assert_array_equal(block.images.R_b2l, base.block.images.R_b2l)


@pytest.mark.parametrize("convention", ["rph-ned", "opk", "pok"])
def test_euler_form_errors_are_the_difference_of_the_reported_angles(tmp_path, convention):
    """With ins.error_form=euler, the roll/pitch/heading the project means (read back from images.csv in any
    convention, at the reported position) minus the true ones are exactly the drawn errors."""
    from iso.project import load_project
    from iso.geometry.rotations import rph_deg_from_rot
    from iso.simulate import write_flight

    f = simulate(_settings("ins.error_form=euler", f"ins.attitude={convention}", "ins.strip_offset_sigma_deg=0.01"), 2)
    block = load_project(write_flight(tmp_path / "p", f))
    lat, lon, _ = block.images.lat_lon_h.T
    R_n2l = np.reshape(block.frame.R_n2l(lat, lon), (-1, 3, 3))
    reported = np.column_stack(rph_deg_from_rot(np.swapaxes(R_n2l, 1, 2) @ block.images.R_b2l))
    true = np.column_stack(rph_deg_from_rot(np.swapaxes(R_n2l, 1, 2) @ f.truth.R_b2l))
    drawn = f.truth.attitude.bias_deg + f.truth.attitude.noise_deg
    assert f.truth.attitude.form == "euler"
    assert np.abs(wrap_deg(reported - true - drawn)).max() < 1e-8
    if convention == "rph-ned":
        assert np.abs(wrap_deg(block.images.angles_deg - true - drawn)).max() < 1e-8
    # The same draws as the body form: only how they are applied differs.
    body = simulate(_settings("ins.strip_offset_sigma_deg=0.01", f"ins.attitude={convention}"), 2)
    np.testing.assert_array_equal(body.truth.attitude.noise_deg, f.truth.attitude.noise_deg)
    np.testing.assert_array_equal(body.block.images.position_l, f.block.images.position_l)
    assert 0 < np.max(geodesic_angle_deg(body.block.images.R_b2l, f.block.images.R_b2l)) < 0.01
