"""The arithmetic exp and atan (physics/_vmath.py) and the lane engine's SIMD lane type."""

import decimal
import math

import numpy as np
import pytest

from torcreep.physics import _vmath
from torcreep.physics import _vmath as _vexp


def _scalar_loop(func):
    """A numba loop applying the compiled ``func`` to each element, one at a time."""
    import numba

    @numba.njit
    def loop(v):
        out = np.empty(v.size)
        for i in range(v.size):
            out[i] = func(v[i])
        return out
    return loop


def _ulps(a, exact):
    """|a - exact| in units in the last place of ``exact`` (normal range only)."""
    return np.abs(a - exact) / np.spacing(exact)


def test_vexp_within_one_ulp_of_the_correctly_rounded_exp():
    # Independent reference: decimal's exp is correctly rounded (60 digits, then
    # rounded to the nearest double). 1 ulp is what numpy's own exp reaches (it
    # is not correctly rounded either: ~5 % of these values are 1 ulp off, as
    # are ~5 % of vexp's).
    rng = np.random.default_rng(20261214)
    x = np.concatenate([rng.uniform(-708.0, 709.0, 3000), rng.uniform(-1.0, 1.0, 3000),
                        -rng.uniform(0.0, 1e-6, 500), [0.0, -0.0, 1e-300, -1e-300]])
    ctx = decimal.Context(prec=60)
    exact = np.array([float(ctx.exp(decimal.Decimal(float(v)))) for v in x])
    assert np.max(_ulps(_vexp.vexp(x), exact)) <= 1.0
    assert np.mean(_ulps(_vexp.vexp(x), exact) > 0) < 0.1


def test_vexp_underflow_and_overflow():
    # Subnormal results rounded once (the 2^k1 2^k2 split), within one step of
    # the smallest subnormal (4.9e-324) of libm's; 0 below -745.13 and inf above
    # 709.78 like libm. Reference: math.exp (IEEE behaviour at the ends).
    x = np.array([-708.5, -720.0, -740.0, -745.0, -745.2, -1000.0, -1e300, -np.inf])
    want = np.array([math.exp(v) for v in x])
    got = _vexp.vexp(x)
    assert np.all(np.abs(got - want) <= 5e-324)
    assert np.all(got[4:] == 0.0) and got[3] > 0.0
    with np.errstate(over="ignore"):
        big = _vexp.vexp(np.array([709.7, 709.78, 709.8, 1e300, np.inf]))
    assert _ulps(big[0], math.exp(709.7)) <= 1.0 and _ulps(big[1], math.exp(709.78)) <= 1.0
    assert np.all(np.isinf(big[2:]))


def test_ln2_split_is_exact_enough():
    # k * LN2_HI must be exact for |k| <= 2100 (the clamp): 32 significant bits.
    m, _ = math.frexp(_vexp.LN2_HI)
    assert math.ldexp(m, 32) == int(math.ldexp(m, 32))
    # and head + tail reproduce ln 2 (decimal, 60 digits) to half an ulp of the
    # tail (1.3e-26): k times that is < 3e-23, far below an ulp of r (~5e-17)
    ln2 = decimal.Context(prec=60).ln(decimal.Decimal(2))
    tail = ln2 - decimal.Decimal(_vexp.LN2_HI) - decimal.Decimal(_vexp.LN2_LO)
    assert abs(tail) <= decimal.Decimal(float(np.spacing(_vexp.LN2_LO))) / 2


def test_compiled_lanes_equal_the_numpy_form_bit_for_bit():
    # The lane engine evaluates vexp and the tor functions on <W x double>: the
    # same IEEE operations per lane as the numpy form, so the same bits.
    numba = pytest.importorskip("numba")
    from torcreep.sim import _lanes

    load, store, _ = _lanes.lane_ops(8)
    exp = _vexp.compiled()
    mn, mx, sg = _lanes.minimum, _lanes.maximum, _lanes.sign

    @numba.njit
    def lanes(x, y):
        out = np.zeros((4, x.size))
        for k in range(0, x.size, 8):
            a, b = load(x, k), load(y, k)
            store(out[0], k, exp(a))
            store(out[1], k, mn(a, b) + mx(a, 2.0) * sg(b))
            store(out[2], k, (1.0 - a) / b - -a)
            store(out[3], k, exp(-a / b))
        return out

    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-750, 710, 2000), rng.uniform(-2, 2, 2000),
                        [2.0, -1.0, 0.0, 0.0, 0.5, 0.0, -0.0, 3.0]])
    y = np.concatenate([rng.uniform(-3, 3, 4000), [-0.0, 0.0, 1.0, -1.0, 2.0, 3.0, 4.0, 5.0]])
    got = lanes(x, y)
    with np.errstate(over="ignore", divide="ignore"):
        want = [_vexp.vexp(x), np.minimum(x, y) + np.maximum(x, 2.0) * np.sign(y),
                (1.0 - x) / y - -x, _vexp.vexp(-x / y)]
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_nan_in_gives_nan_out_in_the_python_and_compiled_forms():
    # IEEE: exp(NaN) is NaN (math.exp, np.exp). Issue 23 point 9: the compiled form
    # clamped NaN to -1400 (its compare-and-select maximum returned the bound) and
    # gave exp(-1400) = 0.0. The neighbours of a NaN keep their values (no lane mixing).
    x = np.array([np.nan, 1.0, -np.nan, np.inf, -np.inf, 0.0, np.nan, -2.0])
    want = np.exp(x)  # nan, e, nan, inf, 0, 1, nan, e^-2
    with np.errstate(over="ignore"):  # exp(inf) = inf overflows (as np.exp); NaN: no warning
        got_py = _vexp.vexp(x)
    np.testing.assert_array_equal(np.isnan(got_py), np.isnan(want))
    np.testing.assert_allclose(got_py[~np.isnan(want)], want[~np.isnan(want)], rtol=1e-15)
    assert math.isnan(_vexp.vexp(math.nan))

    numba = pytest.importorskip("numba")
    from torcreep.sim import _lanes

    load, store, _ = _lanes.lane_ops(8)
    exp = _vexp.compiled()

    scalar = _scalar_loop(exp)

    @numba.njit
    def lanes(v):
        out = np.empty(v.size)
        for k in range(0, v.size, 8):
            store(out, k, exp(load(v, k)))
        return out

    for got in (scalar(x), lanes(x)):
        np.testing.assert_array_equal(got, got_py)  # NaN == NaN for assert_array_equal


# --- atan ------------------------------------------------------------------------------

# fdlibm s_atan.c's atanhi, atanlo (the literals of its source, Sun 1993): an independent
# statement of atan(1/2), atan(1), atan(3/2), pi/2 as heads and tails
FDLIBM_ATANHI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
                 9.82793723247329054082e-01, 1.57079632679489655800e+00)
FDLIBM_ATANLO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
                 1.39033110312309984516e-17, 6.12323399573676603587e-17)
# the band edges 7/16, 11/16, 19/16, 39/16, where vatan switches its reduction
EDGES = np.array([0.4375, 0.6875, 1.1875, 2.4375])


def _atan_sample(n=200_000, seed=20261222):
    """Seeded arguments over the whole double range, both signs.

    Uniform on [-4, 4] (every band densely), log-uniform magnitudes from the smallest
    subnormal to the largest double, and each band edge with its neighbours.
    """
    rng = np.random.default_rng(seed)
    near = rng.uniform(-4.0, 4.0, n)
    far = np.ldexp(rng.uniform(0.5, 1.0, n // 2), rng.integers(-1074, 1025, n // 2))
    far *= rng.choice([-1.0, 1.0], far.size)
    edges = np.concatenate([EDGES, np.nextafter(EDGES, 0.0), np.nextafter(EDGES, 9.0)])
    return np.concatenate([near, far, edges, -edges])


def _ulp_error(got, x):
    """|got - atan(x)| in units in the last place of the exact atan(x), by long double.

    Reference: numpy's arctan in long double (libm's atanl): x86's 80-bit format carries 11
    bits more than a double, so its own error (< 1 ulp of long double) is < 1/1000 of a
    double's ulp. The ulp is that of the exact value's binade, 2^-1074 at least.
    """
    exact = np.arctan(x.astype(np.longdouble))
    _, e = np.frexp(exact)
    ulp = np.maximum(np.ldexp(np.longdouble(1.0), e - 53), np.longdouble(2.0) ** -1074)
    return np.asarray(np.abs(got.astype(np.longdouble) - exact) / ulp, dtype=float)


def test_atan_band_constants_equal_fdlibms():
    # vatan's ATAN_HI, ATAN_LO come from a 60-digit series (Euler's atan 1/2 + atan 1/3 =
    # pi/4); fdlibm's literals are the same doubles, exactly.
    assert _vmath.ATAN_HI == FDLIBM_ATANHI
    assert _vmath.ATAN_LO == FDLIBM_ATANLO


@pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                    reason="long double is no wider than double here: no reference")
def test_vatan_within_one_ulp_over_the_whole_double_range():
    # Bound 1 ulp: vatan is fdlibm's atan (its reduction bit for bit, its polynomial in
    # another order), whose error is below 1 ulp; measured 0.75 ulp at most on this sample
    # (issue 22 asks <= 2; dropping atan(1)'s tail alone gives 1.01). And against the
    # platform's math.atan (glibc's, < 1 ulp too): equal, or one step apart.
    x = _atan_sample()
    got = _vmath.vatan(x)
    err = _ulp_error(got, x)
    assert np.max(err) < 1.0, (np.max(err), x[np.argmax(err)])
    libm = np.array([math.atan(v) for v in x])
    assert np.all(np.abs(got - libm) <= np.spacing(np.abs(libm)))
    assert np.mean(got == libm) > 0.9  # both mostly correctly rounded (93 % equal measured)


def test_vatan_special_values():
    # IEEE / C99 Annex F: atan(+-0) = +-0, atan(+-inf) = +-pi/2 (the double nearest),
    # atan(NaN) = NaN; tiny x (below 2^-27, subnormals): x itself; the largest double:
    # pi/2. Reference: math.atan (glibc), which follows Annex F.
    x = np.array([0.0, -0.0, np.inf, -np.inf, 5e-324, -5e-324, 2.2e-308, 1e-10, -3e-9,
                  1.7976931348623157e308, -1e300, 2.0 ** 66, 1e17])
    got = _vmath.vatan(x)
    want = np.array([math.atan(v) for v in x])
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got[:2]), [False, True])
    assert got[2] == math.pi / 2 and got[3] == -math.pi / 2
    with np.errstate(invalid="raise"):  # NaN passes through without an invalid-operation flag
        assert np.isnan(_vmath.vatan(np.array([np.nan, -np.nan]))).all()
    assert math.isnan(_vmath.vatan(math.nan))
    # no overflow, division or invalid flag on any finite input (u^2 underflows for tiny x,
    # harmlessly: fdlibm returns x there)
    sample = _atan_sample(2000)
    with np.errstate(over="raise", divide="raise", invalid="raise", under="ignore"):
        _vmath.vatan(sample)


def test_compiled_vatan_is_the_numpy_form_bit_for_bit():
    # One source: numba's compilation of vatan (np.where as a select, copysign, abs) runs
    # the numpy form's IEEE operations, so the same bits, signs of zero and NaN included.
    pytest.importorskip("numba")
    loop = _scalar_loop(_vmath.compiled_atan())

    x = np.concatenate([_atan_sample(20_000), [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324]])
    got, want = loop(x), _vmath.vatan(x)
    np.testing.assert_array_equal(got, want)  # NaN == NaN here
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
