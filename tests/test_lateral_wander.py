"""The per-pass wander's distribution (TrackLayout.wander_kind): normal (default) or uniform."""

import math

import numpy as np
import pytest

from torcreep.sim.lateral import TrackLayout


def test_uniform_wander_has_the_given_spread_and_bounds():
    lay = TrackLayout(wander=0.004, seed=7, wander_kind="uniform")
    y = lay.offsets(20000)
    half = 0.004 * math.sqrt(3.0)  # uniform on [-h, h] has standard deviation h / sqrt(3)
    assert np.all(np.abs(y) <= half)
    # sampling error of a standard deviation over 20000 draws: ~0.5 %; 3 % is a loose bound
    assert np.std(y) == pytest.approx(0.004, rel=0.03)
    np.testing.assert_array_equal(y, TrackLayout(wander=0.004, seed=7,
                                                 wander_kind="uniform").offsets(20000))


def test_normal_stays_the_default_and_from_dict_reads_the_kind():
    a = TrackLayout(wander=0.002, seed=1)
    assert a.wander_kind == "normal"
    b = TrackLayout.from_dict({"wander": 0.002, "seed": 1, "wander_kind": "uniform"})
    assert b.wander_kind == "uniform" and not np.allclose(a.offsets(10), b.offsets(10))
    assert np.all(np.abs(a.offsets(5000)) <= 3 * 0.002)  # normal, clipped at 3 sigma


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="wander_kind"):
        TrackLayout(wander=0.002, wander_kind="laplace")
