"""The two GNSS/INS factors of the iso graph, as GTSAM ``CustomFactor``s with analytic Jacobians.

docs/DESIGN.md "The two GNSS/INS factors, exactly". Notation (CONVENTIONS.md): ``R_i`` the rotation of camera pose i
(CV camera axes k -> local ENU l), ``C_i`` its centre; ``M = R_c2b`` the nominal mount (photogrammetric camera ->
body FRD); ``F = diag(1, -1, -1)``; ``K = M F`` (CV camera -> body); ``B`` the boresight as a rotation in CV
camera axes (``B = F B_paper F``); ``g`` the attitude-bias state in body axes (rad); ``l`` the lever arm (camera
centre minus GNSS/INS reference point, body axes, m). The true body attitude is ``R_b2l = R_i (K B)^T``.

* INS attitude: the INS reports ``R~ = R_b2l Exp(g + noise)``; predicted ``R^ = R_i B^T K^T Exp(g)``;
  error ``e = Log(R^^T R~)`` in body axes (rad).
* GNSS position: the reference point ``p^ = C_i - R_i B^T K^T l`` (the lever arm turns with the body, never with
  the camera alone); measured ``p~ = p + s + d (t - t0) + noise`` with the GNSS shift s of the block or strip and
  its drift d; error ``p^ + s + d (t - t0) - p~`` (local, m).

Tangent spaces are GTSAM's: ``Pose3.retract`` perturbs on the right, ``R_i Exp(w)``, ``C_i + R_i v``, with the
tangent ordered (w, v); ``Rot3.retract`` is ``B Exp(beta)`` (CV camera axes); Vector and Point3 add. With
``E = R^^T R~``, ``Jr`` the right Jacobian of Exp and ``Jr^-1`` that of Log (``Rot3.LogmapDerivative``):

* ``de/dw = -Jr^-1(e) R~^T R_i``, ``de/dbeta = +Jr^-1(e) R~^T R_i``, ``de/dg = -Jr^-1(e) E^T Jr(g)``;
* ``dp^/dw = R_i [u]x`` with ``u = B^T K^T l``, ``dp^/dv = R_i``, ``dp^/dbeta = -R_i [u]x``,
  ``dp^/dl = -R_i B^T K^T``, ``de/ds = I``, ``de/dd = (t - t0) I``.

Noise of the attitude factor: the INS σ of (roll, pitch, heading) are used as the σ of the body-axes rotation
(x, y, z). This small-angle identification is exact for a level body: a perturbation (dr, dp, dh) of the Euler
angles is the body rotation ``E (dr, dp, dh)`` with ``E = [[1, 0, -sin p], [0, cos r, sin r cos p], [0, -sin r,
cos r cos p]]`` (the Euler kinematic matrix), which is I at r = p = 0. At a few degrees of roll or pitch the
heading σ leaks into the other axes by sin(angle); the 'euler' reading of
:func:`iso.geometry.rotations.attitude_cov_body` gives the full covariance.
"""

from __future__ import annotations

import numpy as np

from iso.errors import InputError
from iso.adjust.factors import covariance_noise, diagonal_noise, sigmas3
from iso.adjust.keys import bias_key, boresight_key, gnss_drift_key, gnss_shift_key, lever_arm_key, pose_key
from iso.geometry.rotations import F_CV_PHOTO, check_rotation, skew


def mount_cv(R_c2b_mount, checked: bool = False) -> np.ndarray:
    """``K = M F``: the nominal mount for CV camera axes (``R_k2b``), from the photogrammetric mount ``M = R_c2b``.

    ``checked``: M is known to be a rotation (validated by the caller), so it is not checked again."""
    return _rotation(R_c2b_mount, "mount R_c2b", checked) @ F_CV_PHOTO


def _rotation(R, name: str, checked: bool) -> np.ndarray:
    return np.asarray(R, dtype=float) if checked else check_rotation(R, name)


# ------------------------------------------------------------------------------------------ the mathematics
def attitude_error(R_k2l, B_cv, K, g, R_b2l_measured, jacobians: bool = False):
    """INS attitude error ``e = Log(R^^T R~)`` (body axes, rad), ``R^ = R_k2l B^T K^T Exp(g)``.

    ``g`` may be None (no bias state). With ``jacobians`` returns ``(e, H_pose (3, 6), H_boresight (3, 3),
    H_bias (3, 3) or None)`` in the tangent spaces of the module docstring; else ``e``.
    """
    import gtsam

    R_hat = R_k2l @ B_cv.T @ K.T
    if g is not None:
        R_hat = R_hat @ gtsam.Rot3.Expmap(g).matrix()
    E = R_hat.T @ R_b2l_measured
    e = gtsam.Rot3.Logmap(gtsam.Rot3(E))
    if not jacobians:
        return e
    J_log = gtsam.Rot3.LogmapDerivative(e)
    D = J_log @ (R_b2l_measured.T @ R_k2l)
    H_pose = np.hstack([-D, np.zeros((3, 3))])
    H_bias = None if g is None else -J_log @ E.T @ gtsam.Rot3.ExpmapDerivative(g)
    return e, H_pose, D, H_bias


def reference_point(R_k2l, C_l, B_cv, K, lever_arm_m, jacobians: bool = False):
    """GNSS/INS reference point ``p^ = C - R_k2l B^T K^T l`` (local, m).

    With ``jacobians`` returns ``(p, H_pose (3, 6), H_boresight (3, 3), H_lever_arm (3, 3))``; else ``p``.
    """
    A = R_k2l @ B_cv.T @ K.T  # = R_b2l
    p = C_l - A @ lever_arm_m
    if not jacobians:
        return p
    RU = R_k2l @ skew(B_cv.T @ (K.T @ lever_arm_m))
    return p, np.hstack([RU, R_k2l]), -RU, -A


# --------------------------------------------------------------------------------------------------- factors
def _fixed_boresight(fixed_boresight_cv, checked: bool):
    return None if fixed_boresight_cv is None else _rotation(fixed_boresight_cv, "fixed_boresight_cv", checked)


def imu_attitude_factor(image: int, camera: int, R_b2l_measured, R_c2b_mount, sigma_rph_deg=None, *,
                        bias: int | None = None, fixed_boresight_cv=None, cov_body_rad2=None, checked: bool = False):
    """INS attitude factor of ``image`` -> ``gtsam.CustomFactor``.

    Keys: :func:`~iso.adjust.keys.pose_key` (image), :func:`~iso.adjust.keys.boresight_key` (camera) unless
    ``fixed_boresight_cv`` (a 3x3 rotation in CV camera axes) is given, and :func:`~iso.adjust.keys.bias_key` (bias) if
    ``bias`` is not None. ``R_b2l_measured``: the INS attitude through the frame chain (body FRD -> local ENU).
    ``R_c2b_mount``: the nominal mount M. Noise: ``sigma_rph_deg`` (roll, pitch, heading) taken as body x, y, z
    (see the module docstring), or a full ``cov_body_rad2`` (3, 3) in body axes, rad². ``checked``: the
    rotations (``R_b2l_measured``, ``R_c2b_mount``, ``fixed_boresight_cv``) were validated by the caller, once for a
    whole block (:func:`iso.geometry.rotations.check_rotation` on the stacked arrays), and are not checked again.
    """
    import gtsam

    R_meas = _rotation(R_b2l_measured, "R_b2l_measured", checked)
    K = mount_cv(R_c2b_mount, checked)
    B_fixed = _fixed_boresight(fixed_boresight_cv, checked)
    if (sigma_rph_deg is None) == (cov_body_rad2 is None):
        raise InputError("give the attitude noise as exactly one of sigma_rph_deg or cov_body_rad2")
    if cov_body_rad2 is not None:
        model = covariance_noise(cov_body_rad2, "attitude cov_body_rad2")
    else:
        model = diagonal_noise(np.radians(sigmas3(sigma_rph_deg, "attitude sigma_rph_deg")))
    keys = [pose_key(image)]
    if B_fixed is None:
        keys.append(boresight_key(camera))
    if bias is not None:
        keys.append(bias_key(bias))
    i_bias = len(keys) - 1 if bias is not None else None

    def error(this, values, H):
        ks = this.keys()
        R_i = values.atPose3(ks[0]).rotation().matrix()
        B = values.atRot3(ks[1]).matrix() if B_fixed is None else B_fixed
        g = values.atVector(ks[i_bias]) if i_bias is not None else None
        if H is None:
            return attitude_error(R_i, B, K, g, R_meas)
        e, H_pose, H_b, H_g = attitude_error(R_i, B, K, g, R_meas, jacobians=True)
        H[0] = H_pose
        if B_fixed is None:
            H[1] = H_b
        if i_bias is not None:
            H[i_bias] = H_g
        return e

    return gtsam.CustomFactor(model, keys, error)


def gnss_position_factor(image: int, camera: int, p_l_measured, sigma_enu_m, R_c2b_mount, *,
                         lever_arm_m=None, fixed_boresight_cv=None, shift_strip: int | None = None,
                         drift_dt_s: float | None = None, checked: bool = False):
    """GNSS position factor of ``image`` -> ``gtsam.CustomFactor`` with error ``p^ + s + d dt - p~`` (local ENU,
    m).

    Keys: :func:`~iso.adjust.keys.pose_key` (image); :func:`~iso.adjust.keys.boresight_key` (camera) unless
    ``fixed_boresight_cv`` is given; :func:`~iso.adjust.keys.lever_arm_key` (camera) unless ``lever_arm_m`` (fixed,
    body axes, m) is given; :func:`~iso.adjust.keys.gnss_shift_key` (shift_strip: the shift unit, the block or a strip)
    if given, and with ``drift_dt_s`` (the exposure time minus the unit's t0, s) :func:`~iso.adjust.keys.gnss_drift_key`
    of the same unit. ``p_l_measured``: the
    GNSS/INS reference point in the local frame; ``sigma_enu_m``: σ (east, north, up), m. ``checked``: the
    rotations were validated by the caller (as in :func:`imu_attitude_factor`).
    """
    import gtsam

    p_meas = np.asarray(p_l_measured, dtype=float)
    if p_meas.shape != (3,) or not np.all(np.isfinite(p_meas)):
        raise InputError(f"p_l_measured must be 3 finite numbers, got {np.asarray(p_l_measured).tolist()}")
    K = mount_cv(R_c2b_mount, checked)
    B_fixed = _fixed_boresight(fixed_boresight_cv, checked)
    l_fixed = None
    if lever_arm_m is not None:
        l_fixed = np.asarray(lever_arm_m, dtype=float)
        if l_fixed.shape != (3,) or not np.all(np.isfinite(l_fixed)):
            raise InputError(f"lever_arm_m must be 3 finite numbers, got {np.asarray(lever_arm_m).tolist()}")
    model = diagonal_noise(sigmas3(sigma_enu_m, "GNSS sigma_enu_m"))
    keys = [pose_key(image)]
    i_b = i_l = i_s = i_d = None
    if B_fixed is None:
        i_b = len(keys)
        keys.append(boresight_key(camera))
    if l_fixed is None:
        i_l = len(keys)
        keys.append(lever_arm_key(camera))
    if shift_strip is not None:
        i_s = len(keys)
        keys.append(gnss_shift_key(shift_strip))
        if drift_dt_s is not None:
            i_d = len(keys)
            keys.append(gnss_drift_key(shift_strip))
            dt = float(drift_dt_s)
    elif drift_dt_s is not None:
        raise InputError("a GNSS drift needs its shift unit (shift_strip)")

    def error(this, values, H):
        ks = this.keys()
        pose = values.atPose3(ks[0])
        R_i = pose.rotation().matrix()
        B = values.atRot3(ks[i_b]).matrix() if i_b is not None else B_fixed
        lever = values.atPoint3(ks[i_l]) if i_l is not None else l_fixed
        shift = values.atPoint3(ks[i_s]) if i_s is not None else 0.0
        if i_d is not None:
            shift = shift + dt * values.atPoint3(ks[i_d])
        if H is None:
            return reference_point(R_i, pose.translation(), B, K, lever) + shift - p_meas
        p, H_pose, H_b, H_l = reference_point(R_i, pose.translation(), B, K, lever, jacobians=True)
        H[0] = H_pose
        if i_b is not None:
            H[i_b] = H_b
        if i_l is not None:
            H[i_l] = H_l
        if i_s is not None:
            H[i_s] = np.eye(3)
        if i_d is not None:
            H[i_d] = dt * np.eye(3)
        return p + shift - p_meas

    return gtsam.CustomFactor(model, keys, error)


# ------------------------------------------------------------------------------------------------------- rigs
#: σ of the rig constraint: how rigidly the cameras of one exposure share the body's attitude (rad) and the GNSS/INS
#: reference point (m). Far below any INS or image precision (the INS of a navigation-grade system: 5e-5 rad), so
#: the constraint is rigid for the estimates, yet leaves the normal equations well conditioned.
RIG_SIGMA_RAD = 1e-6
RIG_SIGMA_M = 1e-4


def rig_error(R_r, C_r, B_r, K_r, l_r, R_j, C_j, B_j, K_j, l_j, jacobians: bool = False):
    """Disagreement of two images of one exposure on the body they hang from -> 6-vector ``(e_rot, e_pos)``.

    Each image i (CV pose rotation ``R_i``, centre ``C_i``, its camera's boresight ``B_i`` and CV mount ``K_i``, lever
    arm ``l_i``) implies the body attitude ``A_i = R_i B_i^T K_i^T`` and the GNSS/INS reference point ``p_i = C_i -
    A_i l_i``. Error: ``e_rot = Log(A_r^T A_j)`` (body axes, rad) and ``e_pos = p_r - p_j`` (local, m); zero for a
    rigid rig. With ``jacobians``: ``(e, {name: H})`` for pose_r (6, as (w, v)), pose_j, boresight_r, boresight_j,
    lever_r, lever_j (rows 6). Derivation: ``R_i Exp(w) = ...`` moves ``A_i`` to ``A_i Exp(K_i B_i w)``;
    ``B_i Exp(beta)`` moves it to ``A_i Exp(-K_i B_i beta)``; ``E = A_r^T A_j``, ``J = Jr^-1(e)``:
    ``de/dw_r = -J E^T K_r B_r``, ``de/dw_j = J K_j B_j``, and minus those for the boresights; ``dp_i/dw = A_i [l_i]x
    K_i B_i``, ``dp_i/dv = R_i``, ``dp_i/dbeta = -A_i [l_i]x K_i B_i``, ``dp_i/dl = -A_i``.
    """
    import gtsam

    A_r = R_r @ B_r.T @ K_r.T
    A_j = R_j @ B_j.T @ K_j.T
    E = A_r.T @ A_j
    e_rot = gtsam.Rot3.Logmap(gtsam.Rot3(E))
    e_pos = (C_r - A_r @ l_r) - (C_j - A_j @ l_j)
    e = np.concatenate([e_rot, e_pos])
    if not jacobians:
        return e
    J = gtsam.Rot3.LogmapDerivative(e_rot)
    KB_r, KB_j = K_r @ B_r, K_j @ B_j
    rot_r = -J @ E.T @ KB_r
    rot_j = J @ KB_j
    pos_r = A_r @ skew(l_r) @ KB_r
    pos_j = A_j @ skew(l_j) @ KB_j
    z = np.zeros((3, 3))
    H = {
        "pose_r": np.block([[rot_r, z], [pos_r, R_r]]),
        "pose_j": np.block([[rot_j, z], [-pos_j, -R_j]]),
        "boresight_r": np.vstack([-rot_r, -pos_r]),
        "boresight_j": np.vstack([-rot_j, pos_j]),
        "lever_r": np.vstack([z, -A_r]),
        "lever_j": np.vstack([z, A_j]),
    }
    return e, H


def rig_factor(image_ref: int, camera_ref: int, image: int, camera: int, R_c2b_ref, R_c2b, *,
               fixed_boresight_ref_cv=None, fixed_boresight_cv=None, lever_arm_ref_m=None, lever_arm_m=None,
               checked: bool = False):
    """Rig constraint between image ``image`` (camera ``camera``) and the reference image ``image_ref`` (camera
    ``camera_ref``) of the same exposure -> ``gtsam.CustomFactor`` with the error of :func:`rig_error` and σ
    :data:`RIG_SIGMA_RAD` / :data:`RIG_SIGMA_M`.

    Keys: both poses; each camera's boresight unless its ``fixed_boresight_*_cv`` is given; each camera's lever arm
    unless its ``lever_arm_*_m`` (fixed, body axes) is given. The exposure's one GNSS/INS record enters once, through
    the reference image's INS and GNSS factors; this factor ties the exposure's other images to that body.
    """
    import gtsam

    if camera == camera_ref:
        raise InputError(f"images {image_ref} and {image} of one exposure are from the same camera {camera}")
    K_r, K_j = mount_cv(R_c2b_ref, checked), mount_cv(R_c2b, checked)
    B_fr = _fixed_boresight(fixed_boresight_ref_cv, checked)
    B_fj = _fixed_boresight(fixed_boresight_cv, checked)
    l_fr = None if lever_arm_ref_m is None else np.asarray(lever_arm_ref_m, dtype=float).reshape(3)
    l_fj = None if lever_arm_m is None else np.asarray(lever_arm_m, dtype=float).reshape(3)
    keys = [pose_key(image_ref), pose_key(image)]
    slot = {}
    for name, fixed, key in (("boresight_r", B_fr, boresight_key(camera_ref)), ("boresight_j", B_fj,
                             boresight_key(camera)), ("lever_r", l_fr, lever_arm_key(camera_ref)),
                             ("lever_j", l_fj, lever_arm_key(camera))):
        if fixed is None:
            slot[name] = len(keys)
            keys.append(key)
    model = diagonal_noise(np.array([RIG_SIGMA_RAD] * 3 + [RIG_SIGMA_M] * 3))

    def error(this, values, H):
        ks = this.keys()
        pr, pj = values.atPose3(ks[0]), values.atPose3(ks[1])
        B_r = values.atRot3(ks[slot["boresight_r"]]).matrix() if "boresight_r" in slot else B_fr
        B_j = values.atRot3(ks[slot["boresight_j"]]).matrix() if "boresight_j" in slot else B_fj
        l_r = values.atPoint3(ks[slot["lever_r"]]) if "lever_r" in slot else l_fr
        l_j = values.atPoint3(ks[slot["lever_j"]]) if "lever_j" in slot else l_fj
        args = (pr.rotation().matrix(), pr.translation(), B_r, K_r, l_r, pj.rotation().matrix(), pj.translation(),
                B_j, K_j, l_j)
        if H is None:
            return rig_error(*args)
        e, jac = rig_error(*args, jacobians=True)
        H[0], H[1] = jac["pose_r"], jac["pose_j"]
        for name, index in slot.items():
            H[index] = jac[name]
        return e

    return gtsam.CustomFactor(model, keys, error)
