"""Complete elliptic integrals and the exact Hertz shape solve in plain Python (issue 9).

References used here, each independent of the code under test:
- a 60-digit decimal AGM for K and E (DLMF 19.8(i)), written below;
- published values (Carlson 1995's test values of R_F, R_D; the lemniscatic K(1/2));
- Legendre's relation (DLMF 19.7.1) as a property;
- scipy.special (imported here only, never by the package);
- for the Hertz solve, a 60-digit bisection on Johnson's equations in K and E, and the
  small-eccentricity series of the semi-axes derived below.
"""

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from torcreep.physics.contact import (
    carlson_rd,
    carlson_rf,
    contact_modulus,
    ellipe,
    ellipk,
    hertz_shape,
)

EPS = 2.0 ** -52
_PREC = 60
# pi to 63 digits (OEIS A000796)
_PI = Decimal("3.14159265358979323846264338327950288419716939937510582097494459")


def _decimal_K_E(m):
    """K(m), E(m) by the arithmetic-geometric mean in 60-digit decimal arithmetic.

    K = pi / (2 M(1, k')), E = K (1 - sum_n 2^(n-1) c_n^2), c_0^2 = m
    (Gauss; DLMF 19.8(i)). ``m`` is taken as its exact binary value.
    """
    getcontext().prec = _PREC
    m = Decimal(m)
    a, b = Decimal(1), (1 - m).sqrt()
    c2sum, weight = m / 2, Decimal(1) / 2
    while True:
        a, b, c = (a + b) / 2, (a * b).sqrt(), (a - b) / 2
        weight *= 2
        c2sum += weight * c * c
        if c == 0 or abs(c) < Decimal(10) ** (2 - _PREC):
            break
    K = _PI / (2 * a)
    return K, K * (1 - c2sum)


def _ulps(value, exact):
    """Relative error of a float against a Decimal, in units of 2^-52."""
    return float(abs(Decimal(value) / exact - 1)) / EPS


# --- published values -----------------------------------------------------------------

def test_special_values():
    # K(0) = E(0) = pi/2, E(1) = 1, K(1) = inf (DLMF 19.6(i)). Tolerance: 2 ulp of
    # round-off in the duplication steps.
    assert ellipk(0.0) == pytest.approx(math.pi / 2, rel=2 * EPS)
    assert ellipe(0.0) == pytest.approx(math.pi / 2, rel=2 * EPS)
    assert ellipe(1.0) == 1.0
    assert ellipk(1.0) == math.inf


def test_lemniscatic_case():
    # m = 1/2: K = Gamma(1/4)^2 / (4 sqrt(pi)) = 1.854074677301371918433850347195...,
    # and by Legendre's relation with K = K', E = K/2 + pi/(4K) = 1.350643881047675502520...
    # (both to 30 digits from the closed forms). Tolerance: 2 ulp.
    assert ellipk(0.5) == pytest.approx(1.854074677301371918433850347195, rel=2 * EPS)
    assert ellipe(0.5) == pytest.approx(1.350643881047675502520174735339, rel=2 * EPS)


@pytest.mark.parametrize("args,expected", [
    # Carlson 1995 (Numer. Algorithms 10, 13-26), its test values, 14 digits printed
    (("rf", 1.0, 2.0, 0.0), 1.3110287771461),
    (("rf", 2.0, 3.0, 4.0), 0.58408284167715),
    (("rd", 0.0, 2.0, 1.0), 1.7972103521034),
    (("rd", 2.0, 3.0, 4.0), 0.16510527294261),
])
def test_carlson_published_values(args, expected):
    fn = {"rf": carlson_rf, "rd": carlson_rd}[args[0]]
    # rtol 5e-14: the published values carry 14 significant digits
    assert fn(*args[1:]) == pytest.approx(expected, rel=5e-14)


@pytest.mark.parametrize("x", [1e-200, 1e-8, 0.3, 1.0, 7.0, 1e12, 1e200])
def test_carlson_equal_arguments(x):
    # R_F(x, x, x) = x^(-1/2), R_D(x, x, x) = x^(-3/2), from the defining integrals
    # (1/2 int (t+x)^(-3/2) dt, 3/2 int (t+x)^(-5/2) dt). The series is exactly 1
    # here: 2 ulp of round-off.
    assert carlson_rf(x, x, x) == pytest.approx(x ** -0.5, rel=2 * EPS)
    assert carlson_rd(x, x, x) == pytest.approx(x ** -1.5, rel=2 * EPS)


# --- against the 60-digit AGM -----------------------------------------------------------

def _m_grid():
    rng = np.random.default_rng(20240917)
    return np.concatenate([
        rng.uniform(0.0, 1.0, 300),
        10.0 ** rng.uniform(-16, -1, 150),  # nearly circular end (m -> 0)
        1.0 - 10.0 ** rng.uniform(-16, -1, 150),  # m -> 1, K diverges
        -(10.0 ** rng.uniform(-3, 3, 100)),  # negative parameter (scipy's domain too)
    ])


def test_K_and_E_match_a_60_digit_reference():
    # Measured at most 3 ulp (mean 0.7) on this grid; tolerance 4 ulp.
    worst_k = worst_e = 0.0
    for m in _m_grid():
        K, E = _decimal_K_E(float(m))
        worst_k = max(worst_k, _ulps(ellipk(float(m)), K))
        worst_e = max(worst_e, _ulps(ellipe(float(m)), E))
    assert worst_k <= 4.0
    assert worst_e <= 4.0


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=1e-12, max_value=1.0 - 1e-12))
def test_legendre_relation(m):
    # E K' + E' K - K K' = pi/2 with K' = K(1 - m) (DLMF 19.7.1). The terms reach
    # ~15 near the ends and partly cancel: tolerance 8 ulp of the largest term.
    mc = 1.0 - m
    K, E, Kc, Ec = ellipk(m), ellipe(m), ellipk(mc), ellipe(mc)
    terms = (E * Kc, Ec * K, K * Kc)
    assert E * Kc + Ec * K - K * Kc == pytest.approx(math.pi / 2, abs=8 * EPS * max(terms))


def test_agrees_with_scipy():
    # scipy is a test-only reference: Cephes' ellpk/ellpe and Carlson's algorithms
    # in scipy.special. Both sides are within ~3 ulp of the truth: tolerance 8 ulp.
    special = pytest.importorskip("scipy.special")
    for m in _m_grid():
        m = float(m)
        assert ellipk(m) == pytest.approx(special.ellipk(m), rel=8 * EPS)
        assert ellipe(m) == pytest.approx(special.ellipe(m), rel=8 * EPS)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        x, y, z = 10.0 ** rng.uniform(-10, 5, 3)
        if rng.random() < 0.3:
            x = 0.0
        assert carlson_rf(x, y, z) == pytest.approx(special.elliprf(x, y, z), rel=8 * EPS)
        assert carlson_rd(x, y, z) == pytest.approx(special.elliprd(x, y, z), rel=8 * EPS)


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match=r"^m = 1\.5 is outside the accepted range <= 1$"):
        ellipk(1.5)
    with pytest.raises(ValueError, match=r"^m = nan is outside the accepted range <= 1$"):
        ellipe(math.nan)
    with pytest.raises(ValueError, match=r"^y = -1\.0 is outside the accepted range >= 0$"):
        carlson_rf(1.0, -1.0, 2.0)
    with pytest.raises(ValueError, match=(
            r"^x, y, z = 0\.0, 0\.0, 1\.0 are outside the accepted range: "
            r"all >= 0 with at most one of x, y, z zero$")):
        carlson_rf(0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=(
            r"^x, y, z = 1\.0, 2\.0, 0\.0 are outside the accepted range: "
            r"all >= 0 with at most one of x, y zero$")):
        carlson_rd(1.0, 2.0, 0.0)


# --- the Hertz shape solve ---------------------------------------------------------------

E_YOUNG, NU = 210e9, 0.3
ESTAR = contact_modulus(E_YOUNG, NU)


def _decimal_hertz_axes(ratio, small):
    """Major and minor semi-axis per N^(1/3) from Johnson's equations (eqs. 4.39-4.41).

    B/A = [E/(1 - m) - K] / (K - E) solved for m by 200 bisections in 60-digit
    arithmetic (the m -> 0 cancellation in K - E costs at most 16 of the 60 digits),
    then a_M^3 = 3 (K - E) / (2 pi A E* m), b_m = a_M sqrt(1 - m).
    """
    getcontext().prec = _PREC
    target = Decimal(ratio)

    def ratio_of(m):
        K, E = _decimal_K_E(m)
        return (E / (1 - m) - K) / (K - E)

    lo, hi = Decimal(0), Decimal(1)
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ratio_of(mid) < target else (lo, mid)
    m = (lo + hi) / 2
    K, E = _decimal_K_E(m)
    major = (3 * (K - E) / (2 * _PI * Decimal(small) * Decimal(ESTAR) * m)) ** (Decimal(1) / 3)
    return major, major * (1 - m).sqrt()


# Curvature ratio - 1 from 1e-14 to 1e-6 in half decades, plus the band where the
# scipy version raised (7.6e-10 .. 5e-8) and a few ordinary ratios.
_NEAR_CIRCULAR = [10.0 ** (-k / 2) for k in range(28, 11, -1)] + [7.6e-10, 1e-9, 5e-9, 1e-8, 5e-8]
_ORDINARY = [1e-4, 1e-2, 0.5333, 3.0, 40.0, 300.0, 1e4]


@pytest.mark.parametrize("excess", _NEAR_CIRCULAR + _ORDINARY)
def test_hertz_shape_matches_a_60_digit_reference(excess):
    # Sphere of radius 0.3 m against a slightly flatter transverse radius, so
    # B/A = 1 + excess with a (rolling direction) the major axis. Measured at most
    # 7e-16 relative for both axes; tolerance 2e-15 (a few ulp of the cube root
    # and of exp(t/2)).
    R = 0.3
    ca, cb = hertz_shape(R, R / (1.0 + excess), E=E_YOUNG, nu=NU)
    A, B = 0.5 / R, 0.5 * (1.0 + excess) / R
    major, minor = _decimal_hertz_axes(B / A, A)
    assert float(abs(Decimal(ca) / major - 1)) <= 2e-15
    assert float(abs(Decimal(cb) / minor - 1)) <= 2e-15


def test_nearly_circular_contacts_follow_the_small_eccentricity_series():
    # Series (derived from K = pi/2 (1 + m/4 + 9m^2/64), E = pi/2 (1 - m/4 - 3m^2/64)):
    #   B/A - 1 = 3m/4 + O(m^2),   a_M^3 = 3Q(K - E)/(2 pi A E* m) = a_0^3 (1 + 3m/8 + O(m^2)),
    # so with d = B/A - 1: a_M/a_0 = 1 + d/6 + O(d^2) and b_m/a_0 = 1 - d/2 + O(d^2),
    # a_0 = (3/(8 A E*))^(1/3) the circle (Johnson 1985, eq. 4.22). On 400 ratios from
    # 1 + 1e-16 to 1 + 1e-5 (no exception anywhere): agreement to 4 ulp plus the O(d^2)
    # remainder (bounded by d^2).
    R = 0.3
    a0 = (3.0 / (8.0 * (0.5 / R) * ESTAR)) ** (1.0 / 3.0)
    for d in np.geomspace(1e-16, 1e-5, 400):
        rail = R / (1.0 + d)
        excess = (0.5 / rail) / (0.5 / R) - 1.0  # the ratio as the library sees it
        ca, cb = hertz_shape(R, rail, E=E_YOUNG, nu=NU)
        tol = 4 * EPS + excess ** 2
        assert ca / a0 - 1.0 == pytest.approx(excess / 6.0, abs=tol)
        assert cb / a0 - 1.0 == pytest.approx(-excess / 2.0, abs=tol)


def test_hertz_shape_is_monotone_and_continuous_through_the_circle():
    # Across B/A = 1 (where the major axis swaps from a to b) b/a is continuous and
    # grows monotonically with the rail radius: no step between neighbours beyond the
    # change of the geometry itself (|d(b/a)| ~ (2/3) |d ratio| by the series above).
    R = 0.3
    rails = R * (1.0 + np.concatenate([-np.geomspace(1e-3, 1e-15, 200), [0.0],
                                       np.geomspace(1e-15, 1e-3, 200)]))
    g = np.array([np.divide(*hertz_shape(R, float(r), E=E_YOUNG, nu=NU)[::-1]) for r in rails])
    assert np.all(np.diff(g) >= -4 * EPS)  # b/a grows with the rail radius
    steps = np.abs(np.diff(g))
    assert np.all(steps <= 2.0 * np.abs(np.diff(rails / R)) + 4 * EPS)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=math.log(1.01), max_value=math.log(1e12)))
def test_any_curvature_ratio_satisfies_johnsons_equations(log_ratio):
    # Wheel radius 0.5 m on a rail head radius giving B/A = e^log_ratio (1.01 to 1e12):
    # the returned axes put back into Johnson's eqs. 4.39-4.41 with scipy's K, E (a
    # test-only reference; K from ellipkm1(y) so that y = (b/a)^2 = 1 - m keeps its
    # digits when m -> 1). From ratio 1.01 on, K - E cancels at most 2 digits and y
    # carries a few ulp: measured 6.5e-14 on 2000 ratios, tolerance 2e-13 relative.
    special = pytest.importorskip("scipy.special")
    R_w = 0.5
    R_r = R_w / math.exp(log_ratio)
    ca, cb = hertz_shape(R_w, R_r, E=E_YOUNG, nu=NU)
    A, B = 0.5 / R_w, 0.5 / R_r
    y = (cb / ca) ** 2
    m = 1.0 - y
    K, E = special.ellipkm1(y), special.ellipe(m)
    assert (E / y - K) / (K - E) == pytest.approx(B / A, rel=2e-13)
    assert ca ** 3 == pytest.approx(3.0 * (K - E) / (2.0 * math.pi * A * ESTAR * m), rel=2e-13)


def test_extreme_curvature_ratio_raises_a_clear_value_error():
    # Ratios beyond ~2.9e297 ((b/a)^2 below 1e-300) are refused with the accepted
    # range. Wheel radius 2^1000 m on a 1 m rail head: B/A = 2^1000 exactly.
    with pytest.raises(ValueError, match=(
            r"^curvature ratio B/A = 1\.0715086071862673e\+301 is outside the accepted range "
            r"\[1, 2\.89e\+297\] \(radii differing by ~300 orders of magnitude\)$")):
        hertz_shape(2.0 ** 1000, 1.0)
