"""Reports: report.json for machines, report.md and a self-contained report.html for people, figures as PNG.

* :mod:`iso.report.data` builds the report data (one JSON-able dict, schema ``iso-report/1``) from a comparison
  (:func:`comparison_report`), a direct georeferencing (:func:`georef_report`) or a calibration
  (:func:`calibration_report`).
* :func:`write_report` writes ``report.json``, ``figures/*.png``, ``report.md`` and ``report.html`` into a result
  folder; :func:`render_report` (``iso report DIR``) makes them again from ``DIR/report.json``.

Owns the report's schema and rendering; the numbers in it come from the library (:mod:`iso.compare`'s evaluation,
:mod:`iso.georef`, the adjustment's result). May import :mod:`iso.compare` and the stages below it, never
:mod:`iso.commands` (docs/DESIGN.md). matplotlib is imported only when figures are drawn.
"""

from __future__ import annotations

import json
from pathlib import Path

from iso.errors import InputError
from iso.textio import atomic_write_bytes, atomic_write_text
from iso.report.data import FORMAT, calibration_report, clean, comparison_report, georef_report

__all__ = ["FORMAT", "calibration_report", "comparison_report", "georef_report", "read_report_data",
           "render_report", "write_report"]


def _announcer(label: str | None):
    if not label:
        return None
    import sys

    return lambda text: print(f"{label}: {text}", file=sys.stderr, flush=True)


def write_report(out_dir, data: dict, *, figures: bool = True, progress: str | None = None) -> dict[str, Path]:
    """Write the report of ``data`` into ``out_dir`` (created if needed). Returns {kind: path} for 'json', 'md',
    'html' and one 'figure:<id>' per figure. ``figures=False`` skips the figures (no matplotlib). ``progress``: a
    label (e.g. 'iso compare') under which each figure is announced on stderr while it is drawn; None: silent."""
    from iso.report.render import html_page, markdown

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = clean(data)
    paths = {"json": out / "report.json"}
    atomic_write_text(paths["json"], json.dumps(data, indent=1, allow_nan=False) + "\n")
    pngs = {}
    if figures:
        from iso.report.figures import render_all

        pngs = render_all(data, _announcer(progress))
        fdir = out / "figures"
        fdir.mkdir(exist_ok=True)
        for fid, png in pngs.items():
            p = fdir / f"{fid}.png"
            atomic_write_bytes(p, png)
            paths[f"figure:{fid}"] = p
    paths["md"] = out / "report.md"
    atomic_write_text(paths["md"], markdown(data, pngs))
    paths["html"] = out / "report.html"
    atomic_write_text(paths["html"], html_page(data, pngs))
    return paths


def read_report_data(result_dir) -> dict:
    """``result_dir/report.json``, checked to be an ``iso-report/1`` document."""
    path = Path(result_dir) / "report.json"
    if not Path(result_dir).is_dir():
        raise InputError("not a folder", file=result_dir)
    if not path.is_file():
        raise InputError("no report.json here: run iso georef, compare or calibrate first", file=path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON: {exc}", file=path) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else None
        raise InputError(f"not an {FORMAT} document (format = {got!r})", file=path, column="format")
    missing = [k for k in ("title", "kind", "project", "methods", "images", "attitude", "attitude_error_deg",
                           "check_points", "bias", "residuals", "flagged", "notes") if k not in data]
    if missing:
        raise InputError("missing key", file=path, column=missing[0])
    return data


def render_report(result_dir, *, figures: bool = True, progress: str | None = None) -> dict[str, Path]:
    """Make report.md, report.html and the figures again from ``result_dir/report.json`` (``progress`` as in
    :func:`write_report`)."""
    return write_report(result_dir, read_report_data(result_dir), figures=figures, progress=progress)
