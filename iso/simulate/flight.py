"""A whole simulated flight: plan, true trajectory, terrain, points, measurements, sensor errors -> a Block.

The physics (docs/DESIGN.md "The two GNSS/INS factors", CONVENTIONS.md §2):

* True body attitude ``R_b^l = R_n^l(P) R_b^n(roll, pitch, heading)``: level in NED at the aircraft, heading =
  planned track + crab + wander, pitch = cruise pitch + wander. True camera ``R_c^l = R_b^l M B`` (M the
  nominal mount, B the true boresight, exact, paper convention), centre C on the planned line + wander.
* GNSS/INS reference point ``X_A = C - R_b^l l`` (l the lever arm in body axes; :func:`iso.geometry.frames.
  reference_point_local`); reported ``X_A + R_enu^l(P) e`` with e the GNSS error (east, north, up at P).
* INS reports ``R~_b^l = R_b^l Exp(g + n)`` (g the attitude bias, n white noise, body axes), or with
  ``ins.error_form = "euler"`` roll/pitch/heading + g + n (:func:`iso.simulate.sensors.reported_attitude`); the
  project writer turns it into roll/pitch/heading in NED at the reported position (or ω-φ-κ through M).
* A rig (``rig.cameras``): one body trajectory and one GNSS/INS record per exposure; camera c has its own mount
  M_c, boresight B_c and lever arm l_c: ``R_c^l = R_b^l M_c B_c``, ``C_c = X_A + R_b^l l_c``
  (:func:`iso.geometry.frames.camera_centre_local`), with X_A from the first camera, whose centre flies the plan. Every
  camera sees the same terrain and points (a tie point seen by two cameras is one point). The Block has one
  images row per (exposure, camera), exposure-major, ids ``<exposure>_<camera name>``, the exposure's GNSS/INS
  record repeated on its rows.
* Measurements: the true points projected by the true cameras, with distortion, plus noise and blunders.
  Surveyed coordinates: true + survey error (east, north, up at the point).

Random streams: one ``numpy.random.Generator`` per concern (:data:`STREAMS`), spawned in a fixed order from the
seed and the kind of flight, so that switching one error off changes nothing else.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from iso.project.block import Block, GnssInsSettings, Images, Mount, Observations, Points, ProjectConfig
from iso.geometry.camera import Camera
from iso.errors import InputError
from iso.geometry.frames import LocalFrame, camera_centre_local, reference_point_local
from iso.geometry.rotations import angles_deg_from_rot, boresight_from_paper_deg, rot_from_rph_deg
from iso.simulate import sensors
from iso.simulate.plan import (FlightPlan, curvature_drop_m, footprint_per_height, make_plan, mount_matrix,
                               wind_vector_en)
from iso.simulate.scene import BlockArea, survey_layout, tie_candidates_xy
from iso.simulate.settings import Settings
from iso.simulate.terrain import Terrain, make_terrain
from iso.simulate.visibility import footprint_bounds_xy, measured_pairs

FLIGHTS = ("calibration", "production")
STREAMS = ("dynamics", "terrain", "layout", "ties", "gnss", "ins_bias", "ins_noise", "image", "blunders", "survey")
#: Tie-point candidates drawn per wanted observation before thinning to ``points.tie_per_image``.
TIE_OVERSAMPLE = 2.0
#: σ written to project.toml where the simulated one is 0 (a stochastic model needs σ > 0).
DECLARED_FLOOR_M, DECLARED_FLOOR_DEG, DECLARED_FLOOR_PX = 0.001, 1e-4, 0.01
#: The terrain's relief must stay below this fraction of the lowest flying height.
MAX_RELIEF_PER_HEIGHT = 0.5


@dataclass(frozen=True)
class CameraTruth:
    """One camera of the flight as it really is: its name, nominal mount (``mount`` its name, ``R_c2b`` the
    matrix), true boresight (paper convention, deg) and lever arm (camera centre minus GNSS/INS reference point,
    body axes, m). Without a rig, the one camera of ``mount.*``, named ``main``."""

    name: str
    mount: str
    R_c2b: np.ndarray
    boresight_deg: np.ndarray
    lever_arm_m: np.ndarray


@dataclass(frozen=True)
class Truth:
    """What really happened. Per image row of the Block (one per exposure without a rig): true camera
    ``R_c2l``/``C_l``, body ``R_b2l``, reference point ``reference_l``, its ``exposure`` and ``camera`` (indices);
    the GNSS and INS errors applied (per row; the strip parts per strip); per point (surveyed first, then ties):
    id, role ('gcp', 'check', 'tie') and true ``xyz_l``; per observation (Block order): the true pixel and a
    blunder flag; per camera (:class:`CameraTruth`): its true mount, boresight and lever arm."""

    R_c2l: np.ndarray
    C_l: np.ndarray
    R_b2l: np.ndarray
    reference_l: np.ndarray
    gnss: sensors.GnssErrors
    attitude: sensors.AttitudeErrors
    point_ids: np.ndarray
    point_roles: np.ndarray
    point_xyz_l: np.ndarray
    survey_error_m: np.ndarray
    uv_px: np.ndarray
    blunder: np.ndarray
    exposure: np.ndarray
    camera: np.ndarray
    cameras: tuple[CameraTruth, ...]


@dataclass(frozen=True)
class SimulatedFlight:
    """A flight's project (``block``), its truth, and how it was made."""

    kind: str
    seed: int
    settings: Settings
    plan: FlightPlan
    terrain: Terrain
    block: Block
    truth: Truth

    @property
    def mount_matrix(self) -> np.ndarray:
        """The nominal mount of the (first) camera."""
        return self.truth.cameras[0].R_c2b

    @property
    def is_rig(self) -> bool:
        return bool(self.settings.rig.cameras)


def camera_from_settings(settings: Settings, name: str = "main", focal_mm: float | None = None) -> Camera:
    c = settings.camera
    return Camera.from_focal_mm(name, c.width_px, c.height_px, c.focal_mm if focal_mm is None else focal_mm,
                                c.pixel_mm, (c.width_px - 1) / 2.0 + c.cx_offset_px,
                                (c.height_px - 1) / 2.0 + c.cy_offset_px, k1=c.k1, k2=c.k2, k3=c.k3, p1=c.p1, p2=c.p2)


def rig_cameras(settings: Settings) -> tuple[tuple[CameraTruth, ...], tuple[Camera, ...]]:
    """The true cameras of the flight and their intrinsics: the rig's (``rig.*``), or the one camera of
    ``mount.*`` and ``camera.*`` named ``main``."""
    rig, mount = settings.rig, settings.mount
    if not rig.cameras:
        truth = CameraTruth("main", mount.nominal, mount_matrix(mount.nominal), np.asarray(mount.boresight_deg, float),
                            np.asarray(mount.lever_arm_m, float))
        return (truth,), (camera_from_settings(settings),)
    n = len(rig.cameras)
    boresights = rig.boresights_deg or (mount.boresight_deg,) * n
    levers = rig.lever_arms_m or (mount.lever_arm_m,) * n
    focals = rig.focal_mm or (settings.camera.focal_mm,) * n
    truths = tuple(CameraTruth(name, m, mount_matrix(m), np.asarray(b, float), np.asarray(lv, float))
                   for name, m, b, lv in zip(rig.camera_names, rig.cameras, boresights, levers))
    return truths, tuple(camera_from_settings(settings, t.name, f) for t, f in zip(truths, focals))


def reference_camera_settings(settings: Settings):
    """``camera.*`` with the focal length of the first camera of the rig: what the plan is made for."""
    if settings.rig.cameras and settings.rig.focal_mm:
        return dataclasses.replace(settings.camera, focal_mm=settings.rig.focal_mm[0])
    return settings.camera


def _streams(seed: int, kind: str) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed, spawn_key=(FLIGHTS.index(kind),)).spawn(len(STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}


def _flight_plan_settings(settings: Settings, production: bool):
    if not production:
        return settings.plan
    p = settings.production
    return dataclasses.replace(settings.plan, strips=p.strips, images_per_strip=p.images_per_strip,
                               cross_strips=p.cross_strips, extra_heights_agl_m=())


def _frame(settings: Settings, production: bool) -> LocalFrame:
    site = settings.site
    frame = LocalFrame(site.lat_deg, site.lon_deg, site.ground_h_m)
    if not production:
        return frame
    e, n = settings.production.offset_m
    lat, lon, _ = frame.geodetic_from_local([e, n, -float(curvature_drop_m([e, n]))])
    return LocalFrame(float(lat), float(lon), site.ground_h_m)


def _check_relief(settings: Settings, plan) -> None:
    heights = [plan.height_agl_m, *plan.extra_heights_agl_m] + ([plan.cross_height_agl_m] if plan.cross_strips and
                                                                  plan.cross_height_agl_m else [])
    if settings.terrain.relief_m >= MAX_RELIEF_PER_HEIGHT * min(heights):
        raise InputError(f"must be below {MAX_RELIEF_PER_HEIGHT:g} x the lowest flying height ({min(heights)} m), "
                         f"got {settings.terrain.relief_m}", column="terrain.relief_m")


def _true_trajectory(plan: FlightPlan, settings: Settings, frame: LocalFrame, rng: np.random.Generator):
    """True body rotations R_b^l (N, 3, 3) and camera centres C_l (N, 3)."""
    dyn = settings.dynamics
    wander_pos = sensors.gauss_markov(plan.time_s, dyn.position_sigma_m, dyn.correlation_s, rng)
    wander_att = sensors.gauss_markov(plan.time_s, dyn.attitude_sigma_deg, dyn.correlation_s, rng)
    C_l = plan.position_l + wander_pos
    lat, lon, _ = frame.geodetic_from_local(C_l)
    R_n2l = np.reshape(frame.R_n2l(lat, lon), (-1, 3, 3))
    psi_l = np.radians(plan.heading_l_deg + wander_att[:, 2])
    forward_l = np.column_stack([np.sin(psi_l), np.cos(psi_l), np.zeros_like(psi_l)])
    forward_n = np.einsum("nji,nj->ni", R_n2l, forward_l)  # R_n^l(P)^T: the heading in NED at P
    heading_deg = np.degrees(np.arctan2(forward_n[:, 1], forward_n[:, 0]))
    R_b2n = rot_from_rph_deg(wander_att[:, 0], dyn.pitch_deg + wander_att[:, 1], heading_deg)
    return R_n2l @ R_b2n, C_l


def _block_area(plan: FlightPlan, n_parallel: int) -> BlockArea:
    """The rectangle under the exposure centres of the first ``n_parallel`` strips: across, from the first to the
    last strip; along, the stretch that every one of them covers (up- and downwind strips differ in length)."""
    first = plan.strips[0]
    t = math.radians(first.track_deg)
    along, across = np.array([math.sin(t), math.cos(t)]), np.array([math.cos(t), -math.sin(t)])
    s_lo, s_hi, q_lo, q_hi = -np.inf, np.inf, np.inf, -np.inf
    for k in range(n_parallel):
        xy = plan.position_l[plan.strip_index == k, :2]
        s, q = xy @ along, xy @ across
        s_lo, s_hi = max(s_lo, s.min()), min(s_hi, s.max())
        q_lo, q_hi = min(q_lo, q.min()), max(q_hi, q.max())
    centre = along * (s_hi + s_lo) / 2 + across * (q_hi + q_lo) / 2
    half_along = max((s_hi - s_lo) / 2, 1.0)
    return BlockArea(centre, along, across, half_along, max((q_hi - q_lo) / 2, half_along / 10))


def _footprints(cameras, cam, R_c2l, C_l, z_min: float, z_max: float) -> np.ndarray:
    """Per image row, the box on the ground it sees between two heights (footprint_bounds_xy, camera by camera)."""
    if len(cameras) == 1:
        return footprint_bounds_xy(cameras[0], R_c2l, C_l, z_min, z_max)
    out = np.empty((len(C_l), 4))
    for k, camera in enumerate(cameras):
        rows = cam == k
        out[rows] = footprint_bounds_xy(camera, R_c2l[rows], C_l[rows], z_min, z_max)
    return out


def _measured(cameras, cam, R_c2l, C_l, X, bounds, margin_px):
    """measured_pairs over every camera: (image row, point, uv), sorted by image row, then point."""
    if len(cameras) == 1:
        return measured_pairs(cameras[0], R_c2l, C_l, X, bounds, margin_px)
    parts = []
    for k, camera in enumerate(cameras):
        rows = np.flatnonzero(cam == k)
        img, pts, uv = measured_pairs(camera, R_c2l[rows], C_l[rows], X, bounds[rows], margin_px)
        parts.append((rows[img], pts, uv))
    img, pts, uv = (np.concatenate([p[j] for p in parts]) for j in range(3))
    order = np.lexsort((pts, img))
    return img[order], pts[order], uv[order].reshape(-1, 2)


def _tie_points(settings: Settings, rig, cameras, cam, R_c2l, C_l, bounds, terrain: Terrain, rng):
    """Tie points (P, 3) in l and their measurements (image, point, uv), thinned to the wanted density. The
    candidates' density is that of the first camera's nadir footprint; every camera measures what it sees."""
    k = settings.points.tie_per_image
    empty = (np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)))
    if k == 0:
        return empty
    t_box = terrain.bounds
    box = (max(bounds[:, 0].min(), t_box[0]), max(bounds[:, 1].min(), t_box[1]),
           min(bounds[:, 2].max(), t_box[2]), min(bounds[:, 3].max(), t_box[3]))
    along, across = footprint_per_height(reference_camera_settings(settings), rig[0].mount)
    C_ref = C_l[cam == 0]
    height = C_ref[:, 2] - terrain.height_l(C_ref[:, :2])
    footprint_m2 = float(np.mean(along * across * height**2))
    count = int(math.ceil(TIE_OVERSAMPLE * k * (box[2] - box[0]) * (box[3] - box[1]) / footprint_m2))
    xy = tie_candidates_xy(box, count, rng)
    X = np.column_stack([xy, terrain.height_l(xy)])
    img, pts, uv = _measured(cameras, cam, R_c2l, C_l, X, bounds, settings.points.edge_margin_px)
    views = np.bincount(pts, minlength=count)
    good = np.flatnonzero(views >= settings.points.tie_min_views)
    per_image = views[good].sum() / len(C_l)
    if per_image > k:
        good = np.sort(rng.choice(good, size=int(round(len(good) * k / per_image)), replace=False))
    new_index = np.full(count, -1)
    new_index[good] = np.arange(len(good))
    keep = new_index[pts] >= 0
    return X[good], img[keep], new_index[pts[keep]], uv[keep]


def enu_at_point_to_local(frame: LocalFrame, xyz_l: np.ndarray, enu: np.ndarray) -> np.ndarray:
    """Vectors ``enu`` (N, 3) given in east/north/up at the points ``xyz_l`` (N, 3) -> l components."""
    if len(xyz_l) == 0:
        return np.zeros((0, 3))
    lat, lon, _ = frame.geodetic_from_local(xyz_l)
    return np.einsum("nij,nj->ni", np.reshape(frame.R_enu2l(lat, lon), (-1, 3, 3)), enu)


def _ids(prefix: str, n: int, width: int) -> list[str]:
    width = max(width, len(str(n)))
    return [f"{prefix}{i + 1:0{width}d}" for i in range(n)]


def _declared_bias(settings: Settings) -> tuple[str, float, float]:
    """What project.toml declares of the simulated INS bias: (model, sigma_deg, walk_deg_per_sqrt_s).

    The bias at the first image is the walk's start plus the first strip's offset, so the declared spread is
    ``sqrt(start^2 + strip^2)``, the largest over the axes (the format has one number). The declared walk is the
    simulated one: offsets redrawn after the turns (a jump of sqrt(2) sigma_strip) are covered by it only where
    ``q^2 * turn time >= 2 sigma_strip^2``; the presets leave strip offsets off for that reason. "auto" declares
    the random walk if there is one, else "strip" for a constant bias or strip offsets (a walk of 0 is no walk).
    """
    ins = settings.ins
    spread = float(np.max(np.hypot(ins.bias_sigma_deg, ins.strip_offset_sigma_deg)))
    walk = max(ins.bias_walk_deg_per_sqrt_s)
    model = ins.bias_model
    if model == "auto":
        model = "random-walk" if walk > 0 else \
            "strip" if max(ins.bias_sigma_deg) > 0 or max(ins.strip_offset_sigma_deg) > 0 else "none"
    return model, spread, walk


def _terrain_under(settings: Settings, cameras, cam, R_c2l, C_l, rng) -> tuple[Terrain, np.ndarray]:
    """A terrain under every footprint, and each image's footprint box on it (N, 4)."""
    relief = settings.terrain.relief_m
    rough = _footprints(cameras, cam, R_c2l, C_l, -relief, relief)
    corners = np.array([[rough[:, 0].min(), rough[:, 1].min()], [rough[:, 2].max(), rough[:, 3].max()]])
    rough = _footprints(cameras, cam, R_c2l, C_l, -relief - float(curvature_drop_m(corners).max()), relief)
    terrain = make_terrain(settings.terrain, (rough[:, 0].min(), rough[:, 1].min(), rough[:, 2].max(),
                                              rough[:, 3].max()), rng)
    return terrain, _footprints(cameras, cam, R_c2l, C_l, float(terrain.z_l.min()), float(terrain.z_l.max()))


def _points_and_measurements(settings: Settings, production: bool, plan: FlightPlan, plan_settings, rig, cameras,
                             cam, R_c2l, C_l, terrain: Terrain, bounds, rng):
    """Surveyed points then tie points: ids, roles, true xyz_l; and the measurements (image, point index, true
    uv), sorted by image then point."""
    n_gcp = 0 if production else settings.points.gcps
    n_chk = settings.production.check_points if production else settings.points.check_points
    gcp_xy, chk_xy = survey_layout(n_gcp, n_chk, _block_area(plan, plan_settings.strips), rng["layout"])
    surveyed_xy = np.vstack([gcp_xy, chk_xy])
    surveyed = np.column_stack([surveyed_xy, terrain.height_l(surveyed_xy)])
    s_img, s_pts, s_uv = _measured(cameras, cam, R_c2l, C_l, surveyed, bounds, settings.points.edge_margin_px)
    ties, t_img, t_pts, t_uv = _tie_points(settings, rig, cameras, cam, R_c2l, C_l, bounds, terrain, rng["ties"])
    ids = np.array(_ids("G", n_gcp, 2) + _ids("C", n_chk, 2) + _ids("T", len(ties), 6), dtype=object)
    roles = np.array(["gcp"] * n_gcp + ["check"] * n_chk + ["tie"] * len(ties), dtype=object)
    img = np.concatenate([s_img, t_img])
    pts = np.concatenate([s_pts, t_pts + len(surveyed)])
    uv = np.vstack([s_uv, t_uv])
    order = np.lexsort((pts, img))
    return ids, roles, np.vstack([surveyed, ties]), len(surveyed), img[order], pts[order], uv[order]


def simulate(settings: Settings, seed: int, *, production: bool = False) -> SimulatedFlight:
    """Simulate the calibration flight of ``settings`` (or, with ``production``, its production flight)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"the seed must be an integer >= 0, got {seed!r}", column="seed")
    kind = FLIGHTS[int(production)]
    rng = _streams(int(seed), kind)
    plan_settings = _flight_plan_settings(settings, production)
    _check_relief(settings, plan_settings)
    frame = _frame(settings, production)
    rig, cameras = rig_cameras(settings)
    n_cam = len(rig)

    # What happened: the flight, the ground, the points and what the cameras saw of them.
    plan = make_plan(plan_settings, reference_camera_settings(settings), rig[0].mount,
                     wind_vector_en(settings.dynamics.wind_m_s, settings.dynamics.wind_from_deg))
    R_b2l_e, C_first = _true_trajectory(plan, settings, frame, rng["dynamics"])  # per exposure
    reference_e = reference_point_local(C_first, R_b2l_e, rig[0].lever_arm_m)
    n_exp = len(plan)
    exposure = np.repeat(np.arange(n_exp), n_cam)  # image rows: exposure-major, then camera
    cam = np.tile(np.arange(n_cam), n_exp)
    M = np.stack([c.R_c2b for c in rig])
    B = np.stack([boresight_from_paper_deg(*c.boresight_deg) for c in rig])
    R_b2l, reference = R_b2l_e[exposure], reference_e[exposure]
    R_c2l = R_b2l @ M[cam] @ B[cam]
    C_l = C_first[exposure]
    others = cam != 0
    if others.any():
        lever = np.stack([c.lever_arm_m for c in rig])[cam[others]]
        C_l[others] = camera_centre_local(reference[others], R_b2l[others], lever)
    terrain, bounds = _terrain_under(settings, cameras, cam, R_c2l, C_l, rng["terrain"])
    ids, roles, X_true, n_surveyed, img, pts, uv_true = _points_and_measurements(
        settings, production, plan, plan_settings, rig, cameras, cam, R_c2l, C_l, terrain, bounds, rng)

    # What the sensors and the surveyor made of it.
    obs = settings.observations
    uv = uv_true + sensors.image_noise_px(len(uv_true), obs.sigma_px, rng["image"])
    uv, blunder = sensors.blunders(uv, obs.blunder_fraction, obs.blunder_min_px, obs.blunder_max_px,
                                   cameras[0].width_px, cameras[0].height_px, rng["blunders"])
    n_strips = len(plan.strips)
    gnss = sensors.gnss_errors(plan.time_s, plan.strip_index, n_strips, settings.gnss, rng["gnss"])
    attitude = sensors.attitude_errors(plan.time_s, plan.strip_index, n_strips, settings.ins, rng["ins_bias"],
                                       rng["ins_noise"])
    survey_err = sensors.survey_errors_m(n_surveyed, settings.points.sigma_m, rng["survey"])
    if not settings.points.survey_noise:
        survey_err = np.zeros_like(survey_err)
    reported_e = reference_e + enu_at_point_to_local(frame, reference_e, gnss.total_m)
    R_n2l_reported = None
    if attitude.form == "euler":
        lat, lon, _ = frame.geodetic_from_local(reported_e)
        R_n2l_reported = np.reshape(frame.R_n2l(lat, lon), (-1, 3, 3))
    R_b2l_ins_e = sensors.reported_attitude(R_b2l_e, R_n2l_reported, attitude)
    surveyed = X_true[:n_surveyed]
    surveyed_l = surveyed + enu_at_point_to_local(frame, surveyed, survey_err)

    block = _block(settings, kind, frame, rig, cameras, plan, exposure, cam, reported_e, R_b2l_ins_e,
                   ids[:n_surveyed], roles[:n_surveyed], surveyed_l, img, ids[pts], uv)
    truth = Truth(R_c2l, C_l, R_b2l, reference, _gnss_rows(gnss, exposure), _attitude_rows(attitude, exposure), ids,
                  roles, X_true, survey_err, uv_true, blunder, exposure, cam, rig)
    return SimulatedFlight(kind, int(seed), settings, plan, terrain, block, truth)


def _gnss_rows(g: sensors.GnssErrors, exposure) -> sensors.GnssErrors:
    """The per-exposure GNSS errors on the image rows (strip parts stay per strip)."""
    return dataclasses.replace(g, white_m=g.white_m[exposure], total_m=g.total_m[exposure])


def _attitude_rows(a: sensors.AttitudeErrors, exposure) -> sensors.AttitudeErrors:
    return dataclasses.replace(a, walk_deg=a.walk_deg[exposure], bias_deg=a.bias_deg[exposure],
                               noise_deg=a.noise_deg[exposure])


def _image_ids(n_exp: int, names: list[str] | None) -> list[str]:
    """``0001``, ``0002``, ... per exposure; with a rig ``0001_<camera name>`` per (exposure, camera)."""
    exposures = _ids("", n_exp, 4)
    if names is None:
        return exposures
    return [f"{e}_{name}" for e in exposures for name in names]


def _block(settings: Settings, kind, frame: LocalFrame, rig, cameras, plan: FlightPlan, exposure, cam, reported_e,
           R_b2l_ins_e, point_ids, point_roles, surveyed_l, obs_image, obs_point, obs_uv) -> Block:
    """The project as a user would have it: what the sensors reported, in the local frame. The declared σ are the
    simulated ones (floored where 0); for opk/pok attitudes the roll/pitch/heading σ stand for ω/φ/κ. Each
    camera's declared mount: its nominal mount, its lever arm as measured (true + ``mount.lever_arm_error_m``)
    and ``mount``'s σ and a priori boresight; the project's ``[mount]`` is the first camera's."""
    site, mount, gnss, ins = settings.site, settings.mount, settings.gnss, settings.ins
    model, spread, walk = _declared_bias(settings)
    gnss_ins = GnssInsSettings(
        position_crs=gnss.crs, attitude=ins.attitude,
        position_sigma_m=np.maximum(gnss.sigma_m, DECLARED_FLOOR_M),
        attitude_sigma_deg=np.maximum(ins.sigma_deg, DECLARED_FLOOR_DEG),
        attitude_bias=model, attitude_bias_sigma_deg=spread, attitude_bias_walk_deg_per_sqrt_s=walk)
    mounts = tuple(Mount(R_c2b=c.R_c2b, lever_arm_m=np.add(c.lever_arm_m, mount.lever_arm_error_m),
                         lever_arm_sigma_m=mount.lever_arm_sigma_m,
                         boresight_deg=np.asarray(mount.boresight_prior_deg),
                         boresight_sigma_deg=mount.boresight_sigma_deg) for c in rig)
    config = ProjectConfig(
        name=f"{settings.preset}-{kind}", cameras=cameras, mount=mounts[0], gnss_ins=gnss_ins,
        origin=(frame.lat0_deg, frame.lon0_deg, frame.h0_m), output_crs=site.output_crs,
        points_crs=site.points_crs, sigma_px=max(settings.observations.sigma_px, DECLARED_FLOOR_PX), mounts=mounts)
    n = len(exposure)
    lat, lon, h = frame.geodetic_from_local(reported_e)
    if ins.attitude == "rph-ned":
        R_att = (np.swapaxes(np.reshape(frame.R_n2l(lat, lon), (-1, 3, 3)), -1, -2) @ R_b2l_ins_e)[exposure]
    else:
        xyz = np.reshape(frame.crs_from_local(gnss.crs, reported_e), (-1, 3))
        M = np.stack([m.R_c2b for m in mounts])[cam]
        R_att = (np.swapaxes(np.reshape(frame.R_crs2l(gnss.crs, xyz), (-1, 3, 3)), -1, -2) @ R_b2l_ins_e)[exposure] @ M
    angles = np.column_stack(angles_deg_from_rot(ins.attitude, R_att))
    lat_lon_h = np.column_stack([lat, lon, h])[exposure]
    names = [c.name for c in cameras] if settings.rig.cameras else None
    images = Images(
        ids=np.array(_image_ids(len(plan), names), dtype=object), time_s=plan.time_s[exposure],
        strip=plan.strip_names[exposure], camera=cam, position_l=reported_e[exposure], lat_lon_h=lat_lon_h,
        angles_deg=angles, R_b2l=R_b2l_ins_e[exposure], sigma_position_m=np.tile(gnss_ins.position_sigma_m, (n, 1)),
        sigma_attitude_deg=np.tile(gnss_ins.attitude_sigma_deg, (n, 1)), exposure=exposure)
    xyz_crs = np.reshape(frame.crs_from_local(site.points_crs, surveyed_l), (-1, 3)) if len(surveyed_l) else \
        np.zeros((0, 3))
    points = Points(ids=point_ids, role=point_roles, xyz_l=surveyed_l, xyz_crs=xyz_crs,
                    sigma_m=np.tile(np.maximum(settings.points.sigma_m, DECLARED_FLOOR_M), (len(point_ids), 1)))
    observations = Observations(image_index=obs_image, point_id=obs_point, uv_px=obs_uv,
                                sigma_px=np.full(len(obs_image), config.sigma_px))
    return Block(config, frame, images, points, observations)
