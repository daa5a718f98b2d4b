"""``torcreep field``: friction along the track behind a wayside applicator."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from torcreep.cli._output import add_folder_options, folder_options
from torcreep.defaults import DEFAULTS, NOMINAL
from torcreep.studies._names import builtin_scenarios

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


def _csv_ints(text: str, name: str):
    if text.strip().lower() == "all":
        return "all"
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} = {text!r}: expected whole numbers such as "
                                         "1,10,100, or all") from None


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


#: (argparse dest, scenario section, key, option)
_OPTIONS = [
    ("product", "product", "name", "--product"),
    ("catalogue", "product", "catalogue", "--catalogue"),
    ("dose", "application", "dose", "--dose"),
    ("every", "application", "every", "--every"),
    ("first_pass", "application", "first_pass", "--first-pass"),
    ("last_pass", "application", "last_pass", "--last-pass"),
    ("pickup", "application", "pickup_efficiency", "--pickup"),
    ("passes", "traffic", "passes", "--passes"),
    ("load", "traffic", "load", "--load"),
    ("speed", "traffic", "speed", "--speed"),
    ("creepage", "traffic", "creepage", "--creepage"),
    ("lateral_creepage", "traffic", "lateral_creepage", "--lateral-creepage"),
    ("spin", "traffic", "spin", "--spin"),
    ("length", "track", "length", "--length"),
    ("wheel_radius", "geometry", "wheel_radius", "--wheel-radius"),
    ("rail_radius", "geometry", "rail_profile_radius", "--rail-radius"),
    ("mu_clean", "model", "mu_clean", "--mu-clean"),
    ("keep", "output", "keep", "--keep"),
    ("compare_patterns", "compare", "patterns", "--compare-patterns"),
]


def add_field_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("field", help="friction along the track behind a wayside applicator",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("study")
    g.add_argument("--scenario", metavar="FILE", help="a scenario TOML file or a built-in study "
                   f"({', '.join(builtin_scenarios())}); options below override it")
    g.add_argument("--out", metavar="DIR", required=True,
                   help="output folder: new, empty or one torcreep wrote before (its files from "
                        "the earlier run are replaced or removed)")
    add_folder_options(g)
    g = p.add_argument_group("product and application")
    g.add_argument("--product", help="product name: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid "
                   "or one from --catalogue (default FM-A)")
    g.add_argument("--catalogue", metavar="FILE", help="your own product catalogue (TOML)")
    g.add_argument("--dose", help="product per activation, e.g. 0.2g, 200mg, 3ml (a volume "
                   "uses the product's density); a plain number is kg "
                   f"(default {NOMINAL.dose * 1e3:g}g)")
    g.add_argument("--every", type=int, help="apply before every n-th axle (default 1)")
    g.add_argument("--first-pass", type=int, help="first axle that gets an application (default 1)")
    g.add_argument("--last-pass", type=int,
                   help="last axle that may get an application, 0 = no limit (default 0)")
    g.add_argument("--pickup", metavar="ETA",
                   help="share of the dose that lands in the running band, e.g. 0.9 or 90%% "
                        "(default 1)")
    g = p.add_argument_group("traffic and track (a number is SI; units such as 80kN, 36km/h, "
                             "5% are accepted)")
    g.add_argument("--passes", type=int, help=f"number of wheel passes (axles) (default {NOMINAL.passes})")
    g.add_argument("--length", help="track length behind the applicator, e.g. 300 or 1.5km [m] "
                   f"(default {NOMINAL.track_length:g})")
    g.add_argument("--load", help=f"vertical wheel load Q, e.g. 80kN [N] (default {NOMINAL.wheel_load:g})")
    g.add_argument("--speed", help=f"speed, e.g. 10 or 36km/h [m/s] (default {NOMINAL.speed:g})")
    g.add_argument("--creepage", help="longitudinal creepage, e.g. 0.05 or 5%% "
                   f"(default {NOMINAL.creepage:g})")
    g.add_argument("--lateral-creepage", help="lateral creepage, e.g. 0 or 0.1%% (default 0)")
    g.add_argument("--spin", help="spin creepage [1/m] (default 0)")
    g.add_argument("--wheel-radius", help="wheel rolling radius, e.g. 0.46 or 460mm [m] "
                   f"(default {DEFAULTS.wheel_radius:g})")
    g.add_argument("--rail-radius", help="rail head profile radius [m] "
                   f"(default {DEFAULTS.rail_profile_radius:.2f})")
    g.add_argument("--mu-clean", help="clean-rail friction coefficient "
                   f"(default {DEFAULTS.mu_clean:g})")
    g.add_argument("--layout", metavar="FILE",
                   help="track layout with lanes (TOML: a [track] table, or its keys at the top "
                   "level: rail, wander, seed, [[segments]]); runs the lane model")
    g.add_argument("--model", metavar="MODEL.toml",
                   help="apply the extensions a diagnosis found (its model.toml: [simulation], "
                   "and [lanes], which runs the lane model)")
    g = p.add_argument_group("output")
    g.add_argument("--keep", type=lambda t: _csv_ints(t, "--keep"),
                   help="passes whose profiles are written and plotted, e.g. 1,10,100 or all "
                   "(default: the last pass)")
    g.add_argument("--compare-products", metavar="A,B,..",
                   help="also compare these products on the same scenario (Figure 51)")
    g.add_argument("--compare-creepages", metavar="C1,C2,..",
                   help="also compare these creepages, e.g. 1%%,5%% (Figure 48)")
    g.add_argument("--compare-patterns", type=_patterns, metavar="DOSE/EVERY,..",
                   help="also compare application patterns, e.g. 0.05g/1,0.2g/4 (Figure 52)")
    g.add_argument("--fig-format", choices=("png", "svg", "pdf"), default="png",
                   help="figure format (default png, 200 dpi)")
    g.add_argument("--format", choices=("csv", "parquet"), default="csv", dest="table_format",
                   help="profiles and summary as CSV (default) or Parquet (needs pyarrow: "
                        "pip install 'torcreep[studies]')")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress (default: on for long runs): a bar on a terminal, a "
                   "line every 10 s in a log (TORCREEP_PROGRESS_INTERVAL)")
    p.set_defaults(func=_cmd_field)
    return p


def _overrides(args) -> tuple[dict, dict]:
    """The scenario keys the options set, and what the user calls each ("--creepage")."""
    o: dict = {}
    names: dict = {}

    def put(section, key, value, option):
        if value is not None:
            o.setdefault(section, {})[key] = value
            names[f"{section}.{key}"] = option

    for dest, section, key, option in _OPTIONS:
        put(section, key, getattr(args, dest), option)
    if getattr(args, "layout", None):  # a lateral layout: [track] keys (and [lanes])
        from torcreep._validation import read_toml

        doc = read_toml(args.layout, "layout")
        track = dict(doc.get("track", {k: v for k, v in doc.items() if k != "lanes"}))
        tr = o.setdefault("track", {})
        for k, v in track.items():
            tr.setdefault(k, v)  # --length on the command line wins over the file's length
        if "lanes" in doc:
            o["lanes"] = dict(doc["lanes"])
    if args.compare_products:
        put("compare", "products", [t.strip() for t in args.compare_products.split(",") if t.strip()],
            "--compare-products")
    if args.compare_creepages:
        put("compare", "creepages", [t.strip() for t in args.compare_creepages.split(",")
                                     if t.strip()], "--compare-creepages")
    if args.model:
        from torcreep.sim.extensions import field_lanes, read_model_file, read_model_lanes

        ext = read_model_file(args.model)
        o["extensions"] = {k: v for k, v in vars(ext).items() if v is not None}
        lanes = read_model_lanes(args.model)  # edge transfer: the lanes it was found on
        if lanes:  # over the layout's [lanes] (the diagnosis's finding wins)
            o["lanes"] = {**o.get("lanes", {}), **field_lanes(lanes)}
    return o, names


#: at most this many kept passes get a console line each
MAX_PASS_LINES = 12


def _cmd_field(args) -> int:
    from torcreep._files import atomic_output
    from torcreep.studies.run import run_study, transfer_end, write_outputs
    from torcreep.studies.scenario import describe_pattern, load_study, study_from_dict

    overrides, names = _overrides(args)
    if args.scenario:
        study = load_study(args.scenario, overrides, names=names)
    else:
        study = study_from_dict(overrides, where="", names=names)
    if study.lanes is not None:
        from torcreep.studies.curves import check_lane_study

        check_lane_study(study)  # comparisons: refused before the computation
    if args.table_format == "parquet":
        from torcreep._extras import require

        require("pyarrow")  # before the computation: a missing extra is one line, at once
    out = Path(args.out)
    folder = dict(folder_options(args), names=_output_names(args, study.lanes is not None))
    if study.lanes is not None:
        with atomic_output(out, **folder) as tmp:  # checks --out before the computation
            lines = _run_lanes(study, tmp, args)
        print("\n".join(lines))
        _print_written(tmp, args.out)
        return 0
    from torcreep.sim._fastloop import import_numba_without_scipy
    from torcreep.sim.field import load_engine

    import_numba_without_scipy()  # a short run: scipy's import would be a tenth of it

    with atomic_output(out, **folder) as tmp:  # checks --out before the computation
        load_engine("auto", study.scenario.product)  # compiling is not part of the rate below
        t_sim = time.perf_counter()
        result, comparisons = run_study(study, args.progress)
        t_sim = time.perf_counter() - t_sim
        write_outputs(study, result, tmp, table_format=args.table_format)
        from torcreep.viz.study import draw_study  # matplotlib: after the computation

        draw_study(study, result, comparisons, tmp, fig_format=args.fig_format)
    sc, lg = study.scenario, result.ledger
    volume = study.source["application"]["dose"]
    from torcreep._units import is_volume

    how = (f" ({str(volume).strip()} at {sc.product.density:g} kg/m^3"
           + (", the assumed density)" if sc.product.density == _default_density() else ")")
           if is_volume(volume) else "")
    print(f"{sc.product.name}: {describe_pattern(sc.applicator, sc.traffic.n_passes)}{how}, "
          f"{sc.traffic.n_passes} passes over {sc.n_points} points ({_track_text(sc)})")
    for note in study.notes:
        print(f"  note: {note}")
    rows = list(range(len(result.kept_passes)))
    if len(rows) > MAX_PASS_LINES:
        half = MAX_PASS_LINES // 2
        print(f"  {len(rows)} kept passes; the first and last {half} (all in profiles.{args.table_format}):")
        rows = rows[:half] + [None] + rows[-half:]
    for row in rows:
        if row is None:
            print("  ...")
            continue
        p, mu = result.kept_passes[row], result.mu[row]
        print(f"  pass {p:>6}: friction {mu.min():.3f} (lowest) to {mu.max():.3f}, "
              f"mean {mu.mean():.3f}; rail product falls below 10 % at "
              f"{transfer_end(result, row):.0f} m")
    for kind, runs in comparisons.items():  # each compared product, creepage or pattern
        for label, r in runs:
            mu = r.mu[-1]
            print(f"  {_COMPARED[kind]} {label}: pass {r.kept_passes[-1]}: friction "
                  f"{mu.min():.3f} (lowest) to {mu.max():.3f}, mean {mu.mean():.3f}")
    print(f"  ledger: applied {lg['applied_kg'] * 1e3:.4g} g = on rail {lg['on_rail_kg'] * 1e3:.4g} g"
          f" + consumed {lg['consumed_kg'] * 1e3:.4g} g + carried off "
          f"{lg['carried_off_kg'] * 1e3:.4g} g (closure {lg['closure_rel']:.1e})")
    _print_written(tmp, args.out)
    work = sc.traffic.n_passes * sc.n_points * (1 + sum(len(r) for r in comparisons.values()))
    if t_sim > 1.0 or work >= 1e7:  # a rate worth reading: not for a quick run
        print(f"  simulated {work:.3g} interactions in {t_sim:.2f} s "
              f"({work / t_sim:.3g} interactions/s)")
    return 0


#: what the summary calls one run of each kind of comparison
_COMPARED = {"products": "compared product", "creepages": "compared", "patterns": "pattern"}


def _track_text(sc) -> str:
    """``298 m`` of track, saying so when the points stop short of the track length asked."""
    last, asked = float(sc.x[-1]), float(sc.track_length)
    if asked - last <= 1e-9 * max(1.0, asked):
        return f"{last:.0f} m"
    return (f"{last:.1f} m: the last point before the track length {asked:g} m, the points "
            f"being one wheel circumference, {sc.geometry.dx:.3g} m, apart")


def _output_names(args, lanes: bool) -> list[str]:
    """The files a run will write that are known before it (checked against foreign files)."""
    tf, ff = args.table_format, args.fig_format
    names = [f"profiles.{tf}", f"summary.{tf}", "ledger.json", "scenario.toml",
             f"track.{ff}", f"damage.{ff}"]
    return names + ([f"lanes.{tf}", f"lanes.{ff}"] if lanes else [f"passes.{ff}"])


def _run_lanes(study, tmp, args) -> list[str]:
    """The lane model's run, written into ``tmp`` (inside ``atomic_output``); its console lines."""
    from torcreep.studies.curves import run_lane_study, survey_friction, write_lane_outputs

    t_sim = time.perf_counter()
    runs = run_lane_study(study)
    t_sim = time.perf_counter() - t_sim
    write_lane_outputs(study, runs, tmp, table_format=args.table_format)
    from torcreep.viz.study import draw_lane_study  # matplotlib: after the computation

    draw_lane_study(study, runs, tmp, fig_format=args.fig_format)
    sc, lg = study.scenario, runs["study"].ledger
    nl = study.lanes.edges.size - 1
    lines = [f"{sc.product.name}: {sc.applicator.dose * 1e3:g} g every {sc.applicator.every} "
             f"axle(s), {sc.traffic.n_passes} passes over {sc.n_points} points x {nl} lanes "
             f"({_track_text(sc)}), edge share {study.lanes.edge_share:g}"]
    lines += [f"  note: {note}" for note in study.notes]
    mu_clean = sc.polach.mu0
    for label, r in runs.items():
        mu = survey_friction(r)
        marks = ", ".join(f"{x:.0f} m: {mu_clean - mu[min(r.x.searchsorted(x), mu.size - 1)]:.3f}"
                          for x in (100, 300, 600, 1000, 1500, 1900) if x <= r.x[-1])
        lines.append(f"  {label:>16}: friction reduction (mean of kept passes) at {marks}")
    lines.append(f"  ledger: applied {lg['applied_kg'] * 1e3:.4g} g = on rail "
                 f"{lg['on_rail_kg'] * 1e3:.4g} g + consumed {lg['consumed_kg'] * 1e3:.4g} g + "
                 f"carried off {lg['carried_off_kg'] * 1e3:.4g} g (closure {lg['closure_rel']:.1e})")
    work = sum(r.lane_interactions for r in runs.values())
    lines.append(f"  simulated {work:.3g} lane-interactions (covered lanes) in {t_sim:.2f} s "
                 f"({work / t_sim:.3g}/s, {len(runs)} runs, compile time included on a first run)")
    return lines


def _print_written(tmp, out) -> None:
    print(f"  wrote {', '.join(str(p.name) for p in tmp.written)} to {out}")
    if tmp.removed:
        print(f"  removed {', '.join(p.name for p in tmp.removed)} (from an earlier run, not "
              "written this time)")


def _default_density() -> float:
    return DEFAULTS.product_density
