"""The one boundary between the block's unknowns (numpy arrays, photogrammetric conventions) and ``gtsam.Values``.

:class:`BlockState` holds every unknown of an ISO adjustment in the conventions of the rest of iso: camera
rotations ``R_c2l`` (photogrammetric camera -> local), centres ``C_l``, ground points ``X_l`` (row j = point j of
the :class:`~iso.adjust.layout.Layout`), per camera the boresight ``B`` (photogrammetric camera axes, ``R_c^l =
R_b^l M B``), the lever arm (body axes, m) and the intrinsics (:class:`iso.geometry.camera.Camera`), the attitude-bias
states
(body axes, rad) and the per-strip GNSS shifts (local ENU, m).

:func:`values_from_state` and :func:`state_from_values` convert both ways, through the keys of :mod:`iso.adjust.keys`
and only for what the layout estimates; everything else is carried over from a template state. In the graph the
pose is CV-camera-to-local (``R_k2l = R_c2l F``) and the boresight ``F B F`` (CONVENTIONS.md §2d, §2f).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from iso.geometry.camera import Camera, photo_from_pose3
from iso.errors import InputError
from iso.adjust.keys import (bias_key, boresight_key, calibration_key, gnss_drift_key, gnss_shift_key, insert_value,
                      keys_of, lever_arm_key)
from iso.geometry.rotations import F_CV_PHOTO, check_rotation


@dataclass(frozen=True)
class BlockState:
    """Every unknown of the adjustment as arrays (see the module docstring); ``cameras`` by camera index."""

    R_c2l: np.ndarray          # (N, 3, 3)
    C_l: np.ndarray            # (N, 3)
    X_l: np.ndarray            # (P, 3)
    boresight: np.ndarray      # (n_cameras, 3, 3), photogrammetric camera axes
    lever_arm_m: np.ndarray    # (n_cameras, 3), body axes
    bias_rad: np.ndarray       # (K, 3), body axes
    gnss_shift_m: np.ndarray   # (U, 3), local ENU, per GNSS shift unit (the block, or a strip)
    cameras: tuple[Camera, ...]
    gnss_drift_m_per_s: np.ndarray | None = None  # (U, 3), local ENU, m/s

    def with_(self, **changes) -> "BlockState":
        return replace(self, **changes)


def uses_ideal_pixels(camera: Camera) -> bool:
    """True if the graph sees this camera's measurements undistorted (k3 != 0: ``Cal3DS2`` has no k3)."""
    return camera.k3 != 0.0


def cal3ds2_from_camera(camera: Camera):
    """The ``gtsam.Cal3DS2`` the graph uses for ``camera`` (:meth:`iso.geometry.camera.Camera.calibration_for_graph`)."""
    return camera.calibration_for_graph()[0]


def camera_from_cal3ds2(camera: Camera, cal) -> Camera:
    """``camera`` with the focal length (fx) and principal point of ``cal``; the distortion too unless the graph
    uses ideal pixels for it (then ``cal`` has none and the camera keeps its own)."""
    f, cx, cy = float(cal.fx()), float(cal.px()), float(cal.py())
    if uses_ideal_pixels(camera):
        return replace(camera, focal_px=f, cx_px=cx, cy_px=cy)
    k1, k2, p1, p2 = (float(v) for v in cal.k())
    return replace(camera, focal_px=f, cx_px=cx, cy_px=cy, k1=k1, k2=k2, p1=p1, p2=p2)


def values_from_state(layout, state: BlockState):
    """The ``gtsam.Values`` of ``state`` for the variables ``layout`` estimates."""
    import gtsam

    values = gtsam.Values()
    # The bulk (poses, points) is checked once as arrays and inserted directly: its keys are distinct by
    # construction (one per image row and per layout point); the few others go through insert_value.
    R_k2l = check_rotation(state.R_c2l, "R_c2l") @ F_CV_PHOTO
    C, X = np.asarray(state.C_l, dtype=float), np.asarray(state.X_l, dtype=float)
    for name, arr in (("C_l", C), ("X_l", X)):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        if len(bad):
            raise InputError(f"{name} row {int(bad[0])} holds a non-finite coordinate")
    for i, key in enumerate(keys_of("pose", np.arange(layout.n_images))):
        values.insert(key, gtsam.Pose3(gtsam.Rot3(R_k2l[i]), C[i]))
    for j, key in enumerate(keys_of("point", np.arange(layout.n_points))):
        values.insertPoint3(key, X[j])
    for c in layout.cameras:
        if layout.estimates_boresight(c):
            insert_value(values, boresight_key(c), gtsam.Rot3(F_CV_PHOTO @ state.boresight[c] @ F_CV_PHOTO))
        if layout.estimates_lever_arm(c):
            insert_value(values, lever_arm_key(c), state.lever_arm_m[c])
        if layout.self_calibration:
            insert_value(values, calibration_key(c), cal3ds2_from_camera(state.cameras[c]))
    for k in range(layout.n_bias):
        insert_value(values, bias_key(k), state.bias_rad[k])
    for u in range(layout.n_shift):
        insert_value(values, gnss_shift_key(u), state.gnss_shift_m[u])
        if layout.gnss_drift:
            insert_value(values, gnss_drift_key(u), state.gnss_drift_m_per_s[u])
    return values


def state_from_values(layout, values, template: BlockState) -> BlockState:
    """Read the estimated variables of ``values`` back into a :class:`BlockState`; the rest comes from
    ``template`` (e.g. a fixed lever arm)."""
    R, C = zip(*(photo_from_pose3(values.atPose3(key)) for key in keys_of("pose", np.arange(layout.n_images))))
    X = np.array([values.atPoint3(key) for key in keys_of("point", np.arange(layout.n_points))],
                 dtype=float).reshape(-1, 3)
    boresight = np.array(template.boresight, dtype=float)
    lever = np.array(template.lever_arm_m, dtype=float)
    cameras = list(template.cameras)
    for c in layout.cameras:
        if layout.estimates_boresight(c):
            boresight[c] = F_CV_PHOTO @ values.atRot3(boresight_key(c)).matrix() @ F_CV_PHOTO
        if layout.estimates_lever_arm(c):
            lever[c] = values.atPoint3(lever_arm_key(c))
        if layout.self_calibration:
            cameras[c] = camera_from_cal3ds2(template.cameras[c], values.atCal3DS2(calibration_key(c)))
    bias = np.array([values.atVector(bias_key(k)) for k in range(layout.n_bias)], dtype=float).reshape(-1, 3)
    shift = np.array(template.gnss_shift_m, dtype=float)
    drift = template.gnss_drift_m_per_s
    if layout.n_shift:
        shift = np.array([values.atPoint3(gnss_shift_key(u)) for u in range(layout.n_shift)], dtype=float)
        if layout.gnss_drift:
            drift = np.array([values.atPoint3(gnss_drift_key(u)) for u in range(layout.n_shift)], dtype=float)
    return BlockState(np.array(R), np.array(C), X, boresight, lever, bias, shift.reshape(-1, 3), tuple(cameras),
                      drift)
