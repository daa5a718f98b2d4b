"""Quantities with units in study files (pint): doses, axle loads, speeds, densities.

A study file may write ``dose = "3 ml"``, ``axle_load = "25 t"``, ``speed = "60 km/h"``
or ``density = "1.05 g/ml"``; everything is converted to SI here, once, on the
client, so the scenarios sent to the workers hold plain SI numbers. The text is read
by torcreep._units, the one units parser (:func:`torcreep._units.quantity`, its
registry and rounding); what is particular to studies lives here: doses per 1000
axles, axle loads given as a mass, densities. A plain number is already SI (kg, N,
m/s, kg/m^3), except where a function says it needs a unit.
"""

from __future__ import annotations

import functools
import math
import re

from torcreep._units import is_kind, magnitude, quantity, tidy
from torcreep.errors import TorcreepInputError

__all__ = ["quantity", "parse_mass_kg", "parse_speed", "parse_density", "parse_axle_load",
           "parse_fraction", "Dose", "parse_dose", "STANDARD_GRAVITY"]

#: Standard gravity, to turn an axle load given as a mass into a force. [m/s^2]
STANDARD_GRAVITY = 9.80665

_PER_AXLES = re.compile(r"^\s*(?P<q>.+?)\s*(?:/|\bper\b)\s*(?P<n>[0-9]+(?:\.[0-9]*)?(?:[eE][0-9]+)?)?"
                        r"\s*axles?\s*$", re.IGNORECASE)


def _si(value, name: str, dimension: str, unit: str, example: str, plain_ok: bool = True) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not plain_ok:
            raise TorcreepInputError(f"{name} = {value!r} needs a unit (example: {example!r})")
        v = float(value)
    else:
        q = quantity(value, name)
        if not is_kind(q, unit):
            raise TorcreepInputError(f"{name} = {value!r} is not {dimension} (example: {example!r})")
        v = magnitude(q, unit)
    if not math.isfinite(v):
        raise TorcreepInputError(f"{name} = {value!r} is not a finite {dimension}")
    return v


def parse_mass_kg(value, name: str = "mass") -> float:
    """A mass: "2 g", "2e-3 kg"; a plain number is kg. [kg]"""
    return _si(value, name, "a mass", "kg", "2 g")


def parse_speed(value, name: str = "speed") -> float:
    """A speed: "60 km/h", "16.7 m/s"; a plain number is m/s. [m/s]"""
    return _si(value, name, "a speed", "m/s", "60 km/h")


def parse_density(value, name: str = "density") -> float:
    """A density: "1.05 g/ml", "1050 kg/m^3"; a plain number is kg/m^3. [kg/m^3]"""
    v = _si(value, name, "a density", "kg/m^3", "1.0 g/ml")
    if v <= 0:
        raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range > 0 kg/m^3")
    return v


def parse_fraction(value, name: str) -> float:
    """A plain number or a percentage ("0.5 %"). [-]"""
    return _si(value, name, "a dimensionless number", "", "0.5 %")


def parse_axle_load(value, name: str = "axle_load") -> float:
    """An axle load as a mass ("25 t", x standard gravity) or a force ("245 kN"). [N]

    A plain number is refused: "25" could mean tonnes or newtons.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        raise TorcreepInputError(f"{name} = {value!r} needs a unit: a mass such as '25 t' or a force "
                                 "such as '245 kN'")
    q = quantity(value, name)
    if is_kind(q, "kg"):
        v = tidy(float(q.to("kg").magnitude) * STANDARD_GRAVITY)
    elif is_kind(q, "N"):
        v = magnitude(q, "N")
    else:
        raise TorcreepInputError(f"{name} = {value!r} is neither a mass ('25 t') nor a force ('245 kN')")
    if not (math.isfinite(v) and v >= 0):
        raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range >= 0")
    return v


class Dose:
    """A dose as written in a study: per activation (mass or volume) or per 1000 axles.

    Attributes
    ----------
    text : str
        As written (for the results table).
    kind : {"mass", "volume"}
        What the number measures.
    per_axles : float or None
        None for a dose per activation; else the number of axles the amount is
        spread over (1000 for "0.3 L per 1000 axles"). [-]
    amount : float
        The mass [kg] or volume [m^3] (per activation, or per ``per_axles`` axles).
    """

    __slots__ = ("text", "kind", "per_axles", "amount")

    def __init__(self, text, kind, per_axles, amount):
        self.text, self.kind, self.per_axles, self.amount = text, kind, per_axles, amount

    def __setattr__(self, key, value):  # shared by parse_dose's cache: set once
        if hasattr(self, key):
            raise AttributeError(f"Dose.{key} is read-only")
        object.__setattr__(self, key, value)

    def per_activation_kg(self, every: int, density: float | None, name: str = "dose") -> float:
        """Mass per activation for an application every ``every`` axles. [kg]

        Parameters
        ----------
        every : int
            Axles between activations. [-]
        density : float or None
            Product density, needed for a volume. [kg/m^3]
        """
        amount = self.amount
        if self.per_axles is not None:
            amount = amount * every / self.per_axles
        if self.kind == "mass":
            return tidy(amount)
        if density is None:
            raise TorcreepInputError(f"{name} = {self.text!r} is a volume: give the product's density "
                                     "(density = \"1.0 g/ml\" in [study], or in the catalogue entry)")
        return tidy(amount * density)


def parse_dose(value, name: str = "dose") -> Dose:
    """A dose: "2 g", "3 ml" (per activation), "0.3 L per 1000 axles", "90 g/1000 axles".

    A plain number is kg per activation (as in a scenario file).
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = float(value)
        if not (math.isfinite(v) and v > 0):
            raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range > 0 kg")
        return Dose(repr(value), "mass", None, v)
    if not isinstance(value, str):
        raise TorcreepInputError(f"{name} = {value!r} is not a dose (examples: '2 g', '3 ml', "
                                 "'0.3 L per 1000 axles')")
    return _parse_dose_text(value, name)


@functools.lru_cache(maxsize=4096)
def _parse_dose_text(value: str, name: str) -> Dose:
    """parse_dose of a text, remembered: a study repeats a few doses over many rows."""
    text, per = value, None
    m = _PER_AXLES.match(value)
    if m:
        text, per = m.group("q"), float(m.group("n") or 1)
        if per <= 0:
            raise TorcreepInputError(f"{name} = {value!r}: the number of axles must be > 0")
    q = quantity(text, name)
    if is_kind(q, "kg"):
        kind, amount = "mass", magnitude(q, "kg")
    elif is_kind(q, "m^3"):
        kind, amount = "volume", magnitude(q, "m^3")
    else:
        raise TorcreepInputError(f"{name} = {value!r} is neither a mass nor a volume (examples: '2 g', "
                                 "'3 ml', '0.3 L per 1000 axles')")
    if not (math.isfinite(amount) and amount > 0):
        raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range > 0")
    return Dose(value, kind, per, amount)
