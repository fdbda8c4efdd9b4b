"""The ISO factor graph of a block (docs/DESIGN.md "The factor graph"): one small function per kind of factor.

Each ``*_factors`` function takes the Block and its :class:`~iso.adjust.layout.Layout` and returns a list of
factors (or a graph); :func:`build_graph` puts them together and records where each kind lies in the graph
(:class:`FactorSpans`), so that residuals can be reported by kind. The factors themselves come from
:mod:`iso.adjust.factors` (built-in GTSAM factors) and :mod:`iso.adjust.factors_ins` (the GNSS/INS CustomFactors);
keys from
:mod:`iso.adjust.keys`. Check points never enter; only the observations in ``layout.obs_rows`` do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.errors import InputError
from iso.adjust.factors import (bias_prior, bias_random_walk, covariance_noise, diagonal_noise, gcp_prior, gnss_drift_prior,
                         gnss_shift_prior, projection_factors)
from iso.adjust.factors_ins import gnss_position_factor, imu_attitude_factor, rig_factor
from iso.adjust.keys import boresight_key, calibration_key, lever_arm_key
from iso.geometry.rotations import F_CV_PHOTO, boresight_from_paper_deg, check_rotation
from iso.geometry.rotations import attitude_cov_body as rotations_attitude_cov_body
from iso.adjust.layout import P_PAPER_TO_CV, mounts_c2b
from iso.adjust.values import cal3ds2_from_camera, uses_ideal_pixels

#: Kinds of factor in the order they are added (the keys of :class:`FactorSpans`).
FACTOR_KINDS = ("projection_gcp", "projection_tie", "attitude", "gnss", "rig", "gcp_prior", "boresight_prior",
                "lever_arm_prior", "bias_prior", "bias_walk", "gnss_shift_prior", "gnss_drift_prior",
                "calibration_prior")
#: Intrinsics held by self-calibration, as σ of a prior: skew (px), k1, k2, p1, p2 (unitless), and fy - fx (px).
HELD_SKEW_PX = 1e-4
HELD_DISTORTION = 1e-5
HELD_FY_MINUS_FX_PX = 1e-4


@dataclass(frozen=True)
class FactorSpans:
    """``spans[kind] = (start, stop)``: the factors of that kind are ``graph.at(start) .. graph.at(stop - 1)``."""

    spans: dict

    def indices(self, kind: str) -> range:
        return range(*self.spans.get(kind, (0, 0)))

    def count(self, kind: str) -> int:
        return len(self.indices(kind))


def fixed_boresight_cv(layout, camera: int):
    """``F B F`` of a camera whose boresight is not estimated (its a priori value), else None."""
    if layout.estimates_boresight(camera):
        return None
    return F_CV_PHOTO @ boresight_from_paper_deg(*layout.mounts[camera].boresight_deg) @ F_CV_PHOTO


def attitude_cov_body(block, layout) -> np.ndarray:
    """(N, 3, 3) covariance (rad²) of each image's INS attitude error as a body-axes rotation vector, read as
    ``layout.attitude_noise`` says ('axes' or 'euler'): :func:`iso.geometry.rotations.attitude_cov_body`, each
    image through its own camera's nominal mount."""
    imgs, cfg = block.images, block.config
    M = mounts_c2b(cfg)[np.asarray(imgs.camera)]  # (N, 3, 3): each image's camera's nominal mount
    angles = np.asarray(imgs.angles_deg, dtype=float) if layout.attitude_noise == "euler" else None
    return rotations_attitude_cov_body(cfg.gnss_ins.attitude, imgs.sigma_attitude_deg, M, angles)


def attitude_factors(block, layout) -> list:
    """One INS attitude factor per exposure, on its reference image: (pose, boresight, bias state); a rig's other
    images are tied to that body by :func:`rig_factors` (one GNSS/INS record counts once)."""
    imgs, M = block.images, _checked_mounts(block)
    R_b2l = check_rotation(imgs.R_b2l, "images R_b2l")  # once for the block, not per factor
    fixed = _fixed_boresights(layout)
    cov = attitude_cov_body(block, layout)
    out = []
    for i in np.flatnonzero(layout.is_reference).tolist():
        c = int(imgs.camera[i])
        bias = None if layout.bias_of_image is None else int(layout.bias_of_image[i])
        out.append(imu_attitude_factor(i, c, R_b2l[i], M[c], bias=bias, fixed_boresight_cv=fixed[c],
                                       cov_body_rad2=cov[i], checked=True))
    return out


def _checked_mounts(block) -> np.ndarray:
    """(n_cameras, 3, 3) each camera's nominal mount, validated once."""
    return check_rotation(mounts_c2b(block.config), "mount R_c2b")


def rig_factors(block, layout) -> list:
    """Per rig image that is not its exposure's reference, the rig constraint to the reference image
    (:func:`iso.adjust.factors_ins.rig_factor`): the same body attitude and GNSS/INS reference point, through each
    camera's own mount, boresight and lever arm."""
    imgs, M = block.images, _checked_mounts(block)
    fixed = _fixed_boresights(layout)
    out = []
    for j in np.flatnonzero(~layout.is_reference).tolist():
        r = int(layout.reference_row[j])
        cr, cj = int(imgs.camera[r]), int(imgs.camera[j])
        lever = {c: None if layout.estimates_lever_arm(c) else layout.mounts[c].lever_arm_m for c in (cr, cj)}
        out.append(rig_factor(r, cr, j, cj, M[cr], M[cj], fixed_boresight_ref_cv=fixed[cr],
                              fixed_boresight_cv=fixed[cj], lever_arm_ref_m=lever[cr], lever_arm_m=lever[cj],
                              checked=True))
    return out


def _fixed_boresights(layout) -> dict:
    """:func:`fixed_boresight_cv` of every camera, validated once."""
    out = {}
    for c in layout.cameras:
        B = fixed_boresight_cv(layout, c)
        out[c] = None if B is None else check_rotation(B, "fixed boresight")
    return out


def gnss_factors(block, layout) -> list:
    """One GNSS position factor per exposure (on its reference image); lever arm in body axes, unknown or fixed;
    optional GNSS shift (block or strip) and drift."""
    imgs, M = block.images, _checked_mounts(block)
    fixed = _fixed_boresights(layout)
    unit = layout.shift_of_image
    dt = None if unit is None else np.asarray(imgs.time_s, dtype=float) - layout.shift_times_s[unit]
    out = []
    for i in np.flatnonzero(layout.is_reference).tolist():
        c = int(imgs.camera[i])
        fixed_lever = None if layout.estimates_lever_arm(c) else layout.mounts[c].lever_arm_m
        out.append(gnss_position_factor(
            i, c, imgs.position_l[i], imgs.sigma_position_m[i], M[c], lever_arm_m=fixed_lever,
            fixed_boresight_cv=fixed[c], shift_strip=None if unit is None else int(unit[i]),
            drift_dt_s=float(dt[i]) if layout.gnss_drift else None, checked=True))
    return out


def _projection_parts(block, layout):
    """(camera, kind, mask over ``layout.obs_rows``) in the order the projection factors are built."""
    cam_of_obs = block.images.camera[block.observations.image_index[layout.obs_rows]]
    gcp = layout.is_gcp[layout.obs_point]
    for c in layout.cameras:
        for kind, mask in (("projection_gcp", gcp), ("projection_tie", ~gcp)):
            sel = mask & (cam_of_obs == c)
            if sel.any():
                yield c, kind, sel


def factor_records(block, layout) -> dict:
    """Which record each tested factor stands for, in factor order within its kind: ``{'projection_gcp',
    'projection_tie'}`` -> positions in ``layout.obs_rows``; ``'attitude'``, ``'gnss'`` -> image rows (the
    exposures' reference images); ``'gcp_prior'`` -> (point index j, row of ``block.points``)."""
    out = {"projection_gcp": [], "projection_tie": []}
    for _, kind, sel in _projection_parts(block, layout):
        out[kind].append(np.flatnonzero(sel))
    out = {k: np.concatenate(v) if v else np.zeros(0, dtype=np.int64) for k, v in out.items()}
    ref = np.flatnonzero(layout.is_reference)
    out["attitude"] = ref
    out["gnss"] = ref
    j = np.flatnonzero(layout.gcp_row >= 0)
    out["gcp_prior"] = np.column_stack([j, layout.gcp_row[j]]).astype(np.int64)
    return out


def projection_graphs(block, layout) -> dict:
    """Projection factors (C++) of the GCP and of the tie observations -> ``{'projection_gcp': graph,
    'projection_tie': graph}``."""
    import gtsam

    obs = block.observations
    rows = layout.obs_rows
    img = obs.image_index[rows]
    pts = layout.obs_point
    uv = obs.uv_px[rows]
    sig = obs.sigma_px[rows]
    cals = [cal3ds2_from_camera(camera) for camera in block.config.cameras]
    cam_of_image = block.images.camera
    out = {"projection_gcp": gtsam.NonlinearFactorGraph(), "projection_tie": gtsam.NonlinearFactorGraph()}
    for c, kind, sel in _projection_parts(block, layout):
        camera = block.config.cameras[c]
        kw = dict(robust=layout.robust, robust_threshold_px=layout.robust_threshold_px if layout.robust else None,
                  self_calibration=layout.self_calibration)
        if uses_ideal_pixels(camera):
            undistort = camera.calibration_for_graph()[1]
            g = projection_factors(img[sel], pts[sel], undistort(uv[sel]), None, cals, cam_of_image,
                                   cov_px2=undistort.cov_ideal_px2(uv[sel], sig[sel]), **kw)
        else:
            g = projection_factors(img[sel], pts[sel], uv[sel], sig[sel], cals, cam_of_image, **kw)
        out[kind].push_back(g)
    return out


def gcp_priors(block, layout) -> list:
    """A prior at its surveyed local coordinates, with its survey σ, on every GCP in the graph."""
    pts = block.points
    return [gcp_prior(j, pts.xyz_l[r], pts.sigma_m[r]) for j, r in enumerate(layout.gcp_row.tolist()) if r >= 0]


def boresight_priors(layout) -> list:
    """Prior on each estimated boresight: the a priori value (paper angles) with its covariance (CV axes)."""
    import gtsam

    out = []
    for c in layout.cameras:
        mp = layout.mounts[c]
        if mp.boresight_cov_deg2 is None:
            continue
        B_cv = F_CV_PHOTO @ boresight_from_paper_deg(*mp.boresight_deg) @ F_CV_PHOTO
        cov = P_PAPER_TO_CV @ mp.boresight_cov_deg2 @ P_PAPER_TO_CV * np.radians(1.0) ** 2
        out.append(gtsam.PriorFactorRot3(boresight_key(c), gtsam.Rot3(B_cv),
                                         covariance_noise(cov, f"boresight prior of camera {c}")))
    return out


def lever_arm_priors(layout) -> list:
    """Prior on each estimated lever arm (body axes, m)."""
    import gtsam

    out = []
    for c in layout.cameras:
        if layout.estimates_lever_arm(c):
            noise = covariance_noise(layout.mounts[c].lever_arm_cov_m2, f"lever arm prior of camera {c}")
            out.append(gtsam.PriorFactorPoint3(lever_arm_key(c), layout.mounts[c].lever_arm_m, noise))
    return out


def bias_factors(block, layout) -> tuple[list, list]:
    """(priors, walks) of the attitude-bias states: strip model, a zero prior on each strip's state; random walk,
    a zero prior on the first knot and a random walk between consecutive knots."""
    if layout.bias_model == "none":
        return [], []
    ins = block.config.gnss_ins
    sigma = np.radians(ins.attitude_bias_sigma_deg)
    if sigma <= 0:
        raise InputError(f"the {layout.bias_model!r} bias model needs gnss_ins.attitude_bias_sigma_deg > 0",
                         column="gnss_ins.attitude_bias_sigma_deg")
    if layout.bias_model == "strip":
        return [bias_prior(k, sigma) for k in range(layout.n_bias)], []
    walk = np.radians(ins.attitude_bias_walk_deg_per_sqrt_s)
    if walk <= 0:
        raise InputError("the 'random-walk' bias model needs gnss_ins.attitude_bias_walk_deg_per_sqrt_s > 0",
                         column="gnss_ins.attitude_bias_walk_deg_per_sqrt_s")
    t = layout.bias_times_s
    return [bias_prior(0, sigma)], [bias_random_walk(k - 1, k, float(t[k] - t[k - 1]), walk)
                                    for k in range(1, layout.n_bias)]


def gnss_shift_priors(layout) -> list:
    """A zero prior on the GNSS shift of each unit (the block, or each strip)."""
    return [gnss_shift_prior(u, layout.gnss_shift_sigma_m) for u in range(layout.n_shift)]


def gnss_drift_priors(layout) -> list:
    """A zero prior on the GNSS drift of each unit (with ``gnss_drift``)."""
    if not layout.gnss_drift:
        return []
    return [gnss_drift_prior(u, layout.gnss_drift_sigma_m_per_s) for u in range(layout.n_shift)]


def _fx_equals_fy(camera: int):
    import gtsam

    H = np.zeros((1, 9))
    H[0, 0], H[0, 1] = 1.0, -1.0

    def error(this, values, jac):
        cal = values.atCal3DS2(this.keys()[0])
        if jac is not None:
            jac[0] = H
        return np.array([cal.fx() - cal.fy()])

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, HELD_FY_MINUS_FX_PX), [calibration_key(camera)],
                              error)


def calibration_priors(block, layout) -> list:
    """Self-calibration: a prior of σ ``calibration_sigma_px`` on focal length and principal point; skew,
    distortion and fy = fx held by tight priors."""
    import gtsam

    if not layout.self_calibration:
        return []
    s = layout.calibration_sigma_px
    sigmas = np.array([s, s, HELD_SKEW_PX, s, s] + [HELD_DISTORTION] * 4)
    out = []
    for c in layout.cameras:
        cal = cal3ds2_from_camera(block.config.cameras[c])
        out.append(gtsam.PriorFactorCal3DS2(calibration_key(c), cal, diagonal_noise(sigmas)))
        out.append(_fx_equals_fy(c))
    return out


def build_graph(block, layout):
    """The whole graph -> ``(gtsam.NonlinearFactorGraph, FactorSpans)``."""
    import gtsam

    graph = gtsam.NonlinearFactorGraph()
    spans = {}
    proj = projection_graphs(block, layout)
    bias_p, bias_w = bias_factors(block, layout)
    parts = {"projection_gcp": proj["projection_gcp"], "projection_tie": proj["projection_tie"],
             "attitude": attitude_factors(block, layout), "gnss": gnss_factors(block, layout),
             "rig": rig_factors(block, layout),
             "gcp_prior": gcp_priors(block, layout), "boresight_prior": boresight_priors(layout),
             "lever_arm_prior": lever_arm_priors(layout), "bias_prior": bias_p, "bias_walk": bias_w,
             "gnss_shift_prior": gnss_shift_priors(layout), "gnss_drift_prior": gnss_drift_priors(layout),
             "calibration_prior": calibration_priors(block, layout)}
    for kind in FACTOR_KINDS:
        start = graph.size()
        part = parts[kind]
        if isinstance(part, gtsam.NonlinearFactorGraph):
            graph.push_back(part)
        else:
            for f in part:
                graph.add(f)
        spans[kind] = (start, graph.size())
    return graph, FactorSpans(spans)
