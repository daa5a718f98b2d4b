"""Coverage of the intervals on the suite's own independent generator (issue 20 point 3).

The ensembles of bench/bench_coverage.py (tests/blind_cases.py's model, AR(1) noise, Kalker's
c11 read 1 % stiffer), scored against the issue's targets. Long: behind the ``slow`` marker;
the calibration ensemble (40 calibrations, about 10 min of CPU; 354 of 380 = 93.2 % measured) also needs
TORCREEP_LONG_COVERAGE=1, so that CI's one slow run stays within its time.
"""

import os
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

import bench_coverage as cov  # noqa: E402

pytestmark = [pytest.mark.slow,
              pytest.mark.filterwarnings("ignore::torcreep.CalibrationRangeWarning")]


def test_diagnosis_95_percent_intervals_cover_90_to_98_percent(tmp_path):
    # 200 cases, one effect each (five families), truths drawn at random; a parameter of
    # a case whose candidate is not named counts as not covered. Target 90-98 % (issue
    # 20): binomial scatter at 95 % over ~360 parameters is about 1.2 %. Measured 337 of
    # 360 (93.6 %) over all, 337 of 352 (95.7 %) where named, since the noise is read as
    # AR(1) (before: 78.6 % over all, 33 cases not named).
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(200):
            folder = tmp_path / f"d{i}"
            folder.mkdir()
            rows += cov.run_diagnosis_case(i, folder)
    named = [r for r in rows if r[3] is not None]
    share_named = sum(r[2] for r in named) / len(named)
    share_all = sum(r[2] for r in rows) / len(rows)
    assert 0.90 <= share_named <= 0.98, (share_named, share_all)
    assert 0.90 <= share_all <= 0.98, (share_named, share_all)


@pytest.mark.skipif(not os.environ.get("TORCREEP_LONG_COVERAGE"),
                    reason="40 calibrations: set TORCREEP_LONG_COVERAGE=1")
def test_calibration_two_standard_errors_cover_93_to_97_percent():
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for product in ("FM-A", "TOR-hybrid"):
            for seed in range(20):
                rows += cov.run_calibration_seed(product, seed)
    share = sum(r[2] for r in rows) / len(rows)
    assert 0.93 <= share <= 0.97, share
