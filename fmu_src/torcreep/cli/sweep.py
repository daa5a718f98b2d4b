"""``torcreep sweep``: a study of many field scenarios on Dask, results as a Parquet dataset."""

from __future__ import annotations

import argparse

__all__ = ["add_sweep_parser", "add_dask_arguments"]

HELP = """\
Run a study: many field scenarios (sites x products x doses x intervals x
traffic mixes x layouts) on Dask, one Parquet row of summary metrics each.

STUDY.toml lists the axes in [grid] (and/or rows in [[scenarios]]); doses in
the units of practice ("3 ml", "2 g" per activation, "0.3 L per 1000 axles");
traffic mixes from a consist file and a timetable. The layout is described in
docs/studies.md.

Writes to --out: results/part-<hash>.parquet (the Parquet dataset: one file per
task of about a second of work, a row per distinct scenario), results.parquet (the
study's table, a row per scenario in order), manifest.json, and on request
profiles/<hash>.parquet and scenarios/<hash>.toml (rerun one with
torcreep field --scenario). A rerun skips the scenarios already done; a
scenario that fails is a row with its error and never stops the study.

By default a Dask LocalCluster runs on this machine (one worker per core):
threads of this command where most scenarios share a track, traffic, product and
model with a vector's worth of others (they run together in one compiled call
that releases Python's lock; the cluster is ready in under a second), worker
processes otherwise (--threads, --processes choose). A worker process that dies
is replaced and its task run again; threads stop with the command (run it again
to resume). With --scheduler the study runs on an existing cluster; its workers
must be able to import torcreep (e.g. PYTHONPATH=.../fmu_src dask worker ADDRESS).

Examples:
  torcreep sweep docs/examples/studies/network.toml --out out/network
  torcreep sweep study.toml --out out/s --scheduler tcp://127.0.0.1:8786
"""


def add_dask_arguments(g) -> None:
    """The Dask options shared by sweep, plan and sensitivity."""
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                   "(default: a LocalCluster on this machine)")
    g.add_argument("--workers", type=int, metavar="N",
                   help="LocalCluster workers (default: one per core)")
    g.add_argument("--batch", type=int, metavar="N",
                   help="scenarios per Dask task (default: balanced by work)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress (default: on): a bar on a terminal, a line every 10 s "
                   "in a log (TORCREEP_PROGRESS_INTERVAL)")


def add_sweep_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="a study of many field scenarios on Dask (Parquet results)",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", metavar="STUDY.toml", help="the study file")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (created or resumed)")
    g = p.add_argument_group("running")
    add_dask_arguments(g)
    mode = g.add_mutually_exclusive_group()
    mode.add_argument("--processes", dest="processes", action="store_true", default=None,
                      help="a LocalCluster of worker processes")
    mode.add_argument("--threads", dest="processes", action="store_false",
                      help="a LocalCluster of worker threads in this command")
    g.add_argument("--retry-errors", action="store_true",
                   help="run again the scenarios whose recorded result is an error")
    g = p.add_argument_group("output")
    g.add_argument("--profiles", action="store_true",
                   help="also write each scenario's friction and mass profiles "
                   "(the metric window's passes; or [output] profiles in the study)")
    g.add_argument("--write-scenarios", action="store_true",
                   help="also write each scenario as a scenario file for torcreep field")
    p.set_defaults(func=_cmd_sweep)
    return p


def _cmd_sweep(args) -> int:
    from torcreep.studies.sweep import load_sweep, run_sweep

    study = load_sweep(args.study)
    if args.profiles and not study.profiles:
        study.profiles = True
    report = run_sweep(study, args.out, scheduler=args.scheduler, workers=args.workers,
                       batch=args.batch, progress=args.progress, retry_errors=args.retry_errors,
                       write_scenarios=args.write_scenarios, processes=args.processes)
    print(f"{study.name or args.study}: {report.line()}")
    if report.errors or report.failed:
        from torcreep.studies.sweep import read_results

        rows = [r for r in read_results(report.out, study).to_pylist() if r["status"] != "ok"]
        for r in rows[:5]:
            print(f"  {r['status']}: {r['name']}: {r['error']}")
        if len(rows) > 5:
            print(f"  ... and {len(rows) - 5} more (column 'error' of results.parquet)")
    print(f"  results: {report.out / 'results.parquet'} (dataset: {report.out / 'results'})")
    return 0
