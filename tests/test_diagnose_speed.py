"""What makes a long log's diagnosis fast (issue 20 point 5) gives the numbers it replaces.

bench/bench_diagnose.py and bench/bench_calibrate.py measure the CPU time; here each
shortcut is checked against the plain computation it stands for: the predictor of a
subset of rows against the predictor of every row at those rows (bit for bit: the same
operations on the same values), Eq. 5 and 6 on the distinct test conditions against the
same law on every cycle (bit for bit), the contact-mass cache (keyed on what Eq. 10 and 4
use) against a fresh predictor, and a fit searched on a thinned subset and polished on
every row against the same fit on every row (the same optimum, to least_squares'
tolerance).
"""

import dataclasses

import numpy as np
import pytest

from torcreep.diagnosis.candidates import named_candidates
from torcreep.diagnosis.diagnose import (
    RepeatedContactPredictor,
    _bic,
    _fit,
    _Problem,
    rotating_folds,
    thinned_rows,
)
from torcreep.diagnosis.synthetic import make_experiment
from torcreep.physics.tor import ConsumptionLaw

TRUTH = {"drift": 0.05, "drift_cycles": 1500.0, "mass_scale": 0.7}


@pytest.fixture(scope="module")
def case():
    exp = make_experiment("twin-disc", TRUTH, 0.005, seed=4, n=4000)
    return exp, RepeatedContactPredictor(exp)


@pytest.mark.parametrize("knobs", [{}, TRUTH, {"exp_pressure": 1.5, "exp_creepage": 0.7,
                                               "gain": 1.1, "offset": 0.01}])
def test_subset_predictor_is_the_full_prediction_at_its_rows(case, knobs):
    exp, pred = case
    rows = np.sort(np.random.default_rng(1).choice(len(exp), 700, replace=False))
    sub = pred.subset(rows)
    # reference: a fresh predictor of every row, taken at those rows (exact: same operations)
    full = RepeatedContactPredictor(exp).predict(knobs)[rows]
    assert np.array_equal(sub.predict(knobs), full)
    assert np.array_equal(sub.predict(knobs), full)  # from the caches


def test_factors_on_distinct_conditions_are_the_law_on_every_cycle(case):
    _, pred = case
    for law in (ConsumptionLaw.of(pred.product), ConsumptionLaw(2.0, -0.5),
                ConsumptionLaw.of(pred.product, (1.7, 0.6))):
        f_p, f_c = law.factors(pred.p_grid, pred.cx_grid, 0.0)  # reference: every cycle
        g_p, g_c = pred._factors(law)
        assert np.array_equal(g_p, np.broadcast_to(f_p, g_p.shape))
        assert np.array_equal(g_c, np.broadcast_to(f_c, g_c.shape))


def test_mass_cache_follows_the_product(case):
    exp, _ = case
    pred = RepeatedContactPredictor(exp)
    base = pred.product
    pred.predict(TRUTH)
    for change in ({"mu_TOR": 0.2, "km": 3e-4}, {"km2": 2.0}, {"kx": 1e-5}):
        other = dataclasses.replace(base, **change)
        pred.product = other
        # reference: a predictor made for that product, nothing cached
        fresh = RepeatedContactPredictor(exp, product=other).predict(TRUTH)
        assert np.array_equal(pred.predict(TRUTH), fresh), change


def test_thinned_rows_cover_the_log_without_a_stride():
    exp = make_experiment("twin-disc", {}, 0.005, seed=1, n=3000)
    pred = RepeatedContactPredictor(exp)
    use = exp.use.copy()
    assert thinned_rows(pred, use) is None  # below THIN_FROM rows: no thinning
    sub, idx = thinned_rows(pred, use, rows=500, min_rows=0)
    assert idx.size == 500 and np.all(np.diff(idx) > 0) and np.all(use[idx])
    step = np.diff(idx)
    assert step.min() < 6 < step.max()  # one row drawn from each run of 6: no fixed stride
    assert np.array_equal(sub.predict(), pred.predict()[idx])


@pytest.mark.parametrize("name", ["clean_friction_drift", "applied_mass_scale"])
def test_thinned_fit_reaches_the_optimum_of_every_row(case, name):
    exp, pred = case
    y = np.asarray(exp.data["mu"], dtype=float)
    use = exp.use & np.isfinite(y)
    folds = rotating_folds(exp)
    base = pred.predict()
    spec = next(s for s in named_candidates() if s.name == name)
    fits = []
    for thin in (None, thinned_rows(pred, use, rows=1000, min_rows=0)):
        problem = _Problem(pred, y, use, use, folds, max_starts=2, thin=thin)
        base_bic = _bic(problem.cost((base - y)[use]), int(use.sum()), 0)
        fits.append(_fit(pred, y, use, np.zeros_like(use), [], spec, base_bic,
                         problem=problem, base_pred=base))
    plain, thinned = fits
    assert plain.success and thinned.success
    for p in spec.params:
        v0, se = plain.params[p]
        v1, se1 = thinned.params[p]
        # least_squares stops where a step lowers the cost by under ftol = 1e-8 of it; on
        # this misfit (a drift standing in for a mass scale: RMSE 13 x the noise, a flat
        # valley) that leaves 1.4 % of a standard error between the two (measured): 5 %
        assert abs(v1 - v0) <= 0.05 * se, (p, v0, v1, se)
        assert se1 == pytest.approx(se, rel=1e-3)
    # the same RSS to least_squares' ftol (1e-8, relative): BIC n log(RSS / n) within 0.05
    assert thinned.train_rmse == pytest.approx(plain.train_rmse, rel=1e-7)
    assert thinned.delta_bic == pytest.approx(plain.delta_bic, abs=0.05)
    assert thinned.heldout_rmse == pytest.approx(plain.heldout_rmse, rel=1e-5)
