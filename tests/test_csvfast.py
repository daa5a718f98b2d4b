"""Issue 14: the compiled CSV writer gives Python's %-formatting byte for byte."""

import numpy as np
import pytest

pytest.importorskip("numba")

from torcreep.studies._csvfast import format_rows  # noqa: E402


def _python(block, precisions):
    """The reference: Python's own % operator, row by row."""
    fmt = ",".join("%d" if p == 0 else f"%.{p}g" for p in precisions) + "\n"
    return "".join(fmt % tuple(row) for row in block.tolist()).encode()


def _values(rng, n):
    """Magnitudes 1e-300..1e300, both signs, plus values that sit on rounding boundaries."""
    mags = 10.0 ** rng.uniform(-300, 300, n)
    v = np.where(rng.random(n) < 0.2, -mags, mags)
    edges = [0.0, -0.0, 1.0, 0.5, 1e-4, 1e-5, 9.9999999999995e-5, 1e11, 1e12, 1e13,
             999999999999.5, 123456789012.5, 0.1, 0.3, 2.5, 5e-324, 2.2250738585072014e-308,
             1.7976931348623157e308, 1e22, 1e23, 1e-290, 1e290, 99999.95, 0.000123456]
    return np.concatenate([v, edges, -np.asarray(edges)])


@pytest.mark.parametrize("precision", [1, 2, 6, 12, 13])
def test_same_text_as_python_over_all_magnitudes(precision):
    rng = np.random.default_rng(precision)  # seeded
    v = _values(rng, 20_000)
    block = v.reshape(-1, 1)
    assert format_rows(block, [precision]) == _python(block, [precision])


def test_same_text_near_powers_of_ten_and_halves():
    # every value within a few ulp of d.ddddd5 x 10^k and of 10^k: the hard roundings
    base = np.array([10.0 ** k for k in range(-30, 30)]
                    + [1.5 * 10.0 ** k for k in range(-30, 30)]
                    + [1.0000000000005 * 10.0 ** k for k in range(-30, 30)]
                    + [1.000005 * 10.0 ** k for k in range(-30, 30)])
    v = np.concatenate([np.nextafter(base, np.inf * s) for s in (-1, 1)] + [base]).reshape(-1, 1)
    for p in (6, 12):
        assert format_rows(v, [p]) == _python(v, [p])


def test_a_field_profile_table():
    # the columns of profiles.csv: pass (%d), x (%.6g), friction, adhesion, masses (%.12g)
    from torcreep.sim.field import simulate_field
    from torcreep.studies.run import profile_table
    from torcreep.studies.scenario import study_from_dict

    study = study_from_dict({"traffic": {"passes": 60}, "track": {"length": 200}}, where="")
    r = simulate_field(study.scenario, keep="all")
    cols = profile_table(r)
    block = np.column_stack([np.asarray(c, dtype=float) for c in cols.values()])
    prec = [0, 6, 12, 12, 12, 12]
    assert format_rows(block, prec) == _python(block, prec)


def test_integers_as_percent_d():
    block = np.array([[0.0, 1.0, -1.0, 123456789.0, 2.7, -2.7, -0.0, 9.0e15 - 1]]).T
    assert format_rows(block, [0]) == _python(block, [0])


def test_bad_input():
    with pytest.raises(ValueError, match="precisions"):
        format_rows(np.zeros((2, 1)), [14])
    with pytest.raises(ValueError, match="only finite"):
        format_rows(np.array([[np.nan]]), [12])


def test_write_table_writes_the_same_file_either_way(tmp_path, monkeypatch):
    from torcreep.studies import run

    rng = np.random.default_rng(7)  # seeded
    n = 3_000  # above the size from which the compiled writer is used
    cols = {"pass": np.arange(n, dtype=np.int64), "x_m": rng.uniform(0, 2000, n),
            "mu": rng.uniform(0.1, 0.6, n), "m_kg": 10.0 ** rng.uniform(-30, -3, n)}
    fast = run.write_table(tmp_path / "fast.csv", cols, {"x_m": "%.6g"})
    monkeypatch.setattr(run, "_compiled_csv_precisions", lambda columns, fmt: None)
    slow = run.write_table(tmp_path / "slow.csv", cols, {"x_m": "%.6g"})
    assert fast.read_bytes() == slow.read_bytes()
    assert fast.read_bytes().startswith(b"pass,x_m,mu,m_kg\n0,")



def test_chunks_join_to_the_same_text(tmp_path):
    import io

    from torcreep.studies._csvfast import write_rows

    rng = np.random.default_rng(11)  # seeded
    cols = [np.arange(1001.0), rng.uniform(0, 1, 1001), 10.0 ** rng.uniform(-20, 5, 1001)]
    fh = io.BytesIO()
    write_rows(fh, cols, [0, 6, 12], chunk=97)  # chunks of 97 rows and a last short one
    assert fh.getvalue() == _python(np.column_stack(cols), [0, 6, 12])
