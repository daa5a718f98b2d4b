"""``torcreep field``: friction along the track behind a wayside applicator."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from torcreep.studies.scenario import builtin_scenarios, load_study, parse_mass, study_from_dict

__all__ = ["add_field_parser"]

HELP = """\
Simulate wheels rolling over the rail behind a wayside top-of-rail applicator.

The rail is cut into points one wheel circumference apart (2*pi*0.46 m = 2.89 m
by default), starting at the applicator. Before the chosen axles the
applicator puts a dose of product on the rail at the first point; each wheel
picks product up, carries it on and lays it down again further along, and
every wheel/rail contact consumes some of it (FRA report, section 4).

Writes to --out: profiles.csv (friction, adhesion and product mass along the
track for the kept passes), summary.csv (one line per pass), ledger.json
(where the applied product went), scenario.toml (the full study, to rerun
with --scenario) and PNG figures in the report's style.

Examples:
  torcreep field --product FM-A --dose 0.2g --every 1 --passes 100 --length 300 \\
                 --load 80000 --speed 10 --creepage 0.05 --out out/fm-a
  torcreep field --scenario fig52 --out out/fig52       (a built-in study)
  torcreep field --scenario my_study.toml --passes 500 --out out/longer
"""


def _csv_ints(text: str, name: str) -> list[int]:
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} = {text!r}: expected whole numbers such as 1,10,100")


def _patterns(text: str) -> list[dict]:
    out = []
    for item in text.split(","):
        dose, _, every = item.strip().partition("/")
        try:
            out.append({"dose": dose, "every": int(every or 1)})
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--compare-patterns item {item!r}: expected DOSE/EVERY such as 0.2g/4") from None
    return out


def add_field_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("field", help="friction along the track behind a wayside applicator",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("study")
    g.add_argument("--scenario", metavar="FILE", help="a scenario TOML file or a built-in study "
                   f"({', '.join(builtin_scenarios())}); options below override it")
    g.add_argument("--out", metavar="DIR", required=True, help="output folder (created or updated)")
    g = p.add_argument_group("product and application")
    g.add_argument("--product", help="product name: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid "
                   "or one from --catalogue (default FM-A)")
    g.add_argument("--catalogue", metavar="FILE", help="your own product catalogue (TOML)")
    g.add_argument("--dose", help="product per activation, e.g. 0.2g, 2e-4kg, 200mg; "
                   "a plain number is kg (default 0.2g)")
    g.add_argument("--every", type=int, help="apply before every n-th axle (default 1)")
    g.add_argument("--first-pass", type=int, help="first axle that gets an application (default 1)")
    g.add_argument("--last-pass", type=int,
                   help="last axle that may get an application, 0 = no limit (default 0)")
    g.add_argument("--pickup", type=float, metavar="ETA",
                   help="share of the dose that lands in the running band, 0-1 (default 1)")
    g = p.add_argument_group("traffic and track")
    g.add_argument("--passes", type=int, help="number of wheel passes (axles) (default 100)")
    g.add_argument("--length", type=float, help="track length behind the applicator [m] "
                   "(default 300)")
    g.add_argument("--load", type=float, help="vertical wheel load Q [N] (default 80000)")
    g.add_argument("--speed", type=float, help="speed [m/s] (default 10)")
    g.add_argument("--creepage", type=float, help="longitudinal creepage, e.g. 0.05 for 5 %% "
                   "(default 0.05)")
    g.add_argument("--lateral-creepage", type=float, help="lateral creepage (default 0)")
    g.add_argument("--spin", type=float, help="spin creepage [1/m] (default 0)")
    g.add_argument("--wheel-radius", type=float, help="wheel rolling radius [m] (default 0.46)")
    g.add_argument("--rail-radius", type=float, help="rail head profile radius [m] (default 0.30)")
    g.add_argument("--mu-clean", type=float, help="clean-rail friction coefficient (default 0.58)")
    g.add_argument("--model", metavar="MODEL.toml",
                   help="apply the extensions a diagnosis found (its model.toml, [simulation])")
    g = p.add_argument_group("output")
    g.add_argument("--keep", type=lambda t: _csv_ints(t, "--keep"),
                   help="passes whose profiles are written and plotted, e.g. 1,10,100 "
                   "(default: the last pass)")
    g.add_argument("--compare-products", metavar="A,B,..",
                   help="also compare these products on the same scenario (Figure 51)")
    g.add_argument("--compare-creepages", metavar="C1,C2,..",
                   help="also compare these creepages (Figure 48)")
    g.add_argument("--compare-patterns", type=_patterns, metavar="DOSE/EVERY,..",
                   help="also compare application patterns, e.g. 0.05g/1,0.2g/4 (Figure 52)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: on for long runs)")
    p.set_defaults(func=_cmd_field)
    return p


def _overrides(args) -> dict:
    o: dict = {}

    def put(section, key, value):
        if value is not None:
            o.setdefault(section, {})[key] = value

    put("product", "name", args.product)
    put("product", "catalogue", args.catalogue)
    if args.dose is not None:
        put("application", "dose", parse_mass(args.dose, "dose"))
    put("application", "every", args.every)
    put("application", "first_pass", args.first_pass)
    put("application", "last_pass", args.last_pass)
    put("application", "pickup_efficiency", args.pickup)
    put("traffic", "passes", args.passes)
    put("traffic", "load", args.load)
    put("traffic", "speed", args.speed)
    put("traffic", "creepage", args.creepage)
    put("traffic", "lateral_creepage", args.lateral_creepage)
    put("traffic", "spin", args.spin)
    put("track", "length", args.length)
    put("geometry", "wheel_radius", args.wheel_radius)
    put("geometry", "rail_profile_radius", args.rail_radius)
    put("model", "mu_clean", args.mu_clean)
    put("output", "keep", args.keep)
    if args.compare_products:
        put("compare", "products", [t.strip() for t in args.compare_products.split(",") if t.strip()])
    if args.compare_creepages:
        try:
            put("compare", "creepages", [float(t) for t in args.compare_creepages.split(",")])
        except ValueError:
            raise ValueError(f"compare-creepages = {args.compare_creepages!r}: expected numbers "
                             "such as 0.01,0.05") from None
    put("compare", "patterns", args.compare_patterns)
    if args.model:
        from torcreep.sim.extensions import read_model_file

        ext = read_model_file(args.model)
        o["extensions"] = {k: v for k, v in vars(ext).items() if v is not None}
    return o






def _cmd_field(args) -> int:
    from torcreep.studies.run import run_study, transfer_end, write_outputs

    overrides = _overrides(args)
    if args.scenario:
        study = load_study(args.scenario, overrides)
    else:
        study = study_from_dict(overrides, where="command line")
    from torcreep.sim.field import _load_engine

    _load_engine("auto", study.scenario.product)  # not part of the rate below
    t_sim = time.perf_counter()
    result, comparisons = run_study(study, args.progress)
    t_sim = time.perf_counter() - t_sim
    written = write_outputs(study, result, comparisons, Path(args.out))
    sc, lg = study.scenario, result.ledger
    print(f"{sc.product.name}: {sc.applicator.dose * 1e3:g} g every {sc.applicator.every} axle(s), "
          f"{sc.traffic.n_passes} passes over {sc.n_points} points ({sc.x[-1]:.0f} m)")
    for row, p in enumerate(result.kept_passes):
        mu = result.mu[row]
        print(f"  pass {p:>6}: friction {mu.min():.3f} (lowest) to {mu.max():.3f}, "
              f"mean {mu.mean():.3f}; rail product falls below 10 % at "
              f"{transfer_end(result, row):.0f} m")
    print(f"  ledger: applied {lg['applied_kg'] * 1e3:.4g} g = on rail {lg['on_rail_kg'] * 1e3:.4g} g"
          f" + consumed {lg['consumed_kg'] * 1e3:.4g} g + carried off "
          f"{lg['carried_off_kg'] * 1e3:.4g} g (closure {lg['closure_rel']:.1e})")
    print(f"  wrote {', '.join(str(p.name) for p in written)} to {args.out}")
    work = sc.traffic.n_passes * sc.n_points * (1 + sum(len(r) for r in comparisons.values()))
    if t_sim > 1.0 or work >= 1e7:  # a rate worth reading: not for a quick run
        print(f"  simulated {work:.3g} interactions in {t_sim:.2f} s "
              f"({work / t_sim:.3g} interactions/s)")
    return 0
