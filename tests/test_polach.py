"""Polach's creep force model: exact limits, parameter sets, scalar = vector (R19, R20)."""

import math

import numpy as np
import pytest

import torcreep
from torcreep import PolachParameters

E, NU = 210e9, 0.3
G = torcreep.shear_modulus(E, NU)
Q = 80e3
ELL = torcreep.hertz_ellipse(Q)
A_, B_ = ELL.a, ELL.b
C11, C22, C23 = torcreep.kalker_coefficients(A_ / B_, NU)


def force(cx, cy=0.0, spin=0.0, v=10.0, params=torcreep.POLACH_REPORT, q=Q):
    return torcreep.polach_creep_force(q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, params)


@pytest.mark.parametrize("params", [torcreep.POLACH_REPORT, torcreep.POLACH_1999,
                                    torcreep.POLACH_DRY, torcreep.POLACH_WET])
def test_small_creepage_slope(params):
    # R19: dF/ds -> G a b c11 (kA + kS)/2 (Kalker's linear law for kA = kS = 1).
    # At s = 1e-8, eps ~ 1e-5: the relative error is O(eps^2) ~ 1e-10; rtol 1e-7.
    s = 1e-8
    Fx, Fy = force(s, v=0.0, params=params)
    assert Fx / s == pytest.approx(-G * A_ * B_ * C11 * (params.kA + params.kS) / 2, rel=1e-7)
    assert Fy == 0.0
    Fx, Fy = force(0.0, cy=s, v=0.0, params=params)
    assert Fy / s == pytest.approx(-G * A_ * B_ * C22 * (params.kA + params.kS) / 2, rel=1e-7)


def test_saturation_tends_to_mu_Q():
    # R19: |F| -> mu Q as eps -> infinity. Expanding F for large eps:
    # F/(mu Q) = 1 + (2/pi)[1/(kA eps) - 1/(kS eps) - 1/(kA eps)^3 + 1/(3 (kS eps)^3)]
    # + O(eps^-5); at s = 1 (eps ~ 240) the rest is ~1e-11: rtol 1e-10.
    p = PolachParameters(0.5, 1.0, 0.4, 1.0, 1.0)
    Fx, _ = force(1.0, params=p)
    eps = math.pi * G * A_ * B_ * C11 * 1.0 / (4 * Q * p.mu0)
    xa, xs = p.kA * eps, p.kS * eps
    expected = 1 + (2 / math.pi) * (1 / xa - 1 / xs - 1 / xa**3 + 1 / (3 * xs**3))
    assert -Fx / (p.mu0 * Q) == pytest.approx(expected, rel=1e-10)
    # kA = kS: the 1/eps terms cancel, |F| -> mu Q to O(eps^-3)
    Fx, _ = force(1.0)
    assert -Fx == pytest.approx(0.58 * Q, rel=1e-6)


def test_small_pure_spin_is_kalkers_linear_law():
    # R19: small pure spin gives F_y = -G (ab)^1.5 c23 phi (Kalker). The next
    # term is O(eps_psi^2); at phi = 1e-6 1/m eps_psi ~ 1e-5, so rtol 1e-7.
    phi = 1e-6
    Fx, Fy = force(0.0, 0.0, phi)
    assert Fx == 0.0
    assert Fy == pytest.approx(-G * (A_ * B_) ** 1.5 * C23 * phi, rel=1e-7)


def test_force_opposes_creepage_and_zero_without_creep_or_load():
    Fx, Fy = force(0.01, 0.005)
    assert Fx < 0 and Fy < 0
    Fx, Fy = force(-0.01, -0.005)
    assert Fx > 0 and Fy > 0
    assert force(0.0) == (0.0, 0.0)
    assert force(0.01, q=0.0) == (0.0, 0.0)


def test_friction_falling_with_slip_velocity_published_sets():
    # R20, Polach (2005) eq. 12 with the recommended dry set: mu(0) = mu0,
    # mu(inf) = A mu0, and mu(w) = mu0[(1-A) exp(-B w) + A] at w = 1 m/s.
    d = torcreep.POLACH_DRY
    assert (d.mu0, d.kA, d.kS, d.A, d.B) == (0.55, 1.00, 0.40, 0.40, 0.60)
    w = torcreep.POLACH_WET
    assert (w.mu0, w.kA, w.kS, w.A, w.B) == (0.30, 0.30, 0.10, 0.40, 0.20)
    assert torcreep.polach_friction_coefficient(0.55, 0.0, 0.4, 0.6) == pytest.approx(0.55, rel=1e-15)
    assert torcreep.polach_friction_coefficient(0.55, 1.0, 0.4, 0.6) == pytest.approx(
        0.55 * (0.6 * math.exp(-0.6) + 0.4), rel=1e-15)
    assert torcreep.polach_friction_coefficient(0.55, 1e4, 0.4, 0.6) == pytest.approx(0.22, rel=1e-12)


@pytest.mark.parametrize("params", [torcreep.POLACH_DRY, torcreep.POLACH_WET])
def test_published_sets_give_a_falling_creep_curve(params):
    # With A < 1 the adhesion has a maximum and falls towards A mu0 at large
    # slip (Polach 2005, Fig. 4-6). At v = 20 m/s, s = 1: w = 20 m/s, exp(-B w) < 0.02.
    s = np.geomspace(1e-4, 1.0, 400)
    Fx, Fy = torcreep.polach_creep_force_vec(Q, 20.0, s, 0.0, 0.0, A_, B_, C11, C22, C23, G, params)
    adh = -Fx / Q
    i = int(np.argmax(adh))
    assert 0 < i < len(s) - 1
    assert adh[-1] < adh[i]
    limit = params.mu0 * ((1 - params.A) * math.exp(-params.B * 20.0) + params.A)
    assert adh[-1] == pytest.approx(limit, rel=0.02)  # eps finite: kA, kS terms ~1 %


def test_scalar_and_vector_paths_agree_to_round_off():
    # Same expressions in the same order; math vs numpy transcendental
    # functions may differ by an ulp or two: rtol 1e-13.
    rng = np.random.default_rng(20261214)
    n = 2000
    q = rng.uniform(0, 150e3, n)
    q[:20] = 0.0
    v = rng.uniform(0, 40, n)
    cx = rng.uniform(-0.2, 0.2, n)
    cy = rng.uniform(-0.05, 0.05, n)
    spin = rng.uniform(-2, 2, n)
    cx[20:40] = 0.0
    cy[30:50] = 0.0
    spin[40:60] = 0.0
    for params in (torcreep.POLACH_REPORT, torcreep.POLACH_DRY):
        Fx, Fy = torcreep.polach_creep_force_vec(q, v, cx, cy, spin, A_, B_, C11, C22, C23, G, params)
        ref = np.array([torcreep.polach_creep_force(q[i], v[i], cx[i], cy[i], spin[i], A_, B_,
                                                    C11, C22, C23, G, params) for i in range(n)])
        np.testing.assert_allclose(Fx, ref[:, 0], rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(Fy, ref[:, 1], rtol=1e-13, atol=1e-9)
        assert np.all(np.isfinite(Fx)) and np.all(np.isfinite(Fy))


def test_eq2_scaling_scales_level_and_slope():
    # R5 / Eq. 2: the product curve is the clean curve times mu/mu_clean, so
    # the initial slope and the saturation level both scale.
    mu = 0.29
    s = np.array([1e-6, 0.5])
    Fx_c, _ = torcreep.tor_creep_force_vec(Q, 10.0, s, 0.0, 0.0, 0.58, A_, B_)
    Fx_p, _ = torcreep.tor_creep_force_vec(Q, 10.0, s, 0.0, 0.0, mu, A_, B_)
    np.testing.assert_allclose(Fx_p / Fx_c, mu / 0.58, rtol=1e-15)
    assert -Fx_p[1] == pytest.approx(mu * Q, rel=1e-5)
