"""``iso calibrate PROJECT --method METHOD --out DIR``: boresight (and lever-arm) calibration of a project.

Writes ``DIR/calibration.json`` (FORMAT.md "Results"; what a production flight applies), ``DIR/summary.md`` and
the report (``report.json``, ``report.md``, ``report.html``, ``figures/``), and prints the summary. A project with
several cameras (a rig) without ``--camera``: one ``calibration_<camera>.json`` per camera, and one report per
camera in ``DIR/report_<camera>/``. Exit 0; 2 on bad input (one line on stderr); 1 when the computation fails, or
when sigma0 exceeds :data:`iso.commands.results.MAX_SIGMA0` without ``--accept-misfit`` (refused: only the summary,
the report and the method's residual files are written, marked REFUSED).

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
    """What a method gives back, before anything is written.

    ``write(out, accepted)`` writes what a production flight applies -- calibration.json, or one
    calibration_<camera>.json per camera; eo.csv for the iso method -- with the accepted misfits (``accepted``, a
    list of :class:`iso.commands.results.Misfit`) recorded in the files they concern, and returns the paths.
    ``summary(status)`` is the summary (Markdown), with the line ``status`` (a refusal, an accepted misfit) if given.
    ``diagnostics``: files that show the residuals (name -> text), written even when the result is refused.
    ``reports``: ``[(folder, report data)]``, '' for DIR itself. ``misfits``: the solutions whose sigma0 exceeds
    the limit. ``adjustment``: the ISO result, if any.
    """

    write: Callable
    summary: Callable
    diagnostics: dict = field(default_factory=dict)
    reports: list = field(default_factory=list)
    misfits: tuple = ()
    adjustment: object = None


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


def _direct_summary(block, cal, misfit=None) -> str:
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
    if misfit is not None:
        lines += ["", f"Misfit: {misfit.diagnosis}"]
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


def _direct_calibration(cal, gi):
    """The calibration.json record of one camera's :class:`iso.direct.DirectCalibration`."""
    from iso.project.results import Calibration

    est = cal.boresight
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
    return Calibration(method="direct", boresight_deg=est.boresight_deg, boresight_cov_deg2=est.cov_deg2,
                       lever_arm_m=cal.lever_arm_m, lever_arm_cov_m2=cal.lever_arm_cov_m2, sigma0=est.sigma0,
                       n_images=len(cal.resections), converged=bool(cal.rigorous.converged), extra=extra)


def _run_direct(block, args) -> MethodResult:
    """The direct method on one camera (a one-camera project, or ``--camera``), or on every camera of a rig, each
    on its own images with its own mount (:func:`iso.commands.results.camera_block`)."""
    from dataclasses import replace

    from iso.commands.results import calibration_record, camera_block, camera_names, direct_misfit
    from iso.direct import calibrate_direct
    from iso.errors import NumericalError
    from iso.project.results import write_calibration
    from iso.report import calibration_report

    if args.camera is not None:
        block.config.camera_index(args.camera)  # an unknown camera is bad input
    names = [args.camera] if args.camera is not None else camera_names(block)
    several = len(names) > 1
    runs, failures = [], []
    for name in names:
        sub, _ = camera_block(block, name)
        try:
            cal = calibrate_direct(sub, camera=name, estimator=args.estimator, lever_arm=args.lever_arm,
                                   small_angle_weighted=args.weighted_small_angle,
                                   max_sigma_rot_deg=args.max_resection_sigma_deg)
        except NumericalError as exc:
            if not several:
                raise
            failures.append(f"camera {name!r}: {exc}")
            continue
        misfit = direct_misfit(cal.rigorous.sigma0, len(cal.resections),
                               f"the direct method on camera {name!r} of {block.config.name!r}",
                               image_ids=cal.pairs.image_ids, residuals_deg=cal.rigorous.residuals_deg, camera=name)
        runs.append((name, sub, cal, misfit))
    if failures:
        raise NumericalError(f"the direct method failed on {len(failures)} of the {len(names)} cameras -- "
                             + "; ".join(failures) + " -- calibrate the others one by one with --camera NAME")
    gi = block.config.gnss_ins
    records = {name: _direct_calibration(cal, gi) for name, _, cal, _ in runs}

    def file_of(name, stem, ext):
        return f"{stem}_{name}.{ext}" if several else f"{stem}.{ext}"

    def write(out, accepted):
        paths = []
        for name, record in records.items():
            extra = calibration_record([m for m in accepted if m.camera in (None, name)])
            if extra:
                record = replace(record, extra={**record.extra, **extra})
            paths.append(write_calibration(out / file_of(name, "calibration", "json"), record))
        return paths

    def summary(status):
        parts = [_direct_summary(sub, cal, misfit) for _, sub, cal, misfit in runs]
        if several:
            rows = [f"| {name} | {_fmt(records[name].boresight_deg)} | {_fmt(records[name].sigma_boresight_deg)} | "
                    f"{cal.rigorous.sigma0:.3f} | {len(cal.resections)} |" for name, _, cal, _ in runs]
            head = [f"# iso calibrate --method direct: {block.config.name}, {len(runs)} cameras", "",
                    "Each camera is calibrated on its own images with its own mount (its estimates are computed "
                    "one by one: their correlations through shared GCPs and INS errors are not).", "",
                    "| camera | ax, ay, az (deg) | sigma (deg) | sigma0 | images |", "|---|---|---|---|---|", *rows, ""]
            parts = ["\n".join(head) + "\n"] + [p.replace("# iso calibrate", "## iso calibrate", 1) for p in parts]
        text = "\n".join(parts)
        if status:
            first, _, rest = text.partition("\n")
            text = f"{first}\n\n**{status}**\n{rest}"
        return text

    diagnostics = {file_of(name, "direct_images", "csv"): _direct_images_csv(cal) for name, _, cal, _ in runs}
    reports = [("report_" + name if several else "",
                calibration_report(sub, records[name], reference=resection_reference(sub, cal.resections),
                                   title=f"Calibration of camera {name!r} on {block.config.name}" if several
                                   else None)) for name, sub, cal, _ in runs]
    return MethodResult(write=write, summary=summary, diagnostics=diagnostics, reports=reports,
                        misfits=tuple(m for *_, m in runs if m is not None))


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
    from iso.commands.results import MAX_SIGMA0, add_accept_misfit_argument

    methods = "; ".join(f"{name}: {m.help}" for name, m in METHODS.items())
    p = subparsers.add_parser("calibrate", help="estimate the boresight (and lever arm) from a calibration flight",
                              description="Calibrate the boresight and lever arm of a project (FORMAT.md) and "
                                          "write DIR/calibration.json, DIR/summary.md and the report (report.html, "
                                          ".md, .json, figures/); for a rig without --camera, one "
                                          "calibration_<camera>.json and one report_<camera>/ per camera. A sigma0 "
                                          f"above {MAX_SIGMA0:g} is refused (exit 1: only the summary and the "
                                          f"report) unless --accept-misfit. Methods: {methods}.")
    p.add_argument("project", help="the project folder")
    p.add_argument("--method", required=True, choices=sorted(METHODS), help="the calibration method")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results (created if needed)")
    p.add_argument("--camera", default=None, help="the camera to calibrate, written as calibration.json (default: "
                   "every camera; with several, one calibration_<camera>.json each)")
    p.add_argument("--no-figures", action="store_true", help="write the report without figures")
    add_accept_misfit_argument(p)
    for name, method in METHODS.items():
        method.add_arguments(p.add_argument_group(f"{name} method options"))
    p.set_defaults(func=run)


def run(args) -> int:
    from iso.commands.results import mark_reports, refusal, status_line
    from iso.errors import InputError
    from iso.project import load_project
    from iso.report import write_report

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out must be a folder", file=out, column="--out")
    block = load_project(args.project)
    result = METHODS[args.method].run(block, args)
    misfits = list(result.misfits)
    refused = bool(misfits) and not args.accept_misfit
    status = status_line(misfits, args.accept_misfit)
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary(status)
    (out / "summary.md").write_text(summary, encoding="utf-8")
    for name, text in result.diagnostics.items():
        (out / name).write_text(text, encoding="utf-8")
    if not refused:
        result.write(out, misfits)
    reports = mark_reports(result.reports, misfits, refused)
    for folder, data in reports:
        write_report(out / folder, data, figures=not args.no_figures)
    print(summary, end="")
    if refused:
        raise refusal(misfits, out, ["summary.md"] + [str(Path(folder) / "report.html") for folder, _ in reports])
    return 0
