"""Initial values of the ISO adjustment, from the measurements alone (no truth).

* Poses from GNSS/INS with the a priori mount: ``R_c^l = R~_b^l M B0``, ``C = p~ + R~_b^l l0`` (lever arm in body
  axes, CONVENTIONS.md §2f).
* Tie points triangulated from those poses by linear multi-ray intersection: the point nearest to all its rays in
  the least-squares sense, ``sum_i (I - d_i d_i^T) (X - C_i) = 0`` with the unit rays ``d_i`` of the
  measurements (undistorted by the camera model; :func:`iso.geometry.rays.triangulate_rays`). A tie point whose
  rays are nearly parallel (largest ray angle below :data:`iso.geometry.rays.MIN_RAY_ANGLE_DEG`), or that falls
  behind one of its cameras, cannot be initialised: it is returned in ``dropped`` (and
  :func:`iso.adjust.pipeline.adjust_block` leaves it out and reports it).
* GCPs at their surveyed coordinates; bias states and GNSS shifts zero; intrinsics as the project says.
"""

from __future__ import annotations

import numpy as np

from iso.adjust.layout import mounts_c2b
from iso.adjust.values import BlockState
from iso.geometry.rays import triangulate_rays
from iso.geometry.rotations import boresight_from_paper_deg

def initial_poses(block, layout) -> tuple[np.ndarray, np.ndarray]:
    """(R_c2l (N, 3, 3), C_l (N, 3)) from the INS attitude, the GNSS position and the a priori mount."""
    imgs, M = block.images, mounts_c2b(block.config)
    n_cam = len(block.config.cameras)
    B0 = np.stack([boresight_from_paper_deg(*layout.mounts[c].boresight_deg) if c in layout.mounts else np.eye(3)
                   for c in range(n_cam)])
    lever0 = np.stack([layout.mounts[c].lever_arm_m if c in layout.mounts else np.zeros(3) for c in range(n_cam)])
    cam = imgs.camera
    R_c2l = imgs.R_b2l @ M[cam] @ B0[cam]
    C_l = imgs.position_l + np.einsum("nij,nj->ni", imgs.R_b2l, lever0[cam])
    return R_c2l, C_l


def camera_rays(block, layout) -> np.ndarray:
    """(M, 3) unit rays of the observations that enter (``layout.obs_rows``) in photogrammetric camera axes,
    distortion undone: computed once, turned into the local frame by each start's rotations (``R_c2l r``)."""
    obs = block.observations
    rows = layout.obs_rows
    cam = np.asarray(block.images.camera)[obs.image_index[rows]]
    r = np.zeros((len(rows), 3))
    for c in layout.cameras:
        sel = cam == c
        if sel.any():
            r[sel] = block.config.cameras[c].ray_l_from_pixel(np.eye(3), obs.uv_px[rows[sel]])
    return r


def undetermined(block, layout, R_c2l, C_l, rays) -> list:
    """Ids of the tie points whose rays from the poses ``R_c2l``, ``C_l`` are nearly parallel or that lie behind
    one of their cameras (:func:`triangulate_rays`): they cannot be adjusted from that start and are left out."""
    img = block.observations.image_index[layout.obs_rows]
    d = np.einsum("nij,nj->ni", np.asarray(R_c2l)[img], rays)
    _, ok = triangulate_rays(np.asarray(C_l)[img], d, layout.obs_point, layout.n_points)
    return layout.point_ids[~ok & ~layout.is_gcp].tolist()


def initial_state(block, layout, rays=None, triangulate: bool = True) -> tuple[BlockState, list]:
    """The initial :class:`~iso.adjust.values.BlockState` and the ids of tie points that could not be initialised.

    ``rays``: :func:`camera_rays` if already computed. ``triangulate=False``: the tie points are left at the origin
    (and none is reported): for a caller that intersects them itself (:func:`iso.adjust.start.data_start`)."""
    R_c2l, C_l = initial_poses(block, layout)
    X, dropped = np.zeros((layout.n_points, 3)), []
    if triangulate:
        rays = camera_rays(block, layout) if rays is None else rays
        img = block.observations.image_index[layout.obs_rows]
        d = np.einsum("nij,nj->ni", R_c2l[img], rays)
        X, ok = triangulate_rays(C_l[img], d, layout.obs_point, layout.n_points)
        dropped = layout.point_ids[~ok & ~layout.is_gcp].tolist()
    gcp = layout.is_gcp
    X[gcp] = block.points.xyz_l[layout.gcp_row[gcp]]
    n_cam = len(block.config.cameras)
    boresight = np.stack([boresight_from_paper_deg(*layout.mounts[c].boresight_deg) if c in layout.mounts
                          else np.eye(3) for c in range(n_cam)])
    lever = np.stack([layout.mounts[c].lever_arm_m if c in layout.mounts else np.zeros(3) for c in range(n_cam)])
    state = BlockState(R_c2l=R_c2l, C_l=C_l, X_l=X, boresight=boresight, lever_arm_m=lever,
                       bias_rad=np.zeros((layout.n_bias, 3)), gnss_shift_m=np.zeros((layout.n_shift, 3)),
                       cameras=tuple(block.config.cameras),
                       gnss_drift_m_per_s=np.zeros((layout.n_shift, 3)) if layout.gnss_drift else None)
    return state, dropped
