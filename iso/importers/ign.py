"""Convert an IGN aerial-triangulation block in the Borea text formats into an iso project folder (FORMAT.md).

The files (IGNF/Borea test data, block 23FD1305; ``data/ign-borea-23FD1305/README.md``):

* ``*.OPK``: header ``NOM X Y Z O P K CAMERA``; X, Y Lambert-93 (EPSG:2154), Z an ALTITUDE (NGF, geoid RAF20)
  corrected for the projection's linear alteration; O, P, K degrees, Western ``Rx(o) Ry(p) Rz(k)`` camera to a
  local Euclidean frame at the shot whose axes are ENU turned so that y points to GRID north -- the grid frame
  iso's ``LocalFrame.R_crs2l('EPSG:2154', ...)`` means, so the angles go to images.csv unchanged.
* ``*.mes`` (image measurements): ``point image column line`` in pixels, column right, line down; points may be
  quoted (``"1003"``).
* ``*_world.mes`` (tie points adjusted by IGN): ``point X Y Z``, Lambert-93, ellipsoidal height.
* ``*.app`` (GCPs): ``point type X Y Z``, Lambert-93, ellipsoidal height (``type`` is kept in the README only).
* ``*Camera*.txt``: ``key = value`` lines ``Name, PPAx, PPAy, focal, width, height`` (pixels; no distortion).

The shot height: undo the linear alteration, ``Z = (Z' + s z_nadir) / (1 + s)`` with ``s = k - 1`` (k the
meridional scale of Lambert-93 at the shot, :func:`iso.geometry.geodesy.scale_factor`) and ``z_nadir`` the ground height
below the shot, then ``h = Z + N`` with N the RAF20 geoid undulation (PROJ ``vgridshift``, multiplier +1).

What is written, and why so: the images (position EPSG:2154 with ellipsoidal h, attitude ``opk``, no lever arm,
no time stamps in the data: ``time_s`` is the shot number of the name ``<block>x<strip>_<shot>``), the GCPs as
``gcp`` points, every measurement (GCPs' and tie points') in observations.csv, and the IGN-adjusted tie
coordinates in ``reference/ign_tie_points.csv`` -- the producer's RESULT, not a survey, so never a GCP and not
read by :func:`iso.project.load_project`. Input files are only read.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iso.errors import InputError
from iso.textio import read_text

#: Lambert-93, the grid of the Borea files.
LAMBERT93 = "EPSG:2154"
#: Ground height below the shots used in the linear-alteration correction, m (the block lies at about 50 m;
#: an error of 50 m here moves the shot height by 50 m x 1e-4 = 5 mm).
Z_NADIR_M = 5.0
#: The defaults file names of block 23FD1305 (the full 805-shot set).
DEFAULT_FILES = dict(opk="dataset2_23FD1305_alt_2.OPK", gcps="dataset2_23FD1305_Biais2.app",
                     gcp_measurements="dataset2_all_terrains2.mes", tie_measurements="dataset2_all_liaisons2.mes",
                     tie_world="dataset2_all_liaisons2_world.mes",
                     cameras=("dataset_Camera1.txt", "dataset_Camera2.txt"), geoid="fr_ign_RAF20.tif")
#: Default image-measurement σ written to project.toml, px.
SIGMA_PX = 0.5
_SHOT_NAME = re.compile(r"^(?P<block>.+)x(?P<strip>\d+)_(?P<shot>\d+)$")


@dataclass(frozen=True)
class Shots:
    """Shots of an OPK file as given: ``xyz`` Lambert-93 E, N and the file's corrected altitude Z'."""

    names: np.ndarray
    xyz: np.ndarray
    opk_deg: np.ndarray
    camera: np.ndarray


def _rows(path: Path, n_min: int):
    """Non-empty whitespace-separated rows of ``path`` -> [(line number, fields)]; short rows are an error."""
    text = read_text(path)
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < n_min:
            raise InputError(f"expected at least {n_min} fields, got {len(fields)}", file=path, line=number)
        rows.append((number, fields))
    return rows


def _floats(path: Path, number: int, fields, what: str) -> list[float]:
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise InputError(f"{what}: not numbers: {' '.join(fields)!r}", file=path, line=number) from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"{what}: not finite: {' '.join(fields)!r}", file=path, line=number)
    return values


def _name(text: str) -> str:
    return text.strip('"')


def read_opk(path) -> Shots:
    """An OPK file (header ``NOM X Y Z O P K CAMERA``) -> :class:`Shots`."""
    path = Path(path)
    rows = _rows(path, 8)
    if not rows or [f.upper() for f in rows[0][1][:8]] != ["NOM", "X", "Y", "Z", "O", "P", "K", "CAMERA"]:
        raise InputError("expected the header 'NOM X Y Z O P K CAMERA'", file=path, line=rows[0][0] if rows else 1)
    names, values, cameras = [], [], []
    for number, f in rows[1:]:
        names.append(f[0])
        values.append(_floats(path, number, f[1:7], "X Y Z O P K"))
        cameras.append(f[7])
    if len(set(names)) != len(names):
        raise InputError("shot names must be unique", file=path)
    v = np.array(values, dtype=float).reshape(-1, 6)
    return Shots(np.array(names, dtype=object), v[:, :3], v[:, 3:], np.array(cameras, dtype=object))


def read_measurements(path) -> list[tuple[str, str, float, float]]:
    """A ``.mes`` image-measurement file -> [(point, image, column_px, line_px)]."""
    path = Path(path)
    return [(_name(f[0]), f[1], *_floats(path, n, f[2:4], "column line")) for n, f in _rows(path, 4)]


def read_world_points(path) -> tuple[np.ndarray, np.ndarray]:
    """A ``*_world.mes`` file -> (ids, (N, 3) Lambert-93 E, N, ellipsoidal h)."""
    path = Path(path)
    rows = _rows(path, 4)
    xyz = np.array([_floats(path, n, f[1:4], "X Y Z") for n, f in rows], dtype=float).reshape(-1, 3)
    return np.array([_name(f[0]) for _, f in rows], dtype=object), xyz


def read_gcps(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ``.app`` file -> (ids, types as text, (N, 3) Lambert-93 E, N, ellipsoidal h)."""
    path = Path(path)
    rows = _rows(path, 5)
    xyz = np.array([_floats(path, n, f[2:5], "X Y Z") for n, f in rows], dtype=float).reshape(-1, 3)
    return (np.array([_name(f[0]) for _, f in rows], dtype=object), np.array([f[1] for _, f in rows], dtype=object),
            xyz)


def read_camera(path):
    """A Borea camera file (``Name, PPAx, PPAy, focal, width, height``) -> :class:`iso.geometry.camera.Camera`."""
    from iso.geometry.camera import Camera

    path = Path(path)
    keys = {}
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if line.strip():
            if "=" not in line:
                raise InputError("expected 'key = value'", file=path, line=number)
            key, value = (t.strip() for t in line.split("=", 1))
            keys[key] = value
    missing = [k for k in ("Name", "PPAx", "PPAy", "focal", "width", "height") if k not in keys]
    if missing:
        raise InputError(f"missing keys {missing}", file=path)
    try:
        return Camera(name=keys["Name"], width_px=int(keys["width"]), height_px=int(keys["height"]),
                      focal_px=float(keys["focal"]), cx_px=float(keys["PPAx"]), cy_px=float(keys["PPAy"]))
    except ValueError as exc:
        raise InputError(f"bad value: {exc}", file=path) from None


def geoid_undulation_m(geoid_path, lon_deg, lat_deg) -> np.ndarray:
    """N (m) of a PROJ vertical grid (e.g. RAF20) at WGS84/RGF93 (lon, lat): ``h = H + N``. Outside: InputError."""
    import pyproj

    path = Path(geoid_path).resolve()
    if not path.is_file():
        raise InputError("geoid grid file is missing", file=path)
    shift = pyproj.Transformer.from_pipeline(f"+proj=vgridshift +grids={path} +multiplier=1")
    lon, lat = np.broadcast_arrays(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
    _, _, h = shift.transform(lon, lat, np.zeros(lon.shape))
    h = np.asarray(h, dtype=float)
    if not np.all(np.isfinite(h)):
        raise InputError("points outside the geoid grid", file=path)
    return h


def ellipsoidal_height_m(xy_l93, altitude_corrected_m, geoid_path, *, z_nadir_m: float = Z_NADIR_M,
                         linear_alteration: bool = True) -> np.ndarray:
    """Shot heights: the file's corrected altitude Z' -> ellipsoidal h = (Z' + s z_nadir)/(1 + s) + N.

    ``linear_alteration=False`` skips the first step (h = Z' + N): only to show what it is worth.
    """
    from iso.geometry.geodesy import geodetic_from_crs, scale_factor

    xy = np.asarray(xy_l93, dtype=float).reshape(-1, 2)
    z = np.asarray(altitude_corrected_m, dtype=float).reshape(-1)
    lat, lon, _ = geodetic_from_crs(LAMBERT93, np.column_stack([xy, z]))
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    if linear_alteration:
        s = np.atleast_1d(scale_factor(LAMBERT93, lon, lat)) - 1.0
        z = (z + s * z_nadir_m) / (1.0 + s)
    return z + geoid_undulation_m(geoid_path, lon, lat)


def _shot_order(names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order sorted by strip then shot, strip ids, shot numbers) from names ``<block>x<strip>_<shot>``."""
    strips, shots = [], []
    for name in names:
        m = _SHOT_NAME.match(name)
        if m is None:
            raise InputError(f"shot name {name!r} is not <block>x<strip>_<shot>")
        strips.append(m["strip"])
        shots.append(int(m["shot"]))
    strips_a, shots_a = np.array(strips, dtype=object), np.array(shots, dtype=np.int64)
    order = np.array(sorted(range(len(names)), key=lambda i: (strips[i], shots[i])), dtype=np.int64)
    return order, strips_a, shots_a


def _toml_camera(camera) -> str:
    return (f'[[cameras]]\nname = "{camera.name}"\nwidth_px = {camera.width_px}\nheight_px = {camera.height_px}\n'
            f"focal_px = {camera.focal_px!r}\ncx_px = {camera.cx_px!r}\ncy_px = {camera.cy_px!r}\n")


def _project_toml(name: str, cameras) -> str:
    return "\n".join([
        'format = "iso-project/1"', f'name = "{name}"', "",
        "# IGN block converted by iso.importers.ign: Lambert-93 with ellipsoidal heights (RAF20 + linear-alteration",
        "# correction undone for the shots); OPK in the grid frame at each shot; no distortion.",
        "",
        *[_toml_camera(c) for c in cameras],
        "[mount]", "lever_arm_m = [0.0, 0.0, 0.0]   # the OPK positions are the perspective centres",
        "lever_arm_sigma_m = 0.0", "",
        "[gnss_ins]", f'position_crs = "{LAMBERT93}"', 'attitude = "opk"', "",
        "[points]", f'crs = "{LAMBERT93}"', 'height = "ellipsoidal"', "",
        "[observations]", f"sigma_px = {SIGMA_PX}", ""])


def write_ign_project(src_folder, out_folder, *, opk: str = DEFAULT_FILES["opk"],
                      gcps: str = DEFAULT_FILES["gcps"], gcp_measurements: str = DEFAULT_FILES["gcp_measurements"],
                      tie_measurements: str = DEFAULT_FILES["tie_measurements"],
                      tie_world: str | None = DEFAULT_FILES["tie_world"],
                      cameras: tuple[str, ...] = DEFAULT_FILES["cameras"], geoid: str = DEFAULT_FILES["geoid"],
                      z_nadir_m: float = Z_NADIR_M, linear_alteration: bool = True,
                      name: str | None = None) -> Path:
    """Convert Borea files in ``src_folder`` into the iso project ``out_folder`` (created; must not exist).

    File names are relative to ``src_folder``; the defaults are the full block (:data:`DEFAULT_FILES`).
    ``tie_world=None``: no reference file. ``linear_alteration=False`` leaves the shot altitudes uncorrected
    (h = Z' + N), only to show what the correction is worth. Every measurement must name a shot of the OPK file
    and every GCP measurement a GCP (else :class:`InputError`). Returns ``out_folder``.
    """
    src, out = Path(src_folder), Path(out_folder)
    f = dict(opk=opk, gcps=gcps, gcp_measurements=gcp_measurements, tie_measurements=tie_measurements,
             tie_world=tie_world, cameras=tuple(cameras), geoid=geoid)
    if out.exists():
        raise InputError("output folder already exists (iso never overwrites a project)", file=out)
    shots = read_opk(src / f["opk"])
    cams = [read_camera(src / c) for c in f["cameras"]]
    used = sorted(set(shots.camera.tolist()))
    unknown = [c for c in used if c not in [k.name for k in cams]]
    if unknown:
        raise InputError(f"cameras {unknown} of the OPK file are not in the camera files", file=src / f["opk"])
    h = ellipsoidal_height_m(shots.xyz[:, :2], shots.xyz[:, 2], src / f["geoid"], z_nadir_m=z_nadir_m,
                             linear_alteration=linear_alteration)
    order, strips, numbers = _shot_order(shots.names.tolist())
    gcp_ids, _, gcp_xyz = read_gcps(src / f["gcps"])
    gcp_obs = read_measurements(src / f["gcp_measurements"])
    tie_obs = read_measurements(src / f["tie_measurements"])
    known = set(shots.names.tolist())
    for what, obs, path in (("GCP", gcp_obs, f["gcp_measurements"]), ("tie", tie_obs, f["tie_measurements"])):
        missing = sorted({o[1] for o in obs} - known)
        if missing:
            raise InputError(f"{len(missing)} images of {what} measurements are not in the OPK file, e.g. "
                             f"{missing[0]!r}", file=src / path)
    stray = sorted({o[0] for o in gcp_obs} - set(gcp_ids.tolist()))
    if stray:
        raise InputError(f"GCP measurements of points not in {f['gcps']}: {stray}", file=src / f["gcp_measurements"])
    clash = sorted({o[0] for o in tie_obs} & set(gcp_ids.tolist()))
    if clash:
        raise InputError(f"tie point ids equal to GCP ids: {clash[:3]}", file=src / f["tie_measurements"])
    world = None if f["tie_world"] is None else read_world_points(src / f["tie_world"])

    out.mkdir(parents=True)  # everything is read and checked: nothing is left half written by bad input
    (out / "project.toml").write_text(_project_toml(name or out.name, [c for c in cams if c.name in used]),
                                      encoding="utf-8")
    lines = ["image,time_s,strip,camera,x,y,z,omega_deg,phi_deg,kappa_deg"]
    for i in order.tolist():
        o, p, k = shots.opk_deg[i].tolist()
        lines.append(f"{shots.names[i]},{numbers[i]},{strips[i]},{shots.camera[i]},{shots.xyz[i, 0]:.4f},"
                     f"{shots.xyz[i, 1]:.4f},{h[i]:.4f},{o!r},{p!r},{k!r}")
    (out / "images.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    lines = ["point,role,x,y,z"] + [f"{p},gcp,{x!r},{y!r},{z!r}" for p, (x, y, z) in zip(gcp_ids, gcp_xyz.tolist())]
    (out / "points.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    lines = ["image,point,col_px,row_px"] + [f"{im},{p},{c!r},{r!r}" for p, im, c, r in gcp_obs + tie_obs]
    (out / "observations.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    if world is not None:
        ids, xyz = world
        (out / "reference").mkdir()
        lines = ["# tie-point coordinates from IGN's own adjustment (a result, not a survey): Lambert-93, "
                 "ellipsoidal h", "point,x,y,z"] + [f"{p},{x!r},{y!r},{z!r}" for p, (x, y, z) in zip(ids, xyz.tolist())]
        (out / "reference" / "ign_tie_points.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out
