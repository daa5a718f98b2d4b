"""The TorCreep FMU's variables and the parts of modelDescription.xml pythonfmu omits.

One table (:func:`variable_specs`) names every variable with its type,
causality, variability, unit, bounds and description. The slave registers
from it, and :func:`complete_model_description` adds what pythonfmu 0.7 does
not write: ``UnitDefinitions``, ``unit``/``min``/``max`` on every Real, and
``ModelStructure/InitialUnknowns``.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement

from torcreep.sim.rail import INPUTS, OUTPUTS, RailParameters

__all__ = ["VariableSpec", "variable_specs", "register_variables", "complete_model_description",
           "UNITS", "DEFAULT_POSITIONS", "GLOBAL_OUTPUTS"]

# unit: SI base-unit exponents (FMI 2.0 spec, section 2.2.2)
UNITS = {
    "1": {},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "1/m": {"m": -1},
    "s/m": {"m": -1, "s": 1},
}

#: Start positions of a two-bogie vehicle's wheels (bogie wheelbase 2.5 m, bogie
#: centres 17.5 m apart), 1 m before the applicator; more wheels continue the pattern. [m]
DEFAULT_POSITIONS = (-1.0, -3.5, -18.5, -21.0)

# name: (unit, min, max, description) — parameters, in RailParameters' order
_PARAM_META = {
    "product": ("", None, None, "TOR product: FM-A, FM-B, TOR-oil, TOR-grease, TOR-hybrid, "
                "or a name from catalogue_file"),
    "catalogue_file": ("", None, None, "path of a user product catalogue (TOML); empty for "
                       "the built-in Tables 7 and 8"),
    "dose": ("kg", 0.0, None, "product mass per applicator activation"),
    "apply_every": ("", 1, None, "apply before every n-th axle passing the applicator"),
    "apply_first_axle": ("", 1, None, "first axle that gets an application"),
    "apply_last_axle": ("", 0, None, "last axle that may get an application (0 = no limit)"),
    "pickup_efficiency": ("1", 0.0, 1.0, "share of the dose that lands in the running band"),
    "track_length": ("m", 0.0, None, "track length behind the applicator (at least one wheel "
                     "circumference)"),
    "wheel_radius": ("m", 0.0, None, "wheel rolling radius; track points are 2*pi*R apart"),
    "rail_profile_radius": ("m", 0.0, None, "rail head transverse profile radius"),
    "E": ("Pa", 0.0, None, "Young's modulus of wheel and rail"),
    "nu": ("1", 0.0, 0.5, "Poisson's ratio of wheel and rail"),
    "mu_clean": ("1", 0.0, 2.0, "friction coefficient of clean rail"),
    "polach_kA": ("1", 0.0, 1.0, "Polach reduction factor in the area of adhesion"),
    "polach_kS": ("1", 0.0, 1.0, "Polach reduction factor in the area of slip"),
    "polach_A": ("1", 0.0, 1.0, "Polach ratio of friction at infinite slip velocity to mu_clean"),
    "polach_B": ("s/m", 0.0, None, "Polach rate of friction decrease with slip velocity"),
    "preceding_axles": ("", 0, None, "axles that passed before t = 0 (pre-conditioning traffic, "
                        "simulated at initialisation)"),
    "preceding_Q": ("N", 0.0, None, "wheel load of the pre-conditioning axles"),
    "preceding_v": ("m/s", 0.0, None, "speed of the pre-conditioning axles"),
    "preceding_cx": ("1", -1.0, 1.0, "longitudinal creepage of the pre-conditioning axles"),
    "ext_mass_scale": ("1", 0.0, None, "extension applied_mass_scale: mass reaching the contact "
                       "= ext_mass_scale x dose (1 = the report's model)"),
    "ext_wander": ("1", 0.0, 1.0, "extension lateral_wander: share of each pass meeting the "
                   "product band; pick-up and transfer scale by it (1 = none)"),
    "ext_exp_pressure": ("1", -1.0, 20.0, "extension consumption_nonlinearity: f_p = "
                         "(p_m/1178 MPa)^a; negative keeps Eq. 5"),
    "ext_exp_creepage": ("1", -1.0, 20.0, "extension consumption_nonlinearity: f_c = (c/0.01)^a; "
                         "negative keeps Eq. 6"),
    "ext_drift": ("1", -1.0, 1.0, "extension clean_friction_drift: mu_clean rises by "
                  "ext_drift (1 - exp(-axle/ext_drift_axles)) (0 = none)"),
    "ext_drift_axles": ("1", 0.0, None, "extension clean_friction_drift: axles of the drift"),
    "model_file": ("", None, None, "a diagnosis's model.toml ([simulation]); replaces the ext_* "
                   "values when given"),
}
_INPUT_BOUNDS = {"Q": (0.0, None), "v": (0.0, None), "cx": (-1.0, 1.0), "cy": (-1.0, 1.0),
                 "spin": (None, None), "x": (None, None)}
_OUTPUT_BOUNDS = {"Fx": (None, None), "Fy": (None, None), "mu": (0.0, 2.0),
                  "adhesion": (0.0, 2.0), "m_rail": (0.0, None), "m_wheel": (0.0, None)}
_INPUT_START = {"Q": 80e3, "v": 10.0, "cx": 0.0, "cy": 0.0, "spin": 0.0}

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
        unit, lo, hi, desc = _PARAM_META[name]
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
            lo, hi = _OUTPUT_BOUNDS[name]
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
    rows as :data:`torcreep.sim.rail.INPUTS`, one column per wheel), ``y``
    (outputs, rows as :data:`torcreep.sim.rail.OUTPUTS`) and ``global_value(name)``.
    """
    from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real, String
    from pythonfmu.enums import Fmi2Initial

    types = {"Real": Real, "Integer": Integer, "String": String}
    for spec in specs:
        kind = spec.key[0]
        if kind == "param":
            name = spec.key[1]
            getter = (lambda name=name: getattr(slave.params, name))
            setter = (lambda v, name=name: setattr(slave.params, name, v))
        elif kind == "in":
            r, k = spec.key[1], spec.key[2]
            slave.u[r, k] = spec.start
            getter = (lambda r=r, k=k: slave.u[r, k])
            setter = (lambda v, r=r, k=k: slave.u.__setitem__((r, k), v))
        elif kind == "out":
            r, k = spec.key[1], spec.key[2]
            getter, setter = (lambda r=r, k=k: slave.y[r, k]), None
        else:
            getter, setter = (lambda name=spec.key[1]: slave.global_value(name)), None
        var = types[spec.type](
            spec.name, causality=getattr(Fmi2Causality, spec.causality),
            variability=getattr(Fmi2Variability, spec.variability), description=spec.description,
            initial=Fmi2Initial.calculated if spec.causality == "output" else None,
            getter=getter, setter=setter)
        slave.register_variable(var, nested=False)


def _fmt(value) -> str:
    return f"{value:.16g}" if isinstance(value, float) else str(value)


def complete_model_description(root: Element, specs: list[VariableSpec]) -> Element:
    """Add UnitDefinitions, unit/min/max attributes and InitialUnknowns to pythonfmu's XML."""
    by_name = {s.name: s for s in specs}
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
    outputs = []
    for index, sv in enumerate(variables, start=1):
        spec = by_name[sv.get("name")]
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
    initial = SubElement(structure, "InitialUnknowns")
    for index in outputs:
        SubElement(initial, "Unknown", {"index": str(index)})
    return root
