"""Quantities with units on the command line and in scenario files (pint).

Every quantity a user types may carry a unit: ``80kN``, ``5%``, ``1500MPa``,
``0.2g``, ``3ml`` (a volume of product, turned into a mass with the product's
density), ``10m/s``, ``36km/h``. A bare number is in SI units (kg, N, m, m/s,
Pa; a ratio such as a creepage is a plain fraction, 0.05 = 5 %).

pint parses the text against a small registry of the units this field uses
(metre, second, gram with the SI prefixes micro to giga; newton, pascal, bar,
litre, tonne, minute, hour, percent). pint is imported on the first text with
a unit, never for a bare number, so ``torcreep --help`` and the FMU (which does
not use this module) do not pay for it. The common units that are a power of
ten times the SI unit (``0.2g``, ``80kN``, ``5%``, ``1500MPa``, ``1.5km``; table
:data:`_DECIMAL_UNITS`) are read without pint (importing it costs some 0.2-0.3 s),
with the same result: see :func:`_decimal_quantity`.

This module is the one place where text with a unit is read: :func:`to_si` for a
value of one kind (a bare number is SI), and :func:`quantity`, :func:`is_kind`,
:func:`magnitude` for the callers that interpret a quantity themselves (a study's
dose per 1000 axles, an axle load given as a mass, a density: torcreep.studies.units;
Polach's B in s/m: torcreep.studies.scenario). All share the registry and the
rounding of :func:`_tidy`.
"""

from __future__ import annotations

import re
from decimal import Decimal

from torcreep.errors import TorcreepInputError

__all__ = ["QUANTITIES", "to_si", "parse_quantity", "unit_registry", "is_volume", "is_bare_number",
           "quantity", "is_kind", "magnitude", "tidy", "unit_factor"]

#: kind -> (SI unit in pint's syntax, SI unit as printed, examples for messages)
QUANTITIES: dict[str, tuple[str, str, str]] = {
    "mass": ("kg", "kg", "0.2g, 200mg, 2e-4kg, 3ml (with the product's density)"),
    "force": ("N", "N", "80kN, 80000"),
    "speed": ("m/s", "m/s", "10m/s, 36km/h, 10"),
    "length": ("m", "m", "300m, 1.5km, 0.46"),
    "pressure": ("Pa", "Pa", "1500MPa, 1.5GPa, 1.5e9"),
    "ratio": ("", "", "5%, 0.05"),
    "inverse_length": ("1/m", "1/m", "0.1/m, 0.1"),
    "time_per_length": ("s/m", "s/m", "1s/m, 1"),
}

_DEFINITIONS = """\
meter = [length] = m = metre
second = [time] = s = sec
gram = [mass] = g
micro- = 1e-6 = µ- = u-
milli- = 1e-3 = m-
centi- = 1e-2 = c-
kilo- = 1e3 = k-
mega- = 1e6 = M-
giga- = 1e9 = G-
minute = 60 * second = min
hour = 3600 * second = h = hr
newton = kilogram * meter / second ** 2 = N
pascal = newton / meter ** 2 = Pa
bar = 1e5 * pascal
liter = 1e-3 * meter ** 3 = l = L = litre
tonne = 1000 * kilogram = t
percent = 0.01 = %
"""

_NUMBER = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*$")
_REGISTRY = None

#: Units read without pint: text -> (kind, factor to the SI unit as an exact decimal).
#: Only exact powers of ten (no km/h, no volumes: those go through pint).
_DECIMAL_UNITS: dict[str, tuple[str, str]] = {
    "kg": ("mass", "1"), "g": ("mass", "1e-3"), "mg": ("mass", "1e-6"), "t": ("mass", "1e3"),
    "N": ("force", "1"), "kN": ("force", "1e3"), "MN": ("force", "1e6"),
    "m/s": ("speed", "1"),
    "m": ("length", "1"), "mm": ("length", "1e-3"), "cm": ("length", "1e-2"),
    "km": ("length", "1e3"),
    "Pa": ("pressure", "1"), "kPa": ("pressure", "1e3"), "MPa": ("pressure", "1e6"),
    "GPa": ("pressure", "1e9"), "bar": ("pressure", "1e5"),
    "%": ("ratio", "1e-2"),
    "1/m": ("inverse_length", "1"), "/m": ("inverse_length", "1"),
}
_WITH_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S+?)\s*$")


def _decimal_quantity(text: str):
    """``(kind, value in SI)`` of ``"<number><unit>"`` with a unit of :data:`_DECIMAL_UNITS`, else None.

    The number times the unit's power of ten is computed exactly (decimal) and
    rounded once, then :func:`_tidy` rounds it to 15 significant digits, as
    after pint's conversion. Both give the same float: the exact product of a
    number of at most 15 significant digits and a power of ten has at most 15
    significant digits, and pint's result lies within a few units in the last
    place of it, closer than half a unit of the 15th digit. Numbers with more
    digits are left to pint.
    """
    m = _WITH_UNIT.match(text)
    if m is None:
        return None
    unit = _DECIMAL_UNITS.get(m.group(2))
    if unit is None:
        return None
    number = m.group(1)
    whole = number.lstrip("+-").partition(".")[0].partition("e")[0].partition("E")[0]
    if len(whole) > 1 and whole.startswith("0"):  # "01": pint (Python's tokenizer) reads 0 1
        return None
    mantissa = number.lstrip("+-").partition("e")[0].partition("E")[0].replace(".", "")
    if len(mantissa.lstrip("0")) > 15:
        return None
    kind, factor = unit
    return kind, _tidy(float(Decimal(number) * Decimal(factor)))


def unit_registry():
    """The shared pint registry (built on first use: about 10 ms after pint's import)."""
    global _REGISTRY
    if _REGISTRY is None:
        import pint

        reg = pint.UnitRegistry(None)
        for line in _DEFINITIONS.splitlines():
            reg.define(line)
        _REGISTRY = reg
    return _REGISTRY


def _kind_of(dim) -> str | None:
    reg = unit_registry()
    for kind, (si, _, _) in QUANTITIES.items():
        if reg.Quantity(1, si).dimensionality == dim:
            return kind
    if dim == reg.Quantity(1, "m**3").dimensionality:
        return "volume"
    return None


def parse_quantity(value, kind: str, name: str, *, density: float | None = None):
    """Parse a quantity; return ``(value_in_SI, was_volume)``.

    See :func:`to_si`; ``was_volume`` is True when a mass was given as a volume.
    """
    if kind not in QUANTITIES:
        raise TorcreepInputError(f"kind = {kind!r} is not one of {', '.join(QUANTITIES)}")
    si, si_text, examples = QUANTITIES[kind]
    what = "a number" if kind == "ratio" else f"a {kind.replace('_', ' ')}"
    if isinstance(value, bool):
        raise TorcreepInputError(f"{name} = {value!r} is not {what} (examples: {examples})")
    if isinstance(value, (int, float)):
        return float(value), False
    text = str(value).strip()
    if _NUMBER.match(text):
        return float(text), False
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise TorcreepInputError(f"{name} = {text!r} is not a finite number (examples: {examples})")
    fast = _decimal_quantity(text)
    if fast is not None and fast[0] == kind:
        return fast[1], False
    try:
        q = _pint_quantity(text)
    except Exception:  # pint's parser raises many types (undefined unit, syntax, tokenizer)
        raise TorcreepInputError(f"{name} = {str(value)!r} is not {what} (examples: {examples})") from None
    if kind == "mass" and is_kind(q, "m**3"):
        if density is None:
            raise TorcreepInputError(f"{name} = {text!r} is a volume; a mass is needed here "
                                     f"(examples: 0.2g, 200mg)")
        return _tidy(float(q.to("m**3").magnitude) * float(density)), True
    if not is_kind(q, si):
        got = _kind_of(q.dimensionality)
        got_text = f"a {got.replace('_', ' ')}" if got else f"in {q.units:~}"
        raise TorcreepInputError(f"{name} = {text!r} is {got_text}, not {what} "
                                 f"(examples: {examples}; a bare number is in {si_text or 'plain fractions'})")
    return magnitude(q, si), False


def _pint_quantity(text: str):
    """``text`` as a Quantity of the shared registry ("%" read as percent); pint's errors pass."""
    return unit_registry().Quantity(text.strip().replace("%", " percent"))


def quantity(value, name: str):
    """Text with a unit ("3 ml", "25 t", "1 s/m") as a pint Quantity of the shared registry.

    For callers that interpret a quantity themselves (:func:`is_kind`, :func:`magnitude`);
    a value of one kind in SI is :func:`to_si`.

    Parameters
    ----------
    value : str
        The text. A number that is not text is refused: the callers of this
        function need the unit.
    name : str
        What the user called it, for messages.

    Raises
    ------
    TorcreepInputError
        ``value`` is not text, or pint cannot read it; the message names ``name``
        and the value.
    """
    if isinstance(value, bool) or not isinstance(value, str):
        raise TorcreepInputError(f"{name} = {value!r} is not a quantity with a unit (example: '3 ml')")
    try:
        return _pint_quantity(value)
    except Exception as exc:  # pint raises several error types for bad text
        raise TorcreepInputError(f"{name} = {value!r} is not a quantity with a unit "
                                 f"({type(exc).__name__}: {exc})") from None


def is_kind(q, unit: str) -> bool:
    """True when Quantity ``q`` has the dimension of ``unit`` (pint's syntax: "kg", "m^3", "")."""
    return q.dimensionality == unit_registry().Quantity(1, unit).dimensionality


def magnitude(q, unit: str) -> float:
    """Quantity ``q`` as a float in ``unit`` ("" for a plain fraction), rounded as typed (:func:`_tidy`)."""
    return _tidy(float(q.to(unit).magnitude))


def tidy(v: float) -> float:
    """``v`` rounded to 15 significant digits: '0.2g' gives 0.0002 exactly as typed in kg.

    A conversion multiplies by decimal factors that binary floating point cannot
    hold exactly (0.2 g -> 0.00020000000000000001 kg); no typed value has more
    than 15 significant digits, so rounding there removes only that artefact.
    """
    return float(f"{v:.15g}")


_tidy = tidy  # the name used inside this module


def to_si(value, kind: str, name: str, *, density: float | None = None) -> float:
    """A quantity as a float in SI units; a bare number is already SI.

    Parameters
    ----------
    value : str, int or float
        The quantity: a number (SI) or text with a unit ("80kN", "5%", "36km/h").
    kind : str
        One of :data:`QUANTITIES`: mass, force, speed, length, pressure, ratio,
        inverse_length.
    name : str
        What the user called it (``--dose`` or ``application.dose``), for messages.
    density : float, optional
        Density of the product, so that a mass may be given as a volume ("3ml"). [kg/m^3]

    Returns
    -------
    float
        The value in kg, N, m/s, m, Pa, a fraction or 1/m.

    Raises
    ------
    ValueError
        Text that is not a quantity, or a quantity of another kind; the message
        names ``name``, the value and examples.
    """
    return parse_quantity(value, kind, name, density=density)[0]


def unit_factor(unit: str, si: str) -> float:
    """The number of ``si`` in one ``unit``: what a column given in ``unit`` is multiplied by.

    Parameters
    ----------
    unit : str
        A unit in pint's syntax ("kN", "km/h", "N/mm**2", "%"; "" for a plain number).
    si : str
        The SI unit wanted ("N", "m/s", "Pa"; "" for a plain fraction).

    Returns
    -------
    float
        The factor, not rounded (it is not a typed value): exact for the units of
        :data:`_DECIMAL_UNITS` (read without pint), pint's conversion for the others
        (1 km/h = 1/3.6 m/s). [si/unit]

    Raises
    ------
    TorcreepInputError
        ``unit`` is not a unit pint knows, or not of the dimension of ``si``.
    """
    if unit == si:
        return 1.0
    fast = _DECIMAL_UNITS.get(unit)
    if fast is not None and QUANTITIES[fast[0]][0] == si:
        return float(Decimal(fast[1]))
    try:
        return float(unit_registry().Quantity(1, unit.replace("%", "percent")).to(si).magnitude)
    except Exception:  # pint raises several error types (undefined unit, dimensionality)
        raise TorcreepInputError(f"unit = {unit!r} is not a unit of {si or 'a plain fraction'}") from None


def is_bare_number(value) -> bool:
    """True for a number without a unit: an int or float, or text such as "80e3" or " 5 "."""
    return isinstance(value, (int, float)) or bool(_NUMBER.match(str(value)))


def is_volume(value) -> bool:
    """True when ``value`` is text with a unit of volume ("3ml")."""
    if not isinstance(value, str) or _NUMBER.match(value):
        return False
    if _decimal_quantity(value.strip()) is not None:  # a mass, force, ...: not a volume
        return False
    try:
        q = _pint_quantity(value)
    except Exception:
        return False
    return hasattr(q, "dimensionality") and is_kind(q, "m**3")
