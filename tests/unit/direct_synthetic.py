"""A small, self-contained synthetic calibration flight for the direct-method tests (independent of iso.simulate).

Strips of exposures over flat or hilly ground with surveyed GCPs. Truth: ``R_c^l = R_b^l M B``, ``C = X_A + R_b^l l``.
Measurements: GCP pixels projected with ``cv2.projectPoints`` (not iso's own projection) plus Gaussian pixel noise;
surveyed GCPs = truth + survey noise; INS ``R~_b^l = R_b^l Exp(n)``, n in body axes with sigma (roll, pitch,
heading) as DESIGN.md; GNSS = truth + noise. Everything is drawn from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from iso.geometry.camera import Camera
from iso.geometry.rotations import (
    F_CV_PHOTO, R_C2B_NADIR, T_NED_ENU, boresight_from_paper_deg, exp_so3, rot_from_rph_deg, rph_deg_from_rot,
)

CAMERA = Camera("synthetic", 4000, 3000, 3500.0, 1999.5, 1499.5, k1=-0.08, k2=0.02, p1=2e-4, p2=-1e-4)


@dataclass
class SyntheticFlight:
    camera: Camera
    M: np.ndarray
    boresight_deg: np.ndarray
    B: np.ndarray
    lever_arm_m: np.ndarray
    R_b2l_true: np.ndarray
    R_c2l_true: np.ndarray
    C_true: np.ndarray
    rph_ins_deg: np.ndarray
    R_b2l_ins: np.ndarray
    sigma_att_deg: np.ndarray
    X_gnss: np.ndarray
    sigma_pos_m: np.ndarray
    strip: np.ndarray
    gcp_ids: np.ndarray
    gcp_true: np.ndarray
    gcp_surveyed: np.ndarray
    sigma_gcp_m: np.ndarray
    obs_image: np.ndarray
    obs_gcp: np.ndarray
    obs_uv: np.ndarray
    sigma_px: float

    @property
    def n_images(self) -> int:
        return len(self.C_true)

    def image_obs(self, i: int):
        """(uv (n, 2), surveyed GCPs (n, 3), true GCPs (n, 3), gcp ids) of image i."""
        sel = self.obs_image == i
        g = self.obs_gcp[sel]
        return self.obs_uv[sel], self.gcp_surveyed[g], self.gcp_true[g], self.gcp_ids[g]

    def to_block(self, origin=(26.25, 105.93, 1300.0), drop=None):
        """The flight as an :class:`iso.project.block.Block` (attitude 'rph-ned'); ``drop``: {image: n} keeps only the
        first
        n GCP measurements of those images (to make images with too few GCPs)."""
        from iso.project.block import Block, GnssInsSettings, Images, Mount, Observations, Points, ProjectConfig
        from iso.geometry.frames import LocalFrame

        frame = LocalFrame(*origin)
        keep = np.ones(len(self.obs_image), dtype=bool)
        for i, n in (drop or {}).items():
            rows = np.flatnonzero(self.obs_image == i)
            keep[rows[n:]] = False
        cfg = ProjectConfig(
            name="synthetic", cameras=(self.camera,),
            mount=Mount(R_c2b=self.M, lever_arm_m=np.zeros(3), lever_arm_sigma_m=1.0),
            gnss_ins=GnssInsSettings(position_sigma_m=self.sigma_pos_m, attitude_sigma_deg=self.sigma_att_deg),
            origin=tuple(origin), sigma_px=self.sigma_px)
        n = self.n_images
        lat, lon, h = frame.geodetic_from_local(self.X_gnss)
        images = Images(
            ids=np.array([f"I{i:03d}" for i in range(n)], dtype=object), time_s=np.arange(n, dtype=float),
            strip=self.strip.astype(str).astype(object), camera=np.zeros(n, dtype=np.int64), position_l=self.X_gnss,
            lat_lon_h=np.column_stack([lat, lon, h]), angles_deg=self.rph_ins_deg, R_b2l=self.R_b2l_ins,
            sigma_position_m=np.tile(self.sigma_pos_m, (n, 1)), sigma_attitude_deg=np.tile(self.sigma_att_deg, (n, 1)))
        points = Points(ids=self.gcp_ids, role=np.array(["gcp"] * len(self.gcp_ids), dtype=object),
                        xyz_l=self.gcp_surveyed, xyz_crs=self.gcp_surveyed,
                        sigma_m=np.tile(self.sigma_gcp_m, (len(self.gcp_ids), 1)))
        obs = Observations(image_index=self.obs_image[keep], point_id=self.gcp_ids[self.obs_gcp[keep]],
                           uv_px=self.obs_uv[keep], sigma_px=np.full(int(keep.sum()), self.sigma_px))
        return Block(cfg, frame, images, points, obs)


def terrain(x, y, hilly: bool):
    return 15.0 * np.sin(x / 60.0) * np.cos(y / 45.0) + 0.03 * x if hilly else np.zeros_like(x)


def project_cv2(camera: Camera, R_c2l, C, X) -> np.ndarray:
    """Oracle projection with OpenCV (pixels, distorted)."""
    R_l2k = (R_c2l @ F_CV_PHOTO).T
    rvec, _ = cv2.Rodrigues(R_l2k)
    tvec = -R_l2k @ C
    dist = np.array([camera.k1, camera.k2, camera.p1, camera.p2, camera.k3])
    uv, _ = cv2.projectPoints(np.asarray(X, dtype=np.float64).reshape(-1, 1, 3), rvec, tvec, camera.K, dist)
    return uv.reshape(-1, 2)


def make_flight(rng: np.random.Generator, *, boresight_deg=(0.3, -0.3, 0.25), lever_arm_m=(0.12, -0.05, -0.25),
                height_m=150.0, n_strips=3, images_per_strip=7, cross_strip=True, hilly=True, sigma_px=0.5,
                sigma_gcp_m=(0.02, 0.02, 0.03), sigma_att_deg=(0.005, 0.005, 0.008),
                sigma_pos_m=(0.03, 0.03, 0.05), gcp_spacing_m=40.0, camera: Camera = CAMERA,
                M=R_C2B_NADIR) -> SyntheticFlight:
    M = np.asarray(M, dtype=float)
    B = boresight_from_paper_deg(*boresight_deg)
    scale = height_m / camera.focal_px
    across, along = 0.6 * camera.width_px * scale, 0.35 * camera.height_px * scale
    poses = []  # (x, y, heading, strip)
    for s in range(n_strips):
        y = (s - (n_strips - 1) / 2) * across
        heading = 90.0 if s % 2 == 0 else 270.0
        for k in range(images_per_strip):
            x = (k - (images_per_strip - 1) / 2) * along * (1 if heading == 90.0 else -1)
            poses.append((x, y, heading, s))
    if cross_strip:
        for k in range(images_per_strip):
            poses.append((0.0, (k - (images_per_strip - 1) / 2) * along, 0.0, n_strips))
    poses = np.array(poses)
    n = len(poses)
    rph_true = np.column_stack([rng.normal(0, 1.5, n), rng.normal(0, 1.5, n), poses[:, 2] + rng.normal(0, 2.0, n)])
    R_b2l = T_NED_ENU @ rot_from_rph_deg(*rph_true.T)
    X_A = np.column_stack([poses[:, 0], poses[:, 1], height_m + rng.normal(0, 2.0, n)])
    lever = np.asarray(lever_arm_m, dtype=float)
    C = X_A + R_b2l @ lever
    R_c2l = R_b2l @ M @ B

    half_x = 0.5 * (np.ptp(poses[:, 0]) + camera.width_px * scale) + gcp_spacing_m
    half_y = 0.5 * (np.ptp(poses[:, 1]) + camera.width_px * scale) + gcp_spacing_m
    gx, gy = np.meshgrid(np.arange(-half_x, half_x, gcp_spacing_m), np.arange(-half_y, half_y, gcp_spacing_m))
    gx = gx.ravel() + rng.uniform(-5, 5, gx.size)
    gy = gy.ravel() + rng.uniform(-5, 5, gy.size)
    gcp_true = np.column_stack([gx, gy, terrain(gx, gy, hilly)])
    sigma_gcp = np.asarray(sigma_gcp_m, dtype=float)
    gcp_surveyed = gcp_true + rng.normal(size=gcp_true.shape) * sigma_gcp

    obs_image, obs_gcp, obs_uv = [], [], []
    for i in range(n):
        d = (gcp_true - C[i]) @ R_c2l[i]
        front = np.flatnonzero(d[:, 2] < 0)
        uv = project_cv2(camera, R_c2l[i], C[i], gcp_true[front])
        inside = (uv[:, 0] > 10) & (uv[:, 0] < camera.width_px - 11) & (uv[:, 1] > 10) & (uv[:, 1] < camera.height_px - 11)
        obs_image += [i] * int(inside.sum())
        obs_gcp += front[inside].tolist()
        obs_uv.append(uv[inside] + rng.normal(0, sigma_px, (int(inside.sum()), 2)))
    sigma_att = np.asarray(sigma_att_deg, dtype=float)
    R_b2l_ins = R_b2l @ exp_so3(np.radians(rng.normal(size=(n, 3)) * sigma_att))  # body axes (DESIGN.md)
    rph_ins = np.column_stack(rph_deg_from_rot(T_NED_ENU @ R_b2l_ins))
    sigma_pos = np.asarray(sigma_pos_m, dtype=float)
    return SyntheticFlight(
        camera=camera, M=M, boresight_deg=np.asarray(boresight_deg, dtype=float), B=B, lever_arm_m=lever,
        R_b2l_true=R_b2l, R_c2l_true=R_c2l, C_true=C, rph_ins_deg=rph_ins,
        R_b2l_ins=R_b2l_ins, sigma_att_deg=sigma_att,
        X_gnss=X_A + rng.normal(size=(n, 3)) * sigma_pos, sigma_pos_m=sigma_pos, strip=poses[:, 3].astype(int),
        gcp_ids=np.array([f"G{j:03d}" for j in range(len(gcp_true))], dtype=object), gcp_true=gcp_true,
        gcp_surveyed=gcp_surveyed, sigma_gcp_m=sigma_gcp, obs_image=np.array(obs_image, dtype=np.int64),
        obs_gcp=np.array(obs_gcp, dtype=np.int64), obs_uv=np.vstack(obs_uv), sigma_px=float(sigma_px))
