"""Field scenarios as TOML files: save a study, share it, rerun it.

Layout (every section and key optional; defaults in brackets, R21)::

    [scenario]      name, description
    [product]       name ["FM-A"], catalogue [built-in only]
    [application]   dose ["0.2g"; number = kg, or "0.2g", "2e-4kg", "200mg"],
                    every [1], first_pass [1], last_pass [0 = no limit],
                    pickup_efficiency [1.0]
    [traffic]       passes [100], load [80000 N], speed [10 m/s],
                    creepage [0.05], lateral_creepage [0], spin [0 1/m]
                    (each a number or a list with one value per pass)
    [track]         length [300 m]; lateral layout (torcreep.sim.lateral, an extension):
                    rail ["left"], wander [0 m], seed [0], segments [[]] (a list of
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
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from torcreep._validation import read_toml
from torcreep.defaults import DEFAULTS
from torcreep.physics.creep import WheelRailGeometry
from torcreep.physics.polach import PolachParameters
from torcreep.products.catalogue import get_product
from torcreep.sim.extensions import Extensions, apply_to_scenario
from torcreep.sim.field import Applicator, FieldScenario, Traffic

__all__ = ["parse_mass", "Study", "load_study", "study_from_dict", "study_to_dict",
           "builtin_scenarios", "DEFAULTS"]

DEFAULTS: dict = {
    "scenario": {"name": "", "description": ""},
    "product": {"name": "FM-A", "catalogue": ""},
    "application": {"dose": "0.2g", "every": 1, "first_pass": 1, "last_pass": 0,
                    "pickup_efficiency": 1.0},
    "traffic": {"passes": 100, "load": 80e3, "speed": 10.0, "creepage": 0.05,
                "lateral_creepage": 0.0, "spin": 0.0},
    "track": {"length": 300.0, "rail": "left", "wander": 0.0, "seed": 0, "segments": []},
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
_MASS = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(kg|g|mg)?\s*$")
_MASS_UNITS = {"kg": 1.0, "g": 1e-3, "mg": 1e-6, None: 1.0}


def parse_mass(value, name: str = "dose") -> float:
    """A mass with an optional unit: ``0.2g``, ``2e-4kg``, ``200mg``; a plain number is kg.

    Parameters
    ----------
    value : str or float
        The mass. [kg unless a unit is given]
    name : str
        Field name for the error message.

    Returns
    -------
    float
        Mass. [kg]
    """
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} is not a mass (examples: 0.2g, 2e-4kg, 0.0002)")
    if isinstance(value, (int, float)):
        return float(value)
    m = _MASS.match(str(value))
    if not m:
        raise ValueError(f"{name} = {value!r} is not a mass (examples: 0.2g, 2e-4kg, 0.0002)")
    return float(m.group(1)) * _MASS_UNITS[m.group(2)]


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

    def variant(self, **changes) -> FieldScenario:
        """The scenario with some parts replaced (product, applicator, traffic)."""
        return replace(self.scenario, **changes)


def _merge(doc: dict, where: str) -> dict:
    out = copy.deepcopy(DEFAULTS)
    for section, table in doc.items():
        if section not in DEFAULTS:
            raise ValueError(f"{where}: unknown section [{section}]; known: {', '.join(DEFAULTS)}")
        if not isinstance(table, dict):
            raise ValueError(f"{where}: [{section}] must be a table")
        if section in ("extensions", "lanes"):  # checked by Extensions.from_dict, _lanes
            out[section] = dict(table)
            continue
        for key, value in table.items():
            if key not in DEFAULTS[section]:
                raise ValueError(f"{where}: unknown key '{section}.{key}'; known: "
                                 f"{', '.join(DEFAULTS[section])}")
            out[section][key] = value
    return out


def _num(value, name):
    if isinstance(value, str) and value.strip().lower() in ("inf", "infinity"):
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} = {value!r} is not a number")
    return float(value)


def _num_or_list(value, name):
    if isinstance(value, list):
        return [_num(v, f"{name}[{i}]") for i, v in enumerate(value)]
    return _num(value, name)


def _int(value, name):
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} = {value!r} is outside the accepted range: whole number")
    return value


def _applicator(tab: dict, where: str) -> Applicator:
    return Applicator(dose=parse_mass(tab["dose"], f"{where}dose"),
                      every=_int(tab.get("every", 1), f"{where}every"),
                      first_pass=_int(tab.get("first_pass", 1), f"{where}first_pass"),
                      last_pass=_int(tab.get("last_pass", 0), f"{where}last_pass"),
                      pickup_efficiency=_num(tab.get("pickup_efficiency", 1.0),
                                             f"{where}pickup_efficiency"))


def study_from_dict(doc: dict, where: str = "scenario") -> Study:
    """Build and validate a :class:`Study` from a scenario dictionary (TOML layout).

    Raises
    ------
    ValueError
        One line naming the field and what is accepted.
    """
    d = _merge(doc, where)
    cat = d["product"]["catalogue"] or None
    product = get_product(str(d["product"]["name"]), cat)
    t, g, mo = d["traffic"], d["geometry"], d["model"]
    traffic = Traffic(n_passes=_int(t["passes"], "passes"), Q=_num_or_list(t["load"], "load"),
                      v=_num_or_list(t["speed"], "speed"),
                      cx=_num_or_list(t["creepage"], "creepage"),
                      cy=_num_or_list(t["lateral_creepage"], "lateral_creepage"),
                      spin=_num_or_list(t["spin"], "spin"))
    geometry = WheelRailGeometry(_num(g["wheel_radius"], "wheel_radius"),
                                 _num(g["rail_profile_radius"], "rail_profile_radius"),
                                 _num(g["wheel_transverse_radius"], "wheel_transverse_radius"),
                                 _num(g["E"], "E"), _num(g["nu"], "nu"))
    polach = PolachParameters(_num(mo["mu_clean"], "mu_clean"), _num(mo["polach_kA"], "polach_kA"),
                              _num(mo["polach_kS"], "polach_kS"), _num(mo["polach_A"], "polach_A"),
                              _num(mo["polach_B"], "polach_B"))
    scenario = FieldScenario(product=product, applicator=_applicator(d["application"], ""),
                             traffic=traffic, track_length=_num(d["track"]["length"], "length"),
                             geometry=geometry, polach=polach)
    ext = Extensions.from_dict(d["extensions"], where=f"{where}: [extensions]")
    if ext.active:
        scenario = apply_to_scenario(scenario, ext)
    P = traffic.n_passes
    keep = [_int(k, "keep") for k in d["output"]["keep"]] or [P]
    for k in keep:
        if not 1 <= k <= P:
            raise ValueError(f"keep = {k} is outside the accepted range [1, {P}] (passes)")
    c = d["compare"]
    for name in c["products"]:
        get_product(str(name), cat)
    patterns = []
    for i, pat in enumerate(c["patterns"]):
        if not isinstance(pat, dict) or "dose" not in pat:
            raise ValueError(f"compare.patterns[{i}] must be a table with at least 'dose'")
        unknown = set(pat) - _PATTERN_KEYS
        if unknown:
            raise ValueError(f"compare.patterns[{i}]: unknown key(s) {', '.join(sorted(unknown))}")
        app = _applicator(pat, f"compare.patterns[{i}].")
        label = str(pat.get("label") or f"{app.dose * 1e3:g} g every {app.every}")
        patterns.append((label, app))
    creepages = [_num(v, f"compare.creepages[{i}]") for i, v in enumerate(c["creepages"])]
    for i, v in enumerate(creepages):
        Traffic(1, cx=v)  # validates the range
    ckeep = [_int(k, "compare.keep") for k in c["keep"]] or keep
    for k in ckeep:
        if not 1 <= k <= P:
            raise ValueError(f"compare.keep = {k} is outside the accepted range [1, {P}] (passes)")
    return Study(scenario=scenario, keep=sorted(set(keep)), name=str(d["scenario"]["name"]),
                 lanes=_lanes(d, where),
                 description=str(d["scenario"]["description"]),
                 compare_products=[str(p) for p in c["products"]], compare_creepages=creepages,
                 compare_patterns=patterns, compare_keep=sorted(set(ckeep)), source=d)


def _lanes(d: dict, where: str):
    """The lateral model of a resolved scenario, or None without [lanes] and segments."""
    tr, ln = d["track"], d["lanes"]
    if not ln and not tr["segments"]:
        return None
    from torcreep.sim.lateral import Lanes, TrackLayout

    known = {"head_width", "lane_width", "edge_share"}
    for k in ln:
        if k not in known:
            raise ValueError(f"{where}: unknown key 'lanes.{k}'; known: {', '.join(sorted(known))}")
    layout = TrackLayout.from_dict({k: tr[k] for k in ("rail", "wander", "seed")}
                                   | ({"segments": tr["segments"]} if tr["segments"] else {}))
    return Lanes(layout=layout, **{k: _num(v, f"lanes.{k}") for k, v in ln.items()})


def load_study(path, overrides: dict | None = None) -> Study:
    """Load a scenario TOML file (or a built-in name such as ``fig47``), apply overrides.

    Parameters
    ----------
    path : path-like or str
        A TOML file, or the name of a built-in scenario (:func:`builtin_scenarios`).
    overrides : dict, optional
        ``{section: {key: value}}`` applied over the file (the command line's options).
    """
    p = Path(path)
    if not p.exists() and str(path) in builtin_scenarios():
        p = builtin_scenarios()[str(path)]
    if not p.exists():
        raise ValueError(f"scenario = '{path}' does not exist (built-in: "
                         f"{', '.join(builtin_scenarios())})")
    doc = read_toml(p, "scenario")
    for section, table in (overrides or {}).items():
        doc.setdefault(section, {})
        if not isinstance(doc[section], dict):
            raise ValueError(f"scenario '{path}': [{section}] must be a table")
        doc[section].update(table)
    return study_from_dict(doc, where=f"scenario '{path}'")


def study_to_dict(study: Study) -> dict:
    """The resolved scenario dictionary of a study (writable with tomli_w)."""
    d = copy.deepcopy(study.source)
    d["output"]["keep"] = list(study.keep)
    if isinstance(d["geometry"]["wheel_transverse_radius"], float) and \
            math.isinf(d["geometry"]["wheel_transverse_radius"]):
        d["geometry"]["wheel_transverse_radius"] = "inf"
    return d


def builtin_scenarios() -> dict:
    """Name to path of the scenarios shipped with torcreep (the report's Figures 47-52)."""
    base = resources.files("torcreep").joinpath("studies/scenarios")
    return {Path(str(f)).stem: Path(str(f)) for f in sorted(base.iterdir(), key=lambda f: f.name)
            if f.name.endswith(".toml")}
