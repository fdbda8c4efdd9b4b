"""Write a simulated flight: the project folder (:func:`iso.project.write_project`) and ``truth/`` (FORMAT.md).

``truth/`` holds what really happened, with every error the simulator applied, so that a test can rebuild each
reported value from it:

* ``truth.toml``: the true boresight (paper convention), lever arm and mount, the local frame, the seed, the
  per-strip GNSS offsets and drifts and INS attitude offsets, the start of the attitude random walk, and all
  the simulator's settings (``[settings]``, the same dotted keys as ``iso simulate --set``; settings added
  later are left out while at their defaults, :data:`iso.simulate.settings.LATER_DEFAULTS`). Written only when
  they are used: ``gnss_offset_m`` (the block-wide GNSS offset, east/north/up, m, when not 0),
  ``attitude_error_form = "euler"`` (when the INS errors were added to the angles), and for a rig a
  ``[cameras.<name>]`` table per camera (``mount``, ``mount_nominal``, ``boresight_deg``, ``lever_arm_m``); the
  top-level ``boresight_deg``, ``lever_arm_m`` and ``mount_nominal`` are then the first camera's.
* ``images.csv``: per image the true camera centre x, y, z in the output CRS and its Western ω, φ, κ (camera
  to the output CRS's own axes at the centre: grid E, N, Up for a projected CRS); the INS attitude bias g and
  white noise n of its exposure (deg; with ``error_form`` "body", rotation vectors in body axes: the INS
  reported ``R_b^l Exp(g + n)``; with "euler", added to roll (x), pitch (y) and heading (z)); the GNSS error
  (east, north, up at the reference point, m, the block offset included) added to the true reference point
  ``C - R_b^l l``.
* ``points.csv``: every point, tie points included, true coordinates in ``[points].crs``.
* ``observations.csv``: every measurement's true pixel (distorted, noise-free) and whether it is a blunder.
* ``terrain.ply``: the terrain mesh (binary PLY, float64 vertices in ``[points].crs``); the simulated ground
  points lie on it.

Numbers are written with ``repr`` (exact round trip); nothing depends on the clock, so the same seed and
settings give the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import re
import tomllib

from iso.errors import InputError, shown
from iso.textio import atomic_write_text, read_text
from iso.project import write_project
from iso.project.csvtable import write_csv
from iso.geometry.rotations import check_rotation, opk_deg_from_rot
from iso.simulate.flight import CameraTruth, SimulatedFlight
from iso.simulate.terrain import write_ply

TRUTH_FORMAT = "iso-truth/1"
TRUTH_FILES = ("truth.toml", "images.csv", "points.csv", "observations.csv", "terrain.ply")


# --------------------------------------------------------------------------------------------------- TOML
def _toml_value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")  # pragma: no cover


def toml_text(doc: dict, comments: dict[str, str] | None = None) -> str:
    """A small TOML writer: scalars and arrays, nested tables (dicts), arrays of tables (lists of dicts).

    ``comments`` maps a top-level key to a comment written after its value.
    """
    comments = comments or {}
    lines: list[str] = []

    def emit(table: dict, path: list[str]):
        plain = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)}
        for k, v in plain.items():
            note = f"  # {comments[k]}" if not path and k in comments else ""
            lines.append(f"{_key(k)} = {_toml_value(v)}{note}")
        for k, v in table.items():
            if _is_table_array(v):
                for row in v:
                    lines.extend(["", f"[[{'.'.join(map(_key, path + [k]))}]]"])
                    emit(row, path + [k])
        for k, v in table.items():
            if isinstance(v, dict):
                lines.extend(["", f"[{'.'.join(map(_key, path + [k]))}]"])
                emit(v, path + [k])

    emit(doc, [])
    return "\n".join(lines) + "\n"


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _key(k: str) -> str:
    """A TOML key: bare if it can be, else quoted."""
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k, ensure_ascii=False)


# ------------------------------------------------------------------------------------------------- truth/
def _fmt(values) -> list[str]:
    return list(map(repr, np.asarray(values, dtype=float).tolist()))


def _cols(a: np.ndarray) -> list[list[str]]:
    return [_fmt(a[:, j]) for j in range(a.shape[1])]


def truth_document(flight: SimulatedFlight) -> dict:
    """The contents of truth.toml."""
    s, truth, plan, frame = flight.settings, flight.truth, flight.plan, flight.block.frame
    ny, nx = flight.terrain.shape
    strips = []
    for k, strip in enumerate(plan.strips):
        t = plan.time_s[plan.strip_index == k]
        strips.append({
            "name": strip.name, "kind": strip.kind, "height_agl_m": strip.height_agl_m,
            "track_deg": strip.track_deg, "crab_deg": strip.crab_deg, "ground_speed_m_s": strip.ground_speed_m_s,
            "images": int(len(t)), "time_first_s": float(t.min()), "time_last_s": float(t.max()),
            "gnss_offset_m": truth.gnss.strip_offset_m[k], "gnss_drift_m_per_s": truth.gnss.drift_m_per_s[k],
            "gnss_drift_reference_time_s": float(truth.gnss.strip_middle_s[k]),
            "attitude_offset_deg": truth.attitude.strip_offset_deg[k]})
    first = truth.cameras[0]
    doc = {
        "format": TRUTH_FORMAT, "flight": flight.kind, "preset": s.preset, "seed": flight.seed,
        "boresight_deg": list(map(float, first.boresight_deg)), "lever_arm_m": list(map(float, first.lever_arm_m)),
        "mount_nominal": flight.mount_matrix, "origin": [frame.lat0_deg, frame.lon0_deg, frame.h0_m],
        "attitude_walk_start_deg": truth.attitude.walk_start_deg,
    }
    if np.any(truth.gnss.block_offset_m != 0):
        doc["gnss_offset_m"] = truth.gnss.block_offset_m
    if truth.attitude.form != "body":
        doc["attitude_error_form"] = truth.attitude.form
    doc.update({
        "terrain": {"file": "terrain.ply", "crs": s.site.points_crs, "nodes": [nx, ny],
                    "spacing_m": flight.terrain.spacing_m,
                    "x0_local_m": flight.terrain.x0, "y0_local_m": flight.terrain.y0,
                    "relief_m": float(np.ptp(flight.terrain.z_l + _drop(flight)))},
        "strips": strips,
    })
    if flight.is_rig:
        doc["cameras"] = {c.name: {"mount": c.mount, "mount_nominal": c.R_c2b, "boresight_deg": c.boresight_deg,
                                   "lever_arm_m": c.lever_arm_m} for c in truth.cameras}
    doc["settings"] = s.to_dict(compact=True)
    return doc


def _drop(flight: SimulatedFlight) -> np.ndarray:
    from iso.simulate.plan import curvature_drop_m

    return curvature_drop_m(flight.terrain.vertices_l()[:, :2]).reshape(flight.terrain.shape)


_TOML_COMMENTS = {
    "boresight_deg": "true boresight (ax, ay, az), paper convention: R_c^l = R_b^l M B",
    "lever_arm_m": "true lever arm: camera centre minus GNSS/INS reference point, body axes (forward, right, down)",
    "mount_nominal": "M = R_c^b, photogrammetric camera axes to body FRD axes",
    "origin": "local ENU frame of the simulation: lat_deg, lon_deg, ellipsoidal h_m",
    "attitude_walk_start_deg": "INS attitude random walk at the first exposure, body axes",
    "gnss_offset_m": "GNSS offset of the whole flight, east/north/up, added to every reported position",
    "attitude_error_form": "INS errors added to the reported roll, pitch and heading themselves",
}


def write_truth(folder: str | Path, flight: SimulatedFlight) -> Path:
    """Write ``truth/`` of ``flight`` into ``folder`` (created if needed); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    s, truth, block, frame = flight.settings, flight.truth, flight.block, flight.block.frame
    out_crs, pts_crs = block.config.report_crs, s.site.points_crs
    atomic_write_text(
        folder / "truth.toml",
        "# What really happened in this simulated flight (iso simulate). Angles in degrees, lengths in metres.\n"
        + toml_text(truth_document(flight), _TOML_COMMENTS))

    C = np.reshape(frame.crs_from_local(out_crs, truth.C_l), (-1, 3))
    R_c2g = np.swapaxes(np.reshape(frame.R_crs2l(out_crs, C), (-1, 3, 3)), -1, -2) @ truth.R_c2l
    opk = np.column_stack(opk_deg_from_rot(R_c2g))
    images = block.images
    header = ["image", "time_s", "strip", "x", "y", "z", "omega_deg", "phi_deg", "kappa_deg",
              "bias_x_deg", "bias_y_deg", "bias_z_deg", "noise_x_deg", "noise_y_deg", "noise_z_deg",
              "gnss_e_m", "gnss_n_m", "gnss_u_m"]
    columns = [list(images.ids.tolist()), _fmt(images.time_s), list(images.strip.tolist())]
    columns += _cols(C) + _cols(opk) + _cols(truth.attitude.bias_deg) + _cols(truth.attitude.noise_deg)
    columns += _cols(truth.gnss.total_m)
    ins_note = ("bias_*, noise_*: INS attitude bias g and white noise n, body axes; the INS reported R_b^l Exp(g + n)"
                if truth.attitude.form == "body" else
                "bias_*, noise_*: INS attitude bias g and white noise n, added to the reported roll (x), pitch (y) "
                "and heading (z), NED at the reported position")
    write_csv(folder / "images.csv", header, columns, [
        f"true camera centre x, y, z in {out_crs}; omega, phi, kappa Western, camera to the {out_crs} axes at the "
        "centre", ins_note,
        "gnss_*: GNSS error added to the true reference point C - R_b^l l, east/north/up at the point"])

    X = np.reshape(frame.crs_from_local(pts_crs, truth.point_xyz_l), (-1, 3)) if len(truth.point_xyz_l) else \
        np.zeros((0, 3))
    write_csv(folder / "points.csv", ["point", "role", "x", "y", "z"],
              [list(truth.point_ids.tolist()), list(truth.point_roles.tolist())] + _cols(X),
              [f"true coordinates in {pts_crs}, ellipsoidal heights; role tie = tie point"])

    obs = block.observations
    write_csv(folder / "observations.csv", ["image", "point", "col_px", "row_px", "blunder"],
              [list(images.ids[obs.image_index].tolist()), list(obs.point_id.tolist())] + _cols(truth.uv_px)
              + [list(map(str, truth.blunder.astype(int).tolist()))],
              ["true pixels (distorted, noise-free) of every measurement in ../observations.csv, same order"])

    vertices = np.reshape(frame.crs_from_local(pts_crs, flight.terrain.vertices_l()), (-1, 3))
    write_ply(folder / "terrain.ply", vertices, flight.terrain.faces(),
              [f"iso simulate terrain; x y z in {pts_crs} (east, north, ellipsoidal height)"])
    return folder


def read_truth_toml(truth_folder: str | Path) -> dict:
    """``truth.toml`` of a ``truth/`` folder, parsed (InputError if missing, not UTF-8 or not TOML)."""
    path = Path(truth_folder) / "truth.toml"
    if not path.is_file():
        raise InputError("missing file", file=path)
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", file=path) from None
    except (ValueError, RecursionError) as exc:  # an integer of too many digits; nesting too deep
        raise InputError(f"invalid TOML: {type(exc).__name__}: {exc}", file=path) from None


def _truth_numbers(path: Path, value, shape: tuple[int, ...], key: str) -> np.ndarray:
    """``value`` of truth.toml as finite floats of ``shape`` (no text, no booleans), else InputError at ``key``."""
    def ok(v) -> bool:
        if isinstance(v, list):
            return all(ok(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < float("inf")

    try:
        arr = np.asarray(value, dtype=float) if ok(value) else None
    except (ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
        what = "3 finite numbers" if shape == (3,) else "a 3x3 matrix of finite numbers"
        raise InputError(f"must be {what}, got {shown(value)}", file=path, column=key)
    return arr


def read_camera_truth(truth_folder: str | Path, camera_names=None) -> tuple[CameraTruth, ...]:
    """Each camera's true mount, boresight and lever arm, from ``truth.toml``: the ``[cameras.<name>]`` tables of
    a rig (in the order of ``camera_names``, e.g. the project's cameras, if given), else one camera from the
    top-level keys (named ``camera_names[0]``, default "main"). The inverse of what :func:`write_truth` writes."""
    doc = read_truth_toml(truth_folder)
    path = Path(truth_folder) / "truth.toml"

    def vec(table: dict, key: str, where: str) -> np.ndarray:
        if key not in table:
            raise InputError("missing key", file=path, column=f"{where}{key}")
        return _truth_numbers(path, table[key], (3,), f"{where}{key}")

    def camera(name: str, table, where: str) -> CameraTruth:
        if not isinstance(table, dict):
            raise InputError(f"must be a table, got {shown(table)}", file=path, column=where.rstrip(".") or None)
        R = _truth_numbers(path, table.get("mount_nominal", np.eye(3).tolist()), (3, 3), f"{where}mount_nominal")
        try:
            R = check_rotation(R, f"{where}mount_nominal")
        except InputError as err:
            raise InputError(err.message, file=path, column=f"{where}mount_nominal") from None
        mount = table.get("mount", "")
        if not isinstance(mount, str):
            raise InputError(f"must be a text, got {shown(mount)}", file=path, column=f"{where}mount")
        return CameraTruth(name, mount, R, vec(table, "boresight_deg", where), vec(table, "lever_arm_m", where))

    tables = doc.get("cameras")
    if not tables:
        name = camera_names[0] if camera_names else "main"
        return (camera(name, doc, ""),)
    if not isinstance(tables, dict):
        raise InputError(f"must be a table of [cameras.<name>] tables, got {shown(tables)}", file=path,
                         column="cameras")
    names = list(camera_names) if camera_names is not None else list(tables)
    missing = [n for n in names if n not in tables]
    if missing:
        raise InputError(f"truth.toml has no [cameras.{missing[0]}]", file=path, column=f"cameras.{missing[0]}")
    return tuple(camera(n, tables[n], f"cameras.{n}.") for n in names)


def read_gnss_offset_m(truth_folder: str | Path) -> np.ndarray:
    """The block-wide GNSS offset of ``truth.toml`` (east, north, up, m; 0 when it has none)."""
    path = Path(truth_folder) / "truth.toml"
    return _truth_numbers(path, read_truth_toml(truth_folder).get("gnss_offset_m", [0.0, 0.0, 0.0]), (3,),
                          "gnss_offset_m")


def write_flight(folder: str | Path, flight: SimulatedFlight, *, overwrite: bool = False) -> Path:
    """Write ``flight`` as a project folder with ``truth/``; an existing non-empty folder needs ``overwrite``."""
    folder = write_project(folder, flight.block, overwrite=overwrite)
    write_truth(folder / "truth", flight)
    return folder
