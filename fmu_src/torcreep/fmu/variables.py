"""The TorCreep FMU's variables and the parts of modelDescription.xml pythonfmu omits.

One table (:func:`variable_specs`) names every variable with its type,
causality, variability, unit, bounds and description. The slave registers
from it, and :func:`complete_model_description` adds what pythonfmu 0.7 does
not write: ``UnitDefinitions``, ``unit``/``min``/``max`` on every Real, the
outputs' ``dependencies``, ``ModelStructure/InitialUnknowns`` and a GUID derived
from the description's content.
"""

from __future__ import annotations

import copy
import uuid
from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement, tostring

from torcreep.defaults import NOMINAL
from torcreep.sim.rail import (
    ADHESION_MAX,
    INPUT_RANGES,
    INPUTS,
    OUTPUTS,
    PARAMETER_RANGES,
    RailParameters,
)

__all__ = ["VariableSpec", "variable_specs", "register_variables", "complete_model_description",
           "output_dependencies", "content_guid", "UNITS", "DEFAULT_POSITIONS", "GLOBAL_OUTPUTS"]

# unit: SI base-unit exponents (FMI 2.0 spec, section 2.2.2)
UNITS = {
    "1": {},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "1/m": {"m": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "s/m": {"m": -1, "s": 1},
}

#: Start positions of a two-bogie vehicle's wheels (bogie wheelbase 2.5 m, bogie
#: centres 17.5 m apart), 1 m before the applicator; more wheels continue the pattern. [m]
DEFAULT_POSITIONS = (-1.0, -3.5, -18.5, -21.0)

# name: (unit, description) — parameters, in RailParameters' order; their min and max are
# the accepted range, torcreep.sim.rail.PARAMETER_RANGES (one table for checks and description)
_PARAM_META = {
    "product": ("", "TOR product: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid, or a name from "
                "catalogue_file"),
    "catalogue_file": ("", "path of a user product catalogue (TOML); empty for the built-in "
                       "Tables 7 and 8"),
    "dose": ("kg", "product mass per applicator activation"),
    "apply_every": ("", "apply before every n-th axle passing the applicator"),
    "apply_first_axle": ("", "first axle that gets an application"),
    "apply_last_axle": ("", "last axle that may get an application (0 = no limit)"),
    "pickup_efficiency": ("1", "share of the dose that lands in the running band"),
    "track_length": ("m", "track length behind the applicator, at least one wheel circumference "
                     "2*pi*wheel_radius (min: the circumference of the smallest wheel)"),
    "wheel_radius": ("m", "wheel rolling radius; track points are 2*pi*R apart"),
    "rail_profile_radius": ("m", "rail head transverse profile radius"),
    "E": ("Pa", "Young's modulus of wheel and rail"),
    "nu": ("1", "Poisson's ratio of wheel and rail"),
    "mu_clean": ("1", "friction coefficient of clean rail; above the product's mu_TOR"),
    "polach_kA": ("1", "Polach reduction factor in the area of adhesion"),
    "polach_kS": ("1", "Polach reduction factor in the area of slip"),
    "polach_A": ("1", "Polach ratio of friction at infinite slip velocity to mu_clean"),
    "polach_B": ("s/m", "Polach rate of friction decrease with slip velocity"),
    "preceding_axles": ("", "axles that passed before t = 0 (pre-conditioning traffic, "
                        "simulated at initialisation)"),
    "preceding_Q": ("N", "wheel load of the pre-conditioning axles"),
    "preceding_v": ("m/s", "speed of the pre-conditioning axles"),
    "preceding_cx": ("1", "longitudinal creepage of the pre-conditioning axles"),
    "ext_mass_scale": ("1", "extension applied_mass_scale: mass reaching the contact = "
                       "ext_mass_scale x dose (1 = the report's model)"),
    "ext_wander": ("1", "extension lateral_wander: share of each pass meeting the product band; "
                   "pick-up and transfer scale by it (1 = none)"),
    "ext_exp_pressure": ("1", "extension consumption_nonlinearity: f_p = (p_m/1178 MPa)^a; "
                         "negative keeps Eq. 5 (negative or >= 0 together with "
                         "ext_exp_creepage)"),
    "ext_exp_creepage": ("1", "extension consumption_nonlinearity: f_c = (c/0.01)^a; negative "
                         "keeps Eq. 6 (negative or >= 0 together with ext_exp_pressure)"),
    "ext_drift": ("1", "extension clean_friction_drift: mu_clean rises by ext_drift (1 - "
                  "exp(-axle/ext_drift_axles)) (0 = none); mu_clean + ext_drift must stay "
                  "above mu_TOR and at most 2"),
    "ext_drift_axles": ("1", "extension clean_friction_drift: axles of the drift"),
    "model_file": ("", "a diagnosis's model.toml: when given, its [simulation] replaces the "
                   "ext_* values and its [lanes] (if any) lane_count, head_width, lane_width, "
                   "edge_share"),
    "shear_yield": ("Pa", "shear yield strength k of the surface in FI_surf (default 300 MPa, "
                    "an assumption)"),
    "lane_count": ("", "lanes across the rail head: 0 = none (the report's one-lane model, "
                   "wheel[k].y does not act); n >= 1 = n lanes of lane_width centred on the "
                   "head (n x lane_width <= head_width; the field simulator's default is 36)"),
    "head_width": ("m", "rail head width the lanes must fit on (default 72 mm, 60E1)"),
    "lane_width": ("m", "width of one lane (default 2 mm)"),
    "edge_share": ("1", "share of the product entering each covered lane squeezed to the "
                   "band's edges onto the wheel (0 = the report's model; > 0 needs "
                   "lane_count >= 1)"),
}
# the host's semi-axes: 0 keeps the FMU's Hertz ellipse, else 1e-6 to 1 m (sim.rail.SEMI_AXIS_RANGE)
_INPUT_BOUNDS = INPUT_RANGES
# adhesion: the bound of Polach's |F|/Q (sim.rail.ADHESION_MAX), not a typical value
_OUTPUT_BOUNDS = {"Fx": (None, None), "Fy": (None, None), "mu": (0.0, 2.0),
                  "adhesion": (0.0, ADHESION_MAX), "m_rail": (0.0, None), "m_wheel": (0.0, None),
                  "FI_surf": (None, ADHESION_MAX)}
_INPUT_START = {"Q": NOMINAL.wheel_load, "v": NOMINAL.speed, "cx": 0.0, "cy": 0.0, "spin": 0.0, "a": 0.0, "b": 0.0,
                "y": 0.0}

#: Global outputs: name, unit, description
GLOBAL_OUTPUTS = (
    ("applied_mass", "kg", "product applied into the running band since the start of "
     "pre-conditioning (dose x pickup_efficiency per activation)"),
    ("consumed_mass", "kg", "product consumed by wheel/rail interactions"),
    ("mass_on_track", "kg", "product on the rail and on the wheels still on the track"),
    ("mass_carried_off", "kg", "product carried past the track end by the wheels"),
    ("axles_counted", "", "axles that have passed the applicator, pre-conditioning included"),
)


@dataclass(frozen=True)
class VariableSpec:
    """One FMU variable."""

    name: str
    type: str  # Real, Integer, String
    causality: str  # parameter, input, output
    variability: str  # fixed, continuous, discrete
    description: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    start: object = None
    key: tuple = ()  # ("param", name) / ("in", row, k) / ("out", row, k) / ("global", name)


def _start_position(k: int) -> float:
    base = DEFAULT_POSITIONS[k % 4]
    return base - 40.0 * (k // 4)


def variable_specs(n_wheels: int) -> list[VariableSpec]:
    """Every variable of a TorCreep FMU with ``n_wheels`` wheels, in value-reference order."""
    specs = []
    defaults = RailParameters()
    for name in RailParameters.names():
        unit, desc = _PARAM_META[name]
        lo, hi = PARAMETER_RANGES.get(name, (None, None))
        start = getattr(defaults, name)
        typ = "String" if isinstance(start, str) else "Integer" if isinstance(start, int) else "Real"
        specs.append(VariableSpec(name, typ, "parameter", "fixed", desc, unit, lo, hi, start,
                                  ("param", name)))
    for k in range(n_wheels):
        for r, (name, unit, desc) in enumerate(INPUTS):
            lo, hi = _INPUT_BOUNDS[name]
            start = _start_position(k) if name == "x" else _INPUT_START[name]
            specs.append(VariableSpec(f"wheel[{k + 1}].{name}", "Real", "input", "continuous",
                                      f"wheel {k + 1}: {desc}", unit, lo, hi, float(start),
                                      ("in", r, k)))
    for k in range(n_wheels):
        for r, (name, unit, desc) in enumerate(OUTPUTS):
            lo, hi = _OUTPUT_BOUNDS.get(name, (None, None))
            specs.append(VariableSpec(f"wheel[{k + 1}].{name}", "Real", "output", "continuous",
                                      f"wheel {k + 1}: {desc}", unit, lo, hi, None, ("out", r, k)))
    for name, unit, desc in GLOBAL_OUTPUTS:
        typ = "Integer" if name == "axles_counted" else "Real"
        specs.append(VariableSpec(name, typ, "output", "discrete" if typ == "Integer" else
                                  "continuous", desc, unit, 0.0 if typ == "Real" else 0, None,
                                  None, ("global", name)))
    return specs


def register_variables(slave, specs: list[VariableSpec]) -> None:
    """Register every variable of ``specs`` with a PythonFMU slave.

    The slave provides ``params`` (a :class:`RailParameters`), ``u`` (inputs,
    rows as :data:`torcreep.sim.rail.INPUTS`, one column per wheel: a numpy
    array, or a list of row lists), ``y``
    (outputs, rows as :data:`torcreep.sim.rail.OUTPUTS`) and ``global_value(name)``.
    """
    from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial

    types = {"Real": Real, "Integer": Integer, "String": String}
    lists = isinstance(slave.u, list)
    for spec in specs:
        kind = spec.key[0]
        if kind == "param":
            name = spec.key[1]
            getter = (lambda name=name: getattr(slave.params, name))
            setter = (lambda v, name=name: setattr(slave.params, name, v))
        elif kind == "in" and lists:  # u: rows of Python lists (fmu.access.DirectRealAccess)
            r, k = spec.key[1], spec.key[2]
            slave.u[r][k] = float(spec.start)
            getter = (lambda r=r, k=k: slave.u[r][k])
            setter = (lambda v, r=r, k=k: slave.u[r].__setitem__(k, float(v)))
        elif kind == "in":  # u: a numpy array
            r, k = spec.key[1], spec.key[2]
            slave.u[r, k] = spec.start
            getter = (lambda r=r, k=k: slave.u[r, k])
            setter = (lambda v, r=r, k=k: slave.u.__setitem__((r, k), v))
        elif kind == "out":
            r, k = spec.key[1], spec.key[2]
            getter, setter = (lambda r=r, k=k: slave.y[r][k]), None  # rows: tuples or an array
        else:
            getter, setter = (lambda name=spec.key[1]: slave.global_value(name)), None
        var = types[spec.type](
            spec.name, causality=getattr(Fmi2Causality, spec.causality),
            variability=getattr(Fmi2Variability, spec.variability), description=spec.description,
            initial=Fmi2Initial.calculated if spec.causality == "output" else None,
            getter=getter, setter=setter)
        slave.register_variable(var, nested=False)


def _fmt(value) -> str:
    if isinstance(value, float):  # repr: the shortest text that reads back exactly
        text = repr(value)
        return text[:-2] if text.endswith(".0") else text
    return str(value)


# Inputs through which a wheel's interactions act on the track within one step: a wheel
# meets what another left at the same point earlier in the step, and the applicator
# counts axles by position. Speed and spin act on the forces of their own wheel only.
_TRACK_INPUTS = ("Q", "cx", "cy", "x", "a", "b", "y")  # y: the lanes a contact covers
_FORCE_INPUTS = ("Q", "v", "cx", "cy", "spin", "a", "b")
_OWN_FORCE_OUTPUTS = {"Fx", "Fy", "adhesion", "dFx_dcx", "dFx_dcy", "dFy_dcx", "dFy_dcy",
                      "dFx_dspin", "dFy_dspin", "Tgamma", "FI_surf"}


def output_dependencies(name: str, n_wheels: int) -> list[str]:
    """The inputs an output depends on within a step (ModelStructure/Outputs).

    Parameters
    ----------
    name : str
        An output's name (``wheel[k].Fx``, ``mass_on_track``, ...).
    n_wheels : int
        Wheels on the rail.

    Returns
    -------
    list of str
        Input names. A wheel's friction and masses depend on every wheel's load,
        creepages, position and ellipse (interactions in the same step meet at the
        same points, Eq. 5, 6, 9); its forces and stiffness also on its own speed
        and spin (Polach, R19, R20). ``applied_mass`` and ``axles_counted`` depend
        on the positions only (the applicator pattern, R13).
    """
    every = [f"wheel[{j + 1}].{n}" for j in range(n_wheels) for n in _TRACK_INPUTS]
    if name in ("applied_mass", "axles_counted"):
        return [f"wheel[{j + 1}].x" for j in range(n_wheels)]
    if not name.startswith("wheel["):
        return every
    wheel, quantity = name.split(".", 1)
    own = [f"{wheel}.{n}" for n in _FORCE_INPUTS] if quantity in _OWN_FORCE_OUTPUTS else []
    return sorted(set(every) | set(own))


_GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "torcreep/TorCreep.fmu")


def content_guid(root: Element) -> str:
    """A GUID derived from the model description's content.

    The description with its ``guid`` blanked and without
    ``generationDateAndTime`` (the only fields that change between builds of
    the same source), serialised, named in a fixed namespace (UUID version 5,
    RFC 4122): two builds of the same source give the same GUID, any change of
    the interface (a variable, a unit, a bound, a description, the version)
    another.
    """
    clone = copy.deepcopy(root)
    clone.set("guid", "")
    clone.attrib.pop("generationDateAndTime", None)
    return "{" + str(uuid.uuid5(_GUID_NAMESPACE, tostring(clone, encoding="unicode"))) + "}"


def complete_model_description(root: Element, specs: list[VariableSpec]) -> Element:
    """Add UnitDefinitions, unit/min/max, output dependencies, InitialUnknowns and the GUID.

    ``root`` is pythonfmu's modelDescription; the GUID (:func:`content_guid`)
    is set last, from the completed description.
    """
    by_name = {s.name: s for s in specs}
    n_wheels = len({s.key[2] for s in specs if s.key and s.key[0] == "in"})
    used = sorted({s.unit for s in specs if s.type == "Real"}, key=list(UNITS).index)
    units = Element("UnitDefinitions")
    for u in used:
        unit = SubElement(units, "Unit", {"name": u})
        if UNITS[u]:
            SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[u].items()})
    children = list(root)
    at = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(at, units)
    variables = root.find("ModelVariables")
    outputs, index_of = [], {}
    for index, sv in enumerate(variables, start=1):
        spec = by_name[sv.get("name")]
        index_of[spec.name] = index
        typed = sv.find(spec.type)
        if spec.type == "Real":
            typed.set("unit", spec.unit)
        for attr in ("min", "max"):
            value = getattr(spec, attr)
            if value is not None and spec.type in ("Real", "Integer"):
                typed.set(attr, _fmt(value))
        if spec.causality == "output":
            outputs.append(index)
    structure = root.find("ModelStructure")
    name_of = {i: n for n, i in index_of.items()}
    for unknown in structure.find("Outputs"):
        deps = output_dependencies(name_of[int(unknown.get("index"))], n_wheels)
        unknown.set("dependencies", " ".join(str(i) for i in sorted(index_of[d] for d in deps)))
    initial = SubElement(structure, "InitialUnknowns")
    for index in outputs:  # at initialisation they depend on the parameters too: no list
        SubElement(initial, "Unknown", {"index": str(index)})
    root.set("guid", content_guid(root))
    return root
