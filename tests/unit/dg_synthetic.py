"""A small synthetic production-style flight for the direct-georeferencing, check-point and report tests.

Independent of iso.simulate: strips at 1000 m over gently hilly ground near Anshun, INS roll/pitch/heading with
Gaussian angle noise, GNSS with Gaussian noise, check points (and a few GCPs) projected by the TRUE cameras
(``R_c^l = R_n^l(P) R_b^n M B``, ``C = X_A + R_b^l l``) with pixel noise. All randomness from the Generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.project.block import Block, GnssInsSettings, Images, Mount, Observations, Points, ProjectConfig
from iso.geometry.camera import Camera
from iso.geometry.frames import LocalFrame
from iso.geometry.rotations import R_C2B_NADIR, boresight_from_paper_deg, rot_from_rph_deg

CAMERA = Camera("main", 6000, 4000, 5000.0, 2999.5, 1999.5, k1=-0.03, k2=0.005, pixel_mm=0.004)
ORIGIN = (26.25, 105.93, 1300.0)
POINTS_CRS = "EPSG:32648"


@dataclass
class DgFlight:
    block: Block
    boresight_deg: np.ndarray
    lever_arm_m: np.ndarray
    R_c2l_true: np.ndarray
    C_true: np.ndarray
    point_true_l: np.ndarray  # surveyed points' true positions (local)


def ground_height(x, y):
    return 8.0 * np.sin(x / 300.0) * np.cos(y / 250.0)


def make_dg_flight(rng: np.random.Generator, *, boresight_deg=(-0.25, -0.6, 0.49), lever_arm_m=(0.2, 0.0, 0.5),
                   strips=3, images_per_strip=8, height_m=1000.0, sigma_att_deg=(0.005, 0.005, 0.008),
                   sigma_pos_m=(0.05, 0.05, 0.1), sigma_px=0.5, n_check=12, n_gcp=4, noise=True,
                   mount_boresight_deg=(0.0, 0.0, 0.0), camera: Camera = CAMERA) -> DgFlight:
    frame = LocalFrame(*ORIGIN)
    scale = height_m / camera.focal_px
    across, along = 0.7 * camera.width_px * scale, 0.35 * camera.height_px * scale
    xy, heading, strip = [], [], []
    for s in range(strips):
        y = (s - (strips - 1) / 2) * across
        h = 0.0 if s % 2 == 0 else 180.0  # north-south strips: image top towards the nose
        for k in range(images_per_strip):
            x = (k - (images_per_strip - 1) / 2) * along
            xy.append((y, x if h == 0.0 else -x))
            heading.append(h)
            strip.append(s)
    xy = np.array(xy)
    n = len(xy)
    rph_true = np.column_stack([rng.normal(0, 1.0, n), rng.normal(0, 1.0, n),
                                np.array(heading) + rng.normal(0, 2.0, n)])
    X_A = np.column_stack([xy, height_m + rng.normal(0, 3.0, n)])
    lat, lon, h = frame.geodetic_from_local(X_A)
    R_b2l = frame.R_n2l(lat, lon) @ rot_from_rph_deg(*rph_true.T)
    M = R_C2B_NADIR
    B = boresight_from_paper_deg(*boresight_deg)
    lever = np.asarray(lever_arm_m, dtype=float)
    R_c2l = R_b2l @ M @ B
    C = X_A + R_b2l @ lever

    # Sensors
    s_att, s_pos = np.asarray(sigma_att_deg, dtype=float), np.asarray(sigma_pos_m, dtype=float)
    k = 1.0 if noise else 0.0
    rph_ins = rph_true + k * rng.normal(size=(n, 3)) * s_att
    X_rep = X_A + k * rng.normal(size=(n, 3)) * s_pos  # ENU at P ~ local axes here (within 2e-4 rad)
    lat_r, lon_r, h_r = frame.geodetic_from_local(X_rep)
    R_b2l_ins = frame.R_n2l(lat_r, lon_r) @ rot_from_rph_deg(*rph_ins.T)

    # Points: check points (and GCPs) spread over the block, each seen by several images
    half_x, half_y = 0.5 * np.ptp(xy[:, 0]), 0.5 * np.ptp(xy[:, 1])
    m = n_check + n_gcp
    px = rng.uniform(-half_x, half_x, m)
    py = rng.uniform(-half_y, half_y, m)
    P_true = np.column_stack([px, py, ground_height(px, py)])
    ids = [f"C{j:02d}" for j in range(n_check)] + [f"G{j:02d}" for j in range(n_gcp)]
    roles = ["check"] * n_check + ["gcp"] * n_gcp
    sigma_pt = np.array([0.02, 0.02, 0.03])
    P_surv = P_true + k * rng.normal(size=P_true.shape) * sigma_pt
    obs_i, obs_p, obs_uv = [], [], []
    for i in range(n):
        uv, front = camera.project(R_c2l[i], C[i], P_true)
        ok = front & camera.contains(uv, margin_px=5.0)
        for j in np.flatnonzero(ok):
            obs_i.append(i)
            obs_p.append(ids[j])
            obs_uv.append(uv[j] + k * rng.normal(0.0, sigma_px, 2))
    cfg = ProjectConfig(
        name="dg-synthetic", cameras=(camera,),
        mount=Mount(R_c2b=M, lever_arm_m=np.zeros(3), lever_arm_sigma_m=0.05,
                    boresight_deg=np.asarray(mount_boresight_deg, dtype=float), boresight_sigma_deg=1.0),
        gnss_ins=GnssInsSettings(position_sigma_m=s_pos, attitude_sigma_deg=s_att),
        origin=ORIGIN, output_crs=POINTS_CRS, points_crs=POINTS_CRS, sigma_px=sigma_px)
    images = Images(ids=np.array([f"{1000 + i}" for i in range(n)], dtype=object), time_s=5.0 * np.arange(n),
                    strip=np.array([str(s) for s in strip], dtype=object), camera=np.zeros(n, dtype=np.int64),
                    position_l=X_rep, lat_lon_h=np.column_stack([lat_r, lon_r, h_r]), angles_deg=rph_ins,
                    R_b2l=R_b2l_ins, sigma_position_m=np.tile(s_pos, (n, 1)), sigma_attitude_deg=np.tile(s_att, (n, 1)))
    points = Points(ids=np.array(ids, dtype=object), role=np.array(roles, dtype=object), xyz_l=P_surv,
                    xyz_crs=frame.crs_from_local(POINTS_CRS, P_surv), sigma_m=np.tile(sigma_pt, (m, 1)))
    obs = Observations(image_index=np.array(obs_i, dtype=np.int64), point_id=np.array(obs_p, dtype=object),
                       uv_px=np.array(obs_uv).reshape(-1, 2), sigma_px=np.full(len(obs_i), sigma_px))
    block = Block(cfg, frame, images, points, obs)
    return DgFlight(block, np.asarray(boresight_deg, dtype=float), lever, R_c2l, C, P_true)
