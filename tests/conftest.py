import pytest

import torcreep


@pytest.fixture(autouse=True)
def _fresh_warnings():
    """Calibration-range warnings are once per cause per process; reset per test."""
    torcreep.reset_warnings()
    yield
    torcreep.reset_warnings()
