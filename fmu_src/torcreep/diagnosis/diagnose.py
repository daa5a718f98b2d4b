"""Diagnosis of measured data: what the simulation gets wrong, why, and how much an extension gains.

The baseline model simulates the experiment; each candidate extension (a
named, physically argued model change with one or two parameters) is fitted
on the training blocks (``scipy.optimize.least_squares`` from a near start,
a far start and the best point of a coarse grid, keeping the best) and scored
on held-out blocks. Candidates are ranked by the
Bayesian information criterion on the training data; one is accepted when
it lowers BIC by more than :data:`BIC_THRESHOLD` (Kass and Raftery 1995:
"very strong" evidence) and lowers the held-out RMSE. Accepted extensions
are added one at a time while each still pays its way; every round refits
the extensions accepted before together with the new candidate.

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
  mu_clean (1 + beta (z - mean z)), or on consumption, x exp(beta (z - mean z)).
- generic fallback ``covariate:<column>`` (form ``smooth``): where no named
  extension is accepted but the residual follows one column, a cubic
  B-spline correction in that column, so the user learns where to look.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from torcreep.diagnosis.candidates import (
    CANDIDATES,
    CandidateSpec,
    Knobs,
    covariate_candidates,
    knobs_from_fits,
    measured_from_true,
    named_candidates,
)
from torcreep.diagnosis.field import FieldPredictor
from torcreep.diagnosis.measured import Experiment
from torcreep.physics.contact import line_contact_half_width, line_contact_load
from torcreep.physics.creep import WheelRailGeometry
from torcreep.physics.polach import PolachParameters
from torcreep.physics.tor import (
    ConsumptionLaw,
    capped_mass,
    clean_friction_drift,
    tor_friction_coefficient,
)
from torcreep.products.catalogue import get_product
from torcreep.sim.twindisc import clean_adhesion, mass_history

__all__ = ["BIC_THRESHOLD", "CandidateSpec", "CANDIDATES", "RepeatedContactPredictor", "predictor_for",
           "FitResult", "Diagnosis", "diagnose", "block_split"]

#: Accept an extension when it lowers BIC by more than this (Kass & Raftery 1995).
BIC_THRESHOLD = 10.0
#: Slip velocity below which Polach's A, B cannot be told from the data. [m/s]
SLIP_VELOCITY_IDENTIFIABLE = 0.05


class RepeatedContactPredictor:
    """Predicts the measured adhesion of a twin-disc or full-scale rig log.

    The log may skip cycles: the model runs every cycle from the first to the
    last, holding each row's conditions until the next row, with each row's
    applied mass added before its cycle.
    """

    def __init__(self, exp: Experiment):
        m = exp.meta
        self.exp = exp
        self.product = get_product(m["product"], m["catalogue"] or None)
        d = exp.data
        cyc = d["cycle"].astype(np.int64)
        self.c0 = int(cyc[0])
        grid = np.arange(self.c0, int(cyc[-1]) + 1)
        self.n_grid = grid.size
        hold = np.searchsorted(cyc, grid, side="right") - 1
        self.obs = cyc - self.c0
        self.weighed = np.zeros(self.n_grid)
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
            self.p_mean = self.Q / (math.pi * self.a * self.b)
            self.rig_factor = 1.0  # the report's factor is for the twin-disc only (R14)
        self.p_grid = self.p_mean[hold]
        self.cov_grid = {c: d[c][hold] for c in exp.covariates}
        self.cov_rows = {c: d[c] for c in exp.covariates}
        self.polach = PolachParameters.from_settings(m)
        self.max_slip_velocity = float(np.max(np.abs(self.v * self.cx)))
        self._clean_cache: dict = {}

    def predict(self, knobs: Knobs | dict | None = None) -> np.ndarray:
        """Measured adhesion at every row for a set of extension knobs (:class:`Knobs`)."""
        knobs = Knobs.of(knobs)
        p, pol = self.product, self.polach
        scale = knobs.mass_scale
        applied = self.weighed * self.rig_factor * scale
        law = ConsumptionLaw.of(p, knobs.consumption_exponents)
        f_p, f_c = law.factors(self.p_grid, self.cx_grid, 0.0)
        for col, beta in knobs.cov_consumption:
            z = self.cov_grid[col]
            f_c = f_c * np.exp(beta * (z - z.mean()))
        mu_clean = np.full(len(self.obs), pol.mu0)
        if knobs.drift is not None:
            mu_clean = clean_friction_drift(mu_clean, self.N, knobs.drift, knobs.drift_cycles)
        for col, beta in knobs.cov_mu_clean:
            z = self.cov_rows[col]
            mu_clean = mu_clean * (1.0 + beta * (z - z.mean()))
        mu_clean = np.clip(mu_clean, p.mu_TOR + 1e-6, 2.0)
        polach = knobs.polach(pol)
        mass, _ = mass_history(p, applied, f_p, f_c)
        key = (knobs.drift, knobs.drift_cycles, knobs.cov_mu_clean,
               polach.A, polach.B)
        adh_clean = self._clean_cache.get(key)
        if adh_clean is None:  # the clean curve does not depend on the product mass
            adh_clean = clean_adhesion(self.cx, self.Q, self.a, self.b, self.v, mu_clean, polach,
                                       self.exp.meta["E"], self.exp.meta["nu"])
            if len(self._clean_cache) > 256:
                self._clean_cache.clear()
            self._clean_cache[key] = adh_clean
        mu = tor_friction_coefficient(capped_mass(mass[self.obs], p.kx), mu_clean, p.mu_TOR, p.km)
        return measured_from_true(adh_clean * mu / mu_clean, knobs, self.cov_rows)


def predictor_for(exp: Experiment):
    """The predictor for the experiment's data kind (rig logs or field surveys)."""
    return FieldPredictor(exp) if exp.kind == "field" else RepeatedContactPredictor(exp)


def block_split(n: int, blocks: int = 10, held_out=(2, 5, 8)) -> np.ndarray:
    """Boolean mask of held-out rows: contiguous blocks, never random rows.

    The rows (in cycle or pass order) are cut into ``blocks`` equal blocks;
    blocks ``held_out`` (0-based; default the 3rd, 6th and 9th, 30 %) are held out.
    """
    edges = np.linspace(0, n, blocks + 1).astype(int)
    mask = np.zeros(n, dtype=bool)
    for b in held_out:
        mask[edges[b]:edges[b + 1]] = True
    return mask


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

    def as_dict(self) -> dict:
        return {"name": self.name, "form": self.form, "round": self.round,
                "description": self.description,
                "delta_bic": self.delta_bic, "bic": self.bic, "train_rmse": self.train_rmse,
                "heldout_rmse": self.heldout_rmse, "fit_succeeded": self.success,
                "message": self.message, "flags": self.flags,
                "params": {k: {"value": v, "stderr": e} for k, (v, e) in self.params.items()}}


def _bic(rss: float, n: int, k: int) -> float:
    return n * math.log(max(rss, 1e-300) / n) + k * math.log(n)


def _fit(pred, y, train, held, accepted, spec: CandidateSpec, base_bic: float) -> FitResult:
    """Fit ``spec`` together with the accepted extensions (all refitted jointly)."""
    chain = list(accepted) + [(spec, None)]
    sizes = [len(s.params) for s, _ in chain]
    n_tr = int(train.sum())
    k_total = sum(sizes)
    lo_b = np.concatenate([np.array(s.lower, dtype=float) for s, _ in chain])
    hi_b = np.concatenate([np.array(s.upper, dtype=float) for s, _ in chain])
    prior = np.concatenate([np.array(v, dtype=float) for _, v in accepted]) if accepted \
        else np.zeros(0)

    def split(x):
        out, i = [], 0
        for (s, _), k in zip(chain, sizes):
            out.append((s, tuple(x[i:i + k])))
            i += k
        return out

    def resid(x):
        with np.errstate(all="ignore"):
            r = pred.predict(knobs_from_fits(split(x)))[train] - y[train]
        return np.where(np.isfinite(r), r, 1e3)

    def local(start_new):
        x0 = np.clip(np.concatenate([prior, np.array(start_new, dtype=float)]), lo_b + 1e-12,
                     hi_b - 1e-12)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return least_squares(resid, x0, bounds=(lo_b, hi_b), x_scale="jac", method="trf",
                                 max_nfev=400)

    runs, starts = [], {}
    try:
        grid = _grid_start(lambda xn: resid(np.concatenate([prior, xn])), spec)
        for label, start in (("near", spec.near), ("far", spec.far), ("grid", grid)):
            if start is None:
                continue
            r = local(start)
            starts[label] = r
            runs.append(r)
    except Exception as exc:  # an optimiser failure is reported, never a finding
        return FitResult(spec.name, spec.form, spec.description, {}, math.inf, math.inf,
                         math.nan, math.nan, False, f"optimiser failed: {exc}", spec=spec)
    ok = [r for r in runs if r.success and np.all(np.isfinite(r.x)) and np.isfinite(r.cost)]
    if not ok:
        msg = "; ".join(r.message for r in runs)
        return FitResult(spec.name, spec.form, spec.description, {}, math.inf, math.inf,
                         math.nan, math.nan, False, f"optimiser failed: {msg}", spec=spec)
    best = min(ok, key=lambda r: r.cost)
    rss = 2.0 * best.cost
    bic = _bic(rss, n_tr, k_total)
    full = pred.predict(knobs_from_fits(split(best.x)))
    held_rmse = float(np.sqrt(np.mean((full[held] - y[held]) ** 2)))
    J = best.jac
    dof = max(n_tr - k_total, 1)
    try:
        cov = np.linalg.inv(J.T @ J) * rss / dof
        se_all = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se_all = np.full(k_total, math.inf)
    k_new = len(spec.params)
    x_new, se = best.x[-k_new:], se_all[-k_new:]
    lo, hi = lo_b[-k_new:], hi_b[-k_new:]
    at_bound = [p for p, x, a, b in zip(spec.params, x_new, lo, hi)
                if abs(x - a) <= 1e-6 * max(1, abs(a)) or abs(x - b) <= 1e-6 * max(1, abs(b))]

    def reached(label):
        r = starts.get(label)
        return bool(r is not None and r.success and r.cost <= best.cost * (1 + 1e-6) + 1e-14)

    flags = {"at_bound": at_bound, "near_start_reached_optimum": reached("near"),
             "far_start_reached_optimum": reached("far")}
    f = FitResult(spec.name, spec.form, spec.description,
                  {p: (float(x), float(e)) for p, x, e in zip(spec.params, x_new, se)},
                  bic, bic - base_bic, float(np.sqrt(rss / n_tr)), held_rmse, True,
                  best.message, flags, spec=spec, values=tuple(float(v) for v in x_new))
    # the refitted values and standard errors of the extensions accepted before
    f.joint = []
    i = 0
    for (s, _), k in zip(chain[:-1], sizes[:-1]):
        f.joint.append((s, tuple(float(v) for v in best.x[i:i + k]),
                        tuple(float(e) for e in se_all[i:i + k])))
        i += k
    return f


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
    candidates: list  # FitResult of every round, in order
    accepted: list  # FitResult, in order of acceptance
    baseline_train_rmse: float
    baseline_heldout_rmse: float
    extended_heldout_rmse: float
    misfit: dict
    held_out: np.ndarray
    y: np.ndarray
    baseline: np.ndarray
    extended: np.ndarray
    notes: list

    def as_dict(self) -> dict:
        return {"cause": self.cause, "causes": self.causes,
                "bic_threshold": BIC_THRESHOLD,
                "baseline_heldout_rmse": self.baseline_heldout_rmse,
                "extended_heldout_rmse": self.extended_heldout_rmse,
                "baseline_train_rmse": self.baseline_train_rmse,
                "misfit": self.misfit, "notes": self.notes,
                "candidates": [c.as_dict() for c in self.candidates],
                "extensions": [{"name": c.name, "form": c.form,
                                "params": {k: v for k, (v, _) in c.params.items()}}
                               for c in self.accepted]}


def _describe_misfit(exp, y, base, train) -> dict:
    r = (y - base)
    idx = exp.data[exp.index_name]
    slope = stats.linregress(idx[train], r[train])
    product_regime = base < exp.meta["mu_clean"] * 0.9
    out = {"bias": float(np.mean(r)), "rmse": float(np.sqrt(np.mean(r ** 2))),
           "trend_per_1000": float(slope.slope * 1000.0), "trend_p_value": float(slope.pvalue),
           "bias_with_product": float(np.mean(r[product_regime])) if product_regime.any() else None,
           "bias_clean": float(np.mean(r[~product_regime])) if (~product_regime).any() else None,
           "covariate_correlation": {}}
    for c in exp.covariates:
        rho, pval = stats.spearmanr(exp.data[c][train], r[train])
        out["covariate_correlation"][c] = {"spearman": float(rho), "p_value": float(pval)}
    return out


def diagnose(exp: Experiment, progress=None) -> Diagnosis:
    """Diagnose a measured experiment (see module docstring)."""
    pred = predictor_for(exp)
    y = exp.data["mu"]
    n = len(y)
    held = block_split(n)
    train = ~held
    notes = []
    base = pred.predict()
    if not np.all(np.isfinite(base)):
        raise ValueError("the baseline simulation gave non-finite values; check the meta file")
    r0 = base - y
    base_bic = _bic(float(np.sum(r0[train] ** 2)), int(train.sum()), 0)
    base_held = float(np.sqrt(np.mean(r0[held] ** 2)))
    specs = named_candidates() + covariate_candidates(exp.covariates)
    specs += getattr(pred, "extra_candidates", [])
    if getattr(pred, "max_slip_velocity", 1.0) < SLIP_VELOCITY_IDENTIFIABLE:
        specs = [s for s in specs if s.name != "falling_friction"]
        notes.append(f"falling_friction not tried: the slip velocity never exceeds "
                     f"{SLIP_VELOCITY_IDENTIFIABLE} m/s, so Polach's A, B cannot be told apart")
    accepted: list = []
    all_fits: list = []
    current_bic, current_held = base_bic, base_held
    while True:
        remaining = [s for s in specs if s.name not in {a.spec.name for a in accepted}]
        if not remaining:
            break
        fits = []
        for s in remaining:
            if progress:
                progress(s.name)
            f = _fit(pred, y, train, held, [(a.spec, a.values) for a in accepted], s, current_bic)
            f.round = len(accepted) + 1
            fits.append(f)
        all_fits.extend(fits)
        good = [f for f in fits if f.success and f.delta_bic < -BIC_THRESHOLD
                and f.heldout_rmse < current_held]
        if not good:
            break
        best = min(good, key=lambda f: f.bic)
        for earlier, (_, values, errors) in zip(accepted, best.joint):
            earlier.values = values  # refitted jointly with the new extension
            earlier.params = {p: (v, e) for p, v, e in zip(earlier.spec.params, values, errors)}
        accepted.append(best)
        current_bic, current_held = best.bic, best.heldout_rmse
    if not accepted:
        smooth = _fallback(exp, pred, y, train, held, base_bic, base_held, notes, all_fits)
        if smooth is not None:
            accepted.append(smooth)
            current_held = smooth.heldout_rmse
    extended = pred.predict(knobs_from_fits([(a.spec, a.values) for a in accepted])) if accepted else base
    causes = [a.name for a in accepted]
    return Diagnosis(cause=causes[0] if causes else "none", causes=causes, candidates=all_fits,
                     accepted=accepted,
                     baseline_train_rmse=float(np.sqrt(np.mean(r0[train] ** 2))),
                     baseline_heldout_rmse=base_held, extended_heldout_rmse=current_held,
                     misfit=_describe_misfit(exp, y, base, train), held_out=held, y=y,
                     baseline=base, extended=extended, notes=notes)


def _fallback(exp, pred, y, train, held, base_bic, base_held, notes, all_fits):
    """Generic fallback: a B-spline correction in the covariate the residual follows most.

    The covariate is chosen by the residual's rank correlation or, for a
    non-monotone dependence, by the variance a binned mean of the residual
    explains (p < 1e-3 either way)."""
    r = y - pred.predict()
    best_col, best_rho, best_score = None, 0.0, 0.0
    for c in exp.covariates:
        z, rr = exp.data[c][train], r[train]
        rho, p_rho = stats.spearmanr(z, rr)
        bins = np.quantile(z, np.linspace(0, 1, 11))
        groups = [rr[(z >= a) & (z <= b)] for a, b in zip(bins[:-1], bins[1:])]
        groups = [g for g in groups if g.size > 2]
        _, p_anova = stats.f_oneway(*groups) if len(groups) > 1 else (0.0, 1.0)
        score = max(-math.log10(max(p_rho, 1e-300)), -math.log10(max(p_anova, 1e-300)))
        if min(p_rho, p_anova) < 1e-3 and score > best_score:
            best_col, best_rho, best_score = c, rho, score
    if best_col is None:
        return None
    z = exp.data[best_col]
    inner = np.quantile(z[train], np.linspace(0, 1, 7)[1:-1])
    knots = tuple(np.concatenate([[z.min()] * 4, inner, [z.max()] * 4]))
    n_coef = len(knots) - 4
    spec = CandidateSpec(f"covariate:{best_col}", tuple(f"spline_{i}" for i in range(n_coef)),
                         (0.0,) * n_coef, (0.01,) * n_coef, (-1.0,) * n_coef, (1.0,) * n_coef,
                         f"smooth correction (cubic B-spline, 5 inner knots) of the measured "
                         f"adhesion in {best_col}: no named extension explains the misfit, but "
                         "it follows this column", covariate=best_col, form="smooth", knots=knots)
    f = _fit(pred, y, train, held, [], spec, base_bic)
    all_fits.append(f)
    if f.success and f.delta_bic < -BIC_THRESHOLD and f.heldout_rmse < base_held:
        notes.append(f"no named extension explains the misfit; it follows '{best_col}' "
                     f"(Spearman {best_rho:+.2f}, binned means differ): look there")
        return f
    return None
