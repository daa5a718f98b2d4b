import pytest

import torcreep


@pytest.fixture(autouse=True)
def _fresh_warnings():
    """Calibration-range warnings are once per cause per process; reset per test."""
    torcreep.reset_warnings()
    yield
    torcreep.reset_warnings()


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory):
    """The TorCreep FMU (4 wheels), built once per test session by build_fmu.py."""
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root))
    try:
        import build_fmu
    finally:
        sys.path.remove(str(root))
    return build_fmu.build(4, tmp_path_factory.mktemp("fmu") / "TorCreep.fmu")
