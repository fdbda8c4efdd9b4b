"""``iso validate PROJECT [--json]``: read and check a project folder, print what it holds and what looks odd.

Exit 0 when the folder is valid (warnings do not fail it); bad input exits 2 with one line on stderr (cli.py),
including the plausibility errors of :mod:`iso.project.plausibility` (points in a wrong CRS, attitudes in
radians), which :func:`iso.project.load_project` raises for every command.
"""

from __future__ import annotations

import json

import numpy as np


def register(subparsers):
    parser = subparsers.add_parser("validate", help="check a project folder and summarise it",
                                   description="Read a project folder (FORMAT.md), check every file, and print a "
                                               "summary and sanity warnings. Exit 2 on the first error.")
    parser.add_argument("project", help="the project folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=run)


def sanity_warnings(block) -> list[str]:
    """Things that are valid but probably not meant: weakly observed points, images without measurements, and the
    warnings of :func:`iso.project.plausibility.check_plausible` (a few surveyed points far from the images that
    measure them, a GNSS offset against the surveyed points, headings that may be radians).

    ``load_project`` ran the plausibility checks already, for their errors, and dropped their warnings; they run
    again here (0.1-0.3 s for 2,000 images and 400,000 observations).
    """
    from iso.project.plausibility import check_plausible

    obs = block.observations
    images_of: dict[str, set] = {}
    for i, p in zip(obs.image_index.tolist(), obs.point_id.tolist()):
        images_of.setdefault(p, set()).add(i)
    out = []
    for role, what in (("gcp", "GCP"), ("check", "check point")):
        ids = block.points.ids[block.points.mask(role)].tolist()
        unseen = [p for p in ids if p not in images_of]
        once = [p for p in ids if len(images_of.get(p, ())) == 1]
        if unseen:
            out.append(f"{len(unseen)} {what}(s) observed in no image: {_some(unseen)}")
        if once:
            out.append(f"{len(once)} {what}(s) observed in only one image: {_some(once)}")
    ties = block.tie_point_ids().tolist()
    single = [p for p in ties if len(images_of[p]) < 2]
    if single:
        out.append(f"{len(single)} tie point(s) observed in only one image (they add nothing): {_some(single)}")
    counts = np.bincount(obs.image_index, minlength=len(block.images))
    empty = block.images.ids[counts == 0].tolist()
    if empty:
        out.append(f"{len(empty)} image(s) with no observations: {_some(empty)}")
    return out + check_plausible(block)


def _some(ids: list, k: int = 5) -> str:
    text = ", ".join(map(str, ids[:k]))
    return text + (f", ... ({len(ids) - k} more)" if len(ids) > k else "")


def _text(summary: dict, warnings: list[str]) -> str:
    s = summary
    by = s["observations_by_role"]
    lat, lon, h = s["origin_lat_lon_h"]
    lines = [
        f"project {s['name']!r}: valid",
        f"  images        {s['images']} in {s['strips']} strip(s); camera(s) {', '.join(s['cameras'])}",
        f"  points        {s['gcps']} GCP(s), {s['check_points']} check point(s), {s['tie_points']} tie point(s)",
        f"  observations  {s['observations']}: {by['gcp']} of GCPs, {by['check']} of check points, {by['tie']} of "
        f"tie points",
        f"  attitude      {s['attitude']}; bias model {s['attitude_bias']}",
        f"  CRSs          positions {s['position_crs']}, points {s['points_crs']}, output {s['output_crs']}",
        f"  local frame   origin lat {lat:.9f} deg, lon {lon:.9f} deg, h {h:.3f} m (ellipsoidal)",
    ]
    lines += [f"warning: {w}" for w in warnings]
    return "\n".join(lines)


def run(args) -> int:
    from iso.project import load_project

    block = load_project(args.project)
    summary = block.summary()
    warnings = sanity_warnings(block)
    if args.json:
        print(json.dumps({**summary, "valid": True, "warnings": warnings}, indent=2))
    else:
        print(_text(summary, warnings))
    return 0
