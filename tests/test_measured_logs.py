"""Measured logs as they come (issue 11): delimiters, units rows, missing values, time
stamps and revolution counts, plausibility per rig kind, applications in their own file."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from torcreep.cli import main
from torcreep.diagnosis.measured import load_experiment, read_applications, read_meta

HEAD = "cycle,mu,creepage,p0,speed,applied_mass"
ROWS = ["0,0.50,0.01,1.5e9,0.98,0", "1,0.49,0.01,1.5e9,0.98,5e-5", "2,0.48,0.01,1.5e9,0.98,0",
        "3,0.47,0.02,1.5e9,0.98,0"]


def _write(tmp_path, text, kind="twin-disc", name="log.csv"):
    (tmp_path / name).write_text(text)
    (tmp_path / "log.toml").write_text(f'kind = "{kind}"\nproduct = "FM-A"\n')
    return tmp_path / name, tmp_path / "log.toml"


def _error(tmp_path, text, kind="twin-disc", **kw):
    csv, toml = _write(tmp_path, text, kind)
    with pytest.raises(ValueError) as err:
        load_experiment(csv, toml, **kw)
    return str(err.value).replace(f"{csv}: ", "")


def test_semicolons_decimal_commas_and_a_units_row(tmp_path):
    text = ("cycle;mu;creepage;p0;speed;applied_mass;temperature\n"
            "-;-;%;MPa;km/h;g;degC\n"
            "0;0,50;1;1500;3,528;0;21,5\n1;0,49;1;1500;3,528;0,05;21,6\n")
    exp = load_experiment(*_write(tmp_path, text))
    d = exp.data
    # 1 % -> 0.01, 1500 MPa -> 1.5e9 Pa, 3.528 km/h -> 0.98 m/s, 0.05 g -> 5e-5 kg (exact
    # decimal conversions, so 1e-12 relative)
    np.testing.assert_allclose(d["creepage"], [0.01, 0.01], rtol=1e-12)
    np.testing.assert_allclose(d["p0"], [1.5e9, 1.5e9], rtol=1e-12)
    np.testing.assert_allclose(d["speed"], [0.98, 0.98], rtol=1e-12)
    np.testing.assert_allclose(d["applied_mass"], [0.0, 5e-5], rtol=1e-12)
    np.testing.assert_allclose(d["temperature"], [21.5, 21.6])  # a covariate keeps its unit
    assert exp.covariates == ["temperature"]
    assert "read as semicolon-separated (';')" in exp.notes and "row 2 read as units" in exp.notes


def test_units_in_the_header_and_rpm(tmp_path):
    text = "cycle,mu,creepage [%],p0 (GPa),speed [rpm],applied_mass [mg]\n0,0.5,1,1.5,400,0.05\n"
    exp = load_experiment(*_write(tmp_path, text))
    # 400 rpm on the 23.5 mm SUROS disc: 400 / 60 x 2 pi x 0.0235 = 0.98437 m/s
    assert exp.data["speed"][0] == pytest.approx(400 / 60 * 2 * math.pi * 0.0235, rel=1e-12)
    assert exp.data["applied_mass"][0] == pytest.approx(5e-8, rel=1e-12)
    assert exp.data["p0"][0] == pytest.approx(1.5e9, rel=1e-12)


@pytest.mark.parametrize("text,message", [
    ("cycle;mu;creepge;p0;speed;applied_mass\n0;0.5;0.01;1.5e9;0.98;0\n",
     "column 'creepage' is missing (row 1; twin-disc needs cycle, mu, creepage, p0, speed, "
     "applied_mass; read as semicolon-separated); unknown column 'creepge' looks like it"),
    ("cyclemucreepage\n0\n", "row 1 has one column 'cyclemucreepage': no delimiter found "
     "(accepted: comma, semicolon, tab, '|' or spaces)"),
    (HEAD + "\n-,-,-,bar,m/s,kg\n" + ROWS[0] + "\n",
     "column 'p0': unit 'bar' is not one of pa, kpa, mpa, gpa, n/mm2, n/mm^2, n/mm² (units "
     "given below the header or in brackets)"),
    (HEAD + "\n" + ROWS[0] + "\n" + ROWS[1].replace("0.49", "") + "\n",
     "column 'mu' row 3: no value (--drop-missing leaves such rows out of the fit and lists "
     "them in the report)"),
    (HEAD + "\n" + ROWS[0].replace("0.50", "NaN") + "\n",
     "column 'mu' row 2: 'NaN' is missing (--drop-missing leaves such rows out of the fit and "
     "lists them in the report)"),
    (HEAD + "\n" + ROWS[0].replace("0.98", "150") + "\n",
     "column 'speed' row 2: 150 is outside 0-30 for a twin-disc (a twin-disc rolls at about "
     "0.1-10 m/s (SUROS: 400 rpm on 23.5 mm discs is 0.98 m/s); a value like 150 is rpm or "
     "km/h: give m/s, or a units row with 'rpm' or 'km/h')"),
    ("time,revolutions,mu,creepage,p0,speed,applied_mass\n0,0,0.5,0.01,1.5e9,0.98,0\n",
     "columns 'revolutions' and 'time' both count cycles (row 1); keep one"),
])
def test_bad_logs_say_why(tmp_path, text, message):
    assert _error(tmp_path, text) == message


def test_full_scale_speed_outside_the_usual_range_is_a_warning(tmp_path):
    text = ("cycle,mu,Q,creepage,speed,applied_mass\n0,0.5,8e4,0.01,45,0\n"
            "1,0.5,8e4,0.01,45,0\n")
    exp = load_experiment(*_write(tmp_path, text, kind="full-scale"))
    assert exp.warnings == ["column 'speed': 2 rows outside the usual 0-40 for a full-scale "
                            "(first: row 2, 45); check the unit"]
    assert _error(tmp_path, text.replace(",45,", ",150,"), kind="full-scale").startswith(
        "column 'speed' row 2: 150 is outside 0-60 for a full-scale")


def test_drop_missing_lists_the_rows_and_keeps_the_cycles(tmp_path):
    text = "\n".join([HEAD + ",humidity", ROWS[0] + ",60", ROWS[1].replace("1.5e9", "") + ",61",
                      ROWS[2].replace("0.48", "nan") + ",", ROWS[3] + ",63"]) + "\n"
    exp = load_experiment(*_write(tmp_path, text), drop_missing=True)
    assert len(exp) == 4 and list(exp.use) == [True, False, False, True]
    assert exp.dropped == [
        {"row": 3, "columns": ["p0"], "action": "left out of the fit"},
        {"row": 4, "columns": ["mu", "humidity"], "action": "left out of the fit"}]
    # conditions held from the row before, so the simulation keeps every cycle
    assert exp.data["p0"][1] == 1.5e9 and exp.data["humidity"][2] == 61.0
    assert exp.data["applied_mass"][1] == 5e-5  # its application is kept


def test_a_missing_cycle_with_an_application_is_warned_about(tmp_path):
    text = "\n".join([HEAD, ROWS[0], ROWS[1].replace("1,0.49", ",0.49"), ROWS[2]]) + "\n"
    exp = load_experiment(*_write(tmp_path, text), drop_missing=True)
    assert len(exp) == 2 and exp.dropped[0]["action"] == "removed (cycle unknown)"
    assert exp.warnings == ["row 3: an application of 5e-05 kg is lost: its cycle is missing"]


def test_time_stamps_count_cycles_from_speed_and_disc_radius(tmp_path):
    # 0.98 m/s on 23.5 mm: 6.6372 revolutions per second; rows 0.5 s apart are 3.32
    # revolutions apart: cycles 0, 3, 6, 9 (floor of the count 9.956), then two rows 0.01
    # and 0.02 revolutions later, still in cycle 9
    f = 0.98 / (2 * math.pi * 0.0235)
    t = [0.0, 0.5, 1.0, 1.5, 1.5 + 0.01 / f, 1.5 + 0.02 / f]
    text = "time,mu,creepage,p0,speed,applied_mass\n" + "".join(
        f"{ti:.10g},{0.5 - 0.01 * i},0.01,1.5e9,0.98,0\n" for i, ti in enumerate(t))
    exp = load_experiment(*_write(tmp_path, text))
    assert list(exp.data["cycle"]) == [0, 3, 6, 9]
    # the last three rows share cycle 9: mu averaged
    assert exp.data["mu"][3] == pytest.approx(np.mean([0.47, 0.46, 0.45]), rel=1e-12)
    assert exp.index_source == "time"
    assert any(n.startswith("2 rows share a load cycle") for n in exp.notes)


def test_revolution_counts_and_their_order(tmp_path):
    text = "revolutions,mu,creepage,p0,speed,applied_mass\n" + "".join(
        f"{r},0.5,0.01,1.5e9,0.98,0\n" for r in (1000.2, 1001.2, 1005.7))
    exp = load_experiment(*_write(tmp_path, text))
    assert list(exp.data["cycle"]) == [0, 1, 5]
    assert _error(tmp_path, text.replace("1005.7", "999")) == (
        "column 'revolutions' row 4: 999 follows 1001.2 (revolutions must not decrease)")


def test_applications_in_their_own_file(tmp_path):
    text = "cycle,mu,creepage,p0,speed\n" + "".join(
        f"{c},0.5,0.01,1.5e9,0.98\n" for c in (10, 20, 30, 40))
    csv, toml = _write(tmp_path, text)
    (tmp_path / "apps.csv").write_text("cycle,mass,mass_uncertainty\n5,5e-5,1e-6\n20,5e-5,1e-6\n"
                                       "25,4e-5,1e-6\n45,5e-5,1e-6\n")
    exp = load_experiment(csv, toml, applications=tmp_path / "apps.csv")
    assert exp.warnings == [
        "application of 5e-05 kg at cycle 5 (apps.csv row 2) comes before the log's first "
        "cycle 10: simulated at the first cycle",
        "application of 4e-05 kg at cycle 25 (apps.csv row 4) falls between logged cycles 20 "
        "and 30: simulated at cycle 25",
        "application of 5e-05 kg at cycle 45 (apps.csv row 5) comes after the log's last "
        "cycle 40: nothing left to predict, not simulated"]
    assert list(exp.applications["cycle"]) == [10, 20, 25]
    from torcreep.diagnosis.diagnose import RepeatedContactPredictor

    # the unlogged event is simulated at its own cycle (grid index 25 - 10)
    w = RepeatedContactPredictor(exp).weighed
    assert np.nonzero(w)[0].tolist() == [0, 10, 15] and w[15] == 4e-5


def test_applications_file_problems(tmp_path):
    text = HEAD + "\n" + "\n".join(ROWS) + "\n"
    csv, toml = _write(tmp_path, text)
    (tmp_path / "apps.csv").write_text("cycle,mass\n2,5e-5\n")
    with pytest.raises(ValueError, match=re.escape(
            f"{csv}: column 'applied_mass' gives applications and so does "
            f"'{tmp_path / 'apps.csv'}'; use one of them")):
        load_experiment(csv, toml, applications=tmp_path / "apps.csv")
    (tmp_path / "bad.csv").write_text("cycle,mass\n2,0.05\n")
    with pytest.raises(ValueError, match=re.escape(
            f"{tmp_path / 'bad.csv'}: column 'mass' row 2: 0.05 is outside 0-0.01 (masses are "
            "in kg: 0.05 g is 5e-5; a value like 0.05 is g)")):
        read_applications(tmp_path / "bad.csv", read_meta(toml), "twin-disc")


def test_field_applications_file_per_pass(tmp_path):
    text = "pass,x,mu,Q,speed,creepage\n1,0,0.3,8e4,10,0.01\n1,2.89,0.4,8e4,10,0.01\n" \
           "2,0,0.3,8e4,10,0.01\n"
    csv, toml = _write(tmp_path, text, kind="field")
    (tmp_path / "apps.csv").write_text("pass,mass\n1,2e-4\n3,2e-4\n")
    exp = load_experiment(csv, toml, applications=tmp_path / "apps.csv")
    assert list(exp.data["applied_mass"]) == [2e-4, 2e-4, 0.0]
    assert exp.warnings == ["application of 0.0002 kg at pass 3 (apps.csv row 3) lies outside "
                            "the survey's passes 1-2: not simulated"]


def test_cli_prints_warnings_and_passes_the_options(tmp_path, capsys):
    rng = np.random.default_rng(0)
    n = 400
    lines = [HEAD]
    for c in range(n):
        mu = 0.45 + rng.normal(0, 0.005)
        lines.append(f"{c},{'' if c in (50, 51) else f'{mu:.6f}'},0.01,1.5e9,0.98,0")
    csv, toml = _write(tmp_path, "\n".join(lines) + "\n")
    out = tmp_path / "d"
    assert main(["diagnose", str(csv), "--meta", str(toml), "--out", str(out)]) == 1
    assert "--drop-missing" in capsys.readouterr().err
    assert main(["diagnose", str(csv), "--meta", str(toml), "--out", str(out), "--drop-missing",
                 "--loss", "huber", "--min-effect", "0.003", "--folds", "5",
                 "--no-intervals"]) == 0
    text = capsys.readouterr().out
    assert "2 rows with a missing value left out (listed in report.md)" in text
    report = (out / "report.md").read_text()
    assert "## Rows left out" in report and "- row 52: mu missing; left out of the fit" in report
    assert "5 contiguous blocks of cycles" in report and "loss `huber`" in report


def test_reading_a_survey_with_lanes_does_not_load_the_predictor(tmp_path):
    # the reader checks a survey's [track]/[lanes] itself (survey_lanes lives in measured,
    # on sim.lateral): reading the meta does not import the field predictor (review L2)
    import subprocess
    import sys

    toml = tmp_path / "s.toml"
    toml.write_text('kind = "field"\nproduct = "FM-A"\n[lanes]\nedge_share = 0.1\n'
                    '[track]\nwander = 0.005\n')
    code = ("import sys; from torcreep.diagnosis.measured import read_meta, survey_lanes; "
            f"m = read_meta({str(toml)!r}); ln = survey_lanes(m); "
            "print(ln.edge_share, ln.layout.wander, 'torcreep.diagnosis.field' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0.1", "0.005", "False"]  # the values written above
    toml.write_text('kind = "field"\nproduct = "FM-A"\n[lanes]\nedge_shar = 0.1\n')
    with pytest.raises(ValueError, match=r"s\.toml: unknown key 'lanes\.edge_shar'"):
        read_meta(toml)  # still refused while reading, naming the file
