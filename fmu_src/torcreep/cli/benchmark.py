"""``torcreep benchmark``: catalogue products side by side at the reference condition."""

from __future__ import annotations

import argparse
from pathlib import Path

from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError

__all__ = ["add_benchmark_parser"]

HELP = """\
Put catalogue products side by side at the benchmark's reference condition:
the SUROS twin-disc condition 1 (p0 = 1500 MPa, cx = 1 %) after one dose of
0.05 g (the control test's) times the rig factor 5 (Eq. 10). For each: the
friction reached (Eq. 8), the cycles until friction has recovered 90 % of its
drop, the consumption in the first cycle (Eq. 3) and the cycles to consume 90 %
of the dose. Products of a --catalogue file with standard errors and a
correlation matrix (torcreep calibrate's product.toml) get 95 % intervals.

Examples:
  torcreep benchmark                                   (the five Table 7 products)
  torcreep benchmark FM-A FM-B FM-X --catalogue out/fm-x/product.toml --out out/bench
"""


def _mass(text: str) -> float:
    from torcreep.studies.scenario import parse_mass

    try:
        return parse_mass(text, "dose")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _cmd(args) -> int:
    from torcreep.calibration.benchmark import REFERENCE_CONDITION, benchmark, catalogue_uncertainty
    from torcreep.calibration.report import benchmark_table, write_benchmark
    from torcreep.products.catalogue import load_catalogue

    cat = load_catalogue(args.catalogue)
    names = args.products or list(cat)
    unknown = [n for n in names if n not in cat]
    if unknown:
        raise TorcreepInputError(f"product = {unknown[0]!r} is not in the catalogue; known products: "
                                 f"{', '.join(cat)}")
    condition = dict(REFERENCE_CONDITION)
    for key in ("p0", "creepage", "dose", "rig_factor"):
        if getattr(args, key) is not None:
            condition[key] = getattr(args, key)
    unc = catalogue_uncertainty(args.catalogue) if args.catalogue else {}
    rows = benchmark([cat[n] for n in names], uncertainty=unc, **condition)
    print(benchmark_table(rows, condition), end="")
    if args.out:
        written = write_benchmark(rows, Path(args.out), condition,
                                  highlight=tuple(n for n in names if n in unc))
        print(f"wrote {', '.join(p.name for p in written)} to {args.out}")
    return 0


def add_benchmark_parser(sub) -> None:
    p = sub.add_parser("benchmark", help="catalogue products side by side at the reference "
                       "condition", description=HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("products", nargs="*", metavar="NAME",
                   help="catalogue names (default: every product of the catalogue)")
    p.add_argument("--catalogue", metavar="FILE", help="your own product catalogue (TOML), "
                   "such as torcreep calibrate's product.toml")
    p.add_argument("--out", metavar="DIR", help="also write benchmark.md, benchmark.csv and "
                   "benchmark.png here")
    p.add_argument("--dose", type=_mass, help="weighed dose, e.g. 0.05g (default 0.05 g)")
    p.add_argument("--p0", type=float, help="peak pressure [Pa] (default 1.5e9)")
    p.add_argument("--creepage", type=float, help="creepage, 0.01 for 1 %% (default 0.01)")
    p.add_argument("--rig-factor", type=float, help=f"twin-disc factor on the dose (default {DEFAULTS.rig_factor:g})")
    p.set_defaults(func=_cmd)
