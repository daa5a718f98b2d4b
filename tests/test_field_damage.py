"""Per-pass T-gamma and FI_surf in `torcreep field`'s summary table and damage figure (issue 10)."""

import csv
import math
import warnings

import numpy as np
import pytest

import torcreep
from torcreep.cli import main
from torcreep.physics.creep import WheelRailGeometry, cached_kalker_coefficients
from torcreep.sim.damage import DAMAGE_COLUMNS, clean_damage, damage_summary, field_damage
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

Q, V, CX = 80e3, 10.0, 0.01
BASE = ["field", "--product", "FM-A", "--dose", "0.2g", "--every", "1", "--passes", "12",
        "--length", "60", "--load", "80000", "--speed", "10", "--creepage", "0.01"]


def _read(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return rows


def _hand_fx(mu, a, b, mu0=0.58, kA=0.85, kS=0.85, E=210e9, nu=0.3):
    """Polach 2005 eq. 8 for pure longitudinal creepage at A = 1 (no speed term), by hand.

    eps = pi G a b c11 s / (4 Q mu0) (Polach 1999 eq. 6 with C = 3 G c11 / (8 a));
    F = 2 Q mu0 / pi (kA eps / (1 + (kA eps)^2) + atan(kS eps)); Eq. 2 scales it by mu / mu0.
    c11 is Kalker's coefficient for a/b (the library's table: not part of this check).
    """
    G = E / (2 * (1 + nu))
    c11 = cached_kalker_coefficients(a / b, nu)[0]
    eps = math.pi * G * a * b * c11 * CX / (4 * Q * mu0)
    F = 2 * Q * mu0 / math.pi * (kA * eps / (1 + (kA * eps) ** 2) + math.atan(kS * eps))
    return F * mu / mu0


def test_summary_has_damage_columns_matching_a_hand_calculation(tmp_path):
    out = tmp_path / "run"
    assert main(BASE + ["--keep", "1,12", "--out", str(out)]) == 0
    rows = _read(out / "summary.csv")
    assert len(rows) == 12
    for c in DAMAGE_COLUMNS:
        assert c in rows[0], c
    prof = [r for r in _read(out / "profiles.csv") if r["pass"] == "12"]
    mu = np.array([float(r["mu"]) for r in prof])
    # one contact by hand: pass 12 at its highest friction (the track's maximum T-gamma)
    a, b = (float(v) for v in WheelRailGeometry().semi_axes(Q))
    fx = _hand_fx(mu.max(), a, b)
    tg_hand = fx * CX  # T-gamma = |Fx cx| + |Fy cy|, cy = 0
    p0 = 3 * Q / (2 * math.pi * a * b)  # Hertz peak pressure
    fi_hand = fx / Q - 300e6 / p0  # FI_surf = mu_traction - k / p0, k = 300 MPa
    # rtol 1e-9: mu is read back from the CSV's 12 significant digits
    assert float(rows[11]["tgamma_max"]) == pytest.approx(tg_hand, rel=1e-9)
    assert float(rows[11]["fi_surf_max"]) == pytest.approx(fi_hand, rel=1e-9)
    # the clean contact, and the track mean at the mean friction (both affine in mu)
    assert float(rows[11]["tgamma_clean"]) == pytest.approx(_hand_fx(0.58, a, b) * CX, rel=1e-12)
    assert float(rows[11]["tgamma_mean"]) == pytest.approx(_hand_fx(mu.mean(), a, b) * CX,
                                                           rel=1e-9)
    # the maximum is only known for kept passes
    assert rows[4]["tgamma_max"] == "nan" and rows[0]["tgamma_max"] != "nan"
    assert (out / "damage.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "damage.png").stat().st_size > 20_000  # a real plot


def test_product_lowers_t_gamma_at_the_same_creepage_in_every_pass(tmp_path):
    out = tmp_path / "run"
    assert main(BASE + ["--keep", "all", "--out", str(out)]) == 0
    rows = _read(out / "summary.csv")
    for r in rows:
        # same creepage with and without product: the product lowers friction, so T-gamma
        assert float(r["tgamma_mean"]) < float(r["tgamma_clean"])
        assert float(r["tgamma_max"]) <= float(r["tgamma_clean"]) * (1 + 1e-12)
        assert float(r["fi_surf_mean"]) < float(r["fi_surf_clean"])


def test_a_builtin_scenario_writes_the_damage_summary(tmp_path):
    out = tmp_path / "fig50"
    assert main(["field", "--scenario", "fig50", "--passes", "30", "--out", str(out)]) == 0
    rows = _read(out / "summary.csv")
    assert "tgamma_mean" in rows[0] and (out / "damage.png").is_file()


def _scenario(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        return FieldScenario(torcreep.get_product("FM-A"), Applicator(2e-4),
                             kw.pop("traffic", Traffic(6, cx=CX)), 40.0, **kw)


def test_damage_summary_agrees_with_the_profiles():
    sc = _scenario()
    r = simulate_field(sc, keep=[2, 6])
    d = damage_summary(sc, r)
    tg, fi = field_damage(sc, r)
    assert d["tgamma_max"][5] == pytest.approx(tg[1].max(), rel=1e-15)
    assert d["fi_surf_max"][1] == pytest.approx(fi[0].max(), rel=1e-15)
    # exact means: T-gamma is affine (here linear) in mu
    assert d["tgamma_mean"][5] == pytest.approx(tg[1].mean(), rel=1e-12)
    assert np.isnan(d["tgamma_max"][0])


def test_an_unloaded_pass_has_no_contact():
    # a pass with Q = 0 (a wheel that does not touch): T-gamma 0, FI_surf NaN, no error
    sc = _scenario(traffic=Traffic(3, Q=[80e3, 0.0, 80e3], cx=CX))
    tg, fi, _ = clean_damage(sc)
    assert tg[1] == 0.0 and np.isnan(fi[1])
    assert tg[0] == pytest.approx(tg[2], rel=1e-15) and tg[0] > 0


def test_clean_friction_drift_is_the_clean_curve_of_each_pass():
    # the drift extension raises mu_clean over the passes; the clean contact of pass j is
    # Polach at that pass's own clean friction (not the first pass's curve scaled)
    from dataclasses import replace

    from torcreep.physics.creep import tor_creep_force
    from torcreep.physics.damage import t_gamma
    from torcreep.physics.tor import clean_friction_drift

    sc = _scenario(mu_clean_drift=(0.1, 3.0))
    tg0, _, _ = clean_damage(sc)
    a, b = (float(v) for v in sc.geometry.semi_axes(Q))
    for j in (1, 6):
        mu_c = float(clean_friction_drift(0.58, j, 0.1, 3.0))
        Fx, Fy = tor_creep_force(Q, V, CX, 0.0, 0.0, mu_c, a, b,
                                 params=replace(sc.polach, mu0=mu_c))
        assert tg0[j - 1] == pytest.approx(t_gamma(Fx, Fy, CX, 0.0), rel=1e-12)
    assert tg0[5] > tg0[0]
