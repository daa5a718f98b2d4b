"""exp and atan from arithmetic alone, so that compiled loops over them vectorise.

numba turns ``np.exp`` on a scalar into a call of the platform's libm, which
the compiler cannot put in SIMD registers (numba's SVML path needs a patched
LLVM that the PyPI llvmlite does not ship: ``numba -s`` reports "SVML
Operational: False"). :func:`vexp` is the textbook method written out in
float arithmetic and integer bit operations only, so numba compiles it inline
and the loops of :mod:`torcreep.sim._wavefront` run it on several lanes at once;
:func:`vatan` is atan the same way, for the Polach loop
(:mod:`torcreep.physics._polach_compiled`), which with both vectorises four
contacts to an instruction. They live in ``physics`` (not ``sim``, where vexp
began) because the physics layer compiles them and may not import ``sim``.

exp
---

Method (Cody and Waite argument reduction, Taylor polynomial):

1. k = round(x / ln 2) with the 1.5 * 2^52 shift trick (round to nearest,
   no float-to-integer conversion);
2. r = (x - k ln2_hi) - k ln2_lo, |r| <= ln(2)/2, ln 2 split in a 32-bit head
   (k ln2_hi exact for |k| < 2^21) and a tail, both from a 60-digit ln 2;
3. exp(r) = 1 + r + r^2 (1/2! + r/3! + ... + r^11/13!): the truncation error
   r^14/14! < 5e-18 is below 0.05 units in the last place; 1 + r is summed
   with its rounding error kept (Fast2Sum) so the result is within one unit
   in the last place of the correctly rounded value (the test measures it
   against ``decimal``). The polynomial is evaluated by Estrin's scheme (pairs
   c_j + c_j+1 r, combined with r^2, r^4, r^8): 4 dependent multiply-adds
   instead of Horner's 11. Its rounding errors are scaled by r^2/2 <= 0.06
   in the result, so the order hardly matters for accuracy (0.72 ulp at most
   against 0.71 with Horner, 99 % of values equal), while the latency of
   exp shortens by ~40 cycles: the compiled loops are latency-bound (the
   Polach loop went from 0.75x to 0.86x of the C yardstick, issue 22);
4. exp(x) = exp(r) 2^k1 2^k2, k1 = floor(k/2), k2 = k - k1, each power built
   from its exponent bits: two normal factors, so gradual underflow into the
   subnormal range is rounded once and exp(x) = 0 below x = -745.14.

x is clamped to [-1400, 710] first: beyond, the result is 0 or inf anyway.
The clamp passes NaN through in both forms (numpy's minimum and maximum
propagate it; the compiled compare-and-select ones return their second
argument, x, when the comparison with NaN is false), and the rest turns NaN
into NaN (NaN times any factor, whatever the integer steps make of its bits):
NaN in gives NaN out, in Python and compiled alike (tested). The integer
steps assume round-to-nearest.

atan
----
fdlibm's ``s_atan.c`` (Sun Microsystems 1993, the atan of musl, FreeBSD and
Java's StrictMath) with its branches turned into selects, so a loop over it
has no control flow:

1. t = |x|; t falls in one of five bands with the breakpoints 7/16, 11/16,
   19/16, 39/16, each with a centre c = 0, 1/2, 1, 3/2, inf;
2. u = (t - c) / (1 + c t), and -1/t in the last band (one division for all
   bands: numerator and denominator are selected first). t - c is exact in
   its band (Sterbenz), so u carries the one rounding of the denominator and
   that of the division; |u| <= 0.4375;
3. atan(t) = atan(c) + atan(u), atan(c) as a head and a tail (from a 60-digit
   series; the values equal fdlibm's ``atanhi``, ``atanlo``, tested), atan(u)
   = u - u (u^2 P(u^2)) with fdlibm's degree-10 polynomial P in its two
   halves (odd and even powers of u^2), each by Estrin's scheme in w = u^4;
4. the sign of x copied onto the result: atan(-x) = -atan(x), atan(-0) = -0.

Each band's reduction is fdlibm's branch bit for bit ((2t - 1)/(2 + t) equals
(t - 1/2)/(1 + t/2): the factor 2 is exact); the polynomial's order of
evaluation (Estrin for fdlibm's Horner, shorter latency, as for exp) changes
a result for 0.1 % of arguments, by one step. fdlibm's error is below one
unit in the last place; the test measures vatan's on a dense sample over the
whole double range against an extended-precision reference: 0.75 ulp. fdlibm's
shortcuts (|x| < 2^-27: x; |x| >= 2^66: pi/2) are what the general formula
gives there too. inf gives pi/2 (u = -0), NaN gives NaN (every comparison
false: the band of c = 3/2, NaN through the arithmetic), +-0 gives +-0.

fdlibm's notice, for its coefficients: Copyright (C) 1993 by Sun
Microsystems, Inc. All rights reserved. Developed at SunSoft, a Sun
Microsystems, Inc. business. Permission to use, copy, modify, and distribute
this software is freely granted, provided that this notice is preserved.
"""

from __future__ import annotations

import decimal
import functools
import math
import types

import numpy as np

__all__ = ["LN2_HI", "LN2_LO", "ATAN_HI", "ATAN_LO", "compiled", "compiled_atan", "vexp",
           "vatan", "where_scalar"]


def _constants():
    ctx = decimal.Context(prec=60)
    ln2 = ctx.ln(decimal.Decimal(2))
    m, e = math.frexp(float(ln2))
    hi = math.ldexp(math.floor(math.ldexp(m, 32)), e - 32)  # ln 2 to 32 bits
    lo = float(ctx.subtract(ln2, decimal.Decimal(hi)))
    inv = float(ctx.divide(decimal.Decimal(1), ln2))
    taylor = tuple(float(ctx.divide(decimal.Decimal(1), decimal.Decimal(math.factorial(k))))
                   for k in range(14))
    return hi, lo, inv, taylor


#: ln 2 = LN2_HI + LN2_LO: a 32-bit head and the tail (from a 60-digit ln 2). [-]
LN2_HI, LN2_LO, _LOG2E, _T = _constants()
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = _T[2:]
_SHIFT = 1.5 * 2.0 ** 52  # adding it rounds to an integer held in the low mantissa bits
_SHIFT_BITS = int(np.array(_SHIFT).view(np.int64))
_X_MIN, _X_MAX = -1400.0, 710.0


def _clamp(x):
    """x bounded to [-1400, 710], NaN passed through (step 0).

    Compiled: ``max(x, -1400)`` then ``min(., 710)`` as compare-and-select, ``lo > x ? lo :
    x`` and ``hi < m ? hi : m``, which give the second operand when a comparison with
    NaN is false; numpy's minimum and maximum propagate NaN in either order.
    """
    return np.minimum(_X_MAX, np.maximum(_X_MIN, x))


def _scale(y, t):
    """y 2^k1 2^k2 for k = k1 + k2 held in the low mantissa bits of t (step 4)."""
    ki = np.asarray(t, dtype=np.float64).view(np.int64) - _SHIFT_BITS
    k1 = ki >> 1
    k2 = ki - k1
    return ((y * ((k1 + 1023) << 52).view(np.float64))
            * ((k2 + 1023) << 52).view(np.float64))


def vexp(x):
    """exp(x) within one unit in the last place, from arithmetic only.

    Parameters
    ----------
    x : float or ndarray
        Exponent. [-]

    Returns
    -------
    float or ndarray
        e^x; 0 below -745.14, inf above 709.78. [-]

    Notes
    -----
    See the module docstring for the method. This Python form runs on
    numpy arrays; :func:`compiled` is the same source compiled by numba for
    float64 and for SIMD lanes (:class:`torcreep.sim._lanes.Lanes`), with the
    bound and step 4 as LLVM compare-and-select and integer operations on the bits.
    """
    # the bound first: compiled, a compare-and-select (see _clamp), which passes NaN through
    x = _clamp(x)
    t = x * _LOG2E + _SHIFT
    k = t - _SHIFT  # round(x / ln 2), exactly
    r = (x - k * LN2_HI) - k * LN2_LO
    r2 = r * r
    r4 = r2 * r2
    q = (((_C2 + _C3 * r) + r2 * (_C4 + _C5 * r)) + r4 * ((_C6 + _C7 * r) + r2 * (_C8 + _C9 * r))
         + (r4 * r4) * ((_C10 + _C11 * r) + r2 * (_C12 + _C13 * r)))
    s = r2 * q
    hi = 1.0 + r
    lo = (1.0 - hi) + r  # Fast2Sum: hi + lo = 1 + r exactly (|r| < 1)
    return _scale(hi + (lo + s), t)


def _atan_constants():
    """atan(1/2), atan(1), atan(3/2), pi/2 as heads and tails, from 60-digit series."""
    ctx = decimal.Context(prec=60)
    tiny = decimal.Decimal(10) ** -62

    def series(x):  # atan(x) = x - x^3/3 + x^5/5 - ..., |x| <= 1/2: < 1e-62 in 100 terms
        x2, power, total, k = ctx.multiply(x, x), x, x, 1
        while abs(power) > tiny:
            power = ctx.minus(ctx.multiply(power, x2))
            total = ctx.add(total, ctx.divide(power, 2 * k + 1))
            k += 1
        return total

    one = decimal.Decimal(1)
    half, third, fifth = (ctx.divide(one, n) for n in (2, 3, 5))
    quarter_pi = ctx.add(series(half), series(third))  # Euler: atan 1/2 + atan 1/3 = pi/4
    exact = (series(half), quarter_pi, ctx.add(quarter_pi, series(fifth)),  # atan 3/2
             ctx.multiply(2, quarter_pi))                   # = atan 1 + atan 1/5
    hi = tuple(float(v) for v in exact)  # correctly rounded
    return hi, tuple(float(ctx.subtract(v, decimal.Decimal(h))) for v, h in zip(exact, hi))


#: atan(c) = ATAN_HI + ATAN_LO at the band centres c = 1/2, 1, 3/2, inf. [rad]
ATAN_HI, ATAN_LO = _atan_constants()
_AH0, _AH1, _AH2, _AH3 = ATAN_HI
_AL0, _AL1, _AL2, _AL3 = ATAN_LO
# fdlibm s_atan.c's aT[0..10]: atan(u) = u - u (u^2 P(u^2)) on |u| <= 7/16 (its notice above)
_AT0, _AT1, _AT2, _AT3, _AT4, _AT5 = (3.33333333333329318027e-01, -1.99999999998764832476e-01,
                                      1.42857142725034663711e-01, -1.11111104054623557880e-01,
                                      9.09088713343650656196e-02, -7.69187620504482999495e-02)
_AT6, _AT7, _AT8, _AT9, _AT10 = (6.66107313738753120669e-02, -5.83357013379057348645e-02,
                                 4.97687799461593236017e-02, -3.65315727442169155270e-02,
                                 1.62858201153657823623e-02)


def where_scalar(cond, x, y):
    """``x if cond else y``: numpy's where for one value (a select once compiled)."""
    return x if cond else y


def vatan(x):
    """atan(x) within one unit in the last place, from arithmetic and selects only.

    Parameters
    ----------
    x : float or ndarray
        Tangent. [-]

    Returns
    -------
    float or ndarray
        The angle in [-pi/2, pi/2]; +-pi/2 at +-inf, NaN at NaN, +-0 at +-0. [rad]

    Notes
    -----
    fdlibm's atan without branches, see the module docstring. This Python form
    runs on numpy arrays (``np.where`` selects); :func:`compiled_atan` is the same
    source compiled by numba for float64, ``np`` bound to a backend whose ``where``
    is :func:`where_scalar`.
    """
    t = np.abs(x)
    band0, band1, band2 = t < 0.4375, t < 0.6875, t < 1.1875  # 7/16, 11/16, 19/16
    big = t >= 2.4375  # 39/16
    c = np.where(band0, 0.0, np.where(band1, 0.5, np.where(band2, 1.0, 1.5)))
    hi = np.where(band0, 0.0, np.where(band1, _AH0, np.where(band2, _AH1,
                                                             np.where(big, _AH3, _AH2))))
    lo = np.where(band0, 0.0, np.where(band1, _AL0, np.where(band2, _AL1,
                                                             np.where(big, _AL3, _AL2))))
    # u = t in band 0; c min(t, 4): t where it is used, and no overflow where it is not
    u = np.where(big, -1.0, t - c) / np.where(big, t, 1.0 + c * np.minimum(t, 4.0))
    z = u * u
    w = z * z
    w2 = w * w
    s1 = z * ((_AT0 + w * _AT2) + w2 * ((_AT4 + w * _AT6) + w2 * (_AT8 + w * _AT10)))
    s2 = w * ((_AT1 + w * _AT3) + w2 * ((_AT5 + w * _AT7) + w2 * _AT9))
    # band 0 (hi = lo = 0): 0 - ((u S - 0) - u) is fdlibm's u - u S bit for bit
    return np.copysign(hi - ((u * (s1 + s2) - lo) - u), x)


def _width(ty):
    """0 for float64, W for a numba type held as an LLVM ``<W x double>``, else None.

    The vector types are :class:`torcreep.sim._lanes.Lanes`; recognised by their data
    model, so this layer need not import the simulators'.
    """
    from llvmlite import ir
    from numba import types
    from numba.core.datamodel import default_manager

    if ty == types.float64:
        return 0
    try:
        lt = default_manager.lookup(ty).get_value_type()
    except KeyError:  # a type without a data model
        return None
    if isinstance(lt, ir.VectorType) and lt.element == ir.DoubleType():
        return lt.count
    return None


def _constant_of(width, ity, value):
    """An LLVM constant of ``value`` for a scalar (width 0) or a ``<width x ...>`` vector."""
    from llvmlite import ir

    c = ir.Constant(ity, value)
    return c if width == 0 else ir.Constant(ir.VectorType(ity, width), [c] * width)


def _intrinsics():
    """The compiled ``_clamp`` and ``_scale`` of :func:`vexp`, for float64 and vector types."""
    from llvmlite import ir
    from numba.extending import intrinsic

    @intrinsic
    def clamp(typingctx, x):
        width = _width(x)
        if width is None:
            return None

        def codegen(context, builder, sig, args):
            (xv,) = args
            lo, hi = (_constant_of(width, ir.DoubleType(), v) for v in (_X_MIN, _X_MAX))
            m = builder.select(builder.fcmp_ordered(">", lo, xv), lo, xv)
            return builder.select(builder.fcmp_ordered("<", hi, m), hi, m)
        return x(x), codegen

    @intrinsic
    def scale(typingctx, y, t):
        width = _width(y)
        if width is None or y != t:
            return None

        def codegen(context, builder, sig, args):
            yv, tv = args
            ity = ir.IntType(64) if width == 0 else ir.VectorType(ir.IntType(64), width)

            def const(v):
                return _constant_of(width, ir.IntType(64), v)

            ki = builder.sub(builder.bitcast(tv, ity), const(_SHIFT_BITS))
            k1 = builder.ashr(ki, const(1))
            k2 = builder.sub(ki, k1)

            def power(k):
                return builder.bitcast(builder.shl(builder.add(k, const(1023)), const(52)), yv.type)
            return builder.fmul(builder.fmul(yv, power(k1)), power(k2))
        return y(y, t), codegen
    return clamp, scale


@functools.lru_cache(maxsize=1)
def compiled():
    """:func:`vexp` compiled by numba (float64 or SIMD lanes; inlined where it is called)."""
    from torcreep import _kernels

    clamp, scale = _intrinsics()
    # not cached itself (as before): inlined into every caller, whose cache entry holds it
    return _kernels.compile_kernel(vexp, dict(_clamp=clamp, _scale=scale), cache=False,
                                   error_model="numpy", inline="always")


@functools.lru_cache(maxsize=1)
def compiled_atan():
    """:func:`vatan` compiled by numba for float64 (inlined where it is called)."""
    from torcreep import _kernels

    backend = types.ModuleType("torcreep_vatan_numba_backend")  # what vatan reads of np
    backend.abs, backend.copysign, backend.minimum = abs, math.copysign, min
    backend.where = _kernels.compile_kernel(where_scalar, cache=False, inline="always")
    return _kernels.compile_kernel(vatan, dict(np=backend), cache=False, error_model="numpy",
                                   inline="always")
