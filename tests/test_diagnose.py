"""Diagnosis: hide an effect in synthetic data; diagnose must find it blind (issue 5)."""

import json
import re

import numpy as np
import pytest

import torcreep
from torcreep.cli import main
from torcreep.diagnosis.diagnose import BIC_THRESHOLD, block_split, diagnose
from torcreep.diagnosis.synthetic import make_experiment, write_experiment

NOISE = 0.005  # measurement noise of every synthetic log [-]
N = 3000


def check_found(d, cause, truth: dict, rtol: dict):
    """The named cause ranks first, its parameters come back, held-out RMSE falls."""
    assert d.cause == cause, (d.cause, [(c.name, c.form, round(c.delta_bic, 1)) for c in d.candidates])
    fit = d.accepted[0]
    for name, value in truth.items():
        got, se = fit.params[name]
        assert got == pytest.approx(value, rel=rtol[name]), (name, got, se)
    # the issue: cut the held-out RMSE by at least half and end within 1.3x the noise
    assert d.extended_heldout_rmse <= 0.5 * d.baseline_heldout_rmse
    assert d.extended_heldout_rmse <= 1.3 * NOISE
    assert fit.delta_bic < -BIC_THRESHOLD


def test_block_split_is_contiguous_blocks():
    m = block_split(100)
    assert m.sum() == 30 and list(np.nonzero(np.diff(m.astype(int)))[0]) == [19, 29, 49, 59, 79, 89]


# Tolerances: parameters of 3000 noisy rows come back to a few per cent; the
# standard errors are ~0.1-1 %, the tolerance leaves room for model coupling.
@pytest.mark.parametrize("kind", ["twin-disc", "full-scale"])
def test_measurement_gain_found(kind):
    d = diagnose(make_experiment(kind, {"gain": 1.22, "offset": 0.01}, NOISE, seed=3, n=N))
    check_found(d, "measurement_gain", {"gain": 1.22}, {"gain": 0.02})
    assert d.accepted[0].params["offset"][0] == pytest.approx(0.01, abs=0.005)


@pytest.mark.parametrize("kind", ["twin-disc", "full-scale"])
def test_clean_friction_drift_found(kind):
    d = diagnose(make_experiment(kind, {"drift": 0.08, "drift_cycles": 800.0}, NOISE, seed=4, n=N))
    check_found(d, "clean_friction_drift", {"drift": 0.08, "drift_cycles": 800.0},
                {"drift": 0.05, "drift_cycles": 0.15})


@pytest.mark.parametrize("kind", ["twin-disc", "full-scale"])
def test_applied_mass_scale_found(kind):
    # 0.4 x the weighed mass keeps the contact below the cap kx (Eq. 4): above
    # it friction no longer depends on the mass and no data could tell the scale
    d = diagnose(make_experiment(kind, {"mass_scale": 0.4}, NOISE, seed=5, n=N))
    check_found(d, "applied_mass_scale", {"mass_scale": 0.4}, {"mass_scale": 0.05})


def test_falling_friction_found_full_scale():
    # full-scale rig at up to 6 m/s and 5 %: slip velocities up to 0.3 m/s
    d = diagnose(make_experiment("full-scale", {"polach_A": 0.5, "polach_B": 1.5}, NOISE, seed=6,
                                 n=N))
    check_found(d, "falling_friction", {"polach_A": 0.5, "polach_B": 1.5},
                {"polach_A": 0.1, "polach_B": 0.2})


def test_falling_friction_not_tried_where_it_cannot_be_seen():
    d = diagnose(make_experiment("twin-disc", None, NOISE, seed=7, n=N))
    assert "falling_friction" not in {c.name for c in d.candidates}
    assert any("falling_friction not tried" in n for n in d.notes)


# The full-scale rig spans p_m 700-880 MPa only, where a cubic pressure law and
# Eq. 5 nearly coincide; a square-root-like law (0.8) differs there.
@pytest.mark.parametrize("kind,a_p", [("twin-disc", 3.0), ("full-scale", 0.8)])
def test_consumption_nonlinearity_found(kind, a_p):
    d = diagnose(make_experiment(kind, {"exp_pressure": a_p, "exp_creepage": 0.4}, NOISE, seed=8,
                                 n=N))
    check_found(d, "consumption_nonlinearity", {"exp_pressure": a_p, "exp_creepage": 0.4},
                {"exp_pressure": 0.1, "exp_creepage": 0.15})


@pytest.mark.parametrize("kind", ["twin-disc", "full-scale"])
def test_covariate_on_mu_clean_found(kind):
    d = diagnose(make_experiment(kind, {"cov_mu_clean": [("temperature", 0.012)]}, NOISE, seed=9,
                                 n=N, covariates=("temperature", "humidity")))
    check_found(d, "covariate:temperature", {"beta": 0.012}, {"beta": 0.1})
    assert d.accepted[0].form == "mu_clean"


def test_null_case_names_no_cause():
    d = diagnose(make_experiment("twin-disc", None, NOISE, seed=10, n=N,
                                 covariates=("temperature", "humidity")))
    assert d.cause == "none" and d.causes == []
    assert d.extended_heldout_rmse == d.baseline_heldout_rmse <= 1.3 * NOISE
    assert all(c.delta_bic > -BIC_THRESHOLD for c in d.candidates if c.success)


def test_two_effects_are_both_found_one_at_a_time():
    d = diagnose(make_experiment("twin-disc", {"gain": 1.2, "offset": 0.0, "drift": 0.06,
                                               "drift_cycles": 600.0}, NOISE, seed=11, n=N))
    assert set(d.causes) == {"measurement_gain", "clean_friction_drift"}, d.causes
    assert d.extended_heldout_rmse <= 1.3 * NOISE
    rounds = {c.round for c in d.candidates}
    assert rounds >= {1, 2, 3}  # the second was added on top of the first, then nothing more


def test_generic_fallback_names_the_column():
    # An effect no named extension has: the measured adhesion rises by 0.05 in a
    # band of humidity (a bump), nothing to do with mu_clean, mass or consumption.
    def bump(data):  # zero mean, so no offset or gain can stand in for it
        b = 0.05 * np.exp(-((data["humidity"] - 60.0) / 8.0) ** 2)
        return b - b.mean()

    d = diagnose(make_experiment("twin-disc", None, NOISE, seed=12, n=N,
                                 covariates=("temperature", "humidity"), additive=bump))
    assert d.cause == "covariate:humidity", [(c.name, c.form, c.delta_bic) for c in d.candidates]
    assert d.extended_heldout_rmse <= 0.5 * d.baseline_heldout_rmse
    assert any("humidity" in n for n in d.notes) or d.accepted[0].form != "smooth"


@pytest.mark.parametrize("truth", [{"mass_scale": 0.4}, {"drift": 0.08, "drift_cycles": 800.0}])
def test_far_and_near_starts_reach_the_same_optimum(truth):
    # lmfit-style certification: start the whole fit from the near and from the
    # far values (swapped) and require the same optimum and standard errors.
    from dataclasses import replace

    import torcreep.diagnosis.diagnose as dg
    from torcreep.diagnosis.candidates import named_candidates

    exp = make_experiment("full-scale", truth, NOISE, seed=21, n=N)
    pred = dg.RepeatedContactPredictor(exp)
    y = exp.data["mu"]
    held = block_split(len(y))
    spec = next(s for s in named_candidates() if set(truth) <= set(s.params))
    base_bic = dg._bic(float(np.sum((pred.predict({}) - y)[~held] ** 2)), int((~held).sum()), 0)
    a = dg._fit(pred, y, ~held, held, [], spec, base_bic)
    b = dg._fit(pred, y, ~held, held, [], replace(spec, near=spec.far, far=spec.near), base_bic)
    for name, value in truth.items():
        assert a.params[name][0] == pytest.approx(b.params[name][0], rel=1e-5)
        assert a.params[name][0] == pytest.approx(value, rel=0.1)
        assert a.params[name][1] == pytest.approx(b.params[name][1], rel=1e-3)


def test_optimiser_failure_is_reported_not_a_finding(monkeypatch):
    import torcreep.diagnosis.diagnose as dg

    def broken(*a, **k):
        raise RuntimeError("simulated breakdown")

    monkeypatch.setattr(dg, "least_squares", broken)
    d = diagnose(make_experiment("twin-disc", {"gain": 1.3, "offset": 0.0}, NOISE, seed=13, n=N))
    # nothing accepted, and the baseline misses a gain of 1.3: not "none" but "unexplained"
    assert d.causes == [] and d.cause == "unexplained"
    assert d.adequacy["verdict"] == "unexplained"
    assert all(not c.success and c.message == "optimiser failed: simulated breakdown"
               for c in d.candidates)


# --- the command and its files ------------------------------------------------------------

def test_diagnose_command_writes_report_json_and_model(tmp_path, capsys):
    exp = make_experiment("twin-disc", {"mass_scale": 2.0}, NOISE, seed=14, n=N,
                          covariates=("temperature",))
    write_experiment(exp, tmp_path / "log.csv", tmp_path / "log.toml")
    out = tmp_path / "diag"
    assert main(["diagnose", str(tmp_path / "log.csv"), "--meta", str(tmp_path / "log.toml"),
                 "--out", str(out)]) == 0
    js = json.loads((out / "diagnosis.json").read_text())
    assert js["cause"] == "applied_mass_scale" and js["causes"] == ["applied_mass_scale"]
    for key in ("candidates", "baseline_heldout_rmse", "extended_heldout_rmse"):
        assert key in js
    cand = js["candidates"][0]
    assert {"name", "delta_bic", "heldout_rmse", "params"} <= set(cand)
    assert set(cand["params"][next(iter(cand["params"]))]) == {"value", "stderr"}
    report = (out / "report.md").read_text()
    assert "**Cause: `applied_mass_scale`**" in report and "![fit.png](fit.png)" in report
    for png in ("fit.png", "residuals.png", "residual_vs_temperature.png"):
        assert (out / png).stat().st_size > 10_000
    assert 'mass_scale = 2.0' in (out / "model.toml").read_text()[:10_000] or \
        "mass_scale" in (out / "model.toml").read_text()
    assert "cause applied_mass_scale" in capsys.readouterr().out


CSV_OK = "cycle,mu,creepage,p0,speed,applied_mass\n0,0.5,0.01,1.5e9,0.98,0\n1,0.5,0.01,1.5e9,0.98,5e-5\n"


@pytest.mark.parametrize("csv_text,message", [
    (CSV_OK.replace("creepage", "creepge"),
     "column 'creepage' is missing (row 1; twin-disc needs cycle, mu, creepage, p0, speed, "
     "applied_mass); unknown column 'creepge' looks like it"),
    (CSV_OK.replace("0,0.5,0.01,1.5e9,0.98,0", "0,high,0.01,1.5e9,0.98,0"),
     "column 'mu' row 2: 'high' is not a number"),
    (CSV_OK.replace("1,0.5", "0,0.5"), "column 'cycle' row 3: 0 repeats 0 (cycles must increase)"),
    (CSV_OK.replace("0,0.5,0.01", "5,0.5,0.01"), "column 'cycle' row 3: 1 follows 5 (cycles must increase)"),
    (CSV_OK.replace("1.5e9,0.98,0\n", "1500,0.98,0\n", 1),
     "column 'p0' row 2: 1500 is outside 1e+07-1e+10 (p0 is in Pa: 1500 MPa is 1.5e9; a value "
     "like 1500 is MPa)"),
    (CSV_OK.replace("5e-5", "0.05"),
     "column 'applied_mass' row 3: 0.05 is outside 0-0.01 (applied_mass is in kg: 0.05 g is 5e-5; "
     "a value like 0.05 is g)"),
    (CSV_OK.replace(",0.01,1.5e9,0.98,5e-5", ",1,1.5e9,0.98,5e-5").replace("0,0.5,0.01", "0,0.5,5"),
     "column 'creepage' row 2: 5 is outside -1-1 (creepage is a fraction (0.01 for 1 %), not percent)"),
    (CSV_OK + "2,0.5,0.01,1.5e9,0.98,0,7\n", "row 4 has 7 values for 6 columns"),
    (CSV_OK.replace("applied_mass\n", "applied_mass,weather\n").replace("0.98,0\n", "0.98,0,5\n")
     .replace("0.98,5e-5\n", "0.98,5e-5,rain\n"), "column 'weather' row 3: 'rain' is not a number"),
])
def test_bad_files_one_line_and_non_zero_exit(tmp_path, capsys, csv_text, message):
    (tmp_path / "log.csv").write_text(csv_text)
    (tmp_path / "log.toml").write_text('kind = "twin-disc"\nproduct = "FM-A"\n')
    out = tmp_path / "out"
    assert main(["diagnose", str(tmp_path / "log.csv"), "--meta", str(tmp_path / "log.toml"),
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"torcreep diagnose: error: {tmp_path / 'log.csv'}: {message}", err
    assert not out.exists()


@pytest.mark.parametrize("toml_text,message", [
    ('kind = "twin disc"\nproduct = "FM-A"\n',
     "kind = 'twin disc' is not one of twin-disc, full-scale, field"),
    ('kind = "twin-disc"\n', "product is missing (a catalogue name such as 'FM-A')"),
    ('kind = "twin-disc"\nproduct = "FM-A"\nmu_clen = 0.6\n',
     "unknown key 'mu_clen' (did you mean 'mu_clean'?)"),
])
def test_bad_meta_files(tmp_path, capsys, toml_text, message):
    (tmp_path / "log.csv").write_text(CSV_OK)
    (tmp_path / "log.toml").write_text(toml_text)
    assert main(["diagnose", str(tmp_path / "log.csv"), "--meta", str(tmp_path / "log.toml"),
                 "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"torcreep diagnose: error: {tmp_path / 'log.toml'}: {message}", err
    assert re.search("error", err)


# --- field surveys ------------------------------------------------------------------------

from torcreep.diagnosis.synthetic import make_field_experiment  # noqa: E402


@pytest.mark.parametrize("cause,knobs,truth,rtol", [
    ("lateral_wander", {"wander": 0.4}, {"wander": 0.4}, {"wander": 0.03}),
    ("measurement_gain", {"gain": 1.2, "offset": 0.0}, {"gain": 1.2}, {"gain": 0.02}),
    ("falling_friction", {"polach_A": 0.5, "polach_B": 1.0}, {"polach_A": 0.5, "polach_B": 1.0},
     {"polach_A": 0.05, "polach_B": 0.1}),
    ("applied_mass_scale", {"mass_scale": 0.5}, {"mass_scale": 0.5}, {"mass_scale": 0.03}),
    ("clean_friction_drift", {"drift": 0.05, "drift_cycles": 20.0},
     {"drift": 0.05, "drift_cycles": 20.0}, {"drift": 0.1, "drift_cycles": 0.2}),
    ("consumption_nonlinearity", {"exp_pressure": 0.3, "exp_creepage": 0.3},
     {"exp_pressure": 0.3, "exp_creepage": 0.3}, {"exp_pressure": 0.3, "exp_creepage": 0.2}),
])
def test_field_survey_effect_found(cause, knobs, truth, rtol):
    # 60 passes measured at every 3rd point over 150 m: 1080 rows, noise 0.005
    with expect_low_pressure():
        d = diagnose(make_field_experiment(knobs, NOISE, seed=3))
    check_found(d, cause, truth, rtol)


def test_field_covariate_and_null():
    with expect_low_pressure():
        d = diagnose(make_field_experiment({"cov_mu_clean": [("temperature", 0.015)]}, NOISE,
                                           seed=5, covariates=("temperature", "humidity")))
    check_found(d, "covariate:temperature", {"beta": 0.015}, {"beta": 0.1})
    torcreep.reset_warnings()
    with expect_low_pressure():
        d = diagnose(make_field_experiment(None, NOISE, seed=6, covariates=("temperature",)))
    assert d.cause == "none"


def expect_low_pressure():
    """The synthetic surveys' loads (some 50-100 kN) put the mean contact pressure partly below
    the consumption model's calibration range (707-1414 MPa): an intended, asserted warning."""
    from torcreep._validation import CalibrationRangeWarning

    return pytest.warns(CalibrationRangeWarning, match=r"^mean contact pressure \d+-\d+ MPa "
                        r"\(field\) lies outside the range the consumption model was calibrated on")


FIELD_OK = ("pass,x,mu,Q,speed,creepage,applied_mass\n1,0,0.3,8e4,10,0.05,2e-4\n"
            "1,2.89,0.4,8e4,10,0.05,2e-4\n2,0,0.3,8e4,10,0.05,0\n")


@pytest.mark.parametrize("csv_text,message", [
    (FIELD_OK.replace("1,2.89", "1,0"), "column 'x' row 3: 0 repeats 0 within pass 1 (x must increase)"),
    (FIELD_OK.replace("2,0,0.3", "0,0,0.3"), "column 'pass' row 4: 0 follows 1 (passes must not decrease)"),
    (FIELD_OK.replace("2,0,0.3", "3,0,0.3"), "column 'pass': pass 2 has no rows (a survey lists every "
     "pass from 1 on, at the positions measured)"),
    (FIELD_OK.replace("8e4,10,0.05,0\n", "80,10,0.05,0\n"),
     "column 'Q' row 4: 80 is outside 100-1e+06 (Q is in N: 80 kN is 80000; a value like 80 is kN)"),
])
def test_bad_field_files(tmp_path, capsys, csv_text, message):
    (tmp_path / "s.csv").write_text(csv_text)
    (tmp_path / "s.toml").write_text('kind = "field"\nproduct = "FM-A"\n')
    assert main(["diagnose", str(tmp_path / "s.csv"), "--meta", str(tmp_path / "s.toml"),
                 "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"torcreep diagnose: error: {tmp_path / 's.csv'}: {message}", err
