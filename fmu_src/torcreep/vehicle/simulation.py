"""The bogie in a curve as a co-simulation unit: state, contact outputs, one step.

Stateful adapter of the pure functions of :mod:`torcreep.vehicle`; the vehicle FMU
(``torcreep_vehicle_slave.py``) and the in-process tests drive it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from torcreep._validation import check_keys, check_range
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError
from torcreep.vehicle.bogie import (
    BogieParameters,
    bogie_creepages,
    bogie_jacobian,
    bogie_loads,
    bogie_rhs,
    forces_linearised,
    linearly_implicit_step,
)
from torcreep.vehicle.profile import EquivalentProfile, conical_profile, contact_semi_axes
from torcreep.vehicle.track import (
    CurveLayout,
    cant_angle,
    cant_deficiency,
    curvature,
    curvature_slope,
)

__all__ = ["CurvingScenario", "BogieSimulation", "WHEELS", "CONTACT_OUTPUTS"]

#: the four wheels as (rail, index on that rail's TorCreep instance, wheelset, side)
WHEELS = (("left", 1, 0, 0), ("left", 2, 1, 0), ("right", 1, 0, 1), ("right", 2, 1, 1))
#: per-wheel outputs, TorCreep's inputs of the same name
CONTACT_OUTPUTS = ("Q", "v", "cx", "cy", "spin", "x", "y", "a", "b")


@dataclass(frozen=True)
class CurvingScenario:
    """A bogie running through a curve at constant speed.

    Attributes
    ----------
    layout : CurveLayout
        The track.
    bogie : BogieParameters
        The vehicle.
    conicity : float
        Equivalent conicity of the conical profile. [-]
    rail_radius : float
        Rail head transverse radius. [m]
    rail_y_gain : float
        Movement of the contact on the rail head per metre of wheelset displacement
        (towards the gauge corner as the wheel moves towards its flange). [-]
    r0 : float
        Nominal rolling radius. [m]
    speed : float
        Constant speed. [m/s]
    start : float
        Position of the bogie centre along the layout at t = 0. [m]
    applicator : float
        Position of the TOR applicator along the layout (TorCreep's x = s - applicator). [m]
    profile_table : dict, optional
        A tabulated equivalent profile instead of the cone: the columns of
        :class:`torcreep.vehicle.profile.EquivalentProfile` (``y``, ``dr``, ``delta``,
        ``rail_y``, ``rail_radius``; [m], [m], [rad], [m], [m]); then ``conicity``,
        ``rail_radius`` (except for TorCreep's own) and ``rail_y_gain`` are not used.
    """

    layout: CurveLayout = field(default_factory=CurveLayout)
    bogie: BogieParameters = field(default_factory=BogieParameters)
    conicity: float = 0.15
    rail_radius: float = DEFAULTS.rail_profile_radius
    rail_y_gain: float = 0.5
    r0: float = DEFAULTS.wheel_radius
    speed: float = 15.0
    start: float = 5.0
    applicator: float = 10.0
    profile_table: dict | None = None

    def __post_init__(self):
        check_range("speed", self.speed, 0.5, 100.0, unit="m/s")
        if self.profile_table is not None:
            check_keys(self.profile_table, ("y", "dr", "delta", "rail_y", "rail_radius"),
                       "scenario", "profile_table")
            self.profile  # validates the table
        check_range("start", self.start, 0.0, unit="m")
        check_range("applicator", self.applicator, 0.0, unit="m")

    @property
    def profile(self) -> EquivalentProfile:
        if self.profile_table is not None:
            cols = {k: tuple(float(v) for v in vals) for k, vals in self.profile_table.items()}
            return EquivalentProfile(r0=self.r0, **cols)
        return conical_profile(self.conicity, self.r0, 0.05, self.rail_radius, 0.0,
                               self.rail_y_gain)

    @property
    def duration(self) -> float:
        """Time for the bogie's trailing wheelset to reach the end of the layout. [s]"""
        return (self.layout.length - self.start - self.bogie.a) / self.speed

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "CurvingScenario":
        d = dict(d)
        check_keys(d, [f.name for f in fields(cls)], "scenario", "top level")
        for name, klass in (("layout", CurveLayout), ("bogie", BogieParameters)):
            if name in d:
                check_keys(d[name], [f.name for f in fields(klass)], "scenario", name)
                d[name] = klass(**d[name])
        return cls(**d)

    @classmethod
    def from_json(cls, text: str) -> "CurvingScenario":
        return cls.from_dict(json.loads(text)) if text.strip() else cls()


class BogieSimulation:
    """The bogie's state and one communication step with TorCreep's forces.

    Parameters
    ----------
    scenario : CurvingScenario
    force_lag : int
        1: the forces received at t_n were computed from the creepages sent at t_n-1
        (TorCreep under Jacobi coupling; the first step's from those at t_0); 0: from the
        present ones.
    implicit : bool
        True: linearly implicit step with the creep stiffness; False: explicit Euler with
        the forces held.
    """

    def __init__(self, scenario: CurvingScenario, force_lag: int = 1, implicit: bool = True):
        self.sc = scenario
        self.p = scenario.bogie
        self.profile = scenario.profile
        self.force_lag, self.implicit = int(force_lag), bool(implicit)
        self.z = np.zeros(12)
        self.t = 0.0
        self.creep, self.geom = self._creepages(self.z, 0.0)
        self.c_sent = self.creep.copy()  # creepages the forces to come are computed from

    # --- track inputs at time t ----------------------------------------------------------
    def positions(self, t):
        """Bogie centre and wheelset positions along the layout at t. [m]"""
        s = self.sc.start + self.sc.speed * t
        return s, tuple(s + ai for ai in self.p.offsets)

    def _track(self, t):
        L = self.sc.layout
        s, si = self.positions(t)
        kappa = tuple(curvature(L, x) for x in si)
        phi = tuple(cant_angle(L, x) for x in si)
        return (kappa, curvature(L, s), curvature_slope(L, s), phi, cant_angle(L, s))

    def loads(self, t):
        kappa, _, _, phi, _ = self._track(t)
        V = self.sc.speed
        return bogie_loads(self.p, [cant_deficiency(V, k, f) for k, f in zip(kappa, phi)])

    def _creepages(self, z, t):
        kappa = self._track(t)[0]
        creep, geom = bogie_creepages(z, self.p, self.profile, self.sc.speed, kappa)
        return np.array(creep, float), geom

    # --- outputs ------------------------------------------------------------------------
    def contact_outputs(self):
        """Per wheel (in :data:`WHEELS` order): dict of :data:`CONTACT_OUTPUTS`."""
        loads = self.loads(self.t)
        _, si = self.positions(self.t)
        out = []
        for _rail, _k, i, side in WHEELS:
            dr, _delta, rail_y, rail_r = self.geom[i][side]
            Q = loads[i][side]
            a, b = contact_semi_axes(Q, self.profile.r0 + dr, rail_r)
            cx, cy, spin = self.creep[i][side]
            out.append({"Q": Q, "v": self.sc.speed, "cx": cx, "cy": cy, "spin": spin,
                        "x": si[i] - self.sc.applicator, "y": rail_y, "a": a, "b": b})
        return out

    def angle_of_attack(self):
        """Yaw of each wheelset relative to the track towards the outer rail. [rad]"""
        sign = 1.0 if self.sc.layout.radius > 0 else -1.0
        return tuple(-sign * self.z[2 * i + 1] for i in range(2))

    # --- one step -----------------------------------------------------------------------
    def rhs(self, z, t, forces):
        kappa, kf, dkf, phi, phif = self._track(t)
        return bogie_rhs(z, self.p, self.profile, self.sc.speed, kappa, kf, dkf, phi, phif,
                         forces, self.loads(t))

    def step(self, h, F, K):
        """Advance by h with the forces F (2, 2, 2) and stiffness K (2, 2, 2, 3) received.

        F and K are TorCreep's outputs at the step's start, per wheelset and side; they
        were computed at the creepages :attr:`c_sent` (``force_lag`` 1) or at the present
        ones (0).
        """
        t1 = self.t + h
        c_ref = self.c_sent if self.force_lag else self.creep
        for name, arr in (("creep force", F), ("creep stiffness", K)):
            bad = ~np.isfinite(np.asarray(arr, float))
            if bad.any():
                i, side = np.argwhere(bad)[0][:2]
                rail, k = next((r, kk) for r, kk, ii, ss in WHEELS if ii == i and ss == side)
                raise TorcreepInputError(f"{name} input of {rail}.wheel[{k}] is not finite; "
                                         "accepted: finite numbers")
        F = np.asarray(F, float).tolist()
        K = np.asarray(K, float).tolist()
        c_ref = np.asarray(c_ref, float).tolist()
        track1 = self._track(t1)
        kappa1 = track1[0]
        loads1 = self.loads(t1)
        V = self.sc.speed

        if self.implicit:
            def fun(z):
                creep, geom = bogie_creepages(z, self.p, self.profile, V, kappa1)
                forces = forces_linearised(creep, F, K, c_ref)
                return bogie_rhs(z, self.p, self.profile, V, track1[0], track1[1], track1[2],
                                 track1[3], track1[4], forces, loads1, geom)
            z1 = linearly_implicit_step(fun, self.z, h, bogie_jacobian(
                self.z.tolist(), self.p, self.profile, V, K, loads1))
        else:
            z1 = self.z + h * bogie_rhs(self.z.tolist(), self.p, self.profile, V, *track1, F,
                                        loads1)
        self.c_sent = self.creep
        self.z, self.t = z1, t1
        self.creep, self.geom = self._creepages(z1, t1)

    def flange_forces(self):
        """Flange force on each wheelset, positive to the left. [N]"""
        from torcreep.vehicle.profile import flange_force

        return tuple(flange_force(self.z[2 * i], self.p.clearance, self.p.k_flange)
                     for i in range(2))

    @staticmethod
    def received(values, names, prefix):
        """F (2, 2, 2) and K (2, 2, 2, 3) from per-wheel values keyed ``prefix(rail, k).name``.

        ``names`` are ``Fx, Fy, dFx_dcx, dFx_dcy, dFx_dspin, dFy_dcx, dFy_dcy, dFy_dspin``.
        """
        F = np.zeros((2, 2, 2))
        K = np.zeros((2, 2, 2, 3))
        for rail, k, i, side in WHEELS:
            v = [values[f"{prefix(rail, k)}.{n}"] for n in names]
            F[i, side] = v[0:2]
            K[i, side, 0] = v[2:5]
            K[i, side, 1] = v[5:8]
        return F, K
