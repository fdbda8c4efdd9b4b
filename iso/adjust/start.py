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
2. **Boresight** of each camera: with the INS attitudes as they are, the one rotation that best turns all the
   camera's measured rays onto the directions to their points (``R_c^l = R~_b^l M B``, CONVENTIONS.md §2f) --
   Wahba's problem, solved in closed form by an SVD -- with robust (Huber, at :data:`HUBER_MEDIANS` times the
   median misfit) weights.
3. **Rotation of each image** with its centre fixed where the GNSS/INS and the lever arm put it: in the first
   stage, the INS attitude with the new boresight (the images rigid on the INS: the boresight is then the only
   rotation, which converges fast for a precise INS and is not thrown by a noisy one); in the second, each image's
   own Wahba rotation onto its rays, with the INS attitude and the boresight as a prior of the INS σ (a MEMS INS
   with a degree of noise per image).

Each stage repeats 1-3 until the median angular misfit of the rays stops falling by its stall ratio a round
(:data:`STAGES`; or is within :data:`CONSISTENT_SIGMAS` σ of the measurement noise). The rounds use every GCP
measurement and :data:`SUBSET_PER_IMAGE` tie points per image (those seen most often); every point is intersected
once more at the end. This is resection-intersection: it makes the rays consistent within a few rounds but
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

from iso.adjust.init import camera_rays
from iso.adjust.layout import mounts_c2b
from iso.errors import InputError
from iso.geometry.rays import ray_normal_equations
from iso.geometry.rotations import paper_deg_from_boresight

#: Relative weight of the height prior that holds a point with nearly parallel rays (fraction of its rays' mean
#: information): it moves a point intersected by two rays 20 deg apart by about 4% of its height above the median
#: (a start, not a result), one with rays 2 deg apart by 80%.
HEIGHT_PRIOR_RELATIVE = 1e-3
#: Robust weights: Huber at this many times the round's median angular misfit.
HUBER_MEDIANS = 3.0
#: The two stages: (stall ratio, most rounds). A stage stops when a round lowers the median misfit by less than
#: its stall ratio (or the misfit is within CONSISTENT_SIGMAS of the measurement σ). Stage 1 holds the images rigid
#: on the INS attitudes (only the boresight turns: fast for a precise INS, and robust to a noisy one); stage 2 lets
#: each image turn (a MEMS INS with a degree of noise per image).
STAGES = ((0.9, 10), (0.8, 6))
CONSISTENT_SIGMAS = 3.0
#: Tie points per image in the rounds (all GCP measurements too); the final intersection uses every point.
SUBSET_PER_IMAGE = 40
#: The boresight check is trusted once the rays' misfit has fallen at least this much (fraction of the first).
CONSISTENT_FINAL = 0.5
#: Smallest σ of the INS prior of the rotation step (deg): the images, not the INS, turn the cameras here.
PRIOR_FLOOR_DEG = 0.1
#: A boresight the images put farther than this many a-priori σ from the a priori value is refused.
MAX_PRIOR_SIGMAS = 5.0


@dataclass(frozen=True)
class GnssOffsetEstimate:
    """The GNSS block's offset from the GCPs (local ENU, m): mean of intersected minus surveyed over ``n_gcps``
    GCPs, its standard error ``sigma_m`` from their spread, and the ids used. A start value: a common tilt of the
    block that the rounds have not removed moves the intersected GCPs by the same amount for all of them and is not
    in ``sigma_m`` (on a weak block of two short strips, a 10 m offset came out 17.7 +- 0.7 m); the adjustment's
    own GNSS shift and residuals are the measurement."""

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
            parts.append(f"GNSS minus GCPs ({o[0]:+.3f}, {o[1]:+.3f}, {o[2]:+.3f}) m, spread/sqrt(n) ({s[0]:.3f}, "
                         f"{s[1]:.3f}, {s[2]:.3f}) m, from {self.gnss_offset.n_gcps} GCPs (a start value)")
        return "; ".join(parts)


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
    whose rays are nearly parallel (the others barely move). A point whose rays all have zero weight is
    intersected with unit weights; one with no ray at all is returned at the origin (it is not used)."""
    total = np.bincount(point, weights=w, minlength=n_points)
    A, b = ray_normal_equations(C, d, point, n_points, np.where(total[point] > 0, w, 1.0))
    trace = np.trace(A, axis1=1, axis2=2)
    if z_prior is not None:
        wz = HEIGHT_PRIOR_RELATIVE * trace / 2.0
        A[:, 2, 2] += wz
        b[:, 2] += wz * z_prior
    # a tiny ridge keeps points with one ray (or parallel rays) solvable, and unused ones at the origin
    A += (1e-9 * trace + (trace == 0))[:, None, None] * np.eye(3)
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


def _subset(point: np.ndarray, image: np.ndarray, is_gcp_obs: np.ndarray, n_points: int, per_image: int) -> np.ndarray:
    """Observations for the rounds: every GCP measurement and, in each image, those of its ``per_image`` tie points
    seen in most images (which keep the block connected), with all their other measurements -> mask over the
    observations. The rounds only need the geometry, not every measurement."""
    views = np.bincount(point, minlength=n_points)
    order = np.lexsort((-views[point], image))  # by image, then most-seen point first
    first = np.searchsorted(image[order], image[order], side="left")
    rank = np.empty(len(point), dtype=np.int64)
    rank[order] = np.arange(len(point)) - first
    keep_point = np.bincount(point, weights=rank < per_image, minlength=n_points) > 0
    return keep_point[point] | is_gcp_obs


def data_start(block, layout, state, rays=None) -> DataStart:
    """Starting values from the data (see the module docstring) -> :class:`DataStart` with the new state.

    ``state``: the :class:`~iso.adjust.values.BlockState` from the GNSS/INS and the a priori mount
    (:func:`iso.adjust.init.initial_state`); its centres, lever arms, biases and shifts are kept, its rotations,
    ground points and estimated boresights replaced. ``rays``: :func:`iso.adjust.init.camera_rays` if already
    computed. InputError when the images put a boresight far outside its a priori σ (a wrong nominal mount or
    attitude convention).
    """
    imgs, obs = block.images, block.observations
    all_rows, all_point = layout.obs_rows, layout.obs_point
    n_img, n_pts = layout.n_images, layout.n_points
    cam_of_image = np.asarray(imgs.camera)
    if len(all_rows) == 0:
        return DataStart(state, {}, 0, (0.0, 0.0), None)
    all_image = obs.image_index[all_rows]
    # measured rays in photogrammetric camera axes (undistorted), once, and their angular σ
    all_r = camera_rays(block, layout) if rays is None else rays
    focal = np.array([c.focal_px for c in block.config.cameras])[cam_of_image[all_image]]
    all_sigma = obs.sigma_px[all_rows] / focal
    sub = _subset(all_point, all_image, layout.is_gcp[all_point], n_pts, SUBSET_PER_IMAGE)
    image, point, r, w_ray = all_image[sub], all_point[sub], all_r[sub], 1.0 / all_sigma[sub] ** 2
    n_views = np.bincount(all_point, minlength=n_pts)
    M = mounts_c2b(block.config)
    R_b2l = np.asarray(imgs.R_b2l)
    B = np.array(state.boresight, dtype=float)
    C = np.asarray(state.C_l, dtype=float)
    # the INS prior of the rotation step: the INS σ (largest axis), floored
    sigma_prior = np.radians(np.maximum(np.asarray(imgs.sigma_attitude_deg).max(axis=1), PRIOR_FLOOR_DEG))
    w_prior = 1.0 / sigma_prior ** 2
    cam_of_obs = cam_of_image[image]
    RM_obs = (R_b2l @ M[cam_of_image])[image]  # INS attitude through the nominal mount, per observation
    noise = float(np.median(all_sigma))
    z_ref = float(np.median(block.points.xyz_l[:, 2])) if len(block.points) else float(np.median(C[:, 2])) - 100.0
    estimated = [c for c in layout.cameras if layout.estimates_boresight(c)]
    R = R_b2l @ M[cam_of_image] @ B[cam_of_image]
    z_prior, depth, misfits, robust = None, None, [], np.ones(len(image))
    rounds = 0
    for stage, (stall, max_rounds) in enumerate(STAGES):
        first_of_stage = len(misfits)
        for _ in range(max_rounds):
            rounds += 1
            d = np.einsum("nij,nj->ni", R[image], r)
            if depth is None:  # first round: the depth over the known points (or 100 m below the flight)
                depth = np.maximum(np.abs((C[image, 2] - z_ref) / np.minimum(d[:, 2], -1e-3)), 1.0)
            X = intersect(C[image], d, point, n_pts, robust / depth ** 2, z_prior)
            if z_prior is None:
                good = (n_views >= 3) & (np.bincount(point, minlength=n_pts) > 0)
                z_prior = float(np.median(X[good if good.any() else np.bincount(point, minlength=n_pts) > 0, 2]))
                X = intersect(C[image], d, point, n_pts, robust / depth ** 2, z_prior)
            v = X[point] - C[image]
            depth = np.maximum(np.linalg.norm(v, axis=1), 1e-3)
            v /= depth[:, None]
            angle = _angles(v, d)
            med = float(np.median(angle))
            misfits.append(med)
            robust = np.minimum(1.0, HUBER_MEDIANS * med / np.maximum(angle, 1e-15))
            robust[np.einsum("ni,ni->n", v, d) <= 0.0] = 0.0  # a point behind the camera this round: no say
            # boresight step: with the INS attitudes as they are, the one rotation of each camera that turns all
            # its rays onto the directions to their points
            u = np.einsum("nji,nj->ni", RM_obs, v)  # in nominal-mount camera axes
            for c in estimated:
                mine = cam_of_obs == c
                B[c] = wahba(np.zeros(int(mine.sum()), np.int64), u[mine], r[mine], (robust * w_ray)[mine], 1,
                             B[c][None], np.zeros(1))[0]
            if stage == 0:  # rigid on the INS: the boresight is the only rotation
                R = R_b2l @ M[cam_of_image] @ B[cam_of_image]
            else:  # each image's own rotation, with the INS attitude and the boresight as its prior
                R = wahba(image, v, r, robust * w_ray, n_img, R_b2l @ M[cam_of_image] @ B[cam_of_image], w_prior)
            if med <= CONSISTENT_SIGMAS * noise or (len(misfits) - first_of_stage > 1 and
                                                    med > stall * misfits[-2]):
                break
    # every point at the final rotations, and the misfit there
    d = np.einsum("nij,nj->ni", R[all_image], all_r)
    depth = np.maximum(np.abs((C[all_image, 2] - z_prior) / np.minimum(d[:, 2], -1e-3)), 1.0)
    X = intersect(C[all_image], d, all_point, n_pts, 1.0 / depth ** 2, z_prior)
    v = X[all_point] - C[all_image]
    final = float(np.median(_angles(v / np.linalg.norm(v, axis=1)[:, None], d)))
    gnss = _gnss_offset(block, layout, X, n_views)
    boresight_deg = {}
    for c in estimated:
        mp = layout.mounts[c]
        b = np.array(paper_deg_from_boresight(B[c]), dtype=float)
        sigma = np.sqrt(np.diag(mp.boresight_cov_deg2))
        far = np.abs(b - mp.boresight_deg) > MAX_PRIOR_SIGMAS * sigma
        if far.any() and final <= CONSISTENT_FINAL * misfits[0]:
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
