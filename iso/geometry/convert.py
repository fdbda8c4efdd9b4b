"""Attitude conversions between conventions, CRSs and with a boresight (CONVENTIONS.md §1, §2c, §2f).

An attitude is one of (file-order angle names in :data:`iso.geometry.rotations.CONVENTION_COLUMNS`):

* ``rph-ned``: roll, pitch, heading of the IMU body (FRD) to NED at the point, ``R_b^n``;
* ``opk`` / ``pok``: Western omega-phi-kappa / the paper's phi-omega-kappa of the photogrammetric camera, to the
  CRS's own local axes at the point, ``R_c^crs``: the map grid (E, N, Up) for a projected CRS, which includes the
  meridian convergence; ENU at the point for a geographic CRS; the ECEF axes for a geocentric one.

Every conversion passes through ENU at the point P (``u``), where ``R_n^u = T`` and ``R_crs^u`` comes from
:mod:`iso.geometry.frames`:

    body -> camera:    R_c^crs = R_u^crs(P) T R_b^n M B
    camera -> camera:  R_c'^crs' = R_u^crs'(P) R_crs^u(P) R_c^crs B
    camera -> body:    R_b^n = T R_crs^u(P) R_c^crs B^T M^T

M is the nominal mount ``R_c^b`` and B the boresight in camera axes (the paper's ``R_c^L = R_b^L B``). So B always
turns the *nominal* camera (the body's, through M) into the *true* camera: rph-ned -> camera adds it; camera ->
camera takes the input as the nominal camera and adds it (the paper's Table 1 -> Table 2); camera -> rph-ned takes
the input as the true camera and removes it. All functions are vectorised over N points.
"""

from __future__ import annotations

import numpy as np

from iso.geometry import frames
from iso.errors import InputError
from iso.geometry.rotations import (
    CONVENTION_COLUMNS, R_C2B_NADIR, T_NED_ENU, angles_deg_from_rot, boresight_from_paper_deg, check_rotation,
    paper_deg_from_boresight, rot_from_angles_deg,
)

BODY = "rph-ned"
CAMERA_CONVENTIONS = ("opk", "pok")


def convention_name(name: str, what: str) -> str:
    """``name`` if it is an attitude convention, else an InputError saying which one (``what``: input, output)."""
    if name not in CONVENTION_COLUMNS:
        raise InputError(f"unknown {what} convention {name!r}; expected one of {', '.join(CONVENTION_COLUMNS)}")
    return name


def _swap(R: np.ndarray) -> np.ndarray:
    return np.swapaxes(R, -1, -2)


# ------------------------------------------------------------------------------------------------ boresight
def apply_boresight(R_c2m, B) -> np.ndarray:
    """The paper's correction ``R_c^L = R_b^L B``: the boresight B (camera axes) on the right; shape of R_c2m."""
    return np.asarray(R_c2m, dtype=float) @ check_rotation(B, "boresight")


def implied_boresight_deg(R_nominal, R_corrected) -> np.ndarray:
    """The boresight that turns each nominal camera rotation into the corrected one, ``B_i = R1_i^T R2_i``, as the
    paper's (ax, ay, az) in degrees; shape (3,) or (N, 3)."""
    B = _swap(np.asarray(R_nominal, dtype=float)) @ np.asarray(R_corrected, dtype=float)
    return np.stack(paper_deg_from_boresight(B), -1)


# ---------------------------------------------------------------------------------------------- rotations
def _R_crs2enu(crs, lat_deg, lon_deg) -> np.ndarray:
    return frames.R_crs2enu(crs, lat_deg, lon_deg)


def convert_rotations(R_in, from_convention: str, to_convention: str, *, lat_deg=None, lon_deg=None,
                      from_crs=None, to_crs=None, R_c2b=R_C2B_NADIR, B=None) -> np.ndarray:
    """Rotation matrices of one attitude kind -> another, at WGS84 points (lat, lon); (3, 3) or (N, 3, 3).

    ``R_in`` is ``R_b^n`` for 'rph-ned' and ``R_c^crs`` (camera to ``from_crs``'s local axes at the point) for
    'opk'/'pok'; the output likewise with ``to_crs``. ``R_c2b`` is the nominal mount, ``B`` the boresight (None:
    none); see the module docstring for which way B goes. The position and the CRSs are needed only where the
    frames differ: a camera -> camera conversion in one CRS needs neither.
    """
    from_body = convention_name(from_convention, "input") == BODY
    to_body = convention_name(to_convention, "output") == BODY
    R = check_rotation(R_in, "input rotation")
    Bm = np.eye(3) if B is None else check_rotation(B, "boresight")
    if from_body and to_body:
        if B is not None:
            raise InputError("a boresight needs a camera convention (opk or pok) on at least one side")
        return R.copy()
    if not from_body and not to_body and (to_crs is None or from_crs is None or same_crs(from_crs, to_crs)):
        return R @ Bm  # one frame: only the angle convention changes
    if not from_body and from_crs is None:
        raise InputError(f"{from_convention} input needs from_crs: camera angles refer to a CRS's local axes")
    if not to_body and to_crs is None:
        raise InputError(f"{to_convention} output needs to_crs: camera angles refer to a CRS's local axes")
    if lat_deg is None or lon_deg is None:
        raise InputError("the position (lat, lon) is needed to convert between these frames")
    M = check_rotation(R_c2b, "mount R_c2b")
    if from_body:
        R_c2u = T_NED_ENU @ R @ M @ Bm
    elif to_body:
        R_c2u = _R_crs2enu(from_crs, lat_deg, lon_deg) @ R
    else:
        R_c2u = _R_crs2enu(from_crs, lat_deg, lon_deg) @ R @ Bm
    if to_body:
        return T_NED_ENU @ R_c2u @ _swap(Bm) @ M.T
    return _swap(_R_crs2enu(to_crs, lat_deg, lon_deg)) @ R_c2u


def same_crs(a, b) -> bool:
    """Whether two CRS definitions are the same CRS."""
    return frames.parse_crs(a) == frames.parse_crs(b)


def convert_angles_deg(angles_deg, from_convention: str, to_convention: str, *, lat_deg=None, lon_deg=None,
                       from_crs=None, to_crs=None, R_c2b=R_C2B_NADIR, boresight_deg=None) -> np.ndarray:
    """Angles (degrees, file order of ``from_convention``), (3,) or (N, 3) -> angles of ``to_convention``.

    ``boresight_deg``: the paper's (ax, ay, az), applied exactly (``B = Ry_cn(ay) Rx(ax) Rz(az)``). Everything
    else as :func:`convert_rotations`.
    """
    a = np.asarray(angles_deg, dtype=float)
    if a.shape[-1:] != (3,) or a.ndim > 2:
        raise InputError(f"angles must have shape (3,) or (N, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("angles must be finite numbers")
    R = rot_from_angles_deg(convention_name(from_convention, "input"), a[..., 0], a[..., 1], a[..., 2])
    B = None if boresight_deg is None else boresight_from_paper_deg(*_triple(boresight_deg, "boresight_deg"))
    R_out = convert_rotations(R, from_convention, to_convention, lat_deg=lat_deg, lon_deg=lon_deg,
                              from_crs=from_crs, to_crs=to_crs, R_c2b=R_c2b, B=B)
    return np.stack(np.broadcast_arrays(*angles_deg_from_rot(to_convention, R_out)), -1)


def _triple(values, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be three finite numbers, got {values!r}")
    return v
