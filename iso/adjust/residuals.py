"""Residuals of the adjusted block by factor type, their statistics, and the a-posteriori sigma0.

Residuals are measured minus adjusted, in the units people read: image measurements in pixels (as the camera saw
them, with distortion, through :meth:`iso.geometry.camera.Camera.project`), GNSS positions in m (local ENU), INS
attitude
in deg (body axes), GCP coordinates in m (adjusted minus surveyed, local ENU). Each also normalised by its σ.

sigma0 = sqrt(chi² / dof) with chi² the sum of squared whitened residuals of all factors (priors included) and
dof = rows - unknowns. With a robust kernel the chi² is that of the plain Gaussian model (kernels off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.adjust.graph import FACTOR_KINDS, attitude_cov_body
from iso.adjust.layout import mounts_c2b
from iso.adjust.factors_ins import RIG_SIGMA_M, RIG_SIGMA_RAD, attitude_error, mount_cv, reference_point, rig_error
from iso.geometry.rotations import F_CV_PHOTO

#: Rows per factor of each kind (per camera the calibration prior has 9 rows and the fy = fx factor one: 5 each).
_ROWS = {"projection_gcp": 2, "projection_tie": 2, "attitude": 3, "gnss": 3, "gcp_prior": 3, "boresight_prior": 3,
         "rig": 6, "lever_arm_prior": 3, "bias_prior": 3, "bias_walk": 3, "gnss_shift_prior": 3, "gnss_drift_prior": 3,
         "calibration_prior": 5}


@dataclass(frozen=True)
class ResidualStats:
    """Statistics of the residuals of one factor type: count, RMS per component and over all, largest absolute
    component, RMS of the σ-normalised residuals (about 1 when the stochastic model fits), chi² share."""

    kind: str
    unit: str
    n: int
    rms: tuple
    rms_total: float
    max_abs: float
    rms_normalized: float
    chi2: float

    def as_dict(self) -> dict:
        return {"unit": self.unit, "n": self.n, "rms": list(self.rms), "rms_total": self.rms_total,
                "max_abs": self.max_abs, "rms_normalized": self.rms_normalized, "chi2": self.chi2}


def stats(kind: str, unit: str, r: np.ndarray, whitened: np.ndarray) -> ResidualStats:
    r = np.asarray(r, dtype=float)
    if len(r) == 0:
        return ResidualStats(kind, unit, 0, tuple([0.0] * (r.shape[1] if r.ndim == 2 else 1)), 0.0, 0.0, 0.0, 0.0)
    r = r.reshape(len(r), -1)
    w = np.asarray(whitened, dtype=float).reshape(len(r), -1)
    return ResidualStats(kind, unit, len(r), tuple(np.sqrt(np.mean(r ** 2, axis=0)).tolist()),
                         float(np.sqrt(np.mean(r ** 2))), float(np.abs(r).max()), float(np.sqrt(np.mean(w ** 2))),
                         float(np.sum(w ** 2)))


def _whiten(r: np.ndarray, cov: np.ndarray) -> np.ndarray:
    L = np.linalg.cholesky(cov)
    return np.linalg.solve(L, r[..., None])[..., 0]


def projection_residuals(block, layout, state) -> np.ndarray:
    """(M, 2) measured minus projected pixels of the observations in the graph (``layout.obs_rows``)."""
    obs = block.observations
    rows = layout.obs_rows
    img = obs.image_index[rows]
    out = np.full((len(rows), 2), np.nan)
    for c in layout.cameras:
        sel = block.images.camera[img] == c
        uv, _ = state.cameras[c].project(state.R_c2l[img[sel]], state.C_l[img[sel]], state.X_l[layout.obs_point[sel]])
        out[sel] = obs.uv_px[rows[sel]] - uv
    return out


def _per_camera_mount(block, state):
    """The images, each camera's CV-axes mount K and boresight in CV axes (``F B F``), computed once."""
    B_cv = F_CV_PHOTO @ np.asarray(state.boresight) @ F_CV_PHOTO  # (n_cameras, 3, 3)
    K = np.stack([mount_cv(M) for M in mounts_c2b(block.config)])
    return block.images, K, B_cv


def attitude_residuals(block, layout, state) -> np.ndarray:
    """(E, 3) INS attitude error ``Log(R^^T R~)`` in body axes, rad, at the adjusted values: one per exposure, at
    its reference image (``layout.is_reference``; every image without rigs)."""
    imgs, K, B_cv = _per_camera_mount(block, state)
    rows = np.flatnonzero(layout.is_reference)
    out = np.empty((len(rows), 3))
    for n, i in enumerate(rows.tolist()):
        c = imgs.camera[i]
        g = None if layout.bias_of_image is None else state.bias_rad[layout.bias_of_image[i]]
        out[n] = attitude_error(state.R_c2l[i] @ F_CV_PHOTO, B_cv[c], K[c], g, imgs.R_b2l[i])
    return out


def rig_residuals(block, layout, state) -> np.ndarray:
    """(R, 6) per rig image that is not its exposure's reference: the disagreement with the reference image on the
    body attitude (rad, body axes) and the GNSS/INS reference point (m), :func:`iso.adjust.factors_ins.rig_error`."""
    imgs, K, B_cv = _per_camera_mount(block, state)
    rows = np.flatnonzero(~layout.is_reference)
    out = np.empty((len(rows), 6))
    for n, j in enumerate(rows.tolist()):
        r = int(layout.reference_row[j])
        cr, cj = imgs.camera[r], imgs.camera[j]
        out[n] = rig_error(state.R_c2l[r] @ F_CV_PHOTO, state.C_l[r], B_cv[cr], K[cr], state.lever_arm_m[cr],
                           state.R_c2l[j] @ F_CV_PHOTO, state.C_l[j], B_cv[cj], K[cj], state.lever_arm_m[cj])
    return out


def gnss_offset_of_images(block, layout, state) -> np.ndarray:
    """(N, 3) the GNSS shift (plus drift) of each image's unit, ``s + d (t - t0)`` (local ENU, m); zeros without."""
    if layout.shift_of_image is None:
        return np.zeros((layout.n_images, 3))
    u = layout.shift_of_image
    out = np.asarray(state.gnss_shift_m)[u]
    if layout.gnss_drift:
        dt = np.asarray(block.images.time_s, dtype=float) - layout.shift_times_s[u]
        out = out + dt[:, None] * np.asarray(state.gnss_drift_m_per_s)[u]
    return out


def gnss_residuals(block, layout, state) -> np.ndarray:
    """(E, 3) adjusted minus measured GNSS/INS reference point (local ENU, m), GNSS shift included: one per
    exposure, at its reference image."""
    imgs, K, B_cv = _per_camera_mount(block, state)
    gnss_offsets = gnss_offset_of_images(block, layout, state)
    rows = np.flatnonzero(layout.is_reference)
    out = np.empty((len(rows), 3))
    for n, i in enumerate(rows.tolist()):
        c = int(imgs.camera[i])
        p = reference_point(state.R_c2l[i] @ F_CV_PHOTO, state.C_l[i], B_cv[c], K[c], state.lever_arm_m[c])
        out[n] = p + gnss_offsets[i] - imgs.position_l[i]
    return out


def residuals_by_type(block, layout, state, graph, spans, values) -> tuple[dict, dict, float]:
    """-> (stats by kind, residual arrays by kind, total chi²). Projection, attitude, GNSS and GCP residuals are
    computed here from the state; the chi² of the other priors comes from their factors."""
    obs = block.observations
    sig = obs.sigma_px[layout.obs_rows]
    r_px = projection_residuals(block, layout, state)
    gcp_obs = layout.is_gcp[layout.obs_point]
    ref = layout.is_reference
    r_att = attitude_residuals(block, layout, state)
    cov_att = attitude_cov_body(block, layout)[ref]
    r_gnss = gnss_residuals(block, layout, state)
    r_rig = rig_residuals(block, layout, state)
    sigma_rig = np.array([RIG_SIGMA_RAD] * 3 + [RIG_SIGMA_M] * 3)
    gcp = layout.is_gcp
    r_gcp = state.X_l[gcp] - block.points.xyz_l[layout.gcp_row[gcp]]
    sig_gcp = block.points.sigma_m[layout.gcp_row[gcp]]
    out = {
        "projection_gcp": stats("projection_gcp", "px", r_px[gcp_obs], r_px[gcp_obs] / sig[gcp_obs, None]),
        "projection_tie": stats("projection_tie", "px", r_px[~gcp_obs], r_px[~gcp_obs] / sig[~gcp_obs, None]),
        "attitude": stats("attitude", "deg", np.degrees(r_att), _whiten(r_att, cov_att)),
        "gnss": stats("gnss", "m", r_gnss, r_gnss / block.images.sigma_position_m[ref]),
        "rig": stats("rig", "deg|m", np.column_stack([np.degrees(r_rig[:, :3]), r_rig[:, 3:]]), r_rig / sigma_rig),
        "gcp_prior": stats("gcp_prior", "m", r_gcp, r_gcp / sig_gcp),
    }
    arrays = {"projection_px": r_px, "projection_is_gcp": gcp_obs, "projection_obs_rows": layout.obs_rows,
              "attitude_deg": np.degrees(r_att), "gnss_m": r_gnss, "ins_image_rows": np.flatnonzero(ref),
              "gcp_m": r_gcp}
    chi2 = sum(s.chi2 for s in out.values())
    for kind in FACTOR_KINDS:
        if kind in out:
            continue
        chi2_kind = sum(2.0 * graph.at(i).error(values) for i in spans.indices(kind))
        out[kind] = ResidualStats(kind, "whitened", spans.count(kind), (), 0.0, 0.0,
                                  float(np.sqrt(chi2_kind / max(1, _ROWS[kind] * spans.count(kind)))), chi2_kind)
        chi2 += chi2_kind
    return out, arrays, float(chi2)


def degrees_of_freedom(spans, values) -> int:
    """Rows minus unknowns (priors count as observations)."""
    rows = sum(_ROWS[k] * spans.count(k) for k in FACTOR_KINDS)
    return int(rows - values.dim())
