"""The curve_reach study: edge transfer reproduces the field finding qualitatively.

Field finding (Proc IMechE Part F, doi 10.1177/09544097221076258): a wayside friction
modifier is not detectable ~200 m past the unit on tangent track, yet detectable on the
curve that starts ~500 m downstream up to ~2 km. The study's parameters are illustrative,
not calibrated against that site; these tests check the qualitative claims of issue 10.
"""

import warnings

import numpy as np
import pytest

import torcreep
from torcreep.cli import main
from torcreep.studies.curves import run_lane_study, survey_friction
from torcreep.studies.scenario import load_study


@pytest.fixture(scope="module")
def runs():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        study = load_study("curve_reach")
        return study, run_lane_study(study)


def reduction(study, r):
    return study.scenario.polach.mu0 - survey_friction(r)


def test_tangent_returns_to_clean_by_300_m(runs):
    # issue 10: on tangent track friction returns to within 0.01 of clean by 300 m
    study, rr = runs
    for label in ("tangent", "study"):
        r = rr[label]
        red = reduction(study, r)
        stop = 500.0 if label == "study" else np.inf  # the study's tangent ends at 500 m
        part = (r.x >= 300.0) & (r.x < stop)
        assert np.max(np.abs(red[part])) < 0.01, label


def test_curve_keeps_friction_low_beyond_1500_m(runs):
    # issue 10: with a curve from 500 m, a reduction of at least 0.03 persists beyond 1.5 km
    study, rr = runs
    r = rr["study"]
    assert np.min(reduction(study, r)[r.x >= 1500.0]) >= 0.03


def test_without_edge_transfer_the_curve_shows_none(runs):
    # the same layout with edge_share = 0: no reduction on the curve (below 0.01
    # everywhere past the transition's end at 550 m)
    study, rr = runs
    r = rr["no edge transfer"]
    assert np.max(np.abs(reduction(study, r)[r.x >= 560.0])) < 0.01


def test_ledger_of_the_study(runs):
    _, rr = runs
    for r in rr.values():
        assert r.ledger["closure_rel"] <= 1e-13


def test_field_cli_with_layout_file(tmp_path, capsys):
    lay = tmp_path / "layout.toml"
    lay.write_text('[track]\nrail = "right"\nwander = 0.001\nlength = 60.0\n'
                   '[[track.segments]]\nkind = "tangent"\nlength = 20.0\n'
                   '[[track.segments]]\nkind = "transition"\nlength = 10.0\n'
                   '[[track.segments]]\nkind = "curve"\nlength = 100.0\ndirection = "left"\n'
                   '[lanes]\nedge_share = 0.1\n')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        rc = main(["field", "--layout", str(lay), "--passes", "5", "--out", str(tmp_path / "o")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "x 36 lanes" in out and "edge share 0.1" in out
    for f in ("profiles.csv", "lanes.csv", "summary.csv", "ledger.json", "scenario.toml",
              "track.png", "lanes.png", "damage.png"):
        assert (tmp_path / "o" / f).exists(), f
    # the written scenario reruns
    again = load_study(tmp_path / "o" / "scenario.toml")
    assert again.lanes.edge_share == 0.1 and again.lanes.layout.rail == "right"
    assert again.scenario.track_length == 60.0


def test_unknown_lanes_key_is_rejected():
    with pytest.raises(ValueError, match=r"^scenario: unknown key 'lanes.width'; known: "
                       r"head_width, lane_width, edge_share$"):
        torcreep.studies.scenario.study_from_dict({"lanes": {"width": 1.0}})
