"""Bad input: a ValueError naming the parameter, its value and the accepted range."""

import math
import re

import pytest

import torcreep
from torcreep.physics.tor import consumption_rate, wheel_rail_interaction

FM_A = torcreep.get_product("FM-A")
ELL = torcreep.hertz_ellipse(80e3)


def test_negative_load():
    with pytest.raises(ValueError, match=re.escape(
            "Q = -5.0 is outside the accepted range >= 0 N")):
        torcreep.hertz_ellipse(-5.0)
    with pytest.raises(ValueError, match=re.escape(
            "Q = -1000.0 is outside the accepted range >= 0 N")):
        torcreep.tor_creep_force(-1000.0, 10.0, 0.01, 0, 0, 0.5, ELL.a, ELL.b)


def test_nan_creepage():
    with pytest.raises(ValueError, match=re.escape(
            "cx = nan is outside the accepted range [-1, 1]")):
        torcreep.tor_creep_force(80e3, 10.0, math.nan, 0, 0, 0.5, ELL.a, ELL.b)
    with pytest.raises(ValueError, match=re.escape(
            "cy[2] = nan is outside the accepted range [-1, 1]")):
        torcreep.tor_creep_force_vec(80e3, 10.0, 0.01, [0, 0, math.nan], 0, 0.5, ELL.a, ELL.b)


def test_creepage_beyond_one():
    with pytest.raises(ValueError, match=re.escape(
            "cx = 1.5 is outside the accepted range [-1, 1]")):
        torcreep.tor_creep_force(80e3, 10.0, 1.5, 0, 0, 0.5, ELL.a, ELL.b)


def test_unknown_product():
    with pytest.raises(ValueError, match=re.escape("product = 'Graphite' is not in the catalogue")):
        torcreep.get_product("Graphite")


def test_negative_mass():
    with pytest.raises(ValueError, match=re.escape(
            "m = -1e-06 is outside the accepted range >= 0 kg")):
        consumption_rate(-1e-6, 1e-4, FM_A)
    with pytest.raises(ValueError, match=re.escape(
            "m_wheel = -2e-06 is outside the accepted range >= 0 kg")):
        wheel_rail_interaction(1e-4, -2e-6, 1, 1e-4, FM_A, 0.58, 1.0, 1.0)


def test_bad_geometry_and_parameters():
    with pytest.raises(ValueError, match=re.escape(
            "wheel_radius = 0.0 is outside the accepted range > 0 m")):
        torcreep.hertz_ellipse(80e3, wheel_radius=0.0)
    with pytest.raises(ValueError, match=re.escape("nu = 0.7 is outside the accepted range [0, 0.5]")):
        torcreep.kalker_coefficients(1.0, 0.7)
    with pytest.raises(ValueError, match=re.escape("kA = 1.5 is outside the accepted range (0, 1]")):
        torcreep.PolachParameters(kA=1.5)


def test_unknown_study_plan_and_sensitivity_keys_are_named_with_the_known_ones():
    # one check (torcreep._validation.check_keys) for [study], [plan] and [sensitivity]:
    # every unknown key as section.key, then the known keys, sorted
    from torcreep._validation import check_keys
    from torcreep.studies.plan import plan_from_dict

    with pytest.raises(ValueError, match=r"^f\.toml: unknown key\(s\) plan\.a, plan\.zz; "
                                         r"known: band, every$"):
        check_keys({"band": 1, "zz": 2, "a": 3}, {"every", "band"}, "f.toml", "plan")
    with pytest.raises(ValueError, match=r"^p\.toml: unknown key\(s\) plan\.bnd; known: band, "):
        plan_from_dict({"plan": {"bnd": [0.2, 0.3]}}, "p.toml")
