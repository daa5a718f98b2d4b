"""The fitting statistics the diagnosis and the calibration share (issue 22, point 4).

A base module: numpy only at import (scipy's F quantile is imported where it is
used), of torcreep only the base module ``defaults`` (for ``BIC_THRESHOLD``), so
every layer above may use it. What lives here is
the logic both fitting stacks had written twice: the information criteria and
the evidence threshold on them, a forward-difference Jacobian that steps inside
the bounds, the Gauss-Newton covariance from a Jacobian (a pseudo-inverse: a
direction the data cannot see gets an infinite variance, never a silent
number), correlations from a covariance, the lag-1 autocorrelation of a residual,
the profile-likelihood search for one side of an interval, and (issue 20 point 3)
what makes an interval cover the truth when the residual is not white noise: a
HAC (Newey-West) sandwich covariance on the residuals in time order, the
per-parameter widening it gives over the Gauss-Newton one, the widening for
model discrepancy (held-out over in-sample error) and the likelihood-ratio test
of a parameter at a bound (the 50:50 chi-bar-squared mixture).

Why not lmfit: both stacks fit through ``scipy.optimize.least_squares`` already
(lmfit's ``least_squares`` method is a wrapper over it), with robust losses and
``x_scale="jac"``; the calibration needs a Jacobian of its own where Eq. 7 makes
the objective a staircase (central steps over several treads) and an envelope of
a flat valley, which lmfit's covariance (from the optimiser's Jacobian) and
``conf_interval`` (a profile by brute force over a fixed grid) do not offer.
Moving onto lmfit would change both stacks' numbers and add a dependency for a
few dozen lines that are tested here.
"""

from __future__ import annotations

import math

import numpy as np

from torcreep.defaults import BIC_THRESHOLD  # the one threshold, re-exported here

__all__ = ["BIC_THRESHOLD", "aic", "bic", "forward_jacobian", "forward_difference",
           "gauss_newton_covariance", "correlation", "lag1_autocorrelation",
           "profile_t_target", "profile_side", "bartlett_bandwidth", "long_run_covariance",
           "hac_covariance", "hac_inflation", "discrepancy_inflation", "boundary_lr_pvalue",
           "systematic_inflation", "BOUNDARY_LEVEL", "one_blas_thread"]

#: Level of the likelihood-ratio test that lets a parameter be fixed at a bound: fixed only
#: when the chi-bar-squared p-value of freeing it is above 1 - BOUNDARY_LEVEL. [-]
BOUNDARY_LEVEL = 0.95


def one_blas_thread():
    """Context manager that limits BLAS to one thread while fitting (a no-op without
    threadpoolctl).

    least_squares works on tall, thin matrices (rows x a few parameters: its
    trust-region step takes an SVD of the Jacobian every iteration); OpenBLAS's
    threads cost more than they bring there. Measured on the 2-core target: one
    thread takes 7x less CPU for a 50 000-row diagnosis fit, and 25.5 -> 10.6 s of
    CPU for bench/bench_calibrate.py (the SVDs alone 11.6 s -> under 1 s), with the
    same numbers.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a core dependency, but never required
        import contextlib

        return contextlib.nullcontext()
    # threadpoolctl limits the BLAS libraries loaded when the limit is set: scipy's own
    # OpenBLAS (scipy.linalg, used by least_squares) is loaded first here, or it would come
    # in during the fit with its threads free (they spun 1.1 s of a 3.3 s diagnosis on an
    # idle 2-core machine; under load the spinning hides)
    import scipy.linalg  # noqa: F401

    return threadpool_limits(limits=1, user_api="blas")


def aic(rss: float, n: int, k: int) -> float:
    """Akaike's information criterion of a least-squares fit, n log(RSS / n) + 2 k.

    Parameters
    ----------
    rss : float
        Residual sum of squares (or chi-square). [-]
    n, k : int
        Rows and free parameters.
    """
    return n * math.log(max(rss, 1e-300) / n) + 2 * k


def bic(rss: float, n: int, k: int) -> float:
    """Schwarz's Bayesian information criterion, n log(RSS / n) + k log n.

    Notes
    -----
    Schwarz (1978); for Gaussian errors of unknown variance, up to a constant
    that cancels in every difference the diagnosis and the calibration take.
    """
    return n * math.log(max(rss, 1e-300) / n) + k * math.log(n)


def forward_difference(fun, x, i: int, h: float, hi, f0) -> np.ndarray:
    """One column of a forward-difference Jacobian, stepping back from the upper bound.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> ndarray``.
    x : ndarray
        The point.
    i : int
        The parameter.
    h : float
        The step (positive); taken as -h where x_i + h would pass ``hi[i]``.
    hi : ndarray
        Upper bounds.
    f0 : ndarray
        ``fun(x)``.
    """
    xp = np.array(x, dtype=float)
    xp[i] = x[i] + h if x[i] + h <= hi[i] else x[i] - h
    step = xp[i] - x[i]
    with np.errstate(all="ignore"):
        return (np.asarray(fun(xp)) - f0) / step


def forward_jacobian(fun, x, f0, steps, hi) -> np.ndarray:
    """Forward-difference Jacobian (:func:`forward_difference` per column); non-finite
    entries (a step into a region the model rejects) are set to 0."""
    J = np.empty((np.size(f0), len(x)))
    for i in range(len(x)):
        J[:, i] = forward_difference(fun, x, i, float(steps[i]), hi, f0)
    return np.where(np.isfinite(J), J, 0.0)


def gauss_newton_covariance(J, s2: float) -> np.ndarray:
    """Covariance s^2 (J^T J)^-1 of a least-squares estimate, by the pseudo-inverse.

    Singular values below 1e-12 of the largest are a direction the data cannot
    see: every parameter with a part in it gets NaN covariances and an infinite
    variance.

    Parameters
    ----------
    J : ndarray, shape (n, k)
        Jacobian of the residuals at the optimum.
    s2 : float
        Residual variance, RSS / (n - k). [-]

    Notes
    -----
    Bates and Watts (1988), eq. 2.21 (the linear approximation).
    """
    J = np.asarray(J, dtype=float)
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(divide="ignore"):
        inv = np.where(sv > sv[0] * 1e-12, 1.0 / sv ** 2, np.inf) if sv.size else sv
    finite = np.isfinite(inv)
    cov = (Vt[finite].T * inv[finite]) @ Vt[finite] * s2
    if not np.all(finite):
        null = Vt[~finite]
        bad = np.any(np.abs(null) > 1e-6, axis=0)
        cov[bad, :] = np.nan
        cov[:, bad] = np.nan
        cov[bad, bad] = np.inf
    return cov


def correlation(cov) -> np.ndarray:
    """Correlation matrix of a covariance: NaN where a variance is zero, infinite or NaN,
    1 on the diagonal."""
    cov = np.asarray(cov, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.sqrt(np.diag(cov))
        corr = cov / np.outer(d, d)
    corr = np.where(np.isfinite(corr), corr, np.nan)
    np.fill_diagonal(corr, 1.0)
    return corr


def lag1_autocorrelation(r) -> float:
    """Lag-1 autocorrelation of a residual (its finite values, in order, mean removed)."""
    r = np.asarray(r, dtype=float)
    r = r[np.isfinite(r)]
    if r.size < 2:
        return 0.0
    r = r - r.mean()
    den = float(np.sum(r * r))
    return float(np.sum(r[1:] * r[:-1]) / den) if den > 0 else 0.0


def profile_t_target(level: float, dof: int) -> float:
    """Where the profile t of one parameter ends a ``level`` interval: sqrt F(level; 1, dof).

    Notes
    -----
    Bates and Watts (1988), 6.1.
    """
    from scipy import stats

    return math.sqrt(float(stats.f.ppf(level, 1, max(dof, 1))))


def profile_side(tau, x_hat: float, step: float, bound: float, side: int, target: float,
                 iterations: int = 8) -> float:
    """One end of a profile-likelihood interval.

    Searches along ``side`` (-1, +1) from ``x_hat`` for the value where the
    profile t, ``|tau(t)|``, reaches ``target``, starting ``step`` away and
    rescaling the distance by target / tau (tau is nearly linear in the
    parameter), each move between a quarter and four times the last, never past
    ``bound``. A bound the profile does not cross closes the interval there.

    Parameters
    ----------
    tau : callable
        ``tau(t) -> float``, the profile t at parameter value t (the others refitted).
    x_hat, step, bound : float
        The estimate, the first distance (positive) and the bound on this side.
    side : int
        -1 or +1.
    target : float
        :func:`profile_t_target`.

    Returns
    -------
    float
        The end (the last value tried if the search does not settle).
    """
    step = min(step, abs(bound - x_hat)) if abs(bound - x_hat) > 0 else 0.0
    if step == 0.0:
        return float(bound)
    t = x_hat + side * step
    for _ in range(iterations):
        tau_t = abs(tau(t))
        if abs(tau_t - target) <= 0.01 * target:
            return float(t)
        if abs(t - bound) <= 1e-12 * max(1.0, abs(bound)) and tau_t < target:
            return float(bound)
        d = abs(t - x_hat)
        d_new = d * (target / tau_t if tau_t > 1e-9 else 4.0)
        d_new = min(max(d_new, 0.25 * d), 4.0 * d)
        t = x_hat + side * min(d_new, abs(bound - x_hat))
    return float(t)


# --- intervals that cover the truth (issue 20 point 3) --------------------------------------

def bartlett_bandwidth(g, groups=None) -> float:
    """Andrews' (1991) AR(1) plug-in bandwidth of the Bartlett kernel for score series ``g``.

    S = 1.1447 (alpha n)^(1/3), alpha = sum_a 4 rho_a^2 s_a^4 / ((1 - rho_a)^6 (1 + rho_a)^2)
    / sum_a s_a^4 / (1 - rho_a)^4 over the columns a of ``g`` (rho_a their lag-1
    autocorrelation within each group, s_a^2 their innovation variance), held below
    n / 4 and to at least 1.

    Parameters
    ----------
    g : ndarray, shape (n,) or (n, k)
        The series in time order. [-]
    groups : ndarray of int, shape (n,), optional
        Segment of each row (a log, a pass): no lag crosses a segment's end.

    Notes
    -----
    Andrews (1991), Econometrica 59, eq. 6.2 and 6.4 (Bartlett: q = 1).
    """
    g = np.asarray(g, dtype=float)
    g = g.reshape(g.shape[0], -1)
    n = g.shape[0]
    if n < 4:
        return 1.0
    same = np.ones(n - 1, dtype=bool) if groups is None else \
        np.asarray(groups)[1:] == np.asarray(groups)[:-1]
    num = den = 0.0
    for a in range(g.shape[1]):
        x = g[:, a] - g[:, a].mean()
        x0, x1 = x[:-1][same], x[1:][same]
        d = float(x0 @ x0)
        if d <= 0:
            continue
        rho = min(max(float(x0 @ x1) / d, -0.97), 0.97)
        s4 = (float(np.mean((x1 - rho * x0) ** 2))) ** 2
        num += 4 * rho ** 2 * s4 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s4 / (1 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    return float(min(max(1.1447 * (alpha * n) ** (1.0 / 3.0), 1.0), n / 4.0))


def long_run_covariance(g, bandwidth: float | None = None, groups=None) -> np.ndarray:
    """Newey-West estimate of the long-run covariance sum_t sum_s E[g_t g_s^T] of a series.

    Omega = Gamma_0 + sum_{l=1}^{L} w_l (Gamma_l + Gamma_l^T), w_l = 1 - l / (S + 1)
    (Bartlett), Gamma_l = sum_t g_t g_{t-l}^T over pairs within one group, L the
    largest lag with w_l > 0. Not divided by n: for the mean of an AR(1) series
    of n rows it tends to n s_e^2 / (1 - rho)^2.

    Parameters
    ----------
    g : ndarray, shape (n,) or (n, k)
        The series (scores J_t r_t of a least-squares fit, mean zero at its optimum),
        in time order. [-]
    bandwidth : float, optional
        S; default :func:`bartlett_bandwidth`.
    groups : ndarray of int, optional
        Segment of each row: lags do not cross segments (independent logs).

    Notes
    -----
    Newey and West (1987), Econometrica 55, eq. 2; positive semi-definite for any S.
    """
    g = np.asarray(g, dtype=float)
    g = g.reshape(g.shape[0], -1)
    n = g.shape[0]
    S = bartlett_bandwidth(g, groups) if bandwidth is None else float(bandwidth)
    omega = g.T @ g
    grp = None if groups is None else np.asarray(groups)
    for lag in range(1, min(int(math.ceil(S + 1.0)) - 1, n - 1) + 1):
        w = 1.0 - lag / (S + 1.0)
        if w <= 0:
            break
        a, b = g[lag:], g[:-lag]
        if grp is not None:
            keep = grp[lag:] == grp[:-lag]
            a, b = a[keep], b[keep]
        gam = a.T @ b
        omega += w * (gam + gam.T)
    return omega


def hac_covariance(J, r, bandwidth: float | None = None, groups=None) -> np.ndarray:
    """Heteroskedasticity and autocorrelation consistent (sandwich) covariance of a fit.

    (J^T J)^+ Omega (J^T J)^+ with Omega the :func:`long_run_covariance` of the scores
    J_t r_t: the Gauss-Newton covariance s^2 (J^T J)^-1 when the residuals are white
    and of one variance, wider when they are serially correlated (or carry a slow
    model discrepancy) along the rows. Rows must be in time order.

    Parameters
    ----------
    J : ndarray, shape (n, k)
        Jacobian of the residuals at the optimum.
    r : ndarray, shape (n,)
        Residuals at the optimum. [-]
    bandwidth, groups
        As :func:`long_run_covariance`.

    Notes
    -----
    White (1980); Newey and West (1987); for a nonlinear fit the linearisation of
    Bates and Watts (1988), 2.3.
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float)
    bread = np.linalg.pinv(J.T @ J)
    omega = long_run_covariance(J * r[:, None], bandwidth, groups)
    return bread @ omega @ bread


def hac_inflation(J, r, bandwidth: float | None = None, groups=None, dof: int | None = None
                  ) -> np.ndarray:
    """Per-parameter variance ratio of the HAC covariance over the Gauss-Newton one.

    diag(:func:`hac_covariance`) / diag(s^2 (J^T J)^-1), s^2 = r.r / dof (default
    n - k), never below 1 (a ratio under 1 is the estimator's noise at white
    residuals, not information); 1 where a variance is not finite or zero.
    Multiplying a profile interval's s^2 by it gives each parameter the width its
    serially correlated residual calls for.
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float)
    n, k = J.shape
    s2 = float(r @ r) / max(dof if dof is not None else n - k, 1)
    naive = np.diag(np.linalg.pinv(J.T @ J)) * s2
    hac = np.diag(hac_covariance(J, r, bandwidth, groups))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = hac / naive
    return np.where(np.isfinite(ratio) & (naive > 0), np.maximum(ratio, 1.0), 1.0)


def systematic_inflation(J, r, delta, dof: int | None = None) -> np.ndarray:
    """Per-parameter variance factor 1 + (shift / SE)^2 of a known model uncertainty.

    ``delta`` is how the prediction moves (every row) when an input of the model that
    is known only to within its standard uncertainty (Kalker's table read differently,
    say) moves by that uncertainty. Data made under that other reading move the
    estimate by the least-squares shift J^+ delta (linearised: Bates and Watts 1988,
    2.3), which no residual shows (the fit absorbs it); its square is added to each
    parameter's Gauss-Newton variance s^2 (J^T J)^-1, s^2 = r.r / dof (default n - k),
    as a type B uncertainty (GUM, JCGM 100:2008, 4.3). 1 where a variance is not
    finite or zero.
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float)
    n, k = J.shape
    s2 = float(r @ r) / max(dof if dof is not None else n - k, 1)
    naive = np.diag(np.linalg.pinv(J.T @ J)) * s2
    shift = np.linalg.lstsq(J, np.asarray(delta, dtype=float), rcond=None)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        f = 1.0 + shift ** 2 / naive
    return np.where(np.isfinite(f) & (naive > 0), f, 1.0)


def discrepancy_inflation(heldout_rmse: float, insample_rmse: float) -> float:
    """Variance factor for model discrepancy: (held-out RMSE / in-sample RMSE)^2, at least 1.

    A model that fits its own rows better than rows it has not seen carries an
    error the residual variance alone does not show; the ratio of the two mean
    squares (rotating folds) widens the intervals by it. 1 when either is not
    finite or positive.
    """
    if not (np.isfinite(heldout_rmse) and np.isfinite(insample_rmse) and insample_rmse > 0):
        return 1.0
    return max((heldout_rmse / insample_rmse) ** 2, 1.0)


def boundary_lr_pvalue(rss_restricted: float, rss_free: float, s2: float) -> float:
    """p-value of a likelihood-ratio test of one parameter fixed at a bound.

    LR = (RSS_restricted - RSS_free) / s^2; on the boundary of the parameter space
    it follows the 50:50 mixture of chi-square(0) and chi-square(1) (chi-bar-squared),
    so p = P(chi2_1 > LR) / 2 = erfc(sqrt(LR / 2)) / 2, and 1 for LR <= 0.

    Parameters
    ----------
    rss_restricted, rss_free : float
        Residual sums of squares with the parameter at its bound and free. [-]
    s2 : float
        Residual variance of the free fit (widened for serial correlation where known). [-]

    Notes
    -----
    Self and Liang (1987), JASA 82, case 1: one parameter on the boundary.
    """
    if not s2 > 0:
        return 1.0
    lr = (rss_restricted - rss_free) / s2
    if lr <= 0:
        return 1.0
    return 0.5 * math.erfc(math.sqrt(lr / 2.0))
