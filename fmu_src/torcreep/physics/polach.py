"""Polach's creep force model (Polach 1999, 2005), scalar and vectorised.

One formulation, written once against a small math backend, evaluated either
with the :mod:`math` module (scalars, used per contact in the FMU), with numpy
(arrays of contacts), or compiled by numba for scalars inside one loop over
the contacts (:mod:`torcreep.physics._polach_compiled`, the optional
``torcreep[fast]`` extra). All paths run the same expressions in the same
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
from typing import NamedTuple

import numpy as np

from torcreep._kernels import inline_calls
from torcreep._validation import check_choice, check_range
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError
from torcreep.physics._polach_formulas import MATH, NUMPY, force_terms, polach_core, polach_forces

__all__ = [
    "PolachParameters",
    "check_slope_reductions",
    "POLACH_REPORT",
    "POLACH_DRY",
    "POLACH_WET",
    "POLACH_1999",
    "polach_friction_coefficient",
    "polach_creep_force",
    "polach_creep_force_vec",
    "ENGINES",
    "CreepStiffness",
    "polach_creep_force_jacobian",
    "polach_creep_stiffness_scaled",
    "polach_contact_terms",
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
        check_slope_reductions(self.kA, self.kS)
        check_range("A", self.A, 0.0, 1.0)
        check_range("B", self.B, 0.0, unit="s/m")

    @classmethod
    def from_settings(cls, settings) -> PolachParameters:
        """From a mapping or an object with mu_clean, polach_kA, polach_kS, polach_A, polach_B.

        The names of the scenario files, measured-data meta files and the FMU's
        parameters; each is converted to float and validated (kS <= kA named
        polach_kS, polach_kA: :func:`check_slope_reductions`).
        """
        get = settings.get if hasattr(settings, "get") else lambda k: getattr(settings, k)
        kA, kS = float(get("polach_kA")), float(get("polach_kS"))
        check_slope_reductions(kA, kS, ("polach_kA", "polach_kS"))
        return cls(float(get("mu_clean")), kA, kS, float(get("polach_A")), float(get("polach_B")))


def check_slope_reductions(kA, kS, names=("kA", "kS")) -> None:
    """Raise ValueError unless kS <= kA (Polach's rule kS <= kA <= 1), naming both.

    Parameters
    ----------
    kA, kS : float or array_like
        Reductions of the initial slope in the areas of adhesion and slip, each
        already checked to lie in (0, 1]. [-]
    names : (str, str)
        Their names in the message (``("model.polach_kA", "model.polach_kS")``
        in a scenario file, ``("polach_kA", "polach_kS")`` for the FMU).

    Notes
    -----
    Polach (2005), eq. 8 and the text under it: kS <= kA <= 1. With kS <= kA
    the creep force of eq. 8 stays below mu Q at every creepage: atan(kS eps)
    <= atan(kA eps), and g(u) = u / (1 + u^2) + atan(u) has g'(u) = 2 / (1 +
    u^2)^2 > 0 and g -> pi/2, so F = (2 Q mu / pi) [kA eps / (1 + (kA eps)^2) +
    atan(kS eps)] < mu Q. With kS > kA its large-eps expansion F / (mu Q) = 1 +
    (2 / pi) (1/kA - 1/kS) / eps + O(eps^-3) approaches 1 from above: adhesion
    beyond the friction coefficient (up to 1 + 1/pi).
    """
    bad = np.asarray(kS, dtype=float) > np.asarray(kA, dtype=float)
    if np.any(bad):
        nA, nS = names
        if np.ndim(bad):
            i = np.unravel_index(np.argmax(bad), bad.shape)
            kA, kS = np.broadcast_to(kA, bad.shape)[i], np.broadcast_to(kS, bad.shape)[i]
        raise TorcreepInputError(f"{nS} = {float(kS)!r} is above {nA} = {float(kA)!r}: Polach's "
                                 f"parameters must satisfy 0 < {nS} <= {nA} <= 1 (with {nS} > {nA} "
                                 f"the creep force exceeds mu Q)")


#: The report's parameterisation (section 4.3.1, R4): mu_clean 0.58, kA = kS = 0.85, A = B = 1.
POLACH_REPORT = PolachParameters()
#: Polach (2005) recommended dry set (R20).
POLACH_DRY = PolachParameters(0.55, 1.00, 0.40, 0.40, 0.60)
#: Polach (2005) recommended wet set (R20).
POLACH_WET = PolachParameters(0.30, 0.30, 0.10, 0.40, 0.20)
#: Polach (1999): no slope reduction, no falling friction.
POLACH_1999 = PolachParameters(DEFAULTS.mu_clean, 1.0, 1.0, 1.0, 1.0)


def polach_friction_coefficient(mu0, slip_velocity, A=DEFAULTS.polach_A, B=DEFAULTS.polach_B):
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
    xp = NUMPY if isinstance(slip_velocity, np.ndarray) else MATH
    return mu0 * ((1.0 - A) * xp.exp(-B * slip_velocity) + A)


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
    return polach_forces(MATH, Q, v, cx, cy, spin, a, b, c11, c22, c23, G, params)


#: The evaluation paths of :func:`polach_creep_force_vec`.
ENGINES = ("auto", "compiled", "numpy")


def polach_creep_force_vec(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                           params: PolachParameters = POLACH_REPORT, *, check=True,
                           engine="auto"):
    """Creep forces on the wheel from Polach's model, arrays of contacts.

    Same parameters, units and Notes as :func:`polach_creep_force`; all
    arguments broadcast (a, b and the c may be arrays, for contacts of
    different loads, and so may the fields of ``params``). Returns arrays
    ``(Fx, Fy)`` [N] equal to the scalar path to round-off.

    Parameters
    ----------
    engine : {"auto", "compiled", "numpy"}
        ``compiled``: one loop over the contacts compiled by numba from the
        same formulas (:mod:`torcreep.physics._polach_compiled`, the
        ``torcreep[fast]`` extra); ``numpy``: array operations; ``auto``:
        ``compiled`` from
        :data:`~torcreep.physics._polach_compiled.COMPILED_MIN_CONTACTS`
        contacts where numba is installed, else ``numpy`` (small calls do
        not pay for loading numba).
    """
    if engine != "auto":
        check_choice("engine", engine, ENGINES)
    Q, v, cx, cy, spin = (np.asarray(x, dtype=float) for x in (Q, v, cx, cy, spin))
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if check:
        _check_contact(Q, v, cx, cy, spin, a, b)
    if engine != "numpy":
        from torcreep.physics import _polach_compiled

        p = params
        shape = np.broadcast_shapes(*(np.shape(x) for x in (Q, v, cx, cy, spin, a, b, c11, c22,
                                                             c23, G, p.mu0, p.kA, p.kS, p.A, p.B)))
        if engine == "compiled" or _polach_compiled.use_compiled(math.prod(shape)):
            if engine == "compiled":
                from torcreep._extras import require

                require("numba")  # if missing: which extra to install
            return _polach_compiled.polach_creep_force(Q, v, cx, cy, spin, a, b, c11, c22, c23,
                                                       G, params)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        Fx, Fy = polach_forces(NUMPY, Q, v, cx, cy, spin, a, b, c11, c22, c23, G, params)
    return np.asarray(Fx, dtype=float), np.asarray(Fy, dtype=float)


class CreepStiffness(NamedTuple):
    """Creep forces and their derivatives (creep stiffness) at one working point.

    All forces are those of the rail on the wheel, opposing the creepage
    (Kalker's sign), so the diagonal stiffnesses are negative.

    Attributes
    ----------
    Fx, Fy : float
        Longitudinal and lateral creep force. [N]
    dFx_dcx, dFx_dcy, dFy_dcx, dFy_dcy : float
        Derivatives of the forces by the creepages cx, cy. [N] (per unit creepage)
    dFx_dspin, dFy_dspin : float
        Derivatives of the forces by the spin creepage. [N m]
    """

    Fx: float
    Fy: float
    dFx_dcx: float
    dFx_dcy: float
    dFy_dcx: float
    dFy_dcy: float
    dFx_dspin: float
    dFy_dspin: float


_ZERO_STIFFNESS = CreepStiffness(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_tuple_new = tuple.__new__  # builds a CreepStiffness without NamedTuple's Python-level __new__


def _polach_slope_terms(kA, kS, x2, z, atan_z):
    """h(eps)/eps, h'(eps) and h(eps)/eps - h'(eps) of Polach's F = (2 Q mu/pi) h(eps).

    h(eps) = kA eps / (1 + (kA eps)^2) + atan(kS eps) (Polach 2005 eq. 8), from the
    force's own terms x2 = (kA eps)^2, z = kS eps and atan(z) (:func:`polach_core`).
    Written without 0/0 at eps = 0 and without inf/inf at huge eps.
    """
    r = 1.0 / (1.0 + x2)
    z2 = z * z
    rz = 1.0 / (1.0 + z2)
    if z < 1e-3:  # atan(z)/z by its series: the next term z^8/9 < 1.2e-25
        atan_over_z = 1.0 - z2 * (1.0 / 3.0 - z2 * (1.0 / 5.0 - z2 / 7.0))
        atan_z_minus_rz = z2 * (2.0 / 3.0 - z2 * (4.0 / 5.0 - z2 * 6.0 / 7.0))
    else:
        atan_over_z = atan_z / z
        atan_z_minus_rz = atan_over_z - rz
    kAr = kA * r
    # kA (1 - x^2)/(1 + x^2)^2 + kS/(1 + z^2) for h'
    return (kAr + kS * atan_over_z, kAr * (2.0 * r - 1.0) + kS * rz,
            2.0 * kA * x2 * r * r + kS * atan_z_minus_rz)


def polach_creep_force_jacobian(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                                params: PolachParameters = POLACH_REPORT, *, check=True):
    """Creep forces and creep stiffness (analytic Jacobian) of Polach's model, one contact.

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
        Validate the inputs and convert them to float (as in :func:`polach_creep_force`).

    Returns
    -------
    CreepStiffness
        ``(Fx, Fy, dFx_dcx, dFx_dcy, dFy_dcx, dFy_dcy, dFx_dspin, dFy_dspin)``:
        the forces of the rail on the wheel [N], bit-identical to
        :func:`polach_creep_force`, and their partial derivatives by the
        creepages [N] and by the spin [N m].

    Notes
    -----
    The chain rule through every piece of :func:`polach_creep_force` (R19,
    R20; Polach 1999 eqs. 6-14, Polach 2005 eqs. 8, 12), with Fx = -P cx,
    Fy = -(P cy + F_ys), P = F/s_c:

    * F = (2 Q mu/pi) h(eps): dF/deps = (2 Q mu/pi) [kA (1 - (kA eps)^2)/(1 +
      (kA eps)^2)^2 + kS/(1 + (kS eps)^2)]; eps = pi G a b c_jj s_c/(4 Q mu)
      depends on the creepages through c_jj (the direction), s_c and mu.
    * mu = mu0 [(1 - A) exp(-B v s) + A]: dmu/ds = -mu0 (1 - A) B v exp(-B v s).
    * c_jj = sqrt(c11^2 n_x^2 + c22^2 n_y^2), n = (cx, cy)/s: dc_jj/dcx =
      (c11^2 - c22^2) n_x n_y^2/(c_jj s), dc_jj/dcy = -(c11^2 - c22^2) n_x^2 n_y/(c_jj s).
    * Spin: with e = eps_psi, delta = (e^2 - 1)/(e^2 + 1), dK_M/de = delta^3/3
      - delta^2/2 + 1/6 exactly (the other terms cancel), and F_ys = -(3/2) G
      (ab)^1.5 c23 phi (|s_yc|/s_c) K_M(e)/e, d(K_M/e)/de = (8/3) e/(1 + e^2)^3.

    Points where the model is not differentiable get the mean of the two
    one-sided derivatives (the limit of central differences):

    * s = 0 (cx = cy = 0): s = |(cx, cy)| has a cone there; ds/dcx = ds/dcy
      = 0 is taken (matters only for falling friction, A < 1, with spin).
      The partials along cx use c_jj = c11, those of F cy/s_c along cy use c22
      (the direction's limit along each axis).
    * No creepage at all (cx = cy = spin = 0, no force): the exact limit,
      Kalker's linear stiffness with Polach's slope reduction,
      dFx/dcx = -G a b c11 (kA + kS)/2, dFy/dcy = -G a b c22 (kA + kS)/2,
      dFy/dspin = -G (ab)^1.5 c23 (the spin term has no kA, kS), the others 0.
      Off the axes the limit of the Jacobian as s -> 0 depends on the direction
      (the c_jj interpolation makes F homogeneous of degree 1 in (cx, cy) but
      not linear unless c11 = c22), and so does dFy/dspin (F_ys carries the
      weight |s_yc|/s_c: -G (ab)^1.5 c23 along cy or spin, 0 along cx); the
      partial derivatives are returned.
    * |s_y + phi a| = |s_y| (phi = 0, or phi a = -2 s_y): the switch of s_yc
      (R19.1) has a kink; the two branches' derivatives of |s_yc| are averaged.

    Zero load gives all zeros (no force at any creepage).
    """
    if check:
        _check_contact(Q, v, cx, cy, spin, a, b)
        Q, v, cx, cy, spin, a, b = (float(x) for x in (Q, v, cx, cy, spin, a, b))
    return _tuple_new(CreepStiffness, polach_creep_stiffness_scaled(
        Q, v, cx, cy, spin, a, b, c11, c22, c23, G, params, 1.0))  # x * 1.0 == x: no bit changes


def polach_contact_terms(a, b, c23, G):
    """The terms of :func:`polach_creep_stiffness_scaled` that depend on the contact only.

    Parameters
    ----------
    a, b : float
        Contact semi-axes, longitudinal and lateral. [m]
    c23 : float
        Kalker's spin coefficient for a/b. [-]
    G : float
        Shear modulus. [Pa]

    Returns
    -------
    tuple of float
        ``(pi G a b [N], k_psi [-], K_m [N], G a b / 2 [N], (3/2) G (ab)^1.5 c23 [N m],
        -(9/16) a [m])``: the gradient's factor (Polach 1999 eq. 6), the spin's shape
        factor and gradient factor (eqs. 10-14), the stiffness factors; the force's
        terms are :func:`force_terms`, so passing them changes no bit of the result.
    """
    piGab, kpsi, Km, a916 = force_terms(MATH, a, b, c23, G)
    return piGab, kpsi, Km, 0.5 * G * a * b, 1.5 * G * (a * b) ** 1.5 * c23, a916


def polach_creep_stiffness_scaled(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                                  params: PolachParameters, scale, terms=None):
    """:func:`polach_creep_force_jacobian` times ``scale``, specialised for one contact per call.

    The implementation of :func:`polach_creep_force_jacobian` (which calls it with
    ``scale = 1``) and the FMU's per-step path (one call per wheel and communication
    step). The forces and the terms the derivatives share (``kA eps``, its square,
    ``atan(kS eps)``, ...) come from :func:`polach_core`, the one implementation of
    Polach's force, which the scalar, numpy and compiled force paths run too; the
    chain rule is written here once. No input checks: the caller passes Python floats
    inside the ranges of :func:`polach_creep_force`.

    Parameters
    ----------
    Q, v, cx, cy, spin, a, b, c11, c22, c23, G, params
        As :func:`polach_creep_force_jacobian`: load [N], speed [m/s],
        creepages [-], spin [1/m], semi-axes [m], Kalker's coefficients [-],
        shear modulus [Pa], Polach's parameters.
    scale : float
        Factor applied to every value: mu/mu_clean of Eq. 2 (the clean curve
        scaled to the friction with product, mu latched). [-]
    terms : tuple, optional
        :func:`polach_contact_terms` of this contact, when the caller keeps them
        (the same contact for several wheels or steps); computed if omitted.

    Returns
    -------
    tuple of float
        ``(Fx, Fy, dFx_dcx, dFx_dcy, dFy_dcx, dFy_dcy, dFx_dspin, dFy_dspin)``,
        each ``scale`` times :func:`polach_creep_force_jacobian`'s value: forces
        [N], stiffness by the creepages [N] and by the spin [N m].

    Notes
    -----
    R19, R20, Eq. 2; the derivation is in :func:`polach_creep_force_jacobian`'s
    Notes. Tested bit-for-bit against it (tests/test_stiffness.py).
    """
    if not Q > 0.0:  # zero load: no force at any creepage
        return tuple([x * scale for x in _ZERO_STIFFNESS])
    piGab, kpsi, Km, kab, S, a916 = polach_contact_terms(a, b, c23, G) if terms is None else terms
    mu0, kA, kS, A, B = params.mu0, params.kA, params.kS, params.A, params.B
    Fx, Fy, (s, syc, sc, mu, ebvs, cjj, Qmu, kAe, x2, z, atan_kz, m, eps_m, e2, fd, sy_spin,
             asp, acy) = polach_core(MATH, Q, v, cx, cy, spin, a, c11, c22, mu0, kA, kS, A, B,
                                     piGab, kpsi, Km, a916)
    if sc == 0.0:  # no creepage: the exact limit (polach_creep_force_jacobian's Notes)
        kred = 0.5 * (kA + kS)
        return tuple([x * scale for x in (0.0, 0.0, -G * a * b * c11 * kred, 0.0, 0.0,
                                          -G * a * b * c22 * kred, 0.0, -G * (a * b) ** 1.5 * c23)])

    # --- derivatives by (cx, cy, spin): the chain rule of polach_creep_force_jacobian's Notes,
    # sharing the force's intermediate terms; reciprocals taken once
    isc = 1.0 / sc
    tx, tm = cx * isc, m * isc  # tx^2 + tm^2 = 1
    if asp > acy:  # s_yc = s_y + phi a
        m_y = 1.0 if sy_spin > 0.0 else (-1.0 if sy_spin < 0.0 else 0.0)
        m_p = m_y * a
    elif asp < acy:  # s_yc = s_y
        m_y, m_p = (1.0 if cy > 0.0 else (-1.0 if cy < 0.0 else 0.0)), 0.0
    else:  # the switch itself: mean of both branches
        sgs = 1.0 if sy_spin > 0.0 else (-1.0 if sy_spin < 0.0 else 0.0)
        sgy = 1.0 if cy > 0.0 else (-1.0 if cy < 0.0 else 0.0)
        m_y, m_p = 0.5 * (sgs + sgy), 0.5 * sgs * a
    sc_y, sc_p = tm * m_y, tm * m_p  # dsc/dq = tx dcx/dq + tm dm/dq (sc_x = tx)
    if s > 0.0:  # ds/dq = n_q (0 at s = 0, the cone's mean slope)
        i_s = 1.0 / s
        nx, ny = cx * i_s, cy * i_s
    else:
        nx = ny = 0.0
    dlmu = -mu0 * (1.0 - A) * B * v * ebvs / mu  # d ln(mu)/ds
    lmu_x, lmu_y = dlmu * nx, dlmu * ny

    # P = F/s_c = (G a b c_jj / 2) h(eps)/eps, h(eps) = kA eps/(1 + (kA eps)^2) + atan(kS eps):
    # h/eps, h'(eps) and h/eps - h' with kA eps, its square and atan(kS eps) of the force
    h_eps, dh, h_diff = _polach_slope_terms(kA, kS, x2, z, atan_kz)
    c = kab * cjj
    P = c * h_eps
    Pw = c * dh  # Q_w = (G a b c_jj / 2) h'(eps)
    Pd = c * h_diff  # P - Q_w
    if s > 0.0:
        Px = Py = P
    else:  # pure spin: along cx the direction is cx (c11), along cy it is cy (c22)
        eps1 = piGab * sc / (4.0 * Q * mu)  # eps per unit c_jj
        ex, ey = c11 * eps1, c22 * eps1
        Px = kab * c11 * _polach_slope_terms(kA, kS, (kA * ex) * (kA * ex), kS * ex,
                                             math.atan(kS * ex))[0]
        Py = kab * c22 * _polach_slope_terms(kA, kS, (kA * ey) * (kA * ey), kS * ey,
                                             math.atan(kS * ey))[0]
    # dP/dq = Pd (dln mu/dq - dsc/dq / sc) + Q_w dln c_jj/dq; with D = (c11^2 - c22^2) n_x n_y
    # / c_jj^2: s dln c_jj/dcx = D n_y, s dln c_jj/dcy = -D n_x. Only cx dP/dq and cy dP/dq
    # are needed (finite as s -> 0): cx dln c_jj/dcx = D n_x n_y, and so on.
    PwD = Pw * (c11 * c11 - c22 * c22) * nx * ny / (cjj * cjj)
    Wxy = PwD * nx * ny
    G_x = Pd * (lmu_x - tx * isc)
    G_y = Pd * (lmu_y - sc_y * isc)
    G_p = -Pd * sc_p * isc
    xP_x = cx * G_x + Wxy
    xP_y = cx * G_y - PwD * nx * nx
    yP_x = cy * G_x + PwD * ny * ny
    yP_y = cy * G_y - Wxy

    # F_ys = -S phi tm K_M(e)/e, S = (3/2) G (ab)^1.5 c23, e = eps_m; d(K_M/e)/de = (8/3) e/(1 + e^2)^3
    den = e2 + 1.0
    i3 = (8.0 / 3.0) / (den * den * den)
    KMe = fd - e2 * i3  # K_M(e)/e
    kq = Km / Qmu
    # de/dq = (Km/(Q mu)) dm/dq - e dln mu/dq;  phi dtm/dq = (phi/sc) tx (tx dm/dq - tm dcx/dq)
    pt = spin * tm * eps_m * i3
    pstx = spin * isc * tx
    pstx2 = pstx * tx
    nS = -S
    Fys_x = nS * (-pstx * tm * KMe - pt * eps_m * lmu_x)
    Fys_y = nS * (pstx2 * m_y * KMe + pt * (kq * m_y - eps_m * lmu_y))
    Fys_p = nS * ((tm + pstx2 * m_p) * KMe + pt * kq * m_p)
    ns = -scale
    return (Fx * scale, Fy * scale, (Px + xP_x) * ns, xP_y * ns, (yP_x + Fys_x) * ns,
            (Py + yP_y + Fys_y) * ns, cx * G_p * ns, (cy * G_p + Fys_p) * ns)


# The FMU calls the stiffness once per wheel and step on Python floats: the calls of the
# force's core and of the slope terms written in (the same operations in the same order,
# so the same bits; ~1.5 us less per call than as calls through the MATH backend).
polach_creep_stiffness_scaled = inline_calls(polach_creep_stiffness_scaled, {
    "polach_core": (polach_core, {"xp": vars(MATH)}),
    "_polach_slope_terms": (_polach_slope_terms, {})})
