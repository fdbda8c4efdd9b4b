"""Starting values from the data: what the GNSS/INS records cannot give within the linear range.

The ISO adjustment is solved by linearisation, which converges only from a start inside the range where the
measurements are nearly linear in the unknowns. The GNSS/INS records and the a priori mount give such a start for
the positions (centimetres to metres), but not always for the attitudes: an a priori boresight of 0 against a
true one of 2-3 deg (a new mount, a gimbal, an oblique camera), a MEMS INS with 0.5-1 deg of noise per image, or
both, put the tie points triangulated from those poses tens of metres off and the Gauss-Newton step out of its
range. So, before the joint adjustment, :func:`data_start` makes the image rotations agree with the image
measurements, with nothing but the geometry of the rays:

1. **Intersection**: every ground point (tie points and GCPs alike) from its rays, by least squares on the
   perpendicular distances, each ray weighted by ``1 / depth^2`` (so that the misfit is an angle); points whose
   rays are nearly parallel are held at the median height of the others by a weak height prior
   (:data:`HEIGHT_PRIOR_RELATIVE` of their ray information), instead of being thrown to infinity or behind a
   camera.
2. **Rotation of each image** with its centre fixed where the GNSS/INS and the lever arm put it: the rotation
   that best turns the image's measured rays onto the directions to its points -- Wahba's problem, solved in
   closed form by an SVD per image -- with robust (Huber, at :data:`HUBER_MEDIANS` times the median misfit)
   weights, and a loose prior towards the INS attitude with the current boresight (σ = the INS σ combined with the
   boresight's a priori σ) that only matters where an image has too few rays.
3. **Boresight** of each camera: the mean on SO(3) of ``M^T R~_b^l^T R_c^l`` over its images (``R_c^l = R~_b^l M
   B``, CONVENTIONS.md §2f), which also moves the INS prior of step 2.

Steps 1-3 are repeated until the median angular misfit of the rays stops falling by more than
:data:`STALL_RATIO` a round (or is within :data:`CONSISTENT_SIGMAS` σ of the measurement noise), at most
:data:`MAX_ROUNDS` rounds. This is resection-intersection: it makes the rays consistent within a few rounds but
converges slowly along the block's weak deformations (a common tilt of neighbouring images), which is exactly what
the adjustment's Gauss-Newton steps then do in two or three iterations.

What it gives the adjustment: the image rotations, the ground points, each camera's boresight, and -- where GCPs
are measured in two images or more -- the offset between the block that the GNSS positions carry and the GCPs
(each GCP's intersected position minus its surveyed one, robust mean over the GCPs; a datum or antenna-height
error of the GNSS shows here), which :func:`iso.adjust.pipeline.adjust_block` uses to start a block GNSS shift
and to warn when it is large against the declared σ.

When it cannot work: an image with no measurements keeps its INS attitude (with the new boresight); a block
whose images share no tie points (every image alone) gives no consistent rays; a boresight that the images put
farther from the a priori value than :data:`MAX_PRIOR_SIGMAS` times its σ means the nominal mount or the attitude
convention is wrong, not the boresight: :class:`~iso.errors.InputError` saying so (give the right
``[mount].nominal``, or an a priori ``boresight_deg`` near the value reported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iso.adjust.layout import mounts_c2b
from iso.errors import InputError
from iso.rotations import exp_so3, log_so3, paper_deg_from_boresight

#: Relative weight of the height prior that holds a point with nearly parallel rays (fraction of its rays' mean
#: information): it moves a well-intersected point (rays 20 deg apart) by about 1% of its height above the median.
HEIGHT_PRIOR_RELATIVE = 1e-3
#: Robust weights: Huber at this many times the round's median angular misfit.
HUBER_MEDIANS = 3.0
#: Stop when a round lowers the median misfit by less than this factor (or it is within CONSISTENT_SIGMAS of the
#: measurement σ), after at most MAX_ROUNDS rounds.
STALL_RATIO = 0.8
CONSISTENT_SIGMAS = 3.0
MAX_ROUNDS = 8
#: Smallest σ of the INS prior of the rotation step (deg): the images, not the INS, turn the cameras here.
PRIOR_FLOOR_DEG = 0.1
#: A boresight the images put farther than this many a-priori σ from the a priori value is refused.
MAX_PRIOR_SIGMAS = 5.0
#: Karcher-mean iterations on SO(3) (each is exact to second order in the spread; 3 reach 1e-12 rad).
KARCHER_ITERATIONS = 3


@dataclass(frozen=True)
class GnssOffsetEstimate:
    """The GNSS block's offset from the GCPs (local ENU, m): mean of intersected minus surveyed over ``n_gcps``
    GCPs, its standard error ``sigma_m`` from their spread, and the ids used."""

    offset_m: np.ndarray
    sigma_m: np.ndarray
    n_gcps: int
    gcp_ids: tuple


@dataclass(frozen=True)
class DataStart:
    """The outcome of :func:`data_start`: the new state, each camera's boresight (paper deg) as the images see it,
    the rounds, the median angular misfit of the rays (arcsec) before and after, and the GNSS offset (or None)."""

    state: object
    boresight_deg: dict
    rounds: int
    misfit_arcsec: tuple
    gnss_offset: GnssOffsetEstimate | None

    def as_dict(self) -> dict:
        """A JSON-able record (calibration.json ``start``)."""
        out = {"method": "data", "rounds": self.rounds, "ray_misfit_arcsec": list(self.misfit_arcsec),
               "boresight_deg_from_images": {k: v.tolist() for k, v in self.boresight_deg.items()}}
        if self.gnss_offset is not None:
            out["gnss_minus_gcps_m"] = self.gnss_offset.offset_m.tolist()
            out["gnss_minus_gcps_sigma_m"] = self.gnss_offset.sigma_m.tolist()
            out["gnss_minus_gcps_n"] = self.gnss_offset.n_gcps
        return out

    def summary(self) -> str:
        parts = [f"data start: {self.rounds} rounds of intersection and resection, ray misfit "
                 f"{self.misfit_arcsec[0]:.0f}\" -> {self.misfit_arcsec[1]:.1f}\" (median)"]
        for name, b in self.boresight_deg.items():
            parts.append(f"boresight of {name!r} from the images ({b[0]:+.4f}, {b[1]:+.4f}, {b[2]:+.4f}) deg")
        if self.gnss_offset is not None:
            o, s = self.gnss_offset.offset_m, self.gnss_offset.sigma_m
            parts.append(f"GNSS minus GCPs ({o[0]:+.3f}, {o[1]:+.3f}, {o[2]:+.3f}) m ± ({s[0]:.3f}, {s[1]:.3f}, "
                         f"{s[2]:.3f}) from {self.gnss_offset.n_gcps} GCPs")
        return "; ".join(parts)


def karcher_mean(R: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean on SO(3) of rotations (N, 3, 3): ``M <- M Exp(mean_w Log(M^T R_i))``, from the first."""
    R = np.asarray(R, dtype=float)
    w = np.ones(len(R)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    M = R[int(np.argmax(w))]
    for _ in range(KARCHER_ITERATIONS):
        M = M @ exp_so3(np.einsum("n,ni->i", w, log_so3(M.T[None] @ R)))
    return M


def wahba(image: np.ndarray, v: np.ndarray, r: np.ndarray, w: np.ndarray, n_images: int, R_prior: np.ndarray,
          w_prior: np.ndarray) -> np.ndarray:
    """Per image the rotation R (photo camera -> local) that minimises ``sum_j w_j |v_j - R r_j|^2 + w0 |R -
    R_prior|_F^2 / 2`` -> (n_images, 3, 3): unit rays ``r`` (camera axes) onto unit directions ``v`` (local),
    grouped by ``image``. Closed form: ``R = U diag(1, 1, det(U V^T)) V^T`` from the SVD of ``sum w v r^T + w0
    R_prior / 2``. To second order in the misfit angles the cost is ``sum w_j angle_j^2 + w0 angle_prior^2``."""
    outer = (w[:, None, None] * v[:, :, None] * r[:, None, :]).reshape(-1, 9)
    B = np.stack([np.bincount(image, weights=outer[:, k], minlength=n_images) for k in range(9)], -1)
    B = B.reshape(n_images, 3, 3) + 0.5 * w_prior[:, None, None] * R_prior
    U, _, Vt = np.linalg.svd(B)
    D = np.ones((n_images, 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    return U @ (D[:, :, None] * Vt)


def intersect(C: np.ndarray, d: np.ndarray, point: np.ndarray, n_points: int, w: np.ndarray,
              z_prior: float | None) -> np.ndarray:
    """Weighted least-squares intersection of rays ``C + s d`` (unit ``d``) grouped by ``point`` -> (P, 3); with
    ``z_prior`` a height prior of :data:`HEIGHT_PRIOR_RELATIVE` of each point's mean ray information holds points
    whose rays are nearly parallel (the others barely move)."""
    P = (np.eye(3) - d[:, :, None] * d[:, None, :]) * w[:, None, None]
    Pc = np.einsum("nij,nj->ni", P, C)
    A = np.stack([np.bincount(point, weights=P[:, i, j], minlength=n_points) for i in range(3) for j in range(3)],
                 -1).reshape(n_points, 3, 3)
    b = np.stack([np.bincount(point, weights=Pc[:, i], minlength=n_points) for i in range(3)], -1)
    trace = np.trace(A, axis1=1, axis2=2)
    if z_prior is not None:
        wz = HEIGHT_PRIOR_RELATIVE * trace / 2.0
        A[:, 2, 2] += wz
        b[:, 2] += wz * z_prior
    else:  # a tiny ridge keeps points with one ray (or parallel rays) solvable; they are held by z_prior next
        A += (1e-9 * trace + 1e-300)[:, None, None] * np.eye(3)
    return np.linalg.solve(A, b[:, :, None])[:, :, 0]


def _angles(v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Angle (rad) between unit vectors, accurate for small angles."""
    return np.arctan2(np.linalg.norm(np.cross(v, d), axis=1), np.einsum("ni,ni->n", v, d))


def _gnss_offset(block, layout, X: np.ndarray, n_views: np.ndarray) -> GnssOffsetEstimate | None:
    gcp = np.flatnonzero(layout.is_gcp & (n_views >= 2))
    if len(gcp) == 0:
        return None
    diff = X[gcp] - block.points.xyz_l[layout.gcp_row[gcp]]
    if len(gcp) >= 3:  # robust: GCPs farther than 5 MAD from the median (a blunder, a mislabelled point) left out
        med = np.median(diff, axis=0)
        mad = 1.4826 * np.median(np.abs(diff - med), axis=0)
        keep = np.all(np.abs(diff - med) <= 5.0 * np.maximum(mad, 0.05), axis=1)
        if keep.sum() >= 2:
            gcp, diff = gcp[keep], diff[keep]
    n = len(gcp)
    offset = diff.mean(axis=0)
    spread = diff.std(axis=0, ddof=1) if n >= 2 else np.full(3, np.inf)
    survey = np.sqrt(np.mean(block.points.sigma_m[layout.gcp_row[gcp]] ** 2, axis=0))
    return GnssOffsetEstimate(offset, np.maximum(spread, survey) / math.sqrt(n), n,
                              tuple(layout.point_ids[gcp].tolist()))


def data_start(block, layout, state) -> DataStart:
    """Starting values from the data (see the module docstring) -> :class:`DataStart` with the new state.

    ``state``: the :class:`~iso.adjust.values.BlockState` from the GNSS/INS and the a priori mount
    (:func:`iso.adjust.init.initial_state`); its centres, lever arms, biases and shifts are kept, its rotations,
    ground points and estimated boresights replaced. InputError when the images put a boresight far outside its
    a priori σ (a wrong nominal mount or attitude convention).
    """
    imgs, obs = block.images, block.observations
    rows, point = layout.obs_rows, layout.obs_point
    image = obs.image_index[rows]
    n_img, n_pts = layout.n_images, layout.n_points
    cam_of_image = np.asarray(imgs.camera)
    if len(rows) == 0:
        return DataStart(state, {}, 0, (0.0, 0.0), None)
    # measured rays in photogrammetric camera axes (undistorted), once
    r = np.zeros((len(rows), 3))
    sigma_ray = np.zeros(len(rows))
    for c in layout.cameras:
        sel = cam_of_image[image] == c
        camera = block.config.cameras[c]
        r[sel] = camera.ray_l_from_pixel(np.eye(3), obs.uv_px[rows[sel]])
        sigma_ray[sel] = obs.sigma_px[rows[sel]] / camera.focal_px
    n_views = np.bincount(point, minlength=n_pts)
    M = mounts_c2b(block.config)
    R_b2l = np.asarray(imgs.R_b2l)
    B = np.array(state.boresight, dtype=float)
    C = np.asarray(state.C_l, dtype=float)
    R = np.array(state.R_c2l, dtype=float)
    # the loose INS prior of the rotation step: INS σ (largest axis) and the boresight's a priori σ
    sigma_b = np.array([layout.mounts[c].boresight_cov_deg2.max() ** 0.5 if layout.estimates_boresight(c) else 0.0
                        for c in range(len(block.config.cameras))]) if layout.cameras else np.zeros(0)
    sigma_prior = np.radians(np.maximum(np.hypot(np.asarray(imgs.sigma_attitude_deg).max(axis=1),
                                                 sigma_b[cam_of_image]), PRIOR_FLOOR_DEG))
    w_prior = 1.0 / sigma_prior ** 2
    w_ray = 1.0 / sigma_ray ** 2
    noise = float(np.median(sigma_ray))
    z_prior, depth, misfits, robust = None, None, [], np.ones(len(rows))
    X = np.asarray(state.X_l, dtype=float)
    rounds = 0
    for rounds in range(1, MAX_ROUNDS + 1):
        d = np.einsum("nij,nj->ni", R[image], r)
        if depth is None:  # first round: the depth a level camera would have over the known points or the flight
            z_ref = float(np.median(block.points.xyz_l[:, 2])) if len(block.points) else float(np.median(C[:, 2])) - \
                100.0
            depth = np.maximum(np.abs((C[image, 2] - z_ref) / np.minimum(d[:, 2], -1e-3)), 1.0)
        X = intersect(C[image], d, point, n_pts, robust / depth ** 2, z_prior)
        if z_prior is None:
            good = n_views >= 3
            z_prior = float(np.median(X[good if good.any() else slice(None), 2]))
            X = intersect(C[image], d, point, n_pts, robust / depth ** 2, z_prior)
        v = X[point] - C[image]
        depth = np.maximum(np.linalg.norm(v, axis=1), 1e-3)
        v /= depth[:, None]
        angle = _angles(v, d)
        med = float(np.median(angle))
        misfits.append(med)
        robust = np.minimum(1.0, HUBER_MEDIANS * med / np.maximum(angle, 1e-15))
        robust[np.einsum("ni,ni->n", v, d) <= 0.0] = 0.0  # a point behind the camera this round: no say
        R_prior = R_b2l @ M[cam_of_image] @ B[cam_of_image]
        R = wahba(image, v, r, robust * w_ray, n_img, R_prior, w_prior)
        for c in layout.cameras:
            if layout.estimates_boresight(c):
                mine = cam_of_image == c
                B[c] = karcher_mean(np.swapaxes(M[c], -1, -2)[None] @ np.swapaxes(R_b2l[mine], -1, -2) @ R[mine])
        if med <= CONSISTENT_SIGMAS * noise or (len(misfits) > 1 and med > STALL_RATIO * misfits[-2]):
            break
    # the points and misfit at the final rotations
    d = np.einsum("nij,nj->ni", R[image], r)
    X = intersect(C[image], d, point, n_pts, robust / depth ** 2, z_prior)
    v = X[point] - C[image]
    final = float(np.median(_angles(v / np.linalg.norm(v, axis=1)[:, None], d)))
    gnss = _gnss_offset(block, layout, X, n_views)
    boresight_deg = {}
    for c in layout.cameras:
        if not layout.estimates_boresight(c):
            continue
        mp = layout.mounts[c]
        b = np.array(paper_deg_from_boresight(B[c]), dtype=float)
        sigma = np.sqrt(np.diag(mp.boresight_cov_deg2))
        far = np.abs(b - mp.boresight_deg) > MAX_PRIOR_SIGMAS * sigma
        if far.any() and final <= 10.0 * CONSISTENT_SIGMAS * noise:
            name = block.config.cameras[c].name
            raise InputError(
                f"the images of camera {name!r} put its boresight at ({b[0]:+.2f}, {b[1]:+.2f}, {b[2]:+.2f}) deg, "
                f"more than {MAX_PRIOR_SIGMAS:g} sigma ({sigma.max():g} deg) from the a priori "
                f"({mp.boresight_deg[0]:+.2f}, {mp.boresight_deg[1]:+.2f}, {mp.boresight_deg[2]:+.2f}) deg: the "
                "nominal mount ([mount].nominal) or the attitude convention does not describe this camera; give "
                "the right mount, or an a priori boresight near that value with its sigma",
                column="mount.boresight_deg")
        boresight_deg[block.config.cameras[c].name] = b
    gcp = layout.is_gcp
    X[gcp] = block.points.xyz_l[layout.gcp_row[gcp]]  # GCPs start where they were surveyed
    new = state.with_(R_c2l=R, X_l=X, boresight=B)
    arcsec = math.degrees(1.0) * 3600.0
    return DataStart(new, boresight_deg, rounds, (misfits[0] * arcsec, final * arcsec), gnss)
