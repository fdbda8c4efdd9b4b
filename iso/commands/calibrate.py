"""``iso calibrate PROJECT --method METHOD --out DIR``: boresight (and lever-arm) calibration of a project.

Writes ``DIR/calibration.json`` (FORMAT.md "Results"; what a production flight applies), ``DIR/summary.md`` and
the report (``report.json``, ``report.md``, ``report.html``, ``figures/``), and prints the summary. Exit 0; 2 on bad input (one line on stderr); 1 when the computation fails.

Methods are a dispatch table, :data:`METHODS`: name -> :class:`Method` (help text, a function adding the method's
own options to an argument group, and ``run(block, args) -> MethodResult``). To add a method, add an entry;
its option names must not clash with another method's (prefix them if in doubt).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from iso.commands.adjust import iso_method_arguments, run_iso_method


@dataclass(frozen=True)
class MethodResult:
    """What a method gives back: the calibration record, the summary (Markdown), and extra files to write
    (file name -> text) next to calibration.json."""

    calibration: object  # iso.project.results.Calibration
    summary_md: str
    files: dict = field(default_factory=dict)
    #: For the report: the adjustment (iso) and the per-image reference attitude ``(name, R_c2l, C_l, valid)``.
    adjustment: object = None
    reference: tuple | None = None


@dataclass(frozen=True)
class Method:
    help: str
    add_arguments: Callable[[argparse._ArgumentGroup], None]
    run: Callable[[object, argparse.Namespace], MethodResult]


# ------------------------------------------------------------------------------------------- direct method
def _direct_arguments(group) -> None:
    group.add_argument("--estimator", choices=("rigorous", "small-angle"), default="rigorous",
                       help="direct: the boresight written to calibration.json: rigorous SO(3) averaging (default) "
                            "or the paper's small-angle least squares; both are reported")
    group.add_argument("--weighted-small-angle", action="store_true",
                       help="direct: weight the small-angle equations by their covariance (default: unit weights, "
                            "as the paper)")
    group.add_argument("--lever-arm", choices=("auto", "estimate", "mount"), default="auto",
                       help="direct: estimate the lever arm from the resection centres (two-step), keep the "
                            "mount's, or auto (default): the two-step estimate combined with the mount's value and "
                            "its lever_arm_sigma_m (the mount's value when that sigma is 0)")
    group.add_argument("--max-resection-sigma-deg", type=float, default=None, metavar="DEG",
                       help="direct: skip images whose resection rotation sigma exceeds this (default 1)")


def _fmt(v, digits=4) -> str:
    return " ".join(f"{x:+.{digits}f}" for x in np.asarray(v, dtype=float))


def _direct_summary(block, cal) -> str:
    res = cal.resections
    n_cam = int(np.sum(block.images.camera == block.config.camera_index(cal.camera)))
    lines = [f"# iso calibrate --method direct: {block.config.name}, camera {cal.camera}", "",
             "Two-step direct orientation (Zhao & Qi): single-image resection from the GCPs, then the boresight "
             "from the INS and resection attitudes.", "",
             f"Resected {len(res)} of {n_cam} images; skipped {len(res.skipped)}.", "",
             "| estimator | ax, ay, az (deg) | sigma (deg) | sigma0 |", "|---|---|---|---|"]
    for est, name in ((cal.rigorous, "rigorous (SO(3) averaging, weighted)"),
                      (cal.small_angle, "small angle (paper eq. 1-4, " +
                       ("weighted)" if cal.small_angle.weighted else "unit weights)"))):
        mark = " **(result)**" if est is cal.boresight else ""
        lines.append(f"| {name}{mark} | {_fmt(est.boresight_deg)} | {_fmt(est.sigma_deg)} | {est.sigma0:.3f} |")
    sig = np.sqrt(np.diag(cal.lever_arm_cov_m2))
    lines += ["", f"Lever arm ({cal.lever_arm_source}, body forward/right/down, m): {_fmt(cal.lever_arm_m, 3)} "
                  f"(sigma {_fmt(sig, 3)})"]
    if res.skipped:
        lines += ["", "Skipped images:", ""] + [f"- {s.image_id} ({s.n_gcps} GCPs): {s.reason}" for s in res.skipped]
    return "\n".join(lines) + "\n"


def _direct_images_csv(cal) -> str:
    rows = ["image,n_gcps,rms_px,sigma_rot_deg,residual_x_deg,residual_y_deg,residual_z_deg"]
    for r, v in zip(cal.resections.resections, cal.rigorous.residuals_deg):
        rows.append(f"{r.image_id},{r.n_points},{r.rms_px:.4f},{r.sigma_rot_deg:.6f},"
                    + ",".join(f"{x:.6f}" for x in v))
    for s in cal.resections.skipped:
        rows.append(f"{s.image_id},{s.n_gcps},,,,,")
    return "\n".join(rows) + "\n"


def _estimate_dict(est) -> dict:
    return {"boresight_deg": est.boresight_deg, "boresight_cov_deg2": est.cov_deg2, "sigma0": est.sigma0,
            "weighted": est.weighted, "dof": est.dof, "iterations": est.iterations, "converged": est.converged,
            "boresight_cov_a_posteriori_deg2": est.cov_a_posteriori_deg2}


def _run_direct(block, args) -> MethodResult:
    from iso.direct import calibrate_direct
    from iso.project.results import Calibration

    cal = calibrate_direct(block, camera=args.camera, estimator=args.estimator, lever_arm=args.lever_arm,
                           small_angle_weighted=args.weighted_small_angle,
                           max_sigma_rot_deg=args.max_resection_sigma_deg)
    est = cal.boresight
    gi = block.config.gnss_ins
    extra = {
        "estimator": cal.estimator, "camera": cal.camera, "lever_arm_source": cal.lever_arm_source,
        "rigorous": _estimate_dict(cal.rigorous), "small_angle": _estimate_dict(cal.small_angle),
        "error_model": {"gcp_survey_errors_shared": True, "ins_attitude_bias": gi.attitude_bias},
        "n_images_skipped": len(cal.resections.skipped),
        "skipped_images": [{"image": s.image_id, "n_gcps": s.n_gcps, "reason": s.reason}
                           for s in cal.resections.skipped],
    }
    if cal.lever_arm is not None:
        extra["lever_arm_sigma0"] = cal.lever_arm.sigma0
    calibration = Calibration(method="direct", boresight_deg=est.boresight_deg, boresight_cov_deg2=est.cov_deg2,
                              lever_arm_m=cal.lever_arm_m, lever_arm_cov_m2=cal.lever_arm_cov_m2,
                              sigma0=est.sigma0, n_images=len(cal.resections),
                              converged=bool(cal.rigorous.converged), extra=extra)
    return MethodResult(calibration, _direct_summary(block, cal), {"direct_images.csv": _direct_images_csv(cal)},
                        reference=resection_reference(block, cal.resections))


def resection_reference(block, resections) -> tuple:
    """The resected images' attitudes as the report's reference (the paper's 'true value')."""
    from iso.report.data import image_reference

    return image_reference(block, "resection", resections.image_index,
                           np.stack([r.R_c2l for r in resections.resections]),
                           np.stack([r.C_l for r in resections.resections]))


#: The calibration methods, by the name ``--method`` takes.
METHODS: dict[str, Method] = {
    "direct": Method("the paper's two-step method: resection per image, then the boresight (Zhao & Qi)",
                     _direct_arguments, _run_direct),
    "iso": Method("the one-step ISO block adjustment (GTSAM factor graph; its options are --iso-*)",
                  iso_method_arguments, run_iso_method),
}


# ------------------------------------------------------------------------------------------------- command
def register(subparsers) -> None:
    methods = "; ".join(f"{name}: {m.help}" for name, m in METHODS.items())
    p = subparsers.add_parser("calibrate", help="estimate the boresight (and lever arm) from a calibration flight",
                              description="Calibrate the boresight and lever arm of a project (FORMAT.md) and "
                                          "write DIR/calibration.json, DIR/summary.md and the report (report.html, "
                                          f".md, .json, figures/). Methods: {methods}.")
    p.add_argument("project", help="the project folder")
    p.add_argument("--method", required=True, choices=sorted(METHODS), help="the calibration method")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results (created if needed)")
    p.add_argument("--camera", default=None, help="the camera to calibrate (needed when the project has several)")
    p.add_argument("--no-figures", action="store_true", help="write the report without figures")
    for name, method in METHODS.items():
        method.add_arguments(p.add_argument_group(f"{name} method options"))
    p.set_defaults(func=run)


def run(args) -> int:
    from iso.errors import InputError
    from iso.project import load_project
    from iso.project.results import write_calibration
    from iso.report import calibration_report, write_report

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out must be a folder", file=out, column="--out")
    block = load_project(args.project)
    result = METHODS[args.method].run(block, args)
    out.mkdir(parents=True, exist_ok=True)
    write_calibration(out / "calibration.json", result.calibration)
    (out / "summary.md").write_text(result.summary_md, encoding="utf-8")
    for name, text in result.files.items():
        (out / name).write_text(text, encoding="utf-8")
    write_report(out, calibration_report(block, result.calibration, result.adjustment, reference=result.reference),
                 figures=not args.no_figures)
    print(result.summary_md, end="")
    return 0
