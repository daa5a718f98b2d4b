"""Issue 22 point 6: one decision in one place (reach, units, consumption law, defaults).

Hand values for the shared pieces (torcreep._reach, torcreep._units), and checks on the
package's source that the decisions are not made again elsewhere; each source check is
also run on a small synthetic text that breaks it, so a check that could never fail
would show here.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from torcreep._reach import reach, reach_index
from torcreep._units import is_kind, magnitude, quantity, to_si, unit_factor
from torcreep.defaults import DEFAULTS

SRC = Path(__file__).resolve().parents[1] / "fmu_src" / "torcreep"


def _nodes(src: Path, skip: str = ""):
    """(module path relative to ``src``, node) for every AST node of every module but ``skip``."""
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src).as_posix()
        if rel != skip:
            for node in ast.walk(ast.parse(path.read_text())):
                yield rel, node

# ----------------------------------------------------------------------------- reach

X = np.array([0.0, 10.0, 20.0, 30.0, 40.0])  # track points every 10 m [m]


def test_reach_index_by_hand():
    # band [-0.01, 0.01]: points 0, 1 outside, 2 inside, 3 outside, 4 inside -> index 4
    # (one past the last point outside, point 3)
    assert reach_index([0.3, 0.1, 0.0, -0.02, 0.005], -0.01, 0.01) == 4
    # one-sided (only a lower bound): -0.02 at point 3 is below; 0.3 above is not outside
    assert reach_index([0.3, 0.1, 0.0, -0.02, 0.005], -0.01) == 4
    assert reach_index([-0.3, 0.3, 0.0, 0.3, 0.005], -0.01) == 1  # only point 0 is below
    assert reach_index([0.0] * 5, -0.01, 0.01) == 0  # inside everywhere
    assert reach_index([0.0, 0.0, 0.0, 0.0, 0.5], -0.01, 0.01) == 5  # last point outside: n
    # the bounds are inclusive: exactly -0.01 and 0.01 are inside
    assert reach_index([0.5, -0.01, 0.01, 0.0, 0.0], -0.01, 0.01) == 1
    assert reach_index([0.5, math.nan, 0.0, 0.0, 0.0], -0.01, 0.01) == 1  # NaN counts as inside


def test_reach_index_of_several_profiles_with_their_own_bands():
    mu = np.array([[0.30, 0.40, 0.565, 0.575, 0.58],    # below 0.57 up to point 2 -> 3
                   [0.58, 0.58, 0.58, 0.58, 0.58],      # clean everywhere -> 0
                   [0.30, 0.30, 0.30, 0.30, 0.30]])     # never returns -> 5
    lower = np.array([0.57, 0.57, 0.57])[:, None]      # mu_clean 0.58 - tolerance 0.01
    assert reach_index(mu, lower).tolist() == [3, 0, 5]
    # one band per profile: with 0.20 as the lower bound the third profile is inside
    assert reach_index(mu, np.array([0.57, 0.57, 0.20])[:, None]).tolist() == [3, 0, 0]


def test_reach_rules_by_hand():
    d = [0.3, 0.1, 0.0, -0.02, 0.005]  # friction deficit [-]
    # two-sided: back within 0.01 at x[4] = 40 m for good
    assert reach(X, d, -0.01, 0.01, beyond="none") == (40.0, True)
    # one-sided (deficit above 0.01 only): -0.02 counts as returned -> x[2] = 20 m
    assert reach(X, d, upper=0.01, beyond="none") == (20.0, True)
    # still outside at the last point: None or the track end, never reached
    assert reach(X, [0.3] * 5, -0.01, 0.01, beyond="none") == (None, False)
    assert reach(X, [0.3] * 5, -0.01, 0.01, beyond="end") == (40.0, False)
    # inside everywhere: x[0], or the value asked for
    assert reach(X + 5.0, [0.0] * 5, -0.01, 0.01, beyond="end") == (5.0, True)
    assert reach(X + 5.0, [0.0] * 5, -0.01, 0.01, beyond="end", everywhere=0.0) == (0.0, True)
    with pytest.raises(ValueError, match=r"^beyond = 'last' is not one of none, end$"):
        reach(X, d, beyond="last")


def test_both_callers_are_the_one_rule():
    from torcreep.diagnosis.adequacy import reach as survey_reach
    from torcreep.studies.metrics import reach as study_reach

    mu = [0.30, 0.40, 0.595, 0.575, 0.58]  # 0.595: 0.015 above clean
    # study: one-sided (mu >= 0.58 - 0.01 counts), so 0.595 is returned -> x[2] = 20 m
    assert study_reach(X, mu, 0.58, 0.01) == (20.0, True)
    # survey: two-sided on the deficit 0.58 - mu (-0.015 at point 2 is off) -> x[3] = 30 m
    assert survey_reach(X, 0.58 - np.array(mu)) == 30.0
    # never back: the study gives the track end, the survey None
    assert study_reach(X, [0.3] * 5, 0.58, 0.01) == (40.0, False)
    assert survey_reach(X, np.full(5, 0.28)) is None


def test_one_definition_of_reach():
    defs = _functions_named("reach")
    # the rule, and the two callers' thin forms (each one line calling torcreep._reach.reach)
    assert sorted(defs) == ["_reach.py", "diagnosis/adequacy.py", "studies/metrics.py"]
    for path in ("diagnosis/adequacy.py", "studies/metrics.py"):
        body = [n for n in defs[path].body if not isinstance(n, ast.Expr)]  # not the docstring
        assert len(body) == 1 and "shared_reach" in ast.unparse(body[0]), path


def _functions_named(name: str, src: Path = SRC) -> dict:
    return {rel: node for rel, node in _nodes(src)
            if isinstance(node, ast.FunctionDef) and node.name == name}


def test_the_reach_count_can_fail(tmp_path):
    (tmp_path / "a.py").write_text("def reach(x):\n    return x\n")
    (tmp_path / "b.py").write_text("class C:\n    def reach(self):\n        return 1\n")
    assert sorted(_functions_named("reach", tmp_path)) == ["a.py", "b.py"]


# ----------------------------------------------------------------------------- units

@pytest.mark.parametrize("unit,si,factor", [
    ("kN", "N", 1e3),            # kilo = 1e3 exactly (decimal table)
    ("km/h", "m/s", 1 / 3.6),    # 1000 m / 3600 s
    ("N/mm**2", "Pa", 1e6),      # 1 N / 1e-6 m^2
    ("%", "", 0.01),
    ("min", "s", 60.0),
    ("mg", "kg", 1e-6),
    ("", "", 1.0),
])
def test_unit_factor_by_hand(unit, si, factor):
    # the factors are exact decimal or the correctly rounded quotient: equal to the bit
    assert unit_factor(unit, si) == factor


def test_unit_factor_refuses_another_dimension():
    with pytest.raises(ValueError, match=r"^unit = 'kg' is not a unit of m/s$"):
        unit_factor("kg", "m/s")


def test_quantity_kind_and_magnitude_by_hand():
    q = quantity("1.05 g/ml", "density")
    assert is_kind(q, "kg/m^3") and not is_kind(q, "kg")
    assert magnitude(q, "kg/m^3") == 1050.0  # 1.05e-3 kg / 1e-6 m^3, rounded as typed
    assert magnitude(quantity("0.5 %", "f"), "") == 0.005
    with pytest.raises(ValueError, match=r"^density = 1\.05 is not a quantity with a unit "
                                         r"\(example: '3 ml'\)$"):
        quantity(1.05, "density")


def test_polach_b_with_a_unit_by_hand():
    # 2 ms/mm = 2e-3 s / 1e-3 m = 2 s/m
    assert to_si("2 ms/mm", "time_per_length", "model.polach_B") == 2.0
    with pytest.raises(ValueError, match=r"^model\.polach_B = '1 m/s' is a speed, not a time per "
                                         r"length \(examples: 1s/m, 1; a bare number is in s/m\)$"):
        to_si("1 m/s", "time_per_length", "model.polach_B")


def _pint_readers(src: Path = SRC) -> list:
    """Modules that build a pint Quantity or registry themselves (``X.Quantity(...)``)."""
    return sorted({rel for rel, node in _nodes(src) if isinstance(node, ast.Call) and
                   isinstance(node.func, ast.Attribute) and
                   node.func.attr in ("Quantity", "UnitRegistry")})


def test_one_units_parser():
    assert _pint_readers() == ["_units.py"]


def test_the_units_check_can_fail(tmp_path):
    (tmp_path / "m.py").write_text("def f(r):\n    return r().Quantity('3 ml')\n")
    assert _pint_readers(tmp_path) == ["m.py"]


# ----------------------------------------------------------------------------- Eq. 5, 6

def _factor_callers(src: Path = SRC) -> list:
    """Modules other than physics/tor.py calling Eq. 5 or 6 directly."""
    names = {"pressure_factor", "creepage_factor", "pressure_factor_power", "creepage_factor_power"}
    return sorted({rel for rel, node in _nodes(src, skip="physics/tor.py")
                   if isinstance(node, ast.Call) and
                   (node.func.id if isinstance(node.func, ast.Name)
                    else getattr(node.func, "attr", None)) in names})


def test_every_caller_takes_the_consumption_law():
    assert _factor_callers() == []


def test_the_consumption_law_check_can_fail(tmp_path):
    (tmp_path / "m.py").write_text("from x import tor\n\ndef f(p):\n    return tor.pressure_factor(p, 1)\n")
    assert _factor_callers(tmp_path) == ["m.py"]


def test_twin_disc_default_factors_are_eq_5_and_6_by_hand():
    from torcreep.physics.tor import ConsumptionLaw

    law = ConsumptionLaw(kp=0.5, kc=2.0)
    # Eq. 5: 1 + 0.5 (2356 MPa / 1178 MPa - 1) = 1.5; Eq. 6: 1 + 2 (0.03 / 0.01 - 1) = 5
    f_p, f_c = law.factors(2356e6, 0.03, 0.0)
    assert f_p == pytest.approx(1.5, rel=1e-15) and f_c == pytest.approx(5.0, rel=1e-15)


# ----------------------------------------------------------------------------- defaults

#: names a signature or a field uses for a field of torcreep.defaults.Defaults
_SYNONYMS = {"r0": "wheel_radius", "rail_radius": "rail_profile_radius", "mu0": "mu_clean",
             "A": "polach_A", "B": "polach_B", "kA": "polach_kA", "kS": "polach_kS",
             "density": "product_density"}


def _retyped_defaults(src: Path = SRC) -> list:
    """Defaults of arguments and dataclass fields that retype a value of DEFAULTS."""
    values = {f.name: getattr(DEFAULTS, f.name) for f in dataclasses.fields(DEFAULTS)}
    out = []
    for rel, node in _nodes(src, skip="defaults.py"):
        pairs = []
        if isinstance(node, ast.FunctionDef):
            a = node.args
            pos = a.posonlyargs + a.args
            pairs += list(zip(pos[len(pos) - len(a.defaults):], a.defaults))
            pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
            pairs = [(k.arg, d) for k, d in pairs]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and \
                node.value is not None:
            pairs = [(node.target.id, node.value)]
        for name, d in pairs:
            text = ast.unparse(d)
            literal = text in ("math.inf", "inf") or \
                (isinstance(d, ast.Constant) and isinstance(d.value, (int, float)))
            if _SYNONYMS.get(name, name) in values and literal:
                out.append(f"{rel}:{d.lineno} {name} = {text}")
    return out


def test_defaults_are_read_from_defaults():
    assert _retyped_defaults() == []


def test_the_defaults_check_can_fail(tmp_path):
    (tmp_path / "m.py").write_text("def hertz(Q, wheel_radius=0.46, nu=DEFAULTS.nu, r0=0.5):\n"
                                   "    return Q\n")
    assert _retyped_defaults(tmp_path) == ["m.py:1 wheel_radius = 0.46", "m.py:1 r0 = 0.5"]
