"""A small seeded calibration flight with tie points, for the ISO adjustment tests (independent of iso.simulate).

Parallel strips in alternating directions plus cross strips over gentle hills, a camera with distortion on a
nadir mount, GCPs and check points on a jittered grid, tie points spread uniformly over the ground. Truth:
``R_c^l = R_b^l M B``, ``C = X_A + R_b^l l``. Measurements, each drawn from the ``numpy.random.Generator``:

* INS: ``R~_b^l = R_b^l Exp(g(t) + n)``, n white in body axes (σ per axis), g a random walk in time from
  ``N(0, bias_start_sigma)`` with strength q, plus an optional constant offset per strip;
* GNSS: the reference point ``X_A`` + white noise + an optional constant shift per strip;
* pixels: projected through :meth:`iso.geometry.camera.Camera.project` + Gaussian noise; survey: truth + Gaussian noise.

With every optional error at 0 the stochastic model of :func:`iso.adjust.adjust_block` with ``attitude_noise =
'body'`` matches the simulation exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.geometry.camera import Camera
from iso.geometry.rotations import R_C2B_NADIR, T_NED_ENU, boresight_from_paper_deg, exp_so3, rph_deg_from_rot, rot_from_rph_deg

CAMERA = Camera("synthetic", 4000, 3000, 3500.0, 2003.5, 1496.0, k1=-0.05, k2=0.01, p1=1e-4, p2=-5e-5)
ORIGIN = (26.25, 105.93, 1300.0)


@dataclass
class IsoFlight:
    block: object
    boresight_deg: np.ndarray
    lever_arm_m: np.ndarray
    R_c2l: np.ndarray
    C_l: np.ndarray
    bias_rad: np.ndarray          # (N, 3) true attitude bias of each exposure (walk + strip offset)
    bias_strip_rad: np.ndarray    # (S, 3) the strip offsets in it
    gnss_shift_m: np.ndarray      # (S, 3) true GNSS shift of each strip
    point_ids: np.ndarray         # every point, surveyed and tie
    point_xyz_l: np.ndarray
    camera: Camera                # the true intrinsics


def terrain(x, y):
    return 8.0 * np.sin(x / 150.0) * np.cos(y / 110.0) + 0.01 * x


def _lines(n_strips, images_per_strip, cross_strips, base, spacing):
    """(x, y, heading_deg, strip) of every exposure in the order flown."""
    rows = []
    for s in range(n_strips):
        y = (s - (n_strips - 1) / 2) * spacing
        east = s % 2 == 0
        for k in range(images_per_strip):
            x = (k - (images_per_strip - 1) / 2) * base
            rows.append((x if east else -x, y, 90.0 if east else 270.0, s))
    half_y = (n_strips - 1) / 2 * spacing + base
    n_cross = max(3, int(round(2 * half_y / base)) + 1)
    for c in range(cross_strips):
        x = (c - (cross_strips - 1) / 2) * spacing
        north = c % 2 == 0
        for k in range(n_cross):
            y = -half_y + k * 2 * half_y / (n_cross - 1)
            rows.append((x, y if north else -y, 0.0 if north else 180.0, n_strips + c))
    return np.array(rows)


def _visible(camera, R_c2l, C, X, margin_px=10.0):
    """For each image the indices of the points it sees and their exact pixels (grid index on x, y)."""
    cell = 0.7 * np.hypot(camera.width_px, camera.height_px) / camera.focal_px * float(np.max(C[:, 2] - X[:, 2].min()))
    ij = np.floor(X[:, :2] / cell).astype(np.int64)
    buckets: dict[tuple[int, int], list[int]] = {}
    for p, key in enumerate(map(tuple, ij.tolist())):
        buckets.setdefault(key, []).append(p)
    out = []
    for i in range(len(C)):
        ci, cj = np.floor(C[i, :2] / cell).astype(np.int64)
        cand = [p for di in (-1, 0, 1) for dj in (-1, 0, 1) for p in buckets.get((ci + di, cj + dj), [])]
        cand = np.array(cand, dtype=np.int64)
        uv, front = camera.project(R_c2l[i], C[i], X[cand])
        ok = front & camera.contains(np.where(front[:, None], uv, -1e9), margin_px)
        out.append((cand[ok], uv[ok]))
    return out


def make_iso_flight(rng: np.random.Generator, *, n_strips=4, images_per_strip=10, cross_strips=1, height_m=300.0,
                    forward_overlap=0.7, side_overlap=0.4, exposure_s=2.0, turn_s=60.0, obs_per_image=120,
                    gcp_spacing_m=None, check_every=3, boresight_deg=(0.4, -0.7, 0.9),
                    lever_arm_m=(0.15, -0.05, -0.30), sigma_px=0.5, sigma_att_deg=(0.01, 0.01, 0.02),
                    sigma_pos_m=(0.03, 0.03, 0.05), sigma_gcp_m=(0.02, 0.02, 0.03), bias_start_sigma_deg=0.0,
                    bias_walk_deg_per_sqrt_s=0.0, bias_strip_sigma_deg=0.0, gnss_strip_sigma_m=0.0,
                    attitude_bias="none", model_bias_sigma_deg=0.01, model_walk_deg_per_sqrt_s=0.0005,
                    lever_arm_sigma_m=0.0, wander_deg=(1.0, 1.0, 1.0), camera: Camera = CAMERA,
                    white_noise: bool = True, lever_arm_prior_m=None, camera_prior: Camera | None = None,
                    blunder_fraction: float = 0.0, blunder_px: float = 30.0) -> IsoFlight:
    """The flight (see the module docstring). ``white_noise=False`` leaves out the white noise of every
    measurement (pixels, INS, GNSS, survey) but keeps the systematic errors (bias, strip shifts) and the declared
    σ: at the truth every factor's error is then zero. ``lever_arm_prior_m`` / ``camera_prior``: what the project
    declares (default: the truth). ``blunder_fraction`` of the tie measurements move by ``blunder_px``."""
    from iso.project.block import Block, GnssInsSettings, Images, Mount, Observations, Points, ProjectConfig
    from iso.geometry.frames import LocalFrame

    M = R_C2B_NADIR
    B = boresight_from_paper_deg(*boresight_deg)
    lever = np.asarray(lever_arm_m, dtype=float)
    along = camera.height_px / camera.focal_px * height_m
    across = camera.width_px / camera.focal_px * height_m
    plan = _lines(n_strips, images_per_strip, cross_strips, (1 - forward_overlap) * along,
                  (1 - side_overlap) * across)
    n = len(plan)
    strip = plan[:, 3].astype(int)
    dt = np.full(n, exposure_s)
    dt[0] = 0.0
    dt[1:][strip[1:] != strip[:-1]] = turn_s
    time_s = 1000.0 + np.cumsum(dt)

    wander = np.asarray(wander_deg, dtype=float)
    rph = np.column_stack([rng.normal(0, wander[0], n), rng.normal(0, wander[1], n),
                           plan[:, 2] + rng.normal(0, wander[2], n)])
    R_b2l = T_NED_ENU @ rot_from_rph_deg(*rph.T)  # level tangent plane at the origin (the block is small)
    X_A = np.column_stack([plan[:, 0], plan[:, 1], height_m + rng.normal(0, 1.0, n)])
    C = X_A + R_b2l @ lever
    R_c2l = R_b2l @ M @ B

    # ground points: tie points uniformly over the imaged area, surveyed points on a grid
    lo = plan[:, :2].min(axis=0) - 0.6 * max(along, across)
    hi = plan[:, :2].max(axis=0) + 0.6 * max(along, across)
    n_tie = int(obs_per_image * np.prod(hi - lo) / (along * across))
    xy = rng.uniform(lo, hi, (n_tie, 2))
    tie_X = np.column_stack([xy, terrain(xy[:, 0], xy[:, 1])])
    spacing = gcp_spacing_m or 0.9 * min(along, across)
    glo = plan[:, :2].min(axis=0)
    ghi = plan[:, :2].max(axis=0)
    gx, gy = np.meshgrid(np.arange(glo[0], ghi[0] + 1, spacing), np.arange(glo[1], ghi[1] + 1, spacing))
    gxy = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.1, 0.1, (gx.size, 2)) * spacing
    sur_X = np.column_stack([gxy, terrain(gxy[:, 0], gxy[:, 1])])
    n_sur = len(sur_X)
    X = np.vstack([sur_X, tie_X])
    ids = np.array([f"S{j:03d}" for j in range(n_sur)] + [f"T{j:06d}" for j in range(n_tie)], dtype=object)
    role = np.array(["check" if (j % check_every == check_every - 1) else "gcp" for j in range(n_sur)], dtype=object)

    seen = _visible(camera, R_c2l, C, X)
    obs_img = np.concatenate([np.full(len(p), i) for i, (p, _) in enumerate(seen)])
    obs_pt = np.concatenate([p for p, _ in seen])
    obs_uv = np.vstack([uv for _, uv in seen])
    counts = np.bincount(obs_pt, minlength=len(X))
    keep = (obs_pt < n_sur) | (counts[obs_pt] >= 2)
    obs_img, obs_pt, obs_uv = obs_img[keep], obs_pt[keep], obs_uv[keep]
    on = 1.0 if white_noise else 0.0
    obs_uv = obs_uv + on * rng.normal(0, sigma_px, obs_uv.shape)
    if blunder_fraction > 0:  # (no draws otherwise: the other realisations stay as they were)
        blunder = (rng.uniform(size=len(obs_uv)) < blunder_fraction) & (obs_pt >= n_sur)
        angle = rng.uniform(0, 2 * np.pi, int(blunder.sum()))
        obs_uv[blunder] += blunder_px * np.column_stack([np.cos(angle), np.sin(angle)])

    # INS and GNSS errors
    n_s = int(strip.max()) + 1
    q = np.radians(bias_walk_deg_per_sqrt_s)
    steps = rng.normal(size=(n, 3)) * q * np.sqrt(dt)[:, None]
    steps[0] = rng.normal(size=3) * np.radians(bias_start_sigma_deg)
    strip_offset = rng.normal(size=(n_s, 3)) * np.radians(bias_strip_sigma_deg)
    bias = np.cumsum(steps, axis=0) + strip_offset[strip]
    noise = on * rng.normal(size=(n, 3)) * np.radians(np.asarray(sigma_att_deg, dtype=float))
    R_ins = R_b2l @ exp_so3(bias + noise)
    shift = rng.normal(size=(n_s, 3)) * gnss_strip_sigma_m
    X_gnss = X_A + shift[strip] + on * rng.normal(size=(n, 3)) * np.asarray(sigma_pos_m, dtype=float)
    sur_meas = sur_X + on * rng.normal(size=sur_X.shape) * np.asarray(sigma_gcp_m, dtype=float)

    frame = LocalFrame(*ORIGIN)
    lat, lon, h = frame.geodetic_from_local(X_gnss)
    R_b2n = np.swapaxes(frame.R_n2l(lat, lon), -1, -2) @ R_ins
    angles = np.column_stack(rph_deg_from_rot(R_b2n))
    R_b2l_file = frame.R_n2l(lat, lon) @ rot_from_rph_deg(*angles.T)
    cfg = ProjectConfig(
        name="iso-synthetic", cameras=(camera_prior or camera,),
        mount=Mount(R_c2b=M, lever_arm_m=lever if lever_arm_prior_m is None else np.asarray(lever_arm_prior_m, float),
                    lever_arm_sigma_m=lever_arm_sigma_m, boresight_deg=np.zeros(3), boresight_sigma_deg=3.0),
        gnss_ins=GnssInsSettings(position_sigma_m=np.asarray(sigma_pos_m, float),
                                 attitude_sigma_deg=np.asarray(sigma_att_deg, float), attitude_bias=attitude_bias,
                                 attitude_bias_sigma_deg=model_bias_sigma_deg,
                                 attitude_bias_walk_deg_per_sqrt_s=model_walk_deg_per_sqrt_s),
        origin=ORIGIN, sigma_px=sigma_px)
    images = Images(
        ids=np.array([f"I{i:04d}" for i in range(n)], dtype=object), time_s=time_s,
        strip=np.array([f"L{s}" for s in strip], dtype=object), camera=np.zeros(n, dtype=np.int64),
        position_l=X_gnss, lat_lon_h=np.column_stack([lat, lon, h]), angles_deg=angles, R_b2l=R_b2l_file,
        sigma_position_m=np.tile(np.asarray(sigma_pos_m, float), (n, 1)),
        sigma_attitude_deg=np.tile(np.asarray(sigma_att_deg, float), (n, 1)))
    slat, slon, sh = frame.geodetic_from_local(sur_meas)
    points = Points(ids=ids[:n_sur], role=role, xyz_l=sur_meas, xyz_crs=np.column_stack([slon, slat, sh]),
                    sigma_m=np.tile(np.asarray(sigma_gcp_m, float), (n_sur, 1)))
    obs = Observations(image_index=obs_img, point_id=ids[obs_pt], uv_px=obs_uv,
                       sigma_px=np.full(len(obs_img), sigma_px))
    block = Block(cfg, frame, images, points, obs)
    return IsoFlight(block, np.asarray(boresight_deg, float), lever, R_c2l, C, bias, strip_offset, shift, ids, X,
                     camera)


def truth_state(flight, layout):
    """The true :class:`iso.adjust.values.BlockState` of ``flight`` in the numbering of ``layout`` (bias states:
    the true bias of the first image of each state)."""
    from iso.adjust.values import BlockState

    where = {p: j for j, p in enumerate(flight.point_ids.tolist())}
    X = flight.point_xyz_l[[where[p] for p in layout.point_ids.tolist()]]
    if layout.bias_of_image is None:
        bias = np.zeros((0, 3))
    else:
        first = [int(np.flatnonzero(layout.bias_of_image == k)[0]) for k in range(layout.n_bias)]
        bias = flight.bias_rad[first]
    return BlockState(flight.R_c2l, flight.C_l, X, boresight_from_paper_deg(*flight.boresight_deg)[None],
                      flight.lever_arm_m[None], bias, flight.gnss_shift_m, (flight.camera,))
