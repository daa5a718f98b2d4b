"""The wavefront engine (numba): several passes advanced together, one lateral lane or many.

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
and :func:`torcreep.physics._vmath.vexp`, an exp from arithmetic only). Each step is one
W-lane vector step; lanes before their first point or past the last compute on
padding and are masked. Results equal the reference loop to about 1e-13 relative
(vexp is within 1 ulp of the correctly rounded exp, like numpy's and libm's), and are
the same on every platform: IEEE operations only, no library call, no fused
multiply-add. (A build with the platform's exp, one scalar interaction per lane, and
the plain compiled loop were removed in issue 22: 3.8e7 and 1.7e7 interactions/s
against this one's 1.1e8, docs/model.md.) Table 8's decay exp(-(N-1)/Nk) depends on the
point alone and is tabulated once per point (:func:`torcreep.physics.tor.cycle_decay`,
the same bits; +21 % of CPU time measured side by side, issue 22).

The same kernel runs the lane field (:func:`lane_wavefront`, for
:func:`torcreep.sim.lateral.simulate_lanes`): the rail mass per (point, lateral lane),
the wheel's per lateral lane, and interaction (j, i) is
:func:`torcreep.physics.lanes.lane_interaction` over the lateral lanes its Hertz patch
covers; the anti-diagonal independence holds for the lanes of a pass as a whole. The
passes of a step are at different points with different band positions, so they cover
different lateral lanes: a step finds each pass's covered lanes (G of
:func:`torcreep.physics.lanes.load_primitive` at the edges near its patch, one vector
per edge), then runs slot k = 0, 1, ... as one vector step, slot k holding each pass's
k-th covered lane (its rail, wheel and share gathered, the results scattered back).
The one-lane field is this source compiled with ``GEOMETRY = False`` (L = 1, share 1,
the share arithmetic compiled out), so it is the staircase as before, to the bit.
(In this module "lanes" are the W SIMD lanes, i.e. passes; "lateral lanes" are the
rail head's.)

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

__all__ = ["LANES", "LANE_BLOCK", "FieldArrays", "LaneGeometry", "available", "load", "wavefront_loop",
           "lane_wavefront"]

#: Passes advanced together (one block of the staircase): one Lanes vector of
#: 32 doubles, i.e. 4 AVX-512 or 8 AVX2 registers of independent chains per
#: operation. Measured at 10 000 x 500 (bench/bench_field.py): 8, 16, 32, 64
#: lanes gave 3.6, 5.8, 7.0, 6.0 times the plain loop. [-]
LANES = 32
#: Passes advanced together by the lane field's kernel (:func:`lane_wavefront`): a
#: step's slots run to the most covered lanes of any of its passes, which grows with
#: the block. Measured on curve_reach's layout (bench/bench_field.py --lanes-only, CPU
#: time): 8, 12, 16, 20, 24, 32 passes gave 4.1, 3.1, 4.8, 3.2, 3.0, 4.0e7
#: lane-interactions/s. [-]
LANE_BLOCK = 16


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


class LaneGeometry(NamedTuple):
    """The lateral lanes of a lane field run (:func:`torcreep.sim.lateral.simulate_lanes`).

    Attributes
    ----------
    edges : ndarray, shape (L + 1,)
        Lane edges across the rail head, (l - L/2) ``width`` as
        :func:`torcreep.physics.lanes.lane_edges` gives them. [m]
    width : float
        The lane width those edges were made with. [m]
    b : ndarray, shape (P,)
        Lateral semi-axis of each pass's patch, > 0. [m]
    yp, sin_p, cos_p : ndarray, shape (P,)
        Each pass's wander offset [m] and the sine and cosine of its sway phase [-].
    y0, amp, sin_a, cos_a : ndarray, shape (n,)
        Band position of the layout [m], sway amplitude [m] and the sine and cosine of
        the sway angle [-] at each point. The band centre of pass j at point i is
        y0 + yp + amp (sin_a cos_p + cos_a sin_p), sin(angle + phase) by the addition
        theorem (``lateral._band_y`` to ~1e-16 m).
    out_y : ndarray, shape (K, n)
        The kept passes' band centres. [m]
    count : ndarray, shape (1,)
        Covered-lane interactions evaluated, added to. [-]
    """

    edges: np.ndarray
    width: float
    b: np.ndarray
    yp: np.ndarray
    sin_p: np.ndarray
    cos_p: np.ndarray
    y0: np.ndarray
    amp: np.ndarray
    sin_a: np.ndarray
    cos_a: np.ndarray
    out_y: np.ndarray
    count: np.ndarray


@functools.cache
def lane_interaction_kernels():
    """(interaction_kernel, cycle_decay) of :mod:`torcreep.physics.tor` compiled for Lanes.

    The unchanged tor functions, bound to the lane numpy (``sim._lanes.lane_numpy``, with
    the arithmetic exp of :mod:`torcreep.physics._vmath`) and inlined. Table 8's e_N
    depends on the point alone: a kernel tabulates ``cycle_decay(N)`` once per point and
    hands it to ``interaction_kernel`` as its N, whose distribution_ratio is bound to
    distribution_share (the same operations, so the same bits; +21 % measured). Used by
    the wavefront and by the studies' scenario lanes (``studies._scenario_lanes``).
    """
    from torcreep.sim import _lanes

    g = {"np": _lanes.lane_numpy(exp=_vexp.compiled())}
    fric = _jit_rebound(tor.tor_friction_coefficient, "always", **g)
    f_i = _jit_rebound(tor.interaction_factor, "always", **g)
    dist = _jit_rebound(tor.distribution_share, "always", **g)
    decay = _jit_rebound(tor.cycle_decay, "always", **g)
    cons = _jit_rebound(tor.consumption_kernel, "always", interaction_factor=f_i, **g)
    inter = _jit_rebound(tor.interaction_kernel, "always", tor_friction_coefficient=fric,
                         consumption_kernel=cons, distribution_ratio=dist, **g)
    return inter, decay


@functools.cache
def _kernel(lanes: int, geometry: bool):
    """The staircase of W = ``lanes`` passes; ``geometry``: over lateral lanes (Hertz
    shares, edge transfer), else the one-lane field (L = 1, share 1: the same source
    with the share arithmetic compiled out, the one-lane staircase to the bit)."""
    from torcreep.physics.lanes import load_primitive, outer_lane
    from torcreep.sim import _lanes

    g = {"np": _lanes.lane_numpy(exp=_vexp.compiled())}
    inter, decay = lane_interaction_kernels()
    load, store, select = _lanes.lane_ops(lanes)
    gather, scatter = _lanes.lane_gather_ops(lanes)
    # the Hertz primitive and the outer-lane rule of physics.lanes, compiled from their
    # source (scalars and Lanes alike)
    prim = _jit_rebound(load_primitive, "always", **g)
    outer = _jit_rebound(outer_lane)
    bound = dict(interaction_kernel=inter, cycle_decay=decay, W=lanes, GEOMETRY=geometry,
                 _load=load, _store=store, _select=select, _gather=gather, _scatter=scatter,
                 _minimum=_lanes.minimum, _maximum=_lanes.maximum, _floor=_lanes.floor,
                 _G=prim, _outer_lane=outer, TINY=tor.TINY)
    # the steps of the kernel, each inlined into it in numba's IR (no calls at run time)
    for name, func in (("_tables", _tables), ("_apply_at_x0", _apply_at_x0),
                       ("_block_start", _block_start), ("_covered", _covered),
                       ("_edge_transfer", _edge_transfer), ("_kept_profiles", _kept_profiles),
                       ("_block_end", _block_end)):
        bound[name] = _jit_rebound(func, "always", **bound)
    return _jit_rebound(_staircase_source, **bound)


# The kernel and its steps. W, GEOMETRY, interaction_kernel (compiled for Lanes),
# cycle_decay, _G, _load, _store, _select, _gather, _scatter, ... are bound by _kernel.
# Lane q of a block is pass b + W-1-q; at step s it is at point s - (W-1) + q, which is
# ext[s + q]: the rail of lateral lane l seen by the block at step s is the contiguous
# ext[l*M + s : l*M + s + W]. ext pads each lane's rail with W-1 points on either side,
# where lanes before their start or past the end compute on dummies whose results are
# discarded (masks), so that every step is the same W-lane vector step. The wheel of
# pass b + W-1-q in lateral lane l is wl[l*W + q]. ext and wl end in a spare element
# that masked scatters write to. lane[r] rows hold per-lane scalars in and out of the
# vectors: 0-4 the pass's m0, f_p, f_c, "is a pass", "is loaded"; 9-12 its patch
# half-width, wander, sin and cos of its sway phase; the others scratch.

def _staircase_source(j0, j1, arrays, geom, p, mu_clean, kptr, summaries, edge_share):
    apply, band, rail, loaded = arrays.apply, arrays.band, arrays.rail, arrays.loaded
    n = rail.shape[0]
    L = rail.shape[1] if GEOMETRY else 1  # noqa: F821
    E = W - 1  # noqa: F821
    M = n + 2 * E
    ext, real, N, y0e, ampe, sae, cae = _tables(arrays, geom, p, L, E, M)  # noqa: F821
    lane = np.zeros((20, W))  # noqa: F821
    row = np.zeros(W, dtype=np.int64)  # noqa: F821  kept row of the lane's pass, -1 if none
    wl = np.zeros(L * W + 1)  # noqa: F821
    # the window of edges a patch may reach (every loaded pass's, with a margin of one
    # lane either side and one for the floor)
    span = 2
    if GEOMETRY:  # noqa: F821
        for j in range(j0, j1):
            if loaded[j]:
                span = max(span, int(2.0 * geom.b[j] / geom.width) + 6)
    app = np.zeros(L)
    zero = _load(lane[0], 0)  # noqa: F821
    lane[0, :] = 1.0
    one = _load(lane[0], 0)  # noqa: F821
    lane[0, :] = mu_clean
    clean = _load(lane[0], 0)  # noqa: F821
    lane[0, :] = np.inf
    inf = _load(lane[0], 0)  # noqa: F821
    for q in range(W):  # noqa: F821
        lane[0, q] = q
    qv = _load(lane[0], 0)  # noqa: F821  0 .. W-1
    trash_r, trash_w = L * M * 1.0, L * W * 1.0  # noqa: F821
    n_cov = zero  # covered-lane interactions per lane
    keep = 1.0 - edge_share
    totals = (arrays.acc[0], arrays.acc[1], arrays.acc[2], arrays.acc[3])
    for b in range(j0, j1, W):  # noqa: F821
        nb = min(W, j1 - b)  # noqa: F821  real passes in this block
        kptr, out = _block_start(b, nb, arrays, geom, lane, row, kptr)  # noqa: F821
        vm0, vfp, vfc = _load(lane[0], 0), _load(lane[1], 0), _load(lane[2], 0)  # noqa: F821
        vpass, vld = _load(lane[3], 0), _load(lane[4], 0)  # noqa: F821
        wl[:] = 0.0  # every wheel arrives clean at the applicator (R12)
        vncov, vfirst, sq, g_lo, y, itot, vib = zero, zero, zero, zero, zero, one, one
        mu_last, s_mu, s_min, s_dm, k_sum, k_comp = clean, zero, inf, zero, zero, zero
        for s in range(n + E):
            if s < nb and apply[b + s]:  # just before pass b + s reaches x_0 (R13)
                _apply_at_x0(ext, b + s, band[b + s], geom, L, M, E, app)  # noqa: F821
            here = _load(real, s) * vpass  # noqa: F821  lane is at a track point
            act = here * vld  # ... and its wheel is loaded
            e_n = _load(N, s)  # noqa: F821
            slots = 1
            if GEOMETRY:  # noqa: F821
                y, vfirst, vncov, slots, sq, itot, g_lo, vib = _covered(  # noqa: F821
                    s, (y0e, ampe, sae, cae), geom, lane, act, ext, wl, qv, span, L, M,
                    edge_share, trash_r, trash_w)
            mu_acc, dm_acc, cov_any = zero, zero, zero
            for k in range(slots):
                if GEOMETRY:  # noqa: F821
                    # slot k of each pass: its lateral lane first + k, gathered (passes
                    # with fewer covered lanes read and write the spare element)
                    valid = _maximum(vncov - k, 0.0)  # noqa: F821  k < ncov
                    lidx = _select(valid, vfirst + k, 0.0)  # noqa: F821
                    i_r = _select(valid, lidx * M + s + qv, trash_r)  # noqa: F821
                    i_w = _select(valid, lidx * W + qv, trash_w)  # noqa: F821
                    r_in, w_in = _gather(ext, i_r), _gather(wl, i_w)  # noqa: F821
                    # the lane's share, G at its upper edge, its lower one carried
                    g_hi = _G(((_minimum(vfirst + (k + 1.0), L * 1.0) - L / 2.0)  # noqa: F821
                               * geom.width - y) * vib)
                    sh = (g_hi - g_lo) * itot
                    g_lo = g_hi
                    cov = _select(valid, one, zero)  # noqa: F821
                    ss = _select(cov, sh, one)  # noqa: F821
                    inv = 1.0 / ss
                    a_r, a_w = r_in * keep * inv, w_in * keep * inv
                else:
                    r_in, w_in = _load(ext, s), _load(wl, 0)  # noqa: F821
                    cov, ss = act, one
                    a_r, a_w = r_in, w_in
                r, w_out, dm, mu = interaction_kernel(a_r, a_w, e_n, vm0, p,  # noqa: F821
                                                      mu_clean, vfp, vfc)  # N: e_N, see above
                if GEOMETRY:  # noqa: F821  the lane's masses per unit share, scaled back
                    r, w_out, dm, mu = r * ss, w_out * ss, dm * ss, mu * ss
                r = _select(cov, r, r_in)  # noqa: F821  an unloaded wheel does not interact
                w_out = _select(cov, w_out, w_in)  # noqa: F821
                dm_acc = dm_acc + _select(cov, dm, 0.0)  # noqa: F821
                mu_acc = mu_acc + _select(cov, mu, 0.0)  # noqa: F821
                cov_any = cov
                if GEOMETRY:  # noqa: F821  scattered back
                    _scatter(ext, i_r, r)  # noqa: F821
                    _scatter(wl, i_w, w_out)  # noqa: F821
                    n_cov = n_cov + cov
                else:
                    _store(ext, s, r)  # noqa: F821
                    _store(wl, 0, w_out)  # noqa: F821
            if GEOMETRY:  # noqa: F821
                cov_any = vncov
                if edge_share > 0.0:
                    _edge_transfer(wl, vfirst, vncov, sq, qv, L, trash_w)  # noqa: F821
            mu = _select(cov_any, mu_acc, clean)  # noqa: F821  no lane met: clean friction
            dm = dm_acc
            mu_last = _select(here, mu, mu_last)  # noqa: F821
            s_mu = _select(here, s_mu + mu, s_mu)  # noqa: F821
            s_min = _select(here, _minimum(s_min, mu), s_min)  # noqa: F821
            s_dm = _select(here, s_dm + dm, s_dm)  # noqa: F821
            y_ = dm - k_comp  # Kahan sum of the pass's consumption (R15 ledger)
            t = k_sum + y_
            k_comp = _select(here, (t - k_sum) - y_, k_comp)  # noqa: F821
            k_sum = _select(here, t, k_sum)  # noqa: F821
            if out:
                _kept_profiles(s, n, L, M, lane, row, arrays, geom, ext, wl, mu, y)  # noqa: F821
        totals = _block_end(b, nb, L, lane, wl, arrays, summaries, totals,  # noqa: F821
                            (s_mu, s_min, mu_last, s_dm, k_sum, k_comp))
    for i in range(n):
        for l in range(L):
            rail[i, l] = ext[l * M + E + i]
    arrays.acc[0], arrays.acc[1], arrays.acc[2], arrays.acc[3] = totals
    _store(lane[0], 0, n_cov)  # noqa: F821
    for q in range(W):  # noqa: F821
        geom.count[0] += lane[0, q]
    return kptr


def _tables(arrays, geom, p, L, E, M):
    # the rail per lateral lane in the ext layout, 1 at the track's points (0 at the
    # pads), N = i + 1 (R11.5, 1 at the pads) replaced by Table 8's exp(-(N - 1)/Nk), W
    # points at a time (the array rounded up to whole vectors), and the lane field's
    # point tables in the ext layout (pads: y 0, no sway)
    n = arrays.rail.shape[0]
    ext = np.zeros(L * M + 1)
    real = np.zeros(M)
    N = np.ones((M + W - 1) // W * W)  # noqa: F821
    for i in range(n):
        for l in range(L):
            ext[l * M + E + i] = arrays.rail[i, l]
        real[E + i] = 1.0
        N[E + i] = i + 1.0
    for k in range(0, N.size, W):  # noqa: F821
        _store(N, k, cycle_decay(_load(N, k), p))  # noqa: F821
    size = M if GEOMETRY else 0  # noqa: F821
    y0e, ampe, sae, cae = np.zeros(size), np.zeros(size), np.zeros(size), np.zeros(size)
    if GEOMETRY:  # noqa: F821
        for i in range(n):
            y0e[E + i], ampe[E + i] = geom.y0[i], geom.amp[i]
            sae[E + i], cae[E + i] = geom.sin_a[i], geom.cos_a[i]
    return ext, real, N, y0e, ampe, sae, cae


def _apply_at_x0(ext, j, dose, geom, L, M, E, app):
    # the band of pass j into the rail at x_0: by its load shares there, or into the
    # outer lane on its side if it covers none (sim.lateral.application_shares)
    if not GEOMETRY:  # noqa: F821
        ext[E] += dose
        return
    edges = geom.edges
    ya = geom.y0[0] + geom.yp[j] + geom.amp[0] * (
        geom.sin_a[0] * geom.cos_p[j] + geom.cos_a[0] * geom.sin_p[j])
    ib = 1.0 / geom.b[j]
    total = _maximum(_G((edges[L] - ya) * ib) - _G((edges[0] - ya) * ib), TINY)  # noqa: F821
    g0 = _G((edges[0] - ya) * ib)  # noqa: F821
    some = False
    for l in range(L):
        g1 = _G((edges[l + 1] - ya) * ib)  # noqa: F821
        app[l] = (g1 - g0) / total
        g0 = g1
        some = some or app[l] > 0.0
    if some:
        for l in range(L):
            ext[l * M + E] += dose * app[l]
    else:
        ext[_outer_lane(ya, L) * M + E] += dose  # noqa: F821


def _block_start(b, nb, arrays, geom, lane, row, kptr):
    # the block's passes into the lane rows (lane q: pass b + W-1-q), their kept rows
    out = False
    for l in range(W):  # noqa: F821  l: pass b + l, lane q
        q = W - 1 - l  # noqa: F821
        row[q] = -1
        lane[9, q], lane[10, q], lane[11, q], lane[12, q] = 1.0, 0.0, 0.0, 1.0
        if l < nb:
            j = b + l
            lane[0, q], lane[1, q], lane[2, q] = arrays.m0[j], arrays.f_p[j], arrays.f_c[j]
            lane[3, q] = 1.0
            lane[4, q] = 1.0 if arrays.loaded[j] else 0.0
            if GEOMETRY:  # noqa: F821
                lane[9, q], lane[10, q] = geom.b[j], geom.yp[j]
                lane[11, q], lane[12, q] = geom.sin_p[j], geom.cos_p[j]
            if kptr < arrays.kept.size and arrays.kept[kptr] == j:
                row[q] = kptr
                kptr += 1
                out = True
        else:  # padding beyond the last pass: never active
            lane[0, q], lane[1, q], lane[2, q], lane[3, q], lane[4, q] = 0.0, 1.0, 1.0, 0.0, 0.0
    return kptr, out


def _covered(s, tables, geom, lane, act, ext, wl, qv, span, L, M, edge_share, trash_r,
             trash_w):
    # band centres y of the step's passes; G at the edges of each pass's window (edges
    # lo .. lo + span - 1, beyond the last edge the last): its covered lanes vfirst ..
    # vfirst + vncov - 1 (share > 0; a patch covers adjacent lanes); the slots to run;
    # the squeezed share of what enters them (edge transfer); 1 / total share; G at
    # each pass's first covered lane's lower edge (the same operations as the window's,
    # so the same bits); 1 / b
    y0e, ampe, sae, cae = tables
    zero = act * 0.0
    vb, vyp = _load(lane[9], 0), _load(lane[10], 0)  # noqa: F821
    vsp, vcp = _load(lane[11], 0), _load(lane[12], 0)  # noqa: F821
    vib = 1.0 / vb
    edges, width, half_l = geom.edges, geom.width, L / 2.0
    ilw = 1.0 / width
    y = _load(y0e, s) + vyp + _load(ampe, s) * (_load(sae, s) * vcp + _load(cae, s) * vsp)  # noqa: F821
    lo = _minimum(_maximum(_floor((y - vb - edges[0]) * ilw) - 1.0, 0.0), L - 1.0)  # noqa: F821
    first_m, last_m = zero + span, zero - 1.0
    g0 = _G(((lo - half_l) * width - y) * vib)  # noqa: F821
    for m in range(span - 1):
        g1 = _G(((_minimum(lo + (m + 1.0), L * 1.0) - half_l) * width - y) * vib)  # noqa: F821
        cov = _maximum(g1 - g0, 0.0)  # noqa: F821  share > 0: lane lo + m covered
        first_m = _select(cov, _minimum(first_m, m * 1.0), first_m)  # noqa: F821
        last_m = _select(cov, m * 1.0, last_m)  # noqa: F821
        g0 = g1
    vfirst = lo + first_m
    vncov = _select(act, _maximum(last_m - first_m + 1.0, 0.0), zero)  # noqa: F821
    _store(lane[18], 0, vncov)  # noqa: F821
    slots = 0
    for q in range(W):  # noqa: F821
        slots = max(slots, int(lane[18, q]))
    sq = zero
    if edge_share > 0.0:
        for k in range(slots):
            valid = _maximum(vncov - k, 0.0)  # noqa: F821  k < ncov
            lidx = _select(valid, vfirst + k, 0.0)  # noqa: F821
            sq = sq + _select(valid, _gather(ext, _select(valid, lidx * M + s + qv, trash_r))  # noqa: F821
                              + _gather(wl, _select(valid, lidx * W + qv, trash_w)), 0.0)  # noqa: F821
        sq = sq * edge_share
    total = _maximum(_G((edges[L] - y) * vib) - _G((edges[0] - y) * vib), TINY)  # noqa: F821
    g_lo = _G(((_minimum(vfirst, L * 1.0) - half_l) * width - y) * vib)  # noqa: F821
    return y, vfirst, vncov, slots, sq, 1.0 / total, g_lo, vib


def _edge_transfer(wl, vfirst, vncov, sq, qv, L, trash_w):
    # the squeezed product to the first lane outside the patch on either side
    # (lanes.edge_lanes), one side after the other
    zero = vncov * 0.0
    put = _select(vncov, _maximum(sq, 0.0), zero)  # noqa: F821
    for side in range(2):
        lane_e = (_maximum(vfirst - 1.0, 0.0) if side == 0  # noqa: F821
                  else _minimum(vfirst + vncov, L - 1.0))  # noqa: F821
        i_e = _select(put, lane_e * W + qv, trash_w)  # noqa: F821
        _scatter(wl, i_e, _gather(wl, i_e) + 0.5 * sq)  # noqa: F821


def _kept_profiles(s, n, L, M, lane, row, arrays, geom, ext, wl, mu, y):
    # the kept passes' friction, band centre and masses at their points of step s
    E = W - 1  # noqa: F821
    _store(lane[5], 0, mu)  # noqa: F821
    _store(lane[13], 0, y)  # noqa: F821
    for q in range(W):  # noqa: F821
        i = s - E + q
        if row[q] >= 0 and 0 <= i < n:
            arrays.out_mu[row[q], i] = lane[5, q]
            if GEOMETRY:  # noqa: F821
                geom.out_y[row[q], i] = lane[13, q]
            for l in range(L):
                arrays.out_rail[row[q], i, l] = ext[l * M + s + q]
                arrays.out_wheel[row[q], i, l] = wl[l * W + q]  # noqa: F821


def _block_end(b, nb, L, lane, wl, arrays, summaries, totals, sums):
    # the block's per-pass summaries, and its passes' compensated sums into the run's
    # Kahan sums of the consumed and the carried-off mass (R15 ledger)
    s_mu, s_min, mu_last, s_dm, k_sum, k_comp = sums
    consumed, c_comp, carried, w_comp = totals
    _store(lane[2], 0, s_mu)  # noqa: F821
    _store(lane[3], 0, s_min)  # noqa: F821
    _store(lane[4], 0, mu_last)  # noqa: F821
    _store(lane[5], 0, s_dm)  # noqa: F821
    _store(lane[7], 0, k_sum)  # noqa: F821
    _store(lane[8], 0, k_comp)  # noqa: F821
    for l in range(nb):
        q = W - 1 - l  # noqa: F821
        j = b + l
        w_off = 0.0  # the wheel's mass past the last point, summed over its lanes
        for ll in range(L):
            w_off += wl[ll * W + q]  # noqa: F821
        if summaries:
            arrays.mu_sum[j], arrays.mu_min[j] = lane[2, q], lane[3, q]
            arrays.mu_end[j], arrays.cons[j], arrays.off[j] = lane[4, q], lane[5, q], w_off
        y_ = (lane[7, q] - lane[8, q]) - c_comp
        t = consumed + y_
        c_comp = (t - consumed) - y_
        consumed = t
        y_ = w_off - w_comp
        t = carried + y_
        w_comp = (t - carried) - y_
        carried = t
    return consumed, c_comp, carried, w_comp


def _with_lane_axis(a, shape):
    """A view of ``a`` with ``shape`` (a trailing lane axis of 1); never a copy.

    ``a[..., None]`` is basic indexing, always a view (the kernel writes through it), on
    every numpy; setting ``.shape`` is deprecated from numpy 2.5."""
    v = a[..., None]
    assert v.shape == tuple(shape), (v.shape, shape)
    return v


@functools.cache
def _no_geometry() -> LaneGeometry:
    z = np.zeros(2)
    return LaneGeometry(z, 1.0, z, z, z, z, z, z, z, z, np.zeros((0, 1)), np.zeros(1))


def wavefront_loop(j0: int, j1: int, arrays: FieldArrays, params, mu_clean: float,
                   kptr: int = 0, summaries: bool = True, *, lanes=None) -> int:
    """Run passes j0..j1-1 of one field run as a staircase, in place on ``arrays``.

    The field simulator's compiled engine (:func:`torcreep.sim.field.simulate_field`
    calls it in chunks of whole blocks); the entry point for running it directly. One
    lateral lane (L = 1): the kernel of :func:`lane_wavefront` compiled with its share
    arithmetic left out.

    Parameters
    ----------
    j0, j1 : int
        First and one past the last pass (0-based) of this call. [-]
    arrays : FieldArrays
        The run's inputs, rail (n,) and outputs (K, n) (their lengths give P, n and K).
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
    n, K = arrays.rail.size, arrays.kept.size
    one_lane = arrays._replace(rail=_with_lane_axis(arrays.rail, (n, 1)),
                               out_rail=_with_lane_axis(arrays.out_rail, (K, n, 1)),
                               out_wheel=_with_lane_axis(arrays.out_wheel, (K, n, 1)))
    return _kernel(lanes or LANES, False)(j0, j1, one_lane, _no_geometry(), params, mu_clean,
                                          kptr, summaries, 0.0)


def lane_wavefront(arrays: FieldArrays, geometry: LaneGeometry, params, mu_clean: float,
                   edge_share: float, *, lanes=None) -> None:
    """Run every pass of a lane field run as a staircase, in place on the arrays.

    Each interaction is :func:`torcreep.physics.lanes.lane_interaction` over the lateral
    lanes its patch covers, as :func:`torcreep.sim.lateral.simulate_lanes_reference`
    evaluates it: the Hertz load shares (:func:`torcreep.physics.lanes.load_primitive`),
    each covered lane's Eq. 3-9 per unit share, the edge transfer. A block's passes are
    at different points, so they cover different lanes: slot k of a step is the k-th
    covered lane of each pass, gathered into one vector (no vector work on lanes a
    pass does not cover).

    Parameters
    ----------
    arrays : FieldArrays
        As :func:`wavefront_loop`, with a lateral axis: ``rail`` (n, L), ``out_rail`` and
        ``out_wheel`` (K, n, L); the summaries have shape (P,).
    geometry : LaneGeometry
        Lane edges, patch widths, band positions; the kept band centres and the count of
        covered-lane interactions are written into it.
    params : ProductParams
        The product's parameters.
    mu_clean : float
        Clean friction coefficient. [-]
    edge_share : float
        :func:`torcreep.physics.lanes.lane_interaction`'s edge transfer, 0 to 1. [-]
    lanes : int, optional
        Passes per block; default :data:`LANE_BLOCK`. [-]
    """
    _kernel(lanes or LANE_BLOCK, True)(0, arrays.apply.size, arrays, geometry, params, mu_clean, 0,
                                  True, float(edge_share))


def load(params) -> None:
    """Compile or load from numba's cache the one-lane kernel (no passes run).

    Parameters
    ----------
    params : ProductParams
        Any product's parameters (only their types matter).
    """
    z, b, e = np.zeros(1), np.zeros(1, dtype=np.bool_), np.zeros(0)
    rows = np.zeros((0, 1))
    wavefront_loop(0, 0, FieldArrays(b, z, z, z, z, b, np.zeros(1), np.zeros(0, dtype=np.int64),
                                     rows, rows, rows, e, e, e, e, e, np.zeros(4)), params, 0.5)
