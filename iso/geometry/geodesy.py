"""WGS84 geodesy and coordinate reference systems (CONVENTIONS.md §2b, §2c).

* Geodetic <-> ECEF on the WGS84 ellipsoid, in closed form (pyproj EPSG:4979 <-> EPSG:4978 is the oracle in the
  tests). Latitudes and longitudes in degrees, heights ellipsoidal, in metres.
* ``R_n2e`` (NED at a point to ECEF) and ``R_l2e`` (ENU at a point to ECEF).
* Any CRS pyproj accepts, converted to and from WGS84 geodetic (EPSG:4979) with ``always_xy=True``: coordinates
  are always stored (east/longitude, north/latitude, up), whatever order the CRS's authority declares (the
  CGCS2000 Gauss-Krueger CRSs such as EPSG:4544 declare northing first). A 2D CRS is promoted to 3D so that its z
  is the ellipsoidal height. A compound or vertical CRS with a gravity-related height is accepted only when the
  geoid grid PROJ needs is installed; otherwise :class:`InputError` (PROJ would silently set H = h).
* Meridian convergence and point scale of a map grid, from pyproj ``Proj.get_factors``: gamma > 0 when grid north
  lies east of true north (grid bearing = true azimuth - gamma).

Every function is vectorised: inputs broadcast together, and outputs have the broadcast shape (scalars in give
scalars / (3,) / (3, 3) out). Transformers are cached per CRS: creating one costs tens of milliseconds.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import pyproj
from pyproj.exceptions import CRSError, ProjError

from iso.errors import InputError

#: WGS84 semi-major axis (m) and flattening; CGCS2000 differs only in the 1e-11 of the flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: Second eccentricity squared, e'^2 = e^2 / (1 - e^2).
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)
#: The geodetic CRS of iso's own (lat, lon, h): WGS84 geographic 3D, ellipsoidal height.
GEODETIC_CRS = "EPSG:4979"

# Bowring iterations in geodetic_from_ecef: each one cubes the error; 4 reach rounding for |h| < 1e7 m.
_BOWRING_ITERATIONS = 4


def _finite(name: str, a) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numbers, got {a!r}") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} has non-finite values")
    return arr


def _latitude(lat_deg) -> np.ndarray:
    lat = _finite("latitude", lat_deg)
    if np.any(np.abs(lat) > 90.0):
        raise InputError(f"latitude must be in [-90, 90] degrees, got {lat[np.abs(lat) > 90.0].ravel()[0]!r}")
    return lat


def _points(name: str, xyz) -> np.ndarray:
    arr = _finite(name, xyz)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 3:
        raise InputError(f"{name} must have shape (3,) or (N, 3), got {arr.shape}")
    return arr


def _scalar_out(*arrays):
    if np.ndim(arrays[0]) == 0:
        return tuple(float(a) for a in arrays)
    return arrays


# ------------------------------------------------------------------------------------------ ellipsoid, ECEF
def ecef_from_geodetic(lat_deg, lon_deg, h_m) -> np.ndarray:
    """WGS84 geodetic (lat, lon in degrees, ellipsoidal h in m) -> ECEF (X, Y, Z) in m, shape (..., 3).

    ``X = (N+h) cos(lat) cos(lon)``, ``Y = (N+h) cos(lat) sin(lon)``, ``Z = (N (1-e^2) + h) sin(lat)``, with the
    prime-vertical radius ``N = a / sqrt(1 - e^2 sin^2(lat))``.
    """
    lat = np.radians(_latitude(lat_deg))
    lon = np.radians(_finite("longitude", lon_deg))
    h = _finite("height", h_m)
    lat, lon, h = np.broadcast_arrays(lat, lon, h)
    s, c = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
    return np.stack([(n + h) * c * np.cos(lon), (n + h) * c * np.sin(lon), (n * (1.0 - WGS84_E2) + h) * s], -1)


def geodetic_from_ecef(xyz_e):
    """ECEF (X, Y, Z) in m, shape (3,) or (N, 3) -> WGS84 (lat_deg, lon_deg, h_m); inverse of
    :func:`ecef_from_geodetic`.

    Bowring's iteration on the parametric latitude; the height ``h = p cos(lat) + Z sin(lat) - a sqrt(1 - e^2
    sin^2(lat))`` is well conditioned at every latitude, the poles included.
    """
    xyz = _points("ECEF coordinates", xyz_e)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    beta = np.arctan2(z, (1.0 - WGS84_F) * p)
    for _ in range(_BOWRING_ITERATIONS):
        lat = np.arctan2(z + WGS84_EP2 * WGS84_B * np.sin(beta) ** 3, p - WGS84_E2 * WGS84_A * np.cos(beta) ** 3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    s, c = np.sin(lat), np.cos(lat)
    h = p * c + z * s - WGS84_A * np.sqrt(1.0 - WGS84_E2 * s * s)
    return _scalar_out(np.degrees(lat), np.degrees(lon), h)


def R_n2e(lat_deg, lon_deg) -> np.ndarray:
    """``R_n^e``: NED at (lat, lon) to ECEF; columns N, E, D written in ECEF; shape (..., 3, 3)."""
    lat, lon = np.broadcast_arrays(np.radians(_latitude(lat_deg)), np.radians(_finite("longitude", lon_deg)))
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    zero = np.zeros_like(sp)
    return np.stack([np.stack([-sp * cl, -sl, -cp * cl], -1),
                     np.stack([-sp * sl, cl, -cp * sl], -1),
                     np.stack([cp, zero, -sp], -1)], -2)


def R_l2e(lat_deg, lon_deg) -> np.ndarray:
    """``R_l^e``: ENU at (lat, lon) to ECEF; columns E, N, U written in ECEF; shape (..., 3, 3)."""
    lat, lon = np.broadcast_arrays(np.radians(_latitude(lat_deg)), np.radians(_finite("longitude", lon_deg)))
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    zero = np.zeros_like(sp)
    return np.stack([np.stack([-sl, -sp * cl, cp * cl], -1),
                     np.stack([cl, -sp * sl, cp * sl], -1),
                     np.stack([zero, cp, sp], -1)], -2)


# ------------------------------------------------------------------------------------------------------ CRS
@functools.lru_cache(maxsize=64)
def _parse_text(text: str) -> pyproj.CRS:
    try:
        return pyproj.CRS.from_user_input(text)
    except (CRSError, ProjError, TypeError, ValueError) as err:
        raise InputError(f"unknown CRS {text!r}: {err}") from None


#: Relative tolerance (to 1 + |value|, in the CRS's units) of the round trip CRS -> WGS84 -> CRS of an input check
#: (:func:`geodetic_from_crs` ``round_trip``); PROJ's own round trip is ~1e-9 m.
ROUND_TRIP_RTOL = 1e-6


def parse_crs(crs) -> pyproj.CRS:
    """A CRS as anything pyproj accepts ("EPSG:32648", a WKT or PROJ string, an int, a ``pyproj.CRS``) ->
    ``pyproj.CRS``; :class:`InputError` if pyproj does not know it. Parsed texts are cached."""
    if isinstance(crs, pyproj.CRS):
        return crs
    if isinstance(crs, (int, np.integer)):
        crs = f"EPSG:{int(crs)}"
    if not isinstance(crs, str) or not crs.strip():
        raise InputError(f"a CRS must be a non-empty text such as 'EPSG:32648', got {crs!r}")
    return _parse_text(crs.strip())


@dataclass(frozen=True)
class _CrsInfo:
    """What iso needs of one CRS: its kind and the cached transformers (WGS84 3D -> the CRS, 3D)."""

    crs: pyproj.CRS
    kind: str                      # 'geographic' | 'projected' | 'geocentric' | 'compound'
    to_crs: pyproj.Transformer     # EPSG:4979 (lon, lat, h) -> the CRS (x, y, z), always_xy
    to_own_geodetic: pyproj.Transformer | None  # EPSG:4979 -> the CRS's own geodetic datum (projected only)
    proj: pyproj.Proj | None       # the map projection, for get_factors (projected only)
    grid_axes_en: bool             # projected: the two horizontal axes point east and north (any order)


def _missing_grids(source, target) -> list[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        group = pyproj.transformer.TransformerGroup(source, target, always_xy=True)
    return sorted({g.short_name for op in group.unavailable_operations for g in op.grids if not g.available})


@functools.lru_cache(maxsize=64)
def _info_from_text(text: str) -> _CrsInfo:
    crs = _parse_text(text)
    name = f"CRS {text!r}" if len(text) < 80 else f"CRS {crs.name!r}"
    if crs.is_vertical and not crs.is_compound:
        raise InputError(f"{name} is a vertical CRS only; positions need horizontal coordinates as well")
    if crs.is_compound or crs.is_vertical:
        kind, target = "compound", crs
    elif crs.is_geocentric:
        kind, target = "geocentric", crs
    elif crs.is_projected:
        kind, target = "projected", crs.to_3d()
    elif crs.is_geographic:
        kind, target = "geographic", crs.to_3d()
    else:
        raise InputError(f"{name} ({crs.type_name}) is not geographic, projected or geocentric; iso cannot use it")
    source = pyproj.CRS.from_user_input(GEODETIC_CRS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the missing-grid warning becomes the InputError below
        to_crs = pyproj.Transformer.from_crs(source, target, always_xy=True)
    if "ballpark vertical" in to_crs.description.lower():
        grids = ", ".join(_missing_grids(source, target)) or "a geoid model"
        raise InputError(f"{name} has gravity-related heights; converting them to ellipsoidal heights needs the "
                         f"geoid grid ({grids}), which is not installed in {pyproj.datadir.get_data_dir()}. "
                         f"Give ellipsoidal heights (a 2D or 3D CRS such as EPSG:4979) or install the grid")
    to_own, proj, axes_en = None, None, False
    if crs.is_projected:
        proj = pyproj.Proj(crs)
        own = crs.geodetic_crs.to_3d()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            to_own = pyproj.Transformer.from_crs(source, own, always_xy=True)
        axes_en = sorted(a.direction.lower() for a in crs.axis_info[:2]) == ["east", "north"]
    return _CrsInfo(crs, kind, to_crs, to_own, proj, axes_en)


def _info(crs) -> _CrsInfo:
    if isinstance(crs, pyproj.CRS):
        return _info_from_text(crs.srs or crs.to_wkt())
    parse_crs(crs)
    return _info_from_text(crs.strip() if isinstance(crs, str) else f"EPSG:{int(crs)}")


def _transform(info: _CrsInfo, transformer, a, b, c, direction: str):
    try:
        out = transformer.transform(a, b, c, direction=direction)
    except ProjError as err:
        raise InputError(f"pyproj could not convert coordinates of CRS {info.crs.name!r}: {err}") from None
    out = [np.asarray(o, dtype=float) for o in out]
    if not all(np.all(np.isfinite(o)) for o in out):
        raise InputError(f"coordinates outside the domain of CRS {info.crs.name!r} (pyproj returned inf)")
    return out


def geodetic_from_crs(crs, xyz, *, round_trip: bool = False):
    """Coordinates in ``crs`` (x=east/lon, y=north/lat, z=ellipsoidal h), shape (3,) or (N, 3) -> WGS84
    (lat_deg, lon_deg, h_m).

    ``round_trip``: also convert back and refuse (InputError) coordinates that do not come back to within
    :data:`ROUND_TRIP_RTOL` of themselves -- far outside a projection's domain PROJ folds them onto some other
    place (a UTM northing of 1e9 m gives a latitude of 1.8 degrees) instead of failing. For input checks.
    """
    info = _info(crs)
    xyz = _points(f"coordinates in {info.crs.name}", xyz)
    lon, lat, h = _transform(info, info.to_crs, xyz[..., 0], xyz[..., 1], xyz[..., 2], "INVERSE")
    if np.any(np.abs(lat) > 90.0):
        raise InputError(f"coordinates in {info.crs.name} give a latitude beyond +/-90 degrees (x, y swapped?)")
    if round_trip and info.kind in ("projected", "compound"):
        back = np.stack(_transform(info, info.to_crs, lon, lat, h, "FORWARD"), -1)
        off = np.abs(back - xyz) > ROUND_TRIP_RTOL * (1.0 + np.abs(xyz))
        if off.any():
            i = np.unravel_index(int(np.argmax(off.any(axis=-1).reshape(-1))), off.shape[:-1])
            raise InputError(f"coordinates {xyz[i].tolist()} lie outside the domain of CRS {info.crs.name!r} (PROJ "
                             f"maps them to lat {float(np.asarray(lat)[i]):.6g}, lon {float(np.asarray(lon)[i]):.6g}, "
                             f"which converts back to {back[i].tolist()})")
    return _scalar_out(lat, lon, h)


def crs_from_geodetic(crs, lat_deg, lon_deg, h_m) -> np.ndarray:
    """WGS84 (lat_deg, lon_deg, h_m) -> coordinates in ``crs``, shape (..., 3): (east/lon, north/lat, up)."""
    info = _info(crs)
    lat, lon, h = np.broadcast_arrays(_latitude(lat_deg), _finite("longitude", lon_deg), _finite("height", h_m))
    return np.stack(_transform(info, info.to_crs, lon, lat, h, "FORWARD"), -1)


def _grid_info(crs) -> _CrsInfo:
    info = _info(crs)
    if info.kind in ("geocentric", "compound") or (info.kind == "projected" and not info.grid_axes_en):
        axes = [a.direction for a in info.crs.axis_info]
        raise InputError(f"CRS {info.crs.name!r} ({info.kind}, axes {axes}) is not a map grid with east and north "
                         f"axes or a geographic CRS; iso has no grid rotation for it")
    return info


def _factors(info: _CrsInfo, lon_deg, lat_deg):
    lon, lat = np.broadcast_arrays(_finite("longitude", lon_deg), _latitude(lat_deg))
    # get_factors wants the CRS's own geodetic coordinates; the datum shift from WGS84 (if any) first.
    lon_own, lat_own, _ = _transform(info, info.to_own_geodetic, lon, lat, np.zeros_like(lon), "FORWARD")
    try:
        return info.proj.get_factors(lon_own, lat_own, errcheck=True)
    except ProjError as err:  # e.g. "Point outside of projection domain"
        raise InputError(f"pyproj has no scale factor or convergence of CRS {info.crs.name!r} there: {err}") from None


def meridian_convergence_deg(crs, lon_deg, lat_deg):
    """Meridian convergence gamma (degrees) of the map grid of ``crs`` at WGS84 (lon, lat); note the argument order.

    Gauss-Bomford / PROJ sign: gamma > 0 when grid north lies east of true north, so grid bearing = true azimuth
    - gamma and ``R_b^g = Rz(gamma) T R_b^n`` (CONVENTIONS.md §2c). Zero for a geographic CRS (its axes are east
    and north at the point).
    """
    info = _grid_info(crs)
    if info.kind == "geographic":
        out = np.zeros(np.broadcast(_finite("longitude", lon_deg), _latitude(lat_deg)).shape)
    else:
        out = np.asarray(_factors(info, lon_deg, lat_deg).meridian_convergence, dtype=float)
    return float(out) if out.ndim == 0 else out


def scale_factor(crs, lon_deg, lat_deg):
    """Point scale factor k of the map projection of ``crs`` at WGS84 (lon, lat): grid distance / ellipsoid
    distance along the meridian (PROJ ``meridional_scale``; equal to the parallel scale for a conformal grid such
    as UTM or Gauss-Krueger). A geographic CRS has no map scale: :class:`InputError`."""
    info = _grid_info(crs)
    if info.kind != "projected":
        raise InputError(f"CRS {info.crs.name!r} is {info.kind}: it has no map scale factor")
    out = np.asarray(_factors(info, lon_deg, lat_deg).meridional_scale, dtype=float)
    return float(out) if out.ndim == 0 else out


def _rz_deg(t_deg) -> np.ndarray:
    t = np.radians(np.asarray(t_deg, dtype=float))
    c, s = np.cos(t), np.sin(t)
    one, zero = np.ones_like(t), np.zeros_like(t)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def R_crs2enu(crs, lat_deg, lon_deg) -> np.ndarray:
    """The CRS's own local axes at WGS84 (lat, lon) -> ENU at that point; shape (..., 3, 3).

    Projected grid (E, N, Up): ``Rz(-gamma)``, the inverse of ``R_enu^g = Rz(gamma)`` (grid north is the
    direction at azimuth gamma). Geographic (east, north, up): identity. Geocentric: ``R_l^e(P)^T``.
    """
    info = _info(crs)
    if info.kind == "geocentric":
        return np.swapaxes(R_l2e(lat_deg, lon_deg), -1, -2)
    return _rz_deg(-np.asarray(meridian_convergence_deg(crs, lon_deg, lat_deg)))
