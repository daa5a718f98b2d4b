"""The twin-disc rig variant of the TOR product model (report 4.2, Eq. 10, R14)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from torcreep._validation import check_choice, check_range
from torcreep.defaults import DEFAULTS
from torcreep.physics.contact import line_contact_half_width, line_contact_load
from torcreep.physics.creep import adhesion_coefficient, tor_creep_force_vec
from torcreep.physics.polach import POLACH_REPORT, PolachParameters
from torcreep.physics.tor import (
    ConsumptionLaw,
    capped_mass,
    check_calibration_range,
    consumption_kernel,
    tor_friction_coefficient,
)
from torcreep.products.catalogue import Product

#: engines of :func:`mass_history`
MASS_HISTORY_ENGINES = ("auto", "compiled", "python")

__all__ = ["TwinDiscRig", "TwinDiscResult", "simulate_twin_disc"]


@dataclass(frozen=True)
class TwinDiscRig:
    """A twin-disc rig (defaults: SUROS, R21).

    Attributes
    ----------
    disc_radius : float
        Radius of both discs (47 mm diameter). [m]
    disc_width : float
        Contact width. [m]
    speed : float
        Rolling speed (400 rpm on 23.5 mm radius, about 0.98 m/s). [m/s]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    rig_factor : float
        Factor on the applied mass (section 4.3.1: 5 to fit twin-disc and
        full-scale data with one parameter set, R14). [-]
    """

    disc_radius: float = 0.0235
    disc_width: float = 0.010
    speed: float = 400.0 / 60.0 * 2.0 * math.pi * 0.0235
    E: float = DEFAULTS.E
    nu: float = DEFAULTS.nu
    rig_factor: float = DEFAULTS.rig_factor

    def __post_init__(self):
        check_range("disc_radius", self.disc_radius, 0.0, lo_open=True, unit="m")
        check_range("disc_width", self.disc_width, 0.0, lo_open=True, unit="m")
        check_range("speed", self.speed, 0.0, unit="m/s")
        check_range("rig_factor", self.rig_factor, 0.0, lo_open=True)


@dataclass(frozen=True)
class TwinDiscResult:
    """Per-cycle result of :func:`simulate_twin_disc`.

    Attributes
    ----------
    mu : ndarray
        Friction coefficient of each cycle (Eq. 8). [-]
    adhesion : ndarray
        Adhesion coefficient T/N at the cycle's creepage (Eq. 2). [-]
    mass : ndarray
        Product mass in the contact entering each cycle, after that cycle's
        application. [kg]
    consumed : ndarray
        Mass consumed in each cycle. [kg]
    """

    mu: np.ndarray
    adhesion: np.ndarray
    mass: np.ndarray
    consumed: np.ndarray


def mass_history(product: Product, applied, f_p, f_c, initial_mass: float = 0.0,
                 engine: str = "auto"):
    """Product mass in a repeated contact, cycle by cycle (Eq. 10, R7, R14).

    Parameters
    ----------
    product : Product
        Table 7 parameters.
    applied : ndarray
        Effective mass added before each cycle (rig factor already applied). [kg]
    f_p, f_c : ndarray
        Pressure and creepage factors of each cycle (Eq. 5, 6). [-]
    initial_mass : float
        Mass in the contact before the first cycle. [kg]
    engine : {"auto", "compiled", "python"}
        The numba-compiled loop or the plain one; both run the same
        :func:`torcreep.physics.tor.consumption_rate` source.

    Returns
    -------
    (mass, consumed) : ndarray, ndarray
        Mass entering each cycle after its application, and the mass consumed
        in it. [kg]
    """
    from torcreep.sim import _fastloop

    n = applied.size
    mass, consumed = np.empty(n), np.empty(n)
    f_p = np.ascontiguousarray(np.broadcast_to(f_p, (n,)), dtype=float)
    f_c = np.ascontiguousarray(np.broadcast_to(f_c, (n,)), dtype=float)
    applied = np.ascontiguousarray(applied, dtype=float)
    check_choice("engine", engine, MASS_HISTORY_ENGINES)
    if engine == "compiled" or (engine == "auto" and _fastloop.available()):
        _fastloop.mass_history(applied, f_p, f_c, product.params, float(initial_mass), mass, consumed)
        return mass, consumed
    m, m0 = float(initial_mass), 0.0
    for j in range(n):
        if applied[j] > 0.0:
            m += applied[j]
            m0 = applied[j]
        mass[j] = m
        dm = float(consumption_kernel(m, m0, product, f_p[j], f_c[j]))
        consumed[j] = dm
        m -= dm
    return mass, consumed


def repeated_contact(product: Product, applied_eff, cx, Q, a, b, p_mean, v, mu_clean,
                     polach: PolachParameters, E: float = DEFAULTS.E, nu: float = DEFAULTS.nu, *,
                     f_p=None, f_c=None, initial_mass: float = 0.0) -> TwinDiscResult:
    """Friction and adhesion of a repeated contact (twin-disc or full-scale rig), per cycle.

    Parameters
    ----------
    product : Product
        Table 7 parameters.
    applied_eff : ndarray
        Effective mass added before each cycle. [kg]
    cx : ndarray
        Creepage of each cycle. [-]
    Q : ndarray
        Normal load. [N]
    a, b : ndarray
        Contact semi-axes (rolling direction, lateral). [m]
    p_mean : ndarray
        Mean contact pressure (R9). [Pa]
    v : ndarray
        Rolling speed. [m/s]
    mu_clean : float or ndarray
        Clean friction coefficient, per cycle where it changes. [-]
    polach : PolachParameters
        kA, kS, A, B of the clean curve; its mu0 is replaced by ``mu_clean``.
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    f_p, f_c : ndarray, optional
        Consumption factors; default Eq. 5 and Eq. 6.
    initial_mass : float
        Mass in the contact before the first cycle. [kg]

    Returns
    -------
    TwinDiscResult

    Notes
    -----
    Eq. 10 (:func:`mass_history`); Eq. 4 and 8 with the cycle's mu_clean;
    Eq. 2 on the clean Polach curve at that mu_clean (R5, R20).
    """
    if f_p is None or f_c is None:  # Eq. 5 and 6, from the one consumption law
        law_p, law_c = ConsumptionLaw.of(product).factors(p_mean, cx, 0.0)
        f_p, f_c = (law_p if f_p is None else f_p), (law_c if f_c is None else f_c)
    mass, consumed = mass_history(product, np.asarray(applied_eff, dtype=float), f_p, f_c,
                                  initial_mass)
    mu, adhesion = contact_adhesion(product, mass, cx, Q, a, b, v, mu_clean, polach, E, nu)
    return TwinDiscResult(mu=mu, adhesion=adhesion, mass=mass, consumed=consumed)


def contact_adhesion(product: Product, mass, cx, Q, a, b, v, mu_clean, polach: PolachParameters,
                     E: float = DEFAULTS.E, nu: float = DEFAULTS.nu):
    """Friction coefficient and adhesion for product masses in a contact (Eq. 4, 8, 2).

    Parameters
    ----------
    product : Product
        mu_TOR, km, kx.
    mass : ndarray
        Product mass in the contact. [kg]
    cx : ndarray
        Creepage. [-]
    Q : ndarray
        Normal load. [N]
    a, b : ndarray
        Contact semi-axes. [m]
    v : ndarray
        Rolling speed. [m/s]
    mu_clean : float or ndarray
        Clean friction coefficient. [-]
    polach : PolachParameters
        kA, kS, A, B (mu0 replaced by ``mu_clean``).
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]

    Returns
    -------
    (mu, adhesion) : ndarray, ndarray
        Eq. 8 friction and the adhesion T/N of the clean Polach curve scaled
        by mu/mu_clean (Eq. 2, R5).
    """
    n = np.size(mass)
    mu_c = np.broadcast_to(np.asarray(mu_clean, dtype=float), (n,))
    adh_clean = clean_adhesion(cx, Q, a, b, v, mu_c, polach, E, nu)
    mu = tor_friction_coefficient(capped_mass(mass, product.kx), mu_c, product.mu_TOR, product.km)
    return mu, adh_clean * mu / mu_c


def clean_adhesion(cx, Q, a, b, v, mu_clean, polach: PolachParameters, E=DEFAULTS.E, nu=DEFAULTS.nu):
    """Adhesion T/N of the clean Polach curve (R19, R20) at mu_clean, per contact. [-]

    Parameters as :func:`contact_adhesion`; it does not depend on the product
    mass, so callers that vary only the mass can reuse it.
    """
    mu_c = np.asarray(mu_clean, dtype=float)
    clean = dataclasses.replace(polach, mu0=mu_c)
    Fx, Fy = tor_creep_force_vec(Q, v, cx, 0.0, 0.0, mu_c, a, b, E, nu, clean)
    return adhesion_coefficient(Fx, Fy, Q)


def simulate_twin_disc(product: Product, applied_mass, creepage=0.01, p0=1500e6, *,
                       mu_clean: float = DEFAULTS.mu_clean, polach: PolachParameters | None = None,
                       rig: TwinDiscRig = TwinDiscRig(), initial_mass: float = 0.0,
                       speed=None) -> TwinDiscResult:
    """Simulate a twin-disc test log of applications and load cycles (Eq. 10).

    Parameters
    ----------
    product : Product
        Table 7 parameters.
    applied_mass : array_like
        Weighed mass applied before each cycle (0 where none). [kg]
    creepage : float or array_like
        Creepage of each cycle. [-]
    p0 : float or array_like
        Peak Hertz pressure of each cycle. [Pa]
    mu_clean : float
        Clean friction coefficient (R4). [-]
    polach : PolachParameters, optional
        Clean-curve parameters; default the report's with mu0 = mu_clean.
    rig : TwinDiscRig
        Disc geometry, speed and the rig factor on applied mass (R14).
    initial_mass : float
        Product mass in the contact before the first cycle. [kg]
    speed : float or array_like, optional
        Rolling speed of each cycle; default ``rig.speed``. [m/s]

    Returns
    -------
    TwinDiscResult

    Notes
    -----
    Report Equation 10: m^j + dm^j = m^{j-1} + m_a^j. Each cycle: add the
    application (times the rig factor, R14); friction from the entering mass
    (Eq. 4, 8); consume dm (Eq. 3, 5-7) with m0 = the most recent
    application (R7) and p_m = (pi/4) p0 (R9). The adhesion is the clean
    Polach curve of the equivalent ellipse (R17) scaled by mu/mu_clean (Eq. 2).
    """
    applied = np.asarray(applied_mass, dtype=float).ravel()
    n = applied.size
    check_range("applied_mass", applied, 0.0, unit="kg")
    check_range("initial_mass", initial_mass, 0.0, unit="kg")
    cx = np.broadcast_to(np.asarray(creepage, dtype=float), (n,)).copy()
    p0v = np.broadcast_to(np.asarray(p0, dtype=float), (n,)).copy()
    v = np.broadcast_to(np.asarray(rig.speed if speed is None else speed, dtype=float), (n,)).copy()
    check_range("creepage", cx, -1.0, 1.0)
    check_range("p0", p0v, 0.0, lo_open=True, unit="Pa")
    check_range("speed", v, 0.0, unit="m/s")
    params = polach or PolachParameters(mu_clean, POLACH_REPORT.kA, POLACH_REPORT.kS,
                                        POLACH_REPORT.A, POLACH_REPORT.B)
    check_range("mu_clean", params.mu0, product.mu_TOR, 2.0, lo_open=True)
    p_mean = 0.25 * math.pi * p0v
    check_calibration_range(p_mean, cx, source="twin-disc")
    disc = dict(disc_radius_1=rig.disc_radius, disc_radius_2=rig.disc_radius, E=rig.E, nu=rig.nu)
    a = line_contact_half_width(p0v, **disc)
    Q = line_contact_load(p0v, rig.disc_width, **disc)
    b = np.full(n, 2.0 * rig.disc_width / math.pi)
    return repeated_contact(product, applied * rig.rig_factor, cx, Q, a, b, p_mean, v, params.mu0,
                            params, rig.E, rig.nu, initial_mass=initial_mass)
