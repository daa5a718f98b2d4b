"""Creep forces with a TOR product: the clean Polach curve scaled by mu/mu_clean (Eq. 2).

This module only composes the contact (:mod:`torcreep.physics.contact`), Polach
(:mod:`torcreep.physics.polach`) and the Eq. 2 scaling (:mod:`torcreep.physics.tor`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS
from torcreep.physics.contact import (
    ContactEllipse,
    hertz_ellipse,
    hertz_shape,
    kalker_coefficients,
    shear_modulus,
)
from torcreep.physics.polach import (
    POLACH_REPORT,
    CreepStiffness,
    PolachParameters,
    polach_creep_force,
    polach_creep_force_jacobian,
    polach_creep_force_vec,
)
from torcreep.physics.tor import scale_creep_curve

__all__ = ["WheelRailGeometry", "tor_creep_force", "tor_creep_force_vec", "tor_creep_force_jacobian",
           "adhesion_coefficient", "cached_kalker_coefficients"]


@dataclass(frozen=True)
class WheelRailGeometry:
    """Wheel and rail geometry and material (defaults R21).

    Attributes
    ----------
    wheel_radius : float
        Wheel rolling radius; also sets the track spacing dx = 2 pi R (R12). [m]
    rail_profile_radius : float
        Rail head transverse profile radius. [m]
    wheel_transverse_radius : float
        Wheel tread transverse radius, ``inf`` for a flat tread. [m]
    E : float
        Young's modulus of wheel and rail. [Pa]
    nu : float
        Poisson's ratio. [-]
    """

    wheel_radius: float = DEFAULTS.wheel_radius
    rail_profile_radius: float = DEFAULTS.rail_profile_radius
    wheel_transverse_radius: float = DEFAULTS.wheel_transverse_radius
    E: float = DEFAULTS.E
    nu: float = DEFAULTS.nu

    def __post_init__(self):
        hertz_shape(self.wheel_radius, self.rail_profile_radius,
                    self.wheel_transverse_radius, self.E, self.nu)  # validates

    @property
    def dx(self) -> float:
        """Track point spacing: the wheel circumference 2 pi R (R12). [m]"""
        return 2.0 * math.pi * self.wheel_radius

    def ellipse(self, Q: float) -> ContactEllipse:
        """Hertz contact ellipse for a wheel load Q [N] (R16)."""
        return hertz_ellipse(Q, self.wheel_radius, self.rail_profile_radius,
                             self.wheel_transverse_radius, self.E, self.nu)

    def semi_axes(self, Q):
        """Semi-axes (a, b) [m] for a load or an array of loads Q [N]."""
        ca, cb = hertz_shape(self.wheel_radius, self.rail_profile_radius,
                             self.wheel_transverse_radius, self.E, self.nu)
        q3 = np.cbrt(np.asarray(Q, dtype=float))
        return ca * q3, cb * q3


@functools.lru_cache(maxsize=1024)
def cached_kalker_coefficients(a_over_b: float, nu: float):
    """Kalker's c11, c22, c23 (R18), cached per (a/b, nu): the per-contact lookup of the FMU.

    Parameters
    ----------
    a_over_b : float
        Semi-axis ratio a/b. [-]
    nu : float
        Poisson's ratio. [-]
    """
    return kalker_coefficients(a_over_b, nu)


def tor_creep_force(Q, v, cx, cy, spin, mu, a, b, E=DEFAULTS.E, nu=DEFAULTS.nu,
                    params: PolachParameters = POLACH_REPORT, *, check=True):
    """Creep forces on the wheel with a product in the contact, one contact.

    Parameters
    ----------
    Q : float
        Normal load. [N]
    v : float
        Rolling speed. [m/s]
    cx, cy : float
        Longitudinal and lateral creepage. [-]
    spin : float
        Spin creepage. [1/m]
    mu : float
        Friction coefficient with product, from Eq. 8 (``params.mu0`` when clean). [-]
    a, b : float
        Contact semi-axes, longitudinal and lateral. [m]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    params : PolachParameters
        Clean-curve parameters; ``params.mu0`` is mu_clean.
    check : bool
        Validate the inputs.

    Returns
    -------
    (Fx, Fy) : tuple of float
        Force of the rail on the wheel, opposing the creepage. [N]

    Notes
    -----
    R5: the clean Polach curve (R19, R20) at mu_clean = params.mu0, scaled
    by mu / mu_clean (report Equation 2).
    """
    if check:
        check_range("mu", mu, 0.0, 2.0)
    c11, c22, c23 = cached_kalker_coefficients(float(a) / float(b), float(nu))
    Fx, Fy = polach_creep_force(Q, v, cx, cy, spin, a, b, c11, c22, c23,
                                shear_modulus(E, nu), params, check=check)
    return scale_creep_curve(Fx, mu, params.mu0), scale_creep_curve(Fy, mu, params.mu0)


def _kalker_vec(ratio, nu: float):
    """Kalker's c11, c22, c23 for an array of a/b: computed once per distinct value.

    A contact's coefficients are those of :func:`cached_kalker_coefficients` for its a/b, so they
    do not depend on the other contacts. Loads from a few wheel or rig
    settings give few distinct a/b among many contacts (issue 11).
    """
    flat = np.atleast_1d(ratio).ravel()
    if np.all(flat == flat[0]):
        return cached_kalker_coefficients(float(flat[0]), nu)
    values, index = np.unique(flat, return_inverse=True)
    cs = np.array([cached_kalker_coefficients(float(r), nu) for r in values])[index.ravel()]  # (contacts, 3)
    return tuple(cs[:, k].reshape(np.shape(ratio)) for k in range(3))


def tor_creep_force_vec(Q, v, cx, cy, spin, mu, a, b, E=DEFAULTS.E, nu=DEFAULTS.nu,
                        params: PolachParameters = POLACH_REPORT, *, check=True, engine="auto"):
    """Creep forces on the wheel with a product, arrays of contacts.

    Same parameters, units and Notes as :func:`tor_creep_force`; arrays
    broadcast. ``engine`` as in :func:`torcreep.physics.polach.polach_creep_force_vec`
    (``auto``: compiled for large arrays where numba is installed). Returns
    arrays ``(Fx, Fy)`` [N].
    """
    if check:
        check_range("mu", mu, 0.0, 2.0)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    check_range("a", a, 0.0, lo_open=True, unit="m")
    check_range("b", b, 0.0, lo_open=True, unit="m")
    c11, c22, c23 = _kalker_vec(a / b, float(nu))
    Fx, Fy = polach_creep_force_vec(Q, v, cx, cy, spin, a, b, c11, c22, c23,
                                    shear_modulus(E, nu), params, check=check, engine=engine)
    return scale_creep_curve(Fx, mu, params.mu0), scale_creep_curve(Fy, mu, params.mu0)


def tor_creep_force_jacobian(Q, v, cx, cy, spin, mu, a, b, E=DEFAULTS.E, nu=DEFAULTS.nu,
                             params: PolachParameters = POLACH_REPORT, *, check=True):
    """Creep forces and creep stiffness with a product in the contact, one contact.

    Parameters
    ----------
    Q : float
        Normal load. [N]
    v : float
        Rolling speed. [m/s]
    cx, cy : float
        Longitudinal and lateral creepage. [-]
    spin : float
        Spin creepage. [1/m]
    mu : float
        Friction coefficient with product, from Eq. 8 (``params.mu0`` when clean). [-]
    a, b : float
        Contact semi-axes, longitudinal and lateral. [m]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    params : PolachParameters
        Clean-curve parameters; ``params.mu0`` is mu_clean.
    check : bool
        Validate the inputs.

    Returns
    -------
    CreepStiffness
        ``(Fx, Fy, dFx_dcx, dFx_dcy, dFy_dcx, dFy_dcy, dFx_dspin, dFy_dspin)``:
        the forces of the rail on the wheel, opposing the creepage [N]
        (bit-identical to :func:`tor_creep_force`), their derivatives by the
        creepages [N] and by the spin [N m].

    Notes
    -----
    R5: :func:`torcreep.physics.polach.polach_creep_force_jacobian` of the clean curve
    at mu_clean = params.mu0, every entry scaled by mu / mu_clean (report
    Equation 2; mu does not depend on the creepages, it comes from the
    product mass). See that function for the points of non-differentiability.
    """
    if check:
        check_range("mu", mu, 0.0, 2.0)
    c11, c22, c23 = cached_kalker_coefficients(float(a) / float(b), float(nu))
    J = polach_creep_force_jacobian(Q, v, cx, cy, spin, a, b, c11, c22, c23,
                                    shear_modulus(E, nu), params, check=check)
    k = mu / params.mu0  # Eq. 2, the same product as scale_creep_curve
    return tuple.__new__(CreepStiffness, [j * k for j in J])


def adhesion_coefficient(Fx, Fy, Q):
    """Adhesion coefficient T/N = |F_t| / Q (R5).

    Parameters
    ----------
    Fx, Fy : float or ndarray
        Tangential force components. [N]
    Q : float or ndarray
        Normal load; zero load gives zero adhesion. [N]

    Returns
    -------
    float or ndarray
        hypot(Fx, Fy) / Q. [-]
    """
    if np.ndim(Q) == 0 and np.ndim(Fx) == 0:
        return math.hypot(Fx, Fy) / Q if Q > 0 else 0.0
    Q = np.asarray(Q, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(Q > 0, np.hypot(Fx, Fy) / np.where(Q > 0, Q, 1.0), 0.0)
