"""Candidate extensions of the diagnosis and the typed knobs that switch them on.

A predictor (one per data kind: :class:`~torcreep.diagnosis.diagnose.RepeatedContactPredictor`
for rigs, :class:`~torcreep.diagnosis.field.FieldPredictor` for surveys) takes a
:class:`Knobs`: every extension's parameters, ``None`` where it is off. Knobs
given as a mapping are checked by name, so a misspelt knob is an error, never
silently the baseline.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from torcreep.errors import TorcreepInputError

__all__ = ["CandidateSpec", "Knobs", "knobs_from_fits", "measured_from_true",
           "named_candidates", "covariate_candidates", "level_candidates", "covariate_term",
           "column_spread", "position_candidates", "PositionCandidate", "register_position_candidate",
           "unregister_position_candidate", "registered_position_candidates", "EDGE_TRANSFER",
           "LATERAL_WANDER", "CANDIDATES"]


@dataclass(frozen=True)
class CandidateSpec:
    """A candidate extension: parameters with near and far starts and bounds."""

    name: str
    params: tuple
    near: tuple
    far: tuple
    lower: tuple
    upper: tuple
    description: str
    covariate: str = ""
    form: str = ""
    knots: tuple = ()  # B-spline knots of the smooth fallback
    reference: float | None = None  # covariates: the column's reference value z0
    spread: float = 1.0  # covariates: the column's 5-95 % range, which scales the bounds


@dataclass(frozen=True)
class Knobs:
    """The extension knobs of a prediction; the defaults are the report's model.

    Attributes
    ----------
    mass_scale : float
        Mass in the contact = mass_scale x weighed mass (applied_mass_scale). [-]
    wander : float
        Share of each pass that meets the product band (lateral_wander). [-]
    exp_pressure, exp_creepage : float or None
        Power-law consumption factors (consumption_nonlinearity); None: Eq. 5, 6. [-]
    drift, drift_cycles : float or None
        Clean-friction drift and its cycles (clean_friction_drift); None: off. [-], [-]
    polach_A, polach_B : float or None
        Polach's falling-friction parameters (falling_friction); None: the meta file's. [-], [s/m]
    gain, offset : float or None
        measured = gain x true + offset (measurement_gain); None: off. [-]
    cov_mu_clean, cov_consumption : tuple of (column, beta) or (column, beta, z0, level)
        Covariate effects on mu_clean, x (1 + level + beta (z - z0)), and on
        consumption, x exp(level + beta (z - z0)) (:func:`covariate_term`);
        the short form has z0 = the column's mean and level = 0. [-], [1/unit of z]
    smooth : tuple of (column, knots, coefficients)
        The B-spline fallback on the measured adhesion.
    position : tuple of (name, values)
        Field surveys: position-dependent candidates (:func:`register_position_candidate`),
        each its registered name and its parameter values in the spec's order.
    """

    mass_scale: float = 1.0
    wander: float = 1.0
    exp_pressure: float | None = None
    exp_creepage: float | None = None
    drift: float | None = None
    drift_cycles: float | None = None
    polach_A: float | None = None
    polach_B: float | None = None
    gain: float | None = None
    offset: float | None = None
    cov_mu_clean: tuple = ()
    cov_consumption: tuple = ()
    smooth: tuple = ()
    position: tuple = ()

    @classmethod
    def of(cls, knobs: Knobs | Mapping | None) -> Knobs:
        """Knobs from a Knobs, a mapping of knob names (checked) or None (the baseline)."""
        if knobs is None:
            return cls()
        if isinstance(knobs, cls):
            return knobs
        names = [f.name for f in dataclasses.fields(cls)]
        for key in knobs:
            if key not in names:
                near = difflib.get_close_matches(str(key), names, n=1)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise TorcreepInputError(f"knob {key!r} is not one of {', '.join(names)}{hint}")
        values = {k: (tuple(tuple(x) for x in v) if k in ("cov_mu_clean", "cov_consumption")
                      else tuple(v) if k == "smooth"
                      else tuple((str(e[0]), tuple(float(x) for x in e[1])) for e in v)
                      if k == "position" else v) for k, v in knobs.items()}
        if (values.get("exp_pressure") is None) != (values.get("exp_creepage") is None):
            raise TorcreepInputError("knobs exp_pressure and exp_creepage go together: give both or neither")
        if (values.get("drift") is None) != (values.get("drift_cycles") is None):
            raise TorcreepInputError("knobs drift and drift_cycles go together: give both or neither")
        return cls(**values)

    def merged(self, **changes) -> Knobs:
        """A copy with ``changes`` (names checked like :meth:`of`)."""
        return Knobs.of({**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)},
                         **changes})

    def polach(self, base):
        """``base`` (PolachParameters) with this prediction's falling-friction A and B."""
        if self.polach_A is None and self.polach_B is None:
            return base  # the meta file's, as it is (no copy to check)
        return dataclasses.replace(base, A=base.A if self.polach_A is None else self.polach_A,
                                   B=base.B if self.polach_B is None else self.polach_B)

    @property
    def consumption_exponents(self) -> tuple | None:
        """(exp_pressure, exp_creepage), or None for Eq. 5 and 6."""
        return None if self.exp_pressure is None else (self.exp_pressure, self.exp_creepage)


def covariate_term(entry, columns: dict):
    """The exponent or relative change of one covariate knob at every row or pass.

    Parameters
    ----------
    entry : tuple
        ``(column, beta)`` (reference: the column's mean, no level) or
        ``(column, beta, z0, level)``; ``column`` may be empty for a level alone.
    columns : dict of ndarray
        The covariate columns (per row or per pass).

    Returns
    -------
    float or ndarray
        level + beta (z - z0). [-]
    """
    col, beta = entry[0], float(entry[1])
    level = float(entry[3]) if len(entry) > 3 else 0.0
    if not col or beta == 0.0:
        return level
    z = columns[col]
    z0 = z.mean() if len(entry) < 3 or entry[2] is None else float(entry[2])
    return level + beta * (z - z0)


def knobs_from_fits(specs_values) -> Knobs:
    """Merge (spec, values) pairs of fitted candidates into one :class:`Knobs`."""
    k: dict = {}
    for spec, values in specs_values:
        vals = dict(zip(spec.params, values))
        if spec.form in ("mu_clean", "consumption"):
            key = "cov_mu_clean" if spec.form == "mu_clean" else "cov_consumption"
            if spec.reference is None and "level" not in vals:  # the short form
                entry = (spec.covariate, vals["beta"])
            else:
                entry = (spec.covariate, vals.get("beta", 0.0), spec.reference,
                         vals.get("level", 0.0))
            k[key] = k.get(key, ()) + (entry,)
        elif spec.form == "position":
            k["position"] = k.get("position", ()) + ((spec.name, tuple(float(v) for v in
                                                                       values)),)
        elif spec.covariate and spec.form == "smooth":
            k["smooth"] = k.get("smooth", ()) + ((spec.covariate, np.array(spec.knots),
                                                  np.array(values)),)
        else:
            k.update(vals)
    return Knobs.of(k)


def measured_from_true(y, knobs: Knobs, cov_rows: dict):
    """What the instrument reads: measurement_gain and the smooth fallback, on top of the model."""
    if knobs.gain is not None:
        y = knobs.gain * y + (knobs.offset or 0.0)
    if knobs.smooth:
        from scipy.interpolate import BSpline

        for col, knots, coef in knobs.smooth:
            z = np.clip(cov_rows[col], knots[0], knots[-1])
            y = y + BSpline(knots, coef, 3, extrapolate=False)(z)
    return y


def named_candidates() -> list[CandidateSpec]:
    """The named candidate extensions of every data kind."""
    return [
        CandidateSpec("clean_friction_drift", ("drift", "drift_cycles"), (0.02, 2000.0),
                      (0.2, 50000.0), (-0.3, 10.0), (0.5, 1e7),
                      "mu_clean + drift (1 - exp(-N / drift_cycles)): wear debris"),
        CandidateSpec("measurement_gain", ("gain", "offset"), (1.05, 0.0), (1.6, 0.1),
                      (0.3, -0.3), (3.0, 0.3), "measured = gain x true + offset"),
        CandidateSpec("applied_mass_scale", ("mass_scale",), (1.5,), (0.1,), (0.01,), (100.0,),
                      "mass in the contact = mass_scale x weighed mass"),
        CandidateSpec("falling_friction", ("polach_A", "polach_B"), (0.8, 0.5), (0.3, 3.0),
                      (0.05, 0.0), (1.0, 50.0), "Polach: mu(w) = mu0 [(1-A) exp(-B w) + A]"),
        CandidateSpec("consumption_nonlinearity", ("exp_pressure", "exp_creepage"), (1.5, 0.8),
                      (4.0, 0.1), (0.0, 0.0), (8.0, 4.0),
                      "f_p = (p_m / 1178 MPa)^exp_pressure, f_c = (c / 0.01)^exp_creepage"),
    ]


def column_spread(z) -> float:
    """The 5-95 % range of a column (its full range if that is zero; 0 if constant)."""
    z = np.asarray(z, dtype=float)
    z = z[np.isfinite(z)]
    if z.size == 0:
        return 0.0
    lo, hi = np.quantile(z, [0.05, 0.95])
    return float(hi - lo) if hi > lo else float(z.max() - z.min())


#: Largest relative change of mu_clean a covariate may make across its 5-95 % range,
#: and largest exponent of its factor on consumption across that range. [-]
COVARIATE_MU_SPAN = 1.0
COVARIATE_CONSUMPTION_SPAN = 4.0


def covariate_candidates(columns, data: dict | None = None,
                         forms=("mu_clean", "consumption")) -> list[CandidateSpec]:
    """A covariate effect on mu_clean and one on consumption for each column.

    Parameters
    ----------
    columns : iterable of str
        Covariate names.
    data : dict of ndarray, optional
        The columns' values. Given: each effect has its own free reference
        level (``level``, the change at z0 = the column's median) and a slope
        ``beta`` bounded by the column's spread (at most
        :data:`COVARIATE_MU_SPAN` relative change of mu_clean, or a factor
        exp(:data:`COVARIATE_CONSUMPTION_SPAN`) on consumption, across its
        5-95 % range). Not given: the old form, slope only, centred on the
        mean, bounds +-10 in the column's units.
    forms : iterable of str
        ``mu_clean`` and/or ``consumption``.
    """
    if data is not None:
        return _scaled_covariates(columns, data, forms)
    out = []
    for col in columns:
        out.append(CandidateSpec(f"covariate:{col}", ("beta",), (0.0,), (0.0,), (-10.0,),
                                 (10.0,), f"mu_clean (1 + beta (z - mean z)), z = {col}",
                                 covariate=col, form="mu_clean"))
        out.append(CandidateSpec(f"covariate:{col}", ("beta",), (0.0,), (0.0,), (-10.0,),
                                 (10.0,), f"consumption x exp(beta (z - mean z)), z = {col}",
                                 covariate=col, form="consumption"))
    return [c for c in out if c.form in forms]


def _scaled_covariates(columns, data, forms):
    out = []
    for col in columns:
        z = np.asarray(data[col], dtype=float)
        spread = column_spread(z)
        if not spread > 0:
            continue  # a constant column cannot explain anything
        z0 = float(np.median(z[np.isfinite(z)]))
        b_mu = COVARIATE_MU_SPAN / spread
        b_c = COVARIATE_CONSUMPTION_SPAN / spread
        if "mu_clean" in forms:
            out.append(CandidateSpec(
                f"covariate:{col}", ("level", "beta"), (0.0, 0.1 * b_mu), (0.05, -0.3 * b_mu),
                (-0.5, -b_mu), (0.5, b_mu),
                f"mu_clean (1 + level + beta (z - {z0:.4g})), z = {col}",
                covariate=col, form="mu_clean", reference=z0, spread=spread))
        if "consumption" in forms:
            out.append(CandidateSpec(
                f"covariate:{col}", ("level", "beta"), (0.0, 0.2 * b_c), (0.5, -0.5 * b_c),
                (-3.0, -b_c), (3.0, b_c),
                f"consumption x exp(level + beta (z - {z0:.4g})), z = {col}",
                covariate=col, form="consumption", reference=z0, spread=spread))
    return out


def level_candidates(forms=("mu_clean", "consumption")) -> list[CandidateSpec]:
    """A level alone on mu_clean or consumption: the reference a covariate's slope must beat.

    Not a cause in itself: a covariate is accepted only where its slope pays
    its way against the same form's level alone (a free level would otherwise
    let any column stand in for a constant change).
    """
    out = []
    if "mu_clean" in forms:
        out.append(CandidateSpec("level:mu_clean", ("level",), (0.02,), (-0.1,), (-0.5,), (0.5,),
                                 "mu_clean (1 + level): no covariate", form="mu_clean",
                                 reference=0.0))
    if "consumption" in forms:
        out.append(CandidateSpec("level:consumption", ("level",), (0.3,), (-1.0,), (-3.0,),
                                 (3.0,), "consumption x exp(level): no covariate",
                                 form="consumption", reference=0.0))
    return out


@dataclass(frozen=True)
class PositionCandidate:
    """A position-dependent candidate of field-survey diagnosis (:func:`register_position_candidate`).

    Attributes
    ----------
    spec : CandidateSpec
        Name, parameters, starts and bounds (its ``form`` is ``"position"``).
    friction : callable
        ``friction(pred, values, mu, knobs) -> ndarray``: the friction
        coefficient at every survey row with the candidate on. ``pred`` is the
        :class:`~torcreep.diagnosis.field.FieldPredictor` (``pred.row_x`` [m],
        ``pred.row_pass`` (0-based), ``pred.lanes``, ``pred.lane_friction(knobs,
        edge_share=...)``, ``pred.exp``), ``values`` a dict of the candidate's
        parameters, ``mu`` the friction at every row from the product model
        before this candidate (``knobs``' mass extensions included). [-]
    applies : callable or None
        ``applies(exp) -> bool``: whether the survey can tell the candidate
        (None: always).
    needs : str
        What the survey lacks when ``applies`` is False (said in the report's notes).
    """

    spec: CandidateSpec
    friction: Callable
    applies: Callable | None = None
    needs: str = ""


_POSITION: dict = {}


def register_position_candidate(spec: CandidateSpec, friction: Callable,
                                applies: Callable | None = None, needs: str = "") -> None:
    """Register a position-dependent candidate of field-survey diagnosis.

    The diagnosis fits it like every other candidate (same starts, ΔBIC,
    held-out, share, effect, at-bound, spoiled-window and adequacy rules,
    docs/measured.md); the predictor calls ``friction`` after the product
    simulation and before the friction-level extensions (clean-friction
    drift and covariates rescale its result by Eq. 8, then Eq. 2 gives the
    adhesion). The clean reference of the reach metric leaves it out.

    Parameters
    ----------
    spec : CandidateSpec
        The candidate (its ``form`` is set to ``"position"``); a name already
        registered is replaced.
    friction : callable
        See :class:`PositionCandidate`.
    applies : callable, optional
        ``applies(exp) -> bool``; default: every survey.
    needs : str
        What a survey must give for it (report note when it does not).
    """
    spec = dataclasses.replace(spec, form="position")
    if not (len(spec.params) == len(spec.near) == len(spec.far) == len(spec.lower)
            == len(spec.upper)):
        raise TorcreepInputError(f"position candidate {spec.name!r}: params, near, far, lower and upper "
                                 "must have one value per parameter")
    _POSITION[spec.name] = PositionCandidate(spec, friction, applies, needs)


def unregister_position_candidate(name: str) -> None:
    """Remove a registered position candidate (the built-in ``edge_transfer`` too)."""
    if name not in _POSITION:
        raise TorcreepInputError(f"position candidate {name!r} is not registered; registered: "
                                 f"{', '.join(_POSITION) or 'none'}")
    del _POSITION[name]


def registered_position_candidates() -> dict:
    """Name -> :class:`PositionCandidate` of every registered position candidate."""
    return dict(_POSITION)


def position_candidates(exp, notes: list | None = None) -> list[CandidateSpec]:
    """Field surveys: the registered candidates that depend on position along the track.

    Built in: ``edge_transfer`` (:data:`EDGE_TRANSFER`), tried where the
    survey names a lateral layout (``layout`` or ``[track]`` in its meta
    file). Others are added by :func:`register_position_candidate`.
    ``notes`` collects why a registered candidate is not tried.
    """
    out = []
    for c in _POSITION.values():
        if c.applies is None or c.applies(exp):
            out.append(c.spec)
        elif notes is not None:
            notes.append(f"{c.spec.name} not tried: {c.needs or 'the survey cannot tell it'}")
    return out


def _has_layout(exp) -> bool:
    m = exp.meta
    return bool(m.get("layout")) or m.get("track") is not None or m.get("lanes") is not None


def _edge_transfer_friction(pred, values, mu, knobs):
    # the lane simulation of the survey's layout with the fitted edge share (mu, from the
    # same simulation at the layout's own edge share, is replaced)
    return pred.lane_friction(knobs, edge_share=values["edge_share"])


#: Field surveys with a lateral layout: product squeezed to the band's edges (issue 10).
EDGE_TRANSFER = CandidateSpec(
    "edge_transfer", ("edge_share",), (0.03,), (0.2,), (1e-6,), (0.5,),
    "the share edge_share of the product entering each covered lane is squeezed to the "
    "running band's edges, rides on the wheel and is picked up where the band moves "
    "laterally (the survey's layout: curves, sway, wander; torcreep.sim.lateral)",
    form="position")

register_position_candidate(
    EDGE_TRANSFER, _edge_transfer_friction, _has_layout,
    "the survey names no lateral layout (meta key 'layout' = a layout TOML file, or "
    "[track] segments in the meta file): edge transfer shows only where the band moves")


#: Field surveys only: the share of each pass that meets the product band.
LATERAL_WANDER = CandidateSpec(
    "lateral_wander", ("wander",), (0.7,), (0.15,), (0.01,), (1.0,),
    "only the share 'wander' of each pass meets the product band: pick-up at the applicator "
    "and transfer between wheel and rail scale by it (Table 8's 0.5 becomes 0.5 x wander)")

CANDIDATES = [c.name for c in named_candidates()] + ["lateral_wander", "edge_transfer",
                                                    "covariate:<column>"]
