"""Extensions found by a diagnosis carry into torcreep field and the FMU (issue 5, output)."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

import torcreep
from torcreep.cli import main
from torcreep.diagnosis.field import FieldPredictor
from torcreep.diagnosis.synthetic import make_field_experiment
from torcreep.sim.extensions import Extensions, apply_to_scenario, read_model_file
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

sys.path.insert(0, str(Path(__file__).parent))
from test_fmu import _drive_over_track  # noqa: E402

EXT = Extensions(mass_scale=0.7, wander=0.5, exp_pressure=0.8, exp_creepage=0.6, drift=0.05,
                 drift_cycles=30.0)
KNOBS = {"mass_scale": 0.7, "wander": 0.5, "exp_pressure": 0.8, "exp_creepage": 0.6,
         "drift": 0.05, "drift_cycles": 30.0}


def test_field_simulator_with_extensions_equals_the_diagnosis_prediction():
    # The diagnosis predicts a survey with knobs; the field simulator with the same
    # extensions (what model.toml carries) must give the same friction there.
    with expect_low_pressure():
        exp = make_field_experiment(None, 0.0, seed=4, passes=20)
    pred = FieldPredictor(exp)
    want = pred.predict(KNOBS)
    sc = apply_to_scenario(pred.scenario, EXT)
    res = simulate_field(sc, keep="all", summaries=False)
    mu = res.mu[pred.row_pass, pred.row_point]
    got = res.adhesion[pred.row_pass, pred.row_point]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.all(mu >= torcreep.get_product("FM-A").mu_TOR)
    base = simulate_field(pred.scenario, keep="all", summaries=False)
    assert np.max(np.abs(base.mu - res.mu)) > 0.01  # the extensions really act


def test_drift_summaries_match_profiles():
    sc = FieldScenario(torcreep.get_product("FM-A"), Applicator(2e-4, every=3), Traffic(30), 60.0,
                       mu_clean_drift=(0.06, 10.0))
    r = simulate_field(sc, keep="all")
    np.testing.assert_allclose(r.summary["mu_mean"], r.mu.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(r.summary["mu_min"], r.mu.min(axis=1), rtol=1e-12)
    # the same masses with a clean friction rising pass by pass (Eq. 8 at
    # mu_clean + 0.06 (1 - exp(-j/10)) for pass j): recover the law from the two runs
    plain = simulate_field(FieldScenario(sc.product, sc.applicator, sc.traffic, 60.0), keep="all")
    mu_tor = sc.product.mu_TOR
    share = (plain.mu - mu_tor) / (0.58 - mu_tor)  # exp(-m_c/km) of each interaction
    law = 0.06 * (1 - np.exp(-np.arange(1, 31) / 10.0))
    np.testing.assert_allclose((r.mu - plain.mu) / share, np.repeat(law[:, None], r.mu.shape[1], 1),
                               rtol=1e-9)


@pytest.mark.parametrize("via_file", [False, True])
def test_fmu_with_extensions_reproduces_the_field_simulator(fmu_path, tmp_path, via_file):
    params = {"product": "FM-A", "dose": 2e-4, "apply_every": 2, "preceding_axles": 6}
    if via_file:
        f = tmp_path / "model.toml"
        f.write_text("[simulation]\n" + "".join(f"{k} = {v}\n" for k, v in KNOBS.items()))
        params["model_file"] = str(f)
    else:
        params.update(ext_mass_scale=0.7, ext_wander=0.5, ext_exp_pressure=0.8,
                      ext_exp_creepage=0.6, ext_drift=0.05, ext_drift_axles=30.0)
    profiles, ledger = _drive_over_track(fmu_path, params)
    sc = apply_to_scenario(FieldScenario(torcreep.get_product("FM-A"), Applicator(2e-4, every=2),
                                         Traffic(10, Q=80e3, v=10.0, cx=0.05), 300.0), EXT)
    ref = simulate_field(sc, keep=[7, 8, 9, 10])
    for k in range(4):
        np.testing.assert_allclose(profiles[k][:, 0], ref.mu[k], rtol=1e-9)
        np.testing.assert_allclose(profiles[k][:, 1], ref.m_rail[k], rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(profiles[k][:, 2], ref.m_wheel[k], rtol=1e-9, atol=1e-18)


def test_diagnosis_model_file_drives_torcreep_field(tmp_path):
    with expect_low_pressure():
        exp = make_field_experiment({"wander": 0.4, "gain": 1.1, "offset": 0.0}, 0.005, seed=8)
    from torcreep.diagnosis.synthetic import write_experiment

    write_experiment(exp, tmp_path / "s.csv", tmp_path / "s.toml")
    assert main(["diagnose", str(tmp_path / "s.csv"), "--meta", str(tmp_path / "s.toml"),
                 "--out", str(tmp_path / "d")]) == 0
    text = (tmp_path / "d" / "model.toml").read_text()
    ext = read_model_file(tmp_path / "d" / "model.toml")
    assert ext.wander == pytest.approx(0.4, rel=0.05)
    assert "measurement_gain: corrects the measurement, not the rail" in text
    base = ["field", "--passes", "20", "--length", "100", "--keep", "20"]
    assert main(base + ["--out", str(tmp_path / "plain")]) == 0
    assert main(base + ["--model", str(tmp_path / "d" / "model.toml"), "--out",
                        str(tmp_path / "wander")]) == 0
    plain = np.loadtxt(tmp_path / "plain" / "profiles.csv", delimiter=",", skiprows=1)
    wander = np.loadtxt(tmp_path / "wander" / "profiles.csv", delimiter=",", skiprows=1)
    # less product reaches the band and less moves: friction further out is higher
    assert wander[10:, 2].mean() > plain[10:, 2].mean() + 0.01
    saved = (tmp_path / "wander" / "scenario.toml").read_text()
    assert "[extensions]" in saved and "wander" in saved


def test_bad_extensions_are_named(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("[extensions]\nwandr = 0.5\n")
    with pytest.raises(ValueError, match=re.escape(
            f"scenario '{bad}': [extensions]: unknown key 'wandr'; known: mass_scale, wander, "
            "exp_pressure, exp_creepage, drift, drift_cycles, polach_A, polach_B")):
        from torcreep.studies.scenario import load_study

        load_study(bad)
    with pytest.raises(ValueError, match=re.escape("wander = 1.5 is outside the accepted range (0, 1]")):
        Extensions(wander=1.5)


def expect_low_pressure():
    """The synthetic surveys' loads (some 50-100 kN) put the mean contact pressure partly below
    the consumption model's calibration range (707-1414 MPa): an intended, asserted warning."""
    from torcreep._validation import CalibrationRangeWarning

    return pytest.warns(CalibrationRangeWarning, match=r"^mean contact pressure \d+-\d+ MPa "
                        r"\(field\) lies outside the range the consumption model was calibrated on")
