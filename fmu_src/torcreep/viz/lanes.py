"""Figures of the lane model: friction over distance and lateral position.

matplotlib without pyplot (:func:`torcreep.viz.figures.figure`): importing this
module neither imports pyplot nor sets a backend.
"""

from __future__ import annotations

import numpy as np

from torcreep.physics.tor import tor_friction_coefficient
from torcreep.viz import figures

__all__ = ["lane_friction_map", "plot_lane_map", "plot_damage"]


def lane_friction_map(rail, lane_width, b, product, mu_clean):
    """Friction a contact would see at each (point, lane) from the rail's product there.

    Parameters
    ----------
    rail : ndarray, shape (n_points, n_lanes)
        Rail product per lane. [kg]
    lane_width : float
        Lane width. [m]
    b : float
        Lateral semi-axis of the patch. [m]
    product : Product
        mu_TOR, km, kx (Table 7).
    mu_clean : float
        Clean friction. [-]

    Returns
    -------
    ndarray, shape (n_points, n_lanes)
        Eq. 8 at the lane's mass scaled to a whole band, m_l / s*, with
        s* = 3 w / (4 b) the load share of a lane at the patch centre, capped
        at kx (Eq. 4). Wheel product is not included. [-]
    """
    s_star = 0.75 * lane_width / b
    m = np.minimum(np.asarray(rail) / s_star, product.kx)
    return tor_friction_coefficient(m, mu_clean, product.mu_TOR, product.km)


def plot_lane_map(result, path, title, product, mu_clean, lane_width, b):
    """Heat map of :func:`lane_friction_map` after the last pass, with the kept passes' band."""
    mu = lane_friction_map(result.rail_final, lane_width, b, product, mu_clean)
    fig, ax = figures.figure(figsize=(8.0, 4.2))
    y = result.y * 1e3
    im = ax.pcolormesh(result.x, y, mu.T, shading="nearest", cmap="viridis_r",
                       vmin=product.mu_TOR, vmax=mu_clean)
    ax.plot(result.x, result.band_y[-1] * 1e3, color="w", lw=0.6, label="band centre, last pass")
    fig.colorbar(im, ax=ax, label="friction from the rail's product [-]")
    ax.set_xlabel("distance from applicator [m]")
    ax.set_ylabel("lateral position on the rail head [mm]")
    ax.set_title(title)
    ax.legend(fontsize="small", loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_damage(x, curves, clean, path, title, caption: str = ""):
    """T-gamma [N] and FI_surf [-] along the track: (label, tgamma, fi) curves and the clean values.

    ``caption``: a line under the plot (as the report-style figures,
    :mod:`torcreep.viz.figures`, 200 dpi); without it 110 dpi.
    """
    fig, (ax1, ax2) = figures.figure(2, 1, figsize=(7.5, 6.0), sharex=True)
    for label, tg, fi in curves:
        ax1.plot(x, tg, label=label)
        ax2.plot(x, fi, label=label)
    tg0, fi0 = clean
    ax1.axhline(tg0, ls=":", color="grey", label="without product")
    ax2.axhline(fi0, ls=":", color="grey", label="without product")
    ax2.axhline(0.0, color="k", lw=0.5)
    ax1.set_ylabel("T-gamma [N]")
    ax2.set_ylabel("FI_surf [-]")
    ax2.set_xlabel("distance from applicator [m]")
    ax1.set_title(title)
    ax1.legend(fontsize="small")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    if caption:
        return figures.finish(fig, path, caption)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
