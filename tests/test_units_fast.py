"""Issue 14: the common units are read without pint, with pint's result to the last bit."""

import random
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from torcreep import _units
from torcreep._units import _DECIMAL_UNITS, _decimal_quantity, is_volume, to_si


def _pint_si(text: str, kind: str) -> float:
    """The value through pint, as before the fast path (the reference)."""
    reg = _units.unit_registry()
    q = reg.Quantity(text.replace("%", " percent"))
    si = _units.QUANTITIES[kind][0]
    return _units._tidy(float(q.to(si).magnitude) if si else float(q.to("").magnitude))


def _numbers(rng: random.Random, count: int):
    """Numbers as a user types them: 1 to 15 significant digits, fixed or with an exponent."""
    for _ in range(count):
        digits = rng.randint(1, 15)
        mantissa = str(rng.randrange(10 ** (digits - 1), 10 ** digits))
        point = rng.randint(0, digits)
        text = (mantissa[:point] or "0") + ("." + mantissa[point:] if point < digits else "")
        if rng.random() < 0.3:
            text += f"e{rng.randint(-12, 12)}"
        yield ("-" if rng.random() < 0.1 else "") + text


@pytest.mark.parametrize("unit", sorted(_DECIMAL_UNITS))
def test_fast_path_equals_pint_bit_for_bit(unit):
    kind = _DECIMAL_UNITS[unit][0]
    rng = random.Random(f"units-{unit}")  # seeded: the same numbers every run
    edge = ["0", "1", "9.99999999999999", "0.999999999999999", "999999999999999",
            "0.000999999999999999", "1e-30", "5", ".5", "5."]
    fast_count = 0
    texts = [f"{number}{sep}{unit}" for number in [*edge, *_numbers(rng, 400)]
             for sep in ("", " ")]
    for text in texts:
        fast = _decimal_quantity(text)
        if fast is not None:
            fast_count += 1
            assert fast[0] == kind, text
            assert fast[1] == _pint_si(text, kind), text  # the same float, not just close
        assert to_si(text, kind, "x") == _pint_si(text, kind), text
    # all but "01/m"-like text (a number glued to "1/m": pint reads 0 1/m) take the fast path
    assert fast_count >= 0.45 * len(texts) if unit == "1/m" else fast_count == len(texts)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=1e-12, max_value=1e12), st.sampled_from(sorted(_DECIMAL_UNITS)))
def test_fast_path_equals_pint_for_any_float_repr(x, unit):
    text = f"{x!r}{unit}"  # up to 17 significant digits: more than 15 are left to pint
    kind = _DECIMAL_UNITS[unit][0]
    assert to_si(text, kind, "x") == _pint_si(text, kind)


@pytest.mark.parametrize("text", ["36km/h", "3ml", "1 cm**3", "600m/min", "36 km / h", "lots",
                                  "1.2345678901234567g", "0.8 mN"])
def test_other_text_is_left_to_pint(text):
    assert _decimal_quantity(text) is None


def test_a_unit_of_another_kind_still_gets_pints_message():
    with pytest.raises(ValueError, match="is a length, not a mass"):
        to_si("0.2m", "mass", "--dose")
    assert not is_volume("0.2g") and is_volume("3ml")


def test_the_default_study_loads_no_pint():
    # the default dose "0.2g" and the command line's "80kN", "5%" need no unit registry
    code = ("import sys; from torcreep.studies.scenario import study_from_dict; "
            "from torcreep._units import is_volume; "
            "s = study_from_dict({'traffic': {'load': '80kN', 'creepage': '5%'}}, where=''); "
            "is_volume(s.source['application']['dose']); print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
