"""One rail with n wheels running over it: the stateful model behind the TorCreep FMU.

It holds the track discretisation and the product masses, takes each wheel's
load, speed, creepages and position every communication step, runs the
interactions of the wheels that enter new track points (in the order they
enter them) and computes the creep forces from each step's inputs with the
latched friction. It only adapts the library's pure functions
(:func:`torcreep.physics.tor.wheel_rail_interaction`, :func:`torcreep.physics.creep.tor_creep_force`),
exactly as the field simulator does, so a wheel driven over the whole track
reproduces :func:`torcreep.sim.field.simulate_field` for the same passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from torcreep.defaults import DEFAULTS
from torcreep.physics.contact import shear_modulus
from torcreep.physics.creep import WheelRailGeometry, _kalker
from torcreep.physics.polach import PolachParameters, polach_creep_force
from torcreep.physics.tor import (
    calibration_problems,
    clean_friction_drift,
    creepage_factor,
    creepage_factor_power,
    pressure_factor,
    pressure_factor_power,
    scale_creep_curve,
    wheel_rail_interaction,
)
from torcreep.products.catalogue import get_product
from torcreep.sim.extensions import apply_to_scenario
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

__all__ = ["RailParameters", "RailCoSimulation", "INPUTS", "OUTPUTS"]

#: Per-wheel inputs, in order: name, unit, description
INPUTS = (
    ("Q", "N", "vertical wheel load (0 = wheel lift: no force, no interaction)"),
    ("v", "m/s", "rolling speed"),
    ("cx", "1", "longitudinal creepage"),
    ("cy", "1", "lateral creepage"),
    ("spin", "1/m", "spin creepage"),
    ("x", "m", "contact position along the rail measured from the applicator"),
)
#: Per-wheel outputs, in order: name, unit, description
OUTPUTS = (
    ("Fx", "N", "longitudinal creep force of the rail on the wheel; opposes cx (Kalker's sign)"),
    ("Fy", "N", "lateral creep force of the rail on the wheel; opposes cy and spin (Kalker's sign)"),
    ("mu", "1", "coefficient of friction at the current contact (Eq. 8; mu_clean off the product)"),
    ("adhesion", "1", "adhesion coefficient |F|/Q at this step's creepage"),
    ("m_rail", "kg", "product mass on the rail at the current contact, after this wheel's interaction"),
    ("m_wheel", "kg", "product mass on the wheel leaving the current contact"),
)


@dataclass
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
        A diagnosis's model.toml; when given it replaces the ext_* values.
    """

    product: str = "FM-A"
    catalogue_file: str = ""
    dose: float = 2e-4
    apply_every: int = 1
    apply_first_axle: int = 1
    apply_last_axle: int = 0
    pickup_efficiency: float = 1.0
    track_length: float = 300.0
    wheel_radius: float = DEFAULTS.wheel_radius
    rail_profile_radius: float = DEFAULTS.rail_profile_radius
    E: float = DEFAULTS.E
    nu: float = DEFAULTS.nu
    mu_clean: float = DEFAULTS.mu_clean
    polach_kA: float = DEFAULTS.polach_kA
    polach_kS: float = DEFAULTS.polach_kS
    polach_A: float = DEFAULTS.polach_A
    polach_B: float = DEFAULTS.polach_B
    preceding_axles: int = 0
    preceding_Q: float = 80e3
    preceding_v: float = 10.0
    preceding_cx: float = 0.05
    ext_mass_scale: float = 1.0
    ext_wander: float = 1.0
    ext_exp_pressure: float = -1.0
    ext_exp_creepage: float = -1.0
    ext_drift: float = 0.0
    ext_drift_axles: float = 1000.0
    model_file: str = ""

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

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


_UNPLACED = -2


@dataclass
class _Wheel:
    point: int = _UNPLACED  # -1 upstream, 0..n-1 on the track, n past the end
    x: float = 0.0
    m: float = 0.0  # product on the wheel surface point [kg]
    mu: float = 0.0
    m_rail: float = 0.0
    axle: int = 0  # its axle number at the applicator (0: none)


class RailCoSimulation:
    """The stateful rail: track state, wheels, ledger (see module docstring).

    Parameters
    ----------
    params : RailParameters
        Validated on construction (ValueError naming the parameter).
    n_wheels : int
        Number of wheels on this rail.
    """

    def __init__(self, params: RailParameters, n_wheels: int):
        self.p = params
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
        self._exps = self._scenario.consumption_exponents
        self.dx = self.geometry.dx
        self.n_points = self._scenario.n_points
        ca, cb = self.geometry.semi_axes(1.0)
        self._ca, self._cb = float(ca), float(cb)
        self._kalker = _kalker(self._ca / self._cb, params.nu)
        self._G = shear_modulus(params.E, params.nu)
        self.messages: list[str] = []
        self._warned: set[str] = set()
        self._drift_polach: dict = {}
        self.out = np.zeros((len(OUTPUTS), n_wheels))
        self.reset_track()

    # --- state ------------------------------------------------------------------------
    def reset_track(self) -> None:
        """Rail masses after the pre-conditioning traffic; wheels not yet placed."""
        p = self.p
        self.rail = np.zeros(self.n_points)
        self.applied = self.consumed = self.carried_off = 0.0
        self.axles = 0
        self.m0 = 0.0
        if p.preceding_axles > 0:
            sc = FieldScenario(self.product, self.applicator,
                               Traffic(p.preceding_axles, p.preceding_Q, p.preceding_v,
                                       p.preceding_cx), p.track_length, self.geometry, self.polach,
                               consumption_exponents=self._exps)
            res = simulate_field(sc, keep=[], summaries=False, engine="diagonal")
            self.rail = res.rail_final.copy()
            self.applied = res.ledger["applied_kg"]
            self.consumed = res.ledger["consumed_kg"]
            self.carried_off = res.ledger["carried_off_kg"]
            self.axles = p.preceding_axles
            self.m0 = self.applicator.band_mass if self.applied > 0 else 0.0
        self.wheels = [_Wheel(mu=p.mu_clean) for _ in range(self.n_wheels)]

    def get_state(self) -> dict:
        """The whole state as JSON-serialisable values."""
        return {"rail": self.rail.tolist(), "applied": self.applied, "consumed": self.consumed,
                "carried_off": self.carried_off, "axles": self.axles, "m0": self.m0,
                "wheels": [[w.point, w.x, w.m, w.mu, w.m_rail, w.axle] for w in self.wheels],
                "out": self.out.tolist(), "warned": sorted(self._warned)}

    def set_state(self, s: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        self.rail = np.array(s["rail"], dtype=float)
        self.applied, self.consumed = float(s["applied"]), float(s["consumed"])
        self.carried_off, self.axles, self.m0 = float(s["carried_off"]), int(s["axles"]), float(s["m0"])
        self.wheels = [_Wheel(int(a), float(b), float(c), float(d), float(e), int(f))
                       for a, b, c, d, e, f in s["wheels"]]
        self.out = np.array(s["out"], dtype=float)
        self._warned = set(s["warned"])

    # --- ledger -----------------------------------------------------------------------
    @property
    def mass_on_track(self) -> float:
        """Product on the rail plus on the wheels that are on the track. [kg]"""
        on_wheels = [w.m for w in self.wheels if 0 <= w.point < self.n_points]
        return math.fsum(self.rail.tolist() + on_wheels)

    # --- inputs -----------------------------------------------------------------------
    def check_inputs(self, u: np.ndarray) -> list[str]:
        """Problems with this step's inputs (u: rows Q, v, cx, cy, spin, x), empty if none."""
        Q, v, cx, cy, spin, x = u.tolist()
        # fast screen: a nan/inf anywhere (or an overflowing sum of huge finite values,
        # which the exact checks below then clear) makes the sum non-finite
        if (math.isfinite(sum(Q + v + cx + cy + spin + x))
                and min(Q) >= 0.0 and min(v) >= 0.0 and max(map(abs, cx + cy)) <= 1.0
                and all(w.point == _UNPLACED or xk >= w.x for w, xk in zip(self.wheels, x))):
            return []  # the common case, without building messages
        problems = []
        names = [n for n, _, _ in INPUTS]
        for k in range(self.n_wheels):
            for r, name in enumerate(names):
                val = float(u[r, k])
                if not math.isfinite(val):
                    problems.append(f"wheel[{k + 1}].{name} = {val!r} is not a finite number")
            Q, v, cx, cy, x = (float(u[r, k]) for r in (0, 1, 2, 3, 5))
            if Q < 0:
                problems.append(f"wheel[{k + 1}].Q = {Q!r} N is negative (accepted: >= 0)")
            if v < 0:
                problems.append(f"wheel[{k + 1}].v = {v!r} m/s is negative (accepted: >= 0)")
            for name, c in (("cx", cx), ("cy", cy)):
                if abs(c) > 1:
                    problems.append(f"wheel[{k + 1}].{name} = {c!r} is outside the accepted range [-1, 1]")
            w = self.wheels[k]
            if w.point != _UNPLACED and x < w.x:
                problems.append(f"wheel[{k + 1}].x = {x!r} m jumps backwards from {w.x!r} m "
                                "(positions must not decrease)")
        return problems

    def _point_of(self, x: float) -> int:
        if x < 0.0:
            return -1
        if x > self.p.track_length:
            return self.n_points
        return min(int(x // self.dx), self.n_points - 1)

    # --- one communication step --------------------------------------------------------
    def place(self, u: np.ndarray) -> None:
        """Put the wheels at their start positions (end of FMU initialisation).

        A wheel that starts on the track meets its point there (front wheel
        first) without passing the applicator: it is not counted as an axle
        and carries no product.
        """
        order = sorted(range(self.n_wheels), key=lambda k: -float(u[5, k]))
        for k in order:
            w = self.wheels[k]
            w.x = float(u[5, k])
            new = self._point_of(w.x)
            w.point = new
            if 0 <= new < self.n_points:
                self._enter(k, new, u)
        self._forces(u)

    def advance(self, u: np.ndarray) -> None:
        """Move the wheels to this step's positions, run the interactions, compute the outputs.

        ``u`` must have passed :meth:`check_inputs`. The points a wheel enters
        during the step are met in the order of their crossing times (linear
        motion within the step), across all wheels.
        """
        events = []
        for k, w in enumerate(self.wheels):
            x1 = float(u[5, k])
            new = self._point_of(x1)
            if new > w.point:
                x0, span = w.x, x1 - w.x
                for i in range(w.point + 1, min(new, self.n_points - 1) + 1):
                    events.append(((max(i * self.dx, 0.0) - x0) / span, -x1, k, i))
                if new >= self.n_points:
                    events.append(((self.p.track_length - x0) / span, -x1, k, self.n_points))
            w.x = x1
        if events:
            events.sort()
            for _, _, k, i in events:
                self._enter(k, i, u)
        self._forces(u)

    def _enter(self, k: int, i: int, u: np.ndarray) -> None:
        w = self.wheels[k]
        if i >= self.n_points:  # leaves the track, carrying its product off
            self.carried_off += w.m
            w.point, w.m, w.mu, w.m_rail = self.n_points, 0.0, self.p.mu_clean, 0.0
            return
        if i == 0 and w.point == -1:  # passes the applicator: one axle
            self.axles += 1
            a = w.axle = self.axles
            ap = self.applicator
            last = ap.last_pass or a
            if a >= ap.first_pass and a <= last and (a - ap.first_pass) % ap.every == 0:
                self.rail[0] += ap.band_mass
                self.applied += ap.band_mass
                self.m0 = ap.band_mass
        w.point = i
        Q, cx, cy = float(u[0, k]), float(u[2, k]), float(u[3, k])
        if Q <= 0.0:  # wheel lift: no interaction
            w.mu, w.m_rail = self._mu_clean(w), float(self.rail[i])
            return
        q3 = Q ** (1.0 / 3.0)
        p_mean = Q / (math.pi * self._ca * self._cb * q3 * q3)
        self._calibration(p_mean, math.hypot(cx, cy))
        if self._exps is None:
            f_p = float(pressure_factor(p_mean, self.product.kp))
            f_c = float(creepage_factor(cx, cy, self.product.kc))
        else:  # consumption_nonlinearity
            f_p = float(pressure_factor_power(p_mean, self._exps[0]))
            f_c = float(creepage_factor_power(cx, cy, self._exps[1]))
        r, m_w, dm, mu = wheel_rail_interaction(float(self.rail[i]), w.m, i + 1.0, self.m0,
                                                self.product, self._mu_clean(w), f_p, f_c,
                                                check=False)
        self.rail[i] = r
        self.consumed += float(dm)
        w.m, w.mu, w.m_rail = float(m_w), float(mu), float(r)

    def _mu_clean(self, w) -> float:
        """Clean friction this wheel sees (clean_friction_drift: by its axle number)."""
        if self.ext.drift == 0.0:
            return self.p.mu_clean
        return float(clean_friction_drift(self.p.mu_clean, w.axle or self.axles, self.ext.drift,
                                          self.ext.drift_cycles))

    def _calibration(self, p_mean: float, c: float) -> None:
        if len(self._warned) == 2:  # both causes already reported
            return
        for cause, text in calibration_problems(p_mean, c, source="TorCreep FMU"):
            if cause not in self._warned:
                self._warned.add(cause)
                self.messages.append(text + " (warned once)")

    def _forces(self, u: np.ndarray) -> None:
        out, mu_clean = self.out, self.p.mu_clean
        c11, c22, c23 = self._kalker
        Qs, vs, cxs, cys, spins, _ = u.tolist()  # Python floats: fast scalar arithmetic
        n = self.n_points
        drift = self.ext.drift != 0.0
        for k, w in enumerate(self.wheels):
            Q = Qs[k]
            on_track = 0 <= w.point < n
            mu_c, polach = mu_clean, self.polach
            if drift:  # the clean curve at this wheel's clean friction (changes per axle only)
                mu_c = self._mu_clean(w)
                polach = self._drift_polach.get(mu_c)
                if polach is None:
                    if len(self._drift_polach) > 64:
                        self._drift_polach.clear()
                    p0 = self.polach
                    polach = self._drift_polach[mu_c] = replace(p0, mu0=mu_c)
            mu = w.mu if on_track else mu_c
            if Q > 0.0:
                q3 = Q ** (1.0 / 3.0)
                Fx, Fy = polach_creep_force(Q, vs[k], cxs[k], cys[k], spins[k], self._ca * q3,
                                            self._cb * q3, c11, c22, c23, self._G, polach,
                                            check=False)
                Fx, Fy = scale_creep_curve(Fx, mu, mu_c), scale_creep_curve(Fy, mu, mu_c)
                adh = math.hypot(Fx, Fy) / Q
            else:
                Fx = Fy = adh = 0.0
            out[0, k], out[1, k], out[2, k], out[3, k] = Fx, Fy, mu, adh
            out[4, k] = w.m_rail if on_track else 0.0
            out[5, k] = w.m if on_track else 0.0
