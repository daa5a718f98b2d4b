"""Does the model explain the data? Noise without the model, systematic windows, field reach.

The diagnosis compares the final model's residual with the measurement
noise. The noise is estimated from the data alone (:func:`noise_estimate`):
the Gasser-Sroka-Jennen-Steinmetz pseudo-residuals of neighbouring rows,

    e_i = (a y_{i-1} + b y_{i+1} - y_i) / sqrt(a^2 + b^2 + 1),
    a = (t_{i+1} - t_i) / (t_{i+1} - t_{i-1}),  b = 1 - a,

have the noise's variance wherever the signal is locally linear in the row
coordinate t (cycle, or position x within a pass); their scale is taken
robustly (median absolute value, then the RMS of those within 4 of it), over
triples of rows with the same test conditions and no application between
them. It is valid where the log samples friction faster than friction
changes, which rig logs (one row per cycle or a few) and surveys (rows a
few metres apart) do.

Serially correlated noise. A rig log's noise is rarely white: a force
transducer's filter and slowly wandering contact conditions make neighbouring
rows alike. For AR(1) noise x_t = phi x_{t-1} + e_t of marginal standard
deviation s the pseudo-residuals above have the variance s^2 c_1(phi) with

    c_k(phi) = 1 - (2 phi^k - 2 a b phi^(2k)) / (a^2 + b^2 + 1)

for neighbours k rows away (c_1 = 1 - 4 phi / 3 + phi^2 / 3 for a = b = 1/2),
so the white-noise reading under-states s (by 0.57 at phi = 0.6), and a window
mean of n rows has the variance s^2 g(phi, n) / n,
g = 1 + 2 sum_{k<n} (1 - k / n) phi^k, not s^2 / n. phi follows from the
pseudo-residual variances at lags 1 to 5 rows, s^2 c_k(phi) (neighbours k rows
away; c_2 / c_1 is 1 at phi = 0, rising to 2 as phi -> 1), measured on a residual: second
differences cancel what the model misses where it is smooth, so the ratio
reads the noise's correlation, not the misfit's (:meth:`NoiseEstimate.serial`).
phi is kept within [0, :data:`PHI_MAX`] (negative correlation is read as white:
the stricter reading) and estimated on rig logs (cycles) only; on field surveys
it is 0 (their windows run across passes, along which the noise is not a chain).

Gasser T., Sroka L., Jennen-Steinmetz C. (1986), Residual variance and
residual pattern in nonlinear regression, Biometrika 73(3), 625-633.
Box G.E.P., Jenkins G.M., Reinsel G.C. (2008), Time Series Analysis, 4th ed.,
Wiley, section 3.2 (the AR(1) autocorrelation phi^k); the variance of the mean
of a stationary series, ibid. section 2.1.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from torcreep._reach import reach as shared_reach
from torcreep.defaults import REACH_TOLERANCE  # re-exported: the reach metric's tolerance [-]

__all__ = ["NoiseEstimate", "SerialNoise", "noise_estimate", "ar1_window_factor", "spike_rows",
           "systematic_windows", "worse_windows",
           "field_profiles", "reach", "first_return", "detected_spans", "REACH_TOLERANCE",
           "conditions_of"]

#: Family-wise false-alarm rate of the systematic windows of one adequate log. [-]
WINDOW_ALPHA = 0.001
#: Largest lag-1 autocorrelation of the noise read from a log (beyond it the reading is too
#: uncertain to widen the scales further: c_1(0.8) = 0.15 already). [-]
PHI_MAX = 0.8
#: Lags of the pseudo-residuals whose variances give the noise's autocorrelation. [rows]
SERIAL_LAGS = 5
#: Fewest triples at each lag for an autocorrelation estimate (else the noise is white).
MIN_LAG_TRIPLES = 200
#: A pseudo-residual beyond this many noise scales is an isolated spike. [-]
SPIKE_SCALES = 5.0
_TRIM = 4.0  # pseudo-residuals beyond this many MAD scales are left out of the RMS
# E[X^2 | |X| <= 4] for a standard normal X: 1 - 8 phi(4) / (2 Phi(4) - 1)
_TRIM_VARIANCE = 1.0 - 2.0 * _TRIM * math.exp(-0.5 * _TRIM ** 2) / math.sqrt(2 * math.pi) \
    / math.erf(_TRIM / math.sqrt(2.0))


def conditions_of(kind: str) -> tuple:
    """The test-condition columns of a data kind (creepage, pressure or load, speed)."""
    return {"twin-disc": ("creepage", "p0", "speed"), "full-scale": ("Q", "creepage", "speed"),
            "field": ("Q", "creepage", "speed")}[kind]


@dataclass(frozen=True)
class NoiseEstimate:
    """The measurement noise estimated without the model.

    Attributes
    ----------
    sigma : float or None
        Standard deviation of the noise; None when fewer than ``MIN_TRIPLES``
        triples of rows qualify. [-]
    triples : int
        Triples of neighbouring rows used.
    method : str
        Which neighbours: ``cycles`` (rigs), ``positions within a pass`` or
        ``passes at one position`` (field).
    centre_rows : ndarray of int
        Row index of each triple's centre.
    pseudo : ndarray
        The triples' pseudo-residuals e_i. [-]
    left_rows, right_rows : ndarray of int
        Row index of each triple's neighbours.
    weights : ndarray, shape (triples, 2)
        a, b of each triple.
    lag_rows, lag_weights, lags : ndarray
        Rig logs: the triples of rows (j, j - k, j + k) for k = 2 ... :data:`SERIAL_LAGS`
        within one run of equal conditions, their a, b and k (:meth:`serial`).
    """

    sigma: float | None
    triples: int
    method: str
    centre_rows: np.ndarray
    pseudo: np.ndarray
    left_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    right_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    weights: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    lag_rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    lag_weights: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    lags: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def pseudo_of(self, v) -> np.ndarray:
        """The same triples' pseudo-residuals of another per-row quantity ``v``."""
        a, b = self.weights[:, 0], self.weights[:, 1]
        return (a * v[self.left_rows] + b * v[self.right_rows] - v[self.centre_rows]) \
            / np.sqrt(a * a + b * b + 1.0)

    def as_dict(self) -> dict:
        return {"sigma": self.sigma, "triples": self.triples, "method": self.method}

    def serial(self, r) -> "SerialNoise":
        """The noise read as AR(1): its lag-1 autocorrelation and marginal scale.

        Parameters
        ----------
        r : ndarray
            A per-row residual (measured minus a model) whose pseudo-residuals at
            lags 1 ... :data:`SERIAL_LAGS` give phi (second differences cancel the
            model's smooth misfit). [-]

        Returns
        -------
        SerialNoise
            phi 0 (white) without a noise estimate or without at least
            :data:`MIN_LAG_TRIPLES` triples at every lag (field surveys have none).

        Notes
        -----
        See the module docstring: the pseudo-residual variances V_k at lags
        k = 1 ... K are s^2 c_k(phi); log V_k - log c_k(phi) is fitted by a constant
        (log s^2) in least squares over phi in [0, PHI_MAX] (a grid of 0.001). Five
        lags read phi to about 0.015 and s to 2 % on 2400 rows at phi = 0.6
        (two lags: 0.08 and 10 %).
        """
        white = SerialNoise(self.sigma, 0.0, self.sigma)
        if not self.sigma or self.lags.size == 0:
            return white
        r = np.asarray(r, dtype=float)
        ks = np.arange(2, SERIAL_LAGS + 1)
        # the triples of each lag are contiguous (_lagged_triples): slices, no copies
        edges = np.searchsorted(self.lags, np.append(ks, SERIAL_LAGS + 1))
        if np.any(np.diff(edges) < MIN_LAG_TRIPLES):
            return white
        var, mean_c = [_robust_rms(self.pseudo_of(r)) ** 2], [_c_terms(self.weights)]
        for i0, i1 in zip(edges[:-1], edges[1:]):
            rows, w = self.lag_rows[i0:i1], self.lag_weights[i0:i1]
            a, b = w[:, 0], w[:, 1]
            e = (a * r[rows[:, 1]] + b * r[rows[:, 2]] - r[rows[:, 0]]) / np.sqrt(a * a + b * b + 1.0)
            var.append(_robust_rms(e) ** 2)
            mean_c.append(_c_terms(w))
        var = np.array(var)
        if not (np.all(var > 0.0) and np.all(np.isfinite(var))):
            return white
        phi = np.linspace(0.0, PHI_MAX, int(round(PHI_MAX * 1000)) + 1)[:, None]
        k = np.arange(1, SERIAL_LAGS + 1)[None, :]
        p1 = np.array([m[0] for m in mean_c])[None, :]
        p2 = np.array([m[1] for m in mean_c])[None, :]
        c = 1.0 - 2.0 * phi ** k * p1 + 2.0 * phi ** (2 * k) * p2
        dev = np.log(var)[None, :] - np.log(c)
        level = dev.mean(axis=1, keepdims=True)
        best = int(np.argmin(np.sum((dev - level) ** 2, axis=1)))
        if best == 0:
            return white
        return SerialNoise(self.sigma, float(phi[best, 0]), float(math.exp(0.5 * level[best, 0])))


@dataclass(frozen=True)
class SerialNoise:
    """The noise as AR(1) (:meth:`NoiseEstimate.serial`).

    Attributes
    ----------
    white : float or None
        The model-free scale of the pseudo-residuals (:attr:`NoiseEstimate.sigma`). [-]
    phi : float
        Lag-1 autocorrelation of the noise from row to row, in [0, PHI_MAX]. [-]
    marginal : float or None
        Standard deviation of the noise itself (s of the fit in :meth:`NoiseEstimate.serial`;
        ``white`` when phi is 0). [-]
    """

    white: float | None
    phi: float
    marginal: float | None

    def as_dict(self) -> dict:
        return {"phi": self.phi, "sigma_marginal": self.marginal}


def _c_terms(weights) -> tuple:
    """Means over triples of 1 / (a^2 + b^2 + 1) and a b / (a^2 + b^2 + 1): with them
    c_k(phi) = 1 - 2 phi^k m_1 + 2 phi^(2k) m_2 (module docstring)."""
    a, b = weights[:, 0], weights[:, 1]
    d = a * a + b * b + 1.0
    return float(np.mean(1.0 / d)), float(np.mean(a * b / d))


def _lagged_triples(pair, t) -> tuple:
    """Triples (j, j - k, j + k), k = 2 ... SERIAL_LAGS, whose 2k row pairs all qualify.

    ``pair[i]``: rows i and i + 1 have equal conditions and no application between them;
    ``t`` the row coordinate (cycle). Returns (rows (m, 3), weights a, b (m, 2), lags (m,)).
    """
    bad = np.concatenate([[0], np.cumsum(~pair)])  # bad pairs among the first i
    rows, weights, lags = [], [], []
    n = pair.size + 1
    for k in range(2, SERIAL_LAGS + 1):
        j = np.arange(k, n - k)
        j = j[bad[j + k] - bad[j - k] == 0]
        a = (t[j + k] - t[j]) / (t[j + k] - t[j - k])
        rows.append(np.column_stack([j, j - k, j + k]))
        weights.append(np.column_stack([a, 1.0 - a]))
        lags.append(np.full(j.size, k))
    return (np.concatenate(rows).astype(np.int64), np.concatenate(weights),
            np.concatenate(lags).astype(np.int64))


def ar1_window_factor(phi: float, n: int) -> float:
    """g(phi, n): the variance of the mean of n consecutive AR(1) values over sigma^2 / n.

    Parameters
    ----------
    phi : float
        Lag-1 autocorrelation, |phi| < 1. [-]
    n : int
        Number of values.

    Notes
    -----
    g = 1 + 2 sum_{k=1}^{n-1} (1 - k / n) phi^k (Box, Jenkins and Reinsel 2008, 2.1.5);
    1 for white noise, (1 + phi) / (1 - phi) for n much longer than 1 / (1 - phi).
    """
    if phi == 0.0 or n <= 1:
        return 1.0
    k = np.arange(1, n)
    return float(1.0 + 2.0 * np.sum((1.0 - k / n) * phi ** k))


MIN_TRIPLES = 30


def _weights(t, i):
    """GSJS weights a, b of the triples centred on positions ``i`` (neighbours i - 1, i + 1)."""
    t0, t1, t2 = t[i - 1], t[i], t[i + 1]
    a = (t2 - t1) / (t2 - t0)
    return np.column_stack([a, 1.0 - a])


def _pseudo(t, y, i):
    """GSJS pseudo-residuals of the triples centred on rows ``i`` (neighbours i - 1, i + 1)."""
    w = _weights(t, i)
    a, b = w[:, 0], w[:, 1]
    return (a * y[i - 1] + b * y[i + 1] - y[i]) / np.sqrt(a * a + b * b + 1.0)


def _robust_rms(e) -> float:
    s0 = 1.4826 * float(np.median(np.abs(e)))
    if s0 == 0.0:
        return 0.0
    inner = e[np.abs(e) <= _TRIM * s0]
    return float(math.sqrt(np.mean(inner ** 2) / _TRIM_VARIANCE))


def _applications_up_to(exp) -> np.ndarray:
    """Number of applications at or before each row's cycle (pass)."""
    d = exp.data
    idx = d[exp.index_name]
    if exp.applications is not None:
        at = np.sort(np.asarray(exp.applications[exp.index_name], dtype=float))
        return np.searchsorted(at, idx, side="right")
    if exp.kind == "field":
        first = np.concatenate([[True], np.diff(idx) != 0])
        per_row = (d["applied_mass"] > 0) & first
    else:
        per_row = d["applied_mass"] > 0
    return np.cumsum(per_row)


def noise_estimate(exp, y=None, use=None) -> NoiseEstimate:
    """Noise of the measured adhesion from neighbouring rows (see the module docstring).

    Parameters
    ----------
    exp : Experiment
        The log; its test conditions and applications decide which triples qualify.
    y : ndarray, optional
        The values (default ``exp.data["mu"]``). [-]
    use : ndarray of bool, optional
        Rows that may take part (default :attr:`Experiment.use`).
    """
    d = exp.data
    y = d["mu"] if y is None else y
    use = exp.use if use is None else use
    n = len(y)
    apps = _applications_up_to(exp)
    same = np.ones(n - 1, dtype=bool)
    for c in conditions_of(exp.kind):
        same &= d[c][1:] == d[c][:-1]
    ok_pair = same & use[1:] & use[:-1] & np.isfinite(y[1:]) & np.isfinite(y[:-1])
    families = []
    if exp.kind == "field":
        p = d["pass"]
        along = ok_pair & (p[1:] == p[:-1])
        i = np.nonzero(along[:-1] & along[1:])[0] + 1
        families.append(("positions within a pass", d["x"], i))
        # passes at one position: rows sorted by (x, pass)
        order = np.lexsort((p, d["x"]))
        xs, ps, ys = d["x"][order], p[order], y[order]
        cond = np.ones(n - 1, dtype=bool)
        for c in conditions_of(exp.kind):
            v = d[c][order]
            cond &= v[1:] == v[:-1]
        u = use[order]
        pair = (xs[1:] == xs[:-1]) & (ps[1:] == ps[:-1] + 1) & cond & u[1:] & u[:-1] \
            & (apps[order][1:] == apps[order][:-1]) & np.isfinite(ys[1:]) & np.isfinite(ys[:-1])
        j = np.nonzero(pair[:-1] & pair[1:])[0] + 1
        families.append(("passes at one position", (order, ps, ys), j))
    else:
        no_app = apps[1:] == apps[:-1]  # no application between the two rows
        pair = ok_pair & no_app
        i = np.nonzero(pair[:-1] & pair[1:])[0] + 1
        families.append(("cycles", d["cycle"], i))
        lagged = _lagged_triples(pair, np.asarray(d["cycle"], dtype=float))
    best = None
    for method, coord, i in families:
        if i.size < MIN_TRIPLES:
            continue
        if method == "passes at one position":
            order, ps, ys = coord
            e = _pseudo(ps, ys, i)
            rows, left, right, w = order[i], order[i - 1], order[i + 1], _weights(ps, i)
        else:
            e = _pseudo(coord, y, i)
            rows, left, right, w = i, i - 1, i + 1, _weights(coord, i)
        if best is None or i.size > best[1].size:
            best = (method, rows, e, left, right, w)
    if best is None:
        n_max = max((i.size for _, _, i in families), default=0)
        return NoiseEstimate(None, int(n_max), "too few neighbouring rows with equal conditions",
                             np.zeros(0, dtype=np.int64), np.zeros(0))
    method, rows, e, left, right, w = best
    extra = {}
    if method == "cycles":
        extra = {"lag_rows": lagged[0], "lag_weights": lagged[1], "lags": lagged[2]}
    return NoiseEstimate(_robust_rms(e), int(e.size), method, rows, e, left, right, w, **extra)


def spike_rows(noise: NoiseEstimate, n: int, r=None) -> np.ndarray:
    """Rows that are isolated spikes: their pseudo-residual beyond :data:`SPIKE_SCALES` noise
    scales and at least 1.5 times its neighbours' (a single outlier y_i + o gives e_i = 0.82 o
    and its neighbours 0.41 o). Boolean mask of ``n`` rows.

    With ``r`` (a residual, measured minus a model) the pseudo-residuals are those of ``r``
    on the same triples: where the signal itself bends sharply (friction recovering in the
    first metres behind the applicator) a model follows the bend and only a real spike is
    left. The noise scale stays the model-free one."""
    out = np.zeros(n, dtype=bool)
    if noise.sigma is None or noise.sigma == 0.0:
        return out
    e = np.abs(noise.pseudo if r is None else noise.pseudo_of(r))
    rows = noise.centre_rows
    big = e > SPIKE_SCALES * noise.sigma
    # neighbours in the triple list (the same family, adjacent centres)
    left = np.concatenate([[0.0], e[:-1]])
    right = np.concatenate([e[1:], [0.0]])
    adj_l = np.concatenate([[False], np.abs(np.diff(rows)) == 1])
    adj_r = np.concatenate([np.abs(np.diff(rows)) == 1, [False]])
    neigh = np.maximum(np.where(adj_l, left, 0.0), np.where(adj_r, right, 0.0))
    out[rows[big & (e >= 1.5 * neigh)]] = True
    return out


def _partition(coord, windows=None):
    """Sort order and window edges: about n/40 windows (5-50) of equal row count, equal
    coordinates kept in one window."""
    coord = np.asarray(coord, dtype=float)
    n = coord.size
    order = np.argsort(coord, kind="stable")
    c = coord[order]
    W = windows or int(np.clip(n // 40, 5, 50))
    edges = np.linspace(0, n, W + 1).astype(int)
    edges = np.unique(np.searchsorted(c, c[np.minimum(edges[:-1], n - 1)], side="left"))
    return order, c, np.append(edges, n)


def _z_crit(W, alpha):
    from scipy import stats

    return float(stats.norm.ppf(1.0 - alpha / (2.0 * W)))


def _mean_se(sigma: float, phi: float, n: int) -> float:
    """Standard error of the mean of n consecutive rows of AR(1) noise (white: sigma/sqrt n)."""
    return sigma * math.sqrt(ar1_window_factor(phi, n) / n)


def systematic_windows(coord, r, sigma, min_effect, *, windows=None, alpha=WINDOW_ALPHA,
                       label="cycle", phi=0.0) -> list:
    """Windows of rows where the residual is still systematic.

    The rows, in the order of ``coord``, are cut into windows of equal count
    (``windows``: n/40 clipped to 5-50). A window is systematic when its mean
    residual is both significant (|mean| / (sigma / sqrt(rows)) beyond the
    normal quantile 1 - alpha / (2 windows), Bonferroni: with the default
    alpha, one adequate log in a thousand shows a window by chance) and practically
    large (|mean| >= ``min_effect``). Adjacent windows of one sign merge.

    Parameters
    ----------
    coord : ndarray
        Cycle, pass or position of each row.
    r : ndarray
        Residual, measured minus model. [-]
    sigma : float
        Noise (its marginal standard deviation). [-]
    min_effect : float
        Smallest mean that matters. [-]
    phi : float, optional
        Lag-1 autocorrelation of the noise from row to row in ``coord``'s order
        (:meth:`NoiseEstimate.serial`): a window mean's standard error is then
        sigma sqrt(g(phi, rows) / rows) (:func:`ar1_window_factor`). [-]

    Returns
    -------
    list of dict
        ``{label: [from, to], "rows": n, "mean": m, "z": z}``.
    """
    ok = np.isfinite(r)
    coord, r = np.asarray(coord, dtype=float)[ok], r[ok]
    n = r.size
    if sigma is None or sigma <= 0 or n < 10:
        return []
    order, coord, edges = _partition(coord, windows)
    r = r[order]
    z_crit = _z_crit(edges.size - 1, alpha)
    flagged = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        m = float(np.mean(r[a:b]))
        z = abs(m) / _mean_se(sigma, phi, b - a)
        if z > z_crit and abs(m) >= min_effect:
            flagged.append([a, b, m])
    merged = []
    for a, b, m in flagged:
        if merged and merged[-1][1] == a and np.sign(merged[-1][2]) == np.sign(m):
            pa, _, _ = merged[-1]
            merged[-1] = [pa, b, float(np.mean(r[pa:b]))]
        else:
            merged.append([a, b, m])
    out = []
    for a, b, m in merged:
        z = abs(m) / _mean_se(sigma, phi, b - a)
        out.append({label: [float(coord[a]), float(coord[b - 1])], "rows": int(b - a),
                    "mean": m, "z": float(z)})
    return out


def worse_windows(coord, r_before, r_after, sigma, min_effect, *, alpha=WINDOW_ALPHA,
                  label="cycle", phi=0.0) -> list:
    """Windows where a model change made the residual systematically worse.

    On the partition of :func:`systematic_windows`: the new mean residual is
    significant and at least ``min_effect``, and larger in size than before by
    at least ``min_effect``; ``sigma`` and ``phi`` as there. A right cause removes misfit without spoiling a
    region that fitted before; a wrong one bought with the misfit elsewhere
    (a gain or a steep Polach curve standing in for product far down the track)
    does not.

    Returns
    -------
    list of dict
        ``{label: [from, to], "rows": n, "before": m0, "after": m1}``.
    """
    ok = np.isfinite(r_before) & np.isfinite(r_after)
    coord = np.asarray(coord, dtype=float)[ok]
    if sigma is None or sigma <= 0 or coord.size < 10:
        return []
    order, c, edges = _partition(coord)
    r0, r1 = r_before[ok][order], r_after[ok][order]
    z_crit = _z_crit(edges.size - 1, alpha)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        m0, m1 = float(np.mean(r0[a:b])), float(np.mean(r1[a:b]))
        z = abs(m1) / _mean_se(sigma, phi, b - a)
        if z > z_crit and abs(m1) >= min_effect and abs(m1) >= abs(m0) + min_effect:
            out.append({label: [float(c[a]), float(c[b - 1])], "rows": int(b - a),
                        "before": m0, "after": m1})
    return out


def reach(x, deficit, tolerance: float = REACH_TOLERANCE):
    """Where friction has returned to within ``tolerance`` of clean, for good.

    Parameters
    ----------
    x : ndarray
        Positions, increasing. [m]
    deficit : ndarray
        Clean friction minus friction at each position (averaged over passes). [-]
    tolerance : float
        How close counts as clean. [-]

    Returns
    -------
    float or None
        The first position from which every later deficit is within
        ``tolerance``; None if the last one is not (the product reaches
        beyond the survey). [m]

    Notes
    -----
    The two-sided rule of :func:`torcreep._reach.reach` (|deficit| <= tolerance:
    friction above clean also counts as off).
    """
    return shared_reach(x, deficit, -tolerance, tolerance, beyond="none")[0]


def first_return(x, deficit, tolerance: float = REACH_TOLERANCE):
    """The first position where friction is within ``tolerance`` of clean (it may come back).

    The field finding of issue 10 in one number: on tangent track a product
    that is "not detectable ~200 m past the unit" returns there, although it
    is detected again on a curve further on (:func:`detected_spans`).

    Parameters
    ----------
    x : ndarray
        Positions, increasing. [m]
    deficit : ndarray
        Clean friction minus friction at each position (averaged over passes). [-]
    tolerance : float
        How close counts as clean. [-]

    Returns
    -------
    float or None
        The first position whose deficit is within ``tolerance``; None if none is. [m]
    """
    ok = np.nonzero(np.abs(deficit) <= tolerance)[0]
    return float(x[ok[0]]) if ok.size else None


def detected_spans(x, deficit, tolerance: float = REACH_TOLERANCE, min_positions: int = 3) -> list:
    """Stretches of track where friction is further than ``tolerance`` from clean.

    Runs of at least ``min_positions`` consecutive positions beyond the
    tolerance (shorter ones, a single noisy mean, are left out first); the
    runs left that are separated by fewer than ``min_positions`` positions
    within it merge.

    Returns
    -------
    list of [from, to]
        Positions of each stretch's first and last point. [m]
    """
    over = np.abs(np.asarray(deficit, dtype=float)) > tolerance
    runs, i, n = [], 0, over.size
    while i < n:
        if over[i]:
            j = i
            while j + 1 < n and over[j + 1]:
                j += 1
            runs.append([i, j])
            i = j + 1
        else:
            i += 1
    merged = []
    for a, b in runs:
        if b - a + 1 < min_positions:
            continue
        if merged and a - merged[-1][1] - 1 < min_positions:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [[float(x[a]), float(x[b])] for a, b in merged]


def field_profiles(exp, y, series: dict, clean: dict, mu_clean: float) -> dict:
    """Pass-averaged profiles against position and the reach of each series.

    Parameters
    ----------
    exp : Experiment
        The survey.
    y : ndarray
        Measured adhesion (NaN where left out). [-]
    series : dict of ndarray
        Model predictions per row (``baseline``, ``extended``). [-]
    clean : dict of ndarray
        The same models without product (the clean curve at each row). [-]
    mu_clean : float
        Clean friction, to express the deficit in friction: Eq. 2 scales the
        adhesion by mu / mu_clean, so mu = mu_clean y / y_clean. [-]

    Returns
    -------
    dict
        ``x`` and, per series (``measured`` too), the mean adhesion and
        friction deficit at each position, the residual, and ``reach`` [m]
        (None: beyond the survey), ``first_return`` [m] (:func:`first_return`)
        and ``detected`` (:func:`detected_spans`, [m]).
    """
    x_all = exp.data["x"]
    use = exp.use & np.isfinite(y)
    xs, where = np.unique(x_all[use], return_inverse=True)
    count = np.bincount(where, minlength=xs.size).astype(float)

    def mean(v):
        return np.bincount(where, v[use], minlength=xs.size) / count

    ref = clean["extended"]
    out = {"x": xs.tolist(), "rows_per_position": count.astype(int).tolist(),
           "tolerance": REACH_TOLERANCE, "series": {}}
    named = {"measured": (y, ref), **{k: (v, clean[k]) for k, v in series.items()}}
    for name, (v, c) in named.items():
        with np.errstate(divide="ignore", invalid="ignore"):
            deficit = mu_clean * (1.0 - np.where(c > 0, v / c, 1.0))
        d = mean(deficit)
        out["series"][name] = {"adhesion": mean(v).tolist(), "friction_deficit": d.tolist(),
                               "reach": reach(xs, d), "first_return": first_return(xs, d),
                               "detected": detected_spans(xs, d)}
    for k, v in series.items():
        out["series"][k]["residual"] = mean(y - v).tolist()
    return out
