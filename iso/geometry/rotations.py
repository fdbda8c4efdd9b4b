"""Rotations and Euler angles: the one module where Euler angles live (CONVENTIONS.md §0-§1, §2f).

Notation: ``R_a2b`` / ``aRb`` maps a vector's components from frame a to frame b (``v_b = aRb @ v_a``).
Elementary rotations are right-handed and **active**. Every function here is vectorised: angles may be scalars
or arrays of shape (N,), matrices (3, 3) or (N, 3, 3). Angles at this boundary are in degrees, as their names say.

Conventions (each function's docstring repeats the one it implements):

* INS roll-pitch-heading, FRD body to NED: ``nRb = Rz(heading) Ry(pitch) Rx(roll)`` (aerospace 3-2-1).
* Western omega-phi-kappa, camera to world: ``mRc = Rx(omega) Ry(phi) Rz(kappa)``.
* The paper's (Chinese) phi-omega-kappa, camera to world: ``mRc = Ry(-phi) Rx(omega) Rz(kappa)``, Y primary.
* The paper's boresight: ``B = Ry_cn(ay) Rx(ax) Rz(az)``, a rotation in photogrammetric camera axes applied on
  the right: ``mRc = mRb M B`` with M the nominal mount.

At gimbal lock (middle angle at +/-90 deg) one angle is set to 0 (kappa; roll for roll-pitch-heading) and the
other carries the rotation. Everywhere, that other angle is fitted to the matrix with the first one removed, so
the angles rebuild the matrix to rounding error also close to the lock.
"""

from __future__ import annotations

import numpy as np

from iso.errors import InputError

#: NED -> ENU (and ENU -> NED): the symmetric axis swap with det +1 (CONVENTIONS.md §2b).
T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: CV camera (x right, y down, z forward) <-> photogrammetric camera (x right, y up, z back): ``R_k^c = R_c^k``.
F_CV_PHOTO = np.diag([1.0, -1.0, -1.0])
#: Nominal nadir mount, photogrammetric camera -> body FRD, image top towards the nose: ``R_c^b``.
R_C2B_NADIR = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: The same mount for CV camera axes: ``R_k^b = R_c^b F``.
R_K2B_NADIR = R_C2B_NADIR @ F_CV_PHOTO

# Below this cosine of the middle angle the rotation is treated as exactly at gimbal lock (last angle := 0).
_LOCK_COS = 1e-12


# --------------------------------------------------------------------------------------------------- elementary
def rx(t_rad):
    """Active right-handed rotation about x by ``t_rad``: ``[[1,0,0],[0,c,-s],[0,s,c]]``; shape (..., 3, 3)."""
    t = np.asarray(t_rad, dtype=float)
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([one, zero, zero], -1),
                     np.stack([zero, c, -s], -1),
                     np.stack([zero, s, c], -1)], -2)


def ry(t_rad):
    """Active right-handed rotation about y by ``t_rad``: ``[[c,0,s],[0,1,0],[-s,0,c]]``; shape (..., 3, 3).

    The paper's ``Ry`` is the transpose of this one: ``Ry_paper(t) = ry(-t)``.
    """
    t = np.asarray(t_rad, dtype=float)
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([c, zero, s], -1),
                     np.stack([zero, one, zero], -1),
                     np.stack([-s, zero, c], -1)], -2)


def rz(t_rad):
    """Active right-handed rotation about z by ``t_rad``: ``[[c,-s,0],[s,c,0],[0,0,1]]``; shape (..., 3, 3)."""
    t = np.asarray(t_rad, dtype=float)
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([c, -s, zero], -1),
                     np.stack([s, c, zero], -1),
                     np.stack([zero, zero, one], -1)], -2)


def skew(v):
    """The cross-product matrix ``[v]x`` of a 3-vector (or of N of them): ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=float)
    zero = np.zeros_like(v[..., 0])
    return np.stack([np.stack([zero, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], zero, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], zero], -1)], -2)


def check_rotation(R, name: str = "rotation", atol: float = 1e-9) -> np.ndarray:
    """Return R as a float array of shape (3, 3) or (N, 3, 3) if it is a proper rotation, else raise InputError.

    A proper rotation is orthonormal to ``atol`` and has determinant +1 (a left-handed triple, such as a
    north-east-up frame, has determinant -1 and is rejected).
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise InputError(f"{name} must have shape (3, 3) or (N, 3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise InputError(f"{name} has non-finite elements")
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(initial=0.0)
    if err > atol:
        raise InputError(f"{name} is not orthonormal (|R^T R - I| = {err:.3g} > {atol:g})")
    det = np.linalg.det(R)
    if np.any(det < 0):
        raise InputError(f"{name} has determinant {np.min(det):.6f}: a reflection (left-handed frame), not a rotation")
    return R


# ------------------------------------------------------------------------------------------------ conventions
def _deg(*angles_deg):
    return [np.radians(np.asarray(a, dtype=float)) for a in angles_deg]


def rot_from_rph_deg(roll_deg, pitch_deg, heading_deg):
    """INS attitude -> ``nRb`` (IMU body FRD to local NED): ``Rz(heading) Ry(pitch) Rx(roll)``.

    Roll > 0 puts the right wing down, pitch > 0 the nose up, heading > 0 turns clockwise from true north.
    Equals scipy ``from_euler('ZYX', [heading, pitch, roll])`` and GTSAM ``Rot3.Ypr(heading, pitch, roll)``.
    """
    r, p, h = _deg(roll_deg, pitch_deg, heading_deg)
    return rz(h) @ ry(p) @ rx(r)


def rph_deg_from_rot(nRb):
    """``nRb`` (body FRD to NED) -> (roll_deg, pitch_deg, heading_deg); inverse of :func:`rot_from_rph_deg`.

    pitch in [-90, 90], roll and heading in [-180, 180]. At pitch = +/-90 deg roll is set to 0 (the last rotation
    of the 3-2-1 sequence) and heading carries the rotation.
    """
    R = np.asarray(nRb, dtype=float)
    c = np.hypot(R[..., 0, 0], R[..., 1, 0])
    pitch = np.arctan2(-R[..., 2, 0], c)
    roll = np.where(c < _LOCK_COS, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    # Heading fitted to R Rx(-roll) = Rz(heading) Ry(pitch): stays exact near the lock.
    cr, sr = np.cos(roll), np.sin(roll)
    m01 = cr * R[..., 0, 1] - sr * R[..., 0, 2]
    m11 = cr * R[..., 1, 1] - sr * R[..., 1, 2]
    heading = np.arctan2(-m01, m11)
    return _out(roll, pitch, heading)


def rot_from_opk_deg(omega_deg, phi_deg, kappa_deg):
    """Western omega-phi-kappa -> ``mRc`` (photogrammetric camera to world): ``Rx(omega) Ry(phi) Rz(kappa)``.

    Equals scipy ``from_euler('XYZ', [omega, phi, kappa])``. Its transpose is the textbook "M" (world to camera).
    """
    o, p, k = _deg(omega_deg, phi_deg, kappa_deg)
    return rx(o) @ ry(p) @ rz(k)


def opk_deg_from_rot(mRc):
    """``mRc`` -> Western (omega_deg, phi_deg, kappa_deg); inverse of :func:`rot_from_opk_deg`.

    phi in [-90, 90], omega and kappa in [-180, 180]. At phi = +/-90 deg kappa is set to 0.
    """
    R = np.asarray(mRc, dtype=float)
    c = np.hypot(R[..., 0, 0], R[..., 0, 1])
    phi = np.arctan2(R[..., 0, 2], c)
    kappa = np.where(c < _LOCK_COS, 0.0, np.arctan2(-R[..., 0, 1], R[..., 0, 0]))
    # Omega fitted to R Rz(-kappa) = Rx(omega) Ry(phi): stays exact near the lock.
    ck, sk = np.cos(kappa), np.sin(kappa)
    m11 = sk * R[..., 1, 0] + ck * R[..., 1, 1]
    m21 = sk * R[..., 2, 0] + ck * R[..., 2, 1]
    omega = np.arctan2(m21, m11)
    return _out(omega, phi, kappa)


def rot_from_pok_deg(phi_deg, omega_deg, kappa_deg):
    """The paper's phi-omega-kappa -> ``mRc``: ``Ry_cn(phi) Rx(omega) Rz(kappa) = Ry(-phi) Rx(omega) Rz(kappa)``.

    Y is the primary axis and the paper's Ry is the transpose of the standard one. Equals scipy
    ``from_euler('YXZ', [-phi, omega, kappa])``. Same camera frame and world frame as Western omega-phi-kappa:
    to first order ``phi_cn = -phi_w``, ``omega_cn = omega_w``, ``kappa_cn = kappa_w``.
    """
    p, o, k = _deg(phi_deg, omega_deg, kappa_deg)
    return ry(-p) @ rx(o) @ rz(k)


def pok_deg_from_rot(mRc):
    """``mRc`` -> the paper's (phi_deg, omega_deg, kappa_deg); inverse of :func:`rot_from_pok_deg`.

    omega in [-90, 90], phi and kappa in [-180, 180]. At omega = +/-90 deg kappa is set to 0.
    """
    R = np.asarray(mRc, dtype=float)
    c = np.hypot(R[..., 1, 0], R[..., 1, 1])
    omega = np.arctan2(-R[..., 1, 2], c)
    kappa = np.where(c < _LOCK_COS, 0.0, np.arctan2(R[..., 1, 0], R[..., 1, 1]))
    # Phi fitted to R Rz(-kappa) = Ry(-phi) Rx(omega): stays exact near the lock.
    ck, sk = np.cos(kappa), np.sin(kappa)
    m00 = ck * R[..., 0, 0] - sk * R[..., 0, 1]
    m20 = ck * R[..., 2, 0] - sk * R[..., 2, 1]
    phi = np.arctan2(m20, m00)
    return _out(phi, omega, kappa)


def _out(a, b, c):
    a, b, c = (np.degrees(x) for x in (a, b, c))
    if np.ndim(a) == 0:
        return float(a), float(b), float(c)
    return a, b, c


#: Attitude conventions by the names project files use (FORMAT.md ``[gnss_ins].attitude``), with their angle
#: column names in file order.
CONVENTION_COLUMNS = {
    "rph-ned": ("roll_deg", "pitch_deg", "heading_deg"),
    "opk": ("omega_deg", "phi_deg", "kappa_deg"),
    "pok": ("phi_deg", "omega_deg", "kappa_deg"),
}
_TO_ROT = {"rph-ned": rot_from_rph_deg, "opk": rot_from_opk_deg, "pok": rot_from_pok_deg}
_FROM_ROT = {"rph-ned": rph_deg_from_rot, "opk": opk_deg_from_rot, "pok": pok_deg_from_rot}


def rot_from_angles_deg(convention: str, a1, a2, a3):
    """Angles in file order of ``convention`` ('rph-ned', 'opk' or 'pok') -> rotation matrix (see those functions)."""
    if convention not in _TO_ROT:
        raise InputError(f"unknown attitude convention {convention!r}; expected one of {sorted(_TO_ROT)}")
    return _TO_ROT[convention](a1, a2, a3)


def angles_deg_from_rot(convention: str, R):
    """Rotation matrix -> angles in file order of ``convention`` ('rph-ned', 'opk' or 'pok')."""
    if convention not in _FROM_ROT:
        raise InputError(f"unknown attitude convention {convention!r}; expected one of {sorted(_FROM_ROT)}")
    return _FROM_ROT[convention](R)


# ------------------------------------------------------------------------------------------------- boresight
def boresight_from_paper_deg(ax_deg, ay_deg, az_deg):
    """The paper's boresight angles -> B, exactly: ``B = Ry_cn(ay) Rx(ax) Rz(az)`` (photogrammetric camera axes).

    B is applied on the right of the nominal camera rotation: ``mRc = mRb M B``. It is the paper's phi-omega-kappa
    matrix with (phi, omega, kappa) = (ay, ax, az).
    """
    return rot_from_pok_deg(ay_deg, ax_deg, az_deg)


def paper_deg_from_boresight(B):
    """B -> the paper's (ax_deg, ay_deg, az_deg); inverse of :func:`boresight_from_paper_deg`."""
    ay, ax, az = pok_deg_from_rot(B)
    return ax, ay, az


def boresight_first_order_from_paper_deg(ax_deg, ay_deg, az_deg):
    """The paper's small-angle boresight matrix, its eq. (1): ``[[1,-az,-ay],[az,1,-ax],[ay,ax,1]]`` (radians).

    ``= I + [(ax, -ay, az)]x``: not a rotation, only its first-order approximation.
    """
    return np.eye(3) + skew(boresight_rotvec_photo_first_order(ax_deg, ay_deg, az_deg))


def boresight_rotvec_photo_first_order(ax_deg, ay_deg, az_deg):
    """First-order rotation vector (radians) of the paper's boresight in photogrammetric axes: (ax, -ay, az)."""
    ax, ay, az = _deg(ax_deg, ay_deg, az_deg)
    return np.stack([ax, -ay, az], -1)


def boresight_rotvec_photo(ax_deg, ay_deg, az_deg):
    """Exact rotation vector (radians) of the paper's boresight B in photogrammetric camera axes: ``Log(B)``."""
    return log_so3(boresight_from_paper_deg(ax_deg, ay_deg, az_deg))


def boresight_rotvec_cv(ax_deg, ay_deg, az_deg):
    """Exact rotation vector (radians) of B in CV camera axes, ``F Log(B)``: the tangent vector of a GTSAM boresight.

    ``F B F = Exp(F rho)``, so a ``Rot3`` boresight variable (retracted on the right, in CV axes) uses this vector.
    """
    return boresight_rotvec_photo(ax_deg, ay_deg, az_deg) @ F_CV_PHOTO


# ------------------------------------------------------------------------------------------------- SO(3) maps
def exp_so3(rotvec):
    """Rotation vector (radians, shape (..., 3)) -> rotation matrix (Rodrigues)."""
    w = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def log_so3(R):
    """Rotation matrix -> rotation vector (radians), accurate also near 0 and near 180 degrees."""
    R = np.asarray(R, dtype=float)
    if R.ndim > 2:
        return np.stack([log_so3(r) for r in R])
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = 0.5 * np.linalg.norm(v)
    c = 0.5 * (np.trace(R) - 1.0)
    theta = np.arctan2(s, c)
    if theta < 1e-6:
        return 0.5 * v * (1.0 + theta**2 / 6.0)
    if np.pi - theta > 1e-4:
        return theta / (2.0 * np.sin(theta)) * v
    # Near pi: the axis from the symmetric part, its sign from the skew part.
    S = 0.5 * (R + R.T) - c * np.eye(3)
    i = int(np.argmax(np.diag(S)))
    axis = S[:, i] / np.sqrt(max(S[i, i], 1e-300))
    axis /= np.linalg.norm(axis)
    if axis @ v < 0:
        axis = -axis
    return theta * axis


# ------------------------------------------------------------------------------ Jacobians and covariances
#: Central-difference steps of the angle Jacobians: a rotation perturbation (rad) and an angle (deg). Both lie far
#: above rounding (the error ~1e-16 / step) and far below the curvature of the angle functions (~step^2).
JAC_STEP_RAD = 1e-6
JAC_STEP_DEG = 1e-4

#: Angle sets the Jacobians know: the attitude conventions (:data:`CONVENTION_COLUMNS`) and ``'boresight'``, the
#: paper's boresight angles (ax, ay, az) of :func:`boresight_from_paper_deg`.
ANGLE_SETS = tuple(CONVENTION_COLUMNS) + ("boresight",)

#: Camera axis (x, y, z) about which each angle column of a camera convention turns (first order, near nadir).
CAMERA_AXIS_OF_COLUMN = {"opk": (0, 1, 2), "pok": (1, 0, 2)}


def _angle_set(name: str) -> str:
    if name not in ANGLE_SETS:
        raise InputError(f"unknown attitude convention {name!r}; expected one of {sorted(ANGLE_SETS)}")
    return name


def _angles_of(name: str, R) -> np.ndarray:
    a = paper_deg_from_boresight(R) if name == "boresight" else angles_deg_from_rot(name, R)
    return np.stack([np.asarray(x, dtype=float) for x in a], axis=-1)


def _rotation_of(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return boresight_from_paper_deg(*np.moveaxis(a, -1, 0)) if name == "boresight" else \
        rot_from_angles_deg(name, *np.moveaxis(a, -1, 0))


def angle_jacobian_deg(convention: str, R) -> np.ndarray:
    """d(angles of ``convention``, deg, file order) / d(right perturbation of R, rad): ``R Exp(d)``.

    ``R`` (3, 3) or (N, 3, 3) -> (3, 3) or (N, 3, 3); central differences with angle differences wrapped, so a
    kappa or heading near +/-180 deg is handled. ``convention``: one of :data:`ANGLE_SETS`."""
    name = _angle_set(convention)
    R = np.asarray(R, dtype=float)
    J = np.empty(R.shape[:-2] + (3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = JAC_STEP_RAD
        diff = _angles_of(name, R @ exp_so3(d)) - _angles_of(name, R @ exp_so3(-d))
        J[..., :, j] = (np.remainder(diff + 180.0, 360.0) - 180.0) / (2.0 * JAC_STEP_RAD)
    return J


def rotvec_jacobian_deg(convention: str, angles_deg) -> np.ndarray:
    """d(right perturbation, rad) / d(angles of ``convention``, deg): ``R(a + da) = R(a) Exp(J da)``.

    ``angles_deg`` (3,) or (N, 3) in file order -> (3, 3) or (N, 3, 3); central differences. The inverse of
    :func:`angle_jacobian_deg` at the same rotation."""
    name = _angle_set(convention)
    a = np.asarray(angles_deg, dtype=float)
    R0T = np.swapaxes(_rotation_of(name, a), -1, -2)
    J = np.empty(a.shape[:-1] + (3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = JAC_STEP_DEG
        J[..., :, j] = (log_so3(R0T @ _rotation_of(name, a + d)) - log_so3(R0T @ _rotation_of(name, a - d))) \
            / (2.0 * JAC_STEP_DEG)
    return J


def attitude_cov_body(convention: str, sigma_deg, R_c2b, angles_deg=None) -> np.ndarray:
    """Covariance (N, 3, 3) rad^2 of a white INS attitude error, as a right perturbation in body axes.

    ``sigma_deg`` (N, 3) or (3,): the record's angle sigmas in file order of ``convention``; ``R_c2b`` the nominal
    mount M, (3, 3) or (N, 3, 3). Two readings of the sigmas (docs/DESIGN.md "The two GNSS/INS factors"):

    * ``angles_deg`` None ("axes"): for 'rph-ned' the roll, pitch, heading sigmas are those of body x, y, z; for
      'opk'/'pok' those of the camera axes each angle turns about (omega x, phi y, kappa z), mapped to body axes by
      the mount, ``M diag M^T``;
    * ``angles_deg`` (N, 3) ("euler"): sigmas of the Euler angles themselves, ``J diag J^T`` with J
      (:func:`rotvec_jacobian_deg`) at the record's angles, mapped by M for the camera conventions.
    """
    if convention not in CONVENTION_COLUMNS:
        raise InputError(f"unknown attitude convention {convention!r}; expected one of {sorted(CONVENTION_COLUMNS)}")
    s = np.atleast_2d(np.asarray(sigma_deg, dtype=float))
    if angles_deg is None:
        axis = (0, 1, 2) if convention == "rph-ned" else CAMERA_AXIS_OF_COLUMN[convention]
        J = np.broadcast_to(np.radians(np.eye(3)[:, list(axis)]), (len(s), 3, 3))
    else:
        J = rotvec_jacobian_deg(convention, np.atleast_2d(angles_deg))
    if convention != "rph-ned":
        J = np.asarray(R_c2b, dtype=float) @ J
    return J @ (s[:, :, None] ** 2 * np.swapaxes(J, -1, -2))


# ----------------------------------------------------------------------------------------------- comparisons
def geodesic_angle_deg(R1, R2):
    """Geodesic angle between two rotations, in degrees: ``atan2(|vee(M - M^T)|/2, (tr M - 1)/2)``, ``M = R1^T R2``.

    The right way to compare rotations (never by differencing Euler angles).
    """
    M = np.swapaxes(np.asarray(R1, dtype=float), -1, -2) @ np.asarray(R2, dtype=float)
    v = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    ang = np.degrees(np.arctan2(0.5 * np.linalg.norm(v, axis=-1), 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1.0)))
    return float(ang) if np.ndim(ang) == 0 else ang


def wrap_deg(a_deg):
    """Wrap angles (degrees) to (-180, 180]."""
    out = -(np.remainder(-np.asarray(a_deg, dtype=float) + 180.0, 360.0) - 180.0)
    return float(out) if np.ndim(out) == 0 else out


# ----------------------------------------------------------------------------------------------------- GTSAM
def rot3_from_matrix(R):
    """A 3x3 rotation matrix -> ``gtsam.Rot3`` (checked to be a proper rotation first)."""
    import gtsam

    return gtsam.Rot3(check_rotation(R))


def matrix_from_rot3(rot3) -> np.ndarray:
    """``gtsam.Rot3`` -> its 3x3 matrix."""
    return np.asarray(rot3.matrix(), dtype=float)
