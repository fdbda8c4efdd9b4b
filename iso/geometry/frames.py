"""The local tangent-plane frame and the chain INS attitude -> camera rotation (CONVENTIONS.md §2 a-f).

Frames: ``b`` IMU body (FRD), ``n`` NED at the aircraft, ``e`` ECEF, ``l`` ENU at the project origin O (the
adjustment frame), ``g`` a map grid (E, N, Up at the point), ``c`` the photogrammetric camera.

* :class:`LocalFrame` carries O and converts geodetic / ECEF / any CRS <-> l, and gives ``R_n^l`` (with the
  Earth-curvature rotation between NED at P and ENU at O) and ``R_crs^l``.
* ``camera_rotation_local``: ``R_c^l = R_n^l(P) R_b^n(r, p, psi) R_c^b B``.
* ``camera_rotation_grid``: ``R_c^g = Rz(gamma) T R_b^n R_c^b B`` (gamma: meridian convergence at P).
* Lever arm in BODY axes: ``C = X_A + R_b^l l^b`` (never ``R_c^l``).

Geodesy and CRS handling live in :mod:`iso.geometry.geodesy`; its public functions are re-exported here. All functions
are vectorised over N points (angles (N,), coordinates (N, 3), rotations (N, 3, 3)); scalar inputs give
(3,) / (3, 3) outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iso.errors import InputError
from iso.geometry.geodesy import (  # noqa: F401  (re-exported: part of the frames API)
    GEODETIC_CRS, R_crs2enu, R_l2e, R_n2e, WGS84_A, WGS84_E2, WGS84_F, crs_from_geodetic, ecef_from_geodetic,
    geodetic_from_crs, geodetic_from_ecef, meridian_convergence_deg, parse_crs, scale_factor,
)
from iso.geometry.geodesy import _finite, _points, _rz_deg
from iso.geometry.rotations import (R_C2B_NADIR, T_NED_ENU, angle_jacobian_deg, angles_deg_from_rot, check_rotation,
                                    rot_from_rph_deg, wrap_deg)


@dataclass(frozen=True)
class LocalFrame:
    """ENU tangent plane ``l`` at the origin O (WGS84 latitude, longitude in degrees, ellipsoidal height in m).

    Cartesian and metric: x east, y north, z up along the ellipsoid normal at O. ``X^l = R_l^e(O)^T (X^e - X_O^e)``.
    """

    lat0_deg: float
    lon0_deg: float
    h0_m: float

    def __post_init__(self):
        for name in ("lat0_deg", "lon0_deg", "h0_m"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InputError(f"LocalFrame.{name} must be a number, got {value!r}") from None
            if not np.isfinite(value):
                raise InputError(f"LocalFrame.{name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        if abs(self.lat0_deg) > 90.0:
            raise InputError(f"LocalFrame.lat0_deg must be in [-90, 90], got {self.lat0_deg!r}")
        if abs(self.lon0_deg) > 360.0:
            raise InputError(f"LocalFrame.lon0_deg must be in [-360, 360], got {self.lon0_deg!r}")

    @classmethod
    def auto(cls, lat_deg, lon_deg, h_m) -> "LocalFrame":
        """The frame at the centroid of the points: their mean in ECEF, converted back to geodetic (so h0 lies
        below the mean height by about D^2 / 2R for a block of extent D)."""
        xyz_e = np.atleast_2d(ecef_from_geodetic(lat_deg, lon_deg, h_m)).reshape(-1, 3)
        if len(xyz_e) == 0:
            raise InputError("LocalFrame.auto needs at least one point")
        lat0, lon0, h0 = geodetic_from_ecef(xyz_e.mean(axis=0))
        return cls(lat0, lon0, h0)

    # ------------------------------------------------------------------------------------------- the origin
    @property
    def R_l2e(self) -> np.ndarray:
        """``R_l^e(O)``: ENU at the origin to ECEF, (3, 3)."""
        return R_l2e(self.lat0_deg, self.lon0_deg)

    @property
    def origin_ecef(self) -> np.ndarray:
        """``X_O^e``, the origin in ECEF (m), (3,)."""
        return ecef_from_geodetic(self.lat0_deg, self.lon0_deg, self.h0_m)

    # ---------------------------------------------------------------------------------------- coordinates
    def local_from_ecef(self, xyz_e) -> np.ndarray:
        """ECEF (m), (3,) or (N, 3) -> local ENU (m): ``R_l^e(O)^T (X^e - X_O^e)``."""
        return (_points("ECEF coordinates", xyz_e) - self.origin_ecef) @ self.R_l2e

    def ecef_from_local(self, xyz_l) -> np.ndarray:
        """Local ENU (m), (3,) or (N, 3) -> ECEF (m): ``X_O^e + R_l^e(O) X^l``."""
        return self.origin_ecef + _points("local coordinates", xyz_l) @ self.R_l2e.T

    def local_from_geodetic(self, lat_deg, lon_deg, h_m) -> np.ndarray:
        """WGS84 (lat_deg, lon_deg, ellipsoidal h_m) -> local ENU (m), shape (..., 3)."""
        return self.local_from_ecef(ecef_from_geodetic(lat_deg, lon_deg, h_m))

    def geodetic_from_local(self, xyz_l):
        """Local ENU (m), (3,) or (N, 3) -> WGS84 (lat_deg, lon_deg, h_m)."""
        return geodetic_from_ecef(self.ecef_from_local(xyz_l))

    def local_from_crs(self, crs, xyz) -> np.ndarray:
        """Coordinates in ``crs`` (east/lon, north/lat, ellipsoidal h), (3,) or (N, 3) -> local ENU (m)."""
        return self.local_from_geodetic(*geodetic_from_crs(crs, xyz))

    def crs_from_local(self, crs, xyz_l) -> np.ndarray:
        """Local ENU (m), (3,) or (N, 3) -> coordinates in ``crs`` (east/lon, north/lat, ellipsoidal h)."""
        return crs_from_geodetic(crs, *self.geodetic_from_local(xyz_l))

    # ------------------------------------------------------------------------------------------ rotations
    def R_n2l(self, lat_deg, lon_deg) -> np.ndarray:
        """``R_n^l = R_l^e(O)^T R_n^e(P)``: NED at P = (lat, lon) to ENU at O, shape (..., 3, 3).

        Equal to T at P = O; elsewhere it includes the Earth-curvature rotation ENU(P) -> ENU(O), about
        ``(-dlat, dlon cos(lat), dlon sin(lat))`` radians.
        """
        return self.R_l2e.T @ R_n2e(lat_deg, lon_deg)

    def R_enu2l(self, lat_deg, lon_deg) -> np.ndarray:
        """ENU at P = (lat, lon) to ENU at O: ``R_l^e(O)^T R_l^e(P)``, shape (..., 3, 3)."""
        return self.R_l2e.T @ R_l2e(lat_deg, lon_deg)

    def R_crs2l(self, crs, xyz_crs) -> np.ndarray:
        """The CRS's own local axes at the point ``xyz_crs`` (in ``crs``) -> l, shape (..., 3, 3).

        Projected grid (E, N, Up at P): ``R_g^l = R_n^l(P) T Rz(-gamma)``, the inverse of the chain
        ``R_b^g = Rz(gamma) T R_b^n`` composed with ``R_b^l = R_n^l(P) R_b^n``. Geographic: ENU at P to l.
        Geocentric: ``R_l^e(O)^T``.
        """
        lat, lon, _ = geodetic_from_crs(crs, xyz_crs)
        return self.R_enu2l(lat, lon) @ R_crs2enu(crs, lat, lon)


# ------------------------------------------------------------------------------------------- the chain
def _rotation(name: str, R) -> np.ndarray:
    return np.eye(3) if R is None else check_rotation(R, name)


def body_rotation_local(frame: LocalFrame, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg) -> np.ndarray:
    """INS attitude at WGS84 (lat, lon) -> ``R_b^l = R_n^l(P) R_b^n(roll, pitch, heading)``, (..., 3, 3)."""
    return frame.R_n2l(lat_deg, lon_deg) @ rot_from_rph_deg(roll_deg, pitch_deg, heading_deg)


def camera_rotation_local(frame: LocalFrame, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg,
                          R_c2b=R_C2B_NADIR, B=None) -> np.ndarray:
    """INS attitude -> camera rotation in the local frame: ``R_c^l = R_n^l(P) R_b^n R_c^b B``, (..., 3, 3).

    ``R_c2b``: the nominal mount (photogrammetric camera to body FRD); ``B``: the boresight, a rotation in camera
    axes applied on the right (None = identity; an exact rotation, e.g. ``boresight_from_paper_deg``).
    """
    R_b2l = body_rotation_local(frame, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg)
    return R_b2l @ check_rotation(R_c2b, "R_c2b") @ _rotation("B", B)


def body_rotation_grid(crs, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg) -> np.ndarray:
    """INS attitude at WGS84 (lat, lon) -> ``R_b^g = Rz(gamma) T R_b^n``: body to the map grid of ``crs``."""
    gamma = meridian_convergence_deg(crs, lon_deg, lat_deg)
    return _rz_deg(gamma) @ T_NED_ENU @ rot_from_rph_deg(roll_deg, pitch_deg, heading_deg)


def camera_rotation_grid(crs, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg,
                         R_c2b=R_C2B_NADIR, B=None) -> np.ndarray:
    """INS attitude -> camera rotation in the grid of ``crs`` at P: ``R_c^g = Rz(gamma) T R_b^n R_c^b B``.

    gamma is the meridian convergence at P (> 0 when grid north is east of true north). The grid is E, N, Up at
    the point; it is not a Cartesian frame, so adjust in l (:func:`camera_rotation_local`) and report in g.
    """
    R_b2g = body_rotation_grid(crs, lat_deg, lon_deg, roll_deg, pitch_deg, heading_deg)
    return R_b2g @ check_rotation(R_c2b, "R_c2b") @ _rotation("B", B)


def grid_heading_deg(crs, lat_deg, lon_deg, heading_deg):
    """True heading -> grid bearing: ``heading - gamma``, wrapped to (-180, 180]."""
    return wrap_deg(_finite("heading", heading_deg) - meridian_convergence_deg(crs, lon_deg, lat_deg))


def _lever(lever_arm_body) -> np.ndarray:
    return _points("lever arm (body axes)", lever_arm_body)


def camera_centre_local(reference_l, R_b2l, lever_arm_body) -> np.ndarray:
    """Camera perspective centre ``C = X_A + R_b^l l^b``, shape (..., 3).

    ``reference_l``: the GNSS/INS reference point in l, (3,) or (N, 3); ``R_b2l``: body to l, (3, 3) or
    (N, 3, 3) (the BODY rotation, not the camera's: a boresight must not rotate the lever arm);
    ``lever_arm_body``: camera centre minus reference point in body axes (forward, right, down), (3,) or (N, 3).
    """
    R = check_rotation(R_b2l, "R_b2l")
    return _points("reference point", reference_l) + np.einsum("...ij,...j->...i", R, _lever(lever_arm_body))


def reference_point_local(C_l, R_b2l, lever_arm_body) -> np.ndarray:
    """Inverse of :func:`camera_centre_local`: ``X_A = C - R_b^l l^b``, shape (..., 3)."""
    R = check_rotation(R_b2l, "R_b2l")
    return _points("camera centre", C_l) - np.einsum("...ij,...j->...i", R, _lever(lever_arm_body))


# ----------------------------------------------------------------------------------------- EO in a CRS
def eo_in_crs(frame: LocalFrame, crs, R_c2l, C_l, cov_pose=None, *, convention: str = "opk") -> dict:
    """Camera poses in the local frame ``l`` -> the exterior orientation in ``crs``: the one place where iso turns
    an orientation (with its covariance) into what eo.csv and the reports show.

    ``R_c2l`` (N, 3, 3) photogrammetric camera to ``l``, ``C_l`` (N, 3) centres; ``cov_pose`` None or (N, 6, 6)
    [right rotation perturbation in camera axes, rad; centre in ``l``, m]. Angles in ``convention`` ('opk' Western,
    'pok' paper) to the CRS's own local axes at each centre (the grid for a projected CRS, meridian convergence
    included). Returns ``{'xyz' (N, 3), 'angles_deg' (N, 3), 'R_g2l' (N, 3, 3), 'sigma_xyz_m', 'sigma_angles_deg'}``
    with the sigmas (N, 3) along the CRS axes and of the angles (first order), or None without ``cov_pose``.
    """
    C = np.atleast_2d(np.asarray(C_l, dtype=float))
    n = len(C)
    xyz = np.reshape(frame.crs_from_local(crs, C), (n, 3))
    R_g2l = np.reshape(frame.R_crs2l(crs, xyz), (n, 3, 3))
    R_l2g = np.swapaxes(R_g2l, -1, -2)
    R_c2g = R_l2g @ np.reshape(np.asarray(R_c2l, dtype=float), (n, 3, 3))
    out = {"xyz": xyz, "angles_deg": np.column_stack(angles_deg_from_rot(convention, R_c2g)), "R_g2l": R_g2l,
           "sigma_xyz_m": None, "sigma_angles_deg": None}
    if cov_pose is not None:
        cov = np.reshape(np.asarray(cov_pose, dtype=float), (n, 6, 6))
        J = angle_jacobian_deg(convention, R_c2g)
        cov_angles = J @ cov[:, :3, :3] @ np.swapaxes(J, -1, -2)
        cov_xyz = R_l2g @ cov[:, 3:, 3:] @ R_g2l
        out["sigma_xyz_m"] = np.sqrt(np.clip(np.diagonal(cov_xyz, axis1=1, axis2=2), 0.0, None))
        out["sigma_angles_deg"] = np.sqrt(np.clip(np.diagonal(cov_angles, axis1=1, axis2=2), 0.0, None))
    return out
