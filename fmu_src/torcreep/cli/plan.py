"""``torcreep plan``: the least product that keeps friction in a band at one site."""

from __future__ import annotations

import argparse

from torcreep.cli.sweep import add_dask_arguments

__all__ = ["add_plan_parser"]

HELP = """\
Plan one applicator site: the dose per activation and the interval (every
n-th axle), within the applicator's limits, that dispense the least product
while friction stays inside a target band over given zones for a given share
of the axles. Runs a grid over dose x interval (then bisection on the dose)
through the sweep machinery on Dask.

PLAN.toml is a study file (site, product, traffic mix: docs/studies.md) with a
[plan] table: band, zones, share, dose = [lowest, highest], every =
[shortest, longest], dose_steps, every_step, refine. Options below override it.

Writes to --out: plan.json (the choice), points.csv (every point evaluated),
feasible.png (the feasible region over dose x interval), tradeoff.png (least
product against the share of axles in the band) and sweep/ (the runs; a rerun
reuses them).

Exit codes: 0 a choice was found, 1 bad input, 3 no choice meets the target.

Example:
  torcreep plan docs/examples/studies/plan_curve.toml --out out/plan
  torcreep plan site.toml --band 0.25,0.35 --zones 200-600 --share 0.9 --out out/p
"""


def _floats(text: str, name: str, n: int) -> list[float]:
    try:
        v = [float(t) for t in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} = {text!r}: expected {n} numbers such as 0.25,0.35")
    if len(v) != n:
        raise argparse.ArgumentTypeError(f"{name} = {text!r}: expected {n} numbers")
    return v


def _zones(text: str) -> list[list[float]]:
    out = []
    for item in text.split(","):
        a, sep, b = item.strip().partition("-")
        try:
            if not sep:
                raise ValueError
            out.append([float(a), float(b)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"--zones item {item!r}: expected START-END in m "
                                             "such as 200-600") from None
    return out


def add_plan_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("plan", help="least-product dose and interval keeping friction in a band",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("plan", metavar="PLAN.toml", help="the site and the [plan] target")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    g = p.add_argument_group("target (over [plan])")
    g.add_argument("--band", type=lambda t: _floats(t, "--band", 2), metavar="LOW,HIGH",
                   help="friction band, e.g. 0.25,0.35")
    g.add_argument("--zones", type=_zones, metavar="START-END,..",
                   help="zones in m from the applicator, e.g. 200-600")
    g.add_argument("--share", type=float, help="share of the axles that must see the band (0-1)")
    g.add_argument("--dose", metavar="LOW,HIGH", help="dose limits per activation, e.g. '1 ml,5 ml'")
    g.add_argument("--every", type=lambda t: [int(x) for x in _floats(t, "--every", 2)],
                   metavar="SHORTEST,LONGEST", help="interval limits in axles, e.g. 8,24")
    g.add_argument("--dose-steps", type=int, help="grid points over the dose")
    g.add_argument("--refine", type=int, help="bisection rounds on the dose")
    g = p.add_argument_group("running")
    add_dask_arguments(g)
    p.set_defaults(func=_cmd_plan)
    return p


def _cmd_plan(args) -> int:
    from torcreep.studies.plan import load_plan, plan, plan_from_dict

    doc, target, names, base_dir = load_plan(args.plan)
    over = {"band": args.band, "zones": args.zones, "share": args.share, "every": args.every,
            "dose_steps": args.dose_steps, "refine": args.refine,
            "dose": [t.strip() for t in args.dose.split(",")] if args.dose else None}
    over = {k: v for k, v in over.items() if v is not None}
    if over:
        doc = dict(doc, plan=dict(doc["plan"], **over))
        target, names = plan_from_dict(doc, f"plan '{args.plan}'")
    res = plan(doc, target, args.out, names=names, base_dir=base_dir, scheduler=args.scheduler,
               workers=args.workers, batch=args.batch, progress=args.progress,
               where=f"plan '{args.plan}'")
    print(f"plan: {res.message}")
    print(f"  {len(res.points)} points evaluated; wrote {', '.join(p.name for p in res.written)} "
          f"to {args.out}")
    return 0 if res.feasible else 3
