"""Serially correlated noise in the adequacy verdict (issue 20 point 3, the detection gap).

Rig logs with AR(1) noise x_t = phi x_(t-1) + e_t (tests/blind_cases.py ``ar1_noise``): the
white reading of the noise (pseudo-residuals of neighbouring rows) under-states the noise by
sqrt(1 - 4 phi / 3 + phi^2 / 3) (0.57 at phi = 0.6) and a window mean's standard error by a
further sqrt((1 + phi) / (1 - phi)), so a right model was called inadequate ("spoils the fit
elsewhere", "held-out RMSE 1.8 x the noise"). Before this change the coverage ensemble
(bench/bench_coverage.py) missed 20 of its 40 falling-friction cases this way.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import blind_cases as bc  # noqa: E402
from torcreep.diagnosis.adequacy import ar1_window_factor, noise_estimate  # noqa: E402
from torcreep.diagnosis.diagnose import diagnose  # noqa: E402
from torcreep.diagnosis.measured import load_experiment  # noqa: E402


def test_window_factor_by_hand_and_its_limit():
    # n = 3, phi = 0.5: var(mean) = sigma^2 / 9 (3 + 2 (2 phi + phi^2)) = sigma^2 / 9 * 5.5, so
    # g = 5.5 / 3 = 1.8333... (the 3 x 3 covariance matrix summed by hand)
    assert ar1_window_factor(0.5, 3) == pytest.approx(5.5 / 3.0, rel=1e-14)
    assert ar1_window_factor(0.0, 40) == 1.0 and ar1_window_factor(0.7, 1) == 1.0
    # long windows: (1 + phi) / (1 - phi) - 2 phi (1 - phi^n) / (n (1 - phi)^2) (the sum in
    # closed form), = 3 - 2e-4 at phi = 0.5, n = 20 000
    assert ar1_window_factor(0.5, 20000) == pytest.approx(3.0 - 2e-4, rel=1e-12)


def test_window_factor_against_simulated_means():
    # Monte Carlo: 20 000 windows of 40 AR(1) values; the variance of their means has a
    # relative standard error sqrt(2 / 20 000) = 1 %, so 4 %.
    rng = np.random.default_rng(11)
    phi, n, reps = 0.6, 40, 20000
    means = np.array([bc.ar1_noise(rng, n, 1.0, phi).mean() for _ in range(reps)])
    assert np.var(means) * n == pytest.approx(ar1_window_factor(phi, n), rel=0.04)


def _ar_log(tmp_path, phi, seed, effects=None, kind="twin-disc"):
    """The noise-free truth and the same log with AR(1) noise (marginal 0.005) added."""
    case = bc.Case("ar", kind, effects or {"mass_scale": 0.6}, noise=0.0, covariates=(),
                   seed=seed)
    csv, toml, _, _ = bc.make_rig_case(case, tmp_path)
    exp = load_experiment(csv, toml)
    truth = np.array(exp.data["mu"], dtype=float)
    noise = bc.ar1_noise(np.random.default_rng(seed + 100), truth.size, 0.005, phi)
    exp.data["mu"] = truth + noise
    return exp, truth


@pytest.mark.parametrize("phi", [0.0, 0.3, 0.6])
def test_serial_reading_of_ar1_noise(tmp_path, phi):
    # 2400 rows, lags 1-5: over ten seeds (61-70) phi came within 0.034 (its spread 0.017 at
    # phi = 0.6) and the marginal scale within 4.4 % (the realisation's own standard
    # deviation differs from 0.005 by up to 3 %): 0.06 and 8 % are about three spreads.
    exp, truth = _ar_log(tmp_path, phi, seed=61)
    est = noise_estimate(exp)
    serial = est.serial(exp.data["mu"] - truth)
    assert serial.phi == pytest.approx(phi, abs=0.06)
    assert serial.marginal == pytest.approx(0.005, rel=0.08)
    # the white reading alone under-states the noise by sqrt(c_1(phi)) (1, 0.78, 0.57)
    c1 = 1.0 - 4.0 * phi / 3.0 + phi * phi / 3.0
    assert est.sigma == pytest.approx(0.005 * math.sqrt(c1), rel=0.1)
    # a smooth misfit left in the residual does not read as correlation: second differences
    # of 0.01 sin(cycle / 150) are 4e-7 a row, nothing beside the noise
    misfit = 0.01 * np.sin(np.asarray(exp.data["cycle"]) / 150.0)
    assert est.serial(exp.data["mu"] - truth + misfit).phi == pytest.approx(serial.phi,
                                                                             abs=0.02)


def _falling_case(tmp_path):
    # bench/bench_coverage.py's case 19: falling friction on the full-scale rig, Kalker's c11
    # read 1 % stiffer by the generator, AR(1) noise phi = 0.59 (drawn there, fixed here)
    truths = (0.40423171465164787, 1.5939925718405845)
    old = bc._c11
    bc._c11 = lambda ratio: old(ratio) * 1.01
    try:
        exp, _ = _ar_log(tmp_path, 0.59, seed=19, effects={"falling": truths},
                         kind="full-scale")
    finally:
        bc._c11 = old
    return exp, truths


def test_falling_friction_under_correlated_noise_is_named(tmp_path):
    # Before: `unexplained`, falling_friction rejected for "spoils the fit elsewhere: 4
    # window(s)" and the held-out RMSE read as 1.77 x the (white) noise.
    exp, (A, B) = _falling_case(tmp_path)
    d = diagnose(exp, workers=1)
    assert d.causes == ["falling_friction"] and d.adequacy["verdict"] == "adequate", \
        d.adequacy["why"]
    noise = d.adequacy["noise"]
    assert noise["phi"] == pytest.approx(0.59, abs=0.06)  # as test_serial_reading_of_ar1_noise
    # the held-out RMSE against the marginal scale: about 1 (the model is right)
    assert d.adequacy["rmse_over_noise_after"] < d.options.adequacy_ratio
    fit = d.accepted[0]
    lo, hi = fit.intervals["polach_A"]
    assert lo <= A <= hi, (A, (lo, hi))


def test_an_out_of_model_effect_under_correlated_noise_stays_unexplained(tmp_path):
    # Product ageing (no candidate has it, tests/test_diagnose_compound.py) under AR(1) noise
    # phi = 0.5: the wider noise scales must not hide it. Its misfit (0.01-0.03 after each
    # application, smooth over hundreds of cycles) is far beyond the noise's window scale.
    exp, _ = _ar_log(tmp_path, 0.5, seed=34, effects={"ageing": 100.0})
    d = diagnose(exp, workers=1, intervals=False)
    assert d.cause == "unexplained" and d.causes == [], d.adequacy["why"]
    assert d.adequacy["windows"]
    assert d.adequacy["noise"]["phi"] == pytest.approx(0.5, abs=0.06)
