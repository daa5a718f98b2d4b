"""``torcreep diagnose``: find what the simulation gets wrong on measured data."""

from __future__ import annotations

from pathlib import Path

__all__ = ["add_diagnose_parser"]





def _cmd(args) -> int:
    from torcreep._files import atomic_output
    from torcreep.diagnosis.diagnose import diagnose
    from torcreep.diagnosis.measured import load_experiment
    from torcreep.diagnosis.report import write_report

    exp = load_experiment(args.data, args.meta)
    with atomic_output(Path(args.out), force=args.force) as tmp:  # --out checked before the fits
        d = diagnose(exp, progress=(lambda name: print(f"  fitting {name} ...", flush=True))
                     if args.verbose else None)
        write_report(exp, d, tmp)
    written = tmp.written
    print(f"{exp.path.name}: cause {d.cause}" + (f" ({', '.join(d.causes)})" if len(d.causes) > 1 else ""))
    print(f"  held-out RMSE {d.baseline_heldout_rmse:.5f} (baseline) -> {d.extended_heldout_rmse:.5f}")
    for a in d.accepted:
        print(f"  {a.name}{' (' + a.form + ')' if a.form else ''}: " +
              ", ".join(f"{k} = {v:.4g} +- {e:.2g}" for k, (v, e) in a.params.items()))
    print(f"  wrote {', '.join(p.name for p in written)} to {args.out}")
    return 0


def add_diagnose_parser(sub) -> None:
    p = sub.add_parser(
        "diagnose", help="find what the simulation gets wrong on measured data",
        description="Simulate a measured experiment (twin-disc, full-scale rig or field survey) "
                    "with the baseline model, try every candidate extension on training blocks, "
                    "score it on held-out blocks, and name the cause (or none).")
    p.add_argument("data", help="the measurements (CSV, SI units)")
    p.add_argument("--meta", required=True, help="what is fixed: kind, product, geometry (TOML)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.md, "
                   "diagnosis.json, model.toml and figures")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that holds files torcreep did not write (they stay)")
    p.add_argument("--verbose", action="store_true", help="say which candidate is being fitted")
    p.set_defaults(func=_cmd)
