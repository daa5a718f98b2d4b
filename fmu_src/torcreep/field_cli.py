"""``torcreep field``: friction along the track behind a wayside applicator."""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
import tomli_w

from ._files import atomic_output
from .field import FieldResult, simulate_field
from .scenario import Study, builtin_scenarios, load_study, parse_mass, study_from_dict, study_to_dict

__all__ = ["add_field_parser", "run_study", "write_outputs"]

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
        from .extensions import read_model_file

        ext = read_model_file(args.model)
        o["extensions"] = {k: v for k, v in vars(ext).items() if v is not None}
    return o


def run_study(study: Study, progress: bool | None = None):
    """Run a study: the scenario and its comparisons.

    Returns
    -------
    (result, comparisons) : FieldResult, dict
        ``comparisons`` maps "products" / "creepages" / "patterns" to lists of
        (label, FieldResult).
    """
    sc = study.scenario
    work = sc.traffic.n_passes * sc.n_points
    show = progress if progress is not None else work > 5_000_000
    result = simulate_field(sc, keep=study.keep, progress=show)
    comparisons: dict = {}
    keep = study.compare_keep
    if study.compare_products:
        from .catalogue import get_product

        cat = study.source["product"]["catalogue"] or None
        comparisons["products"] = [
            (name, simulate_field(study.variant(product=get_product(name, cat)), keep=keep,
                                  summaries=False, progress=show))
            for name in study.compare_products]
    if study.compare_creepages:
        from dataclasses import replace

        comparisons["creepages"] = [
            (f"creepage {c * 100:g} %",
             simulate_field(study.variant(traffic=replace(sc.traffic, cx=c)), keep=keep,
                            summaries=False, progress=show))
            for c in study.compare_creepages]
    if study.compare_patterns:
        comparisons["patterns"] = [
            (label, simulate_field(study.variant(applicator=app), keep=keep, summaries=False,
                                   progress=show))
            for label, app in study.compare_patterns]
    return result, comparisons


def _write_profiles(path: Path, r: FieldResult):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["pass", "x_m", "mu", "adhesion", "m_rail_kg", "m_wheel_kg"])
        for row, p in enumerate(r.kept_passes):
            for i, x in enumerate(r.x):
                w.writerow([p, f"{x:.6g}", f"{r.mu[row, i]:.12g}", f"{r.adhesion[row, i]:.12g}",
                            f"{r.m_rail[row, i]:.12g}", f"{r.m_wheel[row, i]:.12g}"])


def _write_summary(path: Path, r: FieldResult):
    s = r.summary
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        cols = ["applied_kg", "mu_mean", "mu_min", "mu_end", "consumed_kg", "carried_off_kg"]
        w.writerow(["pass"] + cols)
        for j in range(len(s["mu_mean"])):
            w.writerow([j + 1] + [f"{s[c][j]:.12g}" for c in cols])


def write_outputs(study: Study, result: FieldResult, comparisons: dict, out: Path) -> list[Path]:
    """Write every output into ``out`` atomically: all files or none.

    Files are written into a temporary folder beside ``out`` and moved in
    only when all are complete; on any error the temporary folder is removed
    and ``out`` is left as it was.
    """
    from .figures import plot_curves, plot_passes, plot_track

    mu_clean = study.scenario.polach.mu0
    name = study.name or study.scenario.product.name
    with atomic_output(out) as tmp:
        _write_profiles(tmp / "profiles.csv", result)
        _write_summary(tmp / "summary.csv", result)
        (tmp / "ledger.json").write_text(json.dumps(dict(result.ledger), indent=2) + "\n")
        with open(tmp / "scenario.toml", "wb") as fh:
            tomli_w.dump(study_to_dict(study), fh)
        plot_track(result, tmp / "track.png", mu_clean=mu_clean,
                   title=f"{name}: {study.scenario.product.name}, "
                         f"{study.scenario.applicator.dose * 1e3:g} g every "
                         f"{study.scenario.applicator.every} axle(s)")
        plot_passes(result, tmp / "passes.png", mu_clean=mu_clean,
                    title=f"{name}: friction along the track for selected passes")
        titles = {"products": "products compared", "creepages": "creepages compared",
                  "patterns": "application patterns compared"}
        for kind, runs in comparisons.items():
            curves = [(f"{label}, pass {p}", r.x, r.mu[row]) for label, r in runs
                      for row, p in enumerate(r.kept_passes)]
            plot_curves(curves, tmp / f"{kind}.png", f"{name}: {titles[kind]}", mu_clean=mu_clean)
    return tmp.written


def transfer_end(result: FieldResult, row: int = -1, share: float = 0.1) -> float:
    """Distance where the rail holds less than ``share`` of its product at the applicator. [m]"""
    rail = result.m_rail[row]
    if rail[0] <= 0:
        return 0.0
    below = np.nonzero(rail < share * rail[0])[0]
    return float(result.x[below[0]]) if below.size else float(result.x[-1])


def _cmd_field(args) -> int:
    overrides = _overrides(args)
    if args.scenario:
        study = load_study(args.scenario, overrides)
    else:
        study = study_from_dict(overrides, where="command line")
    from .field import _load_engine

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
