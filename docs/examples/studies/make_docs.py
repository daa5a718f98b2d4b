"""Run the study, the plan and the sensitivity of docs/studies.md; refresh its figures and tables.

    python docs/examples/studies/make_docs.py [--out /tmp/torcreep-studies]

Writes docs/figures/studies_*.png and prints the Markdown tables that docs/studies.md
quotes. Needs the studies extra (pip install 'torcreep[studies]'); a few minutes on
two cores (the sensitivity's 1024 scenarios take most of it).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
FIGURES = HERE.parents[1] / "figures"


def _network(out: Path) -> None:
    from torcreep.studies.sweep import load_sweep, run_sweep

    report = run_sweep(load_sweep(HERE / "network.toml"), out, progress=False)
    print(f"network: {report.line()}\n")
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    doses = ["1 ml", "3 ml", "5 ml"]
    for site in ("tangent", "curve"):
        print(f"site {site}: mean friction 100-300 m (lowest) / g per 1000 axles")
        print("| product | every | " + " | ".join(doses) + " |")
        print("|---|---:|" + "---:|" * len(doses))
        keys = []
        for r in rows:
            if r["site"] == site and (r["product"], r["every"]) not in keys:
                keys.append((r["product"], r["every"]))
        for prod, every in keys:
            cells = []
            for d in doses:
                r = next(r for r in rows if (r["site"], r["product"], r["every"], r["dose"])
                         == (site, prod, every, d))
                cells.append(f"{r['mu_mean']:.3f} ({r['mu_min']:.3f}) / "
                             f"{r['product_g_per_1000_axles']:.0f} g")
            print(f"| {prod} | {every} | " + " | ".join(cells) + " |")
        print()


def _plan(out: Path) -> None:
    from torcreep.studies.plan import load_plan, plan

    doc, target, names, base = load_plan(HERE / "plan_curve.toml")
    res = plan(doc, target, out, names=names, base_dir=base, progress=False)
    print(f"plan: {res.message} ({len(res.points)} points)\n")
    shutil.copyfile(out / "feasible.png", FIGURES / "studies_plan_feasible.png")
    shutil.copyfile(out / "tradeoff.png", FIGURES / "studies_plan_tradeoff.png")


def _sensitivity(out: Path) -> None:
    import dataclasses

    from torcreep.studies.sensitivity import load_sensitivity, sensitivity

    spec, names, base, base_dir = load_sensitivity(HERE / "sensitivity.toml")
    spec = dataclasses.replace(spec, samples=64)
    res = sensitivity(spec, base, out, names=names, base_dir=base_dir, progress=False)
    shutil.copyfile(out / "sensitivity.png", FIGURES / "studies_sensitivity.png")
    print(f"sensitivity: {res.n_runs} scenarios, N = {spec.samples}")
    print("| parameter | " + " | ".join(f"{m} ST (S1)" for m in res.indices) + " |")
    print("|---|" + "---:|" * len(res.indices))
    for i, name in enumerate(res.names):
        cells = [f"{ind['ST'][i]:.2f} ({ind['S1'][i]:.2f})" for ind in res.indices.values()]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print()


def main() -> None:
    import warnings

    import torcreep

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", help="keep the runs here (default: a temporary folder)")
    args = ap.parse_args()
    warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
    FIGURES.mkdir(parents=True, exist_ok=True)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="torcreep-studies-"))
    try:
        _network(out / "network")
        _plan(out / "plan")
        _sensitivity(out / "sensitivity")
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
