"""The clean Polach adhesion of logged contacts, for the diagnosis's many predictions.

Every row of a rig log or survey has pure longitudinal creepage (cy = 0, no
spin). For those, Polach's formulas (R19, R20) reduce exactly to

    T/Q = (2 mu / pi) [kA eps / (1 + (kA eps)^2) + atan(kS eps)],
    eps = pi G a b c11 |cx| / (4 Q mu),  mu = mu0 [(1 - A) exp(-B v |cx|) + A],

(Polach 1999 eq. 6, Polach 2005 eqs. 8 and 12; the spin terms vanish with
spin = 0 and c_jj = c11 with cy = 0). The part of eps that does not depend on
friction, pi G a b c11 |cx| / (4 Q), is computed once per row, with Kalker's
c11 once per distinct a/b; a prediction then costs a few array operations.
tests/test_diagnose_adequacy.py checks it against
:func:`torcreep.physics.creep.tor_creep_force_vec` to round-off.
"""

from __future__ import annotations

import math

import numpy as np

from torcreep.physics.contact import kalker_coefficients, shear_modulus

__all__ = ["LongitudinalCleanCurve"]


class LongitudinalCleanCurve:
    """Clean Polach adhesion T/N of contacts with longitudinal creepage only.

    Parameters
    ----------
    Q : ndarray
        Normal load. [N]
    v : ndarray
        Rolling speed. [m/s]
    cx : ndarray
        Longitudinal creepage. [-]
    a, b : ndarray
        Contact semi-axes. [m]
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    """

    def __init__(self, Q, v, cx, a, b, E, nu):
        Q, v, cx, a, b = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(Q, v, cx, a, b))
        ratio = a / b
        distinct, where = np.unique(ratio, return_inverse=True)
        c11 = np.array([kalker_coefficients(float(r), float(nu))[0] for r in distinct])[where]
        s = np.abs(cx)
        self.loaded = (Q > 0.0) & (s > 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.k = np.where(self.loaded,
                              math.pi * shear_modulus(E, nu) * a * b * c11 * s
                              / (4.0 * np.where(self.loaded, Q, 1.0)), 0.0)
        self.slip_velocity = v * s
        self.all_loaded = bool(np.all(self.loaded))

    def subset(self, rows) -> LongitudinalCleanCurve:
        """The curve of the rows ``rows`` only (row indices)."""
        sub = LongitudinalCleanCurve.__new__(LongitudinalCleanCurve)
        sub.loaded, sub.k = self.loaded[rows], self.k[rows]
        sub.slip_velocity = self.slip_velocity[rows]
        sub.all_loaded = bool(np.all(sub.loaded))
        return sub

    def adhesion(self, mu_clean, polach) -> np.ndarray:
        """T/N of the clean curve at ``mu_clean`` (scalar or per row) with Polach's kA, kS, A, B.

        Parameters
        ----------
        mu_clean : float or ndarray
            Friction coefficient at zero slip velocity (Polach's mu0). [-]
        polach : PolachParameters
            kA, kS, A, B (its mu0 is not used). [-], [-], [-], [s/m]

        Returns
        -------
        ndarray
            The adhesion coefficient, 0 where unloaded or without creepage. [-]
        """
        A, B = polach.A, polach.B
        mu = mu_clean * ((1.0 - A) * np.exp(-B * self.slip_velocity) + A) if A != 1.0 else \
            mu_clean * np.ones_like(self.k)
        # the formula's operations in its order, in place (a few 50 000-row temporaries
        # fewer: 3.0 -> 1.7 ms a call, the same bits)
        eps = self.k / mu
        ka = polach.kA * eps
        t = ka * ka
        t += 1.0
        np.divide(ka, t, out=t)  # kA eps / (1 + (kA eps)^2)
        s = np.multiply(polach.kS, eps, out=eps)
        t += np.arctan(s, out=s)
        f = np.multiply(2.0 / math.pi, mu, out=mu)  # mu is this call's own array
        f *= t
        return f if self.all_loaded else np.where(self.loaded, f, 0.0)
