"""``torcreep sensitivity``: Sobol indices of a study's metrics (SALib, on Dask)."""

from __future__ import annotations

import argparse

from torcreep.cli.sweep import add_dask_arguments

__all__ = ["add_sensitivity_parser"]

HELP = """\
Sobol sensitivity indices (first order S1 and total ST, SALib) of a
scenario's metrics to the product parameters of the report's Tables 7 and 8
and to traffic, within the ranges you state. The N (D + 2) scenarios of
Saltelli's design run through the sweep machinery on Dask.

FILE.toml is a study file with one scenario and a [sensitivity] table:
samples (N, a power of 2), seed, metrics, product_relative (every non-zero
Table 7/8 parameter +- that share) and [sensitivity.parameters] with explicit
ranges ("product.km" = [1.2e-4, 2e-4], "traffic.load_factor" = [0.8, 1.2]).

Writes to --out: sobol.csv, sobol.json, sensitivity.png and sweep/ (the runs).

Example:
  torcreep sensitivity docs/examples/studies/sensitivity.toml --out out/sobol
"""


def add_sensitivity_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sensitivity", help="Sobol indices of study metrics to Table 7/8 and traffic",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE.toml", help="the base scenario and [sensitivity]")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--samples", type=int, metavar="N", help="N of the design (power of 2)")
    g = p.add_argument_group("running")
    add_dask_arguments(g)
    p.set_defaults(func=_cmd_sensitivity)
    return p


def _cmd_sensitivity(args) -> int:
    import dataclasses

    from torcreep.studies.sensitivity import load_sensitivity, sensitivity

    spec, names, base, base_dir = load_sensitivity(args.file)
    if args.samples:
        spec = dataclasses.replace(spec, samples=args.samples)
    res = sensitivity(spec, base, args.out, names=names, base_dir=base_dir,
                      scheduler=args.scheduler, workers=args.workers, batch=args.batch,
                      progress=args.progress, where=f"sensitivity '{args.file}'")
    print(f"sensitivity: {res.n_runs} scenarios, {len(res.names)} parameters")
    for m, ind in res.indices.items():
        if m in res.constant:
            print(f"  {m}: constant over the design")
            continue
        order = sorted(range(len(res.names)), key=lambda i: -ind["ST"][i])[:4]
        print(f"  {m}: largest total effects " + ", ".join(
            f"{res.names[i]} ST {ind['ST'][i]:.2f} (S1 {ind['S1'][i]:.2f})" for i in order))
    print(f"  wrote {', '.join(p.name for p in res.written)} to {args.out}")
    return 0
