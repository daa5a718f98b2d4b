"""Figures in the report's style (section 4.4, Figures 47-52). matplotlib, Agg backend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_track", "plot_passes", "plot_curves"]


def _finish(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_track(result, path, row: int = -1, mu_clean: float | None = None, title: str = ""):
    """Figure 47: a) product mass on wheel and rail, b) friction along the track, one pass."""
    p = result.kept_passes[row]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    ax1.plot(result.x, result.m_wheel[row] * 1e3, label="wheel", color="tab:red")
    ax1.plot(result.x, result.m_rail[row] * 1e3, label="rail", color="tab:blue")
    ax1.set_ylabel("TOR product mass [g]")
    ax1.set_title(f"a) product on wheel and rail after pass {p}")
    ax1.legend()
    ax1.grid(alpha=0.3)
    ax2.plot(result.x, result.mu[row], color="k")
    if mu_clean is not None:
        ax2.axhline(mu_clean, ls=":", color="grey", label="clean")
        ax2.legend()
    ax2.set_ylabel("coefficient of friction [-]")
    ax2.set_xlabel("distance from applicator [m]")
    ax2.set_title(f"b) friction, pass {p}")
    ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _finish(fig, path)


def plot_passes(result, path, title: str = "", mu_clean: float | None = None):
    """Figures 49 and 50: friction along the track for several passes."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(result.kept_passes)))
    for row, (p, c) in enumerate(zip(result.kept_passes, colors)):
        ax.plot(result.x, result.mu[row], color=c, label=f"pass {p}")
    if mu_clean is not None:
        ax.axhline(mu_clean, ls=":", color="grey")
    ax.set_xlabel("distance from applicator [m]")
    ax.set_ylabel("coefficient of friction [-]")
    ax.set_title(title or "friction along the track")
    ax.legend(ncol=2, fontsize="small")
    ax.grid(alpha=0.3)
    return _finish(fig, path)


def plot_curves(curves, path, title: str, mu_clean: float | None = None):
    """Figures 48, 51, 52: friction along the track, one line per (label, x, mu)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for label, x, mu in curves:
        ax.plot(x, mu, label=label)
    if mu_clean is not None:
        ax.axhline(mu_clean, ls=":", color="grey")
    ax.set_xlabel("distance from applicator [m]")
    ax.set_ylabel("coefficient of friction [-]")
    ax.set_title(title)
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return _finish(fig, path)


def plot_fmu_run(res, path, title: str = ""):
    """Friction, creep force and product masses of wheel 1 against time (an FMU run)."""
    t = res["time"]
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    ax1.plot(t, res["wheel[1].mu"], color="k")
    ax1.set_ylabel("mu [-]")
    ax2.plot(t, res["wheel[1].Fx"] / 1e3, color="tab:purple")
    ax2.set_ylabel("Fx on wheel [kN]")
    ax3.plot(t, res["wheel[1].m_rail"] * 1e3, label="rail at contact")
    ax3.plot(t, res["wheel[1].m_wheel"] * 1e3, label="wheel")
    ax3.set_ylabel("product [g]")
    ax3.set_xlabel("time [s]")
    ax3.legend()
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _finish(fig, path)
