"""Direct georeferencing: apply a calibration (boresight, lever arm) to a flight's GNSS/INS records.

Per image i (CONVENTIONS.md §2f, frames of :mod:`iso.geometry.frames`):

    R_c^l = R_b^l M B          (M the nominal mount R_c^b, B the calibrated boresight, photogrammetric camera axes)
    C^l   = X_A^l + R_b^l l^b   (l the calibrated lever arm in BODY axes; never rotated by the boresight)

**Uncertainty, linearised.** The EO tangent is (rotation, centre): the rotation as a right perturbation in
photogrammetric camera axes, ``R_c^l = R^_c^l Exp(e)`` (rad), the centre in local axes (m). Sources:

* INS attitude error n (body axes, ``R~_b^l = R_b^l Exp(n)``, the roll/pitch/heading sigmas per body axis as the
  ISO factors take them, :func:`iso.geometry.rotations.attitude_cov_body`): ``e = (M B)^T n``,
  ``dC = -R_b^l [l]x n``; the same for the declared attitude bias (strip offsets or a random walk), which is
  correlated between images.
* GNSS position error (east, north, up of ``position_crs`` at the image, rotated to l): ``dC = dX_A``.
* Boresight error db (right perturbation of B, photo axes; from the calibration's covariance of the paper angles
  through the Jacobian of ``Ry_cn(ay) Rx(ax) Rz(az)``): ``e = db``.
* Lever-arm error dl (body axes): ``dC = R_b^l dl``.

White INS and GNSS noise is independent between images (:attr:`EO.cov_pose`); the calibration's errors are the
SAME for every image of the flight (:attr:`EO.gain_shared`, :attr:`EO.cov_shared`), and the attitude bias is
correlated in time (:attr:`EO.bias`). :meth:`EO.joint_cov` assembles them for the images that see one point, so
the check-point intersection carries the correlation; :attr:`EO.cov_marginal`, what eo.csv reports, is the sum.

eo.csv is written in the project's output CRS: x, y, z of the perspective centre and the Western omega-phi-kappa of
the camera in the CRS's own local axes at the centre (grid E, N, Up for a projected CRS; ``R_c^g = R_l^g R_c^l``
with ``R_l^g`` the inverse of :meth:`iso.geometry.frames.LocalFrame.R_crs2l`), with sigmas (m along those axes;
degrees, from the numerical Jacobian of the angles): :func:`iso.geometry.frames.eo_in_crs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iso.errors import InputError
from iso.geometry.frames import eo_in_crs
from iso.geometry.rotations import attitude_cov_body, rotvec_jacobian_deg, skew


@dataclass(frozen=True)
class AttitudeBias:
    """The declared INS attitude-bias model (FORMAT.md ``[gnss_ins].attitude_bias``) of a flight: its kernel
    between images is :func:`iso.direct.insbias.bias_kernel`, the walk starting at the flight's first exposure. Radians."""

    model: str
    sigma_rad: float
    walk_rad_per_sqrt_s: float
    time_s: np.ndarray
    strip: np.ndarray

    def kernel(self, idx) -> np.ndarray:
        """(k, k) per-axis bias covariance (rad^2) between the images ``idx``."""
        from iso.direct.insbias import bias_kernel

        idx = np.asarray(idx, dtype=np.int64)
        return bias_kernel(self.model, self.sigma_rad, self.walk_rad_per_sqrt_s, self.time_s[idx], self.strip[idx],
                           float(np.min(self.time_s)))

    @classmethod
    def from_settings(cls, gnss_ins, time_s, strip) -> "AttitudeBias | None":
        if gnss_ins.attitude_bias == "none":
            return None
        model = cls(gnss_ins.attitude_bias, np.radians(gnss_ins.attitude_bias_sigma_deg),
                    np.radians(gnss_ins.attitude_bias_walk_deg_per_sqrt_s), np.asarray(time_s, dtype=float),
                    np.asarray(strip).astype(str))
        return None if model.sigma_rad == 0 and model.walk_rad_per_sqrt_s == 0 else model


@dataclass(frozen=True)
class EO:
    """Exterior orientation of N images, in the local frame, with its covariance.

    ``R_c2l`` (N, 3, 3) photogrammetric camera to local; ``C_l`` (N, 3) perspective centres (m). Covariance of the
    pose tangent (rotation e: right perturbation, photo camera axes, rad; centre: local axes, m) in three parts:

    * ``cov_pose`` (N, 6, 6): independent between images (white GNSS/INS noise; an adjustment's marginals);
    * ``gain_shared`` (N, 6, q) and ``cov_shared`` (q, q): errors common to all images (a calibration),
      ``d(pose_i) = gain_shared[i] z``, ``z ~ N(0, cov_shared)``; ``labels`` names the q components;
    * ``bias_gain`` (N, 6, 3) and ``bias`` (:class:`AttitudeBias`): the declared INS attitude bias g_i (body axes),
      ``d(pose_i) = bias_gain[i] g_i``, correlated between images by ``bias.kernel``.

    ``valid`` (N,) marks images that have an EO (an adjustment may leave some out). ``method`` names the source.
    """

    method: str
    image_ids: np.ndarray
    R_c2l: np.ndarray
    C_l: np.ndarray
    cov_pose: np.ndarray
    gain_shared: np.ndarray | None = None
    cov_shared: np.ndarray | None = None
    bias_gain: np.ndarray | None = None
    bias: AttitudeBias | None = None
    valid: np.ndarray | None = None
    labels: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.image_ids)
        for name, shape in (("R_c2l", (n, 3, 3)), ("C_l", (n, 3)), ("cov_pose", (n, 6, 6))):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape:
                raise InputError(f"EO.{name} must have shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if (self.gain_shared is None) != (self.cov_shared is None):
            raise InputError("EO.gain_shared and EO.cov_shared go together")
        if self.gain_shared is not None:
            g, c = np.array(self.gain_shared, dtype=float), np.array(self.cov_shared, dtype=float)
            if g.ndim != 3 or g.shape[:2] != (n, 6) or c.shape != (g.shape[2], g.shape[2]):
                raise InputError(f"EO.gain_shared must be (N, 6, q) and cov_shared (q, q), got {g.shape}, {c.shape}")
            object.__setattr__(self, "gain_shared", g)
            object.__setattr__(self, "cov_shared", c)
        if (self.bias_gain is None) != (self.bias is None):
            raise InputError("EO.bias_gain and EO.bias go together")
        if self.bias_gain is not None and np.shape(self.bias_gain) != (n, 6, 3):
            raise InputError(f"EO.bias_gain must be ({n}, 6, 3), got {np.shape(self.bias_gain)}")
        valid = np.ones(n, dtype=bool) if self.valid is None else np.array(self.valid, dtype=bool)
        if valid.shape != (n,):
            raise InputError(f"EO.valid must have shape ({n},), got {valid.shape}")
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "image_ids", np.array(self.image_ids, dtype=object))

    def __len__(self) -> int:
        return len(self.image_ids)

    @property
    def cov_marginal(self) -> np.ndarray:
        """(N, 6, 6): the whole covariance of each image's pose (independent, shared and bias parts)."""
        cov = self.cov_pose.copy()
        if self.gain_shared is not None:
            G = self.gain_shared
            cov += G @ self.cov_shared @ np.swapaxes(G, -1, -2)
        if self.bias is not None:
            k = np.diagonal(self.bias.kernel(np.arange(len(self))))
            cov += k[:, None, None] * (self.bias_gain @ np.swapaxes(self.bias_gain, -1, -2))
        return cov

    def joint_cov(self, idx) -> np.ndarray:
        """(6k, 6k): the joint covariance of the poses of images ``idx`` (stacked in that order)."""
        idx = np.asarray(idx, dtype=np.int64)
        k = len(idx)
        S = np.zeros((6 * k, 6 * k))
        for a, i in enumerate(idx):
            S[6 * a:6 * a + 6, 6 * a:6 * a + 6] = self.cov_pose[i]
        if self.gain_shared is not None:
            G = self.gain_shared[idx].reshape(6 * k, -1)
            S += G @ self.cov_shared @ G.T
        if self.bias is not None:
            Gb = self.bias_gain[idx]  # (k, 6, 3); Cov(g_a, g_b) = kernel[a, b] I
            S += np.einsum("ab,aij,bkj->aibk", self.bias.kernel(idx), Gb, Gb).reshape(6 * k, 6 * k)
        return 0.5 * (S + S.T)


# ---------------------------------------------------------------------------------------------- calibration
def calibration_from_mount(block, method: str = "a-priori"):
    """The project's a priori mount values as a :class:`iso.project.results.Calibration`: the raw GNSS/INS EO.

    Boresight ``[mount].boresight_deg`` with ``boresight_sigma_deg``; lever arm ``lever_arm_m`` with its sigma.
    """
    from iso.project.results import Calibration

    m = block.config.mount
    return Calibration(method=method, boresight_deg=m.boresight_deg, boresight_cov_deg2=m.boresight_sigma_deg**2
                       * np.eye(3), lever_arm_m=m.lever_arm_m, lever_arm_cov_m2=m.lever_arm_sigma_m**2 * np.eye(3),
                       sigma0=1.0, n_images=0, converged=True, extra={"source": "project mount (a priori)"})


def _gnss_cov_local(block) -> np.ndarray:
    """(N, 3, 3) m^2: the GNSS sigma (east, north, up in position_crs axes at the image) rotated to l."""
    from iso.geometry.geodesy import R_crs2enu

    imgs = block.images
    lat, lon = imgs.lat_lon_h[:, 0], imgs.lat_lon_h[:, 1]
    R = block.frame.R_enu2l(lat, lon) @ R_crs2enu(block.config.gnss_ins.position_crs, lat, lon)
    R = np.reshape(R, (len(imgs), 3, 3))
    return R @ (imgs.sigma_position_m[:, :, None] ** 2 * np.eye(3)) @ np.swapaxes(R, -1, -2)


def georeference(block, calibration, *, method: str | None = None) -> EO:
    """Direct georeferencing of every image of ``block`` with ``calibration`` (module docstring).

    ``calibration``: a :class:`iso.project.results.Calibration` (either method); its boresight and lever arm apply
    to every image (one camera mount). The EO carries the independent GNSS/INS part and the shared calibration part
    of the covariance (labels: boresight rotation e_x, e_y, e_z in photo axes; lever arm forward, right, down).
    """
    cfg, imgs = block.config, block.images
    n = len(imgs)
    if n == 0:
        raise InputError("the project has no images to georeference")
    M = cfg.mount.R_c2b
    B = calibration.boresight_R
    MB = M @ B
    lever = np.asarray(calibration.lever_arm_m, dtype=float)
    R_b2l = imgs.R_b2l
    R_c2l = R_b2l @ MB
    C_l = imgs.position_l + R_b2l @ lever

    cov_n = attitude_cov_body(cfg.gnss_ins.attitude, imgs.sigma_attitude_deg, M)  # (N, 3, 3) rad^2, body axes
    cov_x = _gnss_cov_local(block)
    J_rot = np.broadcast_to(MB.T, (n, 3, 3))
    J_centre = -R_b2l @ skew(lever)
    cov = np.zeros((n, 6, 6))
    cov[:, :3, :3] = J_rot @ cov_n @ np.swapaxes(J_rot, -1, -2)
    cov[:, :3, 3:] = J_rot @ cov_n @ np.swapaxes(J_centre, -1, -2)
    cov[:, 3:, :3] = np.swapaxes(cov[:, :3, 3:], -1, -2)
    cov[:, 3:, 3:] = J_centre @ cov_n @ np.swapaxes(J_centre, -1, -2) + cov_x

    Jb = rotvec_jacobian_deg("boresight", calibration.boresight_deg)
    cov_shared = np.zeros((6, 6))
    cov_shared[:3, :3] = Jb @ calibration.boresight_cov_deg2 @ Jb.T
    cov_shared[3:, 3:] = calibration.lever_arm_cov_m2
    gain = np.zeros((n, 6, 6))
    gain[:, :3, :3] = np.eye(3)
    gain[:, 3:, 3:] = R_b2l
    bias = AttitudeBias.from_settings(cfg.gnss_ins, imgs.time_s, imgs.strip)
    bias_gain = None if bias is None else np.concatenate([J_rot, J_centre], axis=1)
    return EO(method=method or calibration.method, image_ids=imgs.ids, R_c2l=R_c2l, C_l=C_l, cov_pose=cov,
              gain_shared=gain, cov_shared=cov_shared, bias_gain=bias_gain, bias=bias,
              labels=("boresight_e_x", "boresight_e_y", "boresight_e_z", "lever_fwd", "lever_right", "lever_down"),
              extra={"boresight_deg": np.asarray(calibration.boresight_deg, dtype=float).tolist(),
                     "lever_arm_m": lever.tolist()})


# ------------------------------------------------------------------------------------------- output CRS
def angles_in_crs(block, R_c2l, C_l, *, convention: str = "opk", crs: str | None = None):
    """Camera angles (N, 3) deg in ``convention`` ('opk' Western or 'pok' paper) in the local axes of ``crs`` (the
    output CRS by default) at each centre, and the centres in that CRS (N, 3). Returns ``(angles, xyz_crs, R_g2l)``;
    :func:`iso.geometry.frames.eo_in_crs`."""
    eo = eo_in_crs(block.frame, crs or block.config.report_crs, R_c2l, C_l, convention=convention)
    return eo["angles_deg"], eo["xyz"], eo["R_g2l"]


def eo_table(block, eo: EO, *, crs: str | None = None) -> dict:
    """The EO in the output CRS: ``image``, ``xyz`` (N, 3), ``opk_deg`` (N, 3) Western in the CRS's local axes,
    ``sigma_xyz_m`` (N, 3) along those axes, ``sigma_opk_deg`` (N, 3), from the marginal covariance; only the
    images with a valid EO."""
    sel = np.flatnonzero(eo.valid)
    t = eo_in_crs(block.frame, crs or block.config.report_crs, eo.R_c2l[sel], eo.C_l[sel], eo.cov_marginal[sel])
    return {"image": eo.image_ids[sel], "xyz": t["xyz"], "opk_deg": t["angles_deg"], "sigma_xyz_m": t["sigma_xyz_m"],
            "sigma_opk_deg": t["sigma_angles_deg"]}


def write_eo(path: str | Path, block, eo: EO, *, crs: str | None = None) -> Path:
    """Write eo.csv (FORMAT.md "Results") for the valid images of ``eo``, in the output CRS."""
    from iso.project.results import write_eo_csv

    t = eo_table(block, eo, crs=crs)
    return write_eo_csv(path, t["image"], t["xyz"], t["opk_deg"], t["sigma_xyz_m"], t["sigma_opk_deg"])
