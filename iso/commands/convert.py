"""``iso convert``: attitudes between rph-ned / opk / pok at a position and CRS, and a boresight applied to a table.

    iso convert angles --from rph-ned --to opk --crs EPSG:32648 --at LON LAT H [--position-crs CRS]
                       [--mount R00 ... R22] [--boresight AX AY AZ | --calibration FILE] A1 A2 A3
    iso convert table IN.csv --from CONV --to CONV --position-crs CRS [--out-crs CRS]
                      [--mount ...] [--boresight AX AY AZ | --calibration FILE] --out OUT.csv

The maths is in :mod:`iso.geometry.convert`; this module only parses, reads and writes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from iso.errors import InputError, IsoError

CONVENTIONS = ("rph-ned", "opk", "pok")

_FRAMES_HELP = (
    "rph-ned: roll, pitch, heading of the IMU body (FRD) to NED at the point. opk (Western omega-phi-kappa) and pok "
    "(the paper's phi-omega-kappa): the photogrammetric camera to the CRS's own local axes at the point (the map "
    "grid E, N, Up for a projected CRS, so the meridian convergence is included; ENU at the point for a geographic "
    "CRS). A boresight B (paper convention, R_c^L = R_b^L B) turns the nominal camera into the true one: "
    "rph-ned -> camera adds it; camera -> camera takes the input as the nominal camera and adds it; camera -> "
    "rph-ned removes it from the input camera.")


def register(subparsers) -> None:
    description = ("Convert attitudes between rph-ned, opk and pok at a position and CRS, and apply a boresight "
                   "to an attitude table. " + _FRAMES_HELP)
    parser = subparsers.add_parser("convert", help="convert attitudes between conventions and CRSs, apply a "
                                   "boresight", description=description)
    parser.set_defaults(func=lambda args: _usage(parser))
    sub = parser.add_subparsers(dest="convert_command", metavar="WHAT", parser_class=type(parser))

    angles = sub.add_parser("angles", help="convert one attitude", description=_FRAMES_HELP)
    _common(angles)
    angles.add_argument("--crs", help="the CRS whose local axes the camera angles (opk/pok) refer to, on either side")
    angles.add_argument("--at", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="the position, in --position-crs (default lon, lat, ellipsoidal h)")
    angles.add_argument("--position-crs", default="EPSG:4979", help="CRS of --at (default EPSG:4979)")
    angles.add_argument("angles", nargs=3, type=float, metavar="ANGLE",
                        help="the three input angles in degrees, in the file order of --from (rph-ned: roll "
                        "pitch heading; opk: omega phi kappa; pok: phi omega kappa)")
    angles.set_defaults(func=run_angles)

    table = sub.add_parser("table", help="convert an attitude table", description=_FRAMES_HELP)
    table.add_argument("input", type=Path, metavar="IN.csv",
                       help="columns image,x,y,z and the angle columns of --from; optional time_s, strip, camera, "
                       "sigma_x_m, sigma_y_m, sigma_z_m are copied")
    _common(table)
    table.add_argument("--position-crs", required=True, help="CRS of x, y, z in IN.csv; opk/pok input angles "
                       "refer to its local axes")
    table.add_argument("--out-crs", help="CRS of the output x, y, z and of opk/pok output angles (default: "
                       "--position-crs)")
    table.add_argument("--out", type=Path, required=True, metavar="OUT.csv", help="the converted table")
    table.set_defaults(func=run_table)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="from_convention", required=True, choices=CONVENTIONS)
    p.add_argument("--to", dest="to_convention", required=True, choices=CONVENTIONS)
    p.add_argument("--mount", nargs=9, type=float, metavar="R",
                   help="nominal mount R_c^b (photogrammetric camera to body FRD), 9 numbers row by row; default "
                   "nadir with the image top towards the nose: 0 1 0 1 0 0 0 0 -1")
    bs = p.add_mutually_exclusive_group()
    bs.add_argument("--boresight", nargs=3, type=float, metavar=("AX", "AY", "AZ"),
                    help="boresight (ax, ay, az) in degrees, paper convention, applied exactly")
    bs.add_argument("--calibration", type=Path, metavar="FILE",
                    help="calibration.json whose boresight_deg to apply (its lever arm is not applied)")


def _usage(parser) -> int:
    parser.print_usage(sys.stderr)
    print(f"{parser.prog}: error: say what to convert: angles or table", file=sys.stderr)
    return 2


def _mount(args) -> np.ndarray:
    from iso.geometry.rotations import R_C2B_NADIR, check_rotation

    if args.mount is None:
        return R_C2B_NADIR
    return check_rotation(np.reshape(args.mount, (3, 3)), "--mount")


def _boresight(args):
    """(ax, ay, az) degrees or None, from --boresight or --calibration."""
    if args.boresight is not None:
        return tuple(args.boresight)
    if args.calibration is None:
        return None
    try:
        from iso.project.results import read_calibration
    except ImportError as exc:
        raise IsoError(f"reading calibration files needs iso.project.results: {exc}") from None
    cal = read_calibration(args.calibration)
    if np.any(np.asarray(cal.lever_arm_m) != 0):
        print(f"iso convert: note: the lever arm of {args.calibration} is not applied; positions are converted as "
              "given", file=sys.stderr)
    return tuple(float(v) for v in cal.boresight_deg)


def run_angles(args) -> int:
    from iso.geometry import frames
    from iso.geometry.convert import convert_angles_deg
    from iso.geometry.rotations import CONVENTION_COLUMNS

    # body <-> camera depends on the CRS and the position; camera <-> camera (one --crs) and body <-> body do not
    body_side = (args.from_convention == "rph-ned") != (args.to_convention == "rph-ned")
    if body_side and args.crs is None:
        raise InputError("--crs is needed: it says which local axes the camera angles refer to")
    if body_side and args.at is None:
        raise InputError("--at X Y Z is needed: the conversion depends on the position")
    lat = lon = None
    if args.at is not None:
        lat, lon, _ = frames.geodetic_from_crs(args.position_crs, np.array(args.at))
    out = convert_angles_deg(np.array(args.angles), args.from_convention, args.to_convention, lat_deg=lat,
                             lon_deg=lon, from_crs=args.crs, to_crs=args.crs, R_c2b=_mount(args),
                             boresight_deg=_boresight(args))
    print(",".join(CONVENTION_COLUMNS[args.to_convention]))
    print(",".join(repr(float(v)) for v in out))
    return 0


def run_table(args) -> int:
    from iso.project.attitudes import convert_table, read_attitude_table, write_attitude_table

    if args.out.resolve() == args.input.resolve():
        raise InputError("--out must differ from the input file (input files are never modified)",
                         file=args.out)
    boresight = _boresight(args)
    table = read_attitude_table(args.input, args.from_convention, args.position_crs)
    out = convert_table(table, args.to_convention, args.out_crs, R_c2b=_mount(args), boresight_deg=boresight)
    comments = [f"iso convert table {args.input.name}: {args.from_convention} in {args.position_crs} -> "
                f"{args.to_convention} in {out.crs}"
                + ("" if boresight is None else f"; boresight (ax, ay, az) = {list(boresight)} deg")]
    write_attitude_table(args.out, out, comments=comments)
    print(f"wrote {len(out)} rows to {args.out}")
    return 0
