"""Explicit SIMD lanes for numba: a float64 vector type the tor functions compile for.

:class:`Lanes` is a numba type held as one LLVM vector ``<W x double>``. The
arithmetic operators, and the numpy functions the tor module uses
(``minimum``, ``maximum``, ``sign``; ``exp`` comes from :mod:`torcreep.physics._vmath`;
``floor`` for the lane field's windows),
are defined on it lane by lane, so numba compiles the unchanged source of
:func:`torcreep.physics.tor.interaction_kernel` for W independent interactions at once.

Why not leave it to the loop vectoriser: it vectorises a loop over lanes four
wide and runs the four-lane groups one after the other; each group's chain
(two exp and three divisions) is longer than the processor's out-of-order
window, so the groups barely overlap. One ``<16 x double>`` operation is
split by LLVM into four (AVX2) or two (AVX-512) adjacent machine
instructions: the chains of all W lanes advance together, on any target
(two lanes per instruction with SSE2 or NEON).

Each lane computes with the same IEEE operations, in the same order, as the
scalar code: ``minimum``/``maximum`` are compare-and-select (equal to
numpy's for all numbers; NaN handling differs, and NaN never arises in the
field simulator, whose masses are finite and >= 0).
"""

from __future__ import annotations

import functools
import math
import operator
import types as types_module

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, models, overload, register_model

__all__ = ["Lanes", "floor", "lane_gather_ops", "lane_numpy", "lane_ops", "maximum", "minimum",
           "sign"]


class Lanes(types.Type):
    """W float64 values, one per lane, held as an LLVM vector."""

    def __init__(self, width):
        self.width = int(width)
        super().__init__(name=f"Lanes({self.width})")


@register_model(Lanes)
class _LanesModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, ir.VectorType(ir.DoubleType(), fe_type.width))


def _lanes_of(*tys):
    """The Lanes type among the arguments if all others are real scalars, else None."""
    lanes = [t for t in tys if isinstance(t, Lanes)]
    if not lanes or any(t.width != lanes[0].width for t in lanes):
        return None
    if not all(isinstance(t, (Lanes, types.Float, types.Integer)) for t in tys):
        return None
    return lanes[0]


def _vector(context, builder, ty, value, lt):
    """``value`` of type ``ty`` as a ``<W x double>``: scalars are cast and broadcast."""
    if isinstance(ty, Lanes):
        return value
    x = context.cast(builder, value, ty, types.float64)
    vty = ir.VectorType(ir.DoubleType(), lt.width)
    v = builder.insert_element(ir.Constant(vty, ir.Undefined), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(ir.IntType(32), lt.width),
                                                    [0] * lt.width))


def _elementwise(emit):
    """An intrinsic applying ``emit(builder, va, vb)`` to two operands, one at least :class:`Lanes`."""
    @intrinsic
    def impl(typingctx, a, b):
        lt = _lanes_of(a, b)
        if lt is None:
            return None

        def codegen(context, builder, sig, args):
            va, vb = (_vector(context, builder, t, v, lt) for t, v in zip(sig.args, args))
            return emit(builder, va, vb)
        return lt(a, b), codegen
    return impl


def _binary(op, emit):
    impl = _elementwise(emit)

    @overload(op)
    def _ov(a, b):
        if _lanes_of(a, b) is not None:
            return lambda a, b: impl(a, b)
    return impl


_add = _binary(operator.add, lambda b, x, y: b.fadd(x, y))
_sub = _binary(operator.sub, lambda b, x, y: b.fsub(x, y))
_mul = _binary(operator.mul, lambda b, x, y: b.fmul(x, y))
_div = _binary(operator.truediv, lambda b, x, y: b.fdiv(x, y))


@intrinsic
def _neg(typingctx, a):
    if not isinstance(a, Lanes):
        return None

    def codegen(context, builder, sig, args):
        return builder.fneg(args[0])
    return a(a), codegen


@overload(operator.neg)
def _ov_neg(a):
    if isinstance(a, Lanes):
        return lambda a: _neg(a)


def minimum(a, b):
    """Elementwise minimum, for :class:`Lanes` in compiled code (numpy's in Python)."""
    return np.minimum(a, b)


def maximum(a, b):
    """Elementwise maximum, for :class:`Lanes` in compiled code (numpy's in Python)."""
    return np.maximum(a, b)


def sign(a):
    """Elementwise sign (-1, 0, 1), for :class:`Lanes` in compiled code (numpy's in Python)."""
    return np.sign(a)


def _select_by(pred):
    return _elementwise(lambda b, x, y: b.select(b.fcmp_ordered(pred, x, y), x, y))


_min = _select_by("<")
_max = _select_by(">")


def _scalars(*tys):
    return all(isinstance(t, (types.Float, types.Integer)) for t in tys)


@overload(minimum)
def _ov_minimum(a, b):
    if _lanes_of(a, b) is not None:
        return lambda a, b: _min(a, b)
    if _scalars(a, b):  # the same compare-and-select on one lane
        return lambda a, b: min(b, a)


@overload(maximum)
def _ov_maximum(a, b):
    if _lanes_of(a, b) is not None:
        return lambda a, b: _max(a, b)
    if _scalars(a, b):
        return lambda a, b: max(b, a)


@intrinsic
def _sign(typingctx, a):
    if not isinstance(a, Lanes):
        return None

    def codegen(context, builder, sig, args):
        x = args[0]
        vty = x.type
        one, zero = ir.Constant(vty, [1.0] * a.width), ir.Constant(vty, [0.0] * a.width)
        neg = builder.select(builder.fcmp_ordered("<", x, zero), builder.fneg(one), x)
        return builder.select(builder.fcmp_ordered(">", x, zero), one, neg)
    return a(a), codegen


@overload(sign)
def _ov_sign(a):
    if isinstance(a, Lanes):
        return lambda a: _sign(a)
    if _scalars(a):
        return lambda a: 1.0 if a > 0.0 else (-1.0 if a < 0.0 else a)


def floor(a):
    """Elementwise floor, for :class:`Lanes` in compiled code (numpy's in Python)."""
    return np.floor(a)


@intrinsic
def _floor(typingctx, a):
    if not isinstance(a, Lanes):
        return None

    def codegen(context, builder, sig, args):
        vty = args[0].type
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vty, [vty]),
                                            f"llvm.floor.v{a.width}f64")
        return builder.call(fn, [args[0]])
    return a(a), codegen


@overload(floor)
def _ov_floor(a):
    if isinstance(a, Lanes):
        return lambda a: _floor(a)
    if _scalars(a):
        return lambda a: math.floor(a)


class _LaneNumpy(types_module.ModuleType):
    """numpy as the tor functions see it when compiled for lanes."""

    def __getattr__(self, name):
        raise AttributeError(f"np.{name} is not defined for Lanes (torcreep.sim._lanes)")


def lane_numpy(exp=None):
    """A stand-in for the module ``np`` inside tor functions compiled for :class:`Lanes`.

    It holds :func:`minimum`, :func:`maximum`, :func:`sign` and, if given,
    ``exp`` (a compiled function); any other name is an error at compile time.
    """
    mod = _LaneNumpy("torcreep.sim._lanes.lane_numpy")
    mod.minimum, mod.maximum, mod.sign = minimum, maximum, sign
    if exp is not None:
        mod.exp = exp
    return mod


def _data_pointer(context, builder, aryty, ary, start, vty):
    data = context.make_array(aryty)(context, builder, ary).data
    return builder.bitcast(builder.gep(data, [start]), vty.as_pointer())


@functools.cache
def lane_ops(width: int):
    """Intrinsics for W lanes: ``load(a, k)`` (a[k:k+W] into lanes), ``store(a, k, v)``
    and ``select(mask, x, y)`` (x where mask != 0, else y).

    The arrays must be C-contiguous float64 with k + W <= a.size (not checked).
    """
    lt = Lanes(width)
    vty = ir.VectorType(ir.DoubleType(), width)

    @intrinsic
    def load(typingctx, a, k):
        if not (isinstance(a, types.Array) and a.dtype == types.float64
                and isinstance(k, types.Integer)):
            return None

        def codegen(context, builder, sig, args):
            ptr = _data_pointer(context, builder, sig.args[0], args[0], args[1], vty)
            try:
                return builder.load(ptr, align=8, typ=vty)  # llvmlite with opaque pointers
            except TypeError:  # older llvmlite: typed pointers, no typ argument
                return builder.load(ptr, align=8)
        return lt(a, k), codegen

    @intrinsic
    def store(typingctx, a, k, v):
        if not (isinstance(a, types.Array) and a.dtype == types.float64
                and isinstance(k, types.Integer) and v == lt):
            return None

        def codegen(context, builder, sig, args):
            ptr = _data_pointer(context, builder, sig.args[0], args[0], args[1], vty)
            builder.store(args[2], ptr, align=8)
            return context.get_dummy_value()
        return types.none(a, k, v), codegen

    @intrinsic
    def select(typingctx, mask, x, y):
        if not (mask == lt and _lanes_of(x, y) == lt):
            return None

        def codegen(context, builder, sig, args):
            vx, vy = (_vector(context, builder, t, v, lt) for t, v in zip(sig.args[1:], args[1:]))
            zero = ir.Constant(vty, [0.0] * width)
            return builder.select(builder.fcmp_unordered("!=", args[0], zero), vx, vy)
        return lt(mask, x, y), codegen

    return load, store, select


@functools.cache
def lane_gather_ops(width: int):
    """Intrinsics for W lanes: ``gather(a, idx)`` (a[idx[q]] into lane q) and
    ``scatter(a, idx, v)`` (a[idx[q]] = v[q], in lane order), element by element.

    ``a`` must be a C-contiguous float64 array, ``idx`` :class:`Lanes` of whole numbers
    with 0 <= idx < a.size (not checked).
    """
    lt = Lanes(width)
    vty = ir.VectorType(ir.DoubleType(), width)

    def _element_pointers(context, builder, aryty, ary, idx):
        # the addresses a[idx[q]], q = 0 .. W-1 (idx: Lanes of whole numbers)
        data = context.make_array(aryty)(context, builder, ary).data
        iv = builder.fptosi(idx, ir.VectorType(ir.IntType(64), width))
        return [builder.gep(data, [builder.extract_element(iv, ir.Constant(ir.IntType(32), q))])
                for q in range(width)]

    @intrinsic
    def gather(typingctx, a, idx):
        if not (isinstance(a, types.Array) and a.dtype == types.float64 and idx == lt):
            return None

        def codegen(context, builder, sig, args):
            out = ir.Constant(vty, ir.Undefined)
            for q, ptr in enumerate(_element_pointers(context, builder, sig.args[0], args[0],
                                                      args[1])):
                try:
                    x = builder.load(ptr, align=8, typ=ir.DoubleType())
                except TypeError:  # older llvmlite: typed pointers
                    x = builder.load(ptr, align=8)
                out = builder.insert_element(out, x, ir.Constant(ir.IntType(32), q))
            return out
        return lt(a, idx), codegen

    @intrinsic
    def scatter(typingctx, a, idx, v):
        if not (isinstance(a, types.Array) and a.dtype == types.float64 and idx == lt
                and v == lt):
            return None

        def codegen(context, builder, sig, args):
            for q, ptr in enumerate(_element_pointers(context, builder, sig.args[0], args[0],
                                                      args[1])):
                builder.store(builder.extract_element(args[2], ir.Constant(ir.IntType(32), q)),
                              ptr, align=8)
            return context.get_dummy_value()
        return types.none(a, idx, v), codegen

    return gather, scatter
