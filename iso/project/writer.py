"""Write a :class:`iso.project.block.Block` as a project folder (FORMAT.md), the inverse of :func:`load_project`.

Coordinates and angles are written in the block's configured CRSs and attitude convention, converted back from
the local frame: ``position_l`` and ``R_b2l`` of the images and ``xyz_l`` of the points are what is written
(``angles_deg``, ``lat_lon_h`` and ``xyz_crs`` are ignored, so a block edited in the local frame writes
consistently). Numbers are written with ``repr`` (shortest exact round trip of a float64), so that
``load_project(write_project(folder, block))`` gives the block back to rounding of the CRS conversions.

With ``origin = "auto"`` the reader rebuilds the frame from the image positions; if the block's frame is not that
frame (more than :data:`ORIGIN_ATOL_M` apart), its origin is written explicitly so that the round trip holds.
Per-image and per-observation σ columns are written only where some value differs from the project default.

Several cameras: each camera's own mount is written as a ``[cameras.mount]`` table after its ``[[cameras]]`` (every
key) when some camera's mount differs from ``[mount]``; the ``exposure`` column (ids ``0001``, ``0002``, ... in the
block's exposure order) when some exposure has several images, or when rows of different cameras share a
``time_s`` but not an exposure (which the reader would otherwise join). For opk/pok each row's camera attitude is
written through its own camera's nominal mount.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from iso.project.block import Block, ProjectConfig
from iso.errors import InputError
from iso.textio import atomic_write_text
from iso.project.csvtable import write_csv
from iso.project.reader import SIGMA_XYZ, XYZ, attitude_columns, exposures_from_times
from iso.project.tomlconfig import FORMAT_VERSION

#: Distance between the block's frame origin and the "auto" origin above which the origin is written explicitly.
ORIGIN_ATOL_M = 1e-4
PROJECT_FILES = ("project.toml", "images.csv", "points.csv", "observations.csv")


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            raise InputError(f"cannot write the non-finite number {v!r} to project.toml")
        return repr(float(v))
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")  # pragma: no cover


def _table(header: str, items: dict) -> list[str]:
    return ["", header] + [f"{k} = {_toml_value(v)}" for k, v in items.items() if v is not None]


def _origin_to_write(block: Block):
    config = block.config
    if config.origin != "auto":
        return list(config.origin)
    from iso.geometry.frames import LocalFrame

    lat, lon, h = block.frame.geodetic_from_local(block.images.position_l)
    auto = LocalFrame.auto(lat, lon, h)
    offset = block.frame.local_from_geodetic(auto.lat0_deg, auto.lon0_deg, auto.h0_m)
    if np.linalg.norm(offset) <= ORIGIN_ATOL_M:
        return "auto"
    return [block.frame.lat0_deg, block.frame.lon0_deg, block.frame.h0_m]


def project_toml_text(block: Block) -> str:
    """The project.toml of ``block`` (every key written, defaults included)."""
    config: ProjectConfig = block.config
    g, m = config.gnss_ins, config.mount
    lines = [f"format = {_toml_value(FORMAT_VERSION)}", f"name = {_toml_value(config.name)}"]
    lines += _table("[frame]", {"origin": _origin_to_write(block), "output_crs": config.output_crs})
    header = "[camera]" if len(config.cameras) == 1 else "[[cameras]]"
    own = len(config.cameras) > 1 and config.has_camera_mounts
    for i, cam in enumerate(config.cameras):
        lines += _table(header, cam.intrinsics_dict())
        if own:
            lines += _table("[cameras.mount]", _mount_items(config.mount_of(i)))
    lines += _table("[mount]", _mount_items(m))
    lines += _table("[gnss_ins]", {"position_crs": g.position_crs, "attitude": g.attitude,
                                   "position_sigma_m": g.position_sigma_m, "attitude_sigma_deg": g.attitude_sigma_deg,
                                   "attitude_bias": g.attitude_bias, "attitude_bias_sigma_deg": g.attitude_bias_sigma_deg,
                                   "attitude_bias_walk_deg_per_sqrt_s": g.attitude_bias_walk_deg_per_sqrt_s})
    lines += _table("[points]", {"crs": config.points_crs, "height": config.points_height})
    lines += _table("[observations]", {"sigma_px": config.sigma_px})
    return "\n".join(lines) + "\n"


def _mount_items(m) -> dict:
    return {"nominal": m.R_c2b, "lever_arm_m": m.lever_arm_m, "lever_arm_sigma_m": m.lever_arm_sigma_m,
            "boresight_deg": m.boresight_deg, "boresight_sigma_deg": m.boresight_sigma_deg}


def _fmt(values: np.ndarray) -> list[str]:
    return list(map(repr, np.asarray(values, dtype=float).tolist()))


def _sigma_columns(names, values: np.ndarray, defaults) -> tuple[list[str], list[list[str]]]:
    """σ columns, only when some value differs from its default."""
    values = np.reshape(values, (len(values), -1))
    if len(values) == 0 or np.all(values == np.asarray(defaults, dtype=float)):
        return [], []
    return list(names), [_fmt(values[:, j]) for j in range(values.shape[1])]


def _image_table(block: Block) -> tuple[list[str], list[list[str]]]:
    from iso.geometry.frames import crs_from_geodetic
    from iso.geometry.rotations import angles_deg_from_rot, rph_deg_from_rot

    config, images, frame = block.config, block.images, block.frame
    crs, convention = config.gnss_ins.position_crs, config.gnss_ins.attitude
    lat, lon, h = frame.geodetic_from_local(images.position_l)
    xyz = np.reshape(crs_from_geodetic(crs, lat, lon, h), (-1, 3))
    if convention == "rph-ned":
        R_b2n = np.swapaxes(frame.R_n2l(lat, lon), -1, -2) @ images.R_b2l
        angles = rph_deg_from_rot(R_b2n)
    else:
        M = np.stack([mount.R_c2b for mount in config.mounts])[images.camera]
        R_c2crs = np.swapaxes(frame.R_crs2l(crs, xyz), -1, -2) @ images.R_b2l @ M
        angles = angles_deg_from_rot(convention, R_c2crs)
    angle_cols = attitude_columns(config)
    header = ["image", "time_s", "strip"]
    columns = [list(map(str, images.ids.tolist())), _fmt(images.time_s), list(map(str, images.strip.tolist()))]
    if len(config.cameras) > 1:
        header.append("camera")
        columns.append([config.cameras[i].name for i in images.camera.tolist()])
    if images.n_exposures < len(images) or not np.array_equal(
            images.exposure, exposures_from_times(images.time_s, images.camera, len(config.cameras))):
        width = max(4, len(str(images.n_exposures)))
        header.append("exposure")
        columns.append([f"{e + 1:0{width}d}" for e in images.exposure.tolist()])
    header += list(XYZ) + list(angle_cols)
    columns += [_fmt(xyz[:, j]) for j in range(3)] + [_fmt(np.reshape(a, -1)) for a in angles]
    for names, values, defaults in (
            (SIGMA_XYZ, images.sigma_position_m, config.gnss_ins.position_sigma_m),
            ([f"sigma_{c}" for c in angle_cols], images.sigma_attitude_deg, config.gnss_ins.attitude_sigma_deg)):
        h_, c_ = _sigma_columns(names, values, defaults)
        header += h_
        columns += c_
    return header, columns


def _points_table(block: Block) -> tuple[list[str], list[list[str]]]:
    from iso.geometry.frames import crs_from_geodetic

    points = block.points
    if len(points):
        lat, lon, h = block.frame.geodetic_from_local(points.xyz_l)
        xyz = np.reshape(crs_from_geodetic(block.config.points_crs, lat, lon, h), (-1, 3))
    else:
        xyz = np.zeros((0, 3))
    header = ["point", "role"] + list(XYZ) + list(SIGMA_XYZ)  # point σ always written, as FORMAT.md shows
    columns = [list(map(str, points.ids.tolist())), list(map(str, points.role.tolist()))]
    columns += [_fmt(xyz[:, j]) for j in range(3)] + [_fmt(points.sigma_m[:, j]) for j in range(3)]
    return header, columns


def _observations_table(block: Block) -> tuple[list[str], list[list[str]]]:
    obs = block.observations
    header = ["image", "point", "col_px", "row_px"]
    columns = [list(map(str, block.images.ids[obs.image_index].tolist())), list(map(str, obs.point_id.tolist())),
               _fmt(obs.uv_px[:, 0]), _fmt(obs.uv_px[:, 1])]
    h_, c_ = _sigma_columns(["sigma_px"], obs.sigma_px, [block.config.sigma_px])
    return header + h_, columns + c_


def write_project(folder: str | Path, block: Block, *, overwrite: bool = False) -> Path:
    """Write ``block`` as a project folder; returns the folder.

    The folder is created if needed. An existing non-empty folder is refused (InputError) unless ``overwrite``;
    then the four project files are replaced and any other file (e.g. ``truth/``) is left as it is. Each file is
    written atomically (:func:`iso.textio.atomic_output`), after every file's content has been computed.
    """
    folder = Path(folder)
    if folder.exists():
        if not folder.is_dir():
            raise InputError("exists and is not a folder", file=folder)
        if any(folder.iterdir()) and not overwrite:
            raise InputError("folder is not empty; refusing to overwrite it (--overwrite, or overwrite=True from "
                             "Python, replaces the project files)", file=folder)
    config = block.config
    # Every file's content first (the CRS conversions may fail), then the files, each atomically: an error leaves
    # the earlier project as it was, and a kill leaves each file whole (old or new).
    toml = project_toml_text(block)
    tables = [("images.csv", _image_table(block),
               [f"x, y, z in {config.gnss_ins.position_crs}; attitude {config.gnss_ins.attitude}"]),
              ("points.csv", _points_table(block), [f"x, y, z in {config.points_crs}, ellipsoidal heights"]),
              ("observations.csv", _observations_table(block),
               ["pixels: col right, row down, (0, 0) at the centre of the top-left pixel"])]
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "project.toml", toml)
    for name, (header, columns), comments in tables:
        write_csv(folder / name, header, columns, comments)
    return folder
