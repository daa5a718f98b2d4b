"""T-gamma and FI_surf along the track for a field simulation's passes (an extension)."""

from __future__ import annotations

import numpy as np

from torcreep.physics.creep import tor_creep_force_vec
from torcreep.physics.damage import SHEAR_YIELD, surface_fatigue_index, t_gamma, traction_coefficient

__all__ = ["clean_damage", "field_damage", "pass_damage_summary"]


def clean_damage(sc, k=SHEAR_YIELD):
    """T-gamma [N] and FI_surf [-] of each pass on clean rail (shape (n_passes,))."""
    tr, geom = sc.traffic, sc.geometry
    P = tr.n_passes
    Q, v, cx, cy, spin = (np.broadcast_to(tr.per_pass(n), (P,)) for n in
                          ("Q", "v", "cx", "cy", "spin"))
    a, b = geom.semi_axes(Q)
    mu0 = sc.polach.mu0
    Fx, Fy = tor_creep_force_vec(Q, v, cx, cy, spin, mu0, a, b, geom.E, geom.nu, sc.polach)
    tg = t_gamma(Fx, Fy, cx, cy)
    fi = surface_fatigue_index(traction_coefficient(Fx, Fy, Q), a, b, Q, k)
    return tg, fi, fi - traction_coefficient(Fx, Fy, Q)


def field_damage(sc, result, k=SHEAR_YIELD):
    """T-gamma [N] and FI_surf [-] at every point of the kept passes of ``result``.

    Parameters
    ----------
    sc : FieldScenario
        The simulated scenario.
    result : FieldResult or LaneResult
        Its result (``mu``, ``kept_passes``).
    k : float
        Shear yield strength. [Pa]

    Returns
    -------
    (tgamma, fi) : ndarray, shape (len(kept), n_points)

    Notes
    -----
    Eq. 2: the forces with product are the clean forces scaled by
    mu / mu_clean, so T-gamma and the traction coefficient scale by the same
    factor; FI_surf = mu_traction - k / p0.
    """
    tg0, fi0, off = clean_damage(sc, k)
    rows = np.array(result.kept_passes, dtype=np.int64) - 1
    scale = np.asarray(result.mu) / sc.polach.mu0
    tg = tg0[rows, None] * scale
    fi = (fi0 - off)[rows, None] * scale + off[rows, None]
    return tg, fi


def pass_damage_summary(sc, summary, k=SHEAR_YIELD):
    """Per-pass track means of T-gamma [N] and FI_surf [-] from the summaries' ``mu_mean``.

    Exact: both are affine in mu at a pass's conditions (Eq. 2), so their track
    mean is their value at the mean friction.
    """
    tg0, fi0, off = clean_damage(sc, k)
    scale = np.asarray(summary["mu_mean"]) / sc.polach.mu0
    return dict(tgamma_mean=tg0 * scale, fi_surf_mean=(fi0 - off) * scale + off)
