"""The structure of one ISO adjustment: which variables exist, how they are numbered, what enters.

:func:`make_layout` turns a Block and the options into a :class:`Layout`: strips and their indices, the attitude-
bias states and which image uses which, the ground points of the graph (observed GCPs and tie points; check points
never), the observations that enter, the a priori mount (boresight and lever arm, from the project or from a
calibration) and what is excluded, with the reason. Key indices follow it: pose i = image row i, point j = row j
of :attr:`Layout.point_ids`, bias state k, GNSS shift s = strip index, camera c = camera index.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from iso.errors import InputError

#: Boresight prior covariance of a calibration: the paper angles' (ax, ay, az) cov maps to the CV rotation vector
#: (ax, ay, -az) to first order (CONVENTIONS.md §2f).
P_PAPER_TO_CV = np.diag([1.0, 1.0, -1.0])


@dataclass(frozen=True)
class MountPrior:
    """A priori mount of one camera: boresight (paper deg) with its covariance (None: fixed), lever arm (body, m)
    with its covariance (None: fixed)."""

    boresight_deg: np.ndarray
    boresight_cov_deg2: np.ndarray | None
    lever_arm_m: np.ndarray
    lever_arm_cov_m2: np.ndarray | None
    source: str


#: A GNSS position declared this uncertain (m, every axis) ties nothing: with no GCP the block has no datum.
NO_GNSS_SIGMA_M = 1000.0


@dataclass(frozen=True)
class Layout:
    """Numbering and content of the graph (see the module docstring). Arrays are read-only by convention."""

    n_images: int
    cameras: tuple[int, ...]                 # camera indices that have images
    strip_names: np.ndarray                  # (S,) in order of first appearance
    strip_of_image: np.ndarray               # (N,) index into strip_names
    bias_model: str
    bias_of_image: np.ndarray | None         # (N,) bias state of each image, None for 'none'
    bias_times_s: np.ndarray | None          # (K,) time of each bias state (mean of its images' times)
    point_ids: np.ndarray                    # (P,) ids of the ground points in the graph
    gcp_row: np.ndarray                      # (P,) row in block.points of a GCP, -1 for a tie point
    obs_rows: np.ndarray                     # (M,) rows of block.observations that enter
    obs_point: np.ndarray                    # (M,) point index j of each
    gnss_shift: str | None                   # None | 'block' | 'strip'
    gnss_shift_sigma_m: float | None
    self_calibration: bool
    calibration_sigma_px: float
    attitude_noise: str
    robust: str | None
    robust_threshold_px: float
    mounts: Mapping[int, MountPrior]
    excluded: dict = field(default_factory=dict)
    shift_of_image: np.ndarray | None = None  # (N,) GNSS shift unit of each image
    shift_names: np.ndarray | None = None     # (U,) 'block', or the strips' names
    shift_times_s: np.ndarray | None = None   # (U,) t0 of each unit: the mean of its exposure times
    reference_row: np.ndarray | None = None   # (N,) the row whose GNSS/INS record an image's exposure uses
    gnss_drift: bool = False
    gnss_drift_sigma_m_per_s: float = 0.0

    @property
    def n_points(self) -> int:
        return len(self.point_ids)

    @property
    def is_reference(self) -> np.ndarray:
        """(N,) True for the image that carries its exposure's GNSS and INS factors (every image of a one-camera
        block; one per exposure of a rig)."""
        if self.reference_row is None:
            return np.ones(self.n_images, dtype=bool)
        return self.reference_row == np.arange(self.n_images)

    @property
    def n_shift(self) -> int:
        """Number of GNSS shift units (0 without shifts)."""
        return 0 if self.shift_names is None else len(self.shift_names)

    @property
    def n_bias(self) -> int:
        return 0 if self.bias_times_s is None else len(self.bias_times_s)

    @property
    def is_gcp(self) -> np.ndarray:
        return self.gcp_row >= 0

    def estimates_boresight(self, camera: int) -> bool:
        return self.mounts[camera].boresight_cov_deg2 is not None

    def estimates_lever_arm(self, camera: int) -> bool:
        return self.mounts[camera].lever_arm_cov_m2 is not None


def mount_of(config, camera: int):
    """The nominal mount record of ``camera`` (:meth:`iso.project.block.ProjectConfig.mount_of`; the project's
    ``[mount]``
    for a configuration without per-camera mounts)."""
    getter = getattr(config, "mount_of", None)
    return getter(camera) if getter is not None else config.mount


def mounts_c2b(config) -> np.ndarray:
    """(n_cameras, 3, 3) the nominal mount ``R_c^b`` of every camera."""
    return np.stack([mount_of(config, c).R_c2b for c in range(len(config.cameras))])


def _strips(block) -> tuple[np.ndarray, np.ndarray]:
    names, first, inverse = np.unique(block.images.strip.astype(str), return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return names[order].astype(object), rank[inverse].astype(np.int64)


def _bias_states(block, model: str, strip_of_image: np.ndarray, knot_interval_s: float | None):
    t = np.asarray(block.images.time_s, dtype=float)
    if model == "none":
        return None, None
    if model == "strip":
        k = strip_of_image
    else:
        if not np.all(np.isfinite(t)):
            raise InputError("the random-walk bias model needs finite exposure times", column="time_s")
        bins = t if knot_interval_s is None else np.floor((t - t.min()) / knot_interval_s)
        _, k = np.unique(bins, return_inverse=True)
    k = k.astype(np.int64)
    times = np.bincount(k, weights=t) / np.bincount(k)
    return k, times


def _shift_units(block, mode: str | None, strip_names, strip_of_image):
    """(unit of each image, unit names, unit reference times) of the GNSS shifts, or Nones without."""
    if mode is None:
        return None, None, None
    t = np.asarray(block.images.time_s, dtype=float)
    if mode == "block":
        unit = np.zeros(len(t), dtype=np.int64)
        names = np.array(["block"], dtype=object)
    else:
        unit, names = np.asarray(strip_of_image, dtype=np.int64), strip_names
    if not np.all(np.isfinite(t)):
        raise InputError("GNSS shifts need finite exposure times", column="time_s")
    times = np.bincount(unit, weights=t, minlength=len(names)) / np.bincount(unit, minlength=len(names))
    return unit, names, times


def _reference_rows(images) -> np.ndarray:
    """(N,) each image's exposure's reference row (:attr:`iso.project.block.Images.exposure_rows`): itself without rigs."""
    exposure = getattr(images, "exposure", None)
    if exposure is None:
        return np.arange(len(images), dtype=np.int64)
    return np.asarray(images.exposure_rows)[np.asarray(exposure)]


def _points(block):
    """Observations that enter and the ground points they measure; excluded items with reasons (vectorised:
    point ids are coded once by ``np.unique``)."""
    obs, pts = block.observations, block.points
    n_img = max(len(block.images), 1)
    codes, code_of_obs = np.unique(obs.point_id.astype(str), return_inverse=True)
    code_of_obs = code_of_obs.reshape(-1)
    surveyed = {p: r for r, p in enumerate(pts.ids.astype(str).tolist())}
    row_of_code = np.array([surveyed.get(p, -1) for p in codes.tolist()], dtype=np.int64)
    role_of_code = np.array(["tie" if r < 0 else pts.role[r] for r in row_of_code.tolist()], dtype=object)
    role = role_of_code[code_of_obs] if len(obs) else np.array([], dtype=object)
    use = role != "check"
    # a tie point needs two different images
    pairs = np.unique(code_of_obs.astype(np.int64) * n_img + obs.image_index)
    n_views = np.bincount(pairs // n_img, minlength=len(codes))
    single_code = (role_of_code == "tie") & (n_views < 2)
    use &= ~single_code[code_of_obs] if len(obs) else use
    rows = np.flatnonzero(use).astype(np.int64)
    used_codes, inverse = np.unique(code_of_obs[rows], return_inverse=True)
    ids = codes[used_codes].astype(object)
    gcp_row = row_of_code[used_codes]
    observed = set(ids.tolist())
    unobserved = [p for p, r in zip(pts.ids.tolist(), pts.role.tolist()) if r == "gcp" and str(p) not in observed]
    excluded = {"check_observations": int((role == "check").sum()),
                "tie_points_single_view": sorted(codes[single_code].tolist()), "gcps_unobserved": unobserved}
    return ids, gcp_row, rows, inverse.reshape(-1).astype(np.int64), excluded


def _mount_priors(block, cameras, calibration, options) -> dict[int, MountPrior]:
    from iso.project.results import Calibration

    names = [c.name for c in block.config.cameras]
    if calibration is None:
        by_camera = {}
    elif isinstance(calibration, Calibration):
        if len(cameras) > 1:
            raise InputError(f"the block has {len(cameras)} cameras; give a calibration per camera name")
        by_camera = {cameras[0]: calibration}
    elif isinstance(calibration, Mapping):
        by_camera = {block.config.camera_index(name): cal for name, cal in calibration.items()}
    else:
        raise InputError(f"calibration must be a Calibration or a mapping of them, got {type(calibration).__name__}")
    out = {}
    for c in cameras:
        cal = by_camera.get(c)
        mount = mount_of(block.config, c)
        estimate_lever_arm = options.estimate_lever_arm(block, c)
        if cal is None:
            b_cov = None if mount.boresight_sigma_deg == 0 else np.eye(3) * mount.boresight_sigma_deg ** 2
            l_cov = np.eye(3) * mount.lever_arm_sigma_m ** 2 if estimate_lever_arm else None
            out[c] = MountPrior(np.array(mount.boresight_deg), b_cov, np.array(mount.lever_arm_m), l_cov,
                                "project")
        else:
            b_cov = np.array(cal.boresight_cov_deg2)
            l_cov = np.array(cal.lever_arm_cov_m2) if estimate_lever_arm else None
            for name, cov in (("boresight_cov_deg2", b_cov), ("lever_arm_cov_m2", l_cov)):
                if cov is not None and np.linalg.eigvalsh(cov).min() <= 0:
                    raise InputError(f"the calibration of camera {names[c]!r} has a singular {name}; it cannot "
                                     "be a prior (use lever_arm 'fixed' for a known lever arm)", column=name)
            out[c] = MountPrior(np.array(cal.boresight_deg), b_cov, np.array(cal.lever_arm_m), l_cov,
                                f"calibration ({cal.method})")
    return out


def make_layout(block, options, calibration=None, drop_points=()) -> Layout:
    """The :class:`Layout` of ``block`` under ``options`` (:class:`iso.adjust.options.AdjustOptions`).

    ``calibration``: None (the project's mount is the prior), a :class:`iso.project.results.Calibration` (one
    camera) or a mapping camera name -> Calibration: its boresight and lever arm with their covariances become
    the priors. ``drop_points``: tie point ids to leave out (e.g. ones that could not be triangulated); they are
    listed in ``excluded['tie_points_dropped']``.
    """
    if len(block.images) == 0:
        raise InputError("the block has no images")
    model = options.bias_model(block)
    strip_names, strip_of_image = _strips(block)
    bias_of_image, bias_times = _bias_states(block, model, strip_of_image, options.bias_knot_interval_s)
    ids, gcp_row, rows, inverse, excluded = _points(block)
    drop = set(drop_points)
    if drop:
        keep_pt = np.array([p not in drop for p in ids.tolist()])
        keep_obs = keep_pt[inverse]
        new_index = np.cumsum(keep_pt) - 1
        ids, gcp_row = ids[keep_pt], gcp_row[keep_pt]
        rows, inverse = rows[keep_obs], new_index[inverse[keep_obs]]
        excluded["tie_points_dropped"] = sorted(drop)
    cameras = tuple(int(c) for c in np.unique(block.images.camera))
    mounts = _mount_priors(block, cameras, calibration, options)
    shift_of_image, shift_names, shift_times = _shift_units(block, options.gnss_shift, strip_names, strip_of_image)
    if options.gnss_shift == "block" and not np.any(gcp_row >= 0):
        raise InputError("a block GNSS shift (gnss_shift 'block') needs GCPs measured in the images: only ground "
                         "control separates an offset of every GNSS position from the ground; measure GCPs, or "
                         "correct the positions and adjust without the shift", column="gnss_shift")
    if not np.any(gcp_row >= 0) and np.all(np.asarray(block.images.sigma_position_m) >= NO_GNSS_SIGMA_M):
        raise InputError(f"the flight has no datum: no GCP is measured in the images and no GNSS position is "
                         f"declared better than {NO_GNSS_SIGMA_M:g} m (sigma_x/y/z_m), so nothing ties the block to "
                         "the ground (its position, scale and orientation are free); measure GCPs or give the GNSS "
                         "positions their real sigmas", file="images.csv", column="sigma_x_m")
    return Layout(
        n_images=len(block.images), cameras=cameras, strip_names=strip_names, strip_of_image=strip_of_image,
        bias_model=model, bias_of_image=bias_of_image, bias_times_s=bias_times, point_ids=ids, gcp_row=gcp_row,
        obs_rows=rows, obs_point=inverse, gnss_shift=options.gnss_shift,
        gnss_shift_sigma_m=options.shift_sigma_m(), self_calibration=options.self_calibration,
        calibration_sigma_px=float(options.calibration_sigma_px), attitude_noise=options.attitude_noise,
        robust=options.robust, robust_threshold_px=float(options.robust_threshold_px), mounts=mounts,
        excluded=excluded, shift_of_image=shift_of_image, shift_names=shift_names, shift_times_s=shift_times,
        reference_row=_reference_rows(block.images),
        gnss_drift=bool(options.gnss_drift), gnss_drift_sigma_m_per_s=float(options.gnss_drift_sigma_m_per_s))
