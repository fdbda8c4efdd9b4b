#!/usr/bin/env python3
"""The method comparison of issue 6 on the bundled Anshun-like flights, printed as a table.

Runs ``iso compare data/anshun-calibration --production data/anshun-production`` (and, with ``--calibration-only``,
on the calibration flight itself) and prints per method the boresight +/- sigma, the check-point RMSE east, north,
up, 3D, CE90/LE90 and the mean attitude error against the truth; then the checks of the issue: raw > direct > ISO
in check-point RMSE, and the ISO-calibrated direct georeferencing within 1.5x of the true boresight.

    python3 scripts/compare_methods.py [--out DIR] [--calibration-only] [--quiet]
    python3 scripts/compare_methods.py --seeds 1-20 [--preset anshun] [--set key=value ...]

With ``--seeds``, it simulates the preset's calibration and production flights at each seed instead (in memory)
and prints one line per seed (3D RMSE per method, ISO / truth), then how often each check held and the spread of
the ISO / truth ratio: how much the bundled flights' numbers owe to their seed.

Exit code 0 when both checks hold (every seed with ``--seeds``), 1 when one does not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing iso
    sys.path.insert(0, str(ROOT))

from iso.commands.compare import format_table  # noqa: E402
from iso.compare import TruthRecord, compare_methods, read_truth  # noqa: E402
from iso.errors import InputError, IsoError  # noqa: E402
from iso.project import load_project  # noqa: E402
from iso.report import comparison_report, write_report  # noqa: E402

#: The issue's criterion on the ISO-calibrated direct georeferencing against the true boresight.
ISO_VS_TRUTH_FACTOR = 1.5


def _rmse(comp, name):
    m = comp.method(name)
    return None if m is None or m.failure else m.errors.stats["rmse_3d_m"]


def checks(comp) -> list[tuple[str, bool | None]]:
    raw, direct, iso, truth = (_rmse(comp, n) for n in ("raw", "direct", "iso", "truth"))
    order = None if None in (raw, direct, iso) else raw > direct > iso
    ratio = None if None in (iso, truth) else iso <= ISO_VS_TRUTH_FACTOR * truth
    text_ratio = "-" if None in (iso, truth) else f"{iso / truth:.2f}"
    return [("raw > direct > ISO in 3D check-point RMSE", order),
            (f"ISO within {ISO_VS_TRUTH_FACTOR}x of the true boresight (ratio {text_ratio})", ratio)]


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise InputError(f"seeds are integers or ranges a-b separated by commas, got {text!r}",
                             column="--seeds") from None
    return out


def seed_spread(preset_name: str, seeds: list[int], overrides: list[str], quiet: bool = True) -> int:
    """The comparison on freshly simulated flights, one per seed; prints the lines and the spread."""
    import numpy as np

    from iso.simulate import apply_overrides, preset, simulate

    settings = apply_overrides(preset(preset_name), overrides)
    held = np.zeros(2, dtype=int)
    ratios = []
    for seed in seeds:
        cal, prod = simulate(settings, seed), simulate(settings, seed, production=True)
        comp = compare_methods(cal.block, prod.block, calibration_truth=TruthRecord.from_simulation(cal),
                               production_truth=TruthRecord.from_simulation(prod),
                               methods=("raw", "direct", "iso", "truth"), quiet=quiet)
        rmse = {n: _rmse(comp, n) for n in ("raw", "direct", "iso", "truth")}
        result = [passed for _, passed in checks(comp)]
        held += [bool(r) for r in result]
        if rmse["iso"] is not None and rmse["truth"]:
            ratios.append(rmse["iso"] / rmse["truth"])
        cells = " ".join(f"{n} {'failed' if v is None else f'{v:7.3f}'}" for n, v in rmse.items())
        print(f"seed {seed:>5}: {cells}  ISO/truth {ratios[-1] if ratios else float('nan'):.2f}  "
              f"order {'yes' if result[0] else 'NO'}  ratio {'yes' if result[1] else 'NO'}")
    print(f"{len(seeds)} seeds: raw > direct > ISO held {held[0]}, ISO within {ISO_VS_TRUTH_FACTOR}x of truth held "
          f"{held[1]}; ISO/truth min {min(ratios):.2f}, median {np.median(ratios):.2f}, max {max(ratios):.2f}")
    return 0 if np.all(held == len(seeds)) else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default=str(ROOT / "data"), help="folder with anshun-calibration/ and "
                        "anshun-production/")
    parser.add_argument("--out", help="also write the report of each comparison under this folder")
    parser.add_argument("--calibration-only", action="store_true", help="also compare on the calibration flight")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--seeds", help="simulate at these seeds instead (e.g. 1-20 or 1,5,9)")
    parser.add_argument("--preset", default="anshun", help="the simulator preset of --seeds")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a simulator setting for --seeds (repeatable)")
    args = parser.parse_args(argv)
    try:
        if args.seeds:
            return seed_spread(args.preset, _seeds(args.seeds), args.set, quiet=True)
        cal_dir, prod_dir = Path(args.data) / "anshun-calibration", Path(args.data) / "anshun-production"
        cal, prod = load_project(cal_dir), load_project(prod_dir)
        runs = [("production", prod, prod_dir)] + ([("calibration", None, None)] if args.calibration_only else [])
        ok = True
        for label, block, folder in runs:
            comp = compare_methods(cal, block, calibration_truth=read_truth(cal_dir, cal),
                                   production_truth=None if block is None else read_truth(folder, block),
                                   quiet=args.quiet)
            print(f"== evaluated on the {label} flight ==")
            print(format_table(comp))
            for text, passed in checks(comp):
                print(f"  [{'yes' if passed else 'NO' if passed is False else 'n/a'}] {text}")
                ok = ok and bool(passed)
            out = Path(args.out) / label if args.out else Path(tempfile.mkdtemp(prefix="iso-compare-"))
            write_report(out, comparison_report(comp))
            print(f"  report: {out / 'report.html'}\n")
        return 0 if ok else 1
    except InputError as exc:
        print(f"compare_methods: error: {exc}", file=sys.stderr)
        return 2
    except IsoError as exc:
        print(f"compare_methods: failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
