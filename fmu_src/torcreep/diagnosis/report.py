"""The diagnosis report: report.md, diagnosis.json, model.toml and figures."""

from __future__ import annotations

import json
from pathlib import Path

import tomli_w

from torcreep._files import atomic_output
from torcreep.diagnosis.diagnose import BIC_THRESHOLD, Diagnosis

__all__ = ["write_report"]


def _figures(exp, d: Diagnosis, folder: Path) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = exp.data[exp.index_name]
    out = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(idx, d.y, ".", ms=2, color="grey", label="measured")
    ax.plot(idx, d.baseline, lw=1, color="tab:red", label="baseline model")
    if d.accepted:
        ax.plot(idx, d.extended, lw=1, color="tab:blue", label=f"extended ({', '.join(d.causes)})")
    ax.set_xlabel(exp.index_name)
    ax.set_ylabel("adhesion coefficient [-]")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "fit.png", dpi=200)
    plt.close(fig)
    out.append("fit.png")
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, (label, pred) in zip(axes, (("baseline", d.baseline), ("extended", d.extended))):
        r = d.y - pred
        ax.plot(idx[~d.held_out], r[~d.held_out], ".", ms=2, label="training")
        ax.plot(idx[d.held_out], r[d.held_out], ".", ms=2, label="held out")
        ax.axhline(0, color="k", lw=0.8)
        ax.set_title(f"residual, {label}")
        ax.set_xlabel(exp.index_name)
        ax.set_ylabel("residual, measured - model adhesion [-]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(folder / "residuals.png", dpi=200)
    plt.close(fig)
    out.append("residuals.png")
    cols = [c.split(":", 1)[1] for c in d.causes if c.startswith("covariate:")] or exp.covariates[:1]
    for c in cols:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        ax.plot(exp.data[c], d.y - d.baseline, ".", ms=2, label="baseline")
        ax.plot(exp.data[c], d.y - d.extended, ".", ms=2, label="extended")
        ax.set_xlabel(c)
        ax.set_ylabel("residual [-]")
        ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / f"residual_vs_{c}.png", dpi=200)
        plt.close(fig)
        out.append(f"residual_vs_{c}.png")
    return out



def _report(exp, d: Diagnosis, figures) -> str:
    mf = d.misfit
    lines = [f"# Diagnosis of `{exp.path.name}`", "",
             f"{exp.kind} log, product {exp.meta['product']}, {len(exp)} rows; held-out: 3 of 10 "
             f"contiguous blocks of {exp.index_name}s ({int(d.held_out.sum())} rows).", "",
             f"**Cause: `{d.cause}`**" + (f" (accepted in order: {', '.join(d.causes)})"
                                          if len(d.causes) > 1 else ""), "",
             f"Held-out RMSE: baseline {d.baseline_heldout_rmse:.5f} → extended "
             f"{d.extended_heldout_rmse:.5f}.", "",
             "## Misfit of the baseline", "",
             f"- bias (measured − model): {mf['bias']:+.4f}; RMSE {mf['rmse']:.4f}",
             f"- trend: {mf['trend_per_1000']:+.4f} per 1000 {exp.index_name}s "
             f"(p = {mf['trend_p_value']:.1e})"]
    if mf["bias_with_product"] is not None:
        lines.append(f"- bias where product lowers friction: {mf['bias_with_product']:+.4f}")
    if mf["bias_clean"] is not None:
        lines.append(f"- bias on clean surfaces: {mf['bias_clean']:+.4f}")
    for c, v in mf["covariate_correlation"].items():
        lines.append(f"- residual against `{c}`: Spearman {v['spearman']:+.2f} (p = {v['p_value']:.1e})")
    lines += ["", "## Candidates", "",
              f"Fitted on the training blocks (scipy least_squares from a near start, a far start "
              f"and the best point of a coarse grid; each round refits the extensions accepted "
              f"before). Accepted when ΔBIC < −{BIC_THRESHOLD:g} and the held-out RMSE falls.", "",
              "| round | candidate | form | ΔBIC | held-out RMSE | parameters (± standard error) | flags |",
              "|---|---|---|---|---|---|---|"]
    for c in d.candidates:
        params = ", ".join(f"{k} = {v:.4g} ± {e:.2g}" for k, (v, e) in c.params.items())
        flags = []
        if not c.success:
            flags.append(c.message)
        if c.flags.get("at_bound"):
            flags.append("at bound: " + ", ".join(c.flags["at_bound"]))
        if c.success and not (c.flags.get("near_start_reached_optimum")
                              and c.flags.get("far_start_reached_optimum")):
            missed = [w for w in ("near", "far") if not c.flags.get(f"{w}_start_reached_optimum")]
            flags.append(f"{' and '.join(missed)} start alone did not reach it (grid start did)")
        mark = " **accepted**" if any(c is a for a in d.accepted) else ""
        lines.append(f"| {c.round} | {c.name}{mark} | {c.form or '-'} | {c.delta_bic:.1f} | "
                     f"{c.heldout_rmse:.5f} | {params} | {'; '.join(flags)} |")
    for note in d.notes:
        lines += ["", f"Note: {note}"]
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"



def write_report(exp, d: Diagnosis, out: Path) -> list:
    """Write report.md, diagnosis.json, model.toml and figures into ``out`` (all or nothing)."""
    with atomic_output(out) as tmp:
        figures = _figures(exp, d, tmp)
        (tmp / "report.md").write_text(_report(exp, d, figures))
        (tmp / "diagnosis.json").write_text(json.dumps(d.as_dict(), indent=2, default=float) + "\n")
        from torcreep.sim.extensions import simulation_table

        carried, skipped = simulation_table(d.accepted)
        model = {"product": exp.meta["product"], "kind": exp.kind, "cause": d.cause,
                 "causes": d.causes,
                 # what torcreep field (--model) and the FMU (model_file) apply
                 "simulation": carried, "not_carried": skipped,
                 "extensions": {a.name.replace(":", "_") + (f"_{a.form}" if a.form else ""):
                                {k: v for k, (v, _) in a.params.items() if not k.startswith("spline")}
                                for a in d.accepted}}
        with open(tmp / "model.toml", "wb") as fh:
            tomli_w.dump(model, fh)
    return tmp.written
