"""Polach's creep force, written once against a small math backend (Polach 1999, 2005).

The formulas that every force path runs: :mod:`torcreep.physics.polach` (scalars with
the :mod:`math` backend, arrays with numpy, the Jacobian and the FMU's stiffness) and
:mod:`torcreep.physics._polach_compiled` (the same source compiled by numba, the loop of
:func:`polach_elements`). Both import this module; neither imports the other's caller,
so the compiled path forms no circle with the public API.

The parameters' fields (``mu0, kA, kS, A, B``) are read by attribute, from
:class:`torcreep.physics.polach.PolachParameters` or :class:`Coefficients`.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from torcreep.physics._vmath import where_scalar

__all__ = ["MATH", "NUMPY", "where_scalar", "force_terms", "polach_core", "polach_forces",
           "Coefficients", "element", "polach_elements"]


MATH = SimpleNamespace(sqrt=math.sqrt, exp=math.exp, atan=math.atan, abs=abs,
                        where=where_scalar)
NUMPY = SimpleNamespace(sqrt=np.sqrt, exp=np.exp, atan=np.arctan, abs=np.abs,
                         where=np.where)


def force_terms(xp, a, b, c23, G):
    """The contact-only terms of Polach's force: pi G a b, k_psi, K_m, -(9/16) a.

    Polach 1999 eq. 6 (the gradient's factor pi G a b) and eqs. 10-14 (the spin's shape
    factor k_psi = 1 + 6.3 (1 - exp(-a/b)), K_m = 8 b sqrt(ab) G c23 / (3 k_psi) and the
    factor -(9/16) a of F_ys): semi-axes [m], c23 [-], G [Pa].
    """
    kpsi = 1.0 + 6.3 * (1.0 - xp.exp(-a / b))
    return (math.pi * G * a * b, kpsi, 8.0 * b * xp.sqrt(a * b) * G * c23 / (3.0 * kpsi),
            -(9.0 / 16.0) * a)


def polach_core(xp, Q, v, cx, cy, spin, a, c11, c22, mu0, kA, kS, A, B, piGab, kpsi, Km, a916):
    """Polach's formulas (R19, R20), force on the wheel (Kalker's sign), and their terms.

    The one implementation of the force: :func:`polach_forces` (the scalar, numpy and
    compiled paths) returns its forces, :func:`polach_creep_stiffness_scaled` (the
    Jacobian and the FMU's stiffness) also the intermediate terms its chain rule
    reuses. ``mu0, kA, kS, A, B`` are :class:`PolachParameters`' fields, ``piGab, kpsi,
    Km, a916`` :func:`force_terms` of the contact.

    Returns ``(Fx, Fy, terms)`` with ``terms = (s, syc, sc, mu, exp(-B v s), c_jj, Q mu,
    kA eps, (kA eps)^2, kS eps, atan(kS eps), |syc|, eps_m, eps_m^2, f(d), s_y + phi a,
    |s_y + phi a|, |s_y|)``, the values at a loaded contact with creepage (placeholders
    elsewhere).
    """
    s = xp.sqrt(cx * cx + cy * cy)
    sy_spin = cy + spin * a
    asp, acy = xp.abs(sy_spin), xp.abs(cy)
    syc = xp.where(asp > acy, sy_spin, cy)
    sc = xp.sqrt(cx * cx + syc * syc)
    loaded = xp.where(Q > 0.0, sc > 0.0, False)  # bools or boolean arrays alike
    sc_ = xp.where(loaded, sc, 1.0)
    s_ = xp.where(s > 0.0, s, 1.0)
    Q_ = xp.where(loaded, Q, 1.0)
    ebvs = xp.exp(-B * v * s)
    mu = mu0 * ((1.0 - A) * ebvs + A)  # R20, Polach 2005 eq. 12
    # R19.2: creep coefficient in the direction of the creepage (zero creep: c11)
    # squares as products, not pow: numpy and numba multiply for ** 2, math calls pow, which
    # differs from x * x in the last bit for ~0.1 % of arguments (glibc 2.36)
    qx, qy = c11 * cx / s_, c22 * cy / s_
    cjj = xp.where(s > 0.0, xp.sqrt(qx * qx + qy * qy), c11)
    # R19.3: gradient of the tangential stress, Polach 1999 eq. 6
    Qmu = Q_ * mu
    eps = piGab * cjj * sc_ / (4.0 * Qmu)
    # R19.4: Polach 2005 eq. 8
    kAe = kA * eps
    x2 = kAe * kAe
    z = kS * eps
    atan_z = xp.atan(z)
    F = (2.0 * Qmu / math.pi) * (kAe / (1.0 + x2) + atan_z)
    # R19.5: spin, Polach 1999 eqs. 10-14
    m = xp.abs(syc)
    eps_m = Km * m / Qmu
    e2 = eps_m * eps_m
    d = (e2 - 1.0) / (e2 + 1.0)
    # cubes as products, not pow: the same operations on every backend (numba multiplies
    # for ** 3, math and numpy call pow), which matters as K_M cancels at large eps_m
    fd = d * d * d / 3.0 - d * d / 2.0 + 1.0 / 6.0
    omd2 = 1.0 - d * d  # 1 - d^2
    KM = xp.abs(eps_m) * fd - xp.sqrt(omd2 * omd2 * omd2) / 3.0
    Fys = a916 * Q_ * mu * KM * kpsi * spin / sc_  # (a916 Q) mu: not a916 (Q mu), as ever
    # R19.6: components in Polach's convention, then the force on the wheel opposes creep
    Fx = xp.where(loaded, -(F * cx / sc_), 0.0)
    Fy = xp.where(loaded, -(F * cy / sc_ + Fys), 0.0)
    return Fx, Fy, (s, syc, sc, mu, ebvs, cjj, Qmu, kAe, x2, z, atan_z, m, eps_m, e2, fd,
                    sy_spin, asp, acy)


def polach_forces(xp, Q, v, cx, cy, spin, a, b, c11, c22, c23, G, p):
    """Polach's formulas (R19), force on the wheel (Kalker's sign): :func:`polach_core`."""
    piGab, kpsi, Km, a916 = force_terms(xp, a, b, c23, G)
    Fx, Fy, _ = polach_core(xp, Q, v, cx, cy, spin, a, c11, c22, p.mu0, p.kA, p.kS, p.A, p.B,
                             piGab, kpsi, Km, a916)
    return Fx, Fy


class Coefficients(NamedTuple):
    """What :func:`polach_forces` reads of :class:`PolachParameters`, for one contact.

    The compiled loop cannot pass the dataclass; a named tuple of floats has
    the same attributes in numba and in Python.
    """

    mu0: float
    kA: float
    kS: float
    A: float
    B: float


def element(x, i):
    """Contact ``i``'s value of an input: ``x[i]`` of an array, ``x`` if all share it.

    Compiled (:mod:`torcreep.physics._polach_compiled`), the choice is made by the
    argument's type when the loop is compiled: a shared value is a float in the
    loop, whose terms LLVM then computes once, before it.
    """
    return x if np.ndim(x) == 0 else x[i]


def polach_elements(Q, v, cx, cy, spin, a, b, c11, c22, c23, G, mu0, kA, kS, A, B, Fx, Fy):
    """:func:`polach_forces` with the scalar backend, contact by contact, into ``Fx`` and ``Fy``.

    Every input is a 1-D array of length ``Fx.size`` or a float shared by all
    contacts (:func:`element`). This is the loop
    :mod:`torcreep.physics._polach_compiled` compiles, with ``MATH``,
    ``polach_forces`` and ``element`` rebound to compiled versions; run as Python
    it is the scalar path, one contact at a time.
    """
    for i in range(Fx.size):
        p = Coefficients(element(mu0, i), element(kA, i), element(kS, i), element(A, i),
                         element(B, i))
        Fx[i], Fy[i] = polach_forces(MATH, element(Q, i), element(v, i), element(cx, i),
                                     element(cy, i), element(spin, i), element(a, i),
                                     element(b, i), element(c11, i), element(c22, i),
                                     element(c23, i), element(G, i), p)
