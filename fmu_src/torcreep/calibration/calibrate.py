"""Calibrate a product's Table 7 parameters from rig logs, with uncertainties (report 4.3).

The report derives one parameter set per product (Table 7) by hand from SUROS
twin-disc tests under the four conditions of Table 6 and, for three products,
full-scale rig tests, with the twin-disc mass factor of five (Eq. 10, R14); it
gives no uncertainty. :func:`calibrate` fits the whole set jointly across every
log of one product, by weighted least squares (``scipy.optimize.least_squares``,
trust-region reflective with bounds), and says what the logs cannot tell.

Physics: every prediction is the rig predictor of the diagnosis
(:class:`torcreep.diagnosis.diagnose.RepeatedContactPredictor`: Eq. 10 repeated
contact, the measured creepage of each revolution as input, Eq. 2-8) with the
candidate parameter set; nothing is re-derived here.

Method (docs/calibration.md):

1. **Parameters, scaled.** Masses, km2 and the rig factor are fitted as their
   natural logarithms; kp, kc, ki1 and mu_TOR as they are. Bounds keep every
   equation in its range: f_p and f_c (Eq. 5, 6) at least :data:`F_MIN` over the
   logs' pressures and creepages and the calibrated range (R8), 0 <= ki1 <= 0.99
   (Eq. 7), mu_TOR below mu_clean (Eq. 8), masses within wide physical limits.
2. **A priori identifiability** from the conditions present (:func:`a_priori_fixed`):
   kp needs a second contact pressure, kc a second creepage (each varied on its
   own), kx0 a second applied mass, a fitted rig factor a full-scale log beside
   the twin-disc ones. Such a parameter is fixed at its stated default.
3. **Starts** (:func:`search_starts`): quasi-random points in the shape of the
   friction-mass law and the consumption (relative to the applied mass) on the
   first application of the reference-condition logs (f_p = f_c = 1 there), with
   mu_TOR solved in closed form (the prediction is affine in it); the best are
   refined there; each other log's consumption factor (a one-dimensional search)
   gives kp and kc (Eq. 5, 6); the cap kx0 is scanned between the applied masses.
   The global stage (:func:`_valley_grid`): around the best of them, a 7 x 7 grid
   in ln km and ln km2 (a factor 2 apart) with the rest refitted at each node on
   the reference logs' first windows, whose local minima join the starts: the
   applied mass is the only absolute mass in a log, so (km, km2) spans a long
   valley with separate basins that no local fit leaves.
   User starts are fitted beside these; the lowest chi-square wins and every
   start says whether it reached that optimum.
4. **Joint fit** of every free parameter on every log. The low-mass reduction of
   Eq. 7 (ki1, ki2) is a candidate, like a diagnosis extension: tried where the
   fit without it leaves structure in the residuals, and kept only when it lowers
   BIC by more than 10 (Kass and Raftery 1995). With it, the objective is a
   staircase (the mass crosses ki2 at a whole cycle): wide central differences
   and hops between the minima that keep the friction at the step (:func:`hop_basins`).
   Then each log is weighted by its own noise.
5. **A posteriori identifiability** at the optimum (:func:`a_posteriori`): a
   parameter that moves no prediction (a cap the mass never reaches: a flat
   profile) is fixed at its default; one whose standard error is beyond
   :attr:`ParameterSpec.tol` (a null direction of the Jacobian), or a cap within
   three standard errors of the largest mass it could act on, is fixed at its
   default if that does not raise AIC (fixing what the logs support would bias the
   rest beyond their errors); otherwise it stays, flagged.
6. **Uncertainty** (:func:`build_result`): covariance (J^T W J)^-1 s^2 in the fitted
   scale; parameters correlated beyond 0.9 get profile-likelihood errors (the
   others refitted, lmfit's conf_interval idea) and every parameter is widened to
   where chi-square alone rises by 9 on a flat side (a one-sided bound); with
   Eq. 7 the covariance is that of the staircase's envelope, inflated by its
   roughness; and the valley in km is profiled on every log (:func:`valley_profile`,
   ki2 along, the rest refitted): a lower point is adopted, the points within
   chi-square + 9 + two roughnesses (what the treads hide) are reported, distinct
   minima among them as basins, and every error is widened so that its +- 3
   errors span them, each +- 3 errors. Standard errors (for log-scaled parameters
   value x the log-scale error), the correlation matrix, chi-square, reduced
   chi-square, AIC and BIC as lmfit reports them, flags (at a bound, poorly
   determined, correlated, asymmetric, valley), and per-log residuals.

Limits: the grid covers a factor 8 each way in km and km2 around the best start;
a basin beyond it, or one separated along another direction, is found only from a
start there (TESTS.toml [start]; the report's starts table gives each one's
chi-square).
"""

from __future__ import annotations

import math

import numpy as np

from torcreep.calibration.identify import EXCESS_VARIANCE, a_posteriori, a_priori_fixed, excess_variance
from torcreep.calibration.model import (
    FIT_PARAMETERS,
    FixedParameter,
    LogModel,
    clip_values,
    local_fit,
    parameter_specs,
)
from torcreep.calibration.plan import RigLog, TestPlan, rig_logs
from torcreep.calibration.result import CalibrationResult, build_result, log_noise
from torcreep.calibration.search import hop_basins, reference_group, search_starts
from torcreep.calibration.uncertainty import fit_statistics, staircase_roughness, valley_profile
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError
from torcreep.fitting import BIC_THRESHOLD, one_blas_thread
from torcreep.products.catalogue import PRODUCT_KEYS, Product, get_product

__all__ = ["calibrate", "calibrate_plan", "catalogue_entry", "adopt_lower"]

def calibrate(logs, name: str, *, rig_factor: float = DEFAULTS.rig_factor,
              fit_rig_factor: bool = False, fixed: dict | None = None, starts=None,
              search: bool = True, profiles: bool = True, valley: bool = True,
              distribution: dict | None = None,
              description: str = "", type: str = "", progress=None) -> CalibrationResult:
    """Fit a product's Table 7 parameters jointly to rig logs (see the module docstring).

    Parameters
    ----------
    logs : list of (str, Experiment) or of RigLog
        Twin-disc and full-scale logs of one product (``torcreep diagnose``
        formats); the label names each in the report.
    name : str
        Name of the product being calibrated.
    rig_factor : float
        Twin-disc applied-mass factor, fixed or the start of its fit (R14). [-]
    fit_rig_factor : bool
        Fit the rig factor (needs a full-scale log beside the twin-disc ones).
    fixed : dict, optional
        Parameters held at given values. [SI]
    starts : list of dict, optional
        Start points (SI, any subset of :data:`FIT_PARAMETERS`; the rest from
        the defaults). Each is fitted beside the search and reported: whether
        it reached the optimum.
    search : bool
        Start from the data-driven search (step 3 of the method); False uses
        only ``starts``.
    profiles : bool
        Profile-likelihood errors for parameters correlated beyond
        :data:`PROFILE_CORRELATION` (step 6; a few seconds more).
    valley : bool
        Where Eq. 7 acts, profile chi-square along the valley of km (ki2 along, the
        rest refitted, :func:`valley_profile`): a lower minimum on it is adopted, the
        minima within chi-square + 9 + two roughnesses of the staircase are reported as
        basins and every parameter's error is widened to span the points within that
        (step 6).
    distribution : dict, optional
        Table 8's k(m, N) constants for the entry; default FM-A's (R3).
    description, type : str
        Free text for the entry.
    progress : callable, optional
        Called with a short message at each step.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ValueError
        A field survey among the logs, no application in any log, a fixed or
        start value outside its bounds or of an unknown name, no start at all.
    """
    with one_blas_thread():  # tall, thin least-squares problems: threads cost CPU
        return _calibrate(logs, name, rig_factor, fit_rig_factor, fixed, starts, search,
                          profiles, valley, distribution, description, type, progress)


def _calibrate(logs, name, rig_factor, fit_rig_factor, fixed, starts, search, profiles,
               valley, distribution, description, type, progress) -> CalibrationResult:
    say = progress or (lambda msg: None)
    logs = list(logs)
    if logs and not isinstance(logs[0], RigLog):
        logs = rig_logs(logs, name)
    specs = parameter_specs(logs, rig_factor)
    fixed = _checked_options(fixed, starts, search, specs)
    model = LogModel(logs, _template(name, distribution, description, type), specs)
    fixed_info, free, f_i_auto = _fixed_before_fit(logs, specs, fixed, rig_factor, fit_rig_factor,
                                                   say)
    job = _Fits(model, logs, specs, fixed_info, free, f_i_auto, starts, rig_factor, search, say)
    chosen, best, f_i = _choose_eq7(job)
    free = list(job.mfree_of[chosen])
    values = dict(best["values"])
    if f_i_auto and not f_i["accepted"]:
        values.update(ki1=0.0, ki2=0.0)
    values, cost, profile = _polish(model, values, free, fixed_info, specs, valley, say)
    return _final_result(job, chosen, values, cost, free, f_i, profiles, profile)


def _checked_options(fixed, starts, search: bool, specs: dict) -> dict:
    """The fixed values, checked against the specs; the starts' names checked. [SI]"""
    fixed = dict(fixed or {})
    for k, v in fixed.items():
        if k not in FIT_PARAMETERS:
            raise TorcreepInputError(f"fixed parameter {k!r} is not one of {', '.join(FIT_PARAMETERS)}")
        s = specs[k]
        if not (s.lower <= v <= s.upper or (s.default is not None and v == s.default)):
            raise TorcreepInputError(f"fixed {k} = {v!r} is outside the accepted range "
                                     f"[{s.lower:g}, {s.upper:g}]")
    for j, st in enumerate(starts or [], start=1):
        bad = sorted(set(st) - set(FIT_PARAMETERS))
        if bad:
            raise TorcreepInputError(f"start {j}: {bad[0]!r} is not one of {', '.join(FIT_PARAMETERS)}")
    if not search and not starts:
        raise TorcreepInputError("no start: give starts or allow the search")
    return fixed


def _template(name: str, distribution, description: str, type: str) -> Product:
    """The product every candidate replaces Table 7 of: Table 8's k(m, N) given or FM-A's."""
    dist = {"k_mass_scale": get_product("FM-A").k_mass_scale,
            "k_cycle_scale": get_product("FM-A").k_cycle_scale, "k_transfer": 0.5}
    k_source = "assumed: FM-A's function (no measurement, R3)"
    if distribution:
        dist.update(distribution)
        k_source = "given in the calibration plan"
    return Product(name=name, k0=0.0, km1=1e-6, km2=1.0, kp=0.0, kc=0.0, ki1=0.0, ki2=0.0,
                   mu_TOR=0.15, km=1e-4, kx=1.0, kx0=1.0, description=description,
                   type=type, k_source=k_source, **dist)


def _fixed_before_fit(logs, specs: dict, fixed: dict, rig_factor: float, fit_rig_factor: bool,
                      say):
    """What is fixed before any fit: by the user, and what the conditions cannot identify.

    Returns (fixed_info, free, f_i_auto): name -> FixedParameter, the free parameters
    without ki1 and ki2, and whether Eq. 7 is a candidate (both models fitted, BIC decides).
    """
    fixed_info = {k: FixedParameter(float(v), "fixed by the user") for k, v in fixed.items()}
    if not fit_rig_factor and "rig_factor" not in fixed_info:
        fixed_info["rig_factor"] = FixedParameter(
            float(rig_factor), "fixed (section 4.3.1, R14; fit_rig_factor = false)")
    free = [k for k in FIT_PARAMETERS if k not in fixed_info]
    prior = a_priori_fixed(logs, specs, free, rig_factor, fit_rig_factor)
    for k, info in prior.items():
        say(f"{k}: {info.reason}")
    fixed_info.update(prior)
    free = [k for k in free if k not in fixed_info]
    if ("ki1" in free) != ("ki2" in free):
        raise TorcreepInputError("fix both ki1 and ki2 or neither (Eq. 7 needs both)")
    f_i_auto = "ki1" in free
    if f_i_auto:
        free = [k for k in free if k not in ("ki1", "ki2")]
    return fixed_info, free, f_i_auto


class _Fits:
    """The joint fits of every log, from the search's starts and the user's (step 4).

    ``mfree_of`` maps a model ("without Eq. 7", "with Eq. 7", "with Eq. 7 (fixed)") to its
    free parameters; ``fits`` collects every fit (label, model, values, chi2_unweighted).
    """

    def __init__(self, model, logs, specs, fixed_info, free, f_i_auto, starts, rig_factor,
                 search, say):
        self.model, self.fixed_info, self.specs = model, fixed_info, specs
        self.f_i_auto, self.rig_factor, self.search, self.say = f_i_auto, rig_factor, search, say
        self.ref = reference_group(logs)
        # the grid's scale: the first dose of the reference group's first log
        self.ref_mass = ref_mass = float(logs[self.ref[0]].doses(rig_factor)[0])
        base = dict(k0=ref_mass * 1e-6, km1=ref_mass * 1e-3, km2=0.5, kp=0.0, kc=0.0, ki1=0.0,
                    ki2=0.0, mu_TOR=0.5 * (specs["mu_TOR"].lower + specs["mu_TOR"].upper),
                    km=ref_mass * 0.3, kx=ref_mass, kx0=1.0, rig_factor=float(rig_factor))
        base.update({k: f.value for k, f in fixed_info.items()})
        self.base = base
        self.base_label = ("with Eq. 7 (fixed)"
                           if fixed_info.get("ki1", FixedParameter(0.0, "")).value > 0
                           else "without Eq. 7")
        self.mfree_of = {self.base_label: list(free)}
        if f_i_auto:
            self.mfree_of["with Eq. 7"] = free + ["ki1", "ki2"]
        self.user = []
        for j, st in enumerate(starts or [], start=1):
            v = dict(base, **{k: float(x) for k, x in st.items() if k not in fixed_info})
            with_i = f_i_auto and v.get("ki1", 0.0) > 0 and v.get("ki2", 0.0) > 0
            self.user.append((f"start {j}", "with Eq. 7" if with_i else self.base_label, v))
        self.fits = []
        self.n = sum(lg.y.size for lg in logs)

    def fit_model(self, mlabel: str, force_user: bool = False, do_search: bool = True) -> dict:
        """Fit ``mlabel`` from the search's best start and the user's; the best fit."""
        model, mfree, say = self.model, self.mfree_of[mlabel], self.say
        if self.search and do_search:
            say(f"searching for starts ({mlabel})")
            cands = search_starts(model, self.base, mfree, self.ref, self.ref_mass,
                                  self.rig_factor, with_f_i="ki1" in mfree and mlabel == "with Eq. 7")
            say(f"joint fit of every log ({mlabel}, {len(cands)} start(s))")
            # successive halving: a short fit from each, the best one to convergence
            model.fast = True
            short = [local_fit(model, v, mfree, None, max_nfev=25)[:2] for v in cands]
            model.fast = False
            v = min(short, key=lambda t: t[1])[0]
            fv, cost, _ = local_fit(model, v, mfree, None, max_nfev=120)
            if "ki1" in mfree:
                fv, cost = hop_basins(model, fv, cost, mfree)
            self.fits.append({"label": "search", "model": mlabel, "values": fv,
                              "chi2_unweighted": cost})
        for label, ml, v in self.user:
            if (ml == mlabel and not force_user) or (ml == "with Eq. 7" and force_user):
                if ml != mlabel:
                    v = dict(v, ki1=0.0, ki2=0.0)
                say(f"joint fit of every log ({label})")
                fv, cost, _ = local_fit(model, v, mfree, None, max_nfev=40)
                self.fits.append({"label": label, "model": mlabel, "values": fv,
                                  "chi2_unweighted": cost})
        return min((f for f in self.fits if f["model"] == mlabel),
                   key=lambda f: f["chi2_unweighted"])

    def bic(self, fit: dict) -> float:
        """BIC of a fit from its unweighted chi-square."""
        n = self.n
        return n * math.log(max(fit["chi2_unweighted"], 1e-300) / n) \
            + len(self.mfree_of[fit["model"]]) * math.log(n)


def _choose_eq7(job: _Fits):
    """Fit without Eq. 7, then with it where the residuals leave structure; BIC decides.

    Returns (the chosen model's label, its best fit, the f_i record of the result); where
    Eq. 7 is not kept, ki1 and ki2 are entered in ``job.fixed_info`` with the reason.
    """
    best = job.fit_model(job.base_label)
    chosen = job.base_label
    f_i = {"tried": False, "accepted": False, "delta_bic": None, "excess_variance": None}
    if not job.f_i_auto:
        return chosen, best, f_i
    excess = excess_variance(job.model, best["values"])
    limit = EXCESS_VARIANCE * math.sqrt(5.0 / job.n)
    f_i["excess_variance"] = excess
    if excess <= limit:
        if any(ml == "with Eq. 7" for _, ml, _ in job.user):  # their starts, without Eq. 7
            best = job.fit_model(job.base_label, force_user=True, do_search=False)
        reason = (f"not identifiable: the fit without Eq. 7 leaves no structure to explain "
                  f"(residual variance {100 * excess:+.1f} % over the noise of successive "
                  f"differences; Eq. 7 is tried above {100 * limit:.2g} %); f_i = 1 "
                  "(Table 7's '--')")
    else:
        f_i["tried"] = True
        with_i = job.fit_model("with Eq. 7")
        d_bic = job.bic(with_i) - job.bic(best)
        f_i["delta_bic"] = d_bic
        if d_bic < -BIC_THRESHOLD:
            f_i["accepted"] = True
            chosen, best = "with Eq. 7", with_i
        reason = (f"not identifiable: adding Eq. 7 changes BIC by {d_bic:+.1f} (kept only "
                  f"below -{BIC_THRESHOLD:g}); f_i = 1 (Table 7's '--')")
    if not f_i["accepted"]:
        for k in ("ki1", "ki2"):
            job.fixed_info[k] = FixedParameter(0.0, reason, job.specs[k].needs)
    return chosen, best, f_i


def _polish(model: LogModel, values: dict, free: list, fixed_info: dict, specs: dict,
            valley: bool, say):
    """Weight each log by its own noise, polish, fix what the optimum cannot identify (step
    5) and, where Eq. 7 acts, profile the valley in km (a lower point on it adopted once).

    Returns (values, cost, profile or None); ``free`` and ``fixed_info`` are updated.
    """
    model.weights = 1.0 / log_noise(model, values, len(free))
    values, cost, _ = local_fit(model, values, free, None, max_nfev=100)
    say("identifiability at the optimum")
    values, cost = a_posteriori(model, values, cost, free, fixed_info, specs, say)
    model.weights = 1.0 / log_noise(model, values, len(free))
    values, cost, _ = local_fit(model, values, free, None, max_nfev=50)
    profile = None
    if valley and "km" in free and values.get("ki1", 0.0) > 0.0:
        say("valley profile in km")
        for _ in range(2):  # a lower point on the profile is adopted once, and profiled again
            profile = valley_profile(model, values, free,
                                     allow=2.0 * staircase_roughness(model, values, free))
            if profile["better"] is None:
                break
            values, cost, _ = local_fit(model, profile["better"], free, None, max_nfev=50)
            say(f"valley profile: a lower minimum at km = {values['km']:.4g} kg, adopted")
    return values, cost, profile


def _final_result(job: _Fits, chosen: str, values: dict, cost: float, free: list, f_i: dict,
                  profiles: bool, profile) -> CalibrationResult:
    """The result (step 6), refitted once from a lower point the profile errors meet."""
    model, say = job.model, job.say
    adopted = []
    for attempt in range(2):
        # starts: each one's optimum against the final one (same weights)
        chi2, aic, bic = fit_statistics(model, values, free)
        starts_report = []
        for f in job.fits:
            c = model.cost(f["values"])
            starts_report.append({"label": f["label"], "model": f["model"], "chi2": c,
                                  "reached": bool(f["model"] == chosen
                                                  and c <= chi2 * (1 + 1e-3) + 1.0),
                                  "values": {k: float(f["values"][k])
                                             for k in job.mfree_of[f["model"]]}})
        result = build_result(model, values, free, job.fixed_info, job.specs, f_i, starts_report,
                              (chi2, aic, bic), profiles, profile, extra_notes=adopted)
        low = result.profile_lower
        if low is None:
            return result
        if attempt == 1:  # once is enough: say so rather than chase it
            result.notes.append(f"the profile errors met a point lower again by "
                                f"{-low['delta']:.3g} in chi-square (with {low['parameter']} "
                                "held); not refitted a second time")
            return result
        say("profile errors: a lower point, refitted")
        values, cost, better, note = adopt_lower(model, values, cost, free, low)
        adopted.append(note)
        if not better:
            result.notes.insert(0, note)
            return result
        say(note)
        if profile is not None:  # the valley was profiled around the old optimum
            profile = valley_profile(model, values, free,
                                     allow=2.0 * staircase_roughness(model, values, free))
    return result


def adopt_lower(model: LogModel, values: dict, cost: float, free: list, low: dict):
    """Refit from a lower point the profile errors met; adopt the refit where it is lower.

    Parameters
    ----------
    model : LogModel
        At the fit's weights.
    values : dict
        The optimum so far, of objective ``cost``. [SI]
    cost : float
        Its objective (chi-square with the fit's weights). [-]
    free : list of str
    low : dict
        :attr:`CalibrationResult.profile_lower`: ``values``, ``delta``, ``parameter``.

    Returns
    -------
    (values, cost, adopted, note)
        The refit and its objective where adopted (else ``values``, ``cost``), whether,
        and a sentence for the report.
    """
    v, c, _ = local_fit(model, clip_values(model, low["values"], free), free, None,
                         max_nfev=50)
    where = (f"the profile errors (with {low['parameter']} held) met chi-square lower by "
             f"{-low['delta']:.3g}")
    if c < cost - 1e-9 * max(abs(cost), 1.0):
        moved = ", ".join(f"{k} {values[k]:.4g} -> {v[k]:.4g}" for k in free
                          if abs(v[k] - values[k]) > 1e-3 * max(abs(values[k]), 1e-300))
        return v, c, True, (f"{where}; refitted from there and adopted: chi-square lower by "
                            f"{cost - c:.3g}" + (f" ({moved})" if moved else "")
                            + "; the errors are those around it")
    return values, cost, False, (f"{where}; refitted from there, it ended at "
                                 f"{c - cost:+.3g}: the optimum kept")
def calibrate_plan(plan: TestPlan, progress=None) -> CalibrationResult:
    """:func:`calibrate` with the options of a TESTS.toml (:func:`load_tests`)."""
    return calibrate(plan.logs, plan.name, rig_factor=plan.rig_factor,
                     fit_rig_factor=plan.fit_rig_factor, fixed=plan.fixed,
                     starts=[plan.start] if plan.start else None,
                     distribution=plan.distribution or None, description=plan.description,
                     type=plan.type, progress=progress)
def catalogue_entry(result: CalibrationResult, source: str = "") -> dict:
    """The TOML document of product.toml: one catalogue entry plus its uncertainty.

    ``[products."NAME".stderr]`` holds one standard error per fitted parameter
    (same units as the values); ``[products."NAME".correlation]`` the
    correlation matrix in the fitted scale (``parameters``, ``scale``,
    ``matrix``); ``[products."NAME".calibration]`` how it was made. The
    catalogue loader validates these tables and otherwise ignores them.
    """
    from torcreep import __version__

    p = result.product
    table = {"description": p.description or f"calibrated by torcreep calibrate from "
                                              f"{len(result.logs)} rig logs",
             "type": p.type or "calibrated"}
    for k in PRODUCT_KEYS:
        table[k] = float(getattr(p, k))
    table["k_source"] = p.k_source
    table["stderr"] = {k: float(v) for k, v in result.stderr.items()
                       if k in PRODUCT_KEYS and math.isfinite(v)}
    table["correlation"] = {
        "parameters": list(result.free),
        "scale": ["log" if result.specs[k].log else "linear" for k in result.free],
        "matrix": [[float(0.0 if not np.isfinite(x) else round(x, 6)) for x in row]
                   for row in result.correlation]}
    table["calibration"] = {
        "source": source, "torcreep_version": __version__,
        "fitted": list(result.free),
        "fixed": {k: f.reason for k, f in result.fixed.items()},
        "rig_factor": float(result.values["rig_factor"]),
        "rig_factor_stderr": float(result.stderr.get("rig_factor", 0.0)),
        "logs": [lg.label for lg in result.logs], "rows": result.n, "chi2": result.chi2,
        "reduced_chi2": result.redchi, "aic": result.aic, "bic": result.bic,
        "chi2_unit": "each log's white noise (successive differences of its residuals)",
        "misfit": result.misfit,
        "misfit_logs": [lg.label for lg in result.logs if lg.misfit],
        "log_reduced_chi2": {lg.label: float(lg.redchi) for lg in result.logs}}
    if result.valley is not None:
        vl = result.valley
        table["calibration"]["valley"] = {
            "profiled": "km (ki2 along, the rest refitted)",
            "threshold_delta_chi2": vl["threshold"], "roughness_allowance": vl["allowance"],
            "open_sides": list(vl["open"]), "error_factors": dict(vl["widened"]),
            "would_pin_km": vl["needs"],
            "basins": [{"delta_chi2": b["delta_chi2"], **b["values"]} for b in vl["basins"]]}
    units = {k: (si if si != "1" else "1") for k, (si, *_r) in PRODUCT_KEYS.items()}
    return {"format": 1, "units": units, "products": {p.name: table}}
