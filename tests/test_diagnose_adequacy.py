"""A diagnosis that knows when it does not know (issue 11).

Blind cases from this suite's own generator (tests/blind_cases.py, written
from the equations, independently of torcreep.diagnosis), scored: the exact
set of causes in every case, no false positive in the null and decoy cases,
``unexplained`` where the effect is outside the candidates, parameters within
their intervals. Then: the coverage of the 95 % intervals on synthetic truth,
rotating folds against a creepage schedule aligned with the old fixed blocks,
the model-free noise estimate, and logs as they come.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import blind_cases as bc  # noqa: E402
from torcreep.cli import main  # noqa: E402

# The blind field surveys run light wheels whose mean contact pressure (696-877 MPa)
# lies partly below the range Eq. 5 was calibrated on (707-1414 MPa, R8): the
# warning is intended there and its text is tested in test_field.py and test_tor.py.
pytestmark = pytest.mark.filterwarnings("ignore::torcreep.CalibrationRangeWarning")
from torcreep.diagnosis.diagnose import diagnose, predictor_for  # noqa: E402
from torcreep.diagnosis.measured import load_experiment  # noqa: E402

NOISE = 0.005  # measurement noise of the blind logs, unless a case says otherwise [-]


@pytest.mark.slow  # ~8-10 s: in CI's slow run, keeping the default suite under 10 min
def test_generator_reproduces_the_baseline_independently(tmp_path):
    # The blind generator is a second implementation of the model: without noise and
    # with an effect switched on through both, it and the diagnosis's predictor agree
    # to the CSV's 10 significant digits (5e-11 on values ~0.3): a wrong reading in
    # either would show here, not as a mysterious blind-case failure.
    for kind, eff, knobs in [
        ("twin-disc", {"drift": (0.05, 300.0), "exps": (2.0, 0.5), "mass_scale": 0.6},
         {"drift": 0.05, "drift_cycles": 300.0, "exp_pressure": 2.0, "exp_creepage": 0.5,
          "mass_scale": 0.6}),
        ("full-scale", {"falling": (0.5, 1.5), "gain": (1.1, 0.01)},
         {"polach_A": 0.5, "polach_B": 1.5, "gain": 1.1, "offset": 0.01})]:
        csv, toml, _, _ = bc.make_rig_case(bc.Case("g", kind, eff, noise=0.0, n=900), tmp_path)
        exp = load_experiment(csv, toml)
        np.testing.assert_allclose(predictor_for(exp).predict(knobs), exp.data["mu"], atol=2e-10)
    csv, toml, _, _ = bc.make_field_case(bc.Case("f", "field", {"wander": 0.4, "drift": (0.04, 15.0)},
                                                 noise=0.0, covariates=()), tmp_path)
    exp = load_experiment(csv, toml)
    np.testing.assert_allclose(predictor_for(exp).predict(
        {"wander": 0.4, "drift": 0.04, "drift_cycles": 15.0}), exp.data["mu"], atol=2e-10)
    # lanes across the rail head with edge transfer on a curve (the blind generator's own
    # lane loop against the diagnosis's lane simulator through the edge_transfer knob)
    csv, toml, _, _ = bc.make_field_case(bc.Case("l", "field", {"edge_share": 0.04}, noise=0.0,
                                                 covariates=(), fmt=CURVE_FMT), tmp_path)
    exp = load_experiment(csv, toml)
    np.testing.assert_allclose(predictor_for(exp).predict(
        {"position": (("edge_transfer", (0.04,)),)}), exp.data["mu"], atol=2e-10)


# --- the blind cases -----------------------------------------------------------------------

def _curvature(x):
    """A curve of radius 400 m from 60 m to 110 m (1/R in 1/m), tangent elsewhere."""
    return np.where((x >= 60.0) & (x <= 110.0), 1.0 / 400.0, 0.0)


def _step(proto):  # friction dips by 0.02 in cycles 1200-1499: nothing in the candidate list
    return np.where((proto["cycle"] >= 1200) & (proto["cycle"] < 1500), -0.02, 0.0)


def _wave(proto):  # a slow oscillation in cycles (rig vibration), not in any column
    return 0.012 * np.sin(2 * np.pi * proto["cycle"] / 700.0)


def _aligned_schedule(cyc):
    """Creepage 5 % only in the 3rd, 6th and 9th tenth of the log (the old held-out blocks)."""
    tenth = (cyc * 10) // cyc.size
    lv = np.array([0.005, 0.01, 0.02])[(cyc // 100) % 3]
    return np.where(np.isin(tenth, (2, 5, 8)), 0.05, lv)


def _flags_outliers(d, exp):
    # most injected outliers (|o| >= 0.05 = 10 noise) are flagged by row
    flagged = {r["row"] for r in d.flagged}
    injected = {int(i) + 2 for i in exp._outlier_rows}
    assert len(flagged & injected) >= 0.8 * len(injected), (len(flagged & injected), len(injected))


def _lists_dropped(d, exp):
    assert len(d.dropped) == len(exp.dropped) > 0
    assert all(r["action"] == "left out of the fit" for r in d.dropped)


def _warns_between(d, exp):
    assert any("falls between logged cycles" in w for w in d.warnings), d.warnings[:3]


def _window_at_step(d, exp):
    # the systematic window is where the step is (cycles 1200-1499)
    spans = [w["cycle"] for w in d.adequacy["windows"] if "cycle" in w]
    assert any(a <= 1500 and b >= 1200 for a, b in spans), spans


def _far_reach(d, exp):
    s = d.profiles["series"]
    measured, extended = s["measured"]["reach"], s["extended"]["reach"]
    # the product reaches further than any candidate can model (a curve 250-350 m on, past
    # the model's reach of about 100 m in this survey), and windows in position say where
    assert extended is not None and (measured is None or measured > extended + 150.0), (
        measured, extended)
    assert any("x" in w for w in d.adequacy["windows"])


#: A survey's lateral layout (a small curve_reach): tangent 300 m, transition 30 m, then a
#: curve on the high rail, band at 18 mm swaying +-10 mm over 25 m, wander 2 mm.
CURVE_LAYOUT = {"rail": "left", "wander": 0.002, "seed": 3, "segments": [
    {"kind": "tangent", "length": 300.0}, {"kind": "transition", "length": 30.0},
    {"kind": "curve", "length": 1e4, "radius": 350.0, "direction": "right", "y_high": 0.018,
     "sway": 0.010, "sway_wavelength": 25.0}]}
CURVE_FMT = {"length": 800.0, "spacing": 2, "dose": 4.8e-4, "every": 1, "passes": 20,
             "layout": CURVE_LAYOUT}


def _edge_reach(d, exp):
    # the field finding's signature, measured and fitted: friction back within 0.01 of
    # clean on the tangent (first return before 300 m), detected again on the curve to the
    # survey's end; the baseline (no edge transfer) carries product along the tangent only
    s = d.profiles["series"]
    for name in ("measured", "extended"):
        first, spans = s[name]["first_return"], s[name]["detected"]
        assert first is not None and first < 300.0, (name, first)
        assert any(a >= 300.0 and b >= 750.0 for a, b in spans), (name, spans)
    assert abs(s["extended"]["first_return"] - s["measured"]["first_return"]) <= 18.0
    assert not any(a >= 380.0 for a, _ in s["baseline"]["detected"]), s["baseline"]["detected"]


def _level_of(beta, z_ref_truth, col):
    """The candidate's free level at its own reference z0 (the column's median)."""
    return lambda exp: beta * (float(np.median(exp.data[col])) - z_ref_truth)


C = bc.Case
CASES = [
    # null and decoys: no false positive
    C("null_twin_disc_decoys", "twin-disc", covariates=("temperature", "humidity", "decoy"),
      seed=1),
    C("null_full_scale", "full-scale", covariates=("humidity",), seed=2),
    C("null_field", "field", covariates=("temperature",), seed=3),
    # one effect each
    C("gain", "twin-disc", {"gain": (1.15, 0.01)}, {"measurement_gain"},
      truths={("measurement_gain", "gain"): 1.15, ("measurement_gain", "offset"): 0.01}, seed=4),
    C("drift", "twin-disc", {"drift": (0.06, 500.0)}, {"clean_friction_drift"},
      truths={("clean_friction_drift", "drift"): 0.06,
              ("clean_friction_drift", "drift_cycles"): 500.0}, seed=5),
    C("mass_scale", "twin-disc", {"mass_scale": 0.4}, {"applied_mass_scale"},
      truths={("applied_mass_scale", "mass_scale"): 0.4}, seed=6),
    C("consumption_nonlinearity", "twin-disc", {"exps": (3.0, 0.4)},
      {"consumption_nonlinearity"},
      truths={("consumption_nonlinearity", "exp_pressure"): 3.0,
              ("consumption_nonlinearity", "exp_creepage"): 0.4}, seed=7),
    C("falling_friction", "full-scale", {"falling": (0.5, 1.5)}, {"falling_friction"},
      truths={("falling_friction", "polach_A"): 0.5, ("falling_friction", "polach_B"): 1.5},
      covariates=(), seed=8),
    # a covariate whose reference (15 degC) is far from the log's mean (25 degC): its own
    # level takes the offset, no drift or gain beside it
    C("covariate_with_offset", "twin-disc", {"cov_mu": ("temperature", 0.008, 15.0)},
      {"covariate:temperature"},
      truths={("covariate:temperature", "beta"): 0.008,
              ("covariate:temperature", "level"): _level_of(0.008, 15.0, "temperature")},
      seed=9),
    C("covariate_on_consumption", "full-scale", {"cov_cons": ("humidity", 0.03, 60.0)},
      {"covariate:humidity"},
      truths={("covariate:humidity", "beta"): 0.03,
              ("covariate:humidity", "level"): _level_of(0.03, 60.0, "humidity")}, seed=10),
    # two effects, found one at a time
    C("gain_and_drift", "twin-disc", {"gain": (1.12, 0.0), "drift": (0.05, 400.0)},
      {"measurement_gain", "clean_friction_drift"},
      truths={("measurement_gain", "gain"): 1.12, ("clean_friction_drift", "drift"): 0.05,
              ("clean_friction_drift", "drift_cycles"): 400.0}, seed=11),
    # a long log, where a systematic of 0.0005 passes any BIC test: no tiny extra cause
    C("long_log_no_tiny_extras", "twin-disc", {"drift": (0.04, 3000.0)},
      {"clean_friction_drift"}, n=12000, noise=0.004,
      truths={("clean_friction_drift", "drift"): 0.04}, seed=12),
    C("decoy_follows_time", "twin-disc", {"drift": (0.05, 400.0)}, {"clean_friction_drift"},
      covariates=("temperature",), fmt={"temperature_ramp": True}, seed=13),
    # heavy noise, heavy tails
    C("heavy_noise", "twin-disc", {"gain": (1.25, 0.0)}, {"measurement_gain"}, noise=0.02,
      truths={("measurement_gain", "gain"): 1.25}, seed=14),
    C("heavy_tails", "full-scale", {"mass_scale": 0.5}, {"applied_mass_scale"},
      fmt={"heavy_tails": True}, covariates=(),
      truths={("applied_mass_scale", "mass_scale"): 0.5}, seed=15),
    # logs as they come
    C("outliers_robust_loss", "twin-disc", {"mass_scale": 0.4}, {"applied_mass_scale"},
      fmt={"outliers": 0.02}, options={"loss": "soft_l1"},
      truths={("applied_mass_scale", "mass_scale"): 0.4}, check=_flags_outliers, seed=16),
    C("missing_values", "twin-disc", {"drift": (0.06, 500.0)}, {"clean_friction_drift"},
      fmt={"missing": {"mu": 0.02, "p0": 0.005, "humidity": 0.005}},
      options={"drop_missing": True}, check=_lists_dropped,
      truths={("clean_friction_drift", "drift"): 0.06}, seed=17),
    C("irregular_with_applications_file", "twin-disc", {"mass_scale": 0.5},
      {"applied_mass_scale"}, n=3000,
      fmt={"keep_share": 0.4, "applications_file": True, "weighing": 0.03},
      check=_warns_between, truths={("applied_mass_scale", "mass_scale"): 0.5}, seed=18),
    C("time_stamps_semicolons_units", "full-scale", {"falling": (0.5, 1.5)},
      {"falling_friction"}, covariates=("temperature",),
      fmt={"index": "time", "delimiter": ";", "decimal_comma": True, "units": True},
      truths={("falling_friction", "polach_A"): 0.5}, seed=19),
    C("revolution_counts", "twin-disc", {"exps": (2.0, 0.6)}, {"consumption_nonlinearity"},
      fmt={"index": "revolutions", "delimiter": "\t"}, covariates=(),
      truths={("consumption_nonlinearity", "exp_pressure"): 2.0}, seed=20),
    # the old fixed held-out blocks 3, 6, 9 hold every 5 % creepage row
    C("schedule_aligned_with_blocks", "full-scale", {"falling": (0.4, 2.0)},
      {"falling_friction"}, covariates=(), n=3000, fmt={"schedule": _aligned_schedule},
      truths={("falling_friction", "polach_A"): 0.4, ("falling_friction", "polach_B"): 2.0},
      seed=21),
    # effects outside the candidates: "unexplained"
    C("local_step", "twin-disc", {"additive": _step}, unexplained=True, covariates=(),
      n=3000, check=_window_at_step, seed=22),
    C("gain_plus_outside_wave", "twin-disc", {"gain": (1.15, 0.0), "additive": _wave},
      {"measurement_gain"}, unexplained=True, covariates=(), seed=23),
    # field surveys
    C("field_wander", "field", {"wander": 0.4}, {"lateral_wander"}, covariates=(),
      truths={("lateral_wander", "wander"): 0.4}, seed=24),
    C("field_gain_with_decoy", "field", {"gain": (1.15, 0.0)}, {"measurement_gain"},
      covariates=("temperature",), truths={("measurement_gain", "gain"): 1.15}, seed=25),
    C("field_curvature_per_position", "field", {"cov_mu": ("curvature", -40.0, 0.0)},
      {"covariate:curvature"}, covariates=("curvature",),
      fmt={"position_cov": _curvature, "spacing": 2},
      truths={("covariate:curvature", "beta"): -40.0}, seed=26),
    C("field_far_reach", "field", {"tail": (1e-4, 300.0, 50.0)}, unexplained=True, covariates=(),
      fmt={"length": 400.0, "spacing": 5, "dose": 5e-5, "every": 4}, check=_far_reach,
      seed=27),
    # a survey that names its lateral layout (lanes, issue 10): edge transfer on a curve,
    # and the same layout without it (no false positive)
    C("field_edge_transfer_curve", "field", {"edge_share": 0.04}, {"edge_transfer"},
      covariates=(), fmt=CURVE_FMT, truths={("edge_transfer", "edge_share"): 0.04},
      check=_edge_reach, seed=41),
    C("field_layout_null", "field", {"edge_share": 0.0}, covariates=(), fmt=CURVE_FMT,
      seed=42),
]


def _run(case: bc.Case, folder: Path, level=0.999):
    opts = dict(case.options)
    drop = opts.pop("drop_missing", False)
    make = bc.make_field_case if case.kind == "field" else bc.make_rig_case
    csv, toml, apps, proto = make(case, folder)
    exp = load_experiment(csv, toml, drop_missing=drop, applications=apps)
    exp._outlier_rows = proto.get("outlier_rows", [])
    return exp, diagnose(exp, level=level, **opts)


# Scored at 99.9 %: the cases check about 30 parameters against their intervals; at 95 % one
# or two would fall outside by chance alone (and at 99 % one in four runs of the suite), so
# the family is held at about 3 % (Bonferroni); the 95 % coverage itself is tested below.
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_blind_case(case, tmp_path):
    exp, d = _run(case, tmp_path)
    table = [(c.round, c.name, c.form, round(c.delta_bic, 1), round(c.effect, 4),
              round(c.share, 2), c.verdict, c.reasons) for c in d.candidates]
    assert set(d.causes) == set(case.expected), table
    if case.unexplained:
        assert d.cause == "unexplained" and d.adequacy["verdict"] == "unexplained", d.adequacy
    else:
        assert d.adequacy["verdict"] == "adequate", (d.adequacy, table)
        assert d.cause == (d.causes[0] if d.causes else "none")
    for (name, param), truth in case.truths.items():
        value = truth(exp) if callable(truth) else truth
        fit = next(a for a in d.accepted if a.name == name)
        lo, hi = fit.intervals[param]
        assert lo <= value <= hi, (name, param, value, (lo, hi), fit.params[param])
    if case.check is not None:
        case.check(d, exp)


def test_blind_cases_cover_every_failure_of_the_issue():
    names = {c.name for c in CASES}
    assert len(CASES) >= 20
    # null/decoy, tiny extras, covariate offset, per-position covariate, far reach,
    # aligned blocks, local step, NaN, semicolons, time stamps, unlogged applications
    for must in ("null_twin_disc_decoys", "long_log_no_tiny_extras", "covariate_with_offset",
                 "field_curvature_per_position", "field_far_reach",
                 "schedule_aligned_with_blocks", "local_step", "missing_values",
                 "time_stamps_semicolons_units", "irregular_with_applications_file",
                 "field_edge_transfer_curve", "field_layout_null"):
        assert must in names


# --- honest uncertainty -------------------------------------------------------------------

def _coverage(kind, effects, name, truth, n, runs, seed0):
    """Share of ``runs`` seeded logs whose 95 % profile interval holds each true parameter."""
    from torcreep.diagnosis.candidates import named_candidates
    from torcreep.diagnosis.diagnose import fit_extensions

    spec = next(s for s in named_candidates() if s.name == name)
    with_truth = bc.Case("coverage", kind, effects, noise=0.0, n=n, covariates=(),
                         fmt={"every": 200}, seed=seed0)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        csv, toml, _, _ = bc.make_rig_case(with_truth, Path(tmp))
        exp = load_experiment(csv, toml)
    pred = predictor_for(exp)  # one predictor: its caches serve every run
    clean = exp.data["mu"].copy()
    hits = np.zeros(len(truth))
    for k in range(runs):
        y = clean + np.random.default_rng(seed0 * 1000 + k).normal(0.0, NOISE, clean.size)
        ((_, _, _, intervals),) = fit_extensions(pred, y, [spec], level=0.95)
        hits += [lo <= t <= hi for t, (lo, hi) in zip(truth, intervals)]
    return hits / runs


@pytest.mark.slow  # an ensemble (2 x 100 fits, ~25 s here): .ci/run runs it (pytest -m slow)
@pytest.mark.parametrize("name,effects,truth", [
    # nonlinear in drift_cycles: the profile, not the Wald interval, is what should cover
    ("clean_friction_drift", {"drift": (0.05, 300.0)}, (0.05, 300.0)),
    # the mass scale acts through the saturating Eq. 3, 4 and 8
    ("applied_mass_scale", {"mass_scale": 0.5}, (0.5,)),
])
def test_95_percent_intervals_cover_the_truth(name, effects, truth):
    # 100 seeded 600-cycle twin-disc logs each. A calibrated 95 % interval covers in
    # 95 of 100 (binomial sd 2.2): the issue's band 90-99 leaves 2.3 sd below and 1.8 above.
    cover = _coverage("twin-disc", effects, name, truth, n=600, runs=100, seed0=5)
    for c in cover:
        assert 0.90 <= c <= 0.99, cover


def test_rotating_folds_where_the_schedule_aligns_with_the_old_blocks(tmp_path):
    import torcreep.diagnosis.diagnose as dg
    from torcreep.diagnosis.candidates import named_candidates

    case = bc.Case("aligned", "full-scale", {"falling": (0.4, 2.0)}, n=3000, covariates=(),
                   fmt={"schedule": _aligned_schedule}, seed=22)
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    exp = load_experiment(csv, toml)
    cx = exp.data["creepage"]
    # the old split: blocks 3, 6, 9 held out, and with them every row at 5 % creepage
    held = dg.block_split(len(cx))
    assert not np.any(~held & (cx == 0.05))
    # rotating folds: ten contiguous blocks, each held out once, together every row
    folds = dg.rotating_folds(exp)
    assert sorted(set(folds)) == list(range(10))
    assert np.all(np.diff(folds) >= 0) and np.all(np.bincount(folds) == 300)
    # every fold's held-out creepage, load and speed occur in its training rows
    assert dg.fold_coverage(exp, folds) == []
    d = diagnose(exp)
    assert d.causes == ["falling_friction"] and d.adequacy["verdict"] == "adequate"
    fit = d.accepted[0]
    for p, truth in (("polach_A", 0.4), ("polach_B", 2.0)):
        lo, hi = fit.intervals[p]
        assert lo <= truth <= hi, (p, truth, (lo, hi))
    # the old split could not use the 5 % rows: its A is several times less certain
    spec = next(s for s in named_candidates() if s.name == "falling_friction")
    y = exp.data["mu"]
    base_bic = dg._bic(float(np.sum((dg.predictor_for(exp).predict() - y)[~held] ** 2)),
                       int((~held).sum()), 0)
    old = dg._fit(dg.predictor_for(exp), y, ~held, held, [], spec, base_bic)
    assert old.params["polach_A"][1] > 3.0 * fit.params["polach_A"][1]


def test_fold_coverage_names_a_condition_only_one_block_has(tmp_path):
    import torcreep.diagnosis.diagnose as dg

    def once(cyc):  # 5 % creepage in the 4th tenth only
        return np.where((cyc * 10) // cyc.size == 3, 0.05, 0.01)

    case = bc.Case("once", "twin-disc", {}, n=1000, covariates=(), fmt={"schedule": once})
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    exp = load_experiment(csv, toml)
    problems = [c for c in dg.fold_coverage(exp, dg.rotating_folds(exp))
                if c["condition"] == "creepage"]
    assert [c["message"] for c in problems] == [
        "fold 4 (cycles 300-399): creepage 0.05 (100 rows) occurs in no training row: its "
        "prediction is an extrapolation"]
    d = diagnose(exp, intervals=False)
    assert any("fold 4 (cycles 300-399): creepage 0.05" in m for m in d.as_dict()["fold_coverage"])


# --- the noise and the clean curve ---------------------------------------------------------

@pytest.mark.parametrize("kind,sigma", [("twin-disc", 0.005), ("full-scale", 0.02)])
def test_noise_estimate_without_the_model(tmp_path, kind, sigma):
    # The model's signal jumps at every application and condition change; the estimate
    # uses neighbouring rows with equal conditions and no application between them.
    # 2400 rows: the robust scale's relative standard error is about 2 %, so 8 %.
    from torcreep.diagnosis.adequacy import noise_estimate

    case = bc.Case("n", kind, {"mass_scale": 0.6}, noise=sigma, covariates=(), seed=30)
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    est = noise_estimate(load_experiment(csv, toml))
    assert est.sigma == pytest.approx(sigma, rel=0.08) and est.method == "cycles"
    assert est.triples > 2000


def test_noise_estimate_of_a_survey_and_too_few_rows(tmp_path):
    from torcreep.diagnosis.adequacy import noise_estimate

    case = bc.Case("f", "field", {}, noise=0.008, covariates=(), seed=31)
    csv, toml, _, _ = bc.make_field_case(case, tmp_path)
    est = noise_estimate(load_experiment(csv, toml))
    assert est.sigma == pytest.approx(0.008, rel=0.1)  # 960 triples: 2-3 % standard error
    assert est.method == "positions within a pass"
    (tmp_path / "s.csv").write_text("cycle,mu,creepage,p0,speed,applied_mass\n"
                                    + "".join(f"{i},0.5,0.01,1.5e9,0.98,0\n" for i in range(10)))
    (tmp_path / "s.toml").write_text('kind = "twin-disc"\nproduct = "FM-A"\n')
    small = noise_estimate(load_experiment(tmp_path / "s.csv", tmp_path / "s.toml"))
    assert small.sigma is None and small.triples == 8


def test_spikes_are_found_without_the_model():
    from torcreep.diagnosis.adequacy import noise_estimate, spike_rows
    from torcreep.diagnosis.measured import Experiment

    rng = np.random.default_rng(3)
    n = 1000
    y = 0.3 + 0.05 * np.sin(np.arange(n) / 80.0) + rng.normal(0, 0.004, n)
    y[[100, 500, 501, 900]] += [0.05, -0.06, 0.0, 0.08]  # 12-20 noise: spikes
    data = {"cycle": np.arange(n, dtype=float), "mu": y, "creepage": np.full(n, 0.01),
            "p0": np.full(n, 1.5e9), "speed": np.full(n, 0.98), "applied_mass": np.zeros(n)}
    exp = Experiment("twin-disc", {}, data, [])
    est = noise_estimate(exp)
    assert est.sigma == pytest.approx(0.004, rel=0.1)
    assert list(np.nonzero(spike_rows(est, n))[0]) == [100, 500, 900]


def test_clean_curve_equals_polach_for_longitudinal_creepage():
    # The diagnosis's fast clean curve against the library's general Polach force
    # (spin and lateral creepage zero): the same formulas, so round-off only (1e-12).
    from torcreep.diagnosis._clean import LongitudinalCleanCurve
    from torcreep.physics.creep import adhesion_coefficient, tor_creep_force_vec
    from torcreep.physics.polach import PolachParameters

    rng = np.random.default_rng(0)
    n = 500
    Q = rng.uniform(5e3, 1.2e5, n)
    a = rng.uniform(2e-3, 8e-3, n)
    b = a * rng.choice([0.5, 1.0, 1.6], n)
    v = rng.uniform(0.0, 30.0, n)
    cx = rng.uniform(-0.08, 0.08, n)
    cx[:5] = 0.0
    mu = rng.uniform(0.2, 0.7, n)
    for A, B in ((1.0, 1.0), (0.4, 2.5)):
        pol = PolachParameters(0.5, 0.85, 0.7, A, B)
        curve = LongitudinalCleanCurve(Q, v, cx, a, b, 210e9, 0.3)
        import dataclasses

        Fx, Fy = tor_creep_force_vec(Q, v, cx, 0.0, 0.0, mu, a, b, 210e9, 0.3,
                                     dataclasses.replace(pol, mu0=mu))
        np.testing.assert_allclose(curve.adhesion(mu, pol), adhesion_coefficient(Fx, Fy, Q),
                                   rtol=1e-12, atol=1e-15)


# --- the report ---------------------------------------------------------------------------

def test_report_rounds_keep_their_own_values_and_say_why_candidates_fail(tmp_path):
    import json

    case = next(c for c in CASES if c.name == "gain_and_drift")
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    out = tmp_path / "d"
    assert main(["diagnose", str(csv), "--meta", str(toml), "--out", str(out)]) == 0
    js = json.loads((out / "diagnosis.json").read_text())
    first = js["causes"][0]
    round1 = next(c for c in js["candidates"] if c["round"] == 1 and c["name"] == first)
    final = next(e for e in js["extensions"] if e["name"] == first)
    # the bug: the round-1 row showed the final jointly refitted values (one object changed
    # later); now the round keeps what it fitted, the accepted copy the final values
    assert round1["verdict"] == "accepted"
    p = next(iter(final["params"]))
    assert round1["params"][p]["value"] != final["params"][p]
    assert js["adequacy"]["verdict"] == "adequate" and js["cause"] == first
    assert set(js["adequacy"]) >= {"noise", "rmse_over_noise_before", "rmse_over_noise_after",
                                   "windows", "baseline_adequate"}
    report = (out / "report.md").read_text()
    for heading in ("## Adequacy", "## Candidates", "## Accepted extensions",
                    "## Rejected candidates and why", "## Fold coverage"):
        assert heading in report
    assert "**Verdict: adequate**" in report
    assert re.search(r"- round 3, `applied_mass_scale`: ΔBIC [-0-9.]+ does not pass -10", report)
    model = (out / "model.toml").read_text()
    assert 'verdict = "adequate"' in model and "[simulation]" in model and "drift_cycles" in model


def test_field_report_has_profiles_and_the_reach(tmp_path):
    import json

    case = next(c for c in CASES if c.name == "field_far_reach")
    csv, toml, _, _ = bc.make_field_case(case, tmp_path)
    out = tmp_path / "d"
    assert main(["diagnose", str(csv), "--meta", str(toml), "--out", str(out),
                 "--no-intervals"]) == 0
    report = (out / "report.md").read_text()
    assert "per 1000 passes" in report and "passs" not in report
    assert "## Profiles against position" in report and "![profiles.png](profiles.png)" in report
    assert "**Cause: `unexplained`**" in report and "**Verdict: unexplained**" in report
    assert (out / "profiles.png").stat().st_size > 10_000
    pr = json.loads((out / "diagnosis.json").read_text())["profiles"]
    assert set(pr["series"]) == {"measured", "baseline", "extended"}
    assert len(pr["x"]) == len(pr["series"]["measured"]["friction_deficit"]) == 28


def test_two_fitting_processes_give_the_same_diagnosis(tmp_path):
    # large logs are fitted in two processes; the numbers must not depend on it
    case = bc.Case("two", "twin-disc", {"gain": (1.1, 0.0)}, n=800, covariates=("humidity",))
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    exp = load_experiment(csv, toml)
    one, two = diagnose(exp, workers=1), diagnose(exp, workers=2)
    assert one.causes == two.causes == ["measurement_gain"]
    import json  # NaN (the share of a reference fit) compares equal as text

    assert json.dumps([c.as_dict() for c in one.candidates]) == \
        json.dumps([c.as_dict() for c in two.candidates])
    assert one.accepted[0].intervals == two.accepted[0].intervals


def test_weighing_uncertainty_widens_the_mass_scale_and_is_noted(tmp_path):
    # 8 applications weighed to 10 % each: the total to 10 % / sqrt(8) = 3.5 %. A mass
    # scale of 1.06 is then within twice that of 1: noted, and its 95 % interval (widened
    # in quadrature by 1.96 x 3.5 % x 1.06 = 0.074) holds 1; weighed exactly, it does not.
    out = {}
    for u in (0.10, 0.0):
        folder = tmp_path / f"u{u}"
        folder.mkdir()
        case = bc.Case("w", "twin-disc", {"mass_scale": 1.06}, covariates=(), seed=40,
                       fmt={"applications_file": True, "weighing": u})
        csv, toml, apps, _ = bc.make_rig_case(case, folder)
        d = diagnose(load_experiment(csv, toml, applications=apps))
        assert d.causes == ["applied_mass_scale"] and d.adequacy["verdict"] == "adequate"
        out[u] = d
    lo, hi = out[0.10].accepted[0].intervals["mass_scale"]
    assert lo < 1.0 < hi and hi - lo == pytest.approx(2 * 1.96 * 0.10 / math.sqrt(8) * 1.06,
                                                      rel=0.05)
    assert any("within twice the weighing uncertainty" in n for n in out[0.10].notes)
    lo, hi = out[0.0].accepted[0].intervals["mass_scale"]
    assert 1.0 < lo < 1.06 < hi
