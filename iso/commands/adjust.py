"""``iso adjust PROJECT [--calibration FILE] [--bias MODEL] [--quiet] --out DIR``: the integrated block adjustment.

Reads the project, runs :func:`iso.adjust.adjust_block` (with a known calibration as prior if given) and writes
eo.csv, calibration.json and summary.txt into DIR (:func:`iso.adjust.export.write_results`), and the report
(report.json, .md, .html, figures/; single-camera projects); prints the summary.

Also the ``iso`` entry of ``iso calibrate --method`` (:func:`iso_method_arguments`, :func:`run_iso_method`): the same
options, prefixed ``--iso-`` so that they do not clash with the other methods'.
"""

from __future__ import annotations

import sys

from iso.adjust.options import LEVER_ARM_MODES, ROBUST_KERNELS
from iso.block import BIAS_MODELS


def add_adjust_options(parser, prefix: str = "") -> None:
    """The options of the adjustment; ``prefix`` (e.g. 'iso-') for ``iso calibrate --method iso``."""
    def opt(name, **kw):
        parser.add_argument(f"--{prefix}{name}", dest=f"{prefix}{name}".replace("-", "_"), **kw)

    opt("bias", choices=BIAS_MODELS, default=None,
        help="attitude-bias model (default: the project's gnss_ins.attitude_bias)")
    opt("knot-interval-s", type=float, default=None, metavar="S",
        help="random-walk bias: one state per S seconds (default: one per exposure)")
    opt("gnss-shift", action="store_true", help="estimate a GNSS shift per strip")
    opt("gnss-shift-sigma-m", type=float, default=1.0, metavar="M", help="prior sigma of the strip GNSS shifts "
        "(default 1 m)")
    opt("lever-arm", choices=LEVER_ARM_MODES, default="auto",
        help="auto: unknown unless mount.lever_arm_sigma_m is 0 (default)")
    opt("self-calibration", action="store_true", help="estimate focal length and principal point")
    opt("robust", choices=ROBUST_KERNELS, default=None, help="robust kernel on image measurements")
    opt("robust-threshold-px", type=float, default=2.0, metavar="PX", help="robust kernel threshold (default 2)")
    opt("no-pose-sigmas", action="store_true", help="skip the per-image sigmas of eo.csv")
    opt("a-posteriori", action="store_true", help="scale every covariance by sigma0^2 (right when all the "
        "declared sigmas are off by one common factor; default: the declared sigmas)")
    opt("quiet", action="store_true", help="no progress on stderr")


def options_from_args(args, prefix: str = ""):
    from iso.adjust.options import AdjustOptions

    def get(name):
        return getattr(args, f"{prefix}{name}")

    return AdjustOptions(bias=get("bias"), bias_knot_interval_s=get("knot_interval_s"), gnss_shift=get("gnss_shift"),
                         gnss_shift_sigma_m=get("gnss_shift_sigma_m"), lever_arm=get("lever_arm"),
                         self_calibration=get("self_calibration"), robust=get("robust"),
                         robust_threshold_px=get("robust_threshold_px"), pose_sigmas=not get("no_pose_sigmas"),
                         a_posteriori=get("a_posteriori"), quiet=get("quiet"))


def register(subparsers):
    parser = subparsers.add_parser(
        "adjust", help="integrated sensor orientation: one-step block adjustment with GNSS/INS",
        description="Adjust a block in one step: image poses, tie points, boresight, lever arm and attitude-bias "
                    "states, from GNSS/INS, image measurements and GCPs (check points never enter). Writes "
                    "eo.csv, calibration.json, summary.txt and the report (report.html, .md, .json, figures/).")
    parser.add_argument("project", help="the project folder")
    parser.add_argument("--calibration", metavar="FILE", help="a calibration.json to use as prior (boresight, "
                        "lever arm and their covariances)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    parser.add_argument("--no-figures", action="store_true", help="write the report without figures")
    add_adjust_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from iso.adjust import adjust_block
    from iso.adjust.export import summary_text, write_results
    from iso.project import load_project, read_calibration
    from iso.report import calibration_report, write_report

    options = options_from_args(args)
    block = load_project(args.project)
    calibration = read_calibration(args.calibration) if args.calibration else None
    result = adjust_block(block, calibration, options)
    write_results(args.out, block, result)
    cameras = block.config.cameras
    if len(cameras) == 1:  # the report shows one camera's calibration
        write_report(args.out, calibration_report(block, result.to_calibration(cameras[0].name), result,
                                                  reference=adjustment_reference(block, result)),
                     figures=not args.no_figures)
    else:
        print(f"iso adjust: no report.html for a project with {len(cameras)} cameras (the report shows one "
              "camera's calibration); calibration_<camera>.json and summary.txt hold every camera",
              file=sys.stderr)
    print(summary_text(block, result))
    return 0


# -------------------------------------------------------------------------------- iso calibrate --method iso
def iso_method_arguments(group) -> None:
    """The options of ``iso calibrate --method iso`` (prefixed ``--iso-``)."""
    add_adjust_options(group, prefix="iso-")


def run_iso_method(block, args):
    """``iso calibrate --method iso``: :func:`iso.adjust.calibrate_iso` -> ``iso.commands.calibrate.MethodResult``
    with calibration.json's record, the summary, and eo.csv."""
    import tempfile
    from pathlib import Path

    from iso.adjust import calibrate_iso
    from iso.adjust.export import eo_in_crs, summary_text
    from iso.commands.calibrate import MethodResult
    from iso.project.results import write_eo_csv

    result = calibrate_iso(block, options_from_args(args, prefix="iso_"))
    eo = eo_in_crs(block, result)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_eo_csv(Path(tmp) / "eo.csv", eo["image_ids"], eo["xyz_crs"], eo["opk_deg"], eo["sigma_xyz_m"],
                            eo["sigma_opk_deg"])
        eo_text = path.read_text(encoding="utf-8")
    summary = (f"# iso calibrate --method iso: {block.config.name}\n\nOne-step integrated sensor orientation "
               "(GTSAM factor graph: poses, tie points, boresight, lever arm, attitude-bias states).\n\n```\n"
               f"{summary_text(block, result)}\n```\n")
    return MethodResult(result.to_calibration(getattr(args, "camera", None)), summary, {"eo.csv": eo_text},
                        adjustment=result, reference=adjustment_reference(block, result))


def adjustment_reference(block, result) -> tuple:
    """The adjusted EO as the report's per-image reference attitude; images the adjustment left out are invalid."""
    from iso.report.data import image_reference

    row = {image_id: i for i, image_id in enumerate(block.images.ids.tolist())}
    return image_reference(block, "adjustment", [row[i] for i in result.image_ids.tolist()], result.R_c2l,
                           result.C_l)
