"""``iso compare CALIBRATION_PROJECT [--production PROJECT] --out DIR``: the method comparison on check points.

Writes into DIR: ``check_points.csv`` (every method's errors), ``eo_<method>.csv`` and ``calibration_<method>.json``
per method that ran, ``report.json``/``report.md``/``report.html`` with ``figures/``, and with ``--ply`` the 3D
view of each method in ``DIR/ply/<method>/``. Prints the RMSE table. A project without check points is an error
(exit 2): there is nothing to compare on. A calibration or adjustment whose sigma0 exceeds
:data:`iso.commands.results.MAX_SIGMA0` (the direct method's rigorous estimate, the ISO calibration, the integrated
adjustment) is refused unless ``--accept-misfit``: exit 1, and only the report (marked REFUSED) is written.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from iso.commands.options import add_terrain_arguments, load_terrain, prepare_out_dir
from iso.commands.results import MAX_SIGMA0

DESCRIPTION = """\
Compare, on the same check points, the raw GNSS/INS exterior orientation (a priori mount), the orientation
corrected by the two-step direct method (the paper's), the one corrected by the one-step ISO calibration, and
the integrated block adjustment -- and, for simulated projects, the true boresight. The calibrations are
estimated on CALIBRATION_PROJECT; the check points are those of --production PROJECT if given, else of
CALIBRATION_PROJECT. The attitude reference is the truth of a simulated project, else the block adjustment."""


def register(subparsers) -> None:
    from iso.commands.options import add_gnss_and_start_options
    from iso.commands.results import add_accept_misfit_argument
    from iso.compare import METHODS

    p = subparsers.add_parser("compare", help="compare raw, direct-method, ISO and adjusted EO on check points",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("calibration_project", help="the calibration flight (with GCPs)")
    p.add_argument("--production", metavar="PROJECT", help="a production flight to evaluate on (its check points)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    p.add_argument("--methods", default=",".join(METHODS),
                   help=f"comma-separated subset of {','.join(METHODS)} (default: all)")
    p.add_argument("--bias", choices=("none", "strip", "random-walk"),
                   help="attitude-bias model of the ISO adjustments (default: the project's)")
    add_gnss_and_start_options(p.add_argument_group("options of the ISO adjustments"))
    add_accept_misfit_argument(p)
    add_terrain_arguments(p)
    p.add_argument("--ply", action="store_true", help="also export each method's 3D view to DIR/ply/<method>")
    p.add_argument("--no-figures", action="store_true", help="write the report without figures")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    p.set_defaults(func=run)


def format_table(comp, misfits=(), refused: bool = False) -> str:
    """The RMSE table as text: one line per method; a method with a misfit says whether it was refused or
    accepted."""
    head = (f"{'method':<11} {'n':>3} {'RMSE E':>9} {'RMSE N':>9} {'RMSE U':>9} {'horiz.':>9} {'3D':>9} "
            f"{'CE90':>9} {'LE90':>9} {'att. err':>9}  boresight ax, ay, az +/- sigma (deg)")
    lines = [f"check points of {comp.block.config.name!r}; attitude reference: {comp.reference}", head,
             "-" * len(head)]
    for m in comp.methods:
        if m.failure:
            lines.append(f"{m.name:<11} failed: {m.failure}")
            continue
        s = m.errors.stats
        att = "-" if m.attitude_error_deg is None else f"{float(_nanmean(m.attitude_error_deg)):.4f}"
        cal = ""
        if m.calibration is not None:
            c = m.calibration
            cal = "  " + ", ".join(f"{v:+.4f}+/-{e:.4f}" for v, e in zip(c.boresight_deg, c.sigma_boresight_deg))
        if not s["n"]:
            lines.append(f"{m.name:<11}   0 (no check point measured){cal}")
            continue
        e, n, u = s["rmse_m"]
        lines.append(f"{m.name:<11} {s['n']:>3} {e:>9.3f} {n:>9.3f} {u:>9.3f} {s['rmse_horizontal_m']:>9.3f} "
                     f"{s['rmse_3d_m']:>9.3f} {s['ce90_m']:>9.3f} {s['le90_m']:>9.3f} {att:>9}{cal}")
    lines.append("RMSE, CE90, LE90 in m (CE90/LE90: 90th percentiles of horizontal / vertical errors); att. err: mean "
                 "geodesic attitude error per image, deg")
    for f in misfits:
        word = "REFUSED" if refused else "misfit accepted (--accept-misfit)"
        lines.append(f"{f.method}: {word}: sigma0 {f.sigma0:.2f} > {MAX_SIGMA0:g} ({f.source})")
    return "\n".join(lines)


def _nanmean(a):
    import numpy as np

    a = np.asarray(a, dtype=float)
    return np.nanmean(a) if np.any(np.isfinite(a)) else float("nan")


def comparison_misfits(comp, production: bool) -> list:
    """The misfits of a comparison (:class:`iso.commands.results.Misfit`): the direct method's rigorous sigma0, the
    ISO calibration's and the integrated adjustment's (the same adjustment as the ISO calibration without a
    production flight)."""
    from iso.commands.results import direct_misfit, iso_misfit

    cal_name = comp.calibration_block.config.name
    out = []
    adjustment = comp.method("adjustment")
    for m in comp.methods:
        if m.failure:
            continue
        if m.name == "direct" and m.calibration is not None:
            out.append(direct_misfit(m.calibration.sigma0, m.calibration.n_images,
                                     f"the direct method on the calibration flight {cal_name!r}"))
        elif m.name == "iso":
            result = m.calibration_result
            if result is None and not production and adjustment is not None and adjustment.failure is None:
                result = adjustment.adjustment
            if result is not None:
                out.append(iso_misfit(result, f"the ISO calibration on {cal_name!r}", method="iso"))
            elif m.calibration is not None:  # only its calibration.json record: diagnose from its residuals
                out.append(iso_misfit(_result_of_record(m.calibration), f"the ISO calibration on {cal_name!r}",
                                      method="iso"))
        elif m.name == "adjustment" and m.adjustment is not None:
            source = (f"the integrated adjustment of the production flight {comp.block.config.name!r}" if production
                      else f"the ISO calibration on {cal_name!r}")
            out.append(iso_misfit(m.adjustment, source, method="adjustment"))
    return [m for m in out if m is not None]


def _result_of_record(cal):
    """What :func:`iso.adjust.export.sigma0_diagnosis` reads of an adjustment, from its calibration.json record
    (sigma0, chi2, dof, the residual statistics per factor type)."""
    from types import SimpleNamespace

    x = cal.extra
    residuals = {k: SimpleNamespace(n=v.get("n", 0), unit=v.get("unit", ""), rms=v.get("rms", []),
                                    rms_normalized=v.get("rms_normalized", 0.0))
                 for k, v in (x.get("residuals") or {}).items()}
    return SimpleNamespace(sigma0=cal.sigma0, chi2=x.get("chi2", 0.0), dof=x.get("dof", 0), residuals=residuals,
                           a_posteriori=str(x.get("covariance", "")).startswith("a-posteriori"), options=None)


def run(args) -> int:
    from iso.commands.options import gnss_and_start_from_args
    from iso.commands.results import calibration_record, mark_reports, refusal
    from iso.compare import compare_methods, read_truth
    from iso.errors import InputError
    from iso.georef import write_eo
    from iso.project import load_project, write_calibration, write_check_points_csv
    from iso.report import comparison_report, write_report

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods:
        raise InputError("give at least one method", column="--methods")
    cal_block = load_project(args.calibration_project)
    prod_block = load_project(args.production) if args.production else None
    evaluation = prod_block if prod_block is not None else cal_block
    if not evaluation.points.mask("check").any():
        where = args.production or args.calibration_project
        raise InputError("the project has no check points (role 'check' in points.csv), so there is nothing to "
                         "compare the methods on; add check points or pass --production with a flight that has "
                         "them", file=f"{where}/points.csv")
    out = prepare_out_dir(args.out, [args.calibration_project, args.production])
    options = None
    try:
        from iso.adjust.options import AdjustOptions

        options = AdjustOptions(bias=args.bias, quiet=args.quiet, **gnss_and_start_from_args(args))
    except ImportError:  # the ISO adjustment is not available: those methods will fail and say so
        pass
    comp = compare_methods(cal_block, prod_block, calibration_truth=read_truth(args.calibration_project, cal_block),
                           production_truth=None if prod_block is None else read_truth(args.production, prod_block),
                           options=options, terrain=load_terrain(args, evaluation), methods=methods,
                           quiet=args.quiet)
    if args.quiet:  # the adjustments' warnings, which --quiet does not silence (without it they are printed)
        results = {id(r): r for m in comp.methods for r in (m.adjustment, m.calibration_result) if r is not None}
        for result in results.values():
            for w in getattr(result, "warnings", ()) or ():
                print(f"iso compare: warning: {w}", file=sys.stderr)
    misfits = comparison_misfits(comp, prod_block is not None)
    refused = bool(misfits) and not args.accept_misfit
    rows = []
    for m in comp.methods:
        if m.failure:
            print(f"iso compare: {m.name} failed: {m.failure}", file=sys.stderr)
            continue
        if refused:
            continue
        write_eo(out / f"eo_{m.name}.csv", evaluation, m.eo)
        if m.calibration is not None:
            calibration = m.calibration
            extra = calibration_record([f for f in misfits if f.method == m.name])
            if extra:
                calibration = replace(calibration, extra={**calibration.extra, **extra})
            write_calibration(out / f"calibration_{m.name}.json", calibration)
        rows += m.errors.rows()
        if args.ply:
            from iso.georef.checkpoints import measure_points
            from iso.report.scene import export_ply

            export_ply(out / "ply" / m.name, evaluation, m.eo, measured=measure_points(evaluation, m.eo))
    if not refused:
        write_check_points_csv(out / "check_points.csv", rows)
    reports = mark_reports([("", comparison_report(comp))], misfits, refused)
    write_report(out, reports[0][1], figures=not args.no_figures, progress=None if args.quiet else "iso compare")
    print(format_table(comp, misfits, refused))
    if refused:
        raise refusal(misfits, out, ["report.html"])
    print(f"results in {out} (report.html, check_points.csv, eo_<method>.csv)")
    return 0
