"""``iso report RESULT_DIR``: make report.md, report.html and the figures again from RESULT_DIR/report.json."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("report", help="render the report of a result folder (report.json -> md, html)",
                              description="Read RESULT_DIR/report.json (written by iso georef, compare or "
                                          "calibrate) and write report.md, a self-contained report.html and "
                                          "figures/*.png beside it.")
    p.add_argument("result_dir", help="a folder holding report.json")
    p.add_argument("--no-figures", action="store_true", help="tables only (no matplotlib)")
    p.set_defaults(func=run)


def run(args) -> int:
    from iso.report import render_report

    paths = render_report(args.result_dir, figures=not args.no_figures, progress="iso report")
    n_fig = sum(1 for k in paths if k.startswith("figure:"))
    print(f"wrote {paths['html']}, {paths['md']} and {n_fig} figure(s)")
    return 0
