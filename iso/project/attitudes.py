"""Attitude tables: a CSV of positions and attitudes in one convention, read, converted row by row and written.

The conversions themselves are :mod:`iso.geometry.convert` (CONVENTIONS.md §1, §2c, §2f); this module is the table
around them, with errors that name the file, the line and the column (:mod:`iso.project.csvtable`). ``iso convert
table`` is its command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iso.errors import InputError, first_failing, shown
from iso.geometry.convert import convention_name, convert_angles_deg, same_crs
from iso.geometry.geodesy import crs_from_geodetic, geodetic_from_crs, parse_crs
from iso.geometry.rotations import CONVENTION_COLUMNS, R_C2B_NADIR
from iso.project.csvtable import read_csv_table, write_csv
from iso.project.reader import geodetic_rows

#: Columns an attitude table may carry besides image, x, y, z and the angles; copied to the output unchanged.
PASSTHROUGH_COLUMNS = ("time_s", "strip", "camera", "sigma_x_m", "sigma_y_m", "sigma_z_m")


# ------------------------------------------------------------------------------------------ attitude tables
@dataclass(frozen=True)
class AttitudeTable:
    """An attitude table: per image a position in ``crs`` (east/lon, north/lat, up) and three angles.

    ``angles_deg`` (N, 3) are in the file order of ``convention``; camera angles refer to ``crs``'s own local axes
    at the point. ``extra`` holds the pass-through columns (text, as read) by name, in file order.
    """

    image: np.ndarray
    xyz: np.ndarray
    angles_deg: np.ndarray
    convention: str
    crs: str
    extra: dict = field(default_factory=dict)
    source: str | None = None          # the file it was read from, and the line of each row: for messages
    lines: np.ndarray | None = None

    def __post_init__(self):
        convention_name(self.convention, "table")
        parse_crs(self.crs)
        image = np.asarray(self.image, dtype=object)
        xyz = np.asarray(self.xyz, dtype=float)
        angles = np.asarray(self.angles_deg, dtype=float)
        n = len(image)
        if xyz.shape != (n, 3) or angles.shape != (n, 3):
            raise InputError(f"AttitudeTable: xyz {xyz.shape} and angles_deg {angles.shape} must be ({n}, 3)")
        for name, col in self.extra.items():
            if len(col) != n:
                raise InputError(f"AttitudeTable: column {name!r} has {len(col)} values, expected {n}")
        object.__setattr__(self, "image", image)
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "angles_deg", angles)

    def __len__(self) -> int:
        return len(self.image)


def read_attitude_table(path, convention: str, crs: str) -> AttitudeTable:
    """Read ``image,x,y,z`` and the angle columns of ``convention`` (FORMAT.md names) from a CSV; optional
    :data:`PASSTHROUGH_COLUMNS` are kept. Any other column, a bad number, an empty or repeated image id is an
    :class:`InputError` naming the file, the line and the column."""
    angle_names = CONVENTION_COLUMNS[convention_name(convention, "input")]
    table = read_csv_table(path, required=("image", "x", "y", "z") + angle_names, optional=PASSTHROUGH_COLUMNS)
    image = table.text("image")
    table.check_unique("image", image, "image")
    xyz = np.column_stack([table.floats(c) for c in ("x", "y", "z")])
    angles = np.column_stack([table.floats(c) for c in angle_names])
    middle = angle_names[1]
    table.check_range(middle, angles[:, 1], -90.0, 90.0, what="angle")
    extra = {c: np.array([s.strip() for s in table.raw(c)], dtype=object)
             for c in table.header if c in PASSTHROUGH_COLUMNS}
    geodetic_rows(table, crs, xyz)  # coordinates pyproj cannot convert: an error at their row
    return AttitudeTable(image, xyz, angles, convention, crs, extra, str(table.path), table.lines.copy())


def convert_table(table: AttitudeTable, to_convention: str, out_crs: str | None = None, *, R_c2b=R_C2B_NADIR,
                  boresight_deg=None) -> AttitudeTable:
    """Convert every row of ``table``: positions to ``out_crs`` (default: the table's CRS) and attitudes to
    ``to_convention`` in ``out_crs``'s local axes at each point, with the boresight as in the module docstring."""
    out_crs = table.crs if out_crs is None else out_crs
    convention_name(to_convention, "output")
    if len(table) == 0:
        return AttitudeTable(table.image, table.xyz, table.angles_deg, to_convention, out_crs, dict(table.extra),
                             table.source, table.lines)

    def convert(rows):
        lat, lon, h = geodetic_from_crs(table.crs, table.xyz[rows])
        xyz = table.xyz[rows].copy() if same_crs(table.crs, out_crs) else crs_from_geodetic(out_crs, lat, lon, h)
        angles = convert_angles_deg(table.angles_deg[rows], table.convention, to_convention, lat_deg=lat,
                                    lon_deg=lon, from_crs=table.crs, to_crs=out_crs, R_c2b=R_c2b,
                                    boresight_deg=boresight_deg)
        xyz, angles = np.reshape(xyz, (-1, 3)), np.reshape(angles, (-1, 3))
        if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(angles))):
            raise InputError(f"the conversion to {out_crs} ({to_convention}) gives no finite position or angles")
        return xyz, angles

    try:
        xyz_out, angles = convert(slice(None))
    except InputError as err:
        if table.source is None:
            raise
        lo, err = first_failing(len(table), convert, err)  # the row the message names
        raise InputError(f"image {shown(table.image[lo])}: {err.message}", file=table.source,
                         line=None if table.lines is None else int(table.lines[lo])) from None
    return AttitudeTable(table.image, xyz_out, angles, to_convention, out_crs, dict(table.extra), table.source,
                         table.lines)


def write_attitude_table(path, table: AttitudeTable, comments=()) -> None:
    """Write ``image,x,y,z``, the angle columns and the pass-through columns; numbers in shortest round-trip form."""
    header = ("image", "x", "y", "z") + CONVENTION_COLUMNS[table.convention] + tuple(table.extra)
    numbers = [table.xyz[:, j] for j in range(3)] + [table.angles_deg[:, j] for j in range(3)]
    columns = [[str(s) for s in table.image]] + [[repr(float(v)) for v in col] for col in numbers]
    columns += [[str(s) for s in col] for col in table.extra.values()]
    write_csv(Path(path), header, columns, comments=comments)
