"""Running a study and writing its outputs: profiles, summaries, ledger, scenario, figures."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import tomli_w

from torcreep._files import atomic_output
from torcreep.sim.field import FieldResult, simulate_field
from torcreep.studies.scenario import Study, study_to_dict

__all__ = ["run_study", "write_outputs", "transfer_end"]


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
        from torcreep.products.catalogue import get_product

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
    from torcreep.viz.figures import plot_curves, plot_passes, plot_track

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
