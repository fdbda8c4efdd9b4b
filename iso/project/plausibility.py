"""Plausibility of a project before any solving: files that are each valid but together cannot be right (issue 10).

The reader checks every file against FORMAT.md. What it cannot see is input that no real flight produces: surveyed
points in a valid but wrong CRS (the other UTM hemisphere, a neighbouring zone, x and y swapped), attitude angles
written in radians although every column says ``_deg``, GNSS heights in another datum than the GCPs'.
:func:`check_plausible` looks at the block as the GNSS/INS records and the a priori mount describe it, and at the
measured image rays; :func:`iso.project.reader.load_project` calls it last, so every command gets its errors, and
``iso validate`` prints its warnings.

Poses: ``R_c^l = R~_b^l M B0``, ``C = p~ + R~_b^l l0`` (:func:`apriori_poses`; the a priori mount of each camera,
``config.mount_of(c)`` where the configuration has it, else ``config.mount``). A measured ray is
``d = R_c^l ray_c(u, v)`` (:meth:`iso.geometry.camera.Camera.ray_l_from_pixel`, distortion undone). Checked, in this order
(thresholds: the module constants, in degrees and metres):

1. **Attitudes in radians** (:func:`check_attitude_unit`). Only when every angle, read as radians, is in range
   (|first| <= pi, |middle| <= pi/2, |last| <= 2 pi) and the two readings differ by :data:`SAME_READING_DEG` or
   more in some image. Decided by the data, never by the size of the numbers: with each reading, the share of
   surveyed measurements whose ray is more than :data:`SURVEYED_MISFIT_DEG` off the point, and of sampled tie
   points whose rays miss their least-squares intersection by more than :data:`TIE_MISFIT_DEG` (or meet behind
   a camera). If radians misfit clearly less (:data:`RADIANS_BETTER_BY`, :data:`RADIANS_MARGIN`), an InputError
   on images.csv. A level flight heading north reads alike both ways and is never flagged. With too few rays to
   decide, strips whose mean headings lie pi apart when read as radians give a warning.
2. **Surveyed points outside the footprints of the images that measure them** (:func:`check_points_near_images`):
   the angle between the optical axis and the direction to the point, less the camera's half diagonal field of
   view, beyond :data:`ANGLE_MARGIN_DEG` (a boresight unknown by several degrees, a drone INS off by 1-3 deg); the
   median over the point's measurements decides. The point is placed at its surveyed height in the ENU frame of
   the image (the footprint on the plane at the point's height) and, so that a wrong GNSS or point height does not
   pass for a far point, also at the flying height that the rays themselves give. A wrong zone, hemisphere or axis
   order puts points 100-10,000 km away, on the horizon (60-90 deg off a nadir axis). More than
   :data:`FAR_FRACTION_ERROR` of the measured points far: an InputError on points.csv with their median distance
   and, when one of the obvious readings of the file's own coordinates puts them inside the footprints (x and y
   swapped, the other hemisphere of the same UTM zone, the neighbouring zones, the UTM zone of the images, the
   images' and the output CRS), which one. A few far points: a warning naming them (probably mislabelled).
3. **GNSS offset against the surveyed points** (:func:`check_gnss_offset`). Every surveyed point is intersected
   from the rays of the images flown in one direction (same strip, heading quadrant and camera). A GNSS block
   offset t moves every camera and so every intersection by t; an attitude error w common to a camera's images
   (the a priori boresight's error, an INS bias) moves an intersection by ``(R_b^l w) x (X - C_mean)``, to first
   order, which changes sign with the flight direction and over the block. Both are fitted by robust least
   squares (Huber, a prior ``N(0, sigma_w^2)`` on w from the declared boresight and INS sigmas), with
   :data:`OFFSET_ITERATIONS` re-intersections so that second-order attitude effects (``H w^2 / 2``) go too. A
   height offset is reported beyond :data:`OFFSET_SE_FACTOR` standard errors and :data:`OFFSET_SIGMAS` declared
   GNSS sigmas (a block offset is in every image: it is compared with the per-image sigma); a horizontal one must
   also exceed what :data:`HORIZONTAL_ATTITUDE_DEG` of attitude explains at the flying height. Warnings only: the
   adjustment can estimate a GNSS shift.

Cost: one pass over the observation ids (a set membership test), then numpy on the surveyed points'
measurements and, for the radian test only, on the ties of :data:`TIE_SEED_IMAGES` groups of
:data:`TIE_NEIGHBOUR_IMAGES` neighbouring images: 0.1-0.3 s for 2,000 images and 400,000 observations.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iso.errors import InputError, NumericalError

#: Attitude and mount errors a measured ray may have before its point counts as far, on top of the camera's half
#: diagonal field of view (deg): a boresight known to several degrees, a drone INS to 1-3 deg.
ANGLE_MARGIN_DEG = 15.0
#: More than this fraction of the measured surveyed points far (and at least one): an error, not a warning.
FAR_FRACTION_ERROR = 0.5
#: An alternative CRS or axis order "fits" when at most this fraction of the points is still far with it.
FIT_FRACTION = 0.25
#: Radian test: a surveyed measurement misfits beyond this angle (deg); a tie point beyond this residual (deg).
SURVEYED_MISFIT_DEG = ANGLE_MARGIN_DEG
TIE_MISFIT_DEG = 3.0
#: Radians are reported when their misfit fraction is below this share of the degree reading's ...
RADIANS_BETTER_BY = 0.5
#: ... and at least this much lower (fraction of the tested rays and tie points).
RADIANS_MARGIN = 0.2
#: Rays and tie points needed to decide the unit by the data.
MIN_EVIDENCE = 8
#: The two readings differ by less than this in every image (deg): nothing to decide.
SAME_READING_DEG = 1.0
#: Heading heuristic without rays: strip mean headings that differ by pi within this (rad) when read as radians
#: (20 deg: strips flown both ways in a cross wind differ by 180 deg plus twice the crab angle).
OPPOSITE_STRIPS_TOL_RAD = 0.35
#: Tie sample for the radian test: groups of neighbouring images around evenly spaced seeds.
TIE_SEED_IMAGES = 6
TIE_NEIGHBOUR_IMAGES = 24
MAX_TIE_POINTS = 3000
#: GNSS offset: warn beyond this many declared GNSS sigmas (a block offset is in every image: it is compared with
#: the per-image sigma) ...
OFFSET_SIGMAS = 3.0
#: ... and this many of its own standard errors (4, not 3: over 240 simulated flights without an offset, the three
#: presets, seeds 1-40, calibration and production, the vertical offset over its standard error had an RMS of
#: 0.9-1.2 and reached 3.65; the fit is a first-order model of the attitude errors, and the errors it leaves are
#: not independent).
OFFSET_SE_FACTOR = 4.0
#: Horizontally, the offset must also exceed what this attitude error explains at the height above the points:
#: the horizontal components move with every attitude error the common term does not take (INS drift between
#: strips, a drone's INS), so only a large horizontal offset is reported.
HORIZONTAL_ATTITUDE_DEG = 1.0
#: Points intersected (in >= 2 images flown in the same direction) needed for the offset estimate.
MIN_OFFSET_POINTS = 4
#: Prior sigma of the attitude error common to a camera's images (deg), at least: the a priori boresight and the
#: INS sigmas the project declares, combined, but never below this (a boresight "known exactly" still has INS bias).
MIN_ATTITUDE_SIGMA_DEG = 1.0
#: Huber weights of the offset fit: threshold in robust sigmas, and iterations.
HUBER_K = 1.5
HUBER_ITERATIONS = 5
#: Re-intersections with the common attitude error found so far (its second-order effect on heights, H w^2 / 2,
#: is 1.5 m for a 2.2 deg error at 2 km).
OFFSET_ITERATIONS = 3
#: Robust sigma of normal residuals from their median absolute deviation.
MAD_TO_SIGMA = 1.4826


# ------------------------------------------------------------------------------------------------- geometry
def _mount(config, c: int):
    """The a priori mount of camera ``c``: ``config.mount_of(c)`` where the configuration has it."""
    mount_of = getattr(config, "mount_of", None)
    return mount_of(c) if callable(mount_of) else config.mount


def apriori_poses(block, R_b2l=None) -> tuple[np.ndarray, np.ndarray]:
    """(R_c2l (N, 3, 3), C_l (N, 3)) of every image from the GNSS/INS and the a priori mount of its camera:
    ``R_c^l = R_b^l M B0``, ``C = p + R_b^l l0``. ``R_b2l`` replaces ``images.R_b2l`` (another reading)."""
    from iso.geometry.rotations import boresight_from_paper_deg

    cfg, imgs = block.config, block.images
    R_b2l = imgs.R_b2l if R_b2l is None else R_b2l
    mounts = [_mount(cfg, c) for c in range(len(cfg.cameras))]
    MB = np.stack([m.R_c2b @ boresight_from_paper_deg(*m.boresight_deg) for m in mounts])
    lever = np.stack([np.asarray(m.lever_arm_m, dtype=float) for m in mounts])
    cam = imgs.camera
    return R_b2l @ MB[cam], imgs.position_l + np.einsum("nij,nj->ni", R_b2l, lever[cam])


def _rays_c(block, rows: np.ndarray) -> np.ndarray:
    """Unit rays (n, 3) in photogrammetric camera axes of observations ``rows`` (distortion undone; where the
    model cannot be inverted, the pixel without distortion: a degree-level check does not need more)."""
    obs, cams = block.observations, block.config.cameras
    img_cam = block.images.camera[obs.image_index[rows]]
    uv = obs.uv_px[rows]
    out = np.zeros((len(rows), 3))
    for c in np.unique(img_cam):
        sel = img_cam == c
        cam = cams[int(c)]
        try:
            out[sel] = cam.ray_l_from_pixel(np.eye(3), uv[sel])
        except NumericalError:
            xn = (uv[sel] - np.array([cam.cx_px, cam.cy_px])) / cam.focal_px
            d = np.column_stack([xn[:, 0], -xn[:, 1], -np.ones(len(xn))])
            out[sel] = d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (deg) between the rows of a and b (any lengths)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ni,ni->n", a, b)))


def _half_diagonal_fov_deg(block) -> np.ndarray:
    """Per camera: half the diagonal field of view (deg), distortion left out."""
    return np.array([np.degrees(np.arctan(np.hypot(c.width_px, c.height_px) / (2.0 * c.focal_px)))
                     for c in block.config.cameras])


@dataclass(frozen=True)
class _Measured:
    """The measurements of surveyed points: observation rows, their image, point row, rays in camera axes."""

    rows: np.ndarray
    image: np.ndarray
    point: np.ndarray
    ray_c: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)


def _surveyed_measurements(block) -> tuple[_Measured, np.ndarray]:
    """The measurements of surveyed points, and the mask of those observations among all."""
    obs, pts = block.observations, block.points
    row_of = {p: j for j, p in enumerate(pts.ids.tolist())}
    ids = obs.point_id.tolist()
    mask = np.fromiter(map(row_of.__contains__, ids), dtype=bool, count=len(ids))
    rows = np.flatnonzero(mask)
    point = np.array([row_of[ids[k]] for k in rows.tolist()], dtype=np.int64)
    return _Measured(rows, obs.image_index[rows], point, _rays_c(block, rows)), mask


def _misfit_deg(R_c2l, C_l, m: _Measured, xyz_l: np.ndarray) -> np.ndarray:
    """Per measurement: angle (deg) between the measured ray and the direction from the camera to the point."""
    d = np.einsum("nij,nj->ni", R_c2l[m.image], m.ray_c)
    return _angle_deg(d, xyz_l[m.point] - C_l[m.image])


def _toward_point_enu(block, R_c2l, C_l, m: _Measured, xyz_l: np.ndarray, h_point: np.ndarray):
    """Per measurement, in ENU at the image: (the direction from the camera to the point placed at its surveyed
    ellipsoidal height over the camera's horizon (n, 3, not unit), the optical axis (n, 3), the measured ray).

    Placing the point at its height keeps the footprint test of a far point honest: a point 9,000 km away lies
    45 deg below the horizon in 3D (through the Earth), within a wide camera's field of view; at its height it
    lies on the horizon, where no nadir or oblique camera looks.
    """
    imgs = block.images
    img = m.image
    R = block.frame.R_enu2l(imgs.lat_lon_h[img, 0], imgs.lat_lon_h[img, 1])  # ENU at the image -> l
    to_enu = np.swapaxes(R, -1, -2)
    v = np.einsum("nij,nj->ni", to_enu, xyz_l[m.point] - C_l[img])
    h_camera = imgs.lat_lon_h[img, 2] + np.einsum("nj,nj->n", to_enu[:, 2], C_l[img] - imgs.position_l[img])
    v[:, 2] = h_point[m.point] - h_camera
    axis = -np.einsum("nij,nj->ni", to_enu, R_c2l[img][:, :, 2])
    ray = np.einsum("nij,nj->ni", to_enu, np.einsum("nij,nj->ni", R_c2l[img], m.ray_c))
    return v, axis, ray


def _flying_height_m(block, R_c2l, C_l, m: _Measured) -> float | None:
    """The median height (m) of the cameras above the surveyed points their rays intersect at, or None when no
    point is seen twice. From the rays alone: a GNSS height offset moves the cameras and the intersections alike."""
    from iso.geometry.rays import triangulate_rays

    points, inv = np.unique(m.point, return_inverse=True)
    d = np.einsum("nij,nj->ni", R_c2l[m.image], m.ray_c)
    X, ok = triangulate_rays(C_l[m.image], d, inv, len(points))
    if not ok.any():
        return None
    centre_z = np.bincount(inv, weights=C_l[m.image, 2], minlength=len(points)) / np.bincount(inv)
    return float(np.median(centre_z[ok] - X[ok, 2]))


def _far_points(block, R_c2l, C_l, m: _Measured, xyz_l, h_point, half_fov, flying_height_m):
    """(points measured (P,), far (P,) bool): the footprint test of the module docstring. Per point, the median
    over its measurements of the angle between the optical axis and the point, less the half diagonal field of
    view, above :data:`ANGLE_MARGIN_DEG` both with the point at its height and ``flying_height_m`` below the camera
    (if known): a GNSS or point height wrong by more than the flying height (a datum error on a drone) must not
    pass for points far away (step 3 reports it)."""
    v, axis, _ = _toward_point_enu(block, R_c2l, C_l, m, xyz_l, h_point)
    fov = half_fov[block.images.camera[m.image]]
    excess = _angle_deg(axis, v) - fov
    if flying_height_m is not None:
        v[:, 2] = -abs(flying_height_m)
        excess = np.minimum(excess, _angle_deg(axis, v) - fov)
    points, inv = np.unique(m.point, return_inverse=True)
    order = np.argsort(inv, kind="stable")
    splits = np.split(excess[order], np.cumsum(np.bincount(inv))[:-1])
    med = np.array([np.median(e) for e in splits]) if len(points) else np.zeros(0)
    return points, med > ANGLE_MARGIN_DEG


def _offset_m(block, R_c2l, C_l, m: _Measured, xyz_l, h_point) -> np.ndarray:
    """Per measurement: horizontal distance (m) between the point and its measured ray at the point's height, or
    the distance to the camera where the ray does not descend to it."""
    v, _, ray = _toward_point_enu(block, R_c2l, C_l, m, xyz_l, h_point)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = v[:, 2] / ray[:, 2]
    hit = s[:, None] * ray
    horizontal = np.linalg.norm(hit[:, :2] - v[:, :2], axis=1)
    return np.where(np.isfinite(s) & (s > 0), horizontal, np.linalg.norm(xyz_l[m.point] - C_l[m.image], axis=1))


def _distance_text(m: float) -> str:
    if m >= 10_000:
        return f"{m / 1000:,.0f} km"
    if m >= 1000:
        return f"{m / 1000:.1f} km"
    return f"{m:.0f} m"


def _metres_text(m: float) -> str:
    return f"{m:.2f} m" if abs(m) < 1.0 else f"{m:.1f} m"


def _file(block, name: str) -> Path | str:
    return Path(block.source) / name if block.source else name


# ---------------------------------------------------------------------------------------------- tie sample
def _tie_sample(block, surveyed_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sample of tie measurements: (observation rows, their tie point index 0..T-1, rays in camera axes).

    The images nearest (3D) to :data:`TIE_SEED_IMAGES` seeds spread through the file, every tie point of theirs
    seen at least twice among them, at most :data:`MAX_TIE_POINTS`; only those rows' ids are hashed.
    """
    obs, imgs = block.observations, block.images
    n_img = len(imgs)
    if n_img <= TIE_SEED_IMAGES * TIE_NEIGHBOUR_IMAGES:
        chosen = np.ones(n_img, dtype=bool)
    else:
        chosen = np.zeros(n_img, dtype=bool)
        for seed in np.linspace(0, n_img - 1, TIE_SEED_IMAGES).round().astype(int):
            dist = np.linalg.norm(imgs.position_l - imgs.position_l[seed], axis=1)
            chosen[np.argpartition(dist, TIE_NEIGHBOUR_IMAGES)[:TIE_NEIGHBOUR_IMAGES]] = True
    rows = np.flatnonzero(chosen[obs.image_index] & ~surveyed_mask)
    ids = obs.point_id[rows].tolist()
    code_of = dict(zip(dict.fromkeys(ids), range(len(ids))))
    code = np.fromiter(map(code_of.__getitem__, ids), dtype=np.int64, count=len(ids))
    counts = np.bincount(code, minlength=len(code_of))
    keep_points = np.flatnonzero(counts >= 2)[:MAX_TIE_POINTS]
    new = np.full(len(code_of), -1, dtype=np.int64)
    new[keep_points] = np.arange(len(keep_points))
    sel = new[code] >= 0
    rows = rows[sel]
    return rows, new[code[sel]], _rays_c(block, rows)


def _tie_misfits(block, R_c2l, C_l, rows, point, ray_c) -> np.ndarray:
    """Per sampled tie point: misfit (True) when its rays do not intersect in front of every camera, or when a
    ray is more than :data:`TIE_MISFIT_DEG` off the least-squares intersection."""
    from iso.geometry.rays import triangulate_rays

    n = int(point.max()) + 1 if len(point) else 0
    img = block.observations.image_index[rows]
    d = np.einsum("nij,nj->ni", R_c2l[img], ray_c)
    X, ok = triangulate_rays(C_l[img], d, point, n)
    worst = np.zeros(n)
    np.maximum.at(worst, point, _angle_deg(d, X[point] - C_l[img]))
    return ~ok | (worst > TIE_MISFIT_DEG)


# --------------------------------------------------------------------------------------------- 1. radians
def _other_reading(block, angles_deg: np.ndarray) -> np.ndarray:
    """``R_b2l`` with the file's angles replaced by ``angles_deg``, through the reader's own chain: the part of
    ``R_b2l`` that does not depend on the angles (``R_n^l`` or ``R_crs^l``, and for opk/pok the nominal mount of
    the image's camera) is recovered as ``A = R_b2l M' R(angles)^T`` and kept."""
    from iso.geometry.rotations import rot_from_angles_deg

    cfg, imgs = block.config, block.images
    conv = cfg.gnss_ins.attitude
    if conv == "rph-ned":
        M = np.broadcast_to(np.eye(3), (len(imgs), 3, 3))
    else:
        M = np.stack([_mount(cfg, c).R_c2b for c in range(len(cfg.cameras))])[imgs.camera]
    a, b = imgs.angles_deg, angles_deg
    A = imgs.R_b2l @ M @ np.swapaxes(rot_from_angles_deg(conv, a[:, 0], a[:, 1], a[:, 2]), -1, -2)
    return A @ rot_from_angles_deg(conv, b[:, 0], b[:, 1], b[:, 2]) @ np.swapaxes(M, -1, -2)


def _misfit_fraction(block, R_b2l, measured: _Measured, ties) -> tuple[float, int]:
    """Share of misfitting surveyed measurements and sampled tie points under the reading ``R_b2l``, and their
    number."""
    R_c2l, C_l = apriori_poses(block, R_b2l)
    bad = [_misfit_deg(R_c2l, C_l, measured, block.points.xyz_l) > SURVEYED_MISFIT_DEG] if len(measured) else []
    if len(ties[0]):
        bad.append(_tie_misfits(block, R_c2l, C_l, *ties))
    flags = np.concatenate(bad) if bad else np.zeros(0, dtype=bool)
    return (float(flags.mean()) if len(flags) else float("nan")), len(flags)


def _opposite_strips_in_radians(block) -> tuple[str, str] | None:
    """Two strips whose mean last angle (heading, kappa) differs by pi when read as radians, or None."""
    strips = block.images.strip
    names = list(dict.fromkeys(strips.tolist()))
    if len(names) < 2:
        return None
    last = block.images.angles_deg[:, 2]
    mean = {s: np.angle(np.mean(np.exp(1j * last[strips == s]))) for s in names}
    for i, s in enumerate(names):
        for t in names[i + 1:]:
            diff = abs(np.angle(np.exp(1j * (mean[s] - mean[t]))))
            if abs(diff - np.pi) <= OPPOSITE_STRIPS_TOL_RAD:
                return s, t
    return None


def check_attitude_unit(block, measured: _Measured, surveyed_mask: np.ndarray) -> list[str]:
    """Step 1 of the module docstring: InputError on images.csv if the attitudes are radians; warnings."""
    from iso.project.reader import attitude_columns
    from iso.geometry.rotations import geodesic_angle_deg

    a = block.images.angles_deg
    if not np.all(np.abs(a) <= np.array([np.pi, np.pi / 2, 2 * np.pi])):
        return []
    R_rad = _other_reading(block, np.degrees(a))
    if np.max(geodesic_angle_deg(block.images.R_b2l, R_rad)) < SAME_READING_DEG:
        return []
    columns = ", ".join(attitude_columns(block.config))
    ties = _tie_sample(block, surveyed_mask)
    deg, n = _misfit_fraction(block, block.images.R_b2l, measured, ties)
    if n >= MIN_EVIDENCE:
        rad, _ = _misfit_fraction(block, R_rad, measured, ties)
        if rad < RADIANS_BETTER_BY * deg and deg - rad > RADIANS_MARGIN:
            raise InputError(
                f"the attitude columns {columns} look like radians, not degrees: read as degrees, "
                f"{100 * deg:.0f} % of {n} measured rays and tie points miss the images (beyond "
                f"{SURVEYED_MISFIT_DEG:g} deg / {TIE_MISFIT_DEG:g} deg); read as radians, {100 * rad:.0f} %. Convert "
                f"them to degrees (x 180/pi)", file=_file(block, "images.csv"))
        return []
    pair = _opposite_strips_in_radians(block)
    if pair is None:
        return []
    return [f"images.csv: the attitude columns {columns} may be radians: every angle is within the radian ranges "
            f"and strips {pair[0]} and {pair[1]} head pi apart if they are (a few degrees apart as degrees); there "
            f"are too few measurements to decide"]


# -------------------------------------------------------------------------------------- 2. points and images
def _alternatives(block) -> list[tuple[str, str, bool]]:
    """Obvious other readings of points.csv: (how to say it, CRS, x and y swapped)."""
    from iso.geometry.geodesy import parse_crs

    cfg, frame = block.config, block.frame
    declared = cfg.points_crs
    out = [("with x and y swapped" + (" (x is the longitude)" if parse_crs(declared).is_geographic else ""),
            declared, True)]
    crs = []
    code = parse_crs(declared).to_epsg() or 0
    if 32601 <= code <= 32660 or 32701 <= code <= 32760:  # WGS 84 / UTM: hemisphere and neighbouring zones
        zone, base = code % 100, code - code % 100
        crs += [f"EPSG:{(32700 if base == 32600 else 32600) + zone}"]
        crs += [f"EPSG:{base + (zone + k - 1) % 60 + 1}" for k in (-1, 1)]
    elif parse_crs(declared).utm_zone and code:  # another datum's UTM family with consecutive codes
        crs += [f"EPSG:{code + k}" for k in (-1, 1)]
    zone = int((frame.lon0_deg + 180.0) // 6.0) % 60 + 1
    crs.append(f"EPSG:{(32600 if frame.lat0_deg >= 0 else 32700) + zone}")  # the UTM zone of the images
    crs += [c for c in (cfg.gnss_ins.position_crs, cfg.output_crs) if c]
    seen = {declared}
    for c in crs:
        if c not in seen:
            seen.add(c)
            out.append((f"with {c} instead of {declared}", c, False))
    return out


def _local_of(block, crs: str, swap: bool, rows: np.ndarray):
    """Points ``rows`` of points.csv read in ``crs`` (x and y swapped if asked): (local xyz, ellipsoidal h), or
    None if pyproj cannot convert them."""
    from iso.geometry.geodesy import geodetic_from_crs

    xyz = block.points.xyz_crs[rows]
    if swap:
        xyz = xyz[:, [1, 0, 2]]
    try:
        lat, lon, h = geodetic_from_crs(crs, xyz)
        X = block.frame.local_from_geodetic(lat, lon, h).reshape(-1, 3)
    except InputError:
        return None
    return (X, np.reshape(h, -1)) if np.all(np.isfinite(X)) else None


def check_points_near_images(block, measured: _Measured) -> tuple[list[str], np.ndarray]:
    """Step 2 of the module docstring: InputError on points.csv if most measured points are far from their
    images; otherwise warnings, and the rows of points.csv that are far (left out of step 3)."""
    if len(measured) == 0:
        return [], np.zeros(0, dtype=np.int64)
    R_c2l, C_l = apriori_poses(block)
    half_fov = _half_diagonal_fov_deg(block)
    pts = block.points
    h_point = np.reshape(block.frame.geodetic_from_local(pts.xyz_l)[2], -1)
    flying = _flying_height_m(block, R_c2l, C_l, measured)
    points, far = _far_points(block, R_c2l, C_l, measured, pts.xyz_l, h_point, half_fov, flying)
    n, n_far = len(points), int(far.sum())
    if n_far == 0:
        return [], np.zeros(0, dtype=np.int64)
    far_rows = points[far]
    if n_far <= FAR_FRACTION_ERROR * n:
        offset = _offset_m(block, R_c2l, C_l, measured, pts.xyz_l, h_point)
        named = [f"{pts.ids[j]} ({pts.role[j]}, ~{_distance_text(float(np.median(offset[measured.point == j])))} "
                 f"from its measured rays)" for j in far_rows[:5]]
        more = f", ... ({n_far - 5} more)" if n_far > 5 else ""
        return [f"points.csv: {n_far} of {n} measured surveyed points lie far outside the images that measure "
                f"them: {', '.join(named)}{more}; mislabelled in observations.csv, or wrong coordinates?"], far_rows
    distance = [float(np.min(np.linalg.norm(pts.xyz_l[j] - C_l[measured.image[measured.point == j]], axis=1)))
                for j in far_rows]
    fit = None
    for text, crs, swap in _alternatives(block):
        other = _local_of(block, crs, swap, points)
        if other is None:
            continue
        xyz_l, h = np.array(pts.xyz_l), np.array(h_point)
        xyz_l[points], h[points] = other
        n_still = int(_far_points(block, R_c2l, C_l, measured, xyz_l, h, half_fov, flying)[1].sum())
        if n_still <= FIT_FRACTION * n and (fit is None or n_still < fit[1]):
            fit = (text, n_still)
    hint = (f"{fit[0]} they fall inside the footprints" if fit is not None else
            "no obvious alternative (x and y swapped, another UTM zone or hemisphere) fits either: check [points].crs, "
            "the order of x and y, the point ids in observations.csv and [mount].nominal")
    raise InputError(f"{n_far} of the {n} measured surveyed points lie ~{_distance_text(float(np.median(distance)))} "
                     f"from the images that measure them, outside their footprints ([points].crs = "
                     f"{block.config.points_crs}); {hint}", file=_file(block, "points.csv"))


# ----------------------------------------------------------------------------------------- 3. GNSS offset
def _direction_class(block) -> np.ndarray:
    """Per image: a class of images flown in the same direction with the same camera: strip, heading quadrant
    about the strip's mean heading, camera."""
    imgs = block.images
    forward = imgs.R_b2l[:, :, 0]
    heading = np.arctan2(forward[:, 0], forward[:, 1])
    names = imgs.strip.tolist()
    index = {s: i for i, s in enumerate(dict.fromkeys(names))}
    code = np.fromiter(map(index.__getitem__, names), dtype=np.int64, count=len(names))
    ref = np.angle(np.bincount(code, weights=np.cos(heading)) + 1j * np.bincount(code, weights=np.sin(heading)))
    quadrant = np.round(np.angle(np.exp(1j * (heading - ref[code]))) / (np.pi / 2)).astype(np.int64) % 4
    n_cam = len(block.config.cameras)
    return (code * 4 + quadrant) * n_cam + imgs.camera


def _fit_offset(e, r, R_g, cam, n_cam: int, sigma_w: float, w_prior: np.ndarray):
    """Robust least squares of ``e_g = t + (R_g w_c) x r_g`` over groups g -> (t (3,), its standard error (3,),
    w (n_cam, 3)).

    ``e`` (G, 3): intersected minus surveyed; ``r`` (G, 3): intersected point minus the group's mean camera centre
    (the rays turn about the cameras, whatever the GNSS heights);
    ``R_g`` (G, 3, 3): the group's body-to-local rotation; ``cam`` (G,): its camera. ``w_c`` (body axes, rad) is
    the attitude error common to camera c's images (a priori boresight error, INS bias), with the prior
    ``w_prior[c] + w_c ~ N(0, sigma_w^2)`` (``w_prior``: the error already removed); t is the GNSS offset. Huber
    weights (:data:`HUBER_K`) per coordinate, scaled by the MAD of that coordinate's residuals; the standard error
    from the weighted normal matrix. (Weighting each intersection by its ray geometry made the standard error
    smaller than the scatter over simulated flights: the errors that remain are not the pixels'.)
    """
    from iso.geometry.rotations import skew

    G, p = len(e), 3 + 3 * n_cam
    A = np.zeros((G, 3, p))
    A[:, :, :3] = np.eye(3)
    rotation = -skew(r) @ R_g  # (R w) x r = -[r]x R w
    for c in range(n_cam):
        A[cam == c, :, 3 + 3 * c:6 + 3 * c] = rotation[cam == c]
    A, b = A.reshape(3 * G, p), e.reshape(-1)
    prior = np.zeros((3 * n_cam, p))
    prior[:, 3:] = np.eye(3 * n_cam) / sigma_w
    prior_b = -w_prior.reshape(-1) / sigma_w
    w, scale = np.ones(3 * G), np.ones(3)
    for _ in range(HUBER_ITERATIONS + 1):
        sw = np.sqrt(w) / np.tile(scale, G)
        N = np.vstack([A * sw[:, None], prior])
        x = np.linalg.lstsq(N, np.concatenate([b * sw, prior_b]), rcond=None)[0]
        res = (b - A @ x).reshape(G, 3)
        scale = np.maximum(MAD_TO_SIGMA * np.median(np.abs(res), axis=0), 1e-6)
        w = np.minimum(1.0, HUBER_K * scale / np.maximum(np.abs(res), 1e-12)).reshape(-1)
    cov = np.linalg.pinv(N.T @ N)
    return x[:3], np.sqrt(np.diag(cov)[:3]), x[3:].reshape(n_cam, 3)


def check_gnss_offset(block, measured: _Measured, far_rows: np.ndarray) -> list[str]:
    """Step 3 of the module docstring: warnings when the GNSS positions are offset from the surveyed points."""
    from iso.geometry.rays import triangulate_rays
    from iso.geometry.rotations import exp_so3

    keep = ~np.isin(measured.point, far_rows)
    if not keep.any():
        return []
    imgs, gi, mount, n_cam = block.images, block.config.gnss_ins, block.config.mount, len(block.config.cameras)
    img, point, ray_c = measured.image[keep], measured.point[keep], measured.ray_c[keep]
    direction = _direction_class(block)
    n_class = int(direction.max()) + 1
    groups, group = np.unique(point * n_class + direction[img], return_inverse=True)
    count = np.bincount(group, minlength=len(groups))
    group_point = groups // n_class
    first = np.full(len(groups), -1, dtype=np.int64)
    first[group[::-1]] = img[::-1]  # one image of each group (they share a direction and a camera)
    sigma_w = np.radians(max(float(np.hypot(mount.boresight_sigma_deg, np.max(gi.attitude_sigma_deg))),
                             MIN_ATTITUDE_SIGMA_DEG))
    omega = np.zeros((n_cam, 3))  # the common attitude error removed so far (body axes, rad)
    for _ in range(OFFSET_ITERATIONS):
        R_b2l = imgs.R_b2l @ exp_so3(-omega)[imgs.camera]
        R_c2l, C_l = apriori_poses(block, R_b2l)
        d = np.einsum("nij,nj->ni", R_c2l[img], ray_c)
        X, ok = triangulate_rays(C_l[img], d, group, len(groups))
        ok &= count >= 2
        if len(np.unique(group_point[ok])) < MIN_OFFSET_POINTS:
            return []
        centre = np.stack([np.bincount(group, weights=C_l[img][:, k], minlength=len(groups)) for k in range(3)],
                          -1) / count[:, None]
        X_true = block.points.xyz_l[group_point[ok]]
        offset, se, step = _fit_offset(X[ok] - X_true, X[ok] - centre[ok], R_b2l[first[ok]],
                                       imgs.camera[first[ok]], n_cam, sigma_w, omega)
        omega = omega + step
    points = np.unique(group_point[ok])
    n = len(points)
    used = ok[group]
    sigma = np.median(imgs.sigma_position_m[np.unique(img[used])], axis=0)
    roles = sorted(set(block.points.role[points].tolist()))
    what = {("gcp",): "GCPs", ("check",): "check points"}.get(tuple(roles), "GCPs and check points")
    source = f"from {n} {what} intersected from the GNSS/INS poses"
    advice = "consider estimating it: iso adjust --gnss-shift block (iso calibrate --method iso --iso-gnss-shift block)"
    out = []
    up, se_up = float(offset[2]), float(se[2])
    if abs(up) > max(OFFSET_SE_FACTOR * se_up, OFFSET_SIGMAS * float(sigma[2])):
        out.append(f"GNSS heights are ~{_metres_text(abs(up))} {'above' if up > 0 else 'below'} the {what} "
                   f"({source}, +/-{_metres_text(se_up)}; images.csv declares a GNSS height sigma of "
                   f"{float(sigma[2]):g} m): a datum (geoid) or antenna-height offset? {advice}")
    east, north = float(offset[0]), float(offset[1])
    horizontal, se_h = float(np.hypot(east, north)), float(np.hypot(se[0], se[1]))
    height = float(np.median(C_l[img[used], 2] - block.points.xyz_l[point[used], 2]))
    explained = abs(height) * np.tan(np.radians(HORIZONTAL_ATTITUDE_DEG))
    if horizontal > max(OFFSET_SE_FACTOR * se_h, OFFSET_SIGMAS * float(np.hypot(sigma[0], sigma[1])), explained):
        out.append(f"GNSS positions are ~{_metres_text(abs(east))} {'east' if east > 0 else 'west'} and "
                   f"~{_metres_text(abs(north))} {'north' if north > 0 else 'south'} of the {what} ({source}, "
                   f"+/-{_metres_text(se_h)}; more than the {_metres_text(explained)} an attitude error of "
                   f"{HORIZONTAL_ATTITUDE_DEG:g} deg explains at {abs(height):.0f} m above them): a datum offset? "
                   f"{advice}")
    return out


# ---------------------------------------------------------------------------------------------- all of it
def check_plausible(block) -> list[str]:
    """Check ``block`` (:class:`iso.project.block.Block`) for input that cannot be right (module docstring).

    Raises :class:`InputError` (naming the file) for what cannot be right: attitudes in radians, most surveyed
    points far from the images that measure them. Returns warnings (sentences) for what is probably wrong: a few
    far points, a GNSS offset against the surveyed points, radian-like headings that the data cannot decide.
    """
    measured, surveyed_mask = _surveyed_measurements(block)
    warnings = check_attitude_unit(block, measured, surveyed_mask)
    more, far_rows = check_points_near_images(block, measured)
    return warnings + more + check_gnss_offset(block, measured, far_rows)
