#!/usr/bin/env python3
"""Reproduce Table 2 of Zhao & Qi from its Table 1 and the paper's boresight (CONVENTIONS.md §4).

Table 1 (the IMU attitude in the terrestrial photogrammetric frame, the paper's phi-omega-kappa) composed with the
boresight (ax, ay, az) = (-0.2464, -0.5959, +0.4927) deg as ``R_c^L = R_b^L B``, ``B = Ry_cn(ay) Rx(ax) Rz(az)``
(exact), against Table 2's "corrected" columns. Prints per image the computed and printed angles and their
difference, counts the rows that agree within 0.005 deg, names the printed values that disagree, and the
boresight each row implies (``B_i = R1^T R2``) with the median over the rows.

    python3 scripts/reproduce_paper.py [--data DIR] [--json]

Exit code 0; 2 when a table cannot be read (one line on stderr naming file, line and column).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing iso
    sys.path.insert(0, str(ROOT))

from iso.geometry.convert import apply_boresight, implied_boresight_deg  # noqa: E402
from iso.errors import InputError  # noqa: E402
from iso.geometry.rotations import (  # noqa: E402
    boresight_from_paper_deg, geodesic_angle_deg, pok_deg_from_rot, rot_from_pok_deg, wrap_deg,
)

#: The paper's boresight (ax, ay, az), degrees (its Section 3).
PAPER_BORESIGHT_DEG = (-0.2464, -0.5959, 0.4927)
#: A printed value agrees when within this of ours (CONVENTIONS.md §4). Table 2 prints 4 decimals; the rows that
#: agree do so to 0.0045 deg at worst, with the exact B or with the first-order B of the paper's eq. (1) alike.
AGREEMENT_DEG = 0.005
ANGLES = ("phi", "omega", "kappa")
DATA = ROOT / "data" / "paper"


def _read_numeric_csv(path: Path, columns: tuple[str, ...]):
    """A small table: (image ids, values (N, len(columns))); InputError naming file, line and column."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    if not rows:
        raise InputError("empty file", file=path)
    header = [h.strip() for h in rows[0]]
    for name in ("image",) + columns:
        if name not in header:
            raise InputError("missing column", file=path, line=1, column=name)
    images, values = [], []
    for line, row in enumerate(rows[1:], start=2):
        if not row or row[0].lstrip().startswith("#"):
            continue
        if len(row) != len(header):
            raise InputError(f"row has {len(row)} fields, the header has {len(header)}", file=path, line=line)
        rec = dict(zip(header, (v.strip() for v in row)))
        images.append(rec["image"])
        vals = []
        for name in columns:
            try:
                v = float(rec[name])
            except ValueError:
                raise InputError(f"value {rec[name]!r} is not a number", file=path, line=line, column=name) from None
            if not np.isfinite(v):
                raise InputError(f"value {rec[name]!r} is not finite", file=path, line=line, column=name)
            vals.append(v)
        values.append(vals)
    return images, np.array(values, dtype=float).reshape(-1, len(columns))


def read_tables(data_dir: Path):
    """Table 1 and Table 2 -> (images, nominal (N, 3), printed corrected (N, 3), resection (N, 3)), degrees,
    paper phi-omega-kappa. The two tables must list the same images in the same order."""
    path1, path2 = data_dir / "table1.csv", data_dir / "table2.csv"
    images, nominal = _read_numeric_csv(path1, tuple(f"{a}_deg" for a in ANGLES))
    images2, both = _read_numeric_csv(path2, tuple(f"corrected_{a}_deg" for a in ANGLES)
                                      + tuple(f"resection_{a}_deg" for a in ANGLES))
    if images2 != images:
        raise InputError(f"table 2 must list the images of table 1 in the same order ({', '.join(images)})",
                         file=path2, column="image")
    if not images:
        raise InputError("no data rows", file=path1)
    return images, nominal, both[:, :3], both[:, 3:]


# ------------------------------------------------------------------------------------------- least squares
def boresight_from_table_pairs(R_nominal: np.ndarray, R_resection: np.ndarray) -> dict:
    """The boresight (ax, ay, az), degrees, paper convention, from N pairs of nominal camera rotations (Table 1)
    and resection rotations (Table 2), each (N, 3, 3) camera-to-L, such that ``R_resection_i ~ R_nominal_i B``.

    Two estimates, with unit weights (the paper gives no precisions): the paper's small-angle least squares, its
    eq. (1)-(4) (:func:`iso.direct.boresight_small_angle`), and the rigorous average on SO(3)
    (:func:`iso.direct.boresight_rigorous`). The mount is already in Table 1, so M = I. Each comes with its
    a-posteriori sigma (sigma0 from the residuals of the ten pairs).
    """
    from iso.direct import RotationPairs, boresight_rigorous, boresight_small_angle

    pairs = RotationPairs(np.arange(len(R_nominal)), np.asarray(R_nominal, float), np.asarray(R_resection, float))
    out = {}
    for name, est in (("small_angle", boresight_small_angle(pairs, np.eye(3))),
                      ("rigorous", boresight_rigorous(pairs, np.eye(3), weighted=False))):
        out[name] = {"boresight_deg": np.asarray(est.boresight_deg, float).tolist(),
                     "sigma_deg": np.sqrt(np.diag(est.cov_deg2)).tolist()}
    return out


# ---------------------------------------------------------------------------------------------- reproduction
def reproduce(images, nominal_deg, printed_deg, resection_deg, boresight_deg=PAPER_BORESIGHT_DEG,
              agreement_deg=AGREEMENT_DEG) -> dict:
    """The comparison as a plain dict (what --json prints)."""
    R1 = rot_from_pok_deg(*nominal_deg.T)
    R_printed = rot_from_pok_deg(*printed_deg.T)
    R2 = apply_boresight(R1, boresight_from_paper_deg(*boresight_deg))
    computed = np.column_stack(pok_deg_from_rot(R2))
    diff = wrap_deg(printed_deg - computed)
    implied = implied_boresight_deg(R1, R_printed)
    median = np.median(implied, axis=0)
    rows, disagreeing = [], []
    for i, image in enumerate(images):
        bad = [{"column": f"{a}_deg", "difference_deg": float(diff[i, j])}
               for j, a in enumerate(ANGLES) if abs(diff[i, j]) > agreement_deg]
        disagreeing += [{"image": str(image), **b} for b in bad]
        rows.append({
            "image": str(image),
            "computed_deg": computed[i].tolist(),
            "printed_deg": printed_deg[i].tolist(),
            "difference_deg": diff[i].tolist(),
            "geodesic_deg": float(geodesic_angle_deg(R2[i], R_printed[i])),
            "agrees": not bad,
            "implied_boresight_deg": implied[i].tolist(),
            "implied_minus_median_deg": (implied[i] - median).tolist(),
        })
    least_squares = boresight_from_table_pairs(R1, rot_from_pok_deg(*resection_deg.T))
    return {
        "source": "Zhao & Qi (2008), Tables 1 and 2; data/paper/",
        "convention": "pok (paper phi-omega-kappa); R_c^L = R_b^L B, B = Ry_cn(ay) Rx(ax) Rz(az), exact",
        "boresight_deg": list(boresight_deg),
        "agreement_deg": agreement_deg,
        "n_rows": len(rows),
        "n_agree": sum(r["agrees"] for r in rows),
        "rows": rows,
        "disagreeing": disagreeing,
        "implied_boresight_median_deg": median.tolist(),
        "least_squares_boresight_deg": least_squares,
    }


def _print_text(result: dict) -> None:
    ax, ay, az = result["boresight_deg"]
    print(f"Zhao & Qi Table 1 -> Table 2 with the boresight (ax, ay, az) = ({ax}, {ay}, {az}) deg, exact, R1 B")
    print(f"{'image':>6} | {'computed phi, omega, kappa':>29} | {'Table 2 (printed)':>29} | "
          f"{'printed - computed':>29} | ok")
    for r in result["rows"]:
        c, p, d = (" ".join(f"{v:9.4f}" for v in r[k]) for k in ("computed_deg", "printed_deg", "difference_deg"))
        print(f"{r['image']:>6} | {c} | {p} | {d} | {'yes' if r['agrees'] else 'NO'}")
    print(f"\n{result['n_agree']} of {result['n_rows']} rows agree within {result['agreement_deg']} deg "
          f"in every angle.")
    for d in result["disagreeing"]:
        print(f"  image {d['image']}: printed {d['column']} differs by {d['difference_deg']:+.4f} deg")
    print("\nBoresight implied by each row, B_i = R1^T R2 (ax, ay, az) deg, and its deviation from the median:")
    for r in result["rows"]:
        b = " ".join(f"{v:9.4f}" for v in r["implied_boresight_deg"])
        dev = " ".join(f"{v:+8.4f}" for v in r["implied_minus_median_deg"])
        print(f"{r['image']:>6} | {b} | {dev}")
    print("median | " + " ".join(f"{v:9.4f}" for v in result["implied_boresight_median_deg"]))
    print("\nBoresight (ax, ay, az) deg from the ten Table 1 / resection pairs, beside the paper's whole-flight value:")
    for name, label in (("small_angle", "paper's least squares, eq. (1)-(4)"), ("rigorous", "rigorous, on SO(3)")):
        est = result["least_squares_boresight_deg"][name]
        values = " ".join(f"{v:+.4f} +/- {s:.4f}" for v, s in zip(est["boresight_deg"], est["sigma_deg"]))
        print(f"  {label:<36} {values}")
    print(f"  {'paper, whole flight':<36} " + " ".join(f"{v:+.4f}" for v in result["boresight_deg"]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DATA, help="folder with table1.csv and table2.csv")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    args = parser.parse_args(argv)
    try:
        result = reproduce(*read_tables(args.data))
    except InputError as exc:
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        _print_text(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
