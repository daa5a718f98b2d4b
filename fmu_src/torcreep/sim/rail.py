"""One rail with n wheels running over it: the stateful model behind the TorCreep FMU.

It holds the track discretisation and the product masses, takes each wheel's
load, speed, creepages, position and (optionally) contact ellipse every
communication step, runs the interactions of the wheels that enter new track
points (in the order they enter them) and computes the creep forces from each
step's inputs with the latched friction. It only adapts the library's pure
functions (:func:`torcreep.physics.tor.wheel_rail_interaction`,
:func:`torcreep.physics.polach.polach_creep_force_jacobian`: the forces and
their creep stiffness), exactly as the field simulator does, so a wheel driven
over the whole track reproduces :func:`torcreep.sim.field.simulate_field` for
the same passes.

A step (:meth:`RailCoSimulation.step`) is atomic: it either commits every
change or, on bad input, an output outside its declared bounds or an
exception anywhere inside, leaves the state bit-identical.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields, replace
from operator import ge, lt

import numpy as np

from torcreep._kernels import inline_calls
from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS, NOMINAL, Defaults
from torcreep.errors import TorcreepInputError
from torcreep.physics import _scalar as scalar
from torcreep.physics.contact import mean_contact_pressure, shear_modulus
from torcreep.physics.creep import WheelRailGeometry, cached_kalker_coefficients
from torcreep.physics.damage import SHEAR_YIELD, t_gamma
from torcreep.physics.lanes import HEAD_WIDTH, LANE_WIDTH, check_lanes_fit, lane_edges
from torcreep.physics.polach import (
    PolachParameters,
    check_slope_reductions,
    polach_contact_terms,
    polach_creep_stiffness_scaled,
)
from torcreep.physics.tor import (
    CREEPAGE_CALIBRATED,
    P_MEAN_CALIBRATED,
    calibration_problems,
)
from torcreep.products.catalogue import get_product
from torcreep.sim.extensions import apply_to_scenario
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field
from torcreep.sim.lateral import Lanes, application_shares, simulate_lanes

__all__ = ["RailParameters", "RailCoSimulation", "INPUTS", "OUTPUTS", "INPUT_RANGES",
           "PARAMETER_RANGES", "SEMI_AXIS_RANGE", "ADHESION_MAX", "POSITION_TOLERANCE",
           "POSITION_TOLERANCE_REL", "check_parameters", "position_floor"]

#: Per-wheel inputs, in order: name, unit, description
INPUTS = (
    ("Q", "N", "vertical wheel load (0 = wheel lift: no force, no interaction)"),
    ("v", "m/s", "rolling speed"),
    ("cx", "1", "longitudinal creepage (v_wheel_circumferential - v) / v, Kalker's sign"),
    ("cy", "1", "lateral creepage: lateral slip velocity of the wheel / v"),
    ("spin", "1/m", "spin creepage: wheel's spin angular velocity about the contact normal / v"),
    ("x", "m", "contact position along the rail measured from the applicator"),
    ("a", "m", "contact semi-axis along the rolling direction from the host's contact model: "
     "0 = the FMU's own Hertz ellipse, else 1e-6 to 1 m together with b"),
    ("b", "m", "contact semi-axis across the rolling direction from the host's contact model: "
     "0 = the FMU's own Hertz ellipse, else 1e-6 to 1 m together with a"),
    ("y", "m", "lateral position of the contact centre on the rail head from its centre line, "
     "positive towards the gauge corner; acts only with lanes (lane_count >= 1)"),
)
#: Per-wheel outputs, in order: name, unit, description
OUTPUTS = (
    ("Fx", "N", "longitudinal creep force of the rail on the wheel; opposes cx (Kalker's sign)"),
    ("Fy", "N", "lateral creep force of the rail on the wheel; opposes cy and spin (Kalker's sign)"),
    ("mu", "1", "coefficient of friction at the current contact (Eq. 8; mu_clean off the product)"),
    ("adhesion", "1", "adhesion coefficient |F|/Q at this step's creepage"),
    ("m_rail", "kg", "product mass on the rail at the current contact, after this wheel's interaction"),
    ("m_wheel", "kg", "product mass on the wheel leaving the current contact"),
    ("dFx_dcx", "N", "creep stiffness dFx/dcx at this step's working point (friction latched)"),
    ("dFx_dcy", "N", "creep stiffness dFx/dcy at this step's working point (friction latched)"),
    ("dFy_dcx", "N", "creep stiffness dFy/dcx at this step's working point (friction latched)"),
    ("dFy_dcy", "N", "creep stiffness dFy/dcy at this step's working point (friction latched)"),
    ("dFx_dspin", "N.m", "creep stiffness dFx/dspin at this step's working point (friction latched)"),
    ("dFy_dspin", "N.m", "creep stiffness dFy/dspin at this step's working point (friction latched)"),
    ("Tgamma", "N", "energy dissipated per rolling distance -(Fx cx + Fy cy), Burstow's T gamma "
     "(no spin term M_z spin: may be negative where spin drives Fy along cy; "
     "torcreep.physics.damage.t_gamma); 0 for a lifted wheel"),
    ("FI_surf", "1", "surface fatigue index |F|/Q - 2 pi a b shear_yield / (3 Q) (Ekberg, Kabo "
     "and Andersson 2002; > 0: surface RCF predicted); 0 for a lifted wheel"),
)
_ROW = {name: r for r, (name, _, _) in enumerate(INPUTS)}
_X, _A, _B = _ROW["x"], _ROW["a"], _ROW["b"]

#: Accepted per-wheel inputs (lo, hi); both inclusive, every value finite. The limits
#: lie where the model stops making physical sense, far outside any wheel-rail contact:
#: 10 MN of wheel load (Hertz theory is elastic: ~1 MN already plasticises the rail
#: head), 1 km/s of rolling speed, a spin of 1000 1/m (spin * a ~ 10: a contact ten
#: times saturated by spin alone). Within them every output is finite and inside its
#: declared bounds (the fuzz test); outside them the step is discarded, naming the input.
INPUT_RANGES = {
    "Q": (0.0, 1e7), "v": (0.0, 1e3), "cx": (-1.0, 1.0), "cy": (-1.0, 1.0),
    "spin": (-1e3, 1e3), "x": (None, None), "a": (0.0, 1.0), "b": (0.0, 1.0),
    "y": (-1.0, 1.0),
}
#: A host's semi-axis is 0 (the FMU's own Hertz ellipse) or in this range [m]
SEMI_AXIS_RANGE = (1e-6, 1.0)

#: How far a wheel's position may go back and count as no movement [m]: this much plus
#: POSITION_TOLERANCE_REL |x| (:func:`position_floor`; docs/fmu.md "Positions that go back
#: by rounding")
POSITION_TOLERANCE = 1e-9
#: The relative part of the tolerance [-]: 4 machine epsilons, 4 to 8 ulps of |x|
POSITION_TOLERANCE_REL = 4.0 * sys.float_info.epsilon

#: Upper bound of the adhesion output |F|/Q. Polach's force (R19) is bounded by
#: mu Q [1 + 2 (9/16) k_psi,max |K_M|max]: the creep part F <= mu Q for kS <= kA
#: (the rule the parameters are held to: physics.polach.check_slope_reductions), the
#: spin part with k_psi,max = 7.3 (a/b -> inf), |K_M| <= sqrt(3)/8 (at eps_m = 1/sqrt 3)
#: and |spin a| / s_c <= 2; mu <= 2. A larger value is round-off growing in Polach's
#: formulas, never physics.
ADHESION_MAX = 2.0 * (1.0 + 2.0 * (9.0 / 16.0) * 7.3 * math.sqrt(3.0) / 8.0)

#: Accepted parameter values (lo, hi), inclusive, finite. Where the library accepts
#: any positive value the FMU sets a physical floor, so the declared min is the
#: smallest accepted value. Cross-parameter rules checked on top (ValueError naming
#: them): polach_kS <= polach_kA (Polach 2005, :func:`check_parameters`),
#: track_length >= 2 pi wheel_radius, mu_clean (and mu_clean + ext_drift) above
#: the product's mu_TOR, ext_exp_pressure and ext_exp_creepage both negative or both >= 0.
PARAMETER_RANGES = {
    "dose": (1e-12, 1.0),
    "apply_every": (1, None),
    "apply_first_axle": (1, None),
    "apply_last_axle": (0, None),
    "pickup_efficiency": (1e-6, 1.0),
    "track_length": (2.0 * math.pi * 0.01, 1e7),
    "wheel_radius": (0.01, 10.0),
    "rail_profile_radius": (0.01, 10.0),
    "E": (1e6, 1e13),
    "nu": (0.0, 0.5),
    "mu_clean": (0.01, 2.0),
    "polach_kA": (1e-6, 1.0),
    "polach_kS": (1e-6, 1.0),
    "polach_A": (0.0, 1.0),
    "polach_B": (0.0, None),
    "preceding_axles": (0, None),
    "preceding_Q": INPUT_RANGES["Q"],
    "preceding_v": INPUT_RANGES["v"],
    "preceding_cx": INPUT_RANGES["cx"],
    "ext_mass_scale": (1e-6, 1e6),
    "ext_wander": (1e-6, 1.0),
    "ext_exp_pressure": (-1.0, 20.0),
    "ext_exp_creepage": (-1.0, 20.0),
    "ext_drift": (-1.0, 1.0),
    "ext_drift_axles": (1e-6, None),
    "shear_yield": (1e6, 1e10),
    "lane_count": (0, 1000),
    "head_width": (1e-3, 1.0),
    "lane_width": (1e-5, 1.0),
    "edge_share": (0.0, 1.0),
}
_PARAM_UNITS = {"dose": "kg", "track_length": "m", "wheel_radius": "m",
                "rail_profile_radius": "m", "E": "Pa", "polach_B": "s/m", "preceding_Q": "N",
                "preceding_v": "m/s", "shear_yield": "Pa",
                "head_width": "m", "lane_width": "m"}


#: Fields of :class:`torcreep.defaults.Defaults` that are not parameters of a rail (a
#: wheel's transverse radius: the FMU's tread is plain; the twin-disc rig factor; the
#: density that turns a dose in ml into kg)
_NOT_RAIL_DEFAULTS = ("wheel_transverse_radius", "rig_factor", "product_density")


def _with_defaults_fields(after: str):
    """Class decorator (under ``@dataclass``): insert the fields of :class:`Defaults` a rail has.

    The fields of :class:`torcreep.defaults.Defaults` except
    :data:`_NOT_RAIL_DEFAULTS` (the wheel-rail geometry, the steel, the clean
    friction and Polach's parameters) go in after the field ``after``, with
    their names, types and default values, in Defaults' order: derived, not
    repeated. The order is the FMU's parameter order (its value references).
    """
    def decorate(cls):
        derived = {f.name: f.type for f in fields(Defaults) if f.name not in _NOT_RAIL_DEFAULTS}
        own = dict(cls.__dict__.get("__annotations__", {}))
        assert after in own and not set(derived) & set(own), "fields clash with Defaults'"
        ann = {}
        for name, typ in own.items():
            ann[name] = typ
            if name == after:
                ann.update(derived)
        cls.__annotations__ = ann
        for name in derived:
            setattr(cls, name, getattr(DEFAULTS, name))
        return cls
    return decorate


@dataclass
@_with_defaults_fields(after="track_length")
class RailParameters:
    """Parameters of one rail (the FMU's parameters; SI units).

    Attributes
    ----------
    product : str
        Product name (built-in or from ``catalogue_file``).
    catalogue_file : str
        A user catalogue TOML file; empty for the built-in one.
    dose : float
        Mass per activation of the applicator. [kg]
    apply_every : int
        Apply before every n-th axle. [-]
    apply_first_axle, apply_last_axle : int
        Window of axles that may get an application (last 0 = no limit). [-]
    pickup_efficiency : float
        Share of the dose that lands in the running band. [-]
    track_length : float
        Track simulated behind the applicator. [m]
    wheel_radius, rail_profile_radius : float
        Wheel rolling radius (sets dx = 2 pi R) and rail head profile radius. [m]
        These and E, nu, mu_clean, polach_* are the fields of
        :class:`torcreep.defaults.Defaults` (with its defaults; inserted after
        ``track_length`` by :func:`_with_defaults_fields`).
    E : float
        Young's modulus. [Pa]
    nu : float
        Poisson's ratio. [-]
    mu_clean, polach_kA, polach_kS, polach_A : float
        Clean friction and Polach parameters. [-]
    polach_B : float
        Polach's B. [s/m]
    preceding_axles : int
        Axles that passed before t = 0 (pre-conditioning). [-]
    preceding_Q, preceding_v, preceding_cx : float
        Their load [N], speed [m/s] and creepage [-].
    ext_mass_scale, ext_wander, ext_exp_pressure, ext_exp_creepage, ext_drift : float
        Extensions from a diagnosis (torcreep.sim.extensions); exponents < 0 keep
        Eq. 5 and 6. [-]
    ext_drift_axles : float
        Axles over which the clean friction drifts. [-]
    model_file : str
        A diagnosis's model.toml; when given, its ``[simulation]`` table replaces
        the ext_* values and its ``[lanes]`` table, if any, the lane parameters
        (:meth:`lane_parameters`).
    shear_yield : float
        Shear yield strength k of FI_surf (default 300 MPa, an assumption:
        torcreep.physics.damage.SHEAR_YIELD). [Pa]
    lane_count : int
        Lanes across the rail head (docs/model.md section 8, docs/fmu.md "Lanes"):
        0 (default) = none, the report's one-lane model, ``wheel[k].y`` does not
        act; n >= 1 = n lanes of ``lane_width`` centred on the head's centre line,
        n x lane_width <= head_width (the field simulator's default
        ``Lanes()`` is n = round(head_width / lane_width) = 36). [-]
    head_width : float
        Rail head width the lanes must fit on (default 72 mm, 60E1:
        torcreep.physics.lanes.HEAD_WIDTH). [m]
    lane_width : float
        Width of one lane (default 2 mm: torcreep.physics.lanes.LANE_WIDTH). [m]
    edge_share : float
        Share of the product entering each covered lane squeezed to the band's
        edges onto the wheel (default 0: the report's model;
        torcreep.physics.lanes.lane_interaction). [-]
    """

    product: str = "FM-A"
    catalogue_file: str = ""
    dose: float = NOMINAL.dose
    apply_every: int = 1
    apply_first_axle: int = 1
    apply_last_axle: int = 0
    pickup_efficiency: float = 1.0
    track_length: float = NOMINAL.track_length
    # wheel_radius, rail_profile_radius, E, nu, mu_clean, polach_kA, polach_kS, polach_A,
    # polach_B here: torcreep.defaults.Defaults' fields (_with_defaults_fields)
    preceding_axles: int = 0
    preceding_Q: float = NOMINAL.wheel_load
    preceding_v: float = NOMINAL.speed
    preceding_cx: float = NOMINAL.creepage
    ext_mass_scale: float = 1.0
    ext_wander: float = 1.0
    ext_exp_pressure: float = -1.0
    ext_exp_creepage: float = -1.0
    ext_drift: float = 0.0
    ext_drift_axles: float = 1000.0
    model_file: str = ""
    shear_yield: float = SHEAR_YIELD
    lane_count: int = 0
    head_width: float = HEAD_WIDTH
    lane_width: float = LANE_WIDTH
    edge_share: float = 0.0

    def extensions(self):
        """The model extensions: from ``model_file`` if given, else the ext_* parameters."""
        from torcreep.sim.extensions import Extensions, read_model_file

        if self.model_file:
            return read_model_file(self.model_file)
        exps = (None, None) if self.ext_exp_pressure < 0 else (self.ext_exp_pressure,
                                                              self.ext_exp_creepage)
        return Extensions(mass_scale=self.ext_mass_scale, wander=self.ext_wander,
                          exp_pressure=exps[0], exp_creepage=exps[1], drift=self.ext_drift,
                          drift_cycles=self.ext_drift_axles)

    def lane_parameters(self) -> RailParameters:
        """These parameters with the lanes of ``model_file``'s ``[lanes]`` table, if it has one.

        The table's keys (``lane_count``, ``head_width`` [m], ``lane_width`` [m],
        ``edge_share`` [-]; :func:`torcreep.sim.extensions.read_model_lanes`)
        replace the parameters of the same names; without ``lane_count`` in
        it the lanes are the field simulator's, round(head_width / lane_width)
        across the head (the diagnosis's lanes; 36 with the default widths),
        whatever the ``lane_count`` parameter. Without ``model_file`` or without
        a ``[lanes]`` table in it: these parameters themselves.
        """
        if not self.model_file:
            return self
        from torcreep.sim.extensions import read_model_lanes

        table = read_model_lanes(self.model_file, head_width=self.head_width,
                                 lane_width=self.lane_width)
        if not table:
            return self
        q = replace(self, **table)
        try:
            check_parameters(q)
            if "lane_count" not in table:  # the field simulator's lanes (sim.lateral.Lanes)
                q = replace(q, lane_count=lane_edges(q.head_width, q.lane_width).size - 1)
                check_parameters(q)
        except ValueError as exc:
            raise TorcreepInputError(f"model_file {self.model_file} [lanes]: {exc}") from None
        return q

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


def position_floor(x: float) -> float:
    """The smallest next position of a wheel at ``x`` [m] that is not a jump backwards. [m]

    A host that interpolates its inputs rounds: FMIL (the FMU Compliance
    Checker) sets v1 (1 - lambda) + v2 lambda between two samples, which for a
    constant column v1 = v2 = -18.5 m gives -18.500000000000004 m. A step back
    by at most :data:`POSITION_TOLERANCE` + :data:`POSITION_TOLERANCE_REL` |x|
    (1e-9 m, far below any track point spacing, plus a few ulps of |x| for
    positions beyond 1e6 m) is such rounding and counts as no movement (the
    wheel stays at ``x``); a larger one is refused.

    Parameters
    ----------
    x : float
        The wheel's position. [m]
    """
    return x - (POSITION_TOLERANCE + POSITION_TOLERANCE_REL * abs(x))


def check_parameters(p: RailParameters) -> None:
    """Raise ValueError naming the first parameter outside :data:`PARAMETER_RANGES`.

    Parameters
    ----------
    p : RailParameters
        The parameters to check. Polach's polach_kS <= polach_kA is checked here
        too (:func:`torcreep.physics.polach.check_slope_reductions`); the other
        cross-parameter rules are checked where the model is built,
        :class:`RailCoSimulation`.
    """
    for name, (lo, hi) in PARAMETER_RANGES.items():
        value = getattr(p, name)
        if isinstance(lo, int):
            if not isinstance(value, int) or isinstance(value, bool) or value < lo or (
                    hi is not None and value > hi):
                raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range: whole "
                                         f"number >= {lo}" + ("" if hi is None else f" and <= {hi}"))
        else:
            check_range(name, value, lo, hi, unit=_PARAM_UNITS.get(name, ""))
    check_slope_reductions(p.polach_kA, p.polach_kS, ("polach_kA", "polach_kS"))


_UNPLACED = -2
_NAN_STIFFNESS = (math.nan,) * 8
_MAX = sys.float_info.max
#: The input screen's bounds (check_inputs): Q, v, spin, y upper bounds, the host's
#: semi-axes' range, the largest position
_SCREEN = (INPUT_RANGES["Q"][1], INPUT_RANGES["v"][1], INPUT_RANGES["spin"][1],
           INPUT_RANGES["y"][1]) + SEMI_AXIS_RANGE + (_MAX,)
#: Terms the running mass sum may hold before it is folded to its partials (_book)
_MASS_TERMS = 32


def _rows(u) -> list:
    """Inputs as rows of Python floats: ``u.tolist()`` of an array, a list of rows as it is."""
    return u.tolist() if isinstance(u, np.ndarray) else u
#: Format tag of :meth:`RailCoSimulation.get_state` (a state of another format is refused)
STATE_FORMAT = "torcreep.sim.rail/2"


@dataclass
class _Wheel:
    point: int = _UNPLACED  # -1 upstream, 0..n-1 on the track, n past the end
    x: float = 0.0
    m: float = 0.0  # product on the wheel surface point [kg]
    mu: float = 0.0
    m_rail: float = 0.0
    axle: int = 0  # its axle number at the applicator (0: none)
    lanes: object = None  # with lanes: product per lane on the wheel surface point [kg]


def _exact_partials(values: list) -> list:
    """Partials whose exact sum is the exact sum of ``values`` (repeated math.fsum).

    Each round takes the correctly rounded remainder; a sum of doubles spans at
    most 2098 bits, so 40 rounds of 53 bits always end it. ``math.fsum`` is
    exact (Shewchuk, J. R. (1997), Adaptive precision floating-point arithmetic
    and fast robust geometric predicates, Discrete Comput. Geom. 18, 305-363,
    doi:10.1007/PL00009321), so the partials' exact sum equals the values'.
    """
    parts: list = []
    for _ in range(42):
        s = math.fsum(values + [-p for p in parts])  # the remainder, rounded
        if not math.isfinite(s):
            raise TorcreepInputError(f"the masses sum to {s!r}: not a finite number")
        if s == 0.0:
            return parts[::-1]  # increasing magnitude
        parts.append(s)
    raise AssertionError("an exact sum of doubles did not end")  # pragma: no cover


class _LaneState:
    """The lanes of a rail (``lane_count >= 1``): product per (track point, lane), per-lane ledger.

    The rail model keeps its one-lane totals beside it (``rail[i]``, each wheel's
    ``m``: the outputs); the lane arrays are the state: ``rail`` an ndarray
    (track point, lane), each wheel's lanes and the per-lane ledger lists of
    Python floats (what the scalar lane step, :mod:`torcreep.physics._scalar`,
    reads and writes). The per-wheel lists and the ledger lists are replaced,
    never changed in place; the rows of ``rail`` a step may change are saved
    first (:meth:`save`).
    """

    def __init__(self, p: RailParameters, n_points: int):
        self.edges = lane_edges(p.lane_count * p.lane_width, p.lane_width)
        self.edge_list = self.edges.tolist()
        self.n = self.edges.size - 1
        assert self.n == p.lane_count
        self.lanes = Lanes(head_width=p.lane_count * p.lane_width, lane_width=p.lane_width,
                           edge_share=p.edge_share)  # the field simulator's (same edges)
        self.edge_share = float(p.edge_share)
        self.zeros = [0.0] * self.n  # shared, never changed in place
        self.reset(n_points)

    def reset(self, n_points: int) -> None:
        self.rail = np.zeros((n_points, self.n))  # [kg]
        # per-lane ledger since initialisation [kg]; start: on the track after it
        self.applied = self.consumed = self.carried_off = self.start = self.zeros

    def shares(self, lo: int, window: list) -> np.ndarray:
        """The shares of all lanes, from a window of them (:func:`torcreep.physics._scalar.lane_shares`)."""
        s = np.zeros(self.n)
        s[lo:lo + len(window)] = window
        return s

    def save(self, touched, wheels) -> tuple:
        return ([(i, self.rail[i].copy()) for i in touched], [w.lanes for w in wheels],
                (self.applied, self.consumed, self.carried_off))

    def restore(self, saved, wheels) -> None:
        rows, lanes, ledger = saved
        for i, row in rows:
            self.rail[i] = row
        for w, a in zip(wheels, lanes):
            w.lanes = a
        self.applied, self.consumed, self.carried_off = ledger


class RailCoSimulation:
    """The stateful rail: track state, wheels, ledger (see module docstring).

    Parameters
    ----------
    params : RailParameters
        Validated on construction (ValueError naming the parameter); the model
        keeps its own copy, so later changes to ``params`` do not reach it.
    n_wheels : int
        Number of wheels on this rail.
    state : dict, optional
        A state from :meth:`get_state` to start from instead of the
        pre-conditioned track (the pre-conditioning traffic is then not re-run).
    """

    def __init__(self, params: RailParameters, n_wheels: int, state: dict | None = None):
        check_parameters(params)
        self.p = params = replace(params)  # a snapshot: the FMU's setters change the original
        self.n_wheels = n_wheels
        self.product = get_product(params.product, params.catalogue_file or None)
        self.geometry = WheelRailGeometry(params.wheel_radius, params.rail_profile_radius,
                                          math.inf, params.E, params.nu)
        self.polach = PolachParameters.from_settings(params)
        self.applicator = Applicator(params.dose, params.apply_every, params.apply_first_axle,
                                     params.apply_last_axle, params.pickup_efficiency)
        # a scenario object validates the track length against dx and mu_clean > mu_TOR;
        # the extensions act through it exactly as in the field simulator
        self.ext = params.extensions()
        self._scenario = apply_to_scenario(
            FieldScenario(self.product, self.applicator, Traffic(1), params.track_length,
                          self.geometry, self.polach), self.ext)
        self.product, self.applicator = self._scenario.product, self._scenario.applicator
        self.polach = self._scenario.polach
        if self.ext.drift != 0.0:  # the clean friction the drift tends to
            check_range("mu_clean + ext_drift", params.mu_clean + self.ext.drift,
                        self.product.mu_TOR, 2.0, lo_open=True)
        self._exps = self._scenario.consumption_exponents
        self._law = self._scenario.consumption_law
        self.dx = self.geometry.dx
        self.n_points = self._scenario.n_points
        ca, cb = self.geometry.semi_axes(1.0)  # a = ca Q^(1/3), b = cb Q^(1/3) (Hertz)
        self._ca, self._cb = float(ca), float(cb)
        self._G = shear_modulus(params.E, params.nu)
        self._kc: dict = {}  # Kalker's coefficients by a/b
        self._last_contacts = None  # (loads, a, b, contacts) of the last _contacts call
        self._fast = None  # (x floors, x thresholds) of the input screen and _events, or None
        self._mass_cache = None  # (the mass terms list, its length, their sum) of the last read
        self.messages: list[str] = []
        self._warned: set[str] = set()
        self._drift_polach: dict = {}
        self._lanes = self._lane_state()  # None without lanes
        self.out = self._zero_outputs()  # rows as OUTPUTS, one value per wheel (tuples)
        if state is None:
            self.reset_track()
        else:
            self.set_state(state)

    # --- state ------------------------------------------------------------------------
    def reset_track(self) -> None:
        """Rail masses after the pre-conditioning traffic; wheels not yet placed."""
        p = self.p
        self.rail = [0.0] * self.n_points
        self.applied = self.consumed = self.carried_off = 0.0
        self.axles = 0
        self.m0 = 0.0
        if p.preceding_axles > 0 and self._lanes is None:
            sc = FieldScenario(self.product, self.applicator,
                               Traffic(p.preceding_axles, p.preceding_Q, p.preceding_v,
                                       p.preceding_cx), p.track_length, self.geometry, self.polach,
                               consumption_exponents=self._exps)
            res = simulate_field(sc, keep=[], summaries=False, engine="diagonal")
            self.rail = [float(r) for r in res.rail_final]
            self.applied = float(res.ledger["applied_kg"])
            self.consumed = float(res.ledger["consumed_kg"])
            self.carried_off = float(res.ledger["carried_off_kg"])
            self.axles = p.preceding_axles
            self.m0 = self.applicator.band_mass if self.applied > 0 else 0.0
        self.wheels = [_Wheel(mu=p.mu_clean) for _ in range(self.n_wheels)]
        self.out = self._zero_outputs()
        self._fast = None
        self._mass_parts = _exact_partials(self.rail)
        if self._lanes is not None:
            self._reset_lanes()

    def get_state(self) -> dict:
        """The whole state as JSON-serialisable values (copies, never views)."""
        return {"format": STATE_FORMAT, "rail": list(self.rail), "applied": self.applied,
                "consumed": self.consumed, "carried_off": self.carried_off, "axles": self.axles,
                "m0": self.m0,
                "wheels": [[w.point, w.x, w.m, w.mu, w.m_rail, w.axle] for w in self.wheels],
                "out": [list(row) for row in self.out], "warned": sorted(self._warned),
                **self._lane_state_dict()}

    def set_state(self, s: dict) -> None:
        """Restore a state from :meth:`get_state` (of a model with the same parameters).

        Everything that evolves is taken from ``s``; nothing of this instance's
        own history survives (pending messages are dropped).
        """
        shape = (len(OUTPUTS), self.n_wheels)
        self._check_lane_state(s)
        if (s.get("format") != STATE_FORMAT or len(s["rail"]) != self.n_points
                or len(s["wheels"]) != self.n_wheels or np.shape(s["out"]) != shape):
            raise TorcreepInputError(
                f"state does not fit this model (format {s.get('format')!r}, "
                f"{len(s.get('rail', ()))} track points, {len(s.get('wheels', ()))} wheels; "
                f"expected {STATE_FORMAT!r}, {self.n_points}, {self.n_wheels})")
        self.rail = [float(r) for r in s["rail"]]
        self.applied, self.consumed = float(s["applied"]), float(s["consumed"])
        self.carried_off, self.axles, self.m0 = float(s["carried_off"]), int(s["axles"]), float(s["m0"])
        self.wheels = [_Wheel(int(a), float(b), float(c), float(d), float(e), int(f))
                       for a, b, c, d, e, f in s["wheels"]]
        self.out = tuple(tuple(float(v) for v in row) for row in s["out"])
        self._fast = None
        self._warned = set(s["warned"])
        self.messages.clear()
        self._mass_parts = _exact_partials(self.rail + self._wheel_masses())
        self._set_lane_state(s)

    def _zero_outputs(self) -> tuple:
        return tuple((0.0,) * self.n_wheels for _ in OUTPUTS)

    # --- outputs: kept as one flat list, what a host reads every step ------------------
    # out_flat: this step's outputs, wheel-major, OUTPUTS order within a wheel (a new list
    # per committed step, never changed in place); out and out_wheels are views of it.
    @property
    def out(self) -> tuple:
        """This step's outputs, rows as :data:`OUTPUTS`, one value per wheel (tuples)."""
        f, n = self.out_flat, len(OUTPUTS)
        return tuple(tuple(f[r::n]) for r in range(n))

    @out.setter
    def out(self, rows) -> None:
        self.out_flat = [float(v) for wheel in zip(*rows) for v in wheel]

    @property
    def out_wheels(self) -> list:
        """This step's outputs, one tuple per wheel (:data:`OUTPUTS` order)."""
        f, n = self.out_flat, len(OUTPUTS)
        return [tuple(f[i:i + n]) for i in range(0, len(f), n)]

    def _fast_lists(self) -> tuple:
        """(x floors, x thresholds) per wheel, for the input screen and :meth:`_events`.

        The floor is the wheel's position (-max double for a wheel not placed): the
        screen sends a position below it to the full check, which refuses it below
        :func:`position_floor`. A position below its threshold enters no new point
        (:meth:`_point_of` is monotonic; the threshold lies a relative 1e-9 below the
        next point's start, -inf where unsure, so the full computation decides near it).
        """
        if self._fast is None:
            n, dx, inf = self.n_points, self.dx, math.inf
            floors, thresholds = [], []
            for w in self.wheels:
                p = w.point
                floors.append(-_MAX if p == _UNPLACED else w.x)
                if p == _UNPLACED:
                    thresholds.append(-inf)
                elif p == -1:
                    thresholds.append(0.0)  # x < 0: upstream (_point_of)
                elif p < n - 1:
                    thresholds.append((p + 1) * dx * (1.0 - 1e-9))
                elif p == n - 1:
                    thresholds.append(self.p.track_length)  # x <= track_length: still here
                else:
                    thresholds.append(inf)  # past the end: nothing more to enter
            self._fast = (floors, thresholds)
        return self._fast

    def _wheel_masses(self) -> list:
        n = self.n_points
        return [w.m for w in self.wheels if 0 <= w.point < n]

    # --- ledger -----------------------------------------------------------------------
    @property
    def mass_on_track(self) -> float:
        """Product on the rail plus on the wheels that are on the track. [kg]

        Kept as an exact running sum of every change (O(1) per interaction):
        equal to ``math.fsum(rail + masses of the wheels on the track)``.
        """
        parts, cached = self._mass_parts, self._mass_cache
        if cached is not None and cached[0] is parts and cached[1] == len(parts):
            return cached[2]  # nothing booked since (the list only grows or is replaced)
        value = math.fsum(parts)
        self._mass_cache = (parts, len(parts), value)
        return value

    def _book(self, new: float, old: float) -> None:
        """Book the change of one mass from ``old`` to ``new`` in the running sum.

        The list's exact sum is the exact mass: the two terms are appended as they
        are and the list is folded back to non-overlapping partials
        (:func:`_exact_partials`) once it is long, so a booking costs two appends.
        """
        if new != old:
            parts = self._mass_parts
            parts.append(new)
            parts.append(-old)
            if len(parts) > _MASS_TERMS:
                self._mass_parts = _exact_partials(parts)

    # --- inputs -----------------------------------------------------------------------
    def check_inputs(self, u, cols: list | None = None) -> list[str]:
        """Problems with this step's inputs (rows as :data:`INPUTS`), empty if none.

        ``cols`` is ``u.tolist()`` when the caller has it already.
        """
        rows = _rows(u) if cols is None else cols
        # fast screen, one pass of comparisons per wheel (a nan fails every comparison,
        # an infinity its bound; x between its floor and the largest double)
        q_hi, v_hi, s_hi, y_hi, ab_lo, ab_hi, x_hi = _SCREEN
        fast = self._fast or self._fast_lists()
        for Q, v, cx, cy, spin, x, a, b, y, x_lo in zip(*rows, fast[0]):
            if not (Q >= 0.0 and Q <= q_hi and v >= 0.0 and v <= v_hi and cx >= -1.0
                    and cx <= 1.0 and cy >= -1.0 and cy <= 1.0 and spin >= -s_hi
                    and spin <= s_hi and x >= x_lo and x <= x_hi and y >= -y_hi and y <= y_hi
                    and ((a == 0.0 and b == 0.0)
                         or (a >= ab_lo and a <= ab_hi and b >= ab_lo and b <= ab_hi))):
                break
        else:
            return []  # the common case, without building messages
        problems = []
        units = {name: unit for name, unit, _ in INPUTS}
        for k in range(self.n_wheels):
            bad = set()
            for name, r in _ROW.items():
                val = float(rows[r][k])
                if not math.isfinite(val):
                    problems.append(f"wheel[{k + 1}].{name} = {val!r} is not a finite number")
                    bad.add(name)
            Q, v, cx, cy, spin, x, a, b, y = (float(rows[r][k]) for r in range(len(INPUTS)))
            if "Q" not in bad and Q < 0:
                problems.append(f"wheel[{k + 1}].Q = {Q!r} N is negative (accepted: >= 0)")
            if "v" not in bad and v < 0:
                problems.append(f"wheel[{k + 1}].v = {v!r} m/s is negative (accepted: >= 0)")
            for name, c in (("cx", cx), ("cy", cy)):
                if name not in bad and abs(c) > 1:
                    problems.append(f"wheel[{k + 1}].{name} = {c!r} is outside the accepted range [-1, 1]")
            for name, val in (("Q", Q), ("v", v), ("spin", spin), ("y", y)):
                lo, hi = INPUT_RANGES[name]
                if name not in bad and (val > hi or (name in ("spin", "y") and val < lo)):
                    problems.append(f"wheel[{k + 1}].{name} = {val!r} {units[name]} is outside "
                                    f"the accepted range [{lo:g}, {hi:g}] {units[name]}")
            if not ({"a", "b"} & bad) and (a or b):
                lo, hi = SEMI_AXIS_RANGE
                if not (lo <= a <= hi and lo <= b <= hi):
                    problems.append(f"wheel[{k + 1}].a = {a!r} m, wheel[{k + 1}].b = {b!r} m: "
                                    f"the host's contact semi-axes must both be 0 (the FMU's "
                                    f"own Hertz ellipse) or both in [{lo:g}, {hi:g}] m")
            w = self.wheels[k]
            if "x" not in bad and w.point != _UNPLACED and x < position_floor(w.x):
                problems.append(f"wheel[{k + 1}].x = {x!r} m jumps backwards from {w.x!r} m "
                                f"(positions must not decrease by more than "
                                f"{POSITION_TOLERANCE:g} m + {POSITION_TOLERANCE_REL:.3g} |x|)")
        return problems

    def _point_of(self, x: float) -> int:
        if x < 0.0:
            return -1
        if x > self.p.track_length:
            return self.n_points
        return min(int(x // self.dx), self.n_points - 1)

    def _contacts(self, u: np.ndarray, cols: list) -> list:
        """Per wheel (a, b, c11, c22, c23, Polach's contact terms, FI_surf's 2 pi a b k / (3 Q)) of
        this step, None for a lifted wheel.

        The host's semi-axes where given, else Hertz: a = ca Q^(1/3), b = cb
        Q^(1/3) exactly as :meth:`torcreep.creep.WheelRailGeometry.semi_axes`.
        """
        Qs, As, Bs = cols[0], cols[_A], cols[_B]
        last = self._last_contacts
        if last is not None and last[0] == Qs and last[1] == As and last[2] == Bs:
            return last[3]  # the same loads and ellipses as the last call (tuples: shared)
        q3 = None
        out = []
        for k in range(self.n_wheels):
            if Qs[k] <= 0.0:
                out.append(None)
                continue
            a = As[k]
            if a > 0.0:
                b = Bs[k]
            else:
                if q3 is None:
                    q3 = np.cbrt(Qs).tolist()
                a, b = self._ca * q3[k], self._cb * q3[k]
            ratio = a / b
            kc = self._kc.get(ratio)
            if kc is None:
                if len(self._kc) > 4096:  # a host's ellipse changes every step
                    self._kc.clear()
                kc = self._kc[ratio] = cached_kalker_coefficients(ratio, self.p.nu)
            # FI_surf's 2 pi a b k / (3 Q) (torcreep.physics.damage), per contact
            fi0 = 2.0 * math.pi * a * b * self.p.shear_yield / (3.0 * Qs[k])
            out.append((a, b) + kc + (polach_contact_terms(a, b, kc[2], self._G), fi0))
        self._last_contacts = (list(Qs), list(As), list(Bs), out)
        return out

    # --- one communication step --------------------------------------------------------
    def place(self, u) -> None:
        """Put the wheels at their start positions (end of FMU initialisation).

        A wheel that starts on the track meets its point there (front wheel
        first) without passing the applicator: it is not counted as an axle
        and carries no product. Raises ValueError for bad inputs or outputs.
        """
        cols = _rows(u)
        problems = self.check_inputs(u, cols)
        if problems:
            raise TorcreepInputError("; ".join(problems))
        contacts = self._contacts(u, cols)
        xs = cols[_ROW["x"]]
        for k in sorted(range(self.n_wheels), key=lambda k: -xs[k]):
            w = self.wheels[k]
            w.x = xs[k]
            new = self._point_of(w.x)
            w.point = new
            if 0 <= new < self.n_points:
                self._enter(k, new, cols, contacts)
        out, problems = self._outputs(cols, contacts, True)
        self._fast = None
        if problems:
            raise TorcreepInputError("; ".join(problems))
        self.out_flat = out

    def _events(self, xs: list) -> list:
        """The points the wheels enter on their way to ``xs``, in crossing order."""
        thresholds = (self._fast or self._fast_lists())[1]
        if all(map(lt, xs, thresholds)):
            return []  # every wheel stays at its point (the common step)
        events = []
        n = self.n_points
        for k, w in enumerate(self.wheels):
            x1 = xs[k]
            if x1 < thresholds[k]:
                continue  # stays at its point
            new = self._point_of(x1)
            if new > w.point:
                x0, span = w.x, x1 - w.x
                for i in range(w.point + 1, min(new, n - 1) + 1):
                    events.append(((max(i * self.dx, 0.0) - x0) / span, -x1, k, i))
                if new >= n:
                    events.append(((self.p.track_length - x0) / span, -x1, k, n))
        events.sort()
        return events

    def step(self, u) -> list[str]:
        """One communication step, atomic: move, interact, compute the outputs.

        Returns the problems that make the host discard the step (bad inputs,
        an output outside its declared bounds), each naming the wheel input;
        then nothing has changed. An exception raised anywhere inside also
        leaves the state bit-identical before it propagates. The points the
        wheels enter during the step are met in the order of their crossing
        times (linear motion within the step), across all wheels. ``u`` holds
        the inputs, rows as :data:`INPUTS` and one column per wheel: a numpy
        array or a list of row lists of Python floats (read, never changed).
        """
        cols = u if type(u) is list else _rows(u)
        problems = self.check_inputs(u, cols)
        if problems:
            return problems
        xs = cols[_X]
        events = self._events(xs)
        saved = self._save(events) if events else None
        try:
            contacts = self._contacts(u, cols)
            for _, _, k, i in events:
                self._enter(k, i, cols, contacts)
            out, problems = self._outputs(cols, contacts, bool(events))
        except BaseException:
            if saved is not None:
                self._restore(saved)
            raise
        if problems:
            if saved is not None:
                self._restore(saved)
            return problems
        # commit; a step back within the tolerance (position_floor) is no movement: the
        # screen's floors are the positions held (-max double for a wheel not placed)
        floors, thresholds = self._fast or self._fast_lists()  # this step's, as screened
        # max(x, floor) is x where x >= floor (the common step, every wheel moving on)
        held = list(xs) if all(map(ge, xs, floors)) else list(map(max, xs, floors))
        for w, x in zip(self.wheels, held):
            w.x = x
        self._fast = None if events else (held, thresholds)
        self.out_flat = out
        return []

    def _save(self, events: list) -> tuple:
        """What a step with these events may change: the wheels, the points touched, the ledger."""
        touched = {i for _, _, _, i in events if i < self.n_points}
        touched.add(0)  # the applicator's point
        rail = self.rail
        saved = ([(w.point, w.m, w.mu, w.m_rail, w.axle) for w in self.wheels],
                 [(i, rail[i]) for i in touched],
                 (self.applied, self.consumed, self.carried_off, self.axles, self.m0),
                 list(self._mass_parts), set(self._warned), len(self.messages))
        if self._lanes is not None:
            saved += (self._lanes.save(touched, self.wheels),)
        return saved

    def _restore(self, saved: tuple) -> None:
        wheels, rail, ledger, parts, warned, n_messages = saved[:6]
        if len(saved) > 6:
            self._lanes.restore(saved[6], self.wheels)
        for w, (point, m, mu, m_rail, axle) in zip(self.wheels, wheels):
            w.point, w.m, w.mu, w.m_rail, w.axle = point, m, mu, m_rail, axle
        for i, value in rail:
            self.rail[i] = value
        self.applied, self.consumed, self.carried_off, self.axles, self.m0 = ledger
        self._mass_parts, self._warned = parts, warned
        del self.messages[n_messages:]
        self._fast = None

    def _enter(self, k: int, i: int, cols: list, contacts: list) -> None:
        if self._lanes is not None:
            return self._enter_lanes(k, i, cols, contacts)
        w = self.wheels[k]
        rail = self.rail
        if i >= self.n_points:  # leaves the track, carrying its product off
            self._book(0.0, w.m)
            self.carried_off += w.m
            w.point, w.m, w.mu, w.m_rail = self.n_points, 0.0, self.p.mu_clean, 0.0
            return
        if i == 0 and w.point == -1:  # passes the applicator: one axle
            self.axles += 1
            a = w.axle = self.axles
            ap = self.applicator
            if ap.fires_before(a):
                old = rail[0]
                rail[0] = old + ap.band_mass
                self._book(rail[0], old)
                self.applied += ap.band_mass
                self.m0 = ap.band_mass
        w.point = i
        Q = cols[0][k]
        if Q <= 0.0:  # wheel lift: no interaction
            w.mu, w.m_rail = self._mu_clean(w), rail[i]
            return
        cx, cy = cols[2][k], cols[3][k]
        a, b = contacts[k][0], contacts[k][1]
        p_mean = mean_contact_pressure(Q, a, b)  # R9
        self._calibration(p_mean, math.hypot(cx, cy))
        # Eq. 5, 6 (or the power law) and wheel_rail_interaction (Eq. 3-9) on Python
        # floats: tor.py's own code with math for numpy (torcreep.physics._scalar)
        f_p, f_c = scalar.consumption_factors(self._law, p_mean, cx, cy)
        r, m_w, dm, mu = scalar.interaction(rail[i], w.m, i + 1.0, self.m0, self.product,
                                            self._mu_clean(w), f_p, f_c)
        self._book(r, rail[i])
        self._book(m_w, w.m)
        rail[i] = r
        self.consumed += dm
        w.m, w.mu, w.m_rail = m_w, mu, r

    def _mu_clean(self, w) -> float:
        """Clean friction this wheel sees (clean_friction_drift: by its axle number)."""
        if self.ext.drift == 0.0:
            return self.p.mu_clean
        return scalar.clean_friction_drift(self.p.mu_clean, w.axle or self.axles, self.ext.drift,
                                           self.ext.drift_cycles)

    def _calibration(self, p_mean: float, c: float) -> None:
        if len(self._warned) == 2:  # both causes already reported
            return
        # scalar screen, the same comparisons as calibration_problems (which builds arrays)
        lo, hi = P_MEAN_CALIBRATED
        lo_c, hi_c = CREEPAGE_CALIBRATED
        ac = abs(c)
        if not ((p_mean > 0 and (p_mean < lo * (1 - 1e-9) or p_mean > hi * (1 + 1e-9)))
                or (ac > 0 and (ac < lo_c * (1 - 1e-9) or ac > hi_c * (1 + 1e-9)))):
            return
        for cause, text in calibration_problems(p_mean, c, source="TorCreep FMU"):
            if cause not in self._warned:
                self._warned.add(cause)
                self.messages.append(text + " (warned once)")

    def _polach_for(self, w):
        """Polach parameters of the clean curve this wheel sees, and its mu_clean."""
        if self.ext.drift == 0.0:
            return self.polach, self.p.mu_clean
        mu_c = self._mu_clean(w)  # changes per axle only: reuse the parameters
        polach = self._drift_polach.get(mu_c)
        if polach is None:
            if len(self._drift_polach) > 64:
                self._drift_polach.clear()
            p0 = self.polach
            polach = self._drift_polach[mu_c] = replace(p0, mu0=mu_c)
        return polach, mu_c

    def _outputs(self, cols: list, contacts: list, ledger: bool):
        """This step's outputs (one flat list: wheel-major, :data:`OUTPUTS` order) and their problems.

        Reads the state, changes nothing. Every output must be finite and inside
        its declared bounds; a problem names the wheel and its inputs.
        """
        out = []
        problems = []
        n, G = self.n_points, self._G
        no_drift = self.ext.drift == 0.0
        polach, mu_c = self.polach, self.p.mu_clean
        stiffness, hypot, isfinite = polach_creep_stiffness_scaled, math.hypot, math.isfinite
        adh_max = ADHESION_MAX
        for k, w, c, Q, v, cx, cy, spin in zip(range(self.n_wheels), self.wheels, contacts,
                                               *cols[:5]):
            if not no_drift:
                polach, mu_c = self._polach_for(w)
            p = w.point
            if p >= 0 and p < n:  # on the track
                mu, m_rail, m_wheel = w.mu, w.m_rail, w.m
            else:
                mu, m_rail, m_wheel = mu_c, 0.0, 0.0
            if c is not None:
                a, b, c11, c22, c23, terms, fi0 = c
                # forces (bit-identical to polach_creep_force) and creep stiffness
                # (polach_creep_force_jacobian), the clean curve scaled by mu/mu_clean
                # (Eq. 2, scale_creep_curve; mu is latched, not a function of creepage)
                try:
                    Fx, Fy, kxx, kxy, kyx, kyy, kxs, kys = stiffness(
                        Q, v, cx, cy, spin, a, b, c11, c22, c23, G, polach, mu / mu_c, terms)
                except ArithmeticError:  # math raises on an overflow where numpy gives inf
                    Fx, Fy, kxx, kxy, kyx, kyy, kxs, kys = _NAN_STIFFNESS
                adh = hypot(Fx, Fy) / Q
                tg = t_gamma(Fx, Fy, cx, cy)  # written in (below the class): no call per wheel
                fi = adh - fi0  # torcreep.physics.damage.surface_fatigue_index, in scalar math
                values = (Fx, Fy, mu, adh, m_rail, m_wheel, kxx, kxy, kyx, kyy, kxs, kys, tg, fi)
                # The screen: adhesion <= bound also rejects a non-finite force (hypot of
                # inf or nan); a sum is finite only if every term is (nan propagates, inf
                # stays inf or meets -inf: nan), so one isfinite covers the masses' upper
                # bound and every unbounded output (Tgamma among them); FI_surf <= adhesion
                # (fi0 > 0) holds by construction once finite. A finite sum that
                # overflows is only a suspicion: the exact check decides (_output_problem).
                if (adh <= adh_max and mu >= 0.0 and mu <= 2.0 and m_rail >= 0.0
                        and m_wheel >= 0.0 and isfinite(m_rail + m_wheel + kxx + kxy + kyx
                                                        + kyy + kxs + kys + tg + fi)):
                    out += values
                    continue
            else:
                values = (0.0, 0.0, mu, 0.0, m_rail, m_wheel) + (0.0,) * 8
                if (mu >= 0.0 and mu <= 2.0 and m_rail >= 0.0 and m_wheel >= 0.0
                        and isfinite(m_rail + m_wheel)):
                    out += values
                    continue
            out += values
            problem = self._output_problem(k, values, cols)
            if problem is not None:
                problems.append(problem)
        if ledger:  # four values >= 0 whose sum is finite: each is finite (as above)
            applied, consumed, carried_off, on_track = (self.applied, self.consumed,
                                                        self.carried_off, self.mass_on_track)
            ledger = not (applied >= 0.0 and consumed >= 0.0 and carried_off >= 0.0
                          and on_track >= 0.0
                          and (isfinite(applied + consumed + carried_off + on_track)
                               or max(applied, consumed, carried_off, on_track) <= _MAX))
        if ledger:
            problems.append(f"the ledger left its bounds (applied {self.applied!r}, consumed "
                            f"{self.consumed!r}, carried off {self.carried_off!r}, on track "
                            f"{self.mass_on_track!r} kg) at this step's inputs")
        return out, problems

    def _output_problem(self, k: int, values, cols: list) -> str | None:
        """The problem of wheel ``k``'s outputs ``values``, None if all are inside their bounds."""
        bounds = {"adhesion": (0.0, ADHESION_MAX), "mu": (0.0, 2.0),
                  "m_rail": (0.0, math.inf), "m_wheel": (0.0, math.inf),
                  "FI_surf": (-math.inf, ADHESION_MAX)}
        bad = []
        for (name, _, _), value in zip(OUTPUTS, values):
            lo, hi = bounds.get(name, (-math.inf, math.inf))
            if not (math.isfinite(value) and lo <= value <= hi):
                bad.append(f"wheel[{k + 1}].{name} = {value!r}")
        if not bad:  # the screen's suspicion (a finite sum that overflowed) cleared
            return None
        inputs = ", ".join(f"wheel[{k + 1}].{name} = {cols[r][k]!r}" + (f" {unit}" if unit != "1"
                                                                           else "")
                           for r, (name, unit, _) in enumerate(INPUTS) if name != "x")
        return (f"{' and '.join(bad)} would leave the declared bounds or be no finite number "
                f"(the model's numerical range ends before these inputs: {inputs})")

    # --- lanes (lane_count >= 1; docs/fmu.md "Lanes") -------------------------------------
    def _lane_state(self):
        """The lane state of these parameters (``model_file``'s ``[lanes]`` applied), None
        without lanes; checks the lane rules."""
        p = self.p.lane_parameters()
        if p.lane_count == 0:
            if p.edge_share > 0.0:  # it would be ignored silently (review M3)
                raise TorcreepInputError(f"edge_share = {p.edge_share!r} acts only with lanes: "
                                         "lane_count >= 1 (accepted with lane_count = 0: 0)")
            return None
        check_lanes_fit(p.lane_count, p.lane_width, p.head_width)
        if self.n_points * p.lane_count > 10**8:
            raise TorcreepInputError(f"lane_count = {p.lane_count} on {self.n_points} track points "
                                     f"holds {self.n_points * p.lane_count:.3g} lane masses (accepted: "
                                     "track points x lane_count <= 1e8)")
        return _LaneState(p, self.n_points)

    def _reset_lanes(self) -> None:
        """reset_track with lanes: pre-conditioning by the field simulator's lane engine at y = 0."""
        p, L = self.p, self._lanes
        L.reset(self.n_points)
        if p.preceding_axles > 0:
            sc = FieldScenario(self.product, self.applicator,
                               Traffic(p.preceding_axles, p.preceding_Q, p.preceding_v,
                                       p.preceding_cx), p.track_length, self.geometry, self.polach,
                               consumption_exponents=self._exps)
            res = simulate_lanes(sc, L.lanes, keep=[], engine="numpy")  # tangent, band at y = 0
            L.rail = np.array(res.rail_final, dtype=float)
            self.applied = float(res.ledger["applied_kg"])
            self.consumed = float(res.ledger["consumed_kg"])
            self.carried_off = float(res.ledger["carried_off_kg"])
            self.axles = p.preceding_axles
            self.m0 = self.applicator.band_mass if self.applied > 0 else 0.0
        self.rail = [math.fsum(row) for row in L.rail.tolist()]
        for w in self.wheels:
            w.lanes = L.zeros
        L.start = self._lane_on_track().tolist()
        self._mass_parts = _exact_partials(L.rail.ravel().tolist())

    def _lane_on_track(self) -> np.ndarray:
        """Product per lane on the rail and on the wheels on the track. [kg]"""
        t = self.lane_ledger()
        return t["on_rail"] + t["on_wheels"]

    def lane_ledger(self) -> dict:
        """Per-lane totals (lanes on), each an ndarray of shape (lane_count,). [kg]

        ``on_rail``, ``on_wheels`` (wheels on the track) now; ``applied``,
        ``consumed``, ``carried_off`` since initialisation; ``start``: on the
        track after initialisation. Without edge transfer every lane closes:
        on_rail + on_wheels - start = applied - consumed - carried_off (to
        round-off); edge transfer moves product between lanes, and only their
        sum closes (the rail's ledger).
        """
        if self._lanes is None:
            raise TorcreepInputError("lane_ledger: this rail has no lanes (lane_count = 0)")
        L, n = self._lanes, self.n_points
        wheels = [w.lanes for w in self.wheels if 0 <= w.point < n]
        return dict(on_rail=np.array([math.fsum(c) for c in L.rail.T.tolist()]),
                    on_wheels=np.sum(wheels, axis=0) if wheels else np.array(L.zeros),
                    applied=np.array(L.applied), consumed=np.array(L.consumed),
                    carried_off=np.array(L.carried_off), start=np.array(L.start))

    def _book_lanes(self, *changes, lanes=None) -> None:
        """Book changes of lane masses, pairs of lists (new, old), in the exact running sum.

        One exact re-summation (:func:`_exact_partials`) of the running sum's
        partials and the changed values, whatever the number of pairs; ``lanes``
        (a range) limits the comparison to the lanes that may have changed.
        """
        values = []
        for new, old in changes:
            values += [v for l in (range(len(new)) if lanes is None else lanes)
                       if new[l] != old[l] for v in (new[l], -old[l])]
        if values:
            self._mass_parts = _exact_partials(self._mass_parts + values)

    def _enter_lanes(self, k: int, i: int, cols: list, contacts: list) -> None:
        """:meth:`_enter` with lanes: the field simulator's reference lane step, one wheel.

        The same steps in the same order as
        :func:`torcreep.sim.lateral.simulate_lanes_reference`: the load shares
        of the patch at ``wheel[k].y`` (its b; a lifted wheel's application is
        spread as by a 1 m patch, the field simulator's placeholder), the
        application into the rail lanes at x_0 by those shares, then the
        interaction of the covered lanes. An application before a patch that
        covers no lane at all goes into the outer lane on the patch's side
        (:func:`torcreep.sim.lateral.application_shares`, the field
        simulator's rule), so the ledger always closes. The shares and the
        interaction run on Python floats: the scalar twins
        (:mod:`torcreep.physics._scalar`) of
        :func:`torcreep.physics.lanes.lane_shares_window` (the field
        simulator's ``_shares`` on the lanes the patch reaches) and
        :func:`~torcreep.physics.lanes.lane_interaction_window`
        (:func:`~torcreep.physics.lanes.lane_interaction` on the covered lanes).
        """
        L, w = self._lanes, self.wheels[k]
        if i >= self.n_points:  # leaves the track, carrying its product off
            self._book_lanes((L.zeros, w.lanes))
            self.carried_off += w.m
            L.carried_off = [c + m for c, m in zip(L.carried_off, w.lanes)]
            w.point, w.m, w.mu, w.m_rail, w.lanes = self.n_points, 0.0, self.p.mu_clean, 0.0, L.zeros
            return
        c = contacts[k]
        y = cols[_ROW["y"]][k]
        lo, s = scalar.lane_shares(y, c[1] if c is not None else 1.0, L.edge_list)
        if i == 0 and w.point == -1:  # passes the applicator: one axle
            self.axles += 1
            a = w.axle = self.axles
            ap = self.applicator
            if ap.fires_before(a):
                old = L.rail[0].copy()
                # the field simulator's rule
                new = old + ap.band_mass * application_shares(L.shares(lo, s), y)
                self._book_lanes((new.tolist(), old.tolist()))
                L.rail[0] = new
                self.rail[0] = math.fsum(new.tolist())
                L.applied = (np.array(L.applied) + (new - old)).tolist()
                self.applied += ap.band_mass
                self.m0 = ap.band_mass
        w.point = i
        Q = cols[0][k]
        if Q <= 0.0:  # wheel lift: no interaction
            w.mu, w.m_rail = self._mu_clean(w), self.rail[i]
            return
        cx, cy = cols[2][k], cols[3][k]
        p_mean = mean_contact_pressure(Q, c[0], c[1])  # R9
        self._calibration(p_mean, math.hypot(cx, cy))
        f_p, f_c = scalar.consumption_factors(self._law, p_mean, cx, cy)  # Eq. 5, 6 or power law
        old = L.rail[i].tolist()
        r, m_w, cov, dm, mu = scalar.lane_interaction(old, w.lanes, lo, s, i + 1.0, self.m0,
                                                      self.product, self._mu_clean(w), f_p, f_c,
                                                      L.edge_share)
        if cov:
            # the lanes that changed: the covered ones and the edge lanes beside them
            changed = range(max(cov[0] - 1, 0), min(cov[-1] + 2, L.n))
            self._book_lanes((r, old), (m_w, w.lanes), lanes=changed)
            L.rail[i, changed.start:changed.stop] = r[changed.start:changed.stop]
            consumed = list(L.consumed)
            for l, d in zip(cov, dm):
                consumed[l] += d
            L.consumed = consumed
            self.consumed += math.fsum(dm)
        total = math.fsum(r)
        self.rail[i] = total
        w.lanes, w.m, w.mu, w.m_rail = m_w, math.fsum(m_w), mu, total

    def _lane_state_dict(self) -> dict:
        """The lane part of :meth:`get_state` (empty without lanes)."""
        L = self._lanes
        if L is None:
            return {}
        return {"lanes": {"rail": L.rail.tolist(), "wheels": [list(w.lanes) for w in self.wheels],
                          "applied": list(L.applied), "consumed": list(L.consumed),
                          "carried_off": list(L.carried_off), "start": list(L.start)}}

    def _check_lane_state(self, s: dict) -> None:
        L, lanes = self._lanes, s.get("lanes")
        expected = 0 if L is None else L.n
        got = 0 if lanes is None else len(lanes["applied"])
        if got != expected or (lanes is not None and (
                np.shape(lanes["rail"]) != (self.n_points, expected)
                or np.shape(lanes["wheels"]) != (self.n_wheels, expected))):
            raise TorcreepInputError(f"state does not fit this model: its lanes {got} (rail "
                                     f"{np.shape(lanes['rail']) if lanes else ()}), this model's "
                                     f"lane_count {expected}")

    def _set_lane_state(self, s: dict) -> None:
        L = self._lanes
        if L is None:
            return
        lanes = s["lanes"]
        L.rail = np.array(lanes["rail"], dtype=float).reshape(self.n_points, L.n)
        for w, a in zip(self.wheels, lanes["wheels"]):
            w.lanes = [float(v) for v in a]
        L.applied, L.consumed, L.carried_off, L.start = (
            [float(v) for v in lanes[key]] for key in ("applied", "consumed", "carried_off",
                                                       "start"))
        n = self.n_points
        self._mass_parts = _exact_partials(
            L.rail.ravel().tolist() + [v for w in self.wheels if 0 <= w.point < n
                                       for v in w.lanes])


# The host calls _outputs every step for every wheel: torcreep.physics.damage.t_gamma's body
# written in (the same operations, so the same bits; tests/test_fmu_damage.py), one Python
# call less per wheel and step (torcreep._kernels.inline_calls)
RailCoSimulation._outputs = inline_calls(RailCoSimulation._outputs,
                                         {"t_gamma": (t_gamma, {})})
