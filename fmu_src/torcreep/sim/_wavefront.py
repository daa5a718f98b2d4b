"""The field simulator's wavefront engine (numba): several passes advanced together.

Interaction (pass j, point i) needs the rail mass left by pass j-1 at point i
and the wheel mass pass j left at point i-1. A plain loop
(:func:`torcreep.sim.field.simulate_field_reference`) runs one pass after the other, so each
interaction waits for the one before: the loop is bound by the latency of the
wheel-mass chain (two exp and three divisions long), not by arithmetic.

This engine takes the passes in blocks of W and runs each block as a
staircase: at step s the block's pass b + l is at point s - l. Pass b + l
reads the rail that pass b + l - 1 wrote one step before and its own wheel
mass of one step before, so the W interactions of a step are independent.
Every pass still meets the points in order and every point the passes in
order: each interaction computes what the plain loop computes.

The physics is not written again: the kernel calls :func:`torcreep.physics.tor.interaction_kernel`
compiled by the kernel factory (:func:`torcreep._kernels.compile_kernel`) with its
globals rebound, inlined in numba's IR: the tor functions compiled for
:class:`torcreep.sim._lanes.Lanes`, one LLVM vector of W doubles, with ``np`` rebound
to :func:`torcreep.sim._lanes.lane_numpy` (compare-and-select minimum/maximum/sign,
and :func:`torcreep.sim._vexp.vexp`, an exp from arithmetic only). Each step is one
W-lane vector step; lanes before their first point or past the last compute on
padding and are masked. Results equal the reference loop to about 1e-13 relative
(vexp is within 1 ulp of the correctly rounded exp, like numpy's and libm's), and are
the same on every platform: IEEE operations only, no library call, no fused
multiply-add. (A build with the platform's exp, one scalar interaction per lane, and
the plain compiled loop were removed in issue 22: 3.8e7 and 1.7e7 interactions/s
against this one's 1.1e8, docs/model.md.) Table 8's decay exp(-(N-1)/Nk) depends on the
point alone and is tabulated once per point (:func:`torcreep.physics.tor.cycle_decay`,
the same bits; +21 % of CPU time measured side by side, issue 22).

No ``fastmath``: it lets the compiler reorder the arithmetic and changes the
results (issue 14 measured relative errors up to 1).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from torcreep import _kernels
from torcreep.physics import _vmath as _vexp
from torcreep.physics import tor

__all__ = ["LANES", "FieldArrays", "available", "load", "wavefront_loop"]

#: Passes advanced together (one block of the staircase): one Lanes vector of
#: 32 doubles, i.e. 4 AVX-512 or 8 AVX2 registers of independent chains per
#: operation. Measured at 10 000 x 500 (bench/bench_field.py): 8, 16, 32, 64
#: lanes gave 3.6, 5.8, 7.0, 6.0 times the plain loop. [-]
LANES = 32


class FieldArrays(NamedTuple):
    """The arrays of one field run the kernel reads and writes (named, not positional).

    Attributes
    ----------
    apply : ndarray of bool, shape (P,)
        The applicator fires before the pass (R13).
    band, m0, f_p, f_c : ndarray, shape (P,)
        Mass into the band before the pass [kg], m_0 of Eq. 3 [kg], the consumption
        factors of Eq. 5 and 6 [-] (:class:`torcreep.sim.field.PassTable`).
    loaded : ndarray of bool, shape (P,)
        The wheel has load (an unloaded wheel does not interact).
    rail : ndarray, shape (n,)
        Rail mass at the track points, updated in place. [kg]
    kept : ndarray of int64, shape (K,)
        0-based passes whose profiles are written, ascending.
    out_mu, out_rail, out_wheel : ndarray, shape (K, n)
        The kept passes' friction [-], rail mass [kg] and wheel mass [kg].
    mu_sum, mu_min, mu_end, cons, off : ndarray, shape (P,) or (0,)
        Per-pass summaries (written when ``summaries``): sum, minimum and last value
        of the friction [-], mass consumed and carried off [kg].
    acc : ndarray, shape (4,)
        Kahan sums (consumed, its compensation, carried off, its compensation). [kg]
    """

    apply: np.ndarray
    band: np.ndarray
    m0: np.ndarray
    f_p: np.ndarray
    f_c: np.ndarray
    loaded: np.ndarray
    rail: np.ndarray
    kept: np.ndarray
    out_mu: np.ndarray
    out_rail: np.ndarray
    out_wheel: np.ndarray
    mu_sum: np.ndarray
    mu_min: np.ndarray
    mu_end: np.ndarray
    cons: np.ndarray
    off: np.ndarray
    acc: np.ndarray


def available() -> bool:
    """True if numba is installed (found without importing it)."""
    return _kernels.available()


def _jit_rebound(func, inline="never", **compiled):
    """The kernel factory's numba function of ``func`` with some globals replaced.

    ``inline="always"`` inlines the function into its callers in numba's own
    IR: LLVM does not inline a function as long as :func:`tor.interaction_kernel`
    with its four exp, and the lane loop vectorises only without calls.
    """
    return _kernels.compile_kernel(func, compiled, error_model="numpy", inline=inline)


@functools.cache
def _kernel(lanes: int):
    from torcreep.sim import _lanes

    g = {"np": _lanes.lane_numpy(exp=_vexp.compiled())}
    fric = _jit_rebound(tor.tor_friction_coefficient, "always", **g)
    f_i = _jit_rebound(tor.interaction_factor, "always", **g)
    # Table 8's e_N depends on the point alone: the kernel tabulates cycle_decay(N) once
    # per point and hands it to interaction_kernel as its N, whose distribution_ratio is bound
    # to distribution_share (the same operations, so the same bits; +21 % measured)
    dist = _jit_rebound(tor.distribution_share, "always", **g)
    decay = _jit_rebound(tor.cycle_decay, "always", **g)
    cons = _jit_rebound(tor.consumption_kernel, "always", interaction_factor=f_i, **g)
    inter = _jit_rebound(tor.interaction_kernel, "always", tor_friction_coefficient=fric,
                         consumption_kernel=cons, distribution_ratio=dist, **g)
    load, store, select = _lanes.lane_ops(lanes)
    return _jit_rebound(_lanes_source, interaction_kernel=inter, cycle_decay=decay, W=lanes,
                        _load=load, _store=store, _select=select, _minimum=_lanes.minimum)


def _lanes_source(j0, j1, n, arrays, p, mu_clean, kptr, summaries):
    apply, band, m0, f_p, f_c, loaded = (arrays.apply, arrays.band, arrays.m0, arrays.f_p,
                                         arrays.f_c, arrays.loaded)
    rail, kept, out_mu, out_rail, out_wheel = (arrays.rail, arrays.kept, arrays.out_mu,
                                               arrays.out_rail, arrays.out_wheel)
    mu_sum, mu_min, mu_end, cons, off, acc = (arrays.mu_sum, arrays.mu_min, arrays.mu_end,
                                              arrays.cons, arrays.off, arrays.acc)
    # W, interaction_kernel (compiled for Lanes), cycle_decay, _load, _store, _select are
    # bound by _jit_rebound. Lane q of a block is pass b + W-1-q; at step s it is at
    # point s - (W-1) + q, which is ext[s + q]: the rail seen by the block at
    # step s is the contiguous ext[s:s+W]. ext pads the rail with W-1 points on
    # either side, where lanes before their start or past the end compute on
    # dummies whose results are discarded (masks), so that every step is the
    # same W-lane vector step.
    E = W - 1  # noqa: F821
    ext = np.zeros(n + 2 * E)
    real = np.zeros(n + 2 * E)  # 1 at the track's points, 0 at the pads
    # N = i + 1 (R11.5), 1 at the pads, then Table 8's exp(-(N - 1)/Nk) in its place,
    # W points at a time (the array rounded up to whole vectors)
    N = np.ones((n + 2 * E + W - 1) // W * W)  # noqa: F821
    for i in range(n):
        ext[E + i] = rail[i]
        real[E + i] = 1.0
        N[E + i] = i + 1.0
    for k in range(0, N.size, W):  # noqa: F821
        _store(N, k, cycle_decay(_load(N, k), p))  # noqa: F821
    lane = np.zeros((9, W))  # noqa: F821  per-lane scalars in and out of the vectors
    row = np.zeros(W, dtype=np.int64)  # noqa: F821  kept row of the lane's pass, -1 if none
    zero = _load(lane[0], 0)  # noqa: F821
    lane[0, :] = mu_clean
    clean = _load(lane[0], 0)  # noqa: F821
    lane[0, :] = np.inf
    inf = _load(lane[0], 0)  # noqa: F821
    consumed, c_comp, carried, w_comp = acc[0], acc[1], acc[2], acc[3]
    for b in range(j0, j1, W):  # noqa: F821
        nb = min(W, j1 - b)  # noqa: F821  real passes in this block
        out = False
        for l in range(W):  # noqa: F821  l: pass b + l, lane q
            q = W - 1 - l  # noqa: F821
            row[q] = -1
            if l < nb:
                j = b + l
                lane[0, q], lane[1, q], lane[2, q] = m0[j], f_p[j], f_c[j]
                lane[3, q] = 1.0
                lane[4, q] = 1.0 if loaded[j] else 0.0
                if kptr < kept.size and kept[kptr] == j:
                    row[q] = kptr
                    kptr += 1
                    out = True
            else:  # padding beyond the last pass: never active
                lane[0, q], lane[1, q], lane[2, q], lane[3, q], lane[4, q] = 0.0, 1.0, 1.0, 0.0, 0.0
        vm0, vfp, vfc = _load(lane[0], 0), _load(lane[1], 0), _load(lane[2], 0)  # noqa: F821
        vpass, vld = _load(lane[3], 0), _load(lane[4], 0)  # noqa: F821
        w = zero  # every wheel arrives clean at the applicator (R12)
        mu_last, s_mu, s_min, s_dm, k_sum, k_comp = clean, zero, inf, zero, zero, zero
        for s in range(n + E):
            if s < nb and apply[b + s]:
                ext[E] += band[b + s]  # just before pass b + s reaches x_0 (R13)
            r_in = _load(ext, s)  # noqa: F821
            here = _load(real, s) * vpass  # noqa: F821  lane is at a track point
            act = here * vld  # ... and its wheel is loaded
            r, w_out, dm, mu = interaction_kernel(r_in, w, _load(N, s), vm0, p,  # noqa: F821
                                            mu_clean, vfp, vfc)  # N: e_N, see above
            r = _select(act, r, r_in)  # noqa: F821  an unloaded wheel does not interact
            w = _select(act, w_out, w)  # noqa: F821
            dm = _select(act, dm, 0.0)  # noqa: F821
            mu = _select(act, mu, clean)  # noqa: F821
            _store(ext, s, r)  # noqa: F821
            mu_last = _select(here, mu, mu_last)  # noqa: F821
            s_mu = _select(here, s_mu + mu, s_mu)  # noqa: F821
            s_min = _select(here, _minimum(s_min, mu), s_min)  # noqa: F821
            s_dm = _select(here, s_dm + dm, s_dm)  # noqa: F821
            y = dm - k_comp  # Kahan sum of the pass's consumption (R15 ledger)
            t = k_sum + y
            k_comp = _select(here, (t - k_sum) - y, k_comp)  # noqa: F821
            k_sum = _select(here, t, k_sum)  # noqa: F821
            if out:
                _store(lane[5], 0, mu)  # noqa: F821
                _store(lane[6], 0, r)  # noqa: F821
                _store(lane[7], 0, w)  # noqa: F821
                for q in range(W):  # noqa: F821
                    i = s - E + q
                    if row[q] >= 0 and 0 <= i < n:
                        out_mu[row[q], i] = lane[5, q]
                        out_rail[row[q], i] = lane[6, q]
                        out_wheel[row[q], i] = lane[7, q]
        _store(lane[2], 0, s_mu)  # noqa: F821
        _store(lane[3], 0, s_min)  # noqa: F821
        _store(lane[4], 0, mu_last)  # noqa: F821
        _store(lane[5], 0, s_dm)  # noqa: F821
        _store(lane[6], 0, w)  # noqa: F821
        _store(lane[7], 0, k_sum)  # noqa: F821
        _store(lane[8], 0, k_comp)  # noqa: F821
        for l in range(nb):
            q = W - 1 - l  # noqa: F821
            j = b + l
            if summaries:
                mu_sum[j], mu_min[j], mu_end[j] = lane[2, q], lane[3, q], lane[4, q]
                cons[j], off[j] = lane[5, q], lane[6, q]
            # ledger: the passes' compensated sums into one Kahan sum each (R15)
            y = (lane[7, q] - lane[8, q]) - c_comp
            t = consumed + y
            c_comp = (t - consumed) - y
            consumed = t
            y = lane[6, q] - w_comp
            t = carried + y
            w_comp = (t - carried) - y
            carried = t
    for i in range(n):
        rail[i] = ext[E + i]
    acc[0], acc[1], acc[2], acc[3] = consumed, c_comp, carried, w_comp
    return kptr


def wavefront_loop(j0: int, j1: int, arrays: FieldArrays, params, mu_clean: float,
                   kptr: int = 0, summaries: bool = True, *, lanes=None) -> int:
    """Run passes j0..j1-1 of one field run as a staircase, in place on ``arrays``.

    The field simulator's compiled engine (:func:`torcreep.sim.field.simulate_field`
    calls it in chunks of whole blocks); the entry point for running it directly.

    Parameters
    ----------
    j0, j1 : int
        First and one past the last pass (0-based) of this call. [-]
    arrays : FieldArrays
        The run's inputs, rail and outputs (their lengths give P, n and K).
    params : ProductParams
        The product's parameters (``Product.params``).
    mu_clean : float
        Clean friction coefficient. [-]
    kptr : int
        Index in ``arrays.kept`` of the first kept pass at or after ``j0``. [-]
    summaries : bool
        Write the per-pass summaries.
    lanes : int, optional
        Passes per block; default :data:`LANES`. [-]

    Returns
    -------
    int
        ``kptr`` after pass ``j1 - 1`` (to pass to the next call).
    """
    return _kernel(lanes or LANES)(j0, j1, arrays.rail.size, arrays, params, mu_clean, kptr,
                                   summaries)


def load(params) -> None:
    """Compile or load from numba's cache the kernel (no passes run).

    Parameters
    ----------
    params : ProductParams
        Any product's parameters (only their types matter).
    """
    z, b, e = np.zeros(1), np.zeros(1, dtype=np.bool_), np.zeros(0)
    rows = np.zeros((0, 1))
    wavefront_loop(0, 0, FieldArrays(b, z, z, z, z, b, np.zeros(1), np.zeros(0, dtype=np.int64),
                                     rows, rows, rows, e, e, e, e, e, np.zeros(4)), params, 0.5)
