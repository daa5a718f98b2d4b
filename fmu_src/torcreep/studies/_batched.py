"""The scenarios of one kind run together: what they share prepared once, metrics as arrays.

A study's scenarios that differ only in their [application] (dose, interval,
pick-up) share a track, a traffic, a product and a model: the per-pass tables
that do not depend on the applicator (consumption factors, loaded wheels, the
calibration check), the zone mask, the window and the clean-rail damage are the
same for all of them. :func:`run_kind` prepares those once, checks each distinct
[application] table once, and advances up to :data:`CHUNK` scenarios together in one
compiled call (:func:`torcreep.studies._scenario_lanes.run_lanes`: the scenarios as
SIMD lanes, the field engine's own compiled physics in each lane), into one array of
friction profiles whose metrics are array reductions, instead of building a
FieldScenario, a FieldResult and a metric dictionary per scenario in Python.

The physics and the arithmetic are those of :func:`torcreep.studies.sweep.run_scenario`
(simulate_field + scenario_metrics): the same interactions on the same per-pass
numbers (the applications computed element by element as field.prepare_passes does),
the same ledger sums in the same order, the same metric code
(torcreep.studies.metrics.profile_metrics, on one scenario's profiles there): the
rows are the same bit for bit. tests/test_sweep_batched.py compares the two.
Anything the fast path does not cover (profiles, extensions, per-pass applications,
the diagonal engine) goes through run_scenario.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["CHUNK", "eligible", "run_kind"]

#: Scenarios advanced in one compiled call and whose profiles are held together for the
#: metrics: 64 x 100 passes x 104 points is 5 MB per array. [-]
CHUNK = 64


def eligible(study, engine: str) -> bool:
    """Whether the scenarios built on ``study`` (a kind's template) can run here."""
    from torcreep._kernels import available as numba_installed

    sc = study.scenario
    return (engine in ("auto", "compiled") and numba_installed() and sc.applied is None
            and sc.consumption_along is None and getattr(sc, "mu_clean_drift", None) is None)


class _Kind:
    """What the scenarios of a kind share, prepared once (with its warnings)."""

    def __init__(self, sc, settings):
        from torcreep.sim.field import prepare_passes
        from torcreep.studies.metrics import clean_damage_rows, zone_mask

        P = sc.traffic.n_passes
        self.P, self.n = P, sc.n_points
        self.x = sc.x
        self.window = settings.window(P)
        settings.check_track(sc.track_length, self.x)
        self.rows = np.array(self.window, dtype=np.int64) - 1
        self.mask = zone_mask(self.x, settings.zones)
        pre = prepare_passes(sc)  # the calibration check, consumption factors (the applicator's part is redone)
        self.f_p, self.f_c, self.loaded = (np.ascontiguousarray(a) for a in (pre.f_p, pre.f_c,
                                                                             pre.loaded))
        self.damage = clean_damage_rows(sc, self.window)
        self.passes = np.arange(self.P)
        self.kept = np.ascontiguousarray(self.rows)
        K = self.rows.size
        self.scratch = np.zeros((K, self.n)), np.zeros((K, self.n))  # rail and wheel profiles
        self.patterns: dict = {}  # (every, first_pass, last_pass) -> passes applied


def _applications(kind: "_Kind", apps: list):
    """(apply, dispensed, band, m0) per scenario and pass, shape (S, P), as
    field.prepare_passes computes them for each applicator of ``apps`` (R7, R13): the
    same operations element by element; a pattern's passes once per (every, first_pass,
    last_pass)."""
    from torcreep.sim.field import application_passes

    pats = []
    for app in apps:
        key = (app.every, app.first_pass, app.last_pass)
        if key not in kind.patterns:
            apply = application_passes(app, kind.P)
            last_app = np.maximum.accumulate(np.where(apply, kind.passes, -1))
            kind.patterns[key] = apply, last_app >= 0, np.maximum(last_app, 0)
        pats.append(kind.patterns[key])
    apply, has, last = (np.array(a) for a in zip(*pats))
    dose = np.array([app.dose for app in apps])[:, None]
    pickup = np.array([app.pickup_efficiency for app in apps])[:, None]
    dispensed = np.where(apply, dose, 0.0)
    band = dispensed * pickup
    m0 = np.where(has, np.take_along_axis(band, last, axis=1), 0.0)
    return apply, dispensed, band, m0


def _lanes_pay(n_scenarios: int, P: int, n: int) -> bool:
    """Whether ``n_scenarios`` (fewer than a vector's lanes) of P passes over n points cost
    less in one vector of :data:`torcreep.studies._scenario_lanes.LANES` scenario lanes (P x n
    steps) than one by one in the field engine's wavefront (ceil(P / 32) blocks of
    n + 31 steps of 32 pass lanes each). Lane steps per second measured on an AVX2
    machine (100 to 3000 passes over 11 and 104 points):
    5.3e7 to 6.4e7 for the wavefront, 8.4e7 to 9.2e7 for the scenario lanes: break-even at
    2 to 8 scenarios."""
    from torcreep.sim._wavefront import LANES as PASS_LANES
    from torcreep.studies._scenario_lanes import LANES

    wave = -(-P // PASS_LANES) * PASS_LANES * (n + PASS_LANES - 1) / 5.8e7
    return n_scenarios * wave > LANES * P * n / 8.8e7


def _simulate(kind: "_Kind", apply, band, m0, params, mu_clean: float):
    """(mu, rail, consumed, carried) of S scenarios of the kind (their per-pass
    applications as arrays of shape (S, P)): whole vectors of scenario lanes
    (:func:`torcreep.studies._scenario_lanes.run_lanes`); the few left over in a vector
    of their own where that pays (:func:`_lanes_pay`), else one by one through the field
    engine's kernel (:func:`torcreep.sim._wavefront.wavefront_loop`, as
    field._run_compiled calls it). The same interactions either way, bit for bit."""
    from torcreep.sim import _wavefront
    from torcreep.studies._scenario_lanes import LANES, run_lanes

    S = band.shape[0]
    lanes = S if _lanes_pay(S % LANES, kind.P, kind.n) else S // LANES * LANES
    mu, rail, consumed, carried = run_lanes(apply[:lanes], band[:lanes], m0[:lanes], kind.f_p,
                                            kind.f_c, kind.loaded, kind.kept, params, mu_clean,
                                            kind.n)
    if lanes == S:
        return mu, rail, consumed, carried
    mu = np.concatenate([mu, np.empty((S - lanes,) + mu.shape[1:])])
    rail = np.concatenate([rail, np.empty((S - lanes, kind.n))])
    consumed, carried = np.resize(consumed, S), np.resize(carried, S)
    e, acc = np.zeros(0), np.zeros(4)
    for s in range(lanes, S):
        acc[:] = 0.0
        rail[s] = 0.0
        arrays = _wavefront.FieldArrays(apply[s], band[s], m0[s], kind.f_p, kind.f_c,
                                        kind.loaded, rail[s], kind.kept, mu[s], *kind.scratch,
                                        e, e, e, e, e, acc)
        _wavefront.wavefront_loop(0, kind.P, arrays, params, mu_clean, 0, False)
        consumed[s], carried[s] = acc[0], acc[2]
    return mu, rail, consumed, carried


def _applicator(template, table: dict, cache: dict):
    """(Applicator, its warnings' first lines) of an [application] table on the kind's
    template (:func:`torcreep.studies.scenario.applicator_of`: that table's checks, which
    read nothing of the template but the product's density), once per distinct table
    and density; its error raised again for each scenario that has it."""
    from torcreep.studies._recording import first_lines, recorded
    from torcreep.studies.scenario import applicator_of

    key = (template.scenario.product.density,
           tuple(sorted((k, v.__class__, v) for k, v in table.items())))
    try:
        hit = cache.get(key)
    except TypeError:  # a value that cannot be a key (a list: an error in the table)
        key, hit = None, None
    if hit is None:
        with recorded() as caught:
            try:
                hit = (applicator_of(template, table), None)
            except Exception as exc:  # run_scenario records it
                hit = (None, exc)
            hit = hit + (frozenset(first_lines(caught)),)
        if key is not None:
            cache[key] = hit
    if hit[1] is not None:
        raise hit[1]
    return hit[0], hit[2]


def run_kind(template, kind_msgs: set, payloads: list, settings, worker: str,
             cache: dict | None = None) -> list:
    """Run scenarios of one kind (``template``: their Study without [application]).

    Returns a list as long as ``payloads``: the row (metrics, status, warnings,
    elapsed_s, worker) of each scenario run here, None for one to run through
    run_scenario instead (its applicator or the kind failed its checks: run_scenario
    records the same error as a row). ``cache``: the applicators of the [application]
    tables checked so far (shared by a task's kinds).
    """
    from torcreep._validation import reset_warnings
    from torcreep.sim.field import mass_ledger
    from torcreep.studies._recording import first_lines, recorded
    from torcreep.studies.metrics import profile_metrics, summary_row

    t0 = time.perf_counter()
    with recorded() as caught:
        reset_warnings()
        try:
            kind = _Kind(template.scenario, settings)
        except Exception:  # every scenario of the kind records this error: run_scenario does
            return [None] * len(payloads)
        shared = frozenset(kind_msgs | first_lines(caught))
    t_kind = (time.perf_counter() - t0) / len(payloads)
    sc = template.scenario
    params, mu_clean = sc.product.params, sc.polach.mu0
    out: list = [None] * len(payloads)
    cache = {} if cache is None else cache
    text: dict = {}  # warnings column of each distinct set of messages
    for c0 in range(0, len(payloads), CHUNK):
        t = time.perf_counter()
        done, apps = [], []
        for i in range(c0, min(len(payloads), c0 + CHUNK)):
            try:
                app, msgs = _applicator(template, payloads[i]["scenario"]["application"], cache)
            except Exception:  # run_scenario records it
                continue
            done.append((i, msgs))
            apps.append(app)
        if not done:
            continue
        apply, dispensed, band, m0 = _applications(kind, apps)
        mu, rail, consumed, carried = _simulate(kind, apply, band, m0, params, mu_clean)
        m = profile_metrics(kind.x, mu, kind.mask, np.full(len(done), mu_clean),
                            settings.reach_tolerance, settings.band, kind.damage)
        activations = np.count_nonzero(apply, axis=1).tolist()
        te = t_kind + (time.perf_counter() - t) / len(done)
        for k, (i, msgs) in enumerate(done):
            lg = mass_ledger(math.fsum(band[k].tolist()), math.fsum(dispensed[k].tolist()),
                             rail[k].tolist(), 0.0, float(consumed[k]), float(carried[k]))
            row = summary_row(m, k, lg, activations[k], kind.P, payloads[i]["density"])
            key = msgs | shared
            if key not in text:
                text[key] = "; ".join(sorted(key))
            row.update(status="ok", error="", warnings=text[key], elapsed_s=te, worker=worker)
            out[i] = row
    return out
