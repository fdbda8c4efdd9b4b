"""Read a project folder (FORMAT.md) into a :class:`iso.project.block.Block` in the local frame.

What is checked, beyond the CSV rules of :mod:`iso.project.csvtable` and the schema of
:mod:`iso.project.tomlconfig` (each an :class:`InputError` naming the file, the physical line and the column):

images.csv
    columns ``image,time_s,strip,x,y,z`` and the attitude columns of ``[gnss_ins].attitude``; optional ``camera``
    (required with ``[[cameras]]``), ``exposure``, ``sigma_x_m,sigma_y_m,sigma_z_m`` and
    ``sigma_<attitude column>``. At least one image. Unique ``image``; known ``camera`` names; ``time_s`` strictly
    increasing in file order within each strip, per camera; angle ranges: the first angle of the sequence (roll;
    omega for opk; phi for pok) in [-180, 180], the middle one (pitch; phi for opk; omega for pok) in [-90, 90],
    the last (heading, kappa) in [-360, 360].
exposures
    the images of one exposure share one GNSS/INS record. With an ``exposure`` column (a text id), the rows with
    the same id are one exposure; without it, with several cameras, rows of different cameras with the same
    ``time_s`` are one (:func:`exposures_from_times`); with one camera, every row is its own. The images of one
    exposure must have the same ``time_s`` and ``strip``, positions within :data:`EXPOSURE_POSITION_ATOL_M` (in
    the local frame) and body attitudes within :data:`EXPOSURE_ATTITUDE_ATOL_DEG` (rph-ned) or, for opk/pok,
    whose camera attitudes each give the body through its own camera's mount, within
    :data:`EXPOSURE_BODY_ATOL_DEG`; a camera appears at most once per exposure. Exposures are numbered in order
    of first appearance (``Images.exposure``).
points.csv
    ``point,role,x,y,z``, optional ``sigma_x_m,sigma_y_m,sigma_z_m`` (default 0.02, 0.02, 0.03 m). Unique
    ``point``; ``role`` is ``gcp`` or ``check``. The file may hold no rows.
observations.csv
    ``image,point,col_px,row_px``, optional ``sigma_px`` (default ``[observations].sigma_px``). ``image`` must be
    in images.csv; one observation per (image, point); the pixel inside the image of that image's camera,
    ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``.
everywhere
    numbers finite; standard deviations > 0 and at least :data:`iso.project.csvtable.MIN_SIGMA` (an empty
    optional σ takes the default); for a geographic CRS
    longitude (x) in [-180, 180] and latitude (y) in [-90, 90]; coordinates pyproj cannot convert are reported at
    their row; ellipsoidal heights (converted) in :data:`HEIGHT_RANGE_M`.

The local frame is ``[frame].origin`` or, for "auto", :meth:`LocalFrame.auto` of the image positions. For
``rph-ned`` ``R_b^l = R_n^l(P) R_b^n(roll, pitch, heading)``; for ``opk``/``pok`` the angles give the camera in the
local axes of ``position_crs`` at the image, ``R_c^l = R_crs^l R_c^crs``, and ``R_b^l = R_c^l M_c^T`` (M_c: the
nominal mount of the row's camera, ``config.mount_of(camera)``). Input files are opened read-only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iso.project.block import POINT_ROLES, Block, Images, Observations, Points, ProjectConfig
from iso.errors import InputError
from iso.project.csvtable import CsvTable, read_csv_table
from iso.project.tomlconfig import read_project_toml

#: Default survey σ of points.csv (east, north, up), metres (FORMAT.md).
DEFAULT_POINT_SIGMA_M = (0.02, 0.02, 0.03)
#: Allowed ranges of the three attitude angles in file order, degrees (first, middle, last of the sequence).
ANGLE_RANGES_DEG = ((-180.0, 180.0), (-90.0, 90.0), (-360.0, 360.0))

XYZ = ("x", "y", "z")
#: Ellipsoidal heights an image or a surveyed point may have, m: from below the deepest ocean trench (-11 km) to
#: the edge of space (100 km). Outside, z is in another unit or column (or a CRS is wrong), not a height.
HEIGHT_RANGE_M = (-12_000.0, 100_000.0)
SIGMA_XYZ = ("sigma_x_m", "sigma_y_m", "sigma_z_m")
#: The images of one exposure: GNSS/INS positions (local frame, m) and attitudes (geodesic angle of the body
#: rotations, deg) may differ by the rounding of the file, no more. For opk/pok each row's body attitude is its
#: camera attitude through its own camera's mount, so angles rounded in the file add up: a looser bound.
EXPOSURE_POSITION_ATOL_M = 1e-4
EXPOSURE_ATTITUDE_ATOL_DEG = 1e-6
EXPOSURE_BODY_ATOL_DEG = 1e-5


def attitude_columns(config: ProjectConfig) -> tuple[str, str, str]:
    from iso.geometry.rotations import CONVENTION_COLUMNS

    return CONVENTION_COLUMNS[config.gnss_ins.attitude]


def _xyz(table: CsvTable, default_sigma=None):
    xyz = np.column_stack([table.floats(c) for c in XYZ]) if len(table) else np.zeros((0, 3))
    if default_sigma is None:
        return xyz
    sigma = np.column_stack([table.floats(c, default=d) for c, d in zip(SIGMA_XYZ, default_sigma)])
    for j, c in enumerate(SIGMA_XYZ):
        table.check_positive(c, sigma[:, j])
    return xyz, sigma.reshape(-1, 3)


def geodetic_rows(table: CsvTable, crs: str, xyz: np.ndarray):
    """Coordinates of the rows of ``table`` in ``crs`` -> WGS84 (lat, lon, h), errors at the first bad row (for a
    geographic CRS, longitude in [-180, 180] and latitude in [-90, 90]; then what pyproj cannot convert or does not
    convert back to itself (far outside a projection's domain); then heights in :data:`HEIGHT_RANGE_M`)."""
    from iso.geometry.geodesy import geodetic_from_crs, parse_crs

    if parse_crs(crs).is_geographic:
        table.check_range("x", xyz[:, 0], -180.0, 180.0, "longitude")
        table.check_range("y", xyz[:, 1], -90.0, 90.0, "latitude")
    if len(xyz) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    try:
        lat, lon, h = geodetic_from_crs(crs, xyz.reshape(-1, 3), round_trip=True)
    except InputError as err:
        lo, hi = 0, len(xyz)  # the first row whose prefix fails: bisection on prefixes
        while hi - lo > 1:
            mid = (lo + hi) // 2
            try:
                geodetic_from_crs(crs, xyz[lo:mid], round_trip=True)
                lo = mid
            except InputError:
                hi = mid
        raise table.error(f"cannot convert x, y, z from {crs}: {err.message}", row=lo, column="x") from None
    lo, hi = HEIGHT_RANGE_M
    bad = ~((np.atleast_1d(h) >= lo) & (np.atleast_1d(h) <= hi))
    if bad.any():
        i = int(np.argmax(bad))
        raise table.error(f"x, y, z in {crs} give the ellipsoidal height {float(np.atleast_1d(h)[i]):.6g} m, outside "
                          f"[{lo:g}, {hi:g}] m: is z in another unit or column, or the CRS wrong?", row=i, column="z")
    return lat, lon, h


def _strictly_increasing_within(table: CsvTable, group: np.ndarray, values: np.ndarray, column: str, camera=None):
    codes: dict = {}
    keys = group.tolist() if camera is None else list(zip(group.tolist(), camera.tolist()))
    code = np.array([codes.setdefault(g, len(codes)) for g in keys], dtype=np.int64)
    order = np.lexsort((np.arange(len(values)), code))
    same = code[order][1:] == code[order][:-1]
    bad = same & ~(values[order][1:] > values[order][:-1])
    if bad.any():
        rows, prev = order[1:][bad], order[:-1][bad]
        k = int(np.argmin(rows))
        per_camera = "" if camera is None or len(set(camera.tolist())) == 1 else " and camera"
        raise table.error(f"{column} {float(values[rows[k]])!r} is not after {float(values[prev[k]])!r} on line "
                          f"{int(table.lines[prev[k]])} (strip {group[rows[k]]!r}); times must increase within a "
                          f"strip{per_camera}", row=int(rows[k]), column=column)


def exposures_from_times(time_s: np.ndarray, camera: np.ndarray, n_cameras: int) -> np.ndarray:
    """The exposures of images.csv without an ``exposure`` column: with several cameras, the rows with the same
    ``time_s`` are one exposure; with one camera, every row is its own. Numbered in order of first appearance."""
    n = len(time_s)
    if n_cameras <= 1:
        return np.arange(n, dtype=np.int64)
    return _first_appearance(np.asarray(time_s, dtype=float))


def _first_appearance(keys: np.ndarray) -> np.ndarray:
    """Group numbers of ``keys`` (N,), 0, 1, ... in order of first appearance."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.int64)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.reshape(-1)]


def _read_images(folder: Path, config: ProjectConfig, several_cameras: bool):
    angle_cols = attitude_columns(config)
    required = ("image", "time_s", "strip") + XYZ + angle_cols + (("camera",) if several_cameras else ())
    optional = (() if several_cameras else ("camera",)) + ("exposure",) + SIGMA_XYZ + tuple(
        f"sigma_{c}" for c in angle_cols)
    table = read_csv_table(folder / "images.csv", required, optional)
    if len(table) == 0:
        raise table.error("no images: the file has a header but no rows")
    ids = table.text("image")
    table.check_unique("image", ids, "image id")
    strip = table.text("strip")
    time_s = table.floats("time_s")
    if table.has("camera"):
        names = table.text("camera")
        index_of = {c.name: i for i, c in enumerate(config.cameras)}
        camera = np.array([index_of.get(n, -1) for n in names.tolist()], dtype=np.int64)
        if (camera < 0).any():
            i = int(np.argmax(camera < 0))
            raise table.error(f"unknown camera {names[i]!r}; project.toml has {list(index_of)}", row=i,
                              column="camera")
    else:
        camera = np.zeros(len(table), dtype=np.int64)
    if table.has("exposure"):
        exposure = _first_appearance(table.text("exposure"))
    else:
        exposure = exposures_from_times(time_s, camera, len(config.cameras))
    _check_one_image_per_camera(table, config, ids, camera, exposure)
    _strictly_increasing_within(table, strip, time_s, "time_s", camera)
    xyz, sigma_position = _xyz(table, config.gnss_ins.position_sigma_m)
    angles = np.column_stack([table.floats(c) for c in angle_cols])
    for j, (c, (lo, hi)) in enumerate(zip(angle_cols, ANGLE_RANGES_DEG)):
        table.check_range(c, angles[:, j], lo, hi, "angle")
    sigma_attitude = np.column_stack([table.floats(f"sigma_{c}", default=d)
                                      for c, d in zip(angle_cols, config.gnss_ins.attitude_sigma_deg)])
    for j, c in enumerate(angle_cols):
        table.check_positive(f"sigma_{c}", sigma_attitude[:, j])
    lat, lon, h = geodetic_rows(table, config.gnss_ins.position_crs, xyz)
    return table, dict(ids=ids, time_s=time_s, strip=strip, camera=camera, exposure=exposure, xyz=xyz, lat=lat,
                       lon=lon, h=h, angles_deg=angles, sigma_position_m=sigma_position,
                       sigma_attitude_deg=sigma_attitude)


def _local_frame(config: ProjectConfig, im: dict):
    from iso.geometry.frames import LocalFrame

    if config.origin == "auto":
        return LocalFrame.auto(im["lat"], im["lon"], im["h"])
    return LocalFrame(*config.origin)


def _body_rotations(config: ProjectConfig, frame, im: dict) -> np.ndarray:
    from iso.geometry.rotations import rot_from_angles_deg, rot_from_rph_deg

    a = im["angles_deg"]
    if config.gnss_ins.attitude == "rph-ned":
        return frame.R_n2l(im["lat"], im["lon"]) @ rot_from_rph_deg(a[:, 0], a[:, 1], a[:, 2])
    R_c2crs = rot_from_angles_deg(config.gnss_ins.attitude, a[:, 0], a[:, 1], a[:, 2])
    R_c2l = frame.R_crs2l(config.gnss_ins.position_crs, im["xyz"]) @ R_c2crs
    M = np.stack([m.R_c2b for m in config.mounts])[im["camera"]]  # each row through its own camera's mount
    return R_c2l @ np.swapaxes(M, -1, -2)


def _exposure_source(table: CsvTable) -> str:
    return "the exposure column" if table.has("exposure") else "their time_s (no exposure column)"


def _check_one_image_per_camera(table: CsvTable, config: ProjectConfig, ids, camera, exposure) -> None:
    """A camera takes one image per exposure: error at the second image of a camera in one exposure."""
    n = len(exposure)
    order = np.lexsort((np.arange(n), camera, exposure))
    twice = (exposure[order][1:] == exposure[order][:-1]) & (camera[order][1:] == camera[order][:-1])
    if not twice.any():
        return
    rows, firsts = order[1:][twice], order[:-1][twice]
    k = int(np.argmin(rows))
    i, r = int(rows[k]), int(firsts[k])
    raise table.error(f"camera {config.cameras[camera[i]].name!r} appears twice in one exposure (image {ids[r]!r} "
                      f"on line {int(table.lines[r])} and {ids[i]!r}, one exposure by {_exposure_source(table)}); a "
                      f"camera takes one image per exposure", row=i,
                      column="camera" if table.has("camera") else "exposure")


def _check_exposures(table: CsvTable, config: ProjectConfig, im: dict, position_l: np.ndarray,
                     R_b2l: np.ndarray) -> None:
    """The images of one exposure are one GNSS/INS record (module docstring): error at the first row that is not.
    (One image per camera and exposure is checked before, by :func:`_check_one_image_per_camera`.)"""
    from iso.geometry.rotations import geodesic_angle_deg

    exposure = im["exposure"]
    n = len(exposure)
    _, first = np.unique(exposure, return_index=True)
    ref = first[exposure]
    several = np.flatnonzero(ref != np.arange(n))
    if len(several) == 0:
        return
    source = _exposure_source(table)

    def fail(i: int, column: str, what: str):
        r = int(ref[i])
        raise table.error(f"image {im['ids'][i]!r} is in one exposure with image {im['ids'][r]!r} (line "
                          f"{int(table.lines[r])}, by {source}) but {what}", row=i, column=column)

    for column in ("time_s", "strip"):
        values = im[column]
        bad = several[values[several] != values[ref[several]]]
        if len(bad):
            i = int(bad[0])
            fail(i, column, f"has {column} {values[i]!r}, not {values[ref[i]]!r}; the images of one exposure share "
                            f"{column}")
    d = np.linalg.norm(position_l[several] - position_l[ref[several]], axis=1)
    bad = several[d > EXPOSURE_POSITION_ATOL_M]
    if len(bad):
        i, k = int(bad[0]), int(np.argmax(d > EXPOSURE_POSITION_ATOL_M))
        column = next((c for j, c in enumerate(XYZ) if im["xyz"][i, j] != im["xyz"][ref[i], j]), "x")
        fail(i, column, f"its position is {d[k]:.6g} m away (more than {EXPOSURE_POSITION_ATOL_M:g} m); the images "
                        f"of one exposure share one GNSS/INS position")
    angle = geodesic_angle_deg(R_b2l[several], R_b2l[ref[several]])
    body = config.gnss_ins.attitude != "rph-ned"
    atol = EXPOSURE_BODY_ATOL_DEG if body else EXPOSURE_ATTITUDE_ATOL_DEG
    bad = several[angle > atol]
    if len(bad):
        i, k = int(bad[0]), int(np.argmax(angle > atol))
        cols = attitude_columns(config)
        if body:
            fail(i, cols[0], f"the body attitudes of the two (each camera attitude through its own camera's "
                             f"[cameras.mount] nominal) differ by {angle[k]:.6g} deg (more than {atol:g}); either the "
                             f"mounts in project.toml or the attitudes in the file are wrong")
        column = next((c for j, c in enumerate(cols) if im["angles_deg"][i, j] != im["angles_deg"][ref[i], j]),
                      cols[0])
        fail(i, column, f"its attitude differs by {angle[k]:.6g} deg (more than {atol:g}); the images of one "
                        f"exposure share one INS attitude")


def _read_points(folder: Path, config: ProjectConfig, frame) -> tuple[CsvTable, Points]:
    table = read_csv_table(folder / "points.csv", ("point", "role") + XYZ, SIGMA_XYZ)
    ids = table.text("point")
    table.check_unique("point", ids, "point id")
    role = table.text("role")
    bad = np.array([r not in POINT_ROLES for r in role.tolist()], dtype=bool)
    if bad.any():
        i = int(np.argmax(bad))
        raise table.error(f"role {role[i]!r} is not one of {', '.join(POINT_ROLES)}", row=i, column="role")
    xyz, sigma = _xyz(table, DEFAULT_POINT_SIGMA_M)
    lat, lon, h = geodetic_rows(table, config.points_crs, xyz)
    xyz_l = frame.local_from_geodetic(lat, lon, h).reshape(-1, 3)
    return table, Points(ids=ids, role=role, xyz_l=xyz_l, xyz_crs=xyz, sigma_m=sigma)


def _read_observations(folder: Path, config: ProjectConfig, images: Images) -> tuple[CsvTable, Observations]:
    table = read_csv_table(folder / "observations.csv", ("image", "point", "col_px", "row_px"), ("sigma_px",))
    image_names = table.text("image")
    index_of = {name: i for i, name in enumerate(images.ids.tolist())}
    image_index = np.array([index_of.get(n, -1) for n in image_names.tolist()], dtype=np.int64)
    if (image_index < 0).any():
        i = int(np.argmax(image_index < 0))
        raise table.error(f"image {image_names[i]!r} is not in images.csv", row=i, column="image")
    point_id = table.text("point")
    uv = np.column_stack([table.floats("col_px"), table.floats("row_px")]) if len(table) else np.zeros((0, 2))
    cam = images.camera[image_index]
    for j, (column, size) in enumerate((("col_px", "width_px"), ("row_px", "height_px"))):
        limit = np.array([getattr(c, size) for c in config.cameras], dtype=float)[cam] - 0.5
        bad = (uv[:, j] < -0.5) | (uv[:, j] > limit)
        if bad.any():
            i = int(np.argmax(bad))
            raise table.error(f"pixel {float(uv[i, j])!r} is outside the image [-0.5, {limit[i]:g}] of camera "
                              f"{config.cameras[cam[i]].name!r}", row=i, column=column)
    sigma = table.floats("sigma_px", default=config.sigma_px)
    table.check_positive("sigma_px", sigma)
    pairs = list(zip(image_index.tolist(), point_id.tolist()))
    if len(set(pairs)) != len(pairs):
        first: dict = {}
        for i, pair in enumerate(pairs):
            if pair in first:
                raise table.error(f"image {image_names[i]!r} observes point {point_id[i]!r} twice (first on line "
                                  f"{int(table.lines[first[pair]])})", row=i, column="point")
            first[pair] = i
    return table, Observations(image_index=image_index, point_id=point_id, uv_px=uv, sigma_px=sigma,
                               line=np.asarray(table.lines, dtype=np.int64))


def load_project(folder: str | Path) -> Block:
    """Read and check a project folder (FORMAT.md) -> Block in the local frame. Bad input: InputError.

    Last, :func:`iso.project.plausibility.check_plausible`: files that are each valid but together cannot be right
    (points in a wrong CRS, attitudes in radians) are InputErrors too; its warnings are dropped here (``iso
    validate`` prints them).
    """
    folder = Path(folder)
    if not folder.exists():
        raise InputError("project folder does not exist", file=folder)
    if not folder.is_dir():
        raise InputError("a project is a folder (with project.toml, images.csv, points.csv, observations.csv)",
                         file=folder)
    config, several = read_project_toml(folder / "project.toml")
    image_table, im = _read_images(folder, config, several)
    frame = _local_frame(config, im)
    position_l = frame.local_from_geodetic(im["lat"], im["lon"], im["h"]).reshape(-1, 3)
    R_b2l = _body_rotations(config, frame, im).reshape(-1, 3, 3)
    _check_exposures(image_table, config, im, position_l, R_b2l)
    images = Images(ids=im["ids"], time_s=im["time_s"], strip=im["strip"], camera=im["camera"],
                    position_l=position_l, lat_lon_h=np.column_stack([im["lat"], im["lon"], im["h"]]),
                    angles_deg=im["angles_deg"], R_b2l=R_b2l, sigma_position_m=im["sigma_position_m"],
                    sigma_attitude_deg=im["sigma_attitude_deg"], exposure=im["exposure"])
    _, points = _read_points(folder, config, frame)
    _, observations = _read_observations(folder, config, images)
    block = Block(config=config, frame=frame, images=images, points=points, observations=observations,
                  source=str(folder))
    from iso.project.plausibility import check_plausible

    check_plausible(block)  # input that cannot be right is an InputError; its warnings are for `iso validate`
    return block
