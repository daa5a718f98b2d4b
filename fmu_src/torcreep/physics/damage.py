"""Energy and surface fatigue per contact: T-gamma and the surface fatigue index FI_surf.

Pure functions (floats or numpy arrays), used by the field simulator's damage
outputs (:func:`torcreep.sim.damage.field_damage`). An extension beyond the
report (its section 5 names damage models as a next step).

No T-gamma damage function (such as Burstow's Whole Life Rail Model) is
included: its breakpoints could not be cited here from a source shown to us,
so it is left out (docs/model.md, "Damage and energy").
"""

from __future__ import annotations

import math

import numpy as np

from torcreep._validation import check_range

__all__ = ["t_gamma", "traction_coefficient", "surface_fatigue_index", "SHEAR_YIELD"]

#: Default shear yield strength k of the surface: 300 MPa. An ASSUMPTION (a value
#: of the order used for pearlitic wheel and rail steels in shakedown analyses),
#: not taken from a source cited here; set it for the steel at hand. [Pa]
SHEAR_YIELD = 300e6


def t_gamma(Fx, Fy, cx, cy):
    """Energy dissipated in the contact per unit rolling distance, T-gamma.

    Parameters
    ----------
    Fx, Fy : float or ndarray
        Longitudinal and lateral creep forces. [N]
    cx, cy : float or ndarray
        Longitudinal and lateral creepages. [-]

    Returns
    -------
    float or ndarray
        T-gamma = |Fx cx| + |Fy cy|. [N] (= J/m)

    Notes
    -----
    Spin is not included: the spin term M_z phi needs the spin moment M_z,
    which the Polach creep model used here does not give (it gives the spin's
    effect on Fy only); the spin's contribution to Fy enters through |Fy cy|.
    """
    return np.abs(Fx * cx) + np.abs(Fy * cy)


def traction_coefficient(Fx, Fy, Q):
    """Traction coefficient mu_traction = sqrt(Fx^2 + Fy^2) / Q [-] (0 at Q = 0).

    Parameters
    ----------
    Fx, Fy : float or ndarray
        Creep forces. [N]
    Q : float or ndarray
        Normal load. [N]
    """
    Q = np.asarray(Q, dtype=float)
    return np.where(Q > 0, np.hypot(Fx, Fy) / np.where(Q > 0, Q, 1.0), 0.0)


def surface_fatigue_index(mu_traction, a, b, Q, k=SHEAR_YIELD):
    """Surface fatigue index of Ekberg, Kabo and Andersson (2002).

    Parameters
    ----------
    mu_traction : float or ndarray
        Traction coefficient sqrt(Fx^2 + Fy^2) / Q. [-]
    a, b : float or ndarray
        Contact semi-axes. [m]
    Q : float or ndarray
        Normal load (> 0). [N]
    k : float
        Shear yield strength of the surface material (default
        :data:`SHEAR_YIELD`, an assumption). [Pa]

    Returns
    -------
    float or ndarray
        FI_surf = mu_traction - 2 pi a b k / (3 Q); surface-initiated RCF is
        predicted where FI_surf > 0. [-]

    Notes
    -----
    Ekberg A., Kabo E., Andersson H. (2002), An engineering model for
    prediction of rolling contact fatigue of railway wheels, Fatigue &
    Fracture of Engineering Materials & Structures 25(10), 899-909.
    2 pi a b / (3 Q) = 1 / p0 for a
    Hertz contact, so FI_surf = mu_traction - k / p0 (the shakedown limit
    of a surface in full slip).
    """
    check_range("k", k, 0.0, lo_open=True, unit="Pa")
    check_range("Q", Q, 0.0, lo_open=True, unit="N")
    return mu_traction - 2.0 * math.pi * np.asarray(a) * np.asarray(b) * k / (3.0 * np.asarray(Q))
