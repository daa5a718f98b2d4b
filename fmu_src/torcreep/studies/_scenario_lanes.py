"""Scenarios as SIMD lanes: the scenarios of one kind advanced together in one compiled call.

The scenarios of a study's kind (:mod:`torcreep.studies._batched`) share a track, a
traffic, a product and a clean friction; they differ only in their applicator (dose,
interval, pick-up), i.e. in three per-pass numbers: whether the applicator fires, the
band mass it puts down and Eq. 3's m_0. Their field runs are independent, so W of
them can take one LLVM vector of W doubles (:class:`torcreep.sim._lanes.Lanes`) and
go through the passes and the points in the plain order, one W-lane vector step per
interaction (pass j, point i) -- instead of the field engine's staircase over the
passes of one scenario (:mod:`torcreep.sim._wavefront`), which fills its 32 lanes
poorly on a short traffic (100 passes: 4 blocks of 135 steps, the last one for 4
passes: 60 % of the lane steps do work) and pays its call, its tables and its
ledger per scenario. Here every lane step is an interaction, and the call, the
table of Table 8's decay and the pass loop are shared by W scenarios.

The physics is not written again: the kernel calls :func:`torcreep.physics.tor.interaction_kernel`
compiled by the kernel factory (:func:`torcreep._kernels.compile_kernel`, its cache
entry tagged with the hash of every source it binds) for Lanes, with ``np`` bound to
:func:`torcreep.sim._lanes.lane_numpy` and :func:`torcreep.physics._vmath.compiled`'s exp:
the bindings of the field engine's wavefront, so each lane computes, operation for
operation, what the wavefront computes for that interaction (the rail a pass meets,
its wheel, e_N, m_0, f_p, f_c are the same numbers), and the ledger's compensated
sums are taken in the same order. The profiles and the ledger equal
:func:`torcreep.sim.field.simulate_field`'s bit for bit
(tests/test_sweep_batched.py).

Compiled with ``nogil=True``: the call releases Python's global lock, so the worker
threads of an in-process cluster run their kernels at the same time.
"""

from __future__ import annotations

import functools

import numpy as np

from torcreep import _kernels

__all__ = ["LANES", "run_lanes", "load"]

#: Scenarios advanced together (one Lanes vector of doubles). Measured on the bench's
#: kind (100 passes x 104 points, AVX2): see docs/studies.md. [-]
LANES = 16


@functools.cache
def _kernel(lanes: int):
    """The compiled loop for ``lanes`` scenario lanes, with the tor functions compiled for
    Lanes as the wavefront binds them (:func:`torcreep.sim._wavefront.lane_interaction_kernels`)."""
    from torcreep.sim import _lanes
    from torcreep.sim._wavefront import lane_interaction_kernels

    inter, decay = lane_interaction_kernels()
    load_, store, select = _lanes.lane_ops(lanes)
    return _kernels.compile_kernel(
        _scenario_lanes_source, dict(interaction_kernel=inter, cycle_decay=decay, W=lanes,
                                     _load=load_, _store=store, _select=select),
        error_model="numpy", nogil=True)


def _scenario_lanes_source(n, apply, band, m0, f_p, f_c, loaded, kept, p, mu_clean, out_mu,
                           rail, acc):
    # W, interaction_kernel (compiled for Lanes), cycle_decay, _load, _store, _select are
    # bound by the kernel factory. Lane q of a group is scenario g + q; the lane tables
    # hold pass j's W values at [j*W, j*W + W) and point i's rail at [i*W, i*W + W).
    # Lanes beyond the last scenario repeat the group's first (their results unused).
    S, P = band.shape
    K = kept.size
    # Table 8's exp(-(N - 1)/Nk) at each point, N = i + 1 (R11.5): as the wavefront
    # tabulates it, lane by lane
    Ntab = np.empty(n * W)  # noqa: F821
    lane = np.zeros((4, W))  # noqa: F821  per-lane scalars in and out of the vectors
    for i in range(n):
        lane[0, :] = i + 1.0
        _store(Ntab, i * W, cycle_decay(_load(lane[0], 0), p))  # noqa: F821
    lane[0, :] = 0.0
    zero = _load(lane[0], 0)  # noqa: F821
    A = np.empty(P * W)  # noqa: F821
    B = np.empty(P * W)  # noqa: F821
    M = np.empty(P * W)  # noqa: F821
    R = np.empty(n * W)  # noqa: F821
    for g in range(0, S, W):  # noqa: F821
        nl = min(W, S - g)  # noqa: F821  real scenarios in this group
        for j in range(P):
            for q in range(W):  # noqa: F821
                s = g + q if q < nl else g
                A[j * W + q] = apply[s, j]  # noqa: F821
                B[j * W + q] = band[s, j]  # noqa: F821
                M[j * W + q] = m0[s, j]  # noqa: F821
        R[:] = 0.0
        consumed, c_comp, carried, w_comp = zero, zero, zero, zero
        kp = 0
        for j in range(P):
            r0 = _load(R, 0)  # noqa: F821  just before pass j reaches x_0 (R13)
            _store(R, 0, _select(_load(A, j * W), r0 + _load(B, j * W), r0))  # noqa: F821
            out = kp < K and kept[kp] == j
            w, k_sum, k_comp = zero, zero, zero  # every wheel arrives clean (R12)
            if loaded[j]:
                lane[1, :] = f_p[j]
                lane[2, :] = f_c[j]
                vfp, vfc = _load(lane[1], 0), _load(lane[2], 0)  # noqa: F821
                vm0 = _load(M, j * W)  # noqa: F821
                for i in range(n):
                    r, w, dm, mu = interaction_kernel(_load(R, i * W), w,  # noqa: F821
                                                      _load(Ntab, i * W), vm0, p,  # noqa: F821
                                                      mu_clean, vfp, vfc)
                    _store(R, i * W, r)  # noqa: F821
                    y = dm - k_comp  # Kahan sum of the pass's consumption (R15 ledger)
                    t = k_sum + y
                    k_comp = (t - k_sum) - y
                    k_sum = t
                    if out:
                        _store(lane[3], 0, mu)  # noqa: F821
                        for q in range(nl):
                            out_mu[g + q, kp, i] = lane[3, q]
            elif out:  # an unloaded wheel does not interact: clean friction
                for q in range(nl):
                    for i in range(n):
                        out_mu[g + q, kp, i] = mu_clean
            if out:
                kp += 1
            # ledger: the passes' compensated sums into one Kahan sum each (R15)
            y = (k_sum - k_comp) - c_comp
            t = consumed + y
            c_comp = (t - consumed) - y
            consumed = t
            y = w - w_comp
            t = carried + y
            w_comp = (t - carried) - y
            carried = t
        for i in range(n):
            for q in range(nl):
                rail[g + q, i] = R[i * W + q]  # noqa: F821
        _store(lane[0], 0, consumed)  # noqa: F821
        _store(lane[1], 0, carried)  # noqa: F821
        for q in range(nl):
            acc[g + q, 0] = lane[0, q]
            acc[g + q, 1] = lane[1, q]


def run_lanes(apply, band, m0, f_p, f_c, loaded, kept, params, mu_clean: float, n: int,
              *, lanes: int | None = None):
    """Field runs of S scenarios that share everything but their applications.

    Parameters
    ----------
    apply : ndarray of float, shape (S, P)
        1.0 where the scenario's applicator fires before the pass, else 0.0 (R13).
    band, m0 : ndarray, shape (S, P)
        Mass into the band before each pass and Eq. 3's m_0 [kg]
        (:func:`torcreep.sim.field.prepare_passes`' per scenario).
    f_p, f_c : ndarray, shape (P,)
        Eq. 5 and 6's consumption factors of each pass (the same for all). [-]
    loaded : ndarray of bool, shape (P,)
        The pass's wheel has load.
    kept : ndarray of int64, shape (K,)
        0-based passes whose friction profiles are returned, ascending.
    params : ProductParams
        The product's parameters (``Product.params``).
    mu_clean : float
        Clean friction coefficient. [-]
    n : int
        Track points. [-]
    lanes : int, optional
        Scenarios per vector; default :data:`LANES`. [-]

    Returns
    -------
    (mu, rail, consumed, carried)
        Friction of the kept passes, shape (S, K, n) [-]; rail mass left at each point,
        shape (S, n) [kg]; mass consumed and carried off the track, shape (S,) [kg].
    """
    S, _ = band.shape
    mu = np.empty((S, kept.size, n))
    rail, acc = np.empty((S, n)), np.empty((S, 2))
    _kernel(lanes or LANES)(n, np.ascontiguousarray(apply, dtype=float),
                            np.ascontiguousarray(band), np.ascontiguousarray(m0),
                            np.ascontiguousarray(f_p), np.ascontiguousarray(f_c),
                            np.ascontiguousarray(loaded), np.ascontiguousarray(kept), params,
                            float(mu_clean), mu, rail, acc)
    return mu, rail, acc[:, 0], acc[:, 1]


def load(params) -> None:
    """Compile or load from numba's cache the kernel (one tiny run).

    Parameters
    ----------
    params : ProductParams
        Any product's parameters (only their types matter).
    """
    z = np.zeros((1, 1))
    run_lanes(z, z, z, np.ones(1), np.ones(1), np.ones(1, dtype=np.bool_),
              np.zeros(1, dtype=np.int64), params, 0.5, 1)
