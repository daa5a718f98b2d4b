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

from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError

__all__ = [
    "ContactEllipse",
    "mean_contact_pressure",
    "shear_modulus",
    "contact_modulus",
    "hertz_ellipse",
    "hertz_shape",
    "line_contact_half_width",
    "line_contact_load",
    "twin_disc_ellipse",
    "kalker_coefficients",
    "carlson_rf",
    "carlson_rd",
    "ellipk",
    "ellipe",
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
        return mean_contact_pressure(self.Q, self.a, self.b) if self.Q > 0 else 0.0

    @property
    def p_max(self) -> float:
        """Peak Hertz pressure 1.5*p_mean (R16). [Pa]"""
        return 1.5 * self.p_mean


def mean_contact_pressure(Q, a, b):
    """Mean pressure of an elliptical contact, p_m = Q/(pi a b).

    Parameters
    ----------
    Q : float or ndarray
        Normal load. [N]
    a, b : float or ndarray
        Semi-axes of the contact ellipse (> 0). [m]

    Returns
    -------
    float or ndarray
        Mean contact pressure. [Pa]

    Notes
    -----
    R9 (MODEL_NOTES): the p_m of Eq. 5 for a wheel-rail contact; the twin-disc rig's line
    contact uses p_m = (pi/4) p0 instead (R9). The one place this mean is written: the
    field engines, the FMU's rail model, the diagnosis and :class:`ContactEllipse` call it.
    """
    return Q / (math.pi * a * b)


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


# --- Complete elliptic integrals (plain Python: no scipy on the FMU path, issue 9) ----

# Carlson's stopping tolerance r (Carlson 1995): with the series below carried to
# seventh order (DLMF 19.36.1, 19.36.2) the truncation error is far below one ulp.
_CARLSON_R = 2.0 ** -53


def _check_carlson_args(x: float, y: float, z: float, zero_ok: str) -> None:
    for name, v in (("x", x), ("y", y), ("z", z)):
        check_range(name, v, 0.0)
    zeros = [name for name, v in (("x", x), ("y", y), ("z", z)) if v == 0.0]
    if len(zeros) > 1 or (zeros and zeros[0] not in zero_ok):
        raise TorcreepInputError(
            f"x, y, z = {x!r}, {y!r}, {z!r} are outside the accepted range: "
            f"all >= 0 with at most one of {', '.join(zero_ok)} zero")


def carlson_rf(x: float, y: float, z: float) -> float:
    """Carlson's symmetric elliptic integral of the first kind R_F(x, y, z).

    R_F(x, y, z) = 1/2 int_0^inf dt / sqrt((t + x)(t + y)(t + z))  (DLMF 19.16.1).

    Parameters
    ----------
    x, y, z : float
        Arguments, >= 0, at most one of them zero. [-]

    Returns
    -------
    float
        R_F(x, y, z). [-]

    Notes
    -----
    Duplication (Carlson 1995, Numer. Algorithms 10, 13-26; DLMF 19.36.1): x <- (x + lambda)/4 with lambda = sqrt(x y) + sqrt(y z) +
    sqrt(z x), and the same for y, z and their mean A, until 4^-n Q < |A_n|
    with Q = (3 r)^(-1/6) max|A_0 - x_i|, then the series in the elementary
    symmetric functions E2, E3 of X = (A_0 - x) / (4^n A_n), Y, Z = -X - Y:
    A_n^(-1/2) (1 - E2/10 + E3/14 + E2^2/24 - 3 E2 E3/44 - 5 E2^3/208
    + 3 E3^2/104 + E2^2 E3/16). About 3 ulp against a 60-digit reference.
    """
    x, y, z = float(x), float(y), float(z)
    _check_carlson_args(x, y, z, "xyz")
    x0, y0 = x, y
    a0 = (x + y + z) / 3.0
    q = (3.0 * _CARLSON_R) ** (-1.0 / 6.0) * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    a, f = a0, 1.0
    while f * q >= abs(a):
        sx, sy, sz = math.sqrt(x), math.sqrt(y), math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        a, x, y, z = 0.25 * (a + lam), 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
        f *= 0.25
    X = (a0 - x0) * f / a
    Y = (a0 - y0) * f / a
    Z = -(X + Y)
    e2 = X * Y - Z * Z
    e3 = X * Y * Z
    s = (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0
         - 5.0 * e2 ** 3 / 208.0 + 3.0 * e3 * e3 / 104.0 + e2 * e2 * e3 / 16.0)
    return s / math.sqrt(a)


def carlson_rd(x: float, y: float, z: float) -> float:
    """Carlson's symmetric elliptic integral of the second kind R_D(x, y, z).

    R_D(x, y, z) = 3/2 int_0^inf dt / (sqrt((t + x)(t + y)) (t + z)^(3/2))
    (DLMF 19.16.5).

    Parameters
    ----------
    x, y : float
        Arguments, >= 0, at most one of them zero. [-]
    z : float
        Argument, > 0. [-]

    Returns
    -------
    float
        R_D(x, y, z). [-]

    Notes
    -----
    Duplication (Carlson 1995; DLMF 19.36.2) as in
    :func:`carlson_rf`, accumulating 3 sum 4^-k / (sqrt(z_k) (z_k + lambda_k)),
    with A_0 = (x + y + 3 z)/5, Q = (r/4)^(-1/6) max|A_0 - x_i| and the series
    in E2..E5 of X, Y, Z = -(X + Y)/3 carried to seventh order. About 3 ulp
    against a 60-digit reference.
    """
    x, y, z = float(x), float(y), float(z)
    _check_carlson_args(x, y, z, "xy")
    x0, y0 = x, y
    a0 = (x + y + 3.0 * z) / 5.0
    q = (0.25 * _CARLSON_R) ** (-1.0 / 6.0) * max(abs(a0 - x), abs(a0 - y), abs(a0 - z))
    a, f, tail = a0, 1.0, 0.0
    while f * q >= abs(a):
        sx, sy, sz = math.sqrt(x), math.sqrt(y), math.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        tail += f / (sz * (z + lam))
        a, x, y, z = 0.25 * (a + lam), 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
        f *= 0.25
    X = (a0 - x0) * f / a
    Y = (a0 - y0) * f / a
    Z = -(X + Y) / 3.0
    xy, z2 = X * Y, Z * Z
    e2 = xy - 6.0 * z2
    e3 = (3.0 * xy - 8.0 * z2) * Z
    e4 = 3.0 * (xy - z2) * z2
    e5 = xy * z2 * Z
    s = (1.0 - 3.0 * e2 / 14.0 + e3 / 6.0 + 9.0 * e2 * e2 / 88.0 - 3.0 * e4 / 22.0
         - 9.0 * e2 * e3 / 52.0 + 3.0 * e5 / 26.0 - e2 ** 3 / 16.0 + 3.0 * e3 * e3 / 40.0
         + 3.0 * e2 * e4 / 20.0 + 45.0 * e2 * e2 * e3 / 272.0 - 9.0 * (e3 * e4 + e2 * e5) / 68.0)
    return f * s / a / math.sqrt(a) + 3.0 * tail


def ellipk(m: float) -> float:
    """Complete elliptic integral of the first kind K(m), parameter m = k^2.

    K(m) = int_0^(pi/2) dtheta / sqrt(1 - m sin^2 theta) = R_F(0, 1 - m, 1)
    (DLMF 19.2(ii), 19.25.1), the convention of ``scipy.special.ellipk``.

    Parameters
    ----------
    m : float
        Parameter, m <= 1; K(1) = inf. [-]

    Returns
    -------
    float
        K(m). [-]
    """
    check_range("m", m, hi=1.0)
    m = float(m)
    if m == 1.0:
        return math.inf
    return carlson_rf(0.0, 1.0 - m, 1.0)


def ellipe(m: float) -> float:
    """Complete elliptic integral of the second kind E(m), parameter m = k^2.

    E(m) = int_0^(pi/2) sqrt(1 - m sin^2 theta) dtheta (DLMF 19.2(ii)), the
    convention of ``scipy.special.ellipe``.

    Parameters
    ----------
    m : float
        Parameter, m <= 1; E(1) = 1. [-]

    Returns
    -------
    float
        E(m). [-]

    Notes
    -----
    DLMF 19.25.1, with k'^2 = 1 - m:
    K - E = (m/3) R_D(0, k'^2, 1) and E - k'^2 K = (m k'^2/3) R_D(0, 1, k'^2).
    For 0 <= m < 1 the second, E = k'^2 (R_F(0, k'^2, 1) + (m/3) R_D(0, 1, k'^2)),
    adds positive terms (no cancellation as m -> 1, where K diverges); for
    m < 0 the first, E = R_F(0, k'^2, 1) + (|m|/3) R_D(0, k'^2, 1).
    """
    check_range("m", m, hi=1.0)
    m = float(m)
    if m == 1.0:
        return 1.0
    y = 1.0 - m
    if m < 0.0:
        return carlson_rf(0.0, y, 1.0) - m / 3.0 * carlson_rd(0.0, y, 1.0)
    return y * (carlson_rf(0.0, y, 1.0) + m / 3.0 * carlson_rd(0.0, 1.0, y))


# Smallest (b/a)^2 the shape solve considers: curvature ratios up to about 3e297.
_LOG_Y_MIN = math.log(1e-300)


def _hertz_ratio_residual(t: float, log_ratio: float) -> tuple[float, float, float]:
    """F(t) = ln(R_D(0,1,y) / R_D(0,y,1)) - ln(B/A), y = e^t, and F'(t); also R_D(0,y,1)."""
    y = math.exp(t)
    m = -math.expm1(t)
    p = carlson_rd(0.0, y, 1.0)
    q = carlson_rd(0.0, 1.0, y)
    if m < 1e-4:
        # ln(B/A) = 3m/4 + 3m^2/8 + O(m^3) (series of K, E), so F'(t) = -3/4 + O(m^2):
        # the closed form below would lose digits to cancellation here.
        slope = -0.75
    else:
        # dK/dm = R_D(0,1,y)/6, dE/dm = -R_D(0,y,1)/6 (from DLMF 19.4.1 and 19.25.1)
        k = carlson_rf(0.0, y, 1.0)
        slope = (-(3.0 * k - 0.5 * p - 1.5 * y * q + m * q) / (m * q)
                 + y * (q - p) / (2.0 * m * p))
    return math.log(q / p) - log_ratio, slope, p


def _hertz_shape_solve(ratio: float) -> tuple[float, float]:
    """Solve Hertz's shape equation for t = ln((b_m/a_M)^2); returns (t, R_D(0, e^t, 1)).

    Newton on F(t) (see :func:`_hertz_ratio_residual`) with a bisection
    safeguard inside the bracket [ln y_min, 0].
    """
    log_ratio = math.log(ratio)
    lo, hi = _LOG_Y_MIN, 0.0  # F(hi) = -ln(ratio) < 0; F decreases in t
    f_lo = _hertz_ratio_residual(lo, log_ratio)[0]
    if not f_lo > 0.0:
        raise TorcreepInputError(
            f"curvature ratio B/A = {ratio!r} is outside the accepted range "
            f"[1, {math.exp(log_ratio + f_lo):.3g}] (radii differing by ~300 orders of magnitude)")
    t = max(-4.0 / 3.0 * log_ratio, lo)  # first-order series: b/a ~ (A/B)^(2/3)
    for _ in range(100):
        f, slope, p = _hertz_ratio_residual(t, log_ratio)
        if f > 0.0:
            lo = t
        elif f < 0.0:
            hi = t
        else:
            return t, p
        step = -f / slope
        t_new = t + step
        if not lo <= t_new <= hi:  # safeguard: never leave the bracket
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) <= 1e-9 * max(1.0, abs(t)):
            # Newton's error is now O(step^2) and O(1e-10 step) from the slope: round-off
            return t_new, carlson_rd(0.0, math.exp(t_new), 1.0)
        t = t_new
    raise RuntimeError(f"Hertz shape solve did not converge for B/A = {ratio!r}")  # pragma: no cover


def _curvature(radius: float) -> float:
    return 0.0 if math.isinf(radius) else 1.0 / radius


@functools.lru_cache(maxsize=256)
def hertz_shape(
    wheel_radius: float,
    rail_profile_radius: float,
    wheel_transverse_radius: float = DEFAULTS.wheel_transverse_radius,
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

    where K, E are complete elliptic integrals with parameter m = e^2 (R16
    names scipy's ``ellipk``, ``ellipe``; the same exact integrals are
    computed here in plain Python, :func:`ellipk`, :func:`ellipe`, so the FMU
    imports no scipy, whose own libgfortran makes C hosts abort at exit,
    issue 9). The major axis lies along the direction of smaller relative
    curvature.

    With y = 1 - m = (b_m/a_M)^2 and DLMF 19.25.1 (K - E = (m/3) R_D(0, y, 1),
    E - y K = (m y/3) R_D(0, 1, y)) both relations lose their differences:

        B_large/A_small = R_D(0, 1, y) / R_D(0, y, 1)
        a_M^3 = Q R_D(0, y, 1) / (2 pi A_small E*)

    so nearly circular contacts (m -> 0, where K - E cancels) are as accurate
    as any other; ratio 1 gives R_D(0, 1, 1) = 3 pi/4, the sphere's
    a^3 = 3 Q/(8 A E*). The first equation is solved for t = ln y by Newton
    (F(t) is decreasing and convex, F' between -1 and -3/4, so from the
    first-order start t = -(4/3) ln(B/A) it converges in a few steps) with a
    bisection safeguard, for ratios up to about 3e297.
    """
    check_range("wheel_radius", wheel_radius, 0.0, lo_open=True, unit="m")
    check_range("rail_profile_radius", rail_profile_radius, 0.0, lo_open=True, unit="m")
    if math.isnan(wheel_transverse_radius) or wheel_transverse_radius == 0.0:
        raise TorcreepInputError(
            f"wheel_transverse_radius = {wheel_transverse_radius!r} is outside the "
            "accepted range: nonzero (inf for a flat tread, < 0 for a hollow tread) m"
        )
    estar = contact_modulus(E, nu)
    A = 0.5 * _curvature(wheel_radius)
    B = 0.5 * (_curvature(rail_profile_radius) + _curvature(wheel_transverse_radius))
    if not (A > 0.0 and B > 0.0):
        raise TorcreepInputError(
            f"relative curvatures A = {A!r} 1/m, B = {B!r} 1/m give no point contact; "
            "accepted range: both > 0 (wheel_transverse_radius must exceed "
            "rail_profile_radius for a hollow tread)"
        )
    small, large = min(A, B), max(A, B)
    ratio = large / small
    if ratio == 1.0:
        major = minor = (3.0 / (8.0 * small * estar)) ** (1.0 / 3.0)
    else:
        t, rd_y1 = _hertz_shape_solve(ratio)
        major = (rd_y1 / (2.0 * math.pi * small * estar)) ** (1.0 / 3.0)
        minor = major * math.exp(0.5 * t)
    major, minor = float(major), float(minor)
    if A <= B:  # smaller curvature along the rolling direction: a is the major axis
        return (major, minor)
    return (minor, major)


def hertz_ellipse(
    Q: float,
    wheel_radius: float = DEFAULTS.wheel_radius,
    rail_profile_radius: float = DEFAULTS.rail_profile_radius,
    wheel_transverse_radius: float = DEFAULTS.wheel_transverse_radius,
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
        out[side + "_ln_g"] = np.log(out[side + "_g"])
        out[side + "_slopes"] = _not_a_knot_slopes(out[side + "_ln_g"])
    return out


def _not_a_knot_slopes(x: np.ndarray) -> np.ndarray:
    """Matrix S with d = S @ y: the node slopes of the not-a-knot cubic spline through (x, y).

    Notes
    -----
    The spline's slopes d_i solve the tridiagonal continuity equations of the
    second derivative, h_i d_(i-1) + 2 (h_(i-1) + h_i) d_i + h_(i-1) d_(i+1)
    = 3 (h_i δ_(i-1) + h_(i-1) δ_i), with h_i = x_(i+1) − x_i and
    δ_i = (y_(i+1) − y_i)/h_i, closed by "not-a-knot" ends (the third
    derivative continuous at the second and the last-but-one node; de Boor,
    *A Practical Guide to Splines*, 1978, ch. IV). They are linear in y, so the
    matrix is computed once per grid and the spline of any column costs one
    product.
    """
    n = len(x)
    h = np.diff(x)
    lhs = np.zeros((n, n))
    rhs = np.zeros((n, n))  # rhs @ y is the right-hand side
    dy = np.zeros((n - 1, n))  # dy @ y = δ
    for i in range(n - 1):
        dy[i, i], dy[i, i + 1] = -1.0 / h[i], 1.0 / h[i]
    for i in range(1, n - 1):
        lhs[i, i - 1:i + 2] = h[i], 2.0 * (h[i - 1] + h[i]), h[i - 1]
        rhs[i] = 3.0 * (h[i] * dy[i - 1] + h[i - 1] * dy[i])
    s = h[0] + h[1]
    lhs[0, :2] = h[1], s
    rhs[0] = ((h[0] + 2.0 * s) * h[1] * dy[0] + h[0] ** 2 * dy[1]) / s
    s = h[-1] + h[-2]
    lhs[-1, -2:] = s, h[-2]
    rhs[-1] = (h[-1] ** 2 * dy[-2] + (2.0 * s + h[-1]) * h[-2] * dy[-1]) / s
    return np.linalg.solve(lhs, rhs)


def _hermite(x: np.ndarray, y: np.ndarray, d: np.ndarray, xq: float) -> np.ndarray:
    """Cubic Hermite interpolant through nodes x (values y, slopes d, rows = nodes) at xq."""
    i = min(max(int(np.searchsorted(x, xq, side="right")) - 1, 0), len(x) - 2)
    h = x[i + 1] - x[i]
    t = (xq - x[i]) / h
    h00, h10 = (1.0 + 2.0 * t) * (1.0 - t) ** 2, t * (1.0 - t) ** 2
    h01, h11 = t * t * (3.0 - 2.0 * t), t * t * (t - 1.0)
    return h00 * y[i] + h10 * h * d[i] + h01 * y[i + 1] + h11 * h * d[i + 1]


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
    R18 (revised, issue 23). Kalker's table (``data/kalker_creep_coefficients.csv``)
    has rows g = a/b <= 1 and g = b/a <= 1 at steps of 0.1 and columns
    nu = 0, 0.25, 0.5. At each node 1/C is interpolated in nu with the
    Lagrange quadratic through the three columns (exact in nu where C is
    proportional to 1/(1 - nu), as c11 of narrow contacts); between nodes ln C
    is interpolated in ln g by the not-a-knot cubic spline through the ten
    nodes of its side (power laws such as c23 ~ sqrt(g) and c11 ~ 1/g are
    straight lines there). Against the exact linear theory (CONTACT,
    Vollebregt's implementation of Kalker's theory; docs/model.md §1 gives
    the table) this is within 0.25 % of the exact values between nodes for
    a/b 0.15-8 and nu 0.25-0.3 (the table's rounding; 0.02 % of the exact
    shape), where 1/C linear in g (the former reading) is off by up to 2.3 %
    and C linear in g (CONTACT's ``linrol``) by up to 15 %. Table nodes are
    reproduced to round-off. Below g = 0.1
    Kalker's asymptotic forms are used, multiplied by a constant per
    coefficient so that they meet the table at g = 0.1 (continuity). For c23
    with b/a -> 0 we use the 1/g shape only; this regime (a contact ten times
    longer than wide) does not occur in wheel-rail or twin-disc contacts.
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
        ln_c = -np.log(inv_nu)
        c = np.exp(_hermite(table[side + "_ln_g"], ln_c, table[side + "_slopes"] @ ln_c, math.log(g)))
    else:
        anchor = 1.0 / inv_nu[0]
        c = _asymptotes(side, g, nu) * anchor / _asymptotes(side, grid[0], nu)
    return float(c[0]), float(c[1]), float(c[2])
