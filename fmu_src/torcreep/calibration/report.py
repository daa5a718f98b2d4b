"""What ``torcreep calibrate`` and ``torcreep benchmark`` write: product.toml, report.md,
calibration.json, benchmark tables and figures in the report's style (Figures 41, 42)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import tomli_w

from torcreep._files import atomic_output
from torcreep.calibration.benchmark import REFERENCE_CONDITION, benchmark
from torcreep.calibration.calibrate import catalogue_entry
from torcreep.calibration.model import PARAMETERS
from torcreep.calibration.result import MISFIT_REDCHI, CalibrationResult
from torcreep.defaults import DEFAULTS
from torcreep.fitting import BIC_THRESHOLD
from torcreep.products.catalogue import load_catalogue

__all__ = ["write_calibration", "write_benchmark", "benchmark_table", "benchmark_csv_rows"]

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _slug(text: str) -> str:
    out = "".join(c if c.isalnum() else "_" for c in text.lower()).strip("_")
    return "_".join(filter(None, out.split("_"))) or "log"


def _fmt(v: float, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    u = f" {unit}" if unit and unit != "1" else ""
    return f"{v:.4g}{u}"


def _log_figure(lg, product: str, path: Path) -> None:
    """Measured symbols and model lines against revolutions since each application (Fig. 41)."""
    plt = _pyplot()
    cyc = np.asarray(lg.cycle)
    apps = np.nonzero(np.asarray(lg.applied) > 0)[0]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    if apps.size == 0:
        ax.plot(cyc, lg.measured, ".", ms=2, color="grey", label="measured")
        ax.plot(cyc, lg.model, "-", lw=1, color="k", label="model")
        ax.set_xlabel("revolutions")
    else:
        edges = list(apps) + [cyc.size]
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            since = cyc[a:b] - cyc[a]
            step = max(1, (b - a) // 400)
            color = f"C{i % 10}"
            ax.plot(since[::step], lg.measured[a:b][::step], _MARKERS[i % len(_MARKERS)], ms=3,
                    mfc="none", color=color, alpha=0.45, label=f"application {i + 1}, measured")
            ax.plot(since, lg.model[a:b], "-", lw=1.3, color=color, zorder=3)
            ax.plot(since, lg.model[a:b], "-", lw=0.4, color="k", zorder=4)
        ax.plot([], [], "-", color="k", lw=1, label="model (measured creepage as input)")
        ax.set_xlabel("revolutions since the application")
    ax.set_ylabel("adhesion coefficient [-]")
    ax.set_title(f"{product}, {lg.label}: {lg.condition}", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _residual_figure(result: CalibrationResult, path: Path) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(len(result.logs), 1, figsize=(7.5, 1.7 * len(result.logs) + 0.6),
                             sharex=False, squeeze=False)
    for ax, lg in zip(axes[:, 0], result.logs):
        ax.plot(lg.cycle, lg.measured - lg.model, ".", ms=1.5, color="C0")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel("meas. − model", fontsize="small")
        ax.set_title(f"{lg.label}: RMSE {lg.rmse:.4f}, bias {lg.bias:+.4f}", fontsize="small")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("revolution (cycle)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _benchmark_figure(rows, path: Path, condition: dict, highlight=()) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, r in enumerate(rows):
        if not r.cycles.size:
            continue
        lw = 2.2 if r.name in highlight else 1.2
        ax.plot(np.maximum(r.cycles, 0.5), r.mu, lw=lw, color=f"C{i % 10}", label=r.name)
        if math.isfinite(r.cycles_to_recover):
            ax.axvline(r.cycles_to_recover, color=f"C{i % 10}", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("cycles after the dose")
    ax.set_ylabel("coefficient of friction μ (Eq. 8) [-]")
    ax.set_title(f"one dose of {condition['dose'] * 1e3:g} g × {condition['rig_factor']:g} at "
                 f"p0 = {condition['p0'] / 1e6:.0f} MPa, cx = {condition['creepage'] * 100:g} % "
                 "(dotted: recovered 90 %)", fontsize="small")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _num(v: float, digits: int) -> str:
    if not math.isfinite(v):
        return "∞"
    return f"{v:,.0f}" if abs(v) >= 10 ** (digits - 1) else f"{v:.{digits}g}"


def _interval(row, key, scale=1.0, digits=4):
    lo_hi = row.intervals.get(key)
    if not lo_hi:
        return ""
    lo, hi = lo_hi
    return f" ({_num(lo * scale, digits)}–{_num(hi * scale, digits)})"


def benchmark_table(rows, condition: dict | None = None) -> str:
    """The benchmark as a Markdown table (95 % intervals in brackets where known)."""
    c = dict(REFERENCE_CONDITION, **(condition or {}))
    lines = [f"Reference condition: twin-disc (SUROS), p0 = {c['p0'] / 1e6:.0f} MPa, "
             f"cx = {c['creepage'] * 100:g} %, one dose of {c['dose'] * 1e3:g} g × rig factor "
             f"{c['rig_factor']:g} (Eq. 10, R14); mu_clean {c.get('mu_clean', DEFAULTS.mu_clean):g}.", "",
             "| product | friction reached [-] | cycles to recover (90 %) | consumption in the "
             "first cycle [µg] | cycles to consume 90 % of the dose |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r.name} | {r.friction_reached:.3f}{_interval(r, 'friction_reached', 1, 3)} | "
            f"{_num(r.cycles_to_recover, 3)}{_interval(r, 'cycles_to_recover', 1, 3)} | "
            f"{_num(r.consumption * 1e9, 4)}{_interval(r, 'consumption', 1e9, 4)} | "
            f"{_num(r.cycles_to_consume, 3)}{_interval(r, 'cycles_to_consume', 1, 3)} |")
    return "\n".join(lines) + "\n"


def benchmark_csv_rows(rows) -> list:
    out = [["product", "friction_reached", "cycles_to_recover", "consumption_first_cycle_kg",
            "cycles_to_consume_90pct", "friction_reached_lo", "friction_reached_hi",
            "cycles_to_recover_lo", "cycles_to_recover_hi"]]
    for r in rows:
        fr = r.intervals.get("friction_reached", (math.nan, math.nan))
        cr = r.intervals.get("cycles_to_recover", (math.nan, math.nan))
        out.append([r.name, f"{r.friction_reached:.6g}", f"{r.cycles_to_recover:.6g}",
                    f"{r.consumption:.6g}", f"{r.cycles_to_consume:.6g}", f"{fr[0]:.6g}",
                    f"{fr[1]:.6g}", f"{cr[0]:.6g}", f"{cr[1]:.6g}"])
    return out


def write_benchmark(rows, out, condition: dict | None = None, highlight=()) -> list:
    """Write benchmark.md, benchmark.csv and benchmark.png into ``out`` (all or nothing)."""
    c = dict(REFERENCE_CONDITION, **(condition or {}))
    with atomic_output(out) as tmp:
        (tmp / "benchmark.md").write_text("# Benchmark\n\n" + benchmark_table(rows, c)
                                          + "\n![benchmark](benchmark.png)\n")
        with open(tmp / "benchmark.csv", "w", newline="") as fh:
            csv.writer(fh).writerows(benchmark_csv_rows(rows))
        _benchmark_figure(rows, tmp / "benchmark.png", c, highlight)
    return tmp.written


def _param_rows(result: CalibrationResult) -> list:
    lines = ["| parameter | unit | value | standard error | relative | fitted as | bounds | "
             "flags |", "|---|---|---|---|---|---|---|---|"]
    for k in PARAMETERS + ("rig_factor",):
        s = result.specs[k]
        v = result.values[k]
        if k in result.free:
            e = result.stderr[k]
            rel = (f"×/÷ {math.exp(result.stderr_scaled[k]):.3g}" if s.log and
                   result.stderr_scaled[k] < 50 else
                   (f"{100 * e / abs(v):.2g} %" if v else "-"))
            lines.append(f"| {k} | {s.unit} | {v:.5g} | {_fmt(e)} | {rel} | "
                         f"{'log' if s.log else 'linear'} | [{s.lower:g}, {s.upper:g}] | "
                         f"{'; '.join(result.flags.get(k, [])) or '-'} |")
        else:
            f = result.fixed[k]
            lines.append(f"| {k} | {s.unit} | {v:.5g} | - | - | fixed | - | "
                         f"{'not identifiable' if f.reason.startswith('not identifiable') else 'fixed'} |")
    return lines


def _valley_rows(result: CalibrationResult) -> list:
    """The valley profile in km and the basins within its threshold (Eq. 7 acting)."""
    vl = result.valley
    if vl is None:
        return []
    keys = [k for k in ("km1", "km2", "kx", "ki2", "mu_TOR") if k in result.free]
    lines = ["", "## Valley profile and basins", "",
             "Where Eq. 7 acts the objective is a staircase (the mass crosses ki2 at a whole "
             "cycle), whose treads hide how far its envelope stays flat. km was stepped by a "
             "factor 1.5 each way (ki2 along, mu_TOR solved anew, every other parameter "
             "refitted) until chi-square rose by more than "
             f"{vl['threshold']:.3g} (9, plus two roughnesses of the staircase, "
             f"{vl['allowance']:.3g}: a refit ends up to one tread above the envelope, the "
             "optimum up to one below). Every point within that is as good as the optimum; "
             "each parameter's error is widened so that its ± 3 errors span them all, each "
             "± 3 errors (flag 'valley').", "",
             "| km [kg] | Δ chi-square | " + " | ".join(keys) + " |",
             "|---" * (len(keys) + 2) + "|"]
    for pt in vl["points"]:
        lines.append(f"| {pt['km']:.4g} | {pt['delta_chi2']:+.1f} | "
                     + " | ".join(f"{pt['values'][k]:.4g}" for k in keys) + " |")
    if vl["open"]:
        lines += ["", f"The profile did not rise that far {' or '.join(vl['open'])} the optimum "
                  "within its steps: the interval is open on that side."]
    lines.append("")
    if vl["basins"]:
        lines.append("Basins within the threshold (distinct minima, each as good as the optimum "
                     "within the staircase's resolution):")
        for b in vl["basins"]:
            sep = max(b["per_log"], key=lambda k: abs(b["per_log"][k]))
            lines.append(f"- km = {b['km']:.4g} kg" + (f" ({b['start']})" if b.get("start") else "")
                         + f": Δ chi-square {b['delta_chi2']:+.1f}; "
                         + ", ".join(f"{k} {b['values'][k]:.4g}" for k in keys)
                         + f"; the log that separates it most: {sep} "
                         f"({b['per_log'][sep]:+.1f}).")
    else:
        lines.append("No other basin within the threshold: the valley has one minimum there.")
    if vl.get("needs"):
        lines += ["", f"The valley is flat within the threshold a factor 1.5 from the optimum. "
                  f"What would pin km: {vl['needs']}."]
    return lines


def _report(result: CalibrationResult, figures: list, bench_rows, condition, source) -> str:
    p = result.product
    kinds = sorted({lg.kind for lg in result.logs})
    rig = result.values["rig_factor"]
    rig_text = (f"{rig:.4g} ± {result.stderr['rig_factor']:.2g} (fitted)"
                if "rig_factor" in result.free else f"{rig:g} (fixed, section 4.3.1, R14)")
    worst = max(result.logs, key=lambda lg: lg.rmse / max(lg.noise, 1e-12))
    lines = [f"# Calibration of {p.name}", "",
             f"{len(result.logs)} logs ({', '.join(kinds)}), {result.n} rows"
             + (f", from `{source}`" if source else "") + f"; twin-disc rig factor {rig_text}.",
             f"{len(result.free)} parameters fitted, {len(result.unidentifiable)} not "
             "identifiable from these logs (fixed at a stated default, below).", "",
             f"The catalogue entry is `product.toml`: `torcreep field --catalogue product.toml "
             f"--product {p.name} ...`.", "", "## Parameters (Table 7)", ""]
    lines += _param_rows(result)
    lines += ["", "Standard errors of log-scaled parameters are value × the error of the "
              "natural log (delta method); the relative column gives the factor. Correlations "
              "below refer to the fitted scale.", ""]
    fixed = [(k, f) for k, f in result.fixed.items()]
    if fixed:
        lines += ["## Fixed parameters and what would identify them", ""]
        for k, f in fixed:
            lines.append(f"- **{k}** = {f.value:g}: {f.reason}."
                         + (f" Would be identified by: {f.needs}." if f.needs else ""))
        lines.append("")
    lines += ["## Fit statistics", "",
              "| rows n | fitted k | chi-square | reduced chi-square | AIC | BIC | misfit |",
              "|---|---|---|---|---|---|---|",
              f"| {result.n} | {result.k} | {result.chi2:.1f} | {result.redchi:.4f} | "
              f"{result.aic:.1f} | {result.bic:.1f} | {'yes' if result.misfit else 'no'} |", "",
              "Chi-square is in units of each log's white noise, estimated from successive "
              "differences of its residuals (Rice 1984), which a misfit that varies slowly over "
              "the rows leaves alone; AIC and BIC use the same chi-square. So the reduced "
              "chi-square is about 1 when the model fits every log to its noise, and a misfit "
              f"raises it: flagged above {MISFIT_REDCHI:.3g} (RMSE 1.2 x the noise), for the fit "
              "and for each log below. (The fit itself weights each log by its residual RMS; "
              "in those weights chi-square is n − k by construction. The starts and the valley "
              "profile compare points in those weights.)", ""]
    fi = result.f_i
    if fi.get("tried") or fi.get("excess_variance") is not None:
        if fi.get("delta_bic") is not None:
            lines.append(f"Eq. 7 (ki1, ki2, reduced consumption with little product) changes BIC "
                         f"by {fi['delta_bic']:+.1f}: "
                         + ("accepted" if fi["accepted"] else "not accepted")
                         + f" (threshold −{BIC_THRESHOLD:g}).")
        else:
            lines.append(f"Eq. 7 not tried: the fit without it leaves "
                         f"{100 * fi['excess_variance']:+.1f} % residual variance over the "
                         "noise of successive differences (no structure to explain).")
        lines.append("")
    for note in result.notes:
        lines += [f"Note: {note}.", ""]
    lines += ["## Per-condition residuals", "",
              "| log | condition | rows | RMSE | bias (model − measured) | noise | RMSE / noise "
              "| chi-square / dof | misfit |",
              "|---|---|---|---|---|---|---|---|---|"]
    for lg in result.logs:
        lines.append(f"| {lg.label} | {lg.condition} | {lg.rows} | {lg.rmse:.5f} | "
                     f"{lg.bias:+.5f} | {lg.noise:.5f} | {lg.rmse / max(lg.noise, 1e-12):.3f} | "
                     f"{_fmt(lg.redchi)} | {'yes' if lg.misfit else 'no'} |")
    lines += ["", f"Largest RMSE over noise: {worst.label}.", "", "## Starts", "",
              "| start | model | chi-square at its optimum (fit's weights) | reached the optimum |",
              "|---|---|---|---|"]
    for st in result.starts:
        lines.append(f"| {st['label']} | {st['model']} | {st['chi2']:.1f} | "
                     f"{'yes' if st['reached'] else 'no'} |")
    lines += _valley_rows(result)
    lines += ["", "## Correlation matrix (fitted scale)", ""]
    if result.free:
        lines.append("| | " + " | ".join(result.free) + " |")
        lines.append("|---" * (len(result.free) + 1) + "|")
        for i, k in enumerate(result.free):
            lines.append(f"| {k} | " + " | ".join(
                "-" if not np.isfinite(x) else f"{x:+.2f}" for x in result.correlation[i]) + " |")
        strong = [(a, b, result.correlation[i, j]) for i, a in enumerate(result.free)
                  for j, b in enumerate(result.free) if j > i
                  and np.isfinite(result.correlation[i, j]) and abs(result.correlation[i, j]) > 0.9]
        if strong:
            lines += ["", "Strongly correlated (|r| > 0.9): " + ", ".join(
                f"{a}–{b} ({r:+.2f})" for a, b, r in strong) + "."]
    lines += ["", "## Benchmark against the products of Table 7", "",
              benchmark_table(bench_rows, condition),
              f"Intervals for {p.name}: 95 % of 200 parameter sets drawn from its covariance.",
              "", "![benchmark](benchmark.png)", "", "## Figures", "",
              "Measured adhesion (symbols, one colour per application) and the model (lines, "
              "the measured creepage of each revolution as input, so the model line scatters "
              "where the creepage does) in the style of the report's Figures 41 and 42.", ""]
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def write_calibration(result: CalibrationResult, out, *, source: str = "",
                      condition: dict | None = None, samples: int = 200) -> list:
    """Write product.toml, report.md, calibration.json, benchmark.csv and figures into ``out``.

    The benchmark sets the calibrated product beside the built-in Table 7 products
    at the reference condition (:data:`REFERENCE_CONDITION`), with 95 % intervals
    for the new one drawn from its covariance. All or nothing (an error leaves
    ``out`` as it was).
    """
    c = dict(REFERENCE_CONDITION, **(condition or {}))
    doc = catalogue_entry(result, source)
    builtin = [p for p in load_catalogue().values() if p.name != result.product.name]
    unc = {result.product.name: (list(result.free),
                                 ["log" if result.specs[k].log else "linear" for k in result.free],
                                 result.covariance)}
    bench_rows = benchmark(builtin + [result.product], uncertainty=unc, samples=samples,
                           **{k: v for k, v in c.items() if k != "mu_clean"})
    with atomic_output(out) as tmp:
        with open(tmp / "product.toml", "wb") as fh:
            fh.write(f"# {result.product.name}: calibrated by torcreep calibrate"
                     f"{' from ' + source if source else ''}; load with --catalogue\n".encode())
            tomli_w.dump(doc, fh)
        figures = []
        for i, lg in enumerate(result.logs, start=1):
            name = f"fit_{i}_{_slug(lg.label)}.png"
            _log_figure(lg, result.product.name, tmp / name)
            figures.append(name)
        _residual_figure(result, tmp / "residuals.png")
        figures.append("residuals.png")
        _benchmark_figure(bench_rows, tmp / "benchmark.png", c, highlight=(result.product.name,))
        with open(tmp / "benchmark.csv", "w", newline="") as fh:
            csv.writer(fh).writerows(benchmark_csv_rows(bench_rows))
        (tmp / "report.md").write_text(_report(result, figures, bench_rows, c, source))
        data = result.as_dict()
        data["benchmark"] = [r.as_dict() for r in bench_rows]
        (tmp / "calibration.json").write_text(json.dumps(_finite(data), indent=2, default=_json)
                                              + "\n")
    return tmp.written


def _json(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def _finite(v):
    """JSON has no inf or nan: None in their place (the report says what they mean)."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)):
        return None
    return v
