"""`torcreep field`: outputs, scenario files, bad input (one line, non-zero, nothing half-written)."""

import csv
import json
import re
import subprocess
import sys

import pytest

from torcreep.cli import main
from torcreep.studies.scenario import builtin_scenarios, load_study, parse_mass

BASE = ["field", "--product", "FM-A", "--dose", "0.2g", "--every", "1", "--passes", "20",
        "--length", "100", "--load", "80000", "--speed", "10", "--creepage", "0.05"]


def test_field_writes_profiles_ledger_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(BASE + ["--keep", "1,10,20", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".torcreep-manifest.json", "damage.png", "ledger.json", "passes.png",
                     "profiles.csv", "scenario.toml", "summary.csv", "track.png"]
    with open(out / "profiles.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["pass", "x_m", "mu", "adhesion", "m_rail_kg", "m_wheel_kg"]
    assert {r[0] for r in rows[1:]} == {"1", "10", "20"}
    ledger = json.loads((out / "ledger.json").read_text())
    for key in ("applied_kg", "on_rail_kg", "on_wheels_kg", "consumed_kg", "carried_off_kg"):
        assert key in ledger
    assert ledger["applied_kg"] == pytest.approx(20 * 2e-4, rel=1e-15)
    for png in ("track.png", "passes.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / png).stat().st_size > 20_000  # a real plot, not a blank canvas
    assert "ledger: applied 4 g" in capsys.readouterr().out


def test_saved_scenario_reruns_identically(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(BASE + ["--every", "3", "--keep", "5,20", "--out", str(a)]) == 0
    assert main(["field", "--scenario", str(a / "scenario.toml"), "--out", str(b)]) == 0
    assert (a / "profiles.csv").read_text() == (b / "profiles.csv").read_text()
    assert (a / "ledger.json").read_text() == (b / "ledger.json").read_text()


def test_options_override_the_scenario_file(tmp_path):
    study = load_study("fig47", {"traffic": {"passes": 7}, "output": {"keep": [7]}})
    assert study.scenario.traffic.n_passes == 7 and study.keep == [7]
    assert study.scenario.applicator.dose == pytest.approx(2e-4)


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_builtin_scenarios_load(name):
    study = load_study(name)
    assert study.name == name and study.description


@pytest.mark.parametrize("text,kg", [("0.2g", 2e-4), ("2e-4kg", 2e-4), ("200mg", 2e-4),
                                     ("0.0002", 2e-4), (" 0.05 g ", 5e-5)])
def test_dose_units(text, kg):
    # 1 g = 1e-3 kg exactly; rel 1e-15: one rounding of the product
    assert parse_mass(text) == pytest.approx(kg, rel=1e-15)


def _fails(argv, tmp_path, capsys, message):
    out = tmp_path / "out"
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv + ["--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err  # one line
    assert re.fullmatch(re.escape("torcreep field: error: " + message), err), err
    assert not out.exists()  # nothing half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temporary folder left


def _with_dose(text):
    i = BASE.index("--dose")
    return BASE[:i] + [f"--dose={text}"] + BASE[i + 2:]


def test_bad_dose(tmp_path, capsys):
    args = _with_dose("-0.1g")
    _fails(args, tmp_path, capsys, "--dose = -0.1g (-0.0001 kg) is outside the accepted range > 0 kg")
    args = [a if a != "0.2g" else "0" for a in BASE]
    _fails(args, tmp_path, capsys, "--dose = 0 is outside the accepted range > 0 kg")
    args = [a if a != "0.2g" else "lots" for a in BASE]
    _fails(args, tmp_path, capsys, "--dose = 'lots' is not a mass (examples: 0.2g, 200mg, 2e-4kg, "
           "3ml (with the product's density))")


def test_bad_pattern(tmp_path, capsys):
    args = BASE[:BASE.index("--every") + 1] + ["0"] + BASE[BASE.index("--every") + 2:]
    _fails(args, tmp_path, capsys, "--every = 0 is outside the accepted range: whole number >= 1")


def test_track_shorter_than_a_wheel_circumference(tmp_path, capsys):
    args = BASE[:BASE.index("--length") + 1] + ["2.0"] + BASE[BASE.index("--length") + 2:]
    _fails(args, tmp_path, capsys, "--length = 2.0 is outside the accepted range >= 2.89027 "
           "m (one wheel circumference 2*pi*0.46 m or more)")


def test_unknown_product(tmp_path, capsys):
    args = [a if a != "FM-A" else "FM-Q" for a in BASE]
    _fails(args, tmp_path, capsys, "--product = 'FM-Q' is not in the catalogue (products.toml); "
           "known products: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid (did you mean 'FM-B'?)")


def test_malformed_toml(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[traffic\npasses = 3\n")
    out = tmp_path / "out"
    assert main(["field", "--scenario", str(bad), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"torcreep field: error: scenario '{bad}' is not valid TOML: ")
    assert err.count("\n") == 0 and not out.exists()


def test_unknown_key_in_scenario(tmp_path, capsys):
    bad = tmp_path / "typo.toml"
    bad.write_text("[traffic]\nsped = 3\n")
    _fails(["field", "--scenario", str(bad)], tmp_path, capsys,
           f"scenario '{bad}': unknown key 'traffic.sped' (did you mean 'speed'?); known: passes, "
           "load, speed, creepage, lateral_creepage, spin")


def test_existing_output_folder_is_kept_on_error(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(BASE + ["--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    args = _with_dose("-1g")
    assert main(args + ["--out", str(out)]) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_command_line_entry_point_exit_code(tmp_path):
    r = subprocess.run([sys.executable, "-m", "torcreep.cli", "field", "--passes", "0",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 1
    assert r.stderr.strip() == ("torcreep field: error: --passes = 0 is outside the accepted "
                                "range: whole number >= 1")
    r = subprocess.run([sys.executable, "-m", "torcreep.cli", "field", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "wheel circumference" in r.stdout and "--dose" in r.stdout


def test_comparisons_write_their_figures(tmp_path):
    out = tmp_path / "cmp"
    assert main(BASE + ["--compare-products", "FM-A,TOR-oil", "--compare-patterns", "0.05g/1,0.2g/4",
                        "--compare-creepages", "0.01,0.05", "--out", str(out)]) == 0
    for png in ("products.png", "patterns.png", "creepages.png"):
        assert (out / png).stat().st_size > 20_000
