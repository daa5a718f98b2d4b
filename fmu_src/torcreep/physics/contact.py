"""Normal contact: the Hertz ellipse, the twin-disc line contact, Kalker's coefficients.

Conventions (MODEL_NOTES R16): semi-axis ``a`` lies along the rolling
direction (longitudinal, x), ``b`` across it (lateral, y). Both bodies are
steel with the same Young's modulus ``E`` and Poisson's ratio ``nu``.
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS

__all__ = [
    "ContactEllipse",
    "shear_modulus",
    "contact_modulus",
    "hertz_ellipse",
    "hertz_shape",
    "line_contact_half_width",
    "line_contact_load",
    "twin_disc_ellipse",
    "kalker_coefficients",
]


@dataclass(frozen=True)
class ContactEllipse:
    """A contact ellipse.

    Attributes
    ----------
    a : float
        Semi-axis along the rolling direction. [m]
    b : float
        Semi-axis across the rolling direction. [m]
    Q : float
        Normal load. [N]
    """

    a: float
    b: float
    Q: float

    @property
    def area(self) -> float:
        """Contact area pi*a*b. [m^2]"""
        return math.pi * self.a * self.b

    @property
    def p_mean(self) -> float:
        """Mean contact pressure Q/(pi*a*b) (R9, R16). [Pa]"""
        return self.Q / self.area if self.Q > 0 else 0.0

    @property
    def p_max(self) -> float:
        """Peak Hertz pressure 1.5*p_mean (R16). [Pa]"""
        return 1.5 * self.p_mean


def shear_modulus(E: float, nu: float) -> float:
    """Shear modulus G = E / (2 (1 + nu)).

    Parameters
    ----------
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]

    Returns
    -------
    float
        Shear modulus. [Pa]
    """
    check_range("E", E, 0.0, lo_open=True, unit="Pa")
    check_range("nu", nu, 0.0, 0.5)
    return E / (2.0 * (1.0 + nu))


def contact_modulus(E: float, nu: float) -> float:
    """Hertz contact modulus E* of two bodies of the same material.

    1/E* = 2 (1 - nu^2) / E  (Johnson, Contact Mechanics, 1985, eq. 4.22).

    Parameters
    ----------
    E : float
        Young's modulus of both bodies. [Pa]
    nu : float
        Poisson's ratio of both bodies. [-]

    Returns
    -------
    float
        Contact modulus E*. [Pa]
    """
    check_range("E", E, 0.0, lo_open=True, unit="Pa")
    check_range("nu", nu, 0.0, 0.5)
    return E / (2.0 * (1.0 - nu * nu))


def _curvature(radius: float) -> float:
    return 0.0 if math.isinf(radius) else 1.0 / radius


@functools.lru_cache(maxsize=256)
def hertz_shape(
    wheel_radius: float,
    rail_profile_radius: float,
    wheel_transverse_radius: float = math.inf,
    E: float = DEFAULTS.E,
    nu: float = DEFAULTS.nu,
) -> tuple[float, float]:
    """Load-independent Hertz coefficients: a = ca * Q**(1/3), b = cb * Q**(1/3).

    The exact Hertz solution with complete elliptic integrals (R16). The
    ellipse's shape depends only on the geometry; its size grows as Q**(1/3),
    so the transcendental equation is solved once per geometry (cached).

    Parameters
    ----------
    wheel_radius : float
        Wheel rolling radius (curvature in the rolling plane). [m]
    rail_profile_radius : float
        Rail head transverse profile radius. [m]
    wheel_transverse_radius : float, optional
        Wheel tread transverse radius; ``inf`` for a flat tread (R21),
        negative for a concave (hollow) tread. [m]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]

    Returns
    -------
    (ca, cb) : tuple of float
        Coefficients so that a = ca*Q**(1/3), b = cb*Q**(1/3). [m N^(-1/3)]

    Notes
    -----
    With the gap z = A x^2 + B y^2 (A = 1/(2 R_wheel), B = (1/R_rail +
    1/R_wheel,transverse)/2), semi-axes major a_M and minor b_m, e^2 = 1 -
    (b_m/a_M)^2, the Hertz solution is (Johnson 1985, eqs. 4.39-4.41)

        B_large/A_small = [(a_M/b_m)^2 E(e) - K(e)] / [K(e) - E(e)]
        a_M^3 = 3 Q (K(e) - E(e)) / (2 pi A_small E* e^2)

    where K, E are complete elliptic integrals with parameter m = e^2
    (``scipy.special.ellipk``, ``ellipe``). The major axis lies along the
    direction of smaller relative curvature.
    """
    check_range("wheel_radius", wheel_radius, 0.0, lo_open=True, unit="m")
    check_range("rail_profile_radius", rail_profile_radius, 0.0, lo_open=True, unit="m")
    if math.isnan(wheel_transverse_radius) or wheel_transverse_radius == 0.0:
        raise ValueError(
            f"wheel_transverse_radius = {wheel_transverse_radius!r} is outside the "
            "accepted range: nonzero (inf for a flat tread, < 0 for a hollow tread) m"
        )
    estar = contact_modulus(E, nu)
    A = 0.5 * _curvature(wheel_radius)
    B = 0.5 * (_curvature(rail_profile_radius) + _curvature(wheel_transverse_radius))
    if not (A > 0.0 and B > 0.0):
        raise ValueError(
            f"relative curvatures A = {A!r} 1/m, B = {B!r} 1/m give no point contact; "
            "accepted range: both > 0 (wheel_transverse_radius must exceed "
            "rail_profile_radius for a hollow tread)"
        )
    small, large = min(A, B), max(A, B)
    ratio = large / small
    if ratio == 1.0:
        major = minor = (3.0 / (8.0 * small * estar)) ** (1.0 / 3.0)
    else:

        def residual(m: float) -> float:
            K, Ee = ellipk(m), ellipe(m)
            return ((Ee / (1.0 - m)) - K) / (K - Ee) - ratio

        # For small m, ratio - 1 = 0.75 m + O(m^2) (series of K and E); bracket
        # the root from that, away from where K - E loses all digits.
        m_series = (ratio - 1.0) / 0.75
        if m_series < 1e-9:
            m = m_series  # relative error O(m) < 1e-9 in the axes
        else:
            m = brentq(residual, min(0.5 * m_series, 1e-3), 1.0 - 1e-15, xtol=1e-300, rtol=1e-15,
                       maxiter=500)
        K, Ee = ellipk(m), ellipe(m)
        major = (3.0 * (K - Ee) / (2.0 * math.pi * small * estar * m)) ** (1.0 / 3.0)
        minor = major * math.sqrt(1.0 - m)
    major, minor = float(major), float(minor)
    if A <= B:  # smaller curvature along the rolling direction: a is the major axis
        return (major, minor)
    return (minor, major)


def hertz_ellipse(
    Q: float,
    wheel_radius: float = DEFAULTS.wheel_radius,
    rail_profile_radius: float = 0.30,
    wheel_transverse_radius: float = math.inf,
    E: float = DEFAULTS.E,
    nu: float = DEFAULTS.nu,
) -> ContactEllipse:
    """Hertz contact ellipse of a wheel on a rail.

    Parameters
    ----------
    Q : float
        Vertical wheel load. [N]
    wheel_radius : float
        Wheel rolling radius; default 0.46 m (R21). [m]
    rail_profile_radius : float
        Rail head transverse profile radius; default 0.30 m (R21). [m]
    wheel_transverse_radius : float
        Wheel tread transverse radius; ``inf`` (flat tread, R21). [m]
    E : float
        Young's modulus; default 210 GPa (R21). [Pa]
    nu : float
        Poisson's ratio; default 0.3 (R21). [-]

    Returns
    -------
    ContactEllipse
        Semi-axes a (rolling direction) and b (lateral). [m]

    Notes
    -----
    Exact Hertz solution (R16); see :func:`hertz_shape`. p_m = Q/(pi a b),
    p_0 = 1.5 p_m.
    """
    check_range("Q", Q, 0.0, unit="N")
    ca, cb = hertz_shape(float(wheel_radius), float(rail_profile_radius),
                         float(wheel_transverse_radius), float(E), float(nu))
    q3 = float(Q) ** (1.0 / 3.0)
    return ContactEllipse(a=ca * q3, b=cb * q3, Q=float(Q))


def line_contact_half_width(
    p0: float, disc_radius_1: float = 0.0235, disc_radius_2: float = 0.0235,
    E: float = DEFAULTS.E, nu: float = DEFAULTS.nu,
) -> float:
    """Half-width of a Hertz line contact of two parallel cylinders for a peak pressure.

    b_l = 2 R p0 / E*,  1/R = 1/R1 + 1/R2  (Johnson 1985, eq. 4.43-4.45).

    Parameters
    ----------
    p0 : float
        Peak Hertz pressure. [Pa]
    disc_radius_1, disc_radius_2 : float
        Disc radii; default 23.5 mm (SUROS, R21). [m]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]

    Returns
    -------
    float
        Half-width of the contact strip in the rolling direction. [m]
    """
    check_range("p0", p0, 0.0, lo_open=True, unit="Pa")
    check_range("disc_radius_1", disc_radius_1, 0.0, lo_open=True, unit="m")
    check_range("disc_radius_2", disc_radius_2, 0.0, lo_open=True, unit="m")
    R = 1.0 / (1.0 / disc_radius_1 + 1.0 / disc_radius_2)
    return 2.0 * R * p0 / contact_modulus(E, nu)


def line_contact_load(p0: float, disc_width: float = 0.010, **disc) -> float:
    """Normal load of a twin-disc line contact for a peak pressure.

    Q = pi b_l L p0 / 2, the line-contact relation p0 = 2 Q / (pi b_l L) (R17).

    Parameters
    ----------
    p0 : float
        Peak Hertz pressure. [Pa]
    disc_width : float
        Contact width L; default 10 mm (SUROS, R21). [m]
    **disc
        ``disc_radius_1``, ``disc_radius_2`` [m], ``E`` [Pa], ``nu`` [-],
        passed to :func:`line_contact_half_width`.

    Returns
    -------
    float
        Normal load. [N]
    """
    check_range("disc_width", disc_width, 0.0, lo_open=True, unit="m")
    b_l = line_contact_half_width(p0, **disc)
    return math.pi * b_l * disc_width * p0 / 2.0


def twin_disc_ellipse(p0: float, disc_width: float = 0.010, **disc) -> ContactEllipse:
    """Equivalent contact ellipse of the twin-disc line contact (report 4.1.2, R17).

    Keeps the contact length in the rolling direction and the contact area:
    a = b_l (line-contact half-width), b = 2 L / pi. For L = 10 mm, b = 6.37 mm,
    the value the report prints for Figure 32.

    Parameters
    ----------
    p0 : float
        Peak Hertz pressure of the line contact. [Pa]
    disc_width : float
        Disc (contact) width L. [m]
    **disc
        ``disc_radius_1``, ``disc_radius_2`` [m], ``E`` [Pa], ``nu`` [-].

    Returns
    -------
    ContactEllipse
        Equivalent ellipse; its p_mean is (pi/4) p0 (R9).
    """
    b_l = line_contact_half_width(p0, **disc)
    Q = line_contact_load(p0, disc_width, **disc)
    return ContactEllipse(a=b_l, b=2.0 * disc_width / math.pi, Q=Q)


# --- Kalker's coefficients ------------------------------------------------------------

_NU_NODES = (0.0, 0.25, 0.5)


def _load_kalker_table() -> dict[str, np.ndarray]:
    """{'a_over_b': array (10, 3, 3), 'b_over_a': ...}: [g index, (c11,c22,c23), nu]."""
    text = resources.files("torcreep").joinpath("physics/data/kalker_creep_coefficients.csv").read_text()
    rows = list(csv.DictReader(text.splitlines()))
    out: dict[str, np.ndarray] = {}
    for side in ("a_over_b", "b_over_a"):
        sel = sorted((r for r in rows if r["side"] == side), key=lambda r: float(r["g"]))
        arr = np.empty((len(sel), 3, 3))
        for i, r in enumerate(sel):
            for j, c in enumerate(("C11", "C22", "C23")):
                for k, nu in enumerate(("nu0", "nu025", "nu05")):
                    arr[i, j, k] = float(r[f"{c}_{nu}"])
        out[side] = arr
        out[side + "_g"] = np.array([float(r["g"]) for r in sel])
    return out


# Loaded once at import (an FMU host may delete the package folder later).
_KALKER_TABLE = _load_kalker_table()


def _kalker_table() -> dict[str, np.ndarray]:
    return _KALKER_TABLE


def _asymptotes(side: str, g: float, nu: float) -> np.ndarray:
    """Kalker's asymptotic (g -> 0) forms of c11, c22, c23 (Kalker 1967; 1990, Table E3)."""
    lam = math.log(16.0 / (g * g))
    if side == "a_over_b":  # contact narrow in the rolling direction
        c11 = math.pi ** 2 / (4.0 * (1.0 - nu))
        c22 = math.pi ** 2 / 4.0
        c23 = math.pi * math.sqrt(g) / (3.0 * (1.0 - nu)) * (
            1.0 + nu * (0.5 * lam + math.log(4.0) - 5.0))
    else:  # contact long in the rolling direction
        c11 = 2.0 * math.pi / ((lam - 2.0 * nu) * g) * (
            1.0 + (3.0 - math.log(4.0)) / (lam - 2.0 * nu))
        d = (1.0 - nu) * lam + 2.0 * nu
        c22 = 2.0 * math.pi / (d * g) * (1.0 + (1.0 - nu) * (3.0 - math.log(4.0)) / d)
        c23 = 1.0 / g  # shape only: our reading, scaled to the table below (see Notes)
    return np.array([c11, c22, c23])


def _nu_quadratic(values: np.ndarray, nu: float) -> np.ndarray:
    """Lagrange quadratic through nu = 0, 0.25, 0.5 along the last axis."""
    x0, x1, x2 = _NU_NODES
    w0 = (nu - x1) * (nu - x2) / ((x0 - x1) * (x0 - x2))
    w1 = (nu - x0) * (nu - x2) / ((x1 - x0) * (x1 - x2))
    w2 = (nu - x0) * (nu - x1) / ((x2 - x0) * (x2 - x1))
    return values[..., 0] * w0 + values[..., 1] * w1 + values[..., 2] * w2


def kalker_coefficients(a_over_b: float, nu: float) -> tuple[float, float, float]:
    """Kalker's linear creep coefficients c11, c22, c23 for an ellipse a/b.

    Parameters
    ----------
    a_over_b : float
        Ratio of the longitudinal to the lateral semi-axis. [-]
    nu : float
        Poisson's ratio, 0 to 0.5. [-]

    Returns
    -------
    (c11, c22, c23) : tuple of float
        Dimensionless coefficients. [-]

    Notes
    -----
    R18. Kalker's table (``data/kalker_creep_coefficients.csv``) has rows
    g = a/b <= 1 and g = b/a <= 1 at steps of 0.1 and columns nu = 0, 0.25,
    0.5. Between nodes 1/C is interpolated linearly in g and quadratically
    (Lagrange, through the three nodes) in nu, so table nodes are reproduced
    exactly. Below g = 0.1 Kalker's asymptotic forms are used, multiplied by a
    constant per coefficient so that they meet the table at g = 0.1
    (continuity). For c23 with b/a -> 0 we use the 1/g shape only; this
    regime (a contact ten times longer than wide) does not occur in
    wheel-rail or twin-disc contacts.
    """
    check_range("a_over_b", a_over_b, 0.0, lo_open=True)
    check_range("nu", nu, 0.0, 0.5)
    table = _kalker_table()
    if a_over_b <= 1.0:
        side, g = "a_over_b", a_over_b
    else:
        side, g = "b_over_a", 1.0 / a_over_b
    grid = table[side + "_g"]
    inv = 1.0 / table[side]  # (10, 3 coefficients, 3 nu)
    inv_nu = _nu_quadratic(inv, nu)  # (10, 3)
    if g >= grid[0]:
        i = min(int(np.searchsorted(grid, g, side="right")) - 1, len(grid) - 2)
        t = (g - grid[i]) / (grid[i + 1] - grid[i])
        inv_c = inv_nu[i] * (1.0 - t) + inv_nu[i + 1] * t
        c = 1.0 / inv_c
    else:
        anchor = 1.0 / inv_nu[0]
        c = _asymptotes(side, g, nu) * anchor / _asymptotes(side, grid[0], nu)
    return float(c[0]), float(c[1]), float(c[2])
