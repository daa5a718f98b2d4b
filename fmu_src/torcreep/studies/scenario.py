"""Field scenarios as TOML files: save a study, share it, rerun it.

Layout (every section and key optional; defaults in brackets, R21)::

    [scenario]      name, description, figures [{}: output figure -> the report's
                    figure it reproduces, e.g. { passes = "Figure 49" }, for titles]
    [product]       name ["FM-A"], catalogue [built-in only]
    [application]   dose ["0.2g"; number = kg, or "0.2g", "2e-4kg", "200mg",
                    "3ml" (with the product's density)],
                    every [1], first_pass [1], last_pass [0 = no limit],
                    pickup_efficiency [1.0]
    [traffic]       passes [100], load [80000 N], speed [10 m/s],
                    creepage [0.05], lateral_creepage [0], spin [0 1/m]
                    (each a number or a list with one value per pass)
    [track]         length [300 m]; lateral layout (torcreep.sim.lateral, an extension):
                    rail ["left"], wander [0 m], seed [0], wander_kind ["normal" or
                    "uniform"], segments [[]] (a list of
                    {kind, length, radius, direction, y_high, y_low, y, sway,
                    sway_wavelength}); ``torcreep field --layout FILE`` reads the same
                    keys from FILE's [track] table (or its top level)
    [lanes]         head_width [0.072 m], lane_width [0.002 m], edge_share [0];
                    a study with [lanes] or track segments runs with lanes
    [geometry]      wheel_radius [0.46 m], rail_profile_radius [0.30 m],
                    wheel_transverse_radius ["inf"], E [210e9 Pa], nu [0.3]
    [model]         mu_clean [0.58], polach_kA [0.85], polach_kS [0.85],
                    polach_A [1], polach_B [1 s/m]
    [output]        keep [[last pass]]
    [compare]       products [list of names], creepages [list],
                    patterns [list of {dose, every, first_pass, last_pass, label}],
                    keep [passes shown in comparison figures; default: output.keep]
    [extensions]    mass_scale, wander, exp_pressure, exp_creepage, drift, drift_cycles,
                    polach_A, polach_B: a diagnosis's fitted extensions
                    (torcreep.sim.extensions; ``--model model.toml`` fills this section)

Units: every quantity is a number in SI units (kg, N, m/s, m, Pa, a plain
fraction for creepages and efficiencies) or text with a unit, read by pint
(torcreep._units): "80kN", "36km/h", "5%", "1500MPa", "0.2g", "3ml".
Valid but implausible values (a dose above 10 g per activation, a wheel load
below 1 kN, a creepage above 20 %) give a PlausibilityWarning.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from torcreep._units import is_bare_number
from torcreep._validation import read_toml
from torcreep.defaults import DEFAULTS, NOMINAL
from torcreep.errors import TorcreepInputError
from torcreep.physics.creep import WheelRailGeometry
from torcreep.physics.polach import PolachParameters, check_slope_reductions
from torcreep.products.catalogue import get_product
from torcreep.sim.extensions import Extensions, apply_to_scenario
from torcreep.sim.field import Applicator, FieldScenario, Traffic
from torcreep.studies._names import builtin_scenarios

__all__ = ["parse_mass", "Study", "load_study", "study_from_dict", "study_to_dict", "with_application",
           "builtin_scenarios", "describe_pattern", "DEFAULTS"]

DEFAULTS: dict = {
    "scenario": {"name": "", "description": "", "figures": {}},
    "product": {"name": "FM-A", "catalogue": ""},
    "application": {"dose": f"{NOMINAL.dose * 1e3:g}g", "every": 1, "first_pass": 1, "last_pass": 0,
                    "pickup_efficiency": 1.0},
    "traffic": {"passes": NOMINAL.passes, "load": NOMINAL.wheel_load, "speed": NOMINAL.speed,
                "creepage": NOMINAL.creepage, "lateral_creepage": 0.0, "spin": 0.0},
    "track": {"length": NOMINAL.track_length, "rail": "left", "wander": 0.0, "seed": 0,
              "wander_kind": "normal", "segments": []},
    "lanes": {},
    "geometry": {"wheel_radius": DEFAULTS.wheel_radius,
                 "rail_profile_radius": DEFAULTS.rail_profile_radius,
                 "wheel_transverse_radius": "inf", "E": DEFAULTS.E, "nu": DEFAULTS.nu},
    "model": {k: getattr(DEFAULTS, k) for k in ("mu_clean", "polach_kA", "polach_kS",
                                                "polach_A", "polach_B")},
    "output": {"keep": []},
    "compare": {"products": [], "creepages": [], "patterns": [], "keep": []},
    "extensions": {},
}
_PATTERN_KEYS = {"dose", "every", "first_pass", "last_pass", "pickup_efficiency", "label"}

#: Plausibility limits (valid input that is probably a slip of the unit).
MAX_PLAUSIBLE_DOSE = 10e-3   # [kg] per activation: 1-5 ml per rail (report Table 2)
MIN_PLAUSIBLE_LOAD = 1e3     # [N]: wheel loads are some 50-150 kN
MAX_PLAUSIBLE_CREEPAGE = 0.2  # [-]: 20 %, far beyond the report's 1-5 % (section 4.4)
MAX_PLAUSIBLE_SPEED = 100.0  # [m/s] = 360 km/h


def parse_mass(value, name: str = "dose", density: float | None = None) -> float:
    """A mass with an optional unit: ``0.2g``, ``2e-4kg``, ``200mg``; a plain number is kg.

    Parameters
    ----------
    value : str or float
        The mass. [kg unless a unit is given]
    name : str
        Field name for the error message.
    density : float, optional
        Product density, so that a volume ("3ml") is accepted. [kg/m^3]

    Returns
    -------
    float
        Mass. [kg]
    """
    from torcreep._units import to_si

    return to_si(value, "mass", name, density=density)


@dataclass(frozen=True)
class Study:
    """A field scenario plus what to show: kept passes and comparisons."""

    scenario: FieldScenario
    keep: list
    name: str = ""
    description: str = ""
    compare_products: list = field(default_factory=list)
    compare_creepages: list = field(default_factory=list)
    compare_patterns: list = field(default_factory=list)  # list of (label, Applicator)
    compare_keep: list = field(default_factory=list)
    source: dict = field(default_factory=dict)  # the resolved dictionary (for saving)
    lanes: object = None  # torcreep.sim.lateral.Lanes, or None: the report's one lane
    figures: dict = field(default_factory=dict)  # output figure -> report figure ("passes": "Figure 49")
    notes: list = field(default_factory=list)  # what was adjusted (said on the console)

    def variant(self, **changes) -> FieldScenario:
        """The scenario with some parts replaced (product, applicator, traffic)."""
        return replace(self.scenario, **changes)

    def dose_for(self, product) -> float:
        """The dose [kg] for ``product``: a dose given as a volume takes that product's density."""
        from torcreep._units import is_volume

        text = self.source.get("application", {}).get("dose")
        if is_volume(text):
            return parse_mass(text, "application.dose", density=product.density)
        return self.scenario.applicator.dose


def _merge(doc: dict, where: str) -> dict:
    from torcreep._validation import did_you_mean

    # DEFAULTS' values are numbers, text and empty lists or tables: a copy two levels down
    # is a whole copy (deepcopy cost as much as the rest of study_from_dict)
    out = {s: {k: (type(v)(v) if isinstance(v, (list, dict)) else v) for k, v in t.items()}
           for s, t in DEFAULTS.items()}
    for section, table in doc.items():
        if section not in DEFAULTS:
            raise TorcreepInputError(f"{where}: unknown section [{section}]{did_you_mean(section, DEFAULTS)}; "
                                     f"known: {', '.join(DEFAULTS)}")
        if not isinstance(table, dict):
            raise TorcreepInputError(f"{where}: [{section}] must be a table")
        if section in ("extensions", "lanes"):  # checked by Extensions.from_dict, _lanes
            out[section] = dict(table)
            continue
        for key, value in table.items():
            if key not in DEFAULTS[section]:
                raise TorcreepInputError(f"{where}: unknown key '{section}.{key}'"
                                         f"{did_you_mean(key, DEFAULTS[section])}; known: "
                                         f"{', '.join(DEFAULTS[section])}")
            out[section][key] = value
    return out


class _Reader:
    """Reads and checks the values of a merged scenario dictionary.

    Each value is named as the user wrote it: the command-line option
    (``names``, e.g. ``{"traffic.creepage": "--creepage"}``) or the TOML key
    after ``where`` ("scenario 'my.toml': traffic.creepage").
    """

    def __init__(self, d: dict, where: str, names: dict | None):
        self.d, self.where, self.names = d, where, dict(names or {})

    def name(self, key: str) -> str:
        if key in self.names:
            return self.names[key]
        for k in sorted(self.names, key=len, reverse=True):  # "--load" + "[3]", "--x" + "[0].dose"
            if key.startswith(k) and key[len(k)] in "[.":
                return self.names[k] + key[len(k):]
        return f"{self.where}: {key}" if self.where else key

    def quantity(self, key, kind, lo=None, hi=None, *, lo_open=False, unit="", value=None,
                 density=None, allow_inf=False, percent_hint=False, extra=""):
        """One number (or a per-pass list when ``value`` is a list) in SI units, range-checked."""
        if value is None:
            section, _, k = key.partition(".")
            value = self.d[section][k]
        if isinstance(value, list):
            fast = _plain_numbers(value, lo, hi, lo_open, allow_inf)  # per-axle traffic lists
            if fast is not None:
                return fast
            return [self.quantity(f"{key}[{i}]", kind, lo, hi, lo_open=lo_open, unit=unit, value=v,
                                  density=density, allow_inf=allow_inf, percent_hint=percent_hint,
                                  extra=extra)
                    for i, v in enumerate(value)]
        from torcreep._units import to_si

        name = self.name(key)
        if allow_inf and isinstance(value, str) and value.strip().lower() in ("inf", "infinity"):
            return math.inf
        v = to_si(value, kind, name, density=density)
        bad = math.isnan(v) or (math.isinf(v) and not allow_inf)
        if not bad:
            bad = ((lo is not None and (v <= lo if lo_open else v < lo))
                   or (hi is not None and v > hi))
        if bad:
            from torcreep._validation import range_text

            shown = _shown(value, v, unit)
            hint = ""
            if percent_hint and is_bare_number(value) and 1.0 < abs(v) <= 100.0:
                hint = f"; percent? write {v:g}%"
            raise TorcreepInputError(f"{name} = {shown} is outside the accepted range "
                                     f"{range_text(lo, hi, lo_open, False, unit)}{extra}{hint}")
        return v

    def integer(self, key, lo, *, value=None):
        if value is None:
            section, _, k = key.partition(".")
            value = self.d[section][k]
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, str) and value.strip().lstrip("+-").isdigit():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise TorcreepInputError(f"{self.name(key)} = {value!r} is outside the accepted range: "
                                     f"whole number >= {lo}")
        return value


def _renamed(exc: ValueError, old: str, new: str) -> ValueError:
    """``exc`` with its leading parameter name ``old`` replaced by what the user calls it."""
    text = str(exc)
    if text.startswith(old + " = ") or text.startswith(old + " '"):
        return TorcreepInputError(new + text[len(old):])
    return TorcreepInputError(f"{new}: {text}")


def _shown(value, v, unit) -> str:
    """The value as the user gave it, with its SI value if it had a unit."""
    if is_bare_number(value):
        return f"{float(value):g}" if not isinstance(value, str) else value.strip()
    return f"{str(value).strip()} ({v:g}{' ' + unit if unit else ''})"


def _plausibility(r: _Reader, key: str, value, v: float) -> None:
    """Warn about valid input that is probably a unit slip."""
    from torcreep._validation import warn_plausibility

    name = r.name(key)
    bare = is_bare_number(value)
    if key.endswith("dose") and v > MAX_PLAUSIBLE_DOSE:
        hint = f"; a bare number is kg: grams? write {float(value):g}g" if bare else ""
        warn_plausibility(f"{name} = {_shown(value, v, 'kg')} is {v * 1e3:g} g per activation, "
                          f"more than the ~{MAX_PLAUSIBLE_DOSE * 1e3:g} g an applicator "
                          f"dispenses (1-5 ml per rail, report Table 2){hint}")
    elif key.startswith("traffic.load") and 0.0 <= v < MIN_PLAUSIBLE_LOAD:
        hint = f"; a bare number is N: kN? write {float(value):g}kN" if bare else ""
        warn_plausibility(f"{name} = {_shown(value, v, 'N')} is a wheel load below "
                          f"{MIN_PLAUSIBLE_LOAD / 1e3:g} kN (wheel loads are some 50-150 kN){hint}")
    elif key.startswith(("traffic.creepage", "traffic.lateral_creepage", "compare.creepages")) \
            and abs(v) > MAX_PLAUSIBLE_CREEPAGE:
        warn_plausibility(f"{name} = {_shown(value, v, '')} is a creepage of {v * 100:g} %, above "
                          f"{MAX_PLAUSIBLE_CREEPAGE * 100:g} % (the report's cases are 1-5 %)")
    elif key.startswith("traffic.speed") and v > MAX_PLAUSIBLE_SPEED:
        hint = f"; a bare number is m/s: km/h? write {float(value):g}km/h" if bare else ""
        warn_plausibility(f"{name} = {_shown(value, v, 'm/s')} is {v * 3.6:g} km/h{hint}")


def _plain_numbers(value: list, lo, hi, lo_open: bool, allow_inf: bool) -> list | None:
    """A list of plain numbers (SI) inside the range, as floats; None otherwise (then each
    element is read on its own, which names the first bad one). The same result as
    reading each element, at numpy's speed: a timetable's per-axle lists have thousands."""
    import numpy as np

    if not value or not all(type(v) in (float, int) for v in value):
        return None
    a = np.asarray(value, dtype=float)
    bad = np.isnan(a) | (np.isinf(a) & (not allow_inf))
    if lo is not None:
        bad |= (a <= lo) if lo_open else (a < lo)
    if hi is not None:
        bad |= a > hi
    return None if bad.any() else a.tolist()


def _implausible_somewhere(key: str, values: list) -> bool:
    """Whether :func:`_plausibility` may warn about any of ``values`` (False: skip them)."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    if key.startswith("traffic.load"):
        return bool(np.any((v >= 0.0) & (v < MIN_PLAUSIBLE_LOAD)))
    if key.startswith(("traffic.creepage", "traffic.lateral_creepage", "compare.creepages")):
        return bool(np.any(np.abs(v) > MAX_PLAUSIBLE_CREEPAGE))
    if key.startswith("traffic.speed"):
        return bool(np.any(v > MAX_PLAUSIBLE_SPEED))
    return not key.startswith("traffic.spin")  # spin: never; anything else: look at each


def _plausible(r: _Reader, key: str, values, raw) -> None:
    if isinstance(values, list):
        if values and not _implausible_somewhere(key, values):
            return
        for i, (v, x) in enumerate(zip(values, raw)):
            _plausibility(r, f"{key}[{i}]", x, v)
    else:
        _plausibility(r, key, raw, values)


def _applicator(r: _Reader, tab: dict, key: str, density: float) -> Applicator:
    dose = r.quantity(f"{key}.dose", "mass", 0.0, lo_open=True, unit="kg", value=tab["dose"],
                      density=density)
    _plausibility(r, f"{key}.dose", tab["dose"], dose)
    return Applicator(dose=dose,
                      every=r.integer(f"{key}.every", 1, value=tab.get("every", 1)),
                      first_pass=r.integer(f"{key}.first_pass", 1, value=tab.get("first_pass", 1)),
                      last_pass=r.integer(f"{key}.last_pass", 0, value=tab.get("last_pass", 0)),
                      pickup_efficiency=r.quantity(f"{key}.pickup_efficiency", "ratio", 0.0, 1.0,
                                                   lo_open=True,
                                                   value=tab.get("pickup_efficiency", 1.0),
                                                   percent_hint=True))


def _keep(r: _Reader, key: str, values, P: int) -> list:
    if isinstance(values, str) and values.strip().lower() == "all":
        return list(range(1, P + 1))
    if not isinstance(values, list):
        raise TorcreepInputError(f"{r.name(key)} = {values!r} is not a list of passes such as [1, 10, 100] "
                                 "or \"all\"")
    out = []
    for i, k in enumerate(values):
        k = r.integer(key if key in r.names else f"{key}[{i}]", 1, value=k)
        if k > P:
            raise TorcreepInputError(f"{r.name(key)} = {k} is outside the accepted range [1, {P}] (passes)")
        out.append(k)
    return out


def study_from_dict(doc: dict, where: str = "scenario", names: dict | None = None) -> Study:
    """Build and validate a :class:`Study` from a scenario dictionary (TOML layout).

    Every quantity may be a number (SI units) or text with a unit ("80kN",
    "5%", "36km/h", "0.2g", "3ml" with the product's density).

    Parameters
    ----------
    doc : dict
        ``{section: {key: value}}`` (the TOML layout of the module docstring).
    where : str
        Where the dictionary comes from, for messages about its keys.
    names : dict, optional
        ``"section.key"`` -> the name the user knows it by (a command-line
        option such as ``"--creepage"``); other keys are named ``section.key``.

    Raises
    ------
    ValueError
        One line naming the option or key, the value and what is accepted.

    Warns
    -----
    PlausibilityWarning
        A dose above 10 g per activation, a wheel load below 1 kN, a creepage
        above 20 %, a speed above 100 m/s (each probably a unit slip).
    """
    from torcreep._validation import did_you_mean

    d = _merge(doc, where)
    r = _Reader(d, where, names)
    cat = d["product"]["catalogue"] or None
    try:
        product = get_product(str(d["product"]["name"]), cat)
    except ValueError as exc:
        if str(exc).startswith("catalogue_file"):
            raise _renamed(exc, "catalogue_file", r.name("product.catalogue")) from None
        raise _renamed(exc, "product", r.name("product.name")) from None
    t = d["traffic"]
    passes = r.integer("traffic.passes", 1)
    traffic_values = {}
    for key, kind, lo, hi, unit, hint in (("load", "force", 0.0, None, "N", False),
                                          ("speed", "speed", 0.0, None, "m/s", False),
                                          ("creepage", "ratio", -1.0, 1.0, "", True),
                                          ("lateral_creepage", "ratio", -1.0, 1.0, "", True),
                                          ("spin", "inverse_length", None, None, "1/m", False)):
        v = r.quantity(f"traffic.{key}", kind, lo, hi, unit=unit, percent_hint=hint)
        if isinstance(v, list) and len(v) != passes:
            raise TorcreepInputError(f"{r.name('traffic.' + key)} has {len(v)} values; accepted: one value "
                                     f"or one per pass ({passes})")
        _plausible(r, f"traffic.{key}", v, t[key])
        traffic_values[key] = v
    traffic = Traffic(n_passes=passes, Q=traffic_values["load"], v=traffic_values["speed"],
                      cx=traffic_values["creepage"], cy=traffic_values["lateral_creepage"],
                      spin=traffic_values["spin"])
    wheel_radius = r.quantity("geometry.wheel_radius", "length", 0.0, lo_open=True, unit="m")
    geometry = WheelRailGeometry(
        wheel_radius,
        r.quantity("geometry.rail_profile_radius", "length", 0.0, lo_open=True, unit="m"),
        r.quantity("geometry.wheel_transverse_radius", "length", 0.0, lo_open=True, unit="m",
                   allow_inf=True),
        r.quantity("geometry.E", "pressure", 0.0, lo_open=True, unit="Pa"),
        r.quantity("geometry.nu", "ratio", 0.0, 0.5))
    mu_clean = r.quantity("model.mu_clean", "ratio", product.mu_TOR, 2.0, lo_open=True,
                          extra=f" (above the product's mu_TOR = {product.mu_TOR:g})")
    kA = r.quantity("model.polach_kA", "ratio", 0.0, 1.0, lo_open=True)
    kS = r.quantity("model.polach_kS", "ratio", 0.0, 1.0, lo_open=True)
    try:  # Polach's kS <= kA, named once with where they come from
        check_slope_reductions(kA, kS, ("model.polach_kA", "model.polach_kS"))
    except ValueError as exc:
        raise TorcreepInputError(f"{r.where}: {exc}" if r.where else str(exc)) from None
    polach = PolachParameters(
        mu_clean, kA, kS,
        r.quantity("model.polach_A", "ratio", 0.0, 1.0),
        _slowness(r, "model.polach_B"))
    dx = 2.0 * math.pi * wheel_radius
    length = r.quantity("track.length", "length", dx, unit="m",
                        extra=f" (one wheel circumference 2*pi*{wheel_radius:g} m or more)")
    scenario = FieldScenario(product=product,
                             applicator=_applicator(r, d["application"], "application",
                                                    product.density),
                             traffic=traffic, track_length=length, geometry=geometry, polach=polach)
    ext = Extensions.from_dict(d["extensions"], where=f"{where}: [extensions]")
    if ext.active:
        scenario = apply_to_scenario(scenario, ext)
    P = traffic.n_passes
    keep = _keep(r, "output.keep", d["output"]["keep"], P) or [P]
    c = d["compare"]
    for i, name in enumerate(c["products"]):
        try:
            get_product(str(name), cat)
        except ValueError as exc:
            raise _renamed(exc, "product", f"{r.name('compare.products')}[{i}]") from None
    patterns = []
    for i, pat in enumerate(c["patterns"]):
        key = f"compare.patterns[{i}]"
        pname = r.name(key)
        if not isinstance(pat, dict) or "dose" not in pat:
            raise TorcreepInputError(f"{pname} must be a table with at least 'dose'")
        unknown = set(pat) - _PATTERN_KEYS
        if unknown:
            raise TorcreepInputError(f"{pname}: unknown key(s) "
                                     + ", ".join(k + did_you_mean(k, sorted(_PATTERN_KEYS)) for k in sorted(unknown)))
        app = _applicator(r, pat, key, product.density)
        label = str(pat.get("label") or describe_pattern(app))
        patterns.append((label, app))
    creepages = r.quantity("compare.creepages", "ratio", -1.0, 1.0, value=list(c["creepages"]),
                           percent_hint=True)
    _plausible(r, "compare.creepages", creepages, list(c["creepages"]))
    ckeep = _keep(r, "compare.keep", c["keep"], P) or keep
    figures = d["scenario"].get("figures") or {}
    if not isinstance(figures, dict):
        raise TorcreepInputError(f"{r.name('scenario.figures')} must be a table such as "
                                 "{ passes = \"Figure 49\" }")
    return Study(scenario=scenario, keep=sorted(set(keep)), name=str(d["scenario"]["name"]),
                 lanes=_lanes(d, where),
                 description=str(d["scenario"]["description"]),
                 compare_products=[str(p) for p in c["products"]], compare_creepages=creepages,
                 compare_patterns=patterns, compare_keep=sorted(set(ckeep)), source=d,
                 figures={str(k): str(v) for k, v in figures.items()})


def with_application(study: Study, table: dict, where: str = "scenario",
                     names: dict | None = None) -> Study:
    """``study`` with another [application] table, checking only that table.

    The same Study as :func:`study_from_dict` of the study's dictionary with
    ``table`` as its [application] (the same checks and messages on that table),
    for a study of many scenarios that differ only in dose and interval. Not for
    a study with active extensions (they may act on the applicator): ValueError.

    Parameters
    ----------
    study : Study
        Built by :func:`study_from_dict`.
    table : dict
        The [application] keys (defaults filled in from DEFAULTS).
    """
    if getattr(study.scenario, "mu_clean_drift", None) is not None or \
            Extensions.from_dict(study.source.get("extensions", {}), where=where).active:
        raise TorcreepInputError("with_application: a study with active extensions is rebuilt whole "
                                 "(study_from_dict)")
    app = applicator_of(study, table, where, names)
    d = dict(study.source, application=dict(DEFAULTS["application"], **table))
    return replace(study, scenario=replace(study.scenario, applicator=app), source=d)


def applicator_of(study: Study, table: dict, where: str = "scenario",
                  names: dict | None = None) -> Applicator:
    """The Applicator :func:`with_application` puts on ``study``: that table's checks and
    messages, without a new Study and without reading the study's extensions again
    (a study's scenarios of one kind, torcreep.studies._batched, once a with_application
    on the kind has succeeded)."""
    from torcreep._validation import did_you_mean

    if not isinstance(table, dict):
        raise TorcreepInputError(f"{where}: [application] must be a table")
    for key in table:
        if key not in DEFAULTS["application"]:
            raise TorcreepInputError(f"{where}: unknown key 'application.{key}'"
                                     f"{did_you_mean(key, DEFAULTS['application'])}; known: "
                                     f"{', '.join(DEFAULTS['application'])}")
    d = dict(study.source, application=dict(DEFAULTS["application"], **table))
    return _applicator(_Reader(d, where, names), d["application"], "application",
                       study.scenario.product.density)


def _lanes(d: dict, where: str):
    """The lateral model of a resolved scenario, or None without [lanes] and segments."""
    tr, ln = d["track"], d["lanes"]
    if not ln and not tr["segments"]:
        return None
    from torcreep.sim.lateral import Lanes

    return Lanes.from_table(ln, where, {k: tr[k] for k in ("rail", "wander", "seed", "wander_kind")}
                            | ({"segments": tr["segments"]} if tr["segments"] else {}))


def _slowness(r: _Reader, key: str) -> float:
    """Polach's B [s/m]: a number, or text with a unit of time per length ("1 s/m")."""
    section, _, k = key.partition(".")
    value = r.d[section][k]
    if is_bare_number(value):
        v = float(value)
    else:
        from torcreep._units import to_si

        v = to_si(value, "time_per_length", r.name(key))
    if not v >= 0.0 or math.isinf(v):
        raise TorcreepInputError(f"{r.name(key)} = {value!r} is outside the accepted range >= 0 s/m")
    return v


def describe_pattern(app: Applicator, n_passes: int | None = None) -> str:
    """The application pattern in words: "0.2 g before every axle", "0.2 g only before pass 1".

    Parameters
    ----------
    app : Applicator
        Dose and pattern.
    n_passes : int, optional
        Passes simulated; with it, a pattern that applies once within them says so.
    """
    dose = f"{app.dose * 1e3:g} g"
    last = app.last_pass or math.inf
    if n_passes is not None:
        last = min(last, n_passes)
    if last < app.first_pass:
        return f"{dose} from pass {app.first_pass}: never applied (no pass gets it)"
    if last < app.first_pass + app.every:
        return f"{dose} only before pass {app.first_pass}"
    every = "every axle" if app.every == 1 else f"every {_ordinal(app.every)} axle"
    if app.last_pass:
        return f"{dose} before {every}, passes {app.first_pass} to {app.last_pass}"
    return f"{dose} before {every}" + (f" from pass {app.first_pass}" if app.first_pass > 1 else "")


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def load_study(path, overrides: dict | None = None, names: dict | None = None) -> Study:
    """Load a scenario TOML file (or a built-in name such as ``fig47``), apply overrides.

    Parameters
    ----------
    path : path-like or str
        A TOML file, or the name of a built-in scenario (:func:`builtin_scenarios`).
    overrides : dict, optional
        ``{section: {key: value}}`` applied over the file (the command line's options).
        Overriding ``traffic.passes`` without ``output.keep`` adjusts the file's
        kept passes: those beyond the new last pass are dropped and the last
        pass is always kept (likewise ``compare.keep``); :attr:`Study.notes` says so.
    names : dict, optional
        What the user calls each overridden key (see :func:`study_from_dict`).
    """
    from torcreep._validation import did_you_mean

    p = Path(path)
    builtin = builtin_scenarios()
    if not p.exists() and str(path) in builtin:
        p = builtin[str(path)]
    if not p.exists():
        raise TorcreepInputError(f"scenario = '{path}' does not exist (built-in: "
                                 f"{', '.join(builtin)}){did_you_mean(path, builtin)}")
    doc = read_toml(p, "scenario")
    overrides = overrides or {}
    for section, table in overrides.items():
        doc.setdefault(section, {})
        if not isinstance(doc[section], dict):
            raise TorcreepInputError(f"scenario '{path}': [{section}] must be a table")
        doc[section].update(table)
    notes = _adjust_keep(doc, overrides)
    study = study_from_dict(doc, where=f"scenario '{path}'", names=names)
    return replace(study, notes=notes) if notes else study


def _adjust_keep(doc: dict, overrides: dict) -> list:
    """Fit the file's kept passes to an overridden number of passes (in place); the notes."""
    P = overrides.get("traffic", {}).get("passes")
    if not isinstance(P, int) or isinstance(P, bool) or P < 1:
        return []  # not overridden, or invalid (study_from_dict says so)
    notes = []
    for section, what in (("output", "kept passes"), ("compare", "passes compared")):
        if "keep" in overrides.get(section, {}):
            continue
        old = doc.get(section, {}).get("keep")
        if not isinstance(old, list) or not old or not all(isinstance(k, int) for k in old):
            continue
        new = sorted({k for k in old if k <= P} | {P})
        if new != sorted(set(old)):
            dropped = sorted(k for k in set(old) if k > P)
            why = (f"{', '.join(map(str, dropped))} beyond the last pass dropped; " if dropped else "")
            notes.append(f"{what} {', '.join(map(str, new))} ({why}pass {P} is the last)")
            doc[section]["keep"] = new
    return notes


def study_to_dict(study: Study) -> dict:
    """The resolved scenario dictionary of a study (writable with tomli_w)."""
    d = copy.deepcopy(study.source)
    keep = d["output"]["keep"]
    all_kept = isinstance(keep, str) and keep.strip().lower() == "all"
    d["output"]["keep"] = "all" if all_kept else list(study.keep)  # "all" stays all on a rerun
    if isinstance(d["geometry"]["wheel_transverse_radius"], float) and \
            math.isinf(d["geometry"]["wheel_transverse_radius"]):
        d["geometry"]["wheel_transverse_radius"] = "inf"
    return d
