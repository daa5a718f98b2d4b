"""Diagnosis of measured data: what the simulation gets wrong, why, how much an extension gains,
and whether the final model explains the data at all.

The baseline model simulates the experiment; each candidate extension (a
named, physically argued model change with one or two parameters) is fitted
on every row (``scipy.optimize.least_squares`` from a near start, a far
start and the best point of a coarse grid, keeping the best) and scored by
rotating folds: the rows, in cycle or pass order, are cut into
:data:`FOLDS` contiguous blocks and each block is held out once, predicted
from a refit on the others (one Gauss-Newton step from the all-rows optimum).

A candidate is accepted when, all at once (:class:`DiagnoseOptions`):

- it lowers the Bayesian information criterion by more than
  ``bic_threshold`` (10: Kass and Raftery 1995, "very strong" evidence);
- it lowers the held-out (rotating-fold) RMSE;
- it removes at least ``min_share`` (20 %) of the misfit above the noise,
  (MSE_before - MSE_after) / (MSE_before - noise^2), on held-out rows;
- its effect on the predicted adhesion, the RMS change over the rows, is at
  least ``min_effect`` (0.002);
- no parameter is at a bound, and no window of rows that fitted before is
  made systematically worse;
- a covariate's slope also pays its way (the same BIC and effect tests)
  against the same form's level alone.

Where an applications file gives the weighing uncertainty, an accepted
``applied_mass_scale`` within twice that uncertainty of 1 is noted as one
the weighing alone can explain, and its interval is widened by it.

Accepted extensions are added one at a time while each still pays its way;
every round refits the extensions accepted before together with the new
candidate. The noise comes from the data alone
(:func:`torcreep.diagnosis.adequacy.noise_estimate`); the verdict is
``adequate`` when the final held-out RMSE is within ``adequacy_ratio``
(1.2) times the noise and no window of rows keeps a systematic residual,
else ``unexplained``. The cause is ``none`` only when the baseline itself is
adequate, ``unexplained`` whenever the final model is not.

Intervals: profile likelihood (Bates and Watts 1988, 6.1: the profile t of
each parameter, the others refitted, against the F(1, n - k) quantile),
widened for positive lag-1 autocorrelation of the residual by
(1 + rho) / (1 - rho) in variance, and for ``applied_mass_scale`` by the
weighing uncertainty.

Candidates (``twin-disc`` and ``full-scale`` repeated-contact rigs):

- ``clean_friction_drift``: mu_clean rises with accumulated cycles (wear
  debris), mu_clean + d (1 - exp(-N / N_d)).
- ``measurement_gain``: measured adhesion = gain x true + offset (force
  calibration, the report's scaling of measured adhesion by 22-29 %).
- ``applied_mass_scale``: the mass in the contact is s x the weighed mass
  (the report's unexplained factor of five).
- ``falling_friction``: Polach's A, B (friction falling with slip velocity);
  tried only where the slip velocity reaches 0.05 m/s.
- ``consumption_nonlinearity``: f_p = (p_m / 1178 MPa)^a_p and
  f_c = (c / 0.01)^a_c instead of the linear Eq. 5 and 6.
- ``covariate:<column>``: a covariate acting on mu_clean,
  mu_clean (1 + level + beta (z - z0)), or on consumption,
  x exp(level + beta (z - z0)), z0 the column's median, bounds scaled to
  the column's spread.
- generic fallback ``covariate:<column>`` (form ``smooth``): where no named
  extension is accepted but the residual follows one column, a cubic
  B-spline correction in that column, so the user learns where to look.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from torcreep.diagnosis._clean import LongitudinalCleanCurve
from torcreep.diagnosis.adequacy import (
    conditions_of,
    field_profiles,
    noise_estimate,
    spike_rows,
    systematic_windows,
    worse_windows,
)
from torcreep.diagnosis.candidates import (
    CANDIDATES,
    CandidateSpec,
    Knobs,
    covariate_candidates,
    covariate_term,
    knobs_from_fits,
    level_candidates,
    measured_from_true,
    named_candidates,
    position_candidates,
)
from torcreep.diagnosis.field import FieldPredictor
from torcreep.diagnosis.measured import Experiment
from torcreep.diagnosis.options import (  # re-exported
    ADEQUACY_RATIO,
    BIC_THRESHOLD,
    FLAG_SCALES,
    FOLDS,
    LOSSES,
    MIN_EFFECT,
    MIN_SHARE,
    PARALLEL_ROWS,
    ROBUST_SCALES,
    SLIP_VELOCITY_IDENTIFIABLE,
    DiagnoseOptions,
)
from torcreep.errors import TorcreepInputError
from torcreep.fitting import (
    bic,
    correlation,
    discrepancy_inflation,
    forward_jacobian,
    gauss_newton_covariance,
    hac_inflation,
    one_blas_thread,
    profile_side,
    profile_t_target,
    systematic_inflation,
)
from torcreep.physics.contact import line_contact_half_width, line_contact_load, mean_contact_pressure
from torcreep.physics.creep import WheelRailGeometry
from torcreep.physics.polach import PolachParameters
from torcreep.physics.tor import (
    ConsumptionLaw,
    capped_mass,
    clean_friction_drift,
    tor_friction_coefficient,
)
from torcreep.products.catalogue import Product, get_product
from torcreep.sim.twindisc import mass_history

__all__ = ["BIC_THRESHOLD", "MIN_SHARE", "MIN_EFFECT", "ADEQUACY_RATIO", "FOLDS", "LOSSES",
           "CandidateSpec", "CANDIDATES", "DiagnoseOptions", "RepeatedContactPredictor",
           "predictor_for", "FitResult", "Diagnosis", "diagnose", "block_split",
           "rotating_folds", "fold_coverage", "fit_extensions", "profile_intervals"]


class RepeatedContactPredictor:
    """Predicts the measured adhesion of a twin-disc or full-scale rig log.

    The log may skip cycles: the model runs every cycle from the first to the
    last, holding each row's conditions until the next row, with each row's
    applied mass added before its cycle (or, from an applications file, each
    event's mass before its own cycle). ``product`` overrides the meta
    file's catalogue entry (a product being calibrated is in no catalogue yet).
    """

    def __init__(self, exp: Experiment, product: Product | None = None):
        m = exp.meta
        self.exp = exp
        self.product = product if product is not None else get_product(m["product"],
                                                                       m["catalogue"] or None)
        d = exp.data
        cyc = d["cycle"].astype(np.int64)
        self.c0 = int(cyc[0])
        grid = np.arange(self.c0, int(cyc[-1]) + 1)
        self.n_grid = grid.size
        hold = np.searchsorted(cyc, grid, side="right") - 1
        self.obs = cyc - self.c0
        self.weighed = np.zeros(self.n_grid)
        if exp.applications is not None:
            at = np.asarray(exp.applications["cycle"], dtype=np.int64) - self.c0
            np.add.at(self.weighed, at, exp.applications["mass"])
        else:
            self.weighed[self.obs] = d["applied_mass"]
        self.cx_grid = d["creepage"][hold]
        self.cx = d["creepage"]
        self.v = d["speed"]
        self.N = cyc - self.c0 + 1.0  # accumulated cycles at each row
        if exp.kind == "twin-disc":
            disc = dict(disc_radius_1=m["disc_radius"], disc_radius_2=m["disc_radius"],
                        E=m["E"], nu=m["nu"])
            p0 = d["p0"]
            self.a = line_contact_half_width(p0, **disc)
            self.Q = line_contact_load(p0, m["disc_width"], **disc)
            self.b = np.full(len(p0), 2.0 * m["disc_width"] / math.pi)
            self.p_mean = 0.25 * math.pi * p0
            self.rig_factor = float(m["rig_factor"])
        else:
            geom = WheelRailGeometry(m["wheel_radius"], m["rail_profile_radius"], math.inf,
                                     m["E"], m["nu"])
            self.Q = d["Q"]
            self.a, self.b = geom.semi_axes(self.Q)
            self.p_mean = mean_contact_pressure(self.Q, self.a, self.b)
            self.rig_factor = 1.0  # the report's factor is for the twin-disc only (R14)
        self.p_grid = self.p_mean[hold]
        self.cov_grid = {c: d[c][hold] for c in exp.covariates}
        self.cov_rows = {c: d[c] for c in exp.covariates}
        self.polach = PolachParameters.from_settings(m)
        self.max_slip_velocity = float(np.max(np.abs(self.v * self.cx)))
        self.clean_curve = LongitudinalCleanCurve(self.Q, self.v, self.cx, self.a, self.b,
                                                  m["E"], m["nu"])
        self._clean_cache: dict = {}
        self._mass_cache: dict = {}
        self._true_cache: dict = {}
        self._params_of = None  # (product, its parameters in the mass key)
        self._parent = None  # a predictor of some rows only: the one of every row
        self._rows = None
        # Eq. 5 and 6 are taken on each distinct pressure and creepage of the cycle grid
        # (a rig log holds a few test conditions): the same values, for a fraction of the
        # powers, and cached by the law (a fit of a mass knob keeps kp, kc)
        self._levels = tuple(_distinct(x) for x in (self.p_grid, self.cx_grid))
        self._factor_cache: dict = {}

    def subset(self, rows) -> RepeatedContactPredictor:
        """A predictor of the rows ``rows`` only (row indices), for fits on a thinned log.

        The product's mass history still runs over every cycle (it is the same one:
        taken from this predictor, and its cache); the per-row work (the clean curve,
        Eq. 8, the measurement) is done on those rows only.
        """
        rows = np.asarray(rows, dtype=np.int64)
        sub = copy.copy(self)
        for name in ("obs", "cx", "v", "N", "Q", "a", "b", "p_mean"):
            setattr(sub, name, getattr(self, name)[rows])
        sub.cov_rows = {c: x[rows] for c, x in self.cov_rows.items()}
        sub.clean_curve = self.clean_curve.subset(rows)
        sub._clean_cache, sub._mass_cache, sub._true_cache = {}, {}, {}
        sub._parent, sub._rows = self, rows
        return sub

    def _capped_mass(self, knobs: Knobs) -> np.ndarray:
        """Capped product mass in the contact at each row (Eq. 10, 4); cached by its knobs
        and the product's parameters that enter Eq. 10 and 4 (a calibration changes the
        product between predictions; mu_TOR and km enter Eq. 8 only)."""
        key = self._mass_key(knobs)
        m_c = self._mass_cache.get(key)
        if m_c is None and self._parent is not None:
            m_c = self._parent._capped_mass(knobs)[self._rows]
            _remember(self._mass_cache, key, m_c, MASS_CACHE_SIZE)
        elif m_c is None:
            p = self.product
            applied = self.weighed * self.rig_factor * knobs.mass_scale
            f_p, f_c = self._factors(ConsumptionLaw.of(p, knobs.consumption_exponents))
            for entry in knobs.cov_consumption:
                f_c = f_c * np.exp(covariate_term(entry, self.cov_grid))
            mass, _ = mass_history(p, applied, f_p, f_c)
            m_c = capped_mass(mass[self.obs], p.kx)
            _remember(self._mass_cache, key, m_c, MASS_CACHE_SIZE)
        return m_c

    def _mass_key(self, knobs: Knobs) -> tuple:
        """What the contact mass depends on: the product's parameters but mu_TOR and km, and
        the mass and consumption knobs."""
        known = self._params_of
        if known is None or known[0] is not self.product:  # a calibration sets another
            known = self._params_of = (self.product,
                                       self.product.params._replace(mu_TOR=0.0, km=0.0))
        return (known[1], knobs.mass_scale, knobs.exp_pressure, knobs.exp_creepage,
                knobs.cov_consumption)

    def _factors(self, law: ConsumptionLaw) -> tuple:
        """(f_p, f_c) of Eq. 5 and 6 (or the power law) at every cycle of the grid."""
        out = self._factor_cache.get(law)
        if out is None:
            (p_lv, p_at), (c_lv, c_at) = self._levels
            f_p, f_c = law.factors(p_lv, c_lv, 0.0)
            out = (_spread(f_p, p_lv, p_at), _spread(f_c, c_lv, c_at))
            _remember(self._factor_cache, law, out, CACHE_SIZE)
        return out

    def predict(self, knobs: Knobs | dict | None = None) -> np.ndarray:
        """Measured adhesion at every row for a set of extension knobs (:class:`Knobs`)."""
        knobs = Knobs.of(knobs)
        p, pol = self.product, self.polach
        m_c = self._capped_mass(knobs)
        polach = knobs.polach(pol)
        # the clean friction and curve do not depend on the product mass: cached (never
        # changed in place) by what they depend on
        key = (knobs.drift, knobs.drift_cycles, knobs.cov_mu_clean, pol.mu0, polach.kA,
               polach.kS, polach.A, polach.B, p.mu_TOR)
        hit = self._clean_cache.get(key)
        if hit is None:
            mu_clean = np.full(len(self.obs), pol.mu0)
            if knobs.drift is not None:
                mu_clean = clean_friction_drift(mu_clean, self.N, knobs.drift,
                                                knobs.drift_cycles)
            for entry in knobs.cov_mu_clean:
                mu_clean = mu_clean * (1.0 + covariate_term(entry, self.cov_rows))
            mu_clean = np.clip(mu_clean, p.mu_TOR + 1e-6, 2.0)
            hit = (mu_clean, self.clean_curve.adhesion(mu_clean, polach))
            _remember(self._clean_cache, key, hit, CACHE_SIZE)
        mu_clean, adh_clean = hit
        # the true adhesion, cached by the mass and clean friction it is made of: a fit of
        # the measurement alone (gain, offset, the smooth fallback) changes nothing above
        true_key = (self._mass_key(knobs), key, p.km)
        true = self._true_cache.get(true_key)
        if true is None:
            mu = tor_friction_coefficient(m_c, mu_clean, p.mu_TOR, p.km)
            true = np.multiply(adh_clean, mu, out=mu)  # adh_clean mu / mu_clean, in place
            true /= mu_clean
            _remember(self._true_cache, true_key, true, CACHE_SIZE // 4)
        out = measured_from_true(true, knobs, self.cov_rows)
        return out.copy() if out is true else out  # the cached array is never handed out


#: Entries of a predictor's clean-friction and Eq. 5/6 caches (the oldest dropped first):
#: a fit reuses what it computed a few predictions before (a Jacobian's columns, the folds
#: of one optimum). 256 held some 200 MB of 50 000-row arrays in bench/bench_diagnose.py,
#: whose fresh pages cost a tenth of a second of system CPU. [-]
CACHE_SIZE = 32
#: Entries of the contact-mass cache: the grid and the starts of a mass candidate come
#: back in every round (32 would compute a quarter more mass histories). [-]
MASS_CACHE_SIZE = 256


def _remember(cache: dict, key, value, size: int) -> None:
    """Put ``value`` in ``cache``, dropping its oldest entries beyond ``size``."""
    cache[key] = value
    while len(cache) > size:
        del cache[next(iter(cache))]


def _distinct(x):
    """(distinct values, index of each element) of ``x`` when it has few distinct values
    (at most a quarter of its size), else (x, None)."""
    levels, where = np.unique(x, return_inverse=True)
    return (levels, where) if levels.size <= x.size // 4 else (x, None)


def _spread(f, levels, where):
    """An elementwise function's values on the distinct levels, back at every element."""
    f = np.broadcast_to(np.asarray(f, dtype=float), levels.shape)
    return f if where is None else f[where]


def predictor_for(exp: Experiment):
    """The predictor for the experiment's data kind (rig logs or field surveys)."""
    return FieldPredictor(exp) if exp.kind == "field" else RepeatedContactPredictor(exp)


def block_split(n: int, blocks: int = 10, held_out=(2, 5, 8)) -> np.ndarray:
    """Boolean mask of held-out rows: contiguous blocks, never random rows.

    The rows (in cycle or pass order) are cut into ``blocks`` equal blocks;
    blocks ``held_out`` (0-based; default the 3rd, 6th and 9th, 30 %) are held out.
    The diagnosis itself uses :func:`rotating_folds`.
    """
    edges = np.linspace(0, n, blocks + 1).astype(int)
    mask = np.zeros(n, dtype=bool)
    for b in held_out:
        mask[edges[b]:edges[b + 1]] = True
    return mask


def rotating_folds(exp: Experiment, folds: int = FOLDS) -> np.ndarray:
    """Fold of each row: contiguous blocks of the used rows, each held out once.

    Rig logs are cut by rows in cycle order; field surveys by passes, so a
    pass is never split. Rows left out of the fit get -1.

    Returns
    -------
    ndarray of int
        0 .. folds - 1, or -1.
    """
    use = exp.use
    out = np.full(len(exp), -1, dtype=np.int64)
    idx = np.nonzero(use)[0]
    if exp.kind == "field":
        passes = exp.data["pass"][idx]
        distinct, where = np.unique(passes, return_inverse=True)
        k = min(folds, distinct.size)
        out[idx] = (np.arange(distinct.size) * k // distinct.size)[where]
    else:
        k = min(folds, idx.size)
        out[idx] = np.arange(idx.size) * k // idx.size
    return out


def fold_coverage(exp: Experiment, folds: np.ndarray) -> list:
    """Held-out conditions that no training row of their fold covers.

    For each fold and test condition (creepage, p0 or Q, speed): with a few
    distinct levels (<= 12), every held-out level must occur in training;
    otherwise every held-out value must lie within the training range.

    Returns
    -------
    list of dict
        ``{"fold": k, "condition": name, "rows": n, "values": [...], "message": ...}``,
        empty when every fold's held-out conditions are covered.
    """
    out = []
    d = exp.data
    idx_name = exp.index_name
    for c in conditions_of(exp.kind):
        v = d[c]
        levels = np.unique(v[folds >= 0])
        discrete = levels.size <= 12
        for k in range(int(folds.max()) + 1):
            held, train = folds == k, (folds >= 0) & (folds != k)
            if not held.any() or not train.any():
                continue
            vh, vt = v[held], v[train]
            if discrete:
                missing = np.setdiff1d(np.unique(vh), np.unique(vt))
                bad = np.isin(vh, missing)
                values = missing.tolist()
            else:
                bad = (vh < vt.min()) | (vh > vt.max())
                values = [float(vh[bad].min()), float(vh[bad].max())] if bad.any() else []
            if bad.any():
                span = d[idx_name][held]
                out.append({"fold": k, "condition": c, "rows": int(bad.sum()), "values": values,
                            "message": f"fold {k + 1} ({idx_name}s {span.min():g}-{span.max():g}): "
                                       f"{c} {', '.join(f'{x:g}' for x in values)} "
                                       f"({int(bad.sum())} rows) "
                                       + ("occurs in no training row" if discrete else
                                          "lies outside the training range")
                                       + ": its prediction is an extrapolation"})
    return out


@dataclass
class FitResult:
    """One fitted candidate (on top of the extensions accepted before it)."""

    name: str
    form: str
    description: str
    params: dict  # name: (value, standard error)
    bic: float
    delta_bic: float
    train_rmse: float
    heldout_rmse: float
    success: bool
    message: str
    flags: dict = field(default_factory=dict)  # at_bound, starts_agree
    spec: CandidateSpec | None = None
    values: tuple = ()
    round: int = 1  # 1: on the baseline; 2: on the first accepted extension; ...
    joint: list = field(default_factory=list)  # earlier extensions refitted with this one
    effect: float = math.nan  # RMS change of the predicted adhesion against the model before
    share: float = math.nan  # share of the misfit above noise removed (held-out)
    verdict: str = ""  # "accepted", "passes", "rejected", "reference"
    reasons: list = field(default_factory=list)  # why rejected
    intervals: dict = field(default_factory=dict)  # name: (low, high) at the stated level
    prediction: np.ndarray | None = field(default=None, repr=False)
    cv_prediction: np.ndarray | None = field(default=None, repr=False)
    x_all: tuple = ()  # every parameter of the chain (accepted ones first)
    cov: np.ndarray | None = field(default=None, repr=False)  # of x_all (Gauss-Newton)
    explained: float = math.nan  # share of the joint model's explained residual it carries
    drop_delta_bic: float = math.nan  # BIC of the joint model minus the model without it

    def as_dict(self) -> dict:
        out = {"name": self.name, "form": self.form, "round": self.round,
               "description": self.description,
               "delta_bic": self.delta_bic, "bic": self.bic, "train_rmse": self.train_rmse,
               "heldout_rmse": self.heldout_rmse, "effect": self.effect, "share": self.share,
               "verdict": self.verdict, "reasons": list(self.reasons),
               "fit_succeeded": self.success,
               "message": self.message, "flags": self.flags,
               "params": {k: {"value": v, "stderr": e} for k, (v, e) in self.params.items()}}
        for k, (lo, hi) in self.intervals.items():
            out["params"][k]["interval"] = [lo, hi]
        return out


_bic = bic  # the shared fitting stack (torcreep.fitting)


def _rho(z, loss):
    """least_squares' loss rho(z) of z = (r / f_scale)^2 and its derivative."""
    if loss == "linear":
        return z, np.ones_like(z)
    if loss == "soft_l1":
        t = np.sqrt(1.0 + z)
        return 2.0 * (t - 1.0), 1.0 / t
    # huber
    big = z > 1.0
    sz = np.sqrt(np.where(big, z, 1.0))
    return np.where(big, 2.0 * sz - 1.0, z), np.where(big, 1.0 / sz, 1.0)


@dataclass
class _Problem:
    """What every fit of one diagnosis shares."""

    pred: object
    y: np.ndarray
    use: np.ndarray  # rows in the fit
    score: np.ndarray  # rows in RMSE-type scores (used, not isolated spikes)
    folds: np.ndarray
    loss: str = "linear"
    f_scale: float = 1.0
    max_starts: int = 3  # local fits per candidate (large logs: the two lowest-cost starts)
    thin: tuple | None = None  # (predictor of some rows, their indices): see thinned_rows


    def used_rows(self) -> np.ndarray:
        """Indices of the rows in the fit."""
        if getattr(self, "_used", None) is None:
            self._used = np.nonzero(self.use)[0]
        return self._used

    def fold_rows(self) -> list:
        """Per fold: (indices of its rows, positions of its used rows in :meth:`used_rows`)."""
        if getattr(self, "_fold_rows", None) is None:
            u = self.used_rows()
            self._fold_rows = [(np.nonzero(self.folds == k)[0],
                                np.nonzero(self.folds[u] == k)[0])
                               for k in range(int(self.folds.max()) + 1)]
        return self._fold_rows

    def cost(self, r) -> float:
        """Twice least_squares' cost: the RSS for the linear loss. [-]"""
        if self.loss == "linear":
            return float(np.sum(r ** 2))
        rho, _ = _rho((r / self.f_scale) ** 2, self.loss)
        return float(self.f_scale ** 2 * np.sum(rho))


#: Logs with at least this many rows in the fit search each candidate's starts, and fit
#: from them, on a thinned subset of the rows (:func:`thinned_rows`), then polish the
#: best on every row: the same optimum, for a fraction of the per-row work. [-]
THIN_FROM = PARALLEL_ROWS
#: Rows of the thinned subset. [-]
THIN_ROWS = 5000
#: least_squares' ftol and xtol of the fits on the thinned subset (the polish on every row
#: takes its default, 1e-8): the optimum of a subset is only near that of every row.
#: Measured on six 24 000-row cases against fits on every row (one to two causes): the
#: same verdicts, values within 5e-5 and interval ends within 1e-4 standard errors, at
#: 1e-4, 1e-3 and 1e-2 alike; 1e-2 takes 8 % fewer predictions than 1e-4 on
#: bench/bench_diagnose.py (1456 against 1579). [-]
THIN_TOL = 1e-2


def thinned_rows(pred, use, rows: int = THIN_ROWS, seed: int = 0, min_rows: int = THIN_FROM):
    """A predictor of about ``rows`` of the rows in the fit, for the start search of a long log.

    The used rows, in order, are cut into runs of ``len // rows`` consecutive
    rows and one row is drawn (seeded) from each run: every part of the log is
    there, and no regular schedule of the conditions is aliased by a fixed
    stride. None when fewer than ``min_rows`` rows are used (or fewer than
    twice ``rows``), or the predictor cannot predict a subset (field surveys).

    Returns
    -------
    (predictor, ndarray of int) or None
        ``pred.subset(idx)`` and the row indices ``idx``.
    """
    idx = np.nonzero(use)[0]
    step = idx.size // rows
    if idx.size < min_rows or step < 2 or not hasattr(pred, "subset"):
        return None
    runs = idx.size // step
    pick = np.arange(runs) * step + np.random.default_rng(seed).integers(0, step, runs)
    return pred.subset(idx[pick]), idx[pick]


def _split(chain, x):
    out, i = [], 0
    for s, _ in chain:
        k = len(s.params)
        out.append((s, tuple(float(v) for v in x[i:i + k])))
        i += k
    return out


def _fit(pred, y, train, held, accepted, spec: CandidateSpec, base_bic: float, *,
         problem: _Problem | None = None, base_pred=None, start=None) -> FitResult:
    """Fit ``spec`` together with the accepted extensions (all refitted jointly).

    Fitted on the rows ``train``; the held-out RMSE is on ``held`` rows, or,
    where ``problem`` has folds and ``held`` is empty, by rotating folds.
    ``start``: the one start of ``spec``'s parameters (a refit of a joint model
    from its optimum), instead of the near, far and grid starts.
    """
    chain = list(accepted) + [(spec, None)]
    sizes = [len(s.params) for s, _ in chain]
    n_tr = int(train.sum())
    k_total = sum(sizes)
    lo_b = np.concatenate([np.array(s.lower, dtype=float) for s, _ in chain])
    hi_b = np.concatenate([np.array(s.upper, dtype=float) for s, _ in chain])
    prior = np.concatenate([np.array(v, dtype=float) for _, v in accepted]) if accepted \
        else np.zeros(0)
    loss = problem.loss if problem is not None else "linear"
    f_scale = problem.f_scale if problem is not None else 1.0
    y_tr = y[train]

    def residual_of(predict, y_rows, rows=None):
        def resid(x):
            with np.errstate(all="ignore"):
                p = predict(knobs_from_fits(_split(chain, x)))
                r = (p if rows is None else p[rows]) - y_rows
            return np.where(np.isfinite(r), r, 1e3)
        return resid

    resid = residual_of(pred.predict, y_tr, train)
    # a long log: the starts are searched and fitted on a thinned subset of its rows, and
    # the best of them is polished on every row (thinned_rows)
    thin = problem.thin if problem is not None and train is problem.use else None
    resid_s = resid if thin is None else residual_of(thin[0].predict, y[thin[1]])

    def local(x0, fun, tol=1e-8):
        x0 = np.clip(x0, lo_b + 1e-12, hi_b - 1e-12)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return least_squares(fun, x0, bounds=(lo_b, hi_b), x_scale="jac", method="trf",
                                 loss=loss, f_scale=f_scale, max_nfev=400, ftol=tol, xtol=tol)

    def good(r):
        return r.success and np.all(np.isfinite(r.x)) and np.isfinite(r.cost)

    runs, starts = [], {}
    max_starts = problem.max_starts if problem is not None else 3
    try:
        if start is not None:
            labelled = [("given", start)]
        else:
            grid = _grid_start(lambda xn: resid_s(np.concatenate([prior, xn])), spec)
            labelled = [(lb, st) for lb, st in (("near", spec.near), ("far", spec.far),
                                                ("grid", grid)) if st is not None]
        if len(labelled) > max_starts:  # the starts with the lowest cost
            def start_cost(st):
                x0 = np.clip(np.concatenate([prior, np.array(st, dtype=float)]), lo_b, hi_b)
                return float(np.sum(resid_s(x0) ** 2))

            labelled = sorted(labelled, key=lambda ls: start_cost(ls[1]))[:max_starts]
        for label, start in labelled:
            r = local(np.concatenate([prior, np.array(start, dtype=float)]), resid_s,
                      THIN_TOL if thin is not None else 1e-8)
            starts[label] = r
            runs.append(r)
        polish = None
        if thin is not None and any(good(r) for r in runs):
            polish = local(min((r for r in runs if good(r)), key=lambda r: r.cost).x, resid)
    except Exception as exc:  # an optimiser failure is reported, never a finding
        return FitResult(spec.name, spec.form, spec.description, {}, math.inf, math.inf,
                         math.nan, math.nan, False, f"optimiser failed: {exc}", spec=spec)
    ok = [r for r in runs if good(r)]
    if not ok or (polish is not None and not good(polish)):
        msg = "; ".join(r.message for r in runs + ([polish] if polish is not None else []))
        return FitResult(spec.name, spec.form, spec.description, {}, math.inf, math.inf,
                         math.nan, math.nan, False, f"optimiser failed: {msg}", spec=spec)
    best_start = min(ok, key=lambda r: r.cost)
    best = best_start if polish is None else polish
    rss = 2.0 * best.cost
    bic = _bic(rss, n_tr, k_total)
    full = pred.predict(knobs_from_fits(_split(chain, best.x)))
    dof = max(n_tr - k_total, 1)
    cov = gauss_newton_covariance(best.jac, rss / dof)
    with np.errstate(invalid="ignore"):
        se_all = np.sqrt(np.where(np.isnan(np.diag(cov)), np.inf, np.clip(np.diag(cov), 0,
                                                                            None)))
    cv_pred = None
    if held.any():
        held_rmse = float(np.sqrt(np.mean((full[held] - y[held]) ** 2)))
    elif problem is not None:
        jac = best.jac if problem.loss == "linear" and train is problem.use else None
        cv_pred = _cv_predictions(problem, chain, best.x, full, lo_b, hi_b, jac)
        s = problem.score
        held_rmse = float(np.sqrt(np.mean((cv_pred[s] - y[s]) ** 2)))
    else:
        held_rmse = math.nan
    k_new = len(spec.params)
    x_new, se = best.x[-k_new:], se_all[-k_new:]
    lo, hi = lo_b[-k_new:], hi_b[-k_new:]
    at_bound = [p for p, x, a, b in zip(spec.params, x_new, lo, hi)
                if abs(x - a) <= 1e-6 * max(1, abs(a)) or abs(x - b) <= 1e-6 * max(1, abs(b))]

    def reached(label):
        r = starts.get(label)
        if r is None:
            return None  # not run (a large log runs the lowest-cost starts only)
        return bool(r.success and r.cost <= best_start.cost * (1 + 1e-6) + 1e-14)

    flags = {"at_bound": at_bound,
             "pushed_past_bound": _pushed_past_bound(best, se_all, lo_b, hi_b, spec.params,
                                                     at_bound),
             "near_start_reached_optimum": reached("near"),
             "far_start_reached_optimum": reached("far")}
    train_rmse = float(np.sqrt(np.mean((full[train] - y_tr) ** 2)))
    f = FitResult(spec.name, spec.form, spec.description,
                  {p: (float(x), float(e)) for p, x, e in zip(spec.params, x_new, se)},
                  bic, bic - base_bic, train_rmse, held_rmse, True,
                  best.message, flags, spec=spec, values=tuple(float(v) for v in x_new),
                  prediction=full, cv_prediction=cv_pred, x_all=tuple(float(v) for v in best.x),
                  cov=cov)
    if base_pred is not None:
        f.effect = float(np.sqrt(np.mean((full[train] - base_pred[train]) ** 2)))
    # the refitted values and standard errors of the extensions accepted before
    f.joint = []
    i = 0
    for (s, _), k in zip(chain[:-1], sizes[:-1]):
        f.joint.append((s, tuple(float(v) for v in best.x[i:i + k]),
                        tuple(float(e) for e in se_all[i:i + k])))
        i += k
    return f


def _jacobian(pred, chain, x, base, lo, hi):
    """Forward-difference Jacobian of the prediction at every row (stepping inside the bounds)."""
    steps = [1e-6 * max(abs(x[j]), 1e-3 * (hi[j] - lo[j]) if np.isfinite(hi[j] - lo[j]) else 1.0)
             for j in range(x.size)]
    return forward_jacobian(lambda xp: pred.predict(knobs_from_fits(_split(chain, xp))), x,
                            base, steps, hi)


def _cv_predictions(problem: _Problem, chain, x, full, lo, hi, jac=None) -> np.ndarray:
    """Held-out prediction of every row by rotating folds.

    Each fold is refitted on the other folds by one (weighted) Gauss-Newton
    step from the all-rows optimum x: delta = argmin |W^1/2 (r + J delta)|
    over its training rows, with least_squares' robust weights W; its rows
    are then predicted at x + delta (clipped to the bounds).
    """
    pred, y = problem.pred, problem.y
    u = problem.used_rows()
    # on the used rows only (u, in order): the same arrays as masked by ``use``
    J = np.asarray(jac) if jac is not None else _jacobian(pred, chain, x, full, lo, hi)[u]
    r = full[u] - y[u]
    _, w = _rho((r / problem.f_scale) ** 2, problem.loss)
    sw = np.sqrt(w)
    A_all = J * sw[:, None]
    b_all = -r * sw
    H_all = A_all.T @ A_all  # each fold's system: all used rows minus its own
    g_all = A_all.T @ b_all
    cost_all = problem.cost(r)
    y_u = y[u]
    out = np.full(full.size, np.nan)
    for held, mine in problem.fold_rows():  # held: rows of the fold; mine: its used ones in u
        if not held.size or mine.size == u.size:
            continue
        A, b = A_all[mine], b_all[mine]
        H = H_all - A.T @ A
        g = g_all - A.T @ b
        # Levenberg-Marquardt damping 1e-3 of the diagonal: parameters the training rows
        # cannot tell apart (two levels, a flat saturated direction) do not run away
        D = np.diag(np.maximum(np.diag(H), 1e-300))
        try:
            delta = np.linalg.solve(H + 1e-3 * D, g)
        except np.linalg.LinAlgError:
            delta = np.zeros_like(x)
        cost0 = cost_all - problem.cost(r[mine])
        for _ in range(3):  # a step must not raise the fold's own training cost
            xk = np.clip(x + delta, lo, hi)
            with np.errstate(all="ignore"):
                pk = pred.predict(knobs_from_fits(_split(chain, xk)))
                rk = pk[u] - y_u
                cost_k = problem.cost(rk) - problem.cost(rk[mine])
            if np.isfinite(cost_k) and cost_k <= cost0 * (1 + 1e-9) + 1e-300:
                break
            delta = 0.25 * delta
        else:
            pk = full
        out[held] = np.where(np.isfinite(pk[held]), pk[held], full[held])
    return out


def _grid_start(resid, spec: CandidateSpec, points: int = 5):
    """Best point of a coarse grid over the bounds (log-spaced for scale-like parameters).

    Saturation (the contact mass cap kx, Eq. 4) makes the cost flat over large
    parts of some parameters' ranges, where a local optimiser started there
    never moves; the grid finds the basin first. None for many parameters.
    """
    if len(spec.params) > 2:
        return None
    axes = []
    for lo, hi in zip(spec.lower, spec.upper):
        if lo > 0 and hi / lo >= 100:
            axes.append(np.geomspace(lo, hi, points + 2)[1:-1])
        else:
            axes.append(np.linspace(lo, hi, points + 2)[1:-1])
    best, best_cost = None, math.inf
    for x in np.array(np.meshgrid(*axes)).reshape(len(axes), -1).T:
        c = float(np.sum(resid(x) ** 2))
        if c < best_cost:
            best, best_cost = x, c
    return best


@dataclass
class Diagnosis:
    """Result of :func:`diagnose` (written as diagnosis.json, report.md, model.toml)."""

    cause: str
    causes: list
    candidates: list  # FitResult of every round, in order (as fitted in that round)
    accepted: list  # FitResult copies, in order of acceptance, with the final joint values
    baseline_train_rmse: float
    baseline_heldout_rmse: float
    extended_heldout_rmse: float
    misfit: dict
    held_out: np.ndarray
    y: np.ndarray
    baseline: np.ndarray
    extended: np.ndarray
    notes: list
    adequacy: dict = field(default_factory=dict)
    options: DiagnoseOptions = field(default_factory=lambda: DiagnoseOptions())
    folds: np.ndarray | None = None
    coverage: list = field(default_factory=list)
    extended_cv: np.ndarray | None = None  # held-out prediction of every row (rotating folds)
    flagged: list = field(default_factory=list)  # rows down-weighted or isolated spikes
    dropped: list = field(default_factory=list)  # rows left out (Experiment.dropped)
    warnings: list = field(default_factory=list)  # from reading the log
    profiles: dict | None = None  # field surveys: against position, with the reach
    partial: list = field(default_factory=list)  # verdict unexplained: what explains a part
    joint: dict = field(default_factory=dict)  # the final joint model (values, correlations)

    def as_dict(self) -> dict:
        return {"cause": self.cause, "causes": self.causes,
                "bic_threshold": self.options.bic_threshold,
                "options": self.options.as_dict(),
                "adequacy": self.adequacy,
                "baseline_heldout_rmse": self.baseline_heldout_rmse,
                "extended_heldout_rmse": self.extended_heldout_rmse,
                "baseline_train_rmse": self.baseline_train_rmse,
                "misfit": self.misfit, "notes": self.notes,
                "fold_coverage": [c["message"] for c in self.coverage],
                "dropped_rows": self.dropped, "flagged_rows": self.flagged,
                "warnings": self.warnings,
                "candidates": [c.as_dict() for c in self.candidates],
                "extensions": [{"name": c.name, "form": c.form,
                                "params": {k: v for k, (v, _) in c.params.items()},
                                "intervals": {k: list(v) for k, v in c.intervals.items()},
                                "share_of_explained": c.explained,
                                "drop_delta_bic": c.drop_delta_bic,
                                "cause": c.name in self.causes}
                               for c in self.accepted],
                "partial": self.partial, "joint": self.joint,
                **({"profiles": self.profiles} if self.profiles is not None else {})}


def _describe_misfit(exp, y, base, use) -> dict:
    r = (y - base)
    idx = exp.data[exp.index_name]
    slope = stats.linregress(idx[use], r[use])
    product_regime = (base < exp.meta["mu_clean"] * 0.9) & use
    clean = ~product_regime & use
    out = {"bias": float(np.mean(r[use])), "rmse": float(np.sqrt(np.mean(r[use] ** 2))),
           "trend_per_1000": float(slope.slope * 1000.0), "trend_p_value": float(slope.pvalue),
           "bias_with_product": float(np.mean(r[product_regime])) if product_regime.any() else None,
           "bias_clean": float(np.mean(r[clean])) if clean.any() else None,
           "covariate_correlation": {}}
    for c in exp.covariates:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rho, pval = stats.spearmanr(exp.data[c][use], r[use])
        out["covariate_correlation"][c] = {"spearman": float(rho), "p_value": float(pval)}
    return out


# --- fitting in two processes -------------------------------------------------------------

_WORKER: dict = {}


def _work(task):
    accepted, spec, base_bic, *start = task
    P = _WORKER["problem"]
    return _fit(P.pred, P.y, P.use, np.zeros_like(P.use), accepted, spec, base_bic, problem=P,
                base_pred=_WORKER["current"], start=start[0] if start else None)


class _Fitter:
    """Fits a round's candidates, in this process or in forked workers."""

    def __init__(self, problem: _Problem, workers: int):
        self.problem = problem
        self.pool = None
        if workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            try:
                ctx = multiprocessing.get_context("fork")
            except ValueError:  # no fork on this platform: one process
                ctx = None
            if ctx is not None:
                _WORKER["problem"] = problem
                self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

    def map(self, tasks, current):
        _WORKER["problem"] = self.problem
        _WORKER["current"] = current
        if self.pool is None or len(tasks) < 2:
            return [_work(t) for t in tasks]
        # the workers were forked with the problem; the current prediction travels with the task
        return list(self.pool.map(_work_with, [(t, current) for t in tasks]))

    def close(self):
        if self.pool is not None:
            self.pool.shutdown()
        _WORKER.clear()  # the problem holds the log and its predictor


def _work_with(task_current):
    task, current = task_current
    _WORKER["current"] = current
    return _work(task)


# --- the diagnosis ------------------------------------------------------------------------

def _auto_workers(rows: int) -> int:
    """Two fitting processes for a long log when a second core is free, else one.

    Measured on the 2-core target (bench/bench_diagnose.py, 50 000 rows): two
    processes cost about 20 % more CPU (each keeps its own caches) and gain
    wall time only when the other core is idle; with the machine's other jobs
    running, one process is faster. The numbers are the same either way.
    """
    cores = os.cpu_count() or 1
    if rows < PARALLEL_ROWS or cores < 2:
        return 1
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on this platform
        return 2
    return 2 if load <= cores - 1.5 else 1


def _weighing_uncertainty(exp) -> float | None:
    """Relative standard uncertainty of the total applied mass (independent weighings)."""
    app = exp.applications
    if app is None or not np.any(app["uncertainty"] > 0):
        return None
    total = float(np.sum(app["mass"]))
    return float(math.sqrt(np.sum(app["uncertainty"] ** 2)) / total) if total > 0 else None


def _judge(f: FitResult, opts: DiagnoseOptions, cur_mse: float, noise2, rows, reference=None,
           spoils=None) -> list:
    """Why ``f`` is not accepted (empty: it passes). Sets ``f.share``.

    ``spoils(prediction)`` lists the windows a prediction makes worse than the
    current model's.
    """
    reasons = []
    if not f.success:
        return [f.message]
    if f.flags.get("pushed_past_bound", f.flags.get("at_bound")) and f.effect >= opts.min_effect:
        reasons.append(f"{', '.join(f.flags['at_bound'])} at a bound: the candidate is pushed "
                       "past its range to stand in for something it does not describe")
    if not f.delta_bic < -opts.bic_threshold:
        reasons.append(f"ΔBIC {f.delta_bic:.1f} does not pass -{opts.bic_threshold:g}")
    mse = f.heldout_rmse ** 2
    if not mse < cur_mse:
        reasons.append("held-out RMSE does not fall")
    if noise2 is not None:
        above = max(cur_mse - noise2, 0.05 * noise2)
        f.share = float((cur_mse - mse) / above)
        if f.share < opts.min_share:
            reasons.append(f"removes {100 * max(f.share, 0):.0f} % of the misfit above noise "
                           f"(< {100 * opts.min_share:.0f} %)")
    if not f.effect >= opts.min_effect:
        reasons.append(f"effect on adhesion {f.effect:.2g} < {opts.min_effect:g}")
    if reference is not None and reference.success:
        d_bic = f.bic - reference.bic
        eff = float(np.sqrt(np.mean((f.prediction - reference.prediction)[rows] ** 2)))
        if not d_bic < -opts.bic_threshold:
            reasons.append(f"its slope adds ΔBIC {d_bic:.1f} to a level alone (needs "
                           f"-{opts.bic_threshold:g})")
        elif eff < opts.min_effect:
            reasons.append(f"its slope changes adhesion by {eff:.2g} beyond a level alone "
                           f"(< {opts.min_effect:g})")
    if spoils is not None and not reasons:
        worse = spoils(f.prediction)
        if worse:
            w = worse[0]
            key = next(k for k in w if k not in ("rows", "before", "after"))
            unit = "x" if key == "x" else _plural(key)
            reasons.append(f"spoils the fit elsewhere: {len(worse)} window(s) worse than before "
                           f"(first: {unit} {w[key][0]:g}-{w[key][1]:g}, mean residual "
                           f"{w['before']:+.4f} -> {w['after']:+.4f})")
    return reasons


def diagnose(exp: Experiment, progress=None, options: DiagnoseOptions | None = None,
             **overrides) -> Diagnosis:
    """Diagnose a measured experiment (see module docstring).

    Parameters
    ----------
    exp : Experiment
        The log.
    progress : callable, optional
        Called with each candidate's name before it is fitted.
    options : DiagnoseOptions, optional
        Thresholds, folds, loss, intervals; ``overrides`` change single fields.
    """
    import dataclasses

    opts = dataclasses.replace(options or DiagnoseOptions(), **overrides)
    with one_blas_thread():
        return _diagnose(exp, progress, opts)


def _candidate_specs(exp: Experiment, pred, notes: list):
    """The candidates to try on this log, and the levels alone that the covariates' slopes
    must beat (their references); a candidate left out says why in ``notes``."""
    specs = named_candidates() + covariate_candidates(exp.covariates, exp.data,
                                                      forms=("mu_clean",))
    cons_cols = _consumption_columns(exp, pred, notes)
    specs += covariate_candidates(cons_cols, exp.data, forms=("consumption",))
    specs += getattr(pred, "extra_candidates", [])
    if exp.kind == "field":
        specs += position_candidates(exp, notes)
    if getattr(pred, "max_slip_velocity", 1.0) < SLIP_VELOCITY_IDENTIFIABLE:
        specs = [s for s in specs if s.name != "falling_friction"]
        notes.append(f"falling_friction not tried: the slip velocity never exceeds "
                     f"{SLIP_VELOCITY_IDENTIFIABLE} m/s, so Polach's A, B cannot be told apart")
    forms = sorted({s.form for s in specs if s.covariate})
    return specs, level_candidates(forms=forms)


def _f_scale(opts: DiagnoseOptions, sigma, y, base, use) -> float:
    """least_squares' f_scale: ROBUST_SCALES noise scales under a robust loss (the baseline
    residual's SD when the noise cannot be estimated), 1 for the linear loss."""
    if opts.loss == "linear":
        return 1.0
    return ROBUST_SCALES * (sigma if sigma else float(np.std(y[use] - base[use])))


def _diagnose(exp: Experiment, progress, opts: DiagnoseOptions) -> Diagnosis:
    pred = predictor_for(exp)
    y_raw = np.asarray(exp.data["mu"], dtype=float)
    use = exp.use & np.isfinite(y_raw)
    y = np.where(use, y_raw, 0.0)
    n = len(y)
    notes = []
    noise = noise_estimate(exp, y_raw, use)
    sigma = noise.sigma
    noise2 = sigma ** 2 if sigma else None
    folds = rotating_folds(exp, opts.folds)
    coverage = fold_coverage(exp, folds)
    base = pred.predict()
    if not np.all(np.isfinite(base)):
        raise TorcreepInputError("the baseline simulation gave non-finite values; check the meta file")
    spikes = spike_rows(noise, n, y - base) & use
    score = use & ~spikes
    problem = _Problem(pred, y, use, score, folds, opts.loss, _f_scale(opts, sigma, y, base, use),
                       max_starts=2 if n >= PARALLEL_ROWS else 3)
    problem.thin = thinned_rows(pred, use)
    r0 = base - y
    n_fit = int(use.sum())
    base_bic = _bic(problem.cost(r0[use]), n_fit, 0)
    base_held = float(np.sqrt(np.mean(r0[score] ** 2)))
    specs, references = _candidate_specs(exp, pred, notes)
    weighing = _weighing_uncertainty(exp)
    workers = opts.workers if opts.workers is not None else _auto_workers(n)
    fitter = _Fitter(problem, workers)
    accepted: list = []
    all_fits: list = []
    current_bic, current_mse = base_bic, base_held ** 2
    current_pred = base
    final_fit = None  # the FitResult of the current joint model
    try:
        while len(accepted) < opts.max_causes:
            done = {(a.spec.name, a.spec.form) for a in accepted}
            remaining = [s for s in specs if (s.name, s.form) not in done]
            if not remaining:
                break
            chain = [(a.spec, a.values) for a in accepted]
            if progress:
                for s in remaining:
                    progress(s.name)
            tasks = [(chain, s, current_bic) for s in remaining + references]
            results = fitter.map(tasks, current_pred)
            fits, refs = results[:len(remaining)], results[len(remaining):]
            ref_of = {r.form: r for r in refs}
            for f in results:
                f.round = len(accepted) + 1
            for r in refs:
                r.verdict = "reference"
                r.reasons = ["a level alone: the reference of the covariates' slopes"]
            spoils = _spoils(exp, y, score, current_pred, noise, opts.min_effect)
            for f in fits:
                f.reasons = _judge(f, opts, current_mse, noise2, use,
                                   ref_of.get(f.form) if f.spec.covariate else None, spoils)
                f.verdict = "passes" if not f.reasons else "rejected"
            all_fits.extend(fits + refs)
            good = [f for f in fits if f.verdict == "passes"]
            if not good:
                if len(accepted) + 2 > opts.max_causes:
                    break
                pair = _best_pair(fitter, fits, references, current_bic, current_mse,
                                  current_pred, opts, noise2, use, spoils, progress)
                if pair is None:
                    break
                f1, fp = pair
                _accept(accepted, f1)
                _accept(accepted, fp)
                all_fits.append(fp)
                final_fit = fp
            else:
                best = min(good, key=lambda f: f.bic)
                best.verdict = "accepted"
                for f in good:
                    if f is not best:
                        f.reasons = [f"passes, but {best.name} was better this round (tried "
                                     "again on top of it)"]
                _accept(accepted, best)
                final_fit = best
            current_bic, current_mse = final_fit.bic, final_fit.heldout_rmse ** 2
            current_pred = final_fit.prediction
        if len(accepted) > 1:
            accepted, final_fit = _backward(fitter, accepted, final_fit, all_fits, opts, use,
                                            base_bic)
        elif accepted:
            accepted[0].explained = 1.0
            accepted[0].drop_delta_bic = final_fit.bic - base_bic
        if final_fit is not None:
            current_mse = final_fit.heldout_rmse ** 2
        ratio0 = base_held / noise.serial(y - base).marginal if sigma else None
        if not accepted and (ratio0 is None or ratio0 > opts.adequacy_ratio):
            smooth = _fallback(exp, problem, base_bic, base_held, notes, all_fits, opts, noise2)
            if smooth is not None:
                _accept(accepted, smooth)
                current_mse = smooth.heldout_rmse ** 2
                final_fit = smooth
    finally:
        fitter.close()
    extended = final_fit.prediction if final_fit is not None else base
    extended_cv = final_fit.cv_prediction if final_fit is not None else base
    flagged = _flag_rows(exp, opts, spikes, extended - y, use, sigma)
    if opts.intervals and accepted:
        _intervals(problem, accepted, opts.level, extended - y, weighing, notes, current_mse)
    for a in accepted:
        if weighing is not None and a.name == "applied_mass_scale":
            s = a.params["mass_scale"][0]
            a.flags["within_weighing_uncertainty"] = bool(abs(s - 1.0) <= 2.0 * weighing)
            if a.flags["within_weighing_uncertainty"]:
                notes.append(f"mass_scale {s:.4g} lies within twice the weighing uncertainty "
                             f"of the applied mass ({100 * weighing:.1f} %) of 1: the weighing "
                             "alone can explain it")
    adequacy = _adequacy(exp, opts, noise, base_held, float(np.sqrt(current_mse)),
                         extended - y, base - y, score, use, spikes)
    partial = []
    causes_of = list(accepted)
    if adequacy["verdict"] == "unexplained":
        causes_of, demoted = _beside_conditions(exp, problem, accepted, opts)
        # a pair accepted where neither passes alone is trusted only where it explains the
        # data: beside an effect no candidate has, one of the two may be its stand-in
        demoted += [a for a in causes_of if a.flags.get("joint_with")]
        causes_of = [a for a in causes_of if not a.flags.get("joint_with")]
        partial = _partials(exp, y, score, noise, opts, demoted, all_fits, causes_of)
        for note in (f"{p['name']} {p['why']}" for p in partial if p.get("demoted")):
            notes.append(note)
    causes = [a.name for a in causes_of]
    if adequacy["verdict"] in ("adequate", "not assessed"):
        cause = causes[0] if causes else "none"
    else:
        cause = "unexplained"
    if exp.dropped:
        notes.append(f"{len(exp.dropped)} rows with a missing value left out (listed below)")
    if coverage:
        notes.append("some held-out conditions occur in no training row of their fold: "
                     "those folds' predictions are extrapolations (see fold coverage)")
    profiles = None
    if exp.kind == "field":
        profiles = _field_profiles(exp, pred, y_raw, base, extended, accepted)
    return Diagnosis(cause=cause, causes=causes, candidates=all_fits, accepted=accepted,
                     baseline_train_rmse=float(np.sqrt(np.mean(r0[use] ** 2))),
                     baseline_heldout_rmse=base_held,
                     extended_heldout_rmse=float(np.sqrt(current_mse)),
                     misfit=_describe_misfit(exp, y, base, use), held_out=use.copy(), y=y_raw,
                     baseline=base, extended=extended, notes=notes, adequacy=adequacy,
                     options=opts, folds=folds, coverage=coverage, extended_cv=extended_cv,
                     flagged=flagged, dropped=list(exp.dropped), warnings=list(exp.warnings),
                     profiles=profiles, partial=partial,
                     joint=_joint_summary(accepted, final_fit))


def _accept(accepted: list, best: FitResult) -> None:
    """Accept a copy of ``best``; the copies of earlier ones take their joint refitted values.

    The round's FitResult objects stay as fitted (the report's candidate table
    shows each round's own values).
    """
    for i, (_, values, errors) in enumerate(best.joint):
        earlier = copy.copy(accepted[i])
        earlier.values = values  # refitted jointly with the new extension
        earlier.params = {p: (v, e) for p, v, e in zip(earlier.spec.params, values, errors)}
        earlier.intervals = {}
        accepted[i] = earlier
    mine = copy.copy(best)
    mine.params = dict(best.params)
    mine.intervals = {}
    accepted.append(mine)


# --- the joint search (issue 20) ------------------------------------------------------------

#: Reasons that block a candidate which otherwise pays its way: another effect beside it
#: may be what pushes it to a bound or leaves the windows it spoils.
_BLOCKING = ("at a bound", "spoils the fit elsewhere")
#: Blocked candidates of a round that seed a joint pair.
PAIR_SEEDS = 2
#: A rejected candidate is shown as ``partial`` when it removes at least this share of the
#: held-out misfit above noise (and passes the BIC and effect tests). [-]
PARTIAL_SHARE = 0.05


def _blocked(f: FitResult) -> bool:
    """Whether ``f`` fails only on a bound or spoiled windows (it pays its way otherwise)."""
    return (f.success and bool(f.reasons) and not f.spec.covariate
            and all(any(k in r for k in _BLOCKING) for r in f.reasons))


#: A parameter at a bound is pushed past it when the unconstrained Gauss-Newton step from the
#: optimum goes beyond the bound by more than this many standard errors. [-]
BOUND_PUSH_Z = 2.0


def _pushed_past_bound(best, se_all, lo, hi, names, at_bound) -> list:
    """Of the new parameters at a bound, those the data push beyond it.

    The Gauss-Newton step of the whole fit from its optimum, -(J'J)^-1 J' r (the
    unconstrained optimum of the local quadratic model), is read in standard errors for
    each parameter at a bound: beyond :data:`BOUND_PUSH_Z` outwards, the bound holds the
    candidate back from where the data want it (a stand-in for something it does not
    describe); within it, the parameter rests at the bound because the data hardly tell
    it (its interval is wide there), and the candidate is judged on its fit.

    Notes
    -----
    The score (Lagrange-multiplier) reading of a bound: the step over its standard error is
    the signed square root of the score statistic for the bound (Silvapulle and Sen 2005,
    Constrained Statistical Inference, Wiley, section 4.3).
    """
    if not at_bound:
        return []
    jac, fun = getattr(best, "jac", None), getattr(best, "fun", None)
    if jac is None or fun is None:
        return list(at_bound)
    with np.errstate(all="ignore"):
        step = np.linalg.lstsq(np.asarray(jac), -np.asarray(fun), rcond=None)[0]
    k = len(names)
    out = []
    for p, st, se, x_lo, x_hi, x in zip(names, step[-k:], se_all[-k:], lo[-k:], hi[-k:],
                                        best.x[-k:]):
        if p not in at_bound:
            continue
        outward = -st if abs(x - x_lo) <= abs(x - x_hi) else st
        if not (np.isfinite(se) and se > 0.0) or outward / se > BOUND_PUSH_Z:
            out.append(p)
    return out


def _at_bound(spec: CandidateSpec, values) -> list:
    return [p for p, x, a, b in zip(spec.params, values, spec.lower, spec.upper)
            if abs(x - a) <= 1e-6 * max(1, abs(a)) or abs(x - b) <= 1e-6 * max(1, abs(b))]


def _rms(a, b, rows) -> float:
    return float(np.sqrt(np.mean((a - b)[rows] ** 2)))


def _best_pair(fitter, fits, references, current_bic, current_mse, current_pred, opts, noise2,
               use, spoils, progress):
    """Two candidates accepted together where neither passes alone.

    Each of the :data:`PAIR_SEEDS` best blocked candidates of the round
    (:func:`_blocked`) is refitted jointly with every other named candidate (all
    parameters free, the accepted extensions too). The pair is accepted on the
    same tests as one candidate against the current model (ΔBIC, held-out RMSE,
    share, effect, no parameter at a bound, no spoiled window), and each member
    must pay its way beside the other: the pair's BIC below the other's alone by
    more than the threshold, its held-out RMSE lower, and an effect of at least
    ``min_effect`` on the prediction; a covariate's slope must also beat its
    form's level alone beside the seed (``references``). Returns (seed's round
    fit, pair fit) or None.
    """
    blocked = sorted((f for f in fits if _blocked(f)), key=lambda f: f.bic)[:PAIR_SEEDS]
    if not blocked:
        return None
    tasks, meta, seen = [], [], set()
    forms = {f.spec.form for f in fits if f.spec.covariate}
    for f1 in blocked:
        chain1 = [(s, v) for s, v, _ in f1.joint] + [(f1.spec, f1.values)]
        for r in references:
            if r.form in forms:
                tasks.append((chain1, r, current_bic))
                meta.append((f1, None))
        for f2 in fits:
            if f2 is f1 or f2.spec.form == "smooth":
                continue
            key = frozenset((f1.name, f2.name))
            if key in seen:
                continue
            seen.add(key)
            tasks.append((chain1, f2.spec, current_bic))
            meta.append((f1, f2))
    if progress:
        for f1, f2 in meta:
            progress(f"{f1.name} + {f2.name}")
    results = fitter.map(tasks, current_pred)
    ref_of = {(id(f1), fp.form): fp for (f1, f2), fp in zip(meta, results) if f2 is None}
    ok = []
    for (f1, f2), fp in zip(meta, results):
        if f2 is None:
            continue
        fp.round = f1.round
        fp.reasons = _judge(fp, opts, current_mse, noise2, use,
                            ref_of.get((id(f1), fp.form)) if fp.spec.covariate else None, spoils)
        if fp.success:
            s1, v1, _ = fp.joint[-1]
            if _at_bound(s1, v1) and fp.effect >= opts.min_effect:
                fp.reasons.append(f"{', '.join(_at_bound(s1, v1))} of {f1.name} at a bound in "
                                  "the joint fit")
            for mine, other in ((f1, f2), (f2, f1)):
                if not other.success:
                    continue
                d = fp.bic - other.bic
                if not d < -opts.bic_threshold:
                    fp.reasons.append(f"{mine.name} adds ΔBIC {d:.1f} to {other.name} alone")
                elif _rms(fp.prediction, other.prediction, use) < opts.min_effect:
                    fp.reasons.append(f"{mine.name} changes adhesion by less than "
                                      f"{opts.min_effect:g} beside {other.name}")
                elif not fp.heldout_rmse < other.heldout_rmse:
                    fp.reasons.append(f"{mine.name} does not lower the held-out RMSE of "
                                      f"{other.name} alone")
        fp.flags["joint_with"] = f1.name
        if not fp.reasons:
            ok.append((f1, f2, fp))
    if not ok:
        return None
    f1, f2, fp = min(ok, key=lambda t: t[2].bic)
    f1.verdict, f1.reasons = "accepted", []
    f1.flags["joint_with"] = f2.name
    f2.verdict = "joint"
    f2.reasons = [f"alone: {'; '.join(f2.reasons) or 'passes'}; accepted jointly with "
                  f"{f1.name} (the next row)"]
    fp.verdict = "accepted"
    fp.description = f"{f2.description} (fitted jointly with {f1.name})"
    return f1, fp


def _backward(fitter, accepted, final_fit, all_fits, opts, use, base_bic):
    """Backward elimination: drop each accepted cause and refit the rest jointly.

    A cause stays when dropping it costs: the BIC rises by more than the
    threshold, the held-out RMSE rises and the prediction changes by at least
    ``min_effect``. The cheapest failing cause is dropped and the rest
    examined again. Sets every survivor's ``drop_delta_bic`` and
    ``explained`` (RSS without it minus RSS with it, over the RSS the joint
    model removes from the baseline's). Returns (accepted, final_fit).
    """
    n = int(use.sum())
    while True:
        rss = n * final_fit.train_rmse ** 2
        if len(accepted) == 1:
            accepted[0].drop_delta_bic = final_fit.bic - base_bic
            accepted[0].explained = 1.0
            return accepted, final_fit
        tasks = []
        for i in range(len(accepted)):
            rest = [(b.spec, b.values) for j, b in enumerate(accepted) if j != i]
            tasks.append((rest[:-1], rest[-1][0], final_fit.bic, rest[-1][1]))
        drops = fitter.map(tasks, final_fit.prediction)
        costs = []
        for a, g in zip(accepted, drops):
            d = final_fit.bic - g.bic if g.success else -math.inf
            fails = g.success and (not d < -opts.bic_threshold
                                   or not final_fit.heldout_rmse < g.heldout_rmse
                                   or _rms(final_fit.prediction, g.prediction, use)
                                   < opts.min_effect)
            costs.append((d, fails, g))
            a.drop_delta_bic = d
            a.explained = n * g.train_rmse ** 2 - rss if g.success else math.nan
        failing = [i for i, (_, fails, _) in enumerate(costs) if fails]
        if not failing:
            total = math.fsum(a.explained for a in accepted if math.isfinite(a.explained))
            for a in accepted:
                a.explained = a.explained / total if total > 0 else math.nan
            return accepted, final_fit
        i = max(failing, key=lambda k: costs[k][0])
        d, _, g = costs[i]
        gone = accepted[i]
        for f in all_fits:
            if f.verdict == "accepted" and f.name == gone.name and f.form == gone.form:
                f.verdict = "dropped"
                f.reasons = [f"backward elimination: dropping it from the joint model costs "
                             f"ΔBIC {-d:+.1f} (needs +{opts.bic_threshold:g}), held-out RMSE "
                             f"{final_fit.heldout_rmse:.5f} with, {g.heldout_rmse:.5f} without"]
        rest = [a for j, a in enumerate(accepted) if j != i]
        accepted = []
        for a, (_, values, errors) in zip(rest, g.joint + [(g.spec, g.values,
                                                           tuple(e for _, e in
                                                                 g.params.values()))]):
            b = copy.copy(a)
            b.values = values
            b.params = {p: (v, e) for p, v, e in zip(b.spec.params, values, errors)}
            b.intervals = {}
            accepted.append(b)
        final_fit = g


#: Beside a free mean per test condition, a cause must still change the prediction by this
#: share of ``min_effect`` (RMS): measured on blind cases, a gain standing in for a force
#: offset F/Q keeps 0.00026, a slow clean-friction drift beside the same offset 0.0013 and
#: a mass scale beside product ageing 0.044. [-]
BESIDE_EFFECT = 0.5
#: A test condition with more distinct values than this is cut into this many quantile bins.
CONDITION_LEVELS = 8


def _condition_basis(exp, use) -> np.ndarray | None:
    """Orthonormal basis of a free mean per level of each test condition (main effects).

    One indicator column per level (creepage, p0 or Q, speed; a condition with
    more than :data:`CONDITION_LEVELS` distinct values in quantile bins), on the
    used rows. Main effects, not every combination: the blocks of a schedule
    visit each level many times over the log, so a level's mean cannot take up
    an effect that grows over the cycles. None when the rows are too few.
    """
    cols = [np.ones(int(use.sum()))]
    for c in conditions_of(exp.kind):
        v = exp.data[c][use]
        levels = np.unique(v)
        if levels.size > CONDITION_LEVELS:
            edges = np.quantile(v, np.linspace(0, 1, CONDITION_LEVELS + 1)[1:-1])
            where = np.searchsorted(edges, v, side="right")
        else:
            where = np.searchsorted(levels, v)
        for k in range(1, int(where.max()) + 1):
            cols.append((where == k).astype(float))
    D = np.column_stack(cols)
    if D.shape[0] < 20 * D.shape[1]:
        return None
    q, r = np.linalg.qr(D)
    keep = np.abs(np.diag(r)) > 1e-9 * max(1.0, float(np.max(np.abs(np.diag(r)))))
    return q[:, keep]


def _beside_conditions(exp, problem: _Problem, accepted, opts):
    """Which accepted causes stand beside a free mean per test condition (verdict unexplained).

    Where the final model leaves systematic windows, an out-of-model effect is
    present, and an accepted candidate may only be standing in for it. Every
    level of every test condition (creepage, p0 or Q, speed) gets a free mean
    residual (main effects, :func:`_condition_basis`, profiled out: the
    residual minus its projection on them); each
    cause is dropped in turn and the rest refitted: it stays a cause when it
    still lowers the BIC by more than the threshold and changes the
    prediction, beyond the condition means, by at least :data:`BESIDE_EFFECT`
    x ``min_effect``. An effect that is
    a function of the conditions alone (a force-channel offset F/Q, for
    instance) is absorbed by the cells and its stand-in is demoted to
    ``partial``; a real effect that acts within a condition (the product's
    build-up and consumption, a drift over cycles) stays. Returns (causes,
    demoted) as lists of the accepted FitResults.
    """
    named = [a for a in accepted if a.form != "smooth"]
    smooth = [a for a in accepted if a.form == "smooth"]  # a pointer, never a cause then
    use = problem.use
    basis = _condition_basis(exp, use) if named else None
    if basis is None:
        return named, smooth
    pred, y = problem.pred, problem.y

    def proj(v):
        return v - basis @ (basis.T @ v)

    def fit(chain):
        if not chain:
            p = pred.predict()
            return problem.cost(proj(p[use] - y[use])), p
        lo = np.concatenate([np.array(s.lower, dtype=float) for s, _ in chain])
        hi = np.concatenate([np.array(s.upper, dtype=float) for s, _ in chain])
        x0 = np.clip(np.concatenate([np.array(v, dtype=float) for _, v in chain]),
                     lo + 1e-12, hi - 1e-12)

        def resid(x):
            with np.errstate(all="ignore"):
                r = pred.predict(knobs_from_fits(_split(chain, x)))[use] - y[use]
            return proj(np.where(np.isfinite(r), r, 1e3))

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", loss=problem.loss,
                                f_scale=problem.f_scale, max_nfev=200)
        return problem.cost(res.fun), pred.predict(knobs_from_fits(_split(chain, res.x)))

    n = int(use.sum())
    chain = [(a.spec, a.values) for a in accepted]
    s_all, p_all = fit(chain)
    causes, demoted = [], list(smooth)
    for i, a in enumerate(accepted):
        if a.form == "smooth":
            continue
        s_wo, p_wo = fit([c for j, c in enumerate(chain) if j != i])
        d_bic = n * math.log(max(s_all, 1e-300) / max(s_wo, 1e-300)) \
            + len(a.spec.params) * math.log(n)
        eff = float(np.sqrt(np.mean(proj((p_all - p_wo)[use]) ** 2)))
        a.flags["beside_conditions"] = {"delta_bic": d_bic, "effect": eff}
        if d_bic < -opts.bic_threshold and eff >= BESIDE_EFFECT * opts.min_effect:
            causes.append(a)
        else:
            demoted.append(a)
    return causes, demoted


def _partials(exp, y, score, noise, opts, demoted, all_fits, causes) -> list:
    """Candidates that improve the fit but leave systematic windows (verdict unexplained).

    The accepted ones demoted by :func:`_beside_conditions`, then every
    candidate rejected for a bound, spoiled windows or a small share although
    it lowered the BIC and the held-out RMSE with an effect of at least
    ``min_effect`` (the latest round of each), best share first. Each with the
    share of the held-out misfit above noise it removes and the windows its
    own fit leaves.
    """
    named = {(c.name, c.form) for c in causes}
    out, seen = [], set()

    def windows(f):
        return _windows_left(exp, noise, y - f.prediction, score, opts.min_effect)

    for a in demoted:
        bc = a.flags.get("beside_conditions", {})
        seen.add((a.name, a.form))
        if a.flags.get("joint_with"):
            why = (f"accepted only jointly with {a.flags['joint_with']} (neither passes "
                   "alone), and the joint model leaves systematic windows: one of the pair may "
                   "stand in for the effect no candidate has (partial)")
        elif bc:
            why = (f"passed every test, but beside a free mean per test condition it adds "
                   f"ΔBIC {bc.get('delta_bic', math.nan):.1f} and changes adhesion by "
                   f"{bc.get('effect', math.nan):.2g}: it stands in for an effect of the "
                   "conditions that no candidate describes (partial)")
        else:
            why = ("the generic smooth correction: it follows the column but the final model "
                   "is not adequate (partial)")
        out.append({"name": a.name, "form": a.form, "demoted": True, "share": a.share,
                    "params": {k: v for k, (v, _) in a.params.items()},
                    "windows": windows(a) if a.prediction is not None else [], "why": why})
    rejected = [f for f in reversed(all_fits) if f.verdict == "rejected" and f.success
                and f.prediction is not None]
    for f in rejected:
        key = (f.name, f.form)
        if key in seen or key in named:
            continue
        if not (f.delta_bic < -opts.bic_threshold and f.effect >= opts.min_effect
                and math.isfinite(f.share) and f.share >= PARTIAL_SHARE):
            continue
        seen.add(key)
        out.append({"name": f.name, "form": f.form, "demoted": False, "round": f.round,
                    "share": f.share, "params": {k: v for k, (v, _) in f.params.items()},
                    "windows": windows(f), "why": "; ".join(f.reasons)})
    demo = [p for p in out if p["demoted"]]
    rest = sorted((p for p in out if not p["demoted"]), key=lambda p: -p["share"])
    return demo + rest[:3]


def _joint_summary(accepted, final_fit) -> dict:
    """The final joint model's parameters, standard errors and correlations (Gauss-Newton)."""
    if not accepted or final_fit is None or not final_fit.x_all:
        return {}
    names = [f"{a.name}{'/' + a.form if a.form else ''}.{p}" for a in accepted
             for p in a.spec.params]
    x = list(final_fit.x_all)
    out = {"parameters": names, "values": x[:len(names)],
           "shares": {a.name + ("/" + a.form if a.form else ""): a.explained for a in accepted},
           "drop_delta_bic": {a.name + ("/" + a.form if a.form else ""): a.drop_delta_bic
                              for a in accepted}}
    cov = final_fit.cov
    if cov is not None and cov.shape == (len(names), len(names)):
        with np.errstate(invalid="ignore"):
            out["stderr"] = np.sqrt(np.diag(cov)).tolist()
        out["correlation"] = correlation(cov).round(4).tolist()
    return out


def _plural(word: str) -> str:
    return word + ("es" if word.endswith("s") else "s")


def _windows_left(exp, noise, r, score, min_effect, serial=None) -> list:
    """The systematic windows of a residual ``r`` (measured minus model, per row), in cycles or
    passes and, on field surveys, positions; the noise read as AR(1) from ``r`` itself
    (``serial``: that reading, when the caller has it already)."""
    serial = noise.serial(r) if serial is None else serial
    idx = exp.data[exp.index_name]
    w = systematic_windows(idx[score], r[score], serial.marginal, min_effect,
                           label=exp.index_name, phi=serial.phi)
    if exp.kind == "field":
        w += systematic_windows(exp.data["x"][score], r[score], serial.marginal, min_effect,
                                label="x", phi=serial.phi)
    return w


def _spoils(exp, y, score, current, noise, min_effect):
    """A function listing the windows (in cycles or passes, and positions) a prediction spoils.

    The noise is read as AR(1) from the new prediction's residual (second differences cancel
    its smooth misfit): the scale the windows of both residuals are judged on."""
    if not noise.sigma:
        return None
    coords = [(exp.index_name, exp.data[exp.index_name][score])]
    if exp.kind == "field":
        coords.append(("x", exp.data["x"][score]))
    r0 = (y - current)[score]

    def spoils(prediction):
        serial = noise.serial(y - prediction)
        r1 = (y - prediction)[score]
        out = []
        for label, c in coords:
            out += worse_windows(c, r0, r1, serial.marginal, min_effect, label=label,
                                 phi=serial.phi)
        return out

    return spoils


def _consumption_columns(exp, pred, notes) -> list:
    """Covariates that may act on consumption: every column on rigs; on a field survey per
    pass, or at every track point for a column that varies within a pass (curvature), except
    with lanes (the lane simulator takes one factor per pass)."""
    if exp.kind != "field":
        return list(exp.covariates)
    out = []
    for c in exp.covariates:
        if c not in pred.cov_points or pred.lanes is None:
            out.append(c)
        else:
            notes.append(f"covariate '{c}' varies along the track within a pass: with lanes "
                         "across the rail head it is tried on friction (per row) only (the "
                         "lane simulator takes one consumption factor per pass)")
    return out


def _flag_rows(exp, opts, spikes, r, use, sigma) -> list:
    out = []
    for i in np.nonzero(spikes)[0]:
        out.append({"row": exp.file_row(int(i)), "residual": float(r[i]),
                    "why": "isolated spike (its pseudo-residual is beyond 5 noise scales)"})
    if opts.loss != "linear" and sigma:
        big = use & ~spikes & (np.abs(r) > FLAG_SCALES * sigma)
        for i in np.nonzero(big)[0]:
            out.append({"row": exp.file_row(int(i)), "residual": float(r[i]),
                        "why": f"down-weighted by the {opts.loss} loss (beyond "
                               f"{FLAG_SCALES:g} noise scales)"})
    out.sort(key=lambda e: e["row"])
    return out


def _adequacy(exp, opts, noise, base_held, final_held, r_final, r_base, score, use, spikes):
    """The verdict: the final model against the noise, and where it is still systematic.

    The noise is read as AR(1) from the final residual (:meth:`NoiseEstimate.serial`): the
    held-out RMSE is compared with its marginal scale, the windows with its serial scale."""
    sigma = noise.sigma
    out = {"noise": noise.as_dict(), "ratio_limit": opts.adequacy_ratio,
           "spike_rows": int(spikes.sum())}
    if not sigma:
        out.update(verdict="not assessed", why=f"the noise cannot be estimated: {noise.method}",
                   windows=[])
        return out
    serial = noise.serial(-r_final)
    out["noise"].update(serial.as_dict())
    scale = serial.marginal
    r_in = np.where(score, -r_final, np.nan)
    windows = _windows_left(exp, noise, -r_final, score, opts.min_effect, serial)
    base_serial = noise.serial(-r_base)
    idx = exp.data[exp.index_name]
    ratio_before = base_held / base_serial.marginal
    ratio_after = final_held / scale
    out.update({
        "rmse_over_noise_before": ratio_before, "rmse_over_noise_after": ratio_after,
        "train_rmse_over_noise_after": float(np.sqrt(np.nanmean(r_in ** 2)) / scale),
        "baseline_adequate": bool(ratio_before <= opts.adequacy_ratio
                                  and not systematic_windows(
                                      idx[score], -r_base[score], base_serial.marginal,
                                      opts.min_effect, phi=base_serial.phi)),
        "windows": windows})
    why = []
    if ratio_after > opts.adequacy_ratio:
        why.append(f"held-out RMSE is {ratio_after:.2f} x the noise (limit "
                   f"{opts.adequacy_ratio:g})")
    if windows:
        why.append(f"{len(windows)} window(s) keep a systematic residual")
    out["verdict"] = "unexplained" if why else "adequate"
    out["why"] = "; ".join(why) if why else (f"held-out RMSE {ratio_after:.2f} x the noise, no "
                                             "systematic window")
    return out


def _field_profiles(exp, pred, y, base, extended, accepted):
    chain = [(a.spec, a.values) for a in accepted]
    ext_knobs = knobs_from_fits(chain)
    clean_base = pred.predict(clean=True)
    clean_ext = pred.predict(ext_knobs, clean=True)
    y = np.where(exp.use & np.isfinite(y), y, np.nan)
    return field_profiles(exp, y, {"baseline": base, "extended": extended},
                          {"baseline": clean_base, "extended": clean_ext},
                          float(exp.meta["mu_clean"]))


# --- intervals ----------------------------------------------------------------------------

#: Standard uncertainty of the clean curve's reading of Kalker's c11 (relative): published
#: readings of Kalker's table (his 1967 table, its interpolations and fitted formulas)
#: differ by about 1 %, 0.3 % in the adhesion of the twin-disc logs (issue 20). [-]
KALKER_READING_UNCERTAINTY = 0.01


def kalker_reading_delta(pred, predict, base):
    """How a prediction moves when Kalker's c11 is read KALKER_READING_UNCERTAINTY higher.

    Polach's kA and kS are scaled by as much (they multiply c11 in eps, Polach 2005
    eq. 12) on ``pred`` while ``predict()`` runs, then put back (its clean-curve cache
    cleared either side). None for a predictor without its own clean curve (field
    surveys).

    Parameters
    ----------
    pred : RepeatedContactPredictor
        The predictor ``predict`` uses.
    predict : callable
        ``predict() -> ndarray``, the prediction at the estimate.
    base : ndarray
        That prediction under the clean curve as read. [-]
    """
    pol = getattr(pred, "polach", None)
    cache = getattr(pred, "_clean_cache", None)
    if pol is None or cache is None:
        return None
    f = 1.0 + KALKER_READING_UNCERTAINTY
    try:
        other = dataclasses.replace(pol, kA=min(pol.kA * f, 1.0), kS=min(pol.kS * f, 1.0))
    except TorcreepInputError:
        return None
    cache.clear()
    pred.polach = other
    try:
        moved = np.asarray(predict(), dtype=float)
    finally:
        pred.polach = pol
        cache.clear()
    d = moved - base
    return np.where(np.isfinite(d), d, 0.0)


def interval_inflation(problem: _Problem, chain, x_hat, lo, hi, r_final,
                       heldout_rmse: float) -> tuple:
    """Per-parameter variance factors of the intervals: serial correlation and discrepancy.

    The HAC (Newey-West) over Gauss-Newton variance ratio of each parameter, on the
    final model's residuals and Jacobian at the rows in the fit, in row order
    (cycles, or passes then positions: :func:`torcreep.fitting.hac_inflation`), times
    the model-discrepancy factor (held-out over in-sample RMSE)^2
    (:func:`torcreep.fitting.discrepancy_inflation`), plus the share of the clean
    curve's own uncertainty (Kalker's c11 read 1 % differently,
    :func:`torcreep.fitting.systematic_inflation`: the fit absorbs it, no residual
    shows it).

    Returns
    -------
    (ndarray, float)
        The factor of each parameter (chain order) and the discrepancy factor in it.
    """
    use = problem.use
    base = problem.pred.predict(knobs_from_fits(_split(chain, x_hat)))
    J = _jacobian(problem.pred, chain, x_hat, base, lo, hi)[use]
    J = np.where(np.isfinite(J), J, 0.0)
    r = np.where(np.isfinite(r_final), r_final, 0.0)[use]
    with np.errstate(all="ignore"):
        serial = hac_inflation(J, r)
    insample = float(np.sqrt(np.mean(r_final[problem.score] ** 2)))
    disc = discrepancy_inflation(heldout_rmse, insample)
    total = serial * disc
    knobs = knobs_from_fits(_split(chain, x_hat))
    delta = kalker_reading_delta(problem.pred, lambda: problem.pred.predict(knobs), base)
    if delta is not None:
        with np.errstate(all="ignore"):
            total = total + systematic_inflation(J, r, delta[use]) - 1.0
    return np.minimum(total, 400.0), disc


def _intervals(problem: _Problem, accepted, level, r_final, weighing, notes,
               heldout_mse: float = math.nan) -> None:
    """Profile-likelihood intervals of every accepted parameter (set on ``accepted``),
    widened for serially correlated residuals and model discrepancy
    (:func:`interval_inflation`; ``heldout_mse``: the final model's held-out mean square)."""
    chain = [(a.spec, a.values) for a in accepted]
    x_hat = np.concatenate([np.array(v, dtype=float) for _, v in chain])
    lo = np.concatenate([np.array(s.lower, dtype=float) for s, _ in chain])
    hi = np.concatenate([np.array(s.upper, dtype=float) for s, _ in chain])
    se = np.concatenate([np.array([e for _, e in a.params.values()], dtype=float)
                         for a in accepted])
    smooth = np.concatenate([np.full(len(s.params), s.form == "smooth") for s, _ in chain])
    inflation, disc = interval_inflation(problem, chain, x_hat, lo, hi, r_final,
                                         math.sqrt(heldout_mse))
    names = [p for s, _ in chain for p in s.params]
    wide = [f"{p} x {math.sqrt(f):.2g}" for p, f, sm in zip(names, inflation, smooth)
            if f > 1.1 and not sm]
    if wide:
        notes.append("intervals widened for the residual's serial correlation (HAC, "
                     "Newey-West on the rows in order), the clean curve's reading of Kalker's "
                     f"c11 ({100 * KALKER_READING_UNCERTAINTY:g} %)"
                     + (f" and model discrepancy (held-out / in-sample error {math.sqrt(disc):.3g})"
                        if disc > 1.01 else "") + ": " + ", ".join(wide))
    ivals = profile_intervals(problem, chain, x_hat, lo, hi, se, level, inflation,
                              skip=smooth)
    i = 0
    z = float(stats.norm.ppf(0.5 + level / 2.0))
    for a in accepted:
        a.intervals = {}
        for p in a.spec.params:
            if not smooth[i]:
                lo_i, hi_i = ivals[i]
                # a side under 1 % of the linearised half-width, z x standard error, away
                # from any bound is a profile search that collapsed on a rough cost (the
                # issue's mass scale [0.29913, 0.29939] with the estimate at its top): that
                # side falls back to the linearised one (widened like the profile)
                wald = z * se[i] * math.sqrt(inflation[i]) if np.isfinite(se[i]) else math.inf
                tiny = 0.01 * wald
                if x_hat[i] - lo_i < tiny and lo_i > lo[i]:
                    lo_i = max(x_hat[i] - wald, lo[i])
                    a.flags.setdefault("linearised_side", []).append(f"{p} below")
                if hi_i - x_hat[i] < tiny and hi_i < hi[i]:
                    hi_i = min(x_hat[i] + wald, hi[i])
                    a.flags.setdefault("linearised_side", []).append(f"{p} above")
                # an interval closed by a bound the profile does not cross is one-sided
                for end, bound, label in ((lo_i, lo[i], "lower"), (hi_i, hi[i], "upper")):
                    if abs(end - bound) <= 1e-12 * max(1.0, abs(bound)):
                        a.flags.setdefault("one_sided", []).append(f"{p} ({label} bound)")
                        notes.append(f"{a.name}: the {100 * level:.0f} % interval of {p} is "
                                     f"one-sided, closed by its {label} bound {bound:g} (the "
                                     "profile does not reach the level there)")
                if weighing is not None and p == "mass_scale":
                    v = x_hat[i]
                    extra = z * weighing * v
                    lo_i = v - math.hypot(v - lo_i, extra)
                    hi_i = v + math.hypot(hi_i - v, extra)
                a.intervals[p] = (float(lo_i), float(hi_i))
            i += 1


def profile_intervals(problem: _Problem, chain, x_hat, lo, hi, se, level=0.95, inflation=1.0,
                      skip=None) -> list:
    """Profile-likelihood intervals of every parameter of ``chain`` at ``x_hat``.

    For parameter j the others are refitted at fixed theta_j; the interval is
    where the profile t, tau = sign(theta_j - hat) sqrt((S(theta_j) - S_min) / s^2),
    stays within sqrt(F(level; 1, n - k)), s^2 = S_min / (n - k) x ``inflation``
    (S: twice least_squares' cost; ``inflation`` a number or one per parameter).
    A bound the profile does not cross closes the interval there.

    Returns
    -------
    list of (float, float)
        (low, high) per parameter, in chain order (NaN where skipped).
    """
    pred, y, use = problem.pred, problem.y, problem.use
    y_u = y[use]
    k = x_hat.size
    n = int(use.sum())

    def resid(x):
        with np.errstate(all="ignore"):
            r = pred.predict(knobs_from_fits(_split(chain, x)))[use] - y_u
        return np.where(np.isfinite(r), r, 1e3)

    s_min = problem.cost(resid(x_hat))
    s2_all = s_min / max(n - k, 1) * np.broadcast_to(np.asarray(inflation, dtype=float), (k,))
    target = profile_t_target(level, n - k)
    out = []
    for j in range(k):
        if skip is not None and skip[j]:
            out.append((math.nan, math.nan))
            continue
        others = np.array([i for i in range(k) if i != j], dtype=np.int64)
        s2 = float(s2_all[j])
        warm = {+1: x_hat[others].copy(), -1: x_hat[others].copy()}

        def profile(t, side):
            x = x_hat.copy()
            x[j] = t
            if others.size:
                def r_o(xo):
                    x[others] = xo
                    return resid(x)

                x0 = np.clip(warm[side], lo[others] + 1e-12, hi[others] - 1e-12)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = least_squares(r_o, x0, bounds=(lo[others], hi[others]), x_scale="jac",
                                        loss=problem.loss, f_scale=problem.f_scale, max_nfev=60)
                warm[side] = res.x
                x[others] = res.x
            s = problem.cost(resid(x))
            return math.copysign(math.sqrt(max(s - s_min, 0.0) / s2), t - x_hat[j])

        ends = []
        for side in (-1, +1):
            bound = lo[j] if side < 0 else hi[j]
            step = se[j] * target if np.isfinite(se[j]) and se[j] > 0 else \
                0.05 * (hi[j] - lo[j])
            ends.append(profile_side(lambda t, side=side: profile(t, side), x_hat[j], step,
                                     bound, side, target))
        out.append((min(ends), max(ends)))
    return out


def fit_extensions(pred, y, specs, *, level: float = 0.95, loss: str = "linear",
                   f_scale: float = 1.0, rows=None, inflation=1.0) -> list:
    """Fit extensions jointly on every row and give their profile-likelihood intervals.

    What the diagnosis does with the extensions it accepts, for a known list:
    each spec is fitted from its near start, far start and grid start
    (refitting the ones before it), then every parameter's profile interval
    is taken at ``level`` (:func:`profile_intervals`, widened by ``inflation``).

    Parameters
    ----------
    pred : predictor
        :class:`RepeatedContactPredictor` or :class:`~torcreep.diagnosis.field.FieldPredictor`.
    y : ndarray
        Measured adhesion. [-]
    specs : list of CandidateSpec
        The extensions, fitted in this order.
    level : float
        Confidence level. [-]
    loss, f_scale : str, float
        least_squares' loss and its scale. [-], [-]
    rows : ndarray of bool, optional
        Rows to use (default: every finite ``y``).
    inflation : float or ndarray
        Variance factor of the profile's s^2, one number or one per parameter (the
        diagnosis passes :func:`interval_inflation`'s). [-]

    Returns
    -------
    list of (spec, values, stderr, intervals)
        ``intervals`` a list of (low, high), one per parameter.
    """
    y = np.asarray(y, dtype=float)
    use = np.isfinite(y) if rows is None else np.asarray(rows, dtype=bool) & np.isfinite(y)
    yy = np.where(use, y, 0.0)
    problem = _Problem(pred, yy, use, use, np.full(y.size, -1), loss, f_scale)
    chain: list = []
    fit = None
    base = pred.predict()
    for spec in specs:
        fit = _fit(pred, yy, use, np.zeros_like(use), chain, spec,
                   _bic(problem.cost((base - yy)[use]), int(use.sum()), 0), problem=problem)
        if not fit.success:
            raise RuntimeError(f"{spec.name}: {fit.message}")
        chain = [(s, v) for s, v, _ in fit.joint] + [(spec, fit.values)]
    x = np.array(fit.x_all)
    lo = np.concatenate([np.array(s.lower, dtype=float) for s, _ in chain])
    hi = np.concatenate([np.array(s.upper, dtype=float) for s, _ in chain])
    se = np.concatenate([np.array(e, dtype=float) for _, _, e in fit.joint]
                        + [np.array([e for _, e in fit.params.values()])])
    ivals = profile_intervals(problem, chain, x, lo, hi, se, level, inflation)
    out, i = [], 0
    for spec, values in chain:
        k = len(spec.params)
        out.append((spec, values, tuple(se[i:i + k]), ivals[i:i + k]))
        i += k
    return out


# --- the generic fallback -----------------------------------------------------------------

def _fallback(exp, problem, base_bic, base_held, notes, all_fits, opts, noise2):
    """Generic fallback: a B-spline correction in the covariate the residual follows most.

    The covariate is chosen by the residual's rank correlation or, for a
    non-monotone dependence, by the variance a binned mean of the residual
    explains (p < 1e-3 either way). Accepted under the same tests as a named
    candidate."""
    pred, y, use = problem.pred, problem.y, problem.use
    base = pred.predict()
    r = y - base
    best_col, best_rho, best_score = None, 0.0, 0.0
    for c in exp.covariates:
        z, rr = exp.data[c][use], r[use]
        if np.ptp(z) == 0:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rho, p_rho = stats.spearmanr(z, rr)
        bins = np.quantile(z, np.linspace(0, 1, 11))
        groups = [rr[(z >= a) & (z <= b)] for a, b in zip(bins[:-1], bins[1:])]
        groups = [g for g in groups if g.size > 2]
        _, p_anova = stats.f_oneway(*groups) if len(groups) > 1 else (0.0, 1.0)
        if not np.isfinite(p_rho):
            p_rho = 1.0
        score = max(-math.log10(max(p_rho, 1e-300)), -math.log10(max(p_anova, 1e-300)))
        if min(p_rho, p_anova) < 1e-3 and score > best_score:
            best_col, best_rho, best_score = c, rho, score
    if best_col is None:
        return None
    z = exp.data[best_col]
    inner = np.quantile(z[use], np.linspace(0, 1, 7)[1:-1])
    knots = tuple(np.concatenate([[z.min()] * 4, inner, [z.max()] * 4]))
    n_coef = len(knots) - 4
    spec = CandidateSpec(f"covariate:{best_col}", tuple(f"spline_{i}" for i in range(n_coef)),
                         (0.0,) * n_coef, (0.01,) * n_coef, (-1.0,) * n_coef, (1.0,) * n_coef,
                         f"smooth correction (cubic B-spline, 5 inner knots) of the measured "
                         f"adhesion in {best_col}: no named extension explains the misfit, but "
                         "it follows this column", covariate=best_col, form="smooth", knots=knots)
    f = _fit(pred, y, use, np.zeros_like(use), [], spec, base_bic, problem=problem,
             base_pred=base)
    f.round = max((g.round for g in all_fits), default=0) + 1
    f.reasons = _judge(f, opts, base_held ** 2, noise2, use)
    f.verdict = "accepted" if not f.reasons else "rejected"
    all_fits.append(f)
    if not f.reasons:
        notes.append(f"no named extension explains the misfit; it follows '{best_col}' "
                     f"(Spearman {best_rho:+.2f}, binned means differ): look there")
        return f
    return None
