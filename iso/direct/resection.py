"""Single-image resection from ground control points: OpenCV start, GTSAM refinement, marginal covariance.

The first step of the paper's direct orientation method (Zhao & Qi §2.3; docs/DESIGN.md "direct method"): the EO of
every calibration image from the GCPs it sees, with an honest covariance.

* Starts: ``cv2.solvePnP`` (SQPnP and EPnP) and, for >= 6 points, ``solvePnPRansac``, with the camera matrix and
  the distortion (k1, k2, p1, p2, k3); in a block, the GNSS/INS pose first. Each start is refined; the solution
  is the one with the smallest chi2, and it must explain every measurement to :data:`RESIDUAL_GATE_SIGMAS` (a
  wrong local minimum, frequent with 4-5 points, or a blunder is reported, never used).
* Refinement: a GTSAM graph with one ``Pose3`` and the image's GCPs as ``Point3`` variables, each with a prior of
  its survey sigma (east, north, up), and one ``GenericProjectionFactorCal3DS2`` per measurement with its pixel
  sigma. This is the rigorous model: the survey error of a GCP enters the pose covariance, and the cross-covariance
  pose/GCP says how the pose moves with a shift of that GCP, which couples images that share it
  (:attr:`Resection.gain_rot_photo`). A camera with k3 goes through
  :meth:`iso.geometry.camera.Camera.calibration_for_graph`
  (ideal pixels with their propagated 2x2 covariance).

Pose covariance (``Resection.cov_pose``, 6x6): GTSAM's ``Pose3`` tangent, **rotation then translation**, both in
**CV camera axes** k (x right, y down, z forward), as a right perturbation: ``pose = pose_hat * Exp(xi)``. So the
rotation part perturbs ``R_k2l`` on the right; in photogrammetric camera axes it is ``F xi_rot``
(:attr:`Resection.cov_rot_photo`); the centre moves by ``R_k2l xi_trans`` (:attr:`Resection.cov_centre_l`).

Bad geometry is never used silently: fewer than :data:`MIN_GCPS` points, or collinear ones, is an InputError in
:func:`resect_image`; a near-degenerate configuration (rotation sigma above ``max_sigma_rot_deg``, or a singular
covariance) is a NumericalError. :func:`resect_block` reports such images in ``skipped`` with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.errors import InputError, NumericalError
from iso.adjust.keys import point_key, pose_key
from iso.geometry.rotations import F_CV_PHOTO

#: Fewer GCPs than this in an image: no resection (the pose has 6 unknowns; 3 points leave up to 4 solutions).
MIN_GCPS = 4
#: Collinear: smallest / largest singular value of the centred point set (image or ground) below this.
COLLINEAR_RATIO = 0.01
#: Default: a resection whose largest rotation sigma exceeds this is too weak to calibrate a boresight with.
MAX_SIGMA_ROT_DEG = 1.0
#: Condition number of the pose's correlation matrix above which the geometry counts as degenerate.
MAX_CORRELATION_CONDITION = 1e10
#: Survey sigmas below this (m) are raised to it: a fixed GCP is a very tight prior, not a constraint.
MIN_SIGMA_GCP_M = 1e-6
#: A solution with any pixel residual above this many sigmas is rejected (chance: ~1e-9 per coordinate).
RESIDUAL_GATE_SIGMAS = 6.0
_MAX_ITERATIONS = 100


@dataclass(frozen=True)
class Resection:
    """The EO of one image from its GCPs, with its covariance (frames and tangent order: module docstring).

    ``R_c2l``: photogrammetric camera to local; ``C_l``: perspective centre in l (m). ``cov_pose`` (6, 6): rad^2 and
    m^2, Pose3 tangent (rotation, translation), CV camera axes. ``point_ids`` (n,): the GCPs used;
    ``cov_pose_points`` (n, 6, 3): cross-covariance of the pose tangent with each GCP's local coordinates;
    ``cov_points_prior`` (n, 3, 3): their survey covariance (m^2, local axes). ``residuals_px`` (n, 2): measured
    minus projected pixels at the solution. ``chi2``: sum of the squared whitened residuals (pixels and GCP priors),
    with ``dof = 2n - 6`` degrees of freedom.
    """

    image_id: str
    R_c2l: np.ndarray
    C_l: np.ndarray
    cov_pose: np.ndarray
    point_ids: np.ndarray
    cov_pose_points: np.ndarray
    cov_points_prior: np.ndarray
    residuals_px: np.ndarray
    chi2: float
    dof: int
    iterations: int

    @property
    def n_points(self) -> int:
        return len(self.point_ids)

    @property
    def rms_px(self) -> float:
        """Root mean square of the pixel residuals (both coordinates)."""
        return float(np.sqrt(np.mean(self.residuals_px**2)))

    @property
    def sigma0(self) -> float:
        """a-posteriori standard deviation of unit weight, ``sqrt(chi2 / dof)`` (about 1 if the sigmas are right)."""
        return float(np.sqrt(self.chi2 / self.dof)) if self.dof > 0 else float("nan")

    @property
    def R_k2l(self) -> np.ndarray:
        return self.R_c2l @ F_CV_PHOTO

    @property
    def cov_rot_photo(self) -> np.ndarray:
        """Covariance (rad^2) of the right rotation perturbation of ``R_c2l``, photogrammetric camera axes."""
        return F_CV_PHOTO @ self.cov_pose[:3, :3] @ F_CV_PHOTO

    @property
    def cov_centre_l(self) -> np.ndarray:
        """Covariance (m^2) of the perspective centre, local axes."""
        return self.R_k2l @ self.cov_pose[3:, 3:] @ self.R_k2l.T

    @property
    def sigma_rot_deg(self) -> float:
        """The largest rotation standard deviation (deg): square root of the largest eigenvalue."""
        return float(np.degrees(np.sqrt(np.linalg.eigvalsh(self.cov_pose[:3, :3])[-1])))

    @property
    def gain_rot_photo(self) -> np.ndarray:
        """(n, 3, 3): d(rotation perturbation, photo axes) / d(surveyed coordinates of GCP j), rad per m.

        Linear GLS: ``Cov[pose, X_j] Sigma_Xj^-1``. The rotation error is ``sum_j gain_j dX_j`` plus a part from
        the pixel noise alone (:attr:`cov_rot_photo_pixels`), independent between images.
        """
        G = self.cov_pose_points[:, :3, :] @ np.linalg.inv(self.cov_points_prior)
        return F_CV_PHOTO @ G

    @property
    def gain_centre_l(self) -> np.ndarray:
        """(n, 3, 3): d(perspective centre, local axes) / d(surveyed coordinates of GCP j), m per m."""
        G = self.cov_pose_points[:, 3:, :] @ np.linalg.inv(self.cov_points_prior)
        return self.R_k2l @ G

    @property
    def cov_rot_photo_pixels(self) -> np.ndarray:
        """The part of :attr:`cov_rot_photo` due to the pixel noise alone (the GCP survey part removed)."""
        G = self.gain_rot_photo
        return _symmetric(self.cov_rot_photo - np.einsum("jab,jbc,jdc->ad", G, self.cov_points_prior, G))

    @property
    def cov_centre_l_pixels(self) -> np.ndarray:
        """The part of :attr:`cov_centre_l` due to the pixel noise alone."""
        G = self.gain_centre_l
        return _symmetric(self.cov_centre_l - np.einsum("jab,jbc,jdc->ad", G, self.cov_points_prior, G))

    def pose3(self):
        """The pose as ``gtsam.Pose3`` (CV camera axes -> local)."""
        import gtsam

        return gtsam.Pose3(gtsam.Rot3(self.R_k2l), np.asarray(self.C_l, dtype=float))


@dataclass(frozen=True)
class SkippedImage:
    """An image the resection did not use, and why."""

    image_id: str
    n_gcps: int
    reason: str


@dataclass(frozen=True)
class BlockResections:
    """The resections of a block: ``resections[k]`` is of image ``image_index[k]`` (row of ``Block.images``)."""

    resections: tuple[Resection, ...]
    image_index: np.ndarray
    skipped: tuple[SkippedImage, ...]

    def __len__(self) -> int:
        return len(self.resections)


def _symmetric(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + np.swapaxes(A, -1, -2))


# -------------------------------------------------------------------------------------------------- geometry
def gcp_geometry_problem(camera, uv_px, xyz_l) -> str | None:
    """Why these GCP measurements cannot give a resection (a sentence), or None if they can.

    Checks: at least :data:`MIN_GCPS` points, no GCP twice, points not collinear on the ground nor in the image
    (smallest / largest singular value of the centred set below :data:`COLLINEAR_RATIO`).
    """
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    X = np.asarray(xyz_l, dtype=float).reshape(-1, 3)
    n = len(uv)
    if n < MIN_GCPS:
        return f"only {n} GCP(s) measured (a resection needs >= {MIN_GCPS})"
    if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(X))):
        return "non-finite GCP or pixel coordinates"
    if len(np.unique(np.round(X, 6), axis=0)) < n:
        return "the same ground point appears twice"
    xn = camera.undistort_normalized((uv - np.array([camera.cx_px, camera.cy_px])) / camera.focal_px)
    for what, P in (("on the ground", X), ("in the image", xn)):
        s = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
        if s[0] <= 0.0 or s[1] / s[0] < COLLINEAR_RATIO:
            return f"the GCPs are collinear {what} (spread ratio {s[1] / max(s[0], 1e-300):.2g} < {COLLINEAR_RATIO})"
    return None


# ---------------------------------------------------------------------------------------------------- start
def _opencv_starts(camera, uv: np.ndarray, X: np.ndarray, sigma_px: np.ndarray) -> list:
    """Candidate starts (R_k2l, C_l) from OpenCV PnP on the distorted pixels (SQPnP, EPnP, and RANSAC for >= 6
    points), with every GCP in front of the camera; object points centred for conditioning."""
    import cv2

    X0 = X.mean(axis=0)
    obj = np.ascontiguousarray(X - X0, dtype=np.float64).reshape(-1, 1, 3)
    img = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 1, 2)
    dist = np.array([camera.k1, camera.k2, camera.p1, camera.p2, camera.k3])
    found = []
    for flag in (cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_EPNP):
        try:  # SQPnP asserts on a point set of vanishing spread
            ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, dist, flags=flag)
        except cv2.error:
            ok = False
        if ok:
            found.append((rvec, tvec))
    if len(uv) >= 6:
        try:
            ok, rvec, tvec, _ = cv2.solvePnPRansac(
                obj, img, camera.K, dist, flags=cv2.SOLVEPNP_EPNP, iterationsCount=500,
                reprojectionError=max(5.0 * float(np.median(sigma_px)), 2.0), confidence=0.9999)
        except cv2.error:
            ok = False
        if ok:
            found.append((rvec, tvec))
    starts = []
    for rvec, tvec in found:
        R_k2l = cv2.Rodrigues(rvec)[0].T
        C = X0 - R_k2l @ np.asarray(tvec, dtype=float).reshape(3)
        if np.all((X - C) @ R_k2l[:, 2] > 0.0):
            starts.append((R_k2l, C))
    return starts


def _refine(camera, R_k2l0, C0, uv, sig_px, X, sig_X):
    """GTSAM refinement from one start: (graph, result, iterations); NumericalError if it fails."""
    import gtsam

    calibration, undistort = camera.calibration_for_graph()
    if undistort is None:
        measured = uv
        noises = [gtsam.noiseModel.Isotropic.Sigma(2, float(s)) for s in sig_px]
    else:
        measured = undistort(uv)
        noises = [gtsam.noiseModel.Gaussian.Covariance(c) for c in undistort.cov_ideal_px2(uv, sig_px)]
    xk = pose_key(0)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    values.insert(xk, gtsam.Pose3(gtsam.Rot3(R_k2l0), np.asarray(C0, dtype=float)))
    for j in range(len(uv)):
        pk = point_key(j)
        values.insertPoint3(pk, X[j])
        graph.add(gtsam.PriorFactorPoint3(pk, X[j], gtsam.noiseModel.Diagonal.Sigmas(sig_X[j])))
        graph.add(gtsam.GenericProjectionFactorCal3DS2(measured[j], noises[j], xk, pk, calibration))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(_MAX_ITERATIONS)
    params.setRelativeErrorTol(1e-14)
    params.setAbsoluteErrorTol(1e-14)
    try:
        optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        result = optimizer.optimize()
    except RuntimeError as exc:  # GTSAM: indeterminant system, cheirality
        raise NumericalError(f"resection adjustment failed: {exc}") from None
    if optimizer.iterations() >= _MAX_ITERATIONS:
        raise NumericalError(f"resection did not converge in {_MAX_ITERATIONS} iterations")
    return graph, result, int(optimizer.iterations())


def _residuals(camera, result, uv, n) -> np.ndarray:
    """Measured minus projected pixels at a solution (NaN for points behind the camera)."""
    pose = result.atPose3(pose_key(0))
    R_c2l = np.asarray(pose.rotation().matrix(), dtype=float) @ F_CV_PHOTO
    X_hat = np.array([result.atPoint3(point_key(j)) for j in range(n)])
    projected, _ = camera.project(R_c2l, np.asarray(pose.translation(), dtype=float), X_hat)
    return uv - projected


# ------------------------------------------------------------------------------------------------ refinement
def resect_image(camera, uv_px, sigma_px, xyz_l, sigma_xyz_m, *, point_ids=None, image_id: str = "",
                 max_sigma_rot_deg: float = MAX_SIGMA_ROT_DEG, start=None) -> Resection:
    """Resection of one image from n GCP measurements (module docstring).

    ``camera``: :class:`iso.geometry.camera.Camera`; ``uv_px`` (n, 2): measured (distorted) pixels, FORMAT.md
    convention;
    ``sigma_px`` (n,) or a scalar; ``xyz_l`` (n, 3): surveyed GCPs in the local frame; ``sigma_xyz_m`` (n, 3) or
    (3,): their survey sigmas along the local axes (east, north, up); ``start``: an optional approximate pose
    ``(R_c2l, C_l)`` (e.g. from the GNSS/INS), tried before the OpenCV starts. The solution is the refined start
    with the smallest chi2. InputError for < 4 or collinear GCPs; NumericalError when every start fails, when the
    residuals are inconsistent with the sigmas (any above :data:`RESIDUAL_GATE_SIGMAS`: a blunder, a wrong GCP id,
    or no start near the solution), or when the geometry is too weak (rotation sigma > ``max_sigma_rot_deg``).
    """
    import gtsam

    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    X = np.asarray(xyz_l, dtype=float).reshape(-1, 3)
    n = len(uv)
    label = f"image {image_id}: " if image_id else ""
    if len(X) != n:
        raise InputError(f"{label}{n} pixel measurements but {len(X)} ground points")
    sig_px = np.broadcast_to(np.asarray(sigma_px, dtype=float), (n,)).copy()
    sig_X = np.maximum(np.broadcast_to(np.asarray(sigma_xyz_m, dtype=float), (n, 3)), MIN_SIGMA_GCP_M)
    if not (np.all(np.isfinite(sig_px)) and np.all(sig_px > 0)):
        raise InputError(f"{label}pixel sigmas must be finite and > 0")
    if not np.all(np.isfinite(sig_X)):
        raise InputError(f"{label}GCP sigmas must be finite")
    ids = np.array([str(j) for j in range(n)] if point_ids is None else [str(p) for p in point_ids], dtype=object)
    problem = gcp_geometry_problem(camera, uv, X)
    if problem:
        raise InputError(label + problem)

    starts = [] if start is None else [(np.asarray(start[0], dtype=float) @ F_CV_PHOTO, np.asarray(start[1]))]
    starts += _opencv_starts(camera, uv, X, sig_px)
    best, failure = None, "OpenCV found no pose in front of the camera"
    for R_k2l0, C0 in starts:
        try:
            graph, result, iterations = _refine(camera, R_k2l0, C0, uv, sig_px, X, sig_X)
        except NumericalError as exc:
            failure = str(exc)
            continue
        chi2 = 2.0 * graph.error(result)
        if best is None or chi2 < best[0]:
            best = (chi2, graph, result, iterations)
        worst = np.nanmax(np.abs(_residuals(camera, result, uv, n)) / sig_px[:, None], initial=np.inf)
        if worst <= RESIDUAL_GATE_SIGMAS:
            break
    if best is None:
        raise NumericalError(f"{label}{failure}")
    chi2, graph, result, iterations = best
    residuals = _residuals(camera, result, uv, n)
    worst = np.abs(residuals) / sig_px[:, None]
    if not np.all(np.isfinite(worst)):
        raise NumericalError(f"{label}the adjusted pose puts GCPs behind the camera")
    if worst.max() > RESIDUAL_GATE_SIGMAS:
        j = int(np.argmax(worst.max(axis=1)))
        raise NumericalError(f"{label}inconsistent GCP measurements: GCP {ids[j]} has a residual of "
                             f"{np.abs(residuals[j]).max():.3g} px (> {RESIDUAL_GATE_SIGMAS:g} sigma; a blunder or "
                             f"a wrong point id?)")
    xk = pose_key(0)
    try:
        joint = gtsam.Marginals(graph, result).jointMarginalCovariance([xk] + [point_key(j) for j in range(n)])
    except RuntimeError as exc:
        raise NumericalError(f"{label}degenerate GCP geometry: {exc}") from None
    cov_pose = _symmetric(np.asarray(joint.at(xk, xk), dtype=float))
    _check_covariance(cov_pose, max_sigma_rot_deg, label)
    pose = result.atPose3(xk)
    return Resection(
        image_id=str(image_id), R_c2l=np.asarray(pose.rotation().matrix(), dtype=float) @ F_CV_PHOTO,
        C_l=np.asarray(pose.translation(), dtype=float).copy(), cov_pose=cov_pose, point_ids=ids,
        cov_pose_points=np.array([joint.at(xk, point_key(j)) for j in range(n)], dtype=float),
        cov_points_prior=np.einsum("ja,ab->jab", sig_X**2, np.eye(3)),
        residuals_px=residuals, chi2=chi2, dof=2 * n - 6, iterations=iterations)


def _check_covariance(cov_pose: np.ndarray, max_sigma_rot_deg: float, label: str) -> None:
    d = np.diag(cov_pose)
    if not (np.all(np.isfinite(cov_pose)) and np.all(d > 0)):
        raise NumericalError(f"{label}degenerate GCP geometry: the pose covariance is singular")
    corr = cov_pose / np.sqrt(np.outer(d, d))
    eig = np.linalg.eigvalsh(corr)
    if eig[0] <= 0 or eig[-1] / eig[0] > MAX_CORRELATION_CONDITION:
        raise NumericalError(f"{label}near-degenerate GCP geometry: pose correlation matrix has condition "
                             f"{eig[-1] / max(eig[0], 1e-300):.3g} > {MAX_CORRELATION_CONDITION:g}")
    sigma_rot = float(np.degrees(np.sqrt(np.linalg.eigvalsh(cov_pose[:3, :3])[-1])))
    if sigma_rot > max_sigma_rot_deg:
        raise NumericalError(f"{label}weak GCP geometry: rotation sigma {sigma_rot:.3g} deg > "
                             f"{max_sigma_rot_deg:g} deg")


# ------------------------------------------------------------------------------------------------- the block
def resect_block(block, *, max_sigma_rot_deg: float = MAX_SIGMA_ROT_DEG, cameras=None) -> BlockResections:
    """Resect every image of ``block`` (:class:`iso.project.block.Block`) from its GCP measurements.

    ``cameras``: indices of the cameras whose images to resect (default: all). The GNSS/INS pose (with the mount's
    a-priori boresight and lever arm) is tried as the first start, before the OpenCV ones.
    Only points with role 'gcp' are used (check points never). Images with too few, collinear or too weakly spread
    GCPs, or whose adjustment fails, are listed in ``skipped`` with the reason; a GCP measured twice in one image
    is an InputError (a data error, not a geometry problem).
    """
    from iso.geometry.rotations import boresight_from_paper_deg

    obs, pts = block.observations, block.points
    mount_of = getattr(block.config, "mount_of", lambda c: block.config.mount)  # each camera's a priori mount
    gcp_row = {pid: j for j, pid in enumerate(pts.ids.tolist()) if pts.role[j] == "gcp"}
    point_rows = np.array([gcp_row.get(p, -1) for p in obs.point_id.tolist()], dtype=np.int64)
    gcp_obs = np.flatnonzero(point_rows >= 0)
    gcp_obs_image = obs.image_index[gcp_obs]
    resections, index, skipped = [], [], []
    for i, image_id in enumerate(block.images.ids.tolist()):
        if cameras is not None and int(block.images.camera[i]) not in cameras:
            continue
        sel = gcp_obs[gcp_obs_image == i]
        rows = point_rows[sel]
        if len(np.unique(rows)) < len(rows):
            dup = pts.ids[np.flatnonzero(np.bincount(rows) > 1)[0]]
            raise InputError(f"image {image_id}: GCP {dup} is measured more than once", column="point")
        camera = block.config.cameras[int(block.images.camera[i])]
        uv, X = obs.uv_px[sel], pts.xyz_l[rows]
        problem = gcp_geometry_problem(camera, uv, X)
        if problem:
            skipped.append(SkippedImage(str(image_id), len(sel), problem))
            continue
        R_b2l, mount = block.images.R_b2l[i], mount_of(int(block.images.camera[i]))
        start = (R_b2l @ mount.R_c2b @ boresight_from_paper_deg(*mount.boresight_deg),
                 block.images.position_l[i] + R_b2l @ mount.lever_arm_m)
        try:
            res = resect_image(camera, uv, obs.sigma_px[sel], X, pts.sigma_m[rows], point_ids=pts.ids[rows],
                               image_id=str(image_id), max_sigma_rot_deg=max_sigma_rot_deg, start=start)
        except NumericalError as exc:
            skipped.append(SkippedImage(str(image_id), len(sel), str(exc).removeprefix(f"image {image_id}: ")))
            continue
        resections.append(res)
        index.append(i)
    return BlockResections(tuple(resections), np.array(index, dtype=np.int64), tuple(skipped))
