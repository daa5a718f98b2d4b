"""Field simulation: friction along the track behind a wayside applicator (report 4.4).

The track is discretised at the wheel circumference (R12); every wheel pass
interacts with every track point in turn (R11). Interaction (pass j, point i)
needs the rail mass left by pass j-1 at point i and the wheel mass left by
pass j at point i-1, so all interactions on one anti-diagonal j + i = d are
independent: :func:`simulate_field` evaluates one anti-diagonal per numpy call
of :func:`torcreep.physics.tor.wheel_rail_interaction`. :func:`simulate_field_reference`
is the plain double loop over the same function, kept for the tests.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from torcreep._kernels import available as numba_installed
from torcreep._memo import ContentMemo, content_key
from torcreep._validation import check_choice, check_range
from torcreep.defaults import NOMINAL
from torcreep.errors import TorcreepInputError
from torcreep.physics.contact import mean_contact_pressure
from torcreep.physics.creep import WheelRailGeometry, adhesion_coefficient, tor_creep_force_vec
from torcreep.physics.polach import POLACH_REPORT, PolachParameters
from torcreep.physics.tor import (
    ConsumptionLaw,
    check_calibration_range,
    clean_friction_drift,
    rescale_friction,
    wheel_rail_interaction,
)
from torcreep.products.catalogue import Product

__all__ = ["Applicator", "Traffic", "FieldScenario", "FieldResult", "simulate_field",
           "simulate_field_reference", "application_passes"]

#: Engines of :func:`simulate_field` ("auto": "compiled" where numba is installed).
ENGINES = ("auto", "compiled", "diagonal")


@dataclass(frozen=True)
class Applicator:
    """A wayside applicator and its pattern (R13).

    Attributes
    ----------
    dose : float
        Mass dispensed per activation. [kg]
    every : int
        Apply before every n-th axle (pass), counting from ``first_pass``. [-]
    first_pass : int
        First pass (1-based) that receives an application. [-]
    last_pass : int
        Last pass that may receive an application; 0 for no limit. [-]
    pickup_efficiency : float
        Share of the dose that lands in the running band, in (0, 1]. [-]
    """

    dose: float
    every: int = 1
    first_pass: int = 1
    last_pass: int = 0
    pickup_efficiency: float = 1.0

    def __post_init__(self):
        check_range("dose", self.dose, 0.0, lo_open=True, unit="kg")
        _check_int("every", self.every, 1)
        _check_int("first_pass", self.first_pass, 1)
        _check_int("last_pass", self.last_pass, 0)
        check_range("pickup_efficiency", self.pickup_efficiency, 0.0, 1.0, lo_open=True)

    def fires_before(self, axle):
        """True where an application precedes pass (axle) number ``axle`` (R13).

        Every ``every``-th pass from ``first_pass`` up to ``last_pass`` (0: no limit);
        ``axle`` is a 1-based pass number or an array of them.
        """
        last = np.inf if not self.last_pass else self.last_pass
        return (axle >= self.first_pass) & (axle <= last) & ((axle - self.first_pass) % self.every == 0)

    @property
    def band_mass(self) -> float:
        """Mass that one activation puts into the running band, dose x efficiency. [kg]"""
        return self.dose * self.pickup_efficiency


def _check_int(name, value, lo):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise TorcreepInputError(f"{name} = {value!r} is outside the accepted range: whole number >= {lo}")


def application_passes(applicator: Applicator, n_passes: int) -> np.ndarray:
    """Boolean mask over passes 1..n_passes: True where an application precedes the pass (R13).

    Parameters
    ----------
    applicator : Applicator
        Pattern: every n-th pass from ``first_pass`` up to ``last_pass`` (0: no limit).
    n_passes : int
        Number of passes. [-]

    Returns
    -------
    ndarray of bool, shape (n_passes,)
        Element j-1 is True where pass j follows an application.
    """
    return applicator.fires_before(np.arange(1, n_passes + 1))


@dataclass(frozen=True)
class Traffic:
    """The wheel passes: each a constant or one value per pass.

    Attributes
    ----------
    n_passes : int
        Number of wheel passes. [-]
    Q : float or array_like
        Vertical wheel load. [N]
    v : float or array_like
        Speed. [m/s]
    cx : float or array_like
        Longitudinal creepage. [-]
    cy : float or array_like
        Lateral creepage. [-]
    spin : float or array_like
        Spin creepage. [1/m]
    """

    n_passes: int
    Q: object = NOMINAL.wheel_load
    v: object = NOMINAL.speed
    cx: object = NOMINAL.creepage
    cy: object = 0.0
    spin: object = 0.0

    def __post_init__(self):
        _check_int("passes", self.n_passes, 1)
        for name, lo, hi, unit in (("Q", 0.0, None, "N"), ("v", 0.0, None, "m/s"),
                                   ("cx", -1.0, 1.0, ""), ("cy", -1.0, 1.0, ""),
                                   ("spin", None, None, "1/m")):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim > 1 or (value.ndim == 1 and value.size != self.n_passes):
                raise TorcreepInputError(
                    f"{name} has {value.size} values; accepted: one value or one per pass "
                    f"({self.n_passes})")
            check_range(name, value, lo, hi, unit=unit)

    def per_pass(self, name: str) -> np.ndarray:
        """A traffic quantity as a 0-d (constant) or 1-d (per pass) array."""
        return np.asarray(getattr(self, name), dtype=float)


@dataclass(frozen=True)
class FieldScenario:
    """Everything a field simulation needs.

    Attributes
    ----------
    product : Product
        TOR product (catalogue entry).
    applicator : Applicator
        Dose, pattern and pick-up efficiency.
    traffic : Traffic
        Wheel passes.
    track_length : float
        Length of track simulated behind the applicator. [m]
    geometry : WheelRailGeometry
        Wheel and rail geometry and material (sets dx = 2 pi R, R12).
    polach : PolachParameters
        Clean creep curve; ``polach.mu0`` is mu_clean.
    applied : array_like, optional
        Mass dispensed before each pass [kg] (measured data), instead of the
        applicator's pattern; the pick-up efficiency still applies.
    consumption_exponents : (float, float), optional
        ``consumption_nonlinearity``: f_p = (p_m/1178 MPa)^a_p and
        f_c = (c/0.01)^a_c instead of Eq. 5 and 6.
    consumption_multiplier : float or array_like, optional
        Factor on each pass's consumption (a covariate's effect).
    consumption_along : array_like, optional
        Factor on consumption at every pass and track point, shape (n_passes,
        n_points) (a covariate that varies along the track, such as curvature:
        the diagnosis of a field survey, issue 20). Run by the ``diagonal``
        engine and :func:`simulate_field_reference` only (``auto`` picks
        ``diagonal``). [-]
    mu_clean_drift : (float, float), optional
        ``clean_friction_drift`` (drift, drift_cycles): pass j sees mu_clean +
        drift (1 - exp(-j / drift_cycles)).
    """

    product: Product
    applicator: Applicator
    traffic: Traffic
    track_length: float = 300.0
    geometry: WheelRailGeometry = field(default_factory=WheelRailGeometry)
    polach: PolachParameters = POLACH_REPORT
    applied: object = None
    consumption_exponents: object = None
    consumption_multiplier: object = None
    mu_clean_drift: object = None
    consumption_along: object = None

    def __post_init__(self):
        if self.applied is not None:
            a = np.asarray(self.applied, dtype=float)
            if a.shape != (self.traffic.n_passes,):
                raise TorcreepInputError(f"applied has {a.size} values; accepted: one per pass "
                                         f"({self.traffic.n_passes})")
            check_range("applied", a, 0.0, unit="kg")
        dx = self.geometry.dx
        check_range("track_length", self.track_length, dx, unit="m (one wheel circumference "
                    f"2*pi*{self.geometry.wheel_radius:g} m or more)")
        check_range("mu_clean", self.polach.mu0, self.product.mu_TOR, 2.0, lo_open=True)
        if self.consumption_along is not None:
            c = np.asarray(self.consumption_along, dtype=float)
            if c.shape != (self.traffic.n_passes, self.n_points):
                raise TorcreepInputError(f"consumption_along has shape {c.shape}; accepted: one value "
                                         f"per pass and track point ({self.traffic.n_passes}, "
                                         f"{self.n_points})")
            check_range("consumption_along", c, 0.0)

    @property
    def consumption_law(self) -> ConsumptionLaw:
        """Eq. 5 and 6, or the power law of ``consumption_exponents``."""
        return ConsumptionLaw.of(self.product, self.consumption_exponents)

    @property
    def n_points(self) -> int:
        """Track points x_i = i dx, i = 0 .. n-1, with x_{n-1} <= track_length (R12, R21)."""
        return int(math.floor(self.track_length / self.geometry.dx * (1 + 1e-12))) + 1

    @property
    def x(self) -> np.ndarray:
        """Track point positions from the applicator. [m]"""
        return np.arange(self.n_points) * self.geometry.dx


@dataclass
class FieldResult:
    """Result of a field simulation.

    Attributes
    ----------
    x : ndarray, shape (n_points,)
        Track point positions. [m]
    kept_passes : list of int
        1-based pass numbers whose profiles were kept.
    mu, adhesion, m_rail, m_wheel : ndarray, shape (len(kept_passes), n_points)
        Per kept pass and point: the interaction's friction coefficient [-],
        adhesion T/N at the pass's creepage [-], rail mass after the pass
        [kg] and wheel mass leaving the point [kg].
    rail_final : ndarray, shape (n_points,)
        Rail mass after the last pass. [kg]
    summary : dict of ndarray, shape (n_passes,), or None
        Per pass: ``mu_mean``, ``mu_min``, ``mu_end`` (last point), ``consumed_kg``,
        ``carried_off_kg``, ``applied_kg``.
    ledger : dict
        ``applied_kg`` (into the running band), ``dispensed_kg`` (dose x
        activations), ``on_rail_kg``, ``on_wheels_kg``, ``consumed_kg``,
        ``carried_off_kg``, ``closure_rel`` (R15).
    """

    x: np.ndarray
    kept_passes: list
    mu: np.ndarray
    adhesion: np.ndarray
    m_rail: np.ndarray
    m_wheel: np.ndarray
    rail_final: np.ndarray
    summary: dict | None
    ledger: dict


class PassTable(NamedTuple):
    """Per-pass constants of a field simulation (one value per pass, arrays of n_passes).

    Attributes
    ----------
    apply : ndarray of bool
        The applicator fires before this pass.
    band : ndarray
        Mass into the running band before the pass (dose x pick-up efficiency, R13). [kg]
    dispensed : ndarray
        Mass the applicator dispensed before the pass. [kg]
    m0 : ndarray
        The most recent application's band mass, m_0 of Eq. 3 (R7); 0 before the first. [kg]
    f_p, f_c : ndarray
        Pressure and creepage factors of consumption (Eq. 5, 6 or the power law). [-]
    adh_clean : ndarray
        Adhesion of the clean Polach curve at the pass's load, speed and creepages. [-]
    loaded : ndarray of bool
        The wheel has load (a lifted wheel does not interact).
    f_c_along : ndarray or None
        ``FieldScenario.consumption_along``: a factor on f_c at every (pass, point). [-]
    """

    apply: np.ndarray
    band: np.ndarray
    dispensed: np.ndarray
    m0: np.ndarray
    f_p: np.ndarray
    f_c: np.ndarray
    adh_clean: np.ndarray
    loaded: np.ndarray
    f_c_along: np.ndarray | None = None


def prepare_passes(sc: FieldScenario, polach_engine: str = "auto") -> PassTable:
    """Per-pass constants of a field run: m0, f_p, f_c, clean adhesion; applications.

    Parameters
    ----------
    sc : FieldScenario
        The scenario (traffic, geometry, applicator, consumption law).
    polach_engine : str
        Engine of the clean-friction Polach call (``"auto"`` or ``"numpy"``).

    Notes
    -----
    The pass table every field engine and the batched study (``torcreep.studies``)
    start from: mean pressure p_m = Q/(pi a b) (R9), Eq. 5-6 factors, R7/R13 band.
    """
    tr, geom = sc.traffic, sc.geometry
    Q, v, cx, cy, spin = (tr.per_pass(k) for k in ("Q", "v", "cx", "cy", "spin"))
    a, b = geom.semi_axes(Q)
    with np.errstate(divide="ignore", invalid="ignore"):
        p_mean = np.where(Q > 0, mean_contact_pressure(Q, a, np.where(Q > 0, b, 1.0)), 0.0)
    check_calibration_range(p_mean, np.hypot(cx, cy), source="field")
    f_p, f_c = sc.consumption_law.factors(p_mean, cx, cy)
    if sc.consumption_multiplier is not None:
        f_c = f_c * np.asarray(sc.consumption_multiplier, dtype=float)
    adh_clean = _clean_adhesion(sc, sc.polach.mu0, engine=polach_engine)
    eta = sc.applicator.pickup_efficiency
    if sc.applied is not None:
        dispensed = np.asarray(sc.applied, dtype=float)
        apply = dispensed > 0.0
    else:
        apply = application_passes(sc.applicator, tr.n_passes)
        dispensed = np.where(apply, sc.applicator.dose, 0.0)
    band = dispensed * eta  # mass into the running band before each pass (R13)
    # m0 of each pass: the most recent application's band mass (R7); 0 before the first
    last_app = np.maximum.accumulate(np.where(apply, np.arange(tr.n_passes), -1))
    m0 = np.where(last_app >= 0, band[np.maximum(last_app, 0)], 0.0)
    # A wheel with no load does not interact (FMU behaviour): factors are irrelevant
    # then, but the interaction must not move or consume mass.
    loaded = np.broadcast_to(Q > 0, (tr.n_passes,))
    return PassTable(apply=apply, band=band, dispensed=dispensed, m0=m0,
                f_p=np.broadcast_to(f_p, (tr.n_passes,)),
                f_c=np.broadcast_to(f_c, (tr.n_passes,)),
                adh_clean=np.broadcast_to(adh_clean, (tr.n_passes,)), loaded=loaded,
                f_c_along=None if sc.consumption_along is None else
                np.asarray(sc.consumption_along, dtype=float))


#: the clean adhesion of the last few traffics (a study's scenarios share theirs)
_CLEAN_ADHESION = ContentMemo(maxsize=8)


def _clean_adhesion(sc: FieldScenario, mu_clean, passes=None, engine: str = "auto"):
    """Adhesion of the clean Polach curve at each pass's load, speed and creepages.

    Remembered by content (torcreep._memo) for the last few traffics: the scenarios
    of a study that share traffic, geometry and clean friction compute it once.
    """
    tr, geom = sc.traffic, sc.geometry
    Q, v, cx, cy, spin = (tr.per_pass(k) for k in ("Q", "v", "cx", "cy", "spin"))
    key = content_key(Q, v, cx, cy, spin, passes, geom, sc.polach, mu_clean, engine)
    return _CLEAN_ADHESION.get(key, lambda: _clean_adhesion_of(sc, mu_clean, passes, engine))


def _clean_adhesion_of(sc: FieldScenario, mu_clean, passes, engine: str):
    tr, geom = sc.traffic, sc.geometry
    Q, v, cx, cy, spin = (tr.per_pass(k) for k in ("Q", "v", "cx", "cy", "spin"))
    if passes is not None:
        Q, v, cx, cy, spin = (np.broadcast_to(x, (tr.n_passes,))[passes] for x in (Q, v, cx, cy, spin))
    a, b = geom.semi_axes(Q)
    a, b = np.where(Q > 0, a, 1.0), np.where(Q > 0, b, 1.0)
    polach = dataclasses.replace(sc.polach, mu0=mu_clean)
    Fx, Fy = tor_creep_force_vec(Q, v, cx, cy, spin, mu_clean, a, b, geom.E, geom.nu, polach,
                                 engine=engine)
    return adhesion_coefficient(Fx, Fy, Q)


def _apply_drift(sc: FieldScenario, pre, kept, out, summary) -> None:
    """clean_friction_drift on the results: the masses do not depend on friction (Eq. 8 linear).

    Used by every field engine, one-lane and lane (:mod:`torcreep.sim.lateral`):
    rescales ``out["mu"]`` (shape (len(kept), n_points)), ``out["adhesion"]``
    where present, and the summaries' ``mu_mean``, ``mu_min``, ``mu_end``
    where present. With lanes the contact friction is the load-weighted mean
    of the lanes' Eq. 8 frictions (shares summing to 1), so the same affine
    rescaling holds for it.
    """
    drift, cycles = sc.mu_clean_drift
    mu0, mu_tor = sc.polach.mu0, sc.product.mu_TOR
    P = sc.traffic.n_passes
    mu_c = clean_friction_drift(mu0, np.arange(1, P + 1), drift, cycles)
    rows = np.array(kept, dtype=np.int64) - 1
    if rows.size:
        out["mu"] = rescale_friction(out["mu"], mu0, mu_c[rows, None], mu_tor)
        if "adhesion" in out:
            out["adhesion"] = (_clean_adhesion(sc, mu_c[rows], rows)[:, None] * out["mu"]
                               / mu_c[rows, None])
    if summary is not None:
        for key in ("mu_mean", "mu_min", "mu_end"):
            if key in summary:
                summary[key] = rescale_friction(summary[key], mu0, mu_c, mu_tor)


def _keep_list(keep, n_passes):
    if keep is None:
        return [n_passes]
    if isinstance(keep, str) and keep == "all":
        return list(range(1, n_passes + 1))
    kept = sorted(set(int(k) for k in keep))
    for k in kept:
        if not 1 <= k <= n_passes:
            raise TorcreepInputError(f"keep = {k} is outside the accepted range [1, {n_passes}] (passes)")
    return kept


def mass_ledger(applied, dispensed, rail, on_wheels, consumed, carried):
    """Where the product went, and how well the books close (all masses [kg]).

    ``applied`` is the mass picked up onto the rail, ``dispensed`` what the applicator
    gave, ``rail`` the mass per point left on the rail; ``closure_rel`` is
    |applied - (rail + wheels + consumed + carried off)| / applied.
    """
    on_rail = math.fsum(rail)
    closure = applied - (on_rail + on_wheels + consumed + carried)
    return dict(applied_kg=applied, dispensed_kg=dispensed, on_rail_kg=on_rail,
                on_wheels_kg=on_wheels, consumed_kg=consumed, carried_off_kg=carried,
                closure_rel=abs(closure) / applied if applied > 0 else abs(closure))


def simulate_field(sc: FieldScenario, keep=None, *, summaries: bool = True,
                   progress: bool = False, engine: str = "auto") -> FieldResult:
    """Simulate wheel passes over the track behind an applicator (fast path).

    Parameters
    ----------
    sc : FieldScenario
        Product, applicator, traffic, track and model parameters.
    keep : iterable of int, "all" or None
        1-based passes whose profiles are returned; default the last pass.
        Memory is O(len(keep) x n_points); nothing else grows with the
        passes except the optional per-pass summaries (a few floats each).
    summaries : bool
        Also return per-pass summaries.
    progress : bool
        Show progress on standard error (torcreep._progress: a tqdm bar on a
        terminal, a plain line every 10 s elsewhere).
    engine : {"auto", "compiled", "diagonal"}
        ``compiled``: blocks of passes advanced together as a staircase,
        compiled by numba from the library's own physics with an exp that
        vectorises (:mod:`torcreep.sim._wavefront`); ``diagonal``: numpy, one
        call per anti-diagonal, bit-identical to :func:`simulate_field_reference`
        (the fallback without numba, 90x the reference loop: docs/model.md);
        ``auto``: ``compiled`` where numba is installed, else ``diagonal``.

    Returns
    -------
    FieldResult

    Notes
    -----
    R11-R15. Pass j meets points x_0 .. x_{n-1} in turn; an application
    (R13) adds dose x efficiency to the rail at x_0 just before pass j. The
    wheel arrives clean at x_0 and carries what it holds past x_{n-1} off
    the track. Both engines evaluate the same physics
    (:func:`torcreep.physics.tor.wheel_rail_interaction`) in an order that respects
    its dependencies, and equal :func:`simulate_field_reference`.
    """
    check_choice("engine", engine, ENGINES)
    if sc.consumption_along is not None and engine not in ("auto", "diagonal"):
        raise TorcreepInputError(f"engine = {engine!r} does not run consumption_along (a factor per "
                                 "pass and point); accepted: 'auto' or 'diagonal'")
    if engine == "auto" and sc.consumption_along is not None:
        engine = "diagonal"
    if engine == "auto":
        engine = "compiled" if numba_installed() else "diagonal"
    P, n = sc.traffic.n_passes, sc.n_points
    kept = _keep_list(keep, P)
    pre = prepare_passes(sc, "numpy" if engine == "diagonal" else "auto")  # diagonal: no numba at all
    out = {k: np.zeros((len(kept), n)) for k in ("mu", "m_rail", "m_wheel")}
    summ = dict(mu_sum=np.zeros(P), mu_min=np.full(P, np.inf), mu_end=np.zeros(P),
                consumed_kg=np.zeros(P), carried_off_kg=np.zeros(P)) if summaries else \
        {k: np.zeros(0) for k in ("mu_sum", "mu_min", "mu_end", "consumed_kg", "carried_off_kg")}
    bar = None
    if progress:
        from torcreep._progress import Progress  # a bar on a terminal, plain lines in a log

        bar = Progress(total=P * n, unit="interaction", unit_scale=True, desc="field", leave=False)
    run = {"compiled": _run_compiled, "diagonal": _run_diagonals}[engine]
    rail, consumed, carried = run(sc, pre, np.array(kept, dtype=np.int64) - 1, out, summ,
                                  summaries, bar)
    if bar is not None:
        bar.close()
    adh = np.asarray(pre.adh_clean)[np.array(kept, dtype=np.int64) - 1]
    out["adhesion"] = adh[:, None] * out["mu"] / sc.polach.mu0
    ledger = mass_ledger(math.fsum(pre.band), math.fsum(pre.dispensed), rail, 0.0, consumed,
                     carried)
    summary = None
    if summaries:
        summary = dict(mu_mean=summ["mu_sum"] / n, mu_min=summ["mu_min"], mu_end=summ["mu_end"],
                       consumed_kg=summ["consumed_kg"], carried_off_kg=summ["carried_off_kg"],
                       applied_kg=np.array(pre.band))
    if sc.mu_clean_drift is not None:
        _apply_drift(sc, pre, kept, out, summary)
    return FieldResult(x=sc.x, kept_passes=kept, rail_final=rail, summary=summary,
                       ledger=ledger, **out)


def load_engine(engine: str, product) -> None:
    """Load (or compile) what ``engine`` runs, so that timing a run leaves it out."""
    if engine == "auto":
        engine = "compiled" if numba_installed() else "diagonal"
    if engine == "compiled":
        from torcreep.sim import _wavefront

        _wavefront.load(product.params)


def _run_compiled(sc, pre, kept0, out, summ, summaries, bar):
    from torcreep.sim import _wavefront

    block = _wavefront.LANES  # passes advanced together
    P, n = sc.traffic.n_passes, sc.n_points
    # one array layout whatever the traffic (constants are broadcast views): one
    # compiled signature, compiled (and cached) once
    rail = np.zeros(n)
    acc = np.zeros(4)  # Kahan sums of consumed and carried-off mass
    arrays = _wavefront.FieldArrays(
        *(np.ascontiguousarray(getattr(pre, k)) for k in ("apply", "band", "m0", "f_p", "f_c",
                                                          "loaded")),
        rail=rail, kept=kept0, out_mu=out["mu"], out_rail=out["m_rail"], out_wheel=out["m_wheel"],
        mu_sum=summ["mu_sum"], mu_min=summ["mu_min"], mu_end=summ["mu_end"],
        cons=summ["consumed_kg"], off=summ["carried_off_kg"], acc=acc)
    kptr = 0
    # progress: chunks of whole blocks
    chunk = max(block, min(P, 2_000_000 // n) // block * block) if bar is not None else P
    for j0 in range(0, P, chunk):
        j1 = min(P, j0 + chunk)
        kptr = _wavefront.wavefront_loop(j0, j1, arrays, sc.product.params, sc.polach.mu0,
                                         kptr, summaries)
        if bar is not None:
            bar.update((j1 - j0) * n)
    return rail, float(acc[0]), float(acc[2])


def _run_diagonals(sc, pre, kept0, out, summ, summaries, bar):
    P, n = sc.traffic.n_passes, sc.n_points
    prod, mu_clean = sc.product, sc.polach.mu0
    rail, wout, w_in = np.zeros(n), np.zeros(n), np.zeros(n)
    N = np.arange(1, n + 1, dtype=float)
    consumed, carried = [], []  # per-diagonal partial sums, added exactly (math.fsum)
    apply, band, m0 = pre.apply, pre.band, pre.m0
    f_p, f_c, loaded = pre.f_p, pre.f_c, pre.loaded
    all_loaded = bool(np.all(loaded))
    for d in range(P + n - 1):
        i_lo, i_hi = max(0, d - (P - 1)), min(n - 1, d)
        j_lo, j_hi = d - i_hi, d - i_lo  # pass indices (0-based); j decreases as i grows
        if i_lo == 0 and apply[d]:
            rail[0] += band[d]
        sl, js = slice(i_lo, i_hi + 1), slice(j_lo, j_hi + 1)
        L = i_hi - i_lo + 1
        if i_lo == 0:  # w_in[k]: wheel mass leaving point i_lo + k - 1 on diagonal d - 1
            w_in[0] = 0.0  # every wheel arrives clean at the applicator (R12)
            w_in[1:L] = wout[0:i_hi]
        else:
            w_in[:L] = wout[i_lo - 1:i_hi]
        fc = f_c[js][::-1]
        if pre.f_c_along is not None:  # pass d - i at point i
            i_s = np.arange(i_lo, i_hi + 1)
            fc = fc * pre.f_c_along[d - i_s, i_s]
        r, w, dm, mu = wheel_rail_interaction(rail[sl], w_in[:L], N[sl], m0[js][::-1], prod,
                                              mu_clean, f_p[js][::-1], fc, check=False)
        if not all_loaded:
            lo = loaded[js][::-1]  # an unloaded wheel passes without interacting
            r, w = np.where(lo, r, rail[sl]), np.where(lo, w, w_in[:L])
            dm, mu = np.where(lo, dm, 0.0), np.where(lo, mu, mu_clean)
        rail[sl] = r
        wout[sl] = w
        consumed.append(float(np.sum(dm)))
        if i_hi == n - 1:
            carried.append(float(w[-1]))
        if summaries:
            summ["mu_sum"][js] += mu[::-1]
            np.minimum(summ["mu_min"][js], mu[::-1], out=summ["mu_min"][js])
            summ["consumed_kg"][js] += dm[::-1]
            if i_hi == n - 1:
                summ["mu_end"][j_lo] = mu[-1]
                summ["carried_off_kg"][j_lo] = w[-1]
        a_, b_ = np.searchsorted(kept0, [j_lo, j_hi + 1])
        for kk in range(a_, b_):
            idx = d - kept0[kk] - i_lo  # position of that pass on this diagonal
            out["mu"][kk, idx + i_lo] = mu[idx]
            out["m_rail"][kk, idx + i_lo] = r[idx]
            out["m_wheel"][kk, idx + i_lo] = w[idx]
        if bar is not None:
            bar.update(L)
    return rail, math.fsum(consumed), math.fsum(carried)


def simulate_field_reference(sc: FieldScenario, keep=None) -> FieldResult:
    """The plain double loop over passes and points (reference for the tests).

    Same parameters and result as :func:`simulate_field` (without summaries).
    Obviously correct and slow: one scalar interaction at a time, R11-R13.
    """
    P, n = sc.traffic.n_passes, sc.n_points
    kept = _keep_list(keep, P)
    pre = prepare_passes(sc)
    prod, mu_clean = sc.product, sc.polach.mu0
    rail = np.zeros(n)
    out = {k: np.zeros((len(kept), n)) for k in ("mu", "adhesion", "m_rail", "m_wheel")}
    consumed, carried = [], []
    for j in range(P):
        if pre.apply[j]:
            rail[0] += pre.band[j]
        wheel = 0.0  # every wheel arrives clean (R12)
        for i in range(n):
            if pre.loaded[j]:
                fc = pre.f_c[j] if pre.f_c_along is None else pre.f_c[j] * pre.f_c_along[j, i]
                r, w, dm, mu = wheel_rail_interaction(
                    rail[i], wheel, i + 1.0, pre.m0[j], prod, mu_clean,
                    pre.f_p[j], fc, check=False)
            else:
                r, w, dm, mu = rail[i], wheel, 0.0, mu_clean
            rail[i], wheel = float(r), float(w)
            consumed.append(float(dm))
            if j + 1 in kept:
                kk = kept.index(j + 1)
                out["mu"][kk, i] = mu
                out["adhesion"][kk, i] = pre.adh_clean[j] * mu / mu_clean
                out["m_rail"][kk, i] = rail[i]
                out["m_wheel"][kk, i] = wheel
        carried.append(wheel)
    ledger = mass_ledger(math.fsum(pre.band), math.fsum(pre.dispensed), rail, 0.0,
                     math.fsum(consumed), math.fsum(carried))
    if sc.mu_clean_drift is not None:
        _apply_drift(sc, pre, kept, out, None)
    return FieldResult(x=sc.x, kept_passes=kept, rail_final=rail, summary=None, ledger=ledger, **out)
