"""Polach's creep force model (Polach 1999, 2005), scalar and vectorised.

One formulation, written once against a small math backend, evaluated either
with the :mod:`math` module (scalars, used per contact in the FMU) or with
numpy (arrays of contacts). Both paths run the same expressions in the same
order, so they agree to round-off.

References
----------
Polach, O. (1999). A fast wheel-rail forces calculation computer code.
Vehicle System Dynamics 33 (Suppl.), 728-739. doi:10.1080/00423114.1999.12063125
Polach, O. (2005). Creep forces in simulations of traction vehicles running on
adhesion limit. Wear 258, 992-1000. doi:10.1016/j.wear.2004.03.046
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS

__all__ = [
    "PolachParameters",
    "POLACH_REPORT",
    "POLACH_DRY",
    "POLACH_WET",
    "POLACH_1999",
    "polach_friction_coefficient",
    "polach_creep_force",
    "polach_creep_force_vec",
]


@dataclass(frozen=True)
class PolachParameters:
    """Parameters of Polach's model.

    Attributes
    ----------
    mu0 : float
        Friction coefficient at zero slip velocity. [-]
    kA : float
        Reduction of the initial slope in the area of adhesion. [-]
    kS : float
        Reduction of the initial slope in the area of slip. [-]
    A : float
        Ratio of the limit friction at infinite slip velocity to mu0. [-]
    B : float
        Exponential rate of friction decrease with slip velocity. [s/m]
    """

    mu0: float = DEFAULTS.mu_clean
    kA: float = DEFAULTS.polach_kA
    kS: float = DEFAULTS.polach_kS
    A: float = DEFAULTS.polach_A
    B: float = DEFAULTS.polach_B

    def __post_init__(self):
        check_range("mu0", self.mu0, 0.0, 2.0, lo_open=True)
        check_range("kA", self.kA, 0.0, 1.0, lo_open=True)
        check_range("kS", self.kS, 0.0, 1.0, lo_open=True)
        check_range("A", self.A, 0.0, 1.0)
        check_range("B", self.B, 0.0, unit="s/m")

    @classmethod
    def from_settings(cls, settings) -> PolachParameters:
        """From a mapping or an object with mu_clean, polach_kA, polach_kS, polach_A, polach_B.

        The names of the scenario files, measured-data meta files and the FMU's
        parameters; each is converted to float and validated.
        """
        get = settings.get if hasattr(settings, "get") else lambda k: getattr(settings, k)
        return cls(float(get("mu_clean")), float(get("polach_kA")), float(get("polach_kS")),
                   float(get("polach_A")), float(get("polach_B")))


#: The report's parameterisation (section 4.3.1, R4): mu_clean 0.58, kA = kS = 0.85, A = B = 1.
POLACH_REPORT = PolachParameters()
#: Polach (2005) recommended dry set (R20).
POLACH_DRY = PolachParameters(0.55, 1.00, 0.40, 0.40, 0.60)
#: Polach (2005) recommended wet set (R20).
POLACH_WET = PolachParameters(0.30, 0.30, 0.10, 0.40, 0.20)
#: Polach (1999): no slope reduction, no falling friction.
POLACH_1999 = PolachParameters(DEFAULTS.mu_clean, 1.0, 1.0, 1.0, 1.0)


def _where_scalar(cond, x, y):
    return x if cond else y


_MATH = SimpleNamespace(sqrt=math.sqrt, exp=math.exp, atan=math.atan, abs=abs,
                        where=_where_scalar)
_NUMPY = SimpleNamespace(sqrt=np.sqrt, exp=np.exp, atan=np.arctan, abs=np.abs,
                         where=np.where)


def polach_friction_coefficient(mu0, slip_velocity, A=1.0, B=1.0):
    """Friction falling with slip velocity (Polach 2005, R20).

    Parameters
    ----------
    mu0 : float or ndarray
        Friction coefficient at zero slip velocity. [-]
    slip_velocity : float or ndarray
        Magnitude of the slip velocity w = v * s. [m/s]
    A : float
        Ratio of the limit friction at infinite slip velocity to mu0. [-]
    B : float
        Rate of exponential friction decrease. [s/m]

    Returns
    -------
    float or ndarray
        mu = mu0 [(1 - A) exp(-B w) + A]. [-]

    Notes
    -----
    Polach (2005), eq. 12. With A = 1 (the report's choice A = B = 1, R4)
    the term in exp(-B w) has weight 1 - A = 0, so mu = mu0 at every speed.
    """
    xp = _NUMPY if isinstance(slip_velocity, np.ndarray) else _MATH
    return mu0 * ((1.0 - A) * xp.exp(-B * slip_velocity) + A)


def _polach(xp, Q, v, cx, cy, spin, a, b, c11, c22, c23, G, p: PolachParameters):
    """Polach's formulas (R19), force on the wheel (Kalker's sign)."""
    s = xp.sqrt(cx * cx + cy * cy)
    sy_spin = cy + spin * a
    syc = xp.where(xp.abs(sy_spin) > xp.abs(cy), sy_spin, cy)
    sc = xp.sqrt(cx * cx + syc * syc)
    loaded = (Q > 0.0) & (sc > 0.0) if xp is _NUMPY else (Q > 0.0 and sc > 0.0)
    sc_ = xp.where(loaded, sc, 1.0)
    s_ = xp.where(s > 0.0, s, 1.0)
    Q_ = xp.where(loaded, Q, 1.0)
    mu = p.mu0 * ((1.0 - p.A) * xp.exp(-p.B * v * s) + p.A)  # R20, Polach 2005 eq. 12
    # R19.2: creep coefficient in the direction of the creepage (zero creep: c11)
    cjj = xp.where(s > 0.0, xp.sqrt((c11 * cx / s_) ** 2 + (c22 * cy / s_) ** 2), c11)
    # R19.3: gradient of the tangential stress, Polach 1999 eq. 6
    eps = (math.pi * G * a * b) * cjj * sc_ / (4.0 * Q_ * mu)
    # R19.4: Polach 2005 eq. 8
    F = (2.0 * Q_ * mu / math.pi) * (p.kA * eps / (1.0 + (p.kA * eps) ** 2) + xp.atan(p.kS * eps))
    # R19.5: spin, Polach 1999 eqs. 10-14
    kpsi = 1.0 + 6.3 * (1.0 - xp.exp(-a / b))
    eps_m = (8.0 * b * xp.sqrt(a * b) * G * c23 / (3.0 * kpsi)) * xp.abs(syc) / (Q_ * mu)
    e2 = eps_m * eps_m
    d = (e2 - 1.0) / (e2 + 1.0)
    KM = xp.abs(eps_m) * (d ** 3 / 3.0 - d * d / 2.0 + 1.0 / 6.0) - xp.sqrt((1.0 - d * d) ** 3) / 3.0
    Fys = -(9.0 / 16.0) * a * Q_ * mu * KM * kpsi * spin / sc_
    # R19.6: components in Polach's convention, then the force on the wheel opposes creep
    Fx = xp.where(loaded, -(F * cx / sc_), 0.0)
    Fy = xp.where(loaded, -(F * cy / sc_ + Fys), 0.0)
    return Fx, Fy


def _check_contact(Q, v, cx, cy, spin, a, b):
    check_range("Q", Q, 0.0, unit="N")
    check_range("v", v, 0.0, unit="m/s")
    check_range("cx", cx, -1.0, 1.0)
    check_range("cy", cy, -1.0, 1.0)
    check_range("spin", spin, unit="1/m")
    check_range("a", a, 0.0, lo_open=True, unit="m")
    check_range("b", b, 0.0, lo_open=True, unit="m")


def polach_creep_force(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                       params: PolachParameters = POLACH_REPORT, *, check=True):
    """Creep forces on the wheel from Polach's model, one contact (scalars).

    Parameters
    ----------
    Q : float
        Normal load. [N]
    v : float
        Rolling speed (for the slip velocity w = v*s). [m/s]
    cx, cy : float
        Longitudinal and lateral creepage, -1 to 1. [-]
    spin : float
        Spin creepage. [1/m]
    a, b : float
        Contact semi-axes, longitudinal and lateral. [m]
    c11, c22, c23 : float
        Kalker's coefficients for a/b (:func:`torcreep.physics.contact.kalker_coefficients`). [-]
    G : float
        Shear modulus. [Pa]
    params : PolachParameters
        mu0, kA, kS, A, B; default the report's (R4).
    check : bool
        Validate the inputs and convert them to float. With ``check=False``
        the caller passes Python floats (the FMU validates once per step).

    Returns
    -------
    (Fx, Fy) : tuple of float
        Force of the rail on the wheel, opposing the creepage (Kalker's
        sign: Fx ~ -G a b c11 cx for small cx). [N]

    Notes
    -----
    R19 and R20: Polach (1999) eqs. 6-14 and Polach (2005) eqs. 8, 12.
    s_yc = s_y + phi a if |s_y + phi a| > |s_y| else s_y; s_c = hypot(s_x,
    s_yc); eps = pi G a b c_jj s_c / (4 Q mu); F = 2 Q mu / pi [kA eps / (1 +
    (kA eps)^2) + atan(kS eps)]; spin force F_ys = -(9/16) a Q mu K_M k_psi
    phi / s_c. Exact limits: slope G a b c11 (kA + kS)/2 at small creepage,
    |F| -> mu Q at large creepage, F_y -> -G (ab)^1.5 c23 phi for small pure spin.
    """
    if check:
        _check_contact(Q, v, cx, cy, spin, a, b)
        Q, v, cx, cy, spin, a, b = (float(x) for x in (Q, v, cx, cy, spin, a, b))
    return _polach(_MATH, Q, v, cx, cy, spin, a, b, c11, c22, c23, G, params)


def polach_creep_force_vec(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                           params: PolachParameters = POLACH_REPORT, *, check=True):
    """Creep forces on the wheel from Polach's model, arrays of contacts.

    Same parameters, units and Notes as :func:`polach_creep_force`; all
    arguments broadcast (a, b and the c may be arrays, for contacts of
    different loads). Returns arrays ``(Fx, Fy)`` [N] equal to the scalar
    path to round-off.
    """
    Q, v, cx, cy, spin = (np.asarray(x, dtype=float) for x in (Q, v, cx, cy, spin))
    if check:
        _check_contact(Q, v, cx, cy, spin, a, b)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        Fx, Fy = _polach(_NUMPY, Q, v, cx, cy, spin, np.asarray(a, dtype=float),
                         np.asarray(b, dtype=float), c11, c22, c23, G, params)
    return np.asarray(Fx, dtype=float), np.asarray(Fy, dtype=float)
