"""``iso adjust PROJECT [--calibration FILE] [--bias MODEL] [--gnss-shift block|strip] [--quiet] --out DIR``: the
integrated block adjustment.

Reads the project, runs :func:`iso.adjust.adjust_block` (with a known calibration as prior if given) and writes
eo.csv, calibration.json (one calibration_<camera>.json per camera of a rig) and summary.txt into DIR
(:func:`iso.adjust.export.write_results`), and the report (report.json, .md, .html, figures/; for a rig one per
camera in report_<camera>/); prints the summary. A sigma0 above :data:`iso.commands.results.MAX_SIGMA0` is refused
(exit 1; only summary.txt and the report, marked REFUSED) unless ``--accept-misfit``.

Also the ``iso`` entry of ``iso calibrate --method`` (:func:`iso_method_arguments`, :func:`run_iso_method`): the same
options, prefixed ``--iso-`` so that they do not clash with the other methods'.
"""

from __future__ import annotations

import sys
from pathlib import Path

from iso.adjust.options import DEFAULT_DRIFT_SIGMA_M_PER_S, GNSS_SHIFT_MODES, LEVER_ARM_MODES, ROBUST_KERNELS, \
    START_MODES
from iso.project.block import BIAS_MODELS


def _adder(parser, prefix: str):
    def opt(name, **kw):
        parser.add_argument(f"--{prefix}{name}", dest=f"{prefix}{name}".replace("-", "_"), **kw)
    return opt


def add_gnss_and_start_options(parser, prefix: str = "") -> None:
    """The GNSS shift and drift options and the start (also ``iso compare``'s)."""
    opt = _adder(parser, prefix)
    opt("gnss-shift", nargs="?", const="strip", choices=GNSS_SHIFT_MODES, default=None, metavar="block|strip",
        help="estimate an offset of the GNSS positions against the ground: 'block', one 3D offset of the whole "
             "flight (a datum, geoid or antenna-height error; needs GCPs, which alone tell it from the ground), or "
             "'strip', one per flight line (a GNSS solution that jumps between strips, e.g. after losing lock in "
             "the turns). A bare --gnss-shift means strip. Default: none (a warning says when the GNSS heights "
             "disagree with the GCPs)")
    opt("gnss-shift-sigma-m", type=float, default=None, metavar="M",
        help="a priori sigma of each component of a GNSS shift, m (default: 100 m for block, i.e. unknown; 1 m for "
             "strip)")
    opt("gnss-drift", action="store_true",
        help="also estimate a linear drift of the GNSS positions in time, one per shift (the block or each strip): "
             "GNSS = true + shift + drift (t - t0); needs --gnss-shift")
    opt("gnss-drift-sigma-m-per-s", type=float, default=DEFAULT_DRIFT_SIGMA_M_PER_S, metavar="M_PER_S",
        help=f"a priori sigma of each drift component, m/s (default {DEFAULT_DRIFT_SIGMA_M_PER_S:g})")
    opt("start", choices=START_MODES, default="data",
        help="starting values of the adjustment: 'data' (default): the image rotations, ground points and boresight "
             "are first made to agree with the image rays (a few rounds of intersection and resection with the "
             "GNSS centres held), so that a boresight of degrees or a MEMS INS needs no close a priori value; "
             "'prior': the GNSS/INS records and the a priori mount as they are")


def gnss_and_start_from_args(args, prefix: str = "") -> dict:
    """The AdjustOptions fields of :func:`add_gnss_and_start_options`."""
    def get(name):
        return getattr(args, f"{prefix}{name}")

    return {"gnss_shift": get("gnss_shift"), "gnss_shift_sigma_m": get("gnss_shift_sigma_m"),
            "gnss_drift": get("gnss_drift"), "gnss_drift_sigma_m_per_s": get("gnss_drift_sigma_m_per_s"),
            "start": get("start")}


def add_adjust_options(parser, prefix: str = "") -> None:
    """The options of the adjustment; ``prefix`` (e.g. 'iso-') for ``iso calibrate --method iso``."""
    opt = _adder(parser, prefix)
    opt("bias", choices=BIAS_MODELS, default=None,
        help="attitude-bias model (default: the project's gnss_ins.attitude_bias)")
    opt("knot-interval-s", type=float, default=None, metavar="S",
        help="random-walk bias: one state per S seconds (default: one per exposure)")
    add_gnss_and_start_options(parser, prefix)
    opt("lever-arm", choices=LEVER_ARM_MODES, default="auto",
        help="auto: unknown unless mount.lever_arm_sigma_m is 0 (default)")
    opt("self-calibration", action="store_true", help="estimate focal length and principal point")
    opt("robust", choices=ROBUST_KERNELS, default=None, help="robust kernel on image measurements (sigma0 is then "
        "that of the robust cost; the plain chi2 is reported beside it)")
    opt("robust-threshold-px", type=float, default=2.0, metavar="PX", help="robust kernel threshold (default 2)")
    opt("no-pose-sigmas", action="store_true", help="skip the per-image sigmas of eo.csv")
    opt("a-posteriori", action="store_true", help="scale every covariance by sigma0^2 (right when all the "
        "declared sigmas are off by one common factor; default: the declared sigmas)")
    opt("quiet", action="store_true", help="no progress on stderr")


def options_from_args(args, prefix: str = ""):
    from iso.adjust.options import AdjustOptions

    def get(name):
        return getattr(args, f"{prefix}{name}")

    return AdjustOptions(bias=get("bias"), bias_knot_interval_s=get("knot_interval_s"),
                         **gnss_and_start_from_args(args, prefix), lever_arm=get("lever_arm"),
                         self_calibration=get("self_calibration"), robust=get("robust"),
                         robust_threshold_px=get("robust_threshold_px"), pose_sigmas=not get("no_pose_sigmas"),
                         a_posteriori=get("a_posteriori"), quiet=get("quiet"))


def print_warnings(command: str, result, options) -> None:
    """The adjustment's warnings on stderr, also with --quiet (which silences progress, not warnings; without it
    the adjustment has printed them already)."""
    if options.quiet:
        for w in getattr(result, "warnings", ()) or ():
            print(f"{command}: warning: {w}", file=sys.stderr)


def register(subparsers):
    from iso.commands.results import MAX_SIGMA0, add_accept_misfit_argument

    parser = subparsers.add_parser(
        "adjust", help="integrated sensor orientation: one-step block adjustment with GNSS/INS",
        description="Adjust a block in one step: image poses, tie points, boresight, lever arm and attitude-bias "
                    "states (and GNSS shifts), from GNSS/INS, image measurements and GCPs (check points never "
                    "enter). Writes eo.csv, calibration.json (one calibration_<camera>.json per camera of a rig), "
                    "summary.txt and the report (report.html, .md, .json, figures/; per camera in "
                    f"report_<camera>/). A sigma0 above {MAX_SIGMA0:g} is refused (exit 1: only summary.txt and "
                    "the report) unless --accept-misfit.")
    parser.add_argument("project", help="the project folder")
    parser.add_argument("--calibration", metavar="FILE", help="a calibration.json to use as prior (boresight, "
                        "lever arm and their covariances)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    parser.add_argument("--no-figures", action="store_true", help="write the report without figures")
    add_accept_misfit_argument(parser)
    add_adjust_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from iso.adjust import adjust_block
    from iso.adjust.export import summary_text, write_results
    from iso.commands.results import (adjustment_reports, calibration_record, iso_misfit, mark_reports, refusal,
                                      status_line)
    from iso.project import load_project, read_calibration
    from iso.report import write_report

    options = options_from_args(args)
    block = load_project(args.project)
    calibration = read_calibration(args.calibration) if args.calibration else None
    result = adjust_block(block, calibration, options)
    print_warnings("iso adjust", result, options)
    out = Path(args.out)
    misfit = iso_misfit(result, f"the ISO adjustment of {block.config.name!r}")
    misfits = [misfit] if misfit is not None else []
    refused = bool(misfits) and not args.accept_misfit
    status = status_line(misfits, args.accept_misfit)
    if refused:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.txt").write_text(summary_text(block, result, status=status) + "\n", encoding="utf-8")
    else:
        write_results(out, block, result, calibration_extra=calibration_record(misfits) or None, status=status)
    reports = mark_reports(adjustment_reports(block, result), misfits, refused)
    for folder, data in reports:
        write_report(out / folder, data, figures=not args.no_figures)
    cameras = block.config.cameras
    if len(cameras) > 1:
        where = ", ".join(f"{folder}/report.html" for folder, _ in reports)
        print(f"iso adjust: no report.html for a project with {len(cameras)} cameras: one report per camera instead "
              f"({where}); " + ("summary.txt holds every camera" if refused else
                                "calibration_<camera>.json and summary.txt hold every camera"), file=sys.stderr)
    print(summary_text(block, result, status=status))
    if refused:
        raise refusal(misfits, out, ["summary.txt"] + [str(Path(folder) / "report.html") for folder, _ in reports])
    return 0


# -------------------------------------------------------------------------------- iso calibrate --method iso
def iso_method_arguments(group) -> None:
    """The options of ``iso calibrate --method iso`` (prefixed ``--iso-``)."""
    add_adjust_options(group, prefix="iso-")


def run_iso_method(block, args):
    """``iso calibrate --method iso``: :func:`iso.adjust.calibrate_iso` -> ``iso.commands.calibrate.MethodResult``:
    calibration.json (with ``--camera``, or for one camera; else one calibration_<camera>.json per camera) and
    eo.csv through :func:`iso.adjust.export.write_results`, the summary, the report(s), the misfit."""
    from iso.adjust import calibrate_iso
    from iso.adjust.export import summary_text, write_results
    from iso.commands.calibrate import MethodResult
    from iso.commands.results import adjustment_reports, calibration_record, iso_misfit

    camera = getattr(args, "camera", None)
    if camera is not None:
        block.config.camera_index(camera)  # an unknown camera is bad input before the adjustment runs
    options = options_from_args(args, prefix="iso_")
    result = calibrate_iso(block, options)
    print_warnings("iso calibrate", result, options)
    misfit = iso_misfit(result, f"the ISO adjustment of {block.config.name!r}")

    def write(out, accepted):
        return write_results(out, block, result, camera=camera, calibration_extra=calibration_record(accepted) or None,
                             summary=False)

    def summary(status):
        return (f"# iso calibrate --method iso: {block.config.name}\n\nOne-step integrated sensor orientation "
                "(GTSAM factor graph: poses, tie points, boresight, lever arm, attitude-bias states).\n\n```\n"
                f"{summary_text(block, result, status=status)}\n```\n")

    return MethodResult(write=write, summary=summary, reports=adjustment_reports(block, result, camera),
                        misfits=() if misfit is None else (misfit,), adjustment=result)
