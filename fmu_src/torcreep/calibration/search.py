"""Starts of the calibration (step 3 of the method, docs/calibration.md): quasi-random
points on the reference logs' first windows, the valley grid in (km, km2), the consumption
factors of the other logs, and the hops between the basins of Eq. 7.
"""

from __future__ import annotations

import math

import numpy as np

from torcreep.calibration.model import MASSES, LogModel, clip_values, local_fit, mass_bounds
from torcreep.calibration.plan import RigLog
from torcreep.physics.tor import CREEPAGE_REF, P_MEAN_REF, ConsumptionLaw

__all__ = ["affine_mu_tor", "reference_group", "search_starts", "VALLEY_GRID", "hop_basins"]

def affine_mu_tor(model: LogModel, values: dict, which, lo: float, hi: float):
    """Best mu_TOR in closed form: the prediction is affine in it (Eq. 8, Eq. 2).

    Returns (mu_TOR, cost)."""
    v0 = dict(values, mu_TOR=0.0)
    v1 = dict(values, mu_TOR=0.5 * (lo + hi))
    a = model.residual(v0, which)  # (pred(0) - y) w
    b = (model.residual(v1, which) - a) / v1["mu_TOR"]  # d pred / d mu_TOR, times w
    bb = float(b @ b)
    mu = lo if bb <= 0 else min(max(-float(a @ b) / bb, lo), hi)
    r = a + mu * b
    return mu, float(r @ r)
def reference_group(logs) -> list:
    """Indices of the logs at the condition nearest the reference (p_m 1178 MPa, 1 %)."""
    def dist(lg):
        return abs(math.log(lg.pressure / P_MEAN_REF)) + abs(math.log(max(lg.creepage, 1e-9)
                                                                      / CREEPAGE_REF))
    with_product = [i for i, lg in enumerate(logs) if np.any(lg.pred.weighed > 0)]
    best = min(dist(logs[i]) for i in with_product)
    group = [i for i in with_product if dist(logs[i]) <= best + 0.05]
    # twin-disc before full-scale: the reference condition is a twin-disc one (Table 6)
    td = [i for i in group if logs[i].kind == "twin-disc"]
    return td or group
def _golden(f, a: float, b: float, iters: int = 8):
    """Minimise f on [a, b] by golden section; returns (x, f(x)) of the best point seen."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    best = min((fc, c), (fd, d))
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
            best = min(best, (fc, c))
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
            best = min(best, (fd, d))
    return best[1], best[0]
def _consumption_factors(model: LogModel, values: dict, others, free):
    """Per log, the factor on km1 that fits it best (a one-dimensional search in its log)."""
    out = {}
    grid = np.log(np.geomspace(0.01, 100.0, 17))
    for i in others:
        def cost(lf, i=i):
            return model.cost(dict(values, km1=values["km1"] * math.exp(lf)), [i])

        costs = [cost(g) for g in grid]
        j = int(np.argmin(costs))
        lf, c = _golden(cost, grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)], iters=10)
        out[i] = math.exp(lf if c < costs[j] else grid[j])
    return out
def _solve_kp_kc(model: LogModel, values: dict, factors: dict, free) -> dict:
    """kp, kc from per-log consumption factors: F = f_p f_c (Eq. 5, 6) in the least-squares sense."""
    from scipy.optimize import least_squares

    keys = [k for k in ("kp", "kc") if k in free]
    if not keys or not factors:
        return values
    logs = model.logs
    idx = list(factors)

    def fun(x):
        v = dict(values, **dict(zip(keys, x)))
        out = []
        for i in idx:
            fp, fc = ConsumptionLaw(v["kp"], v["kc"]).factors(logs[i].pressure, logs[i].creepage, 0.0)
            out.append(math.log(max(fp * fc, 1e-6)) - math.log(factors[i]))
        return np.array(out)

    lo = [model.specs[k].lower for k in keys]
    hi = [model.specs[k].upper for k in keys]
    x0 = np.clip([values[k] for k in keys], np.array(lo) + 1e-6, np.array(hi) - 1e-6)
    res = least_squares(fun, x0, bounds=(lo, hi))
    return dict(values, **dict(zip(keys, (float(v) for v in res.x))))
def _scan_rig_factor(model: LogModel, values: dict, free: list) -> dict:
    """Best rig factor for the full-scale logs, the twin-disc logs kept exactly as they are.

    The twin-disc predictions do not change when the rig factor and every mass (k0, km1,
    ki2, km, kx, kx0; not a cap at its 'none' default) are scaled by the same lambda
    (Eq. 10: all masses relative to the applied one); the full-scale ones do. A search in
    lambda on the full-scale logs alone finds the mass scale they want.
    """
    fs = [i for i, lg in enumerate(model.logs) if lg.kind == "full-scale"]
    if not fs:
        return values
    s = model.specs

    def scaled(lam):
        v = dict(values, rig_factor=values["rig_factor"] * lam)
        for k in MASSES:
            if k in free and not (s[k].default is not None and values[k] >= s[k].default > 0):
                v[k] = min(max(values[k] * lam, s[k].lower), s[k].upper)
        return v

    grid = np.log(np.geomspace(0.1, 10.0, 21))
    costs = [model.cost(scaled(math.exp(g)), fs) for g in grid]
    j = int(np.argmin(costs))
    lg, c = _golden(lambda x: model.cost(scaled(math.exp(x)), fs), grid[max(j - 1, 0)],
                    grid[min(j + 1, grid.size - 1)], iters=10)
    return scaled(math.exp(lg if c < costs[j] else grid[j]))
def _scan_kx0(model: LogModel, values: dict, rig: float, ref_mass: float) -> dict:
    """Best cap kx0 among the gaps between the applied masses, keeping km2 min(m0, kx0) of the
    reference logs (what they determined)."""
    doses = np.unique(np.round(np.concatenate([lg.doses(rig) for lg in model.logs]), 15))
    doses = doses[doses > 0]
    cands = [model.specs["kx0"].default] + [math.sqrt(a * b) for a, b in zip(doses[:-1], doses[1:])]
    cands.append(doses[0] * 0.7)
    cands += [doses[-1] * f for f in (0.95, 0.8, 0.65)]
    best, best_cost = values, math.inf
    for kx0 in cands:
        km2 = values["km2"] * ref_mass / min(ref_mass, kx0)
        km2 = min(max(km2, model.specs["km2"].lower * 1.01), model.specs["km2"].upper / 1.01)
        v = dict(values, kx0=float(kx0), km2=float(km2))
        c = model.cost(v)
        if c < best_cost:
            best, best_cost = v, c
    if best["kx0"] >= doses[-1]:  # start inside the cap's reach, or the fit never sees it
        best = dict(best, kx0=float(doses[-1] * 0.95))
    return best
def _first_window(lg: RigLog) -> RigLog:
    """The log from its first application to the next one (the grid search's cheap view)."""
    from torcreep.diagnosis.diagnose import RepeatedContactPredictor
    from torcreep.diagnosis.measured import Experiment

    d = lg.exp.data
    apps = np.nonzero(d["applied_mass"] > 0)[0]
    stop = apps[1] if apps.size > 1 else d["mu"].size
    rows = slice(int(apps[0]), int(stop))
    exp = Experiment(lg.exp.kind, lg.exp.meta, {k: v[rows] for k, v in d.items()},
                     lg.exp.covariates, lg.exp.path)
    return RigLog(lg.label, exp, RepeatedContactPredictor(exp, product=lg.pred.product))
def _sample_starts(windows: LogModel, base: dict, free: list, mass: float, with_f_i: bool,
                   n: int) -> list:
    """Quasi-random (Sobol, seeded) points in the shape parameters relative to the applied
    mass, mu_TOR solved in closed form at each; sorted by cost on the first window."""
    from scipy.stats import qmc

    box = [("km1", True, mass * 1e-6, mass * 0.1), ("km2", True, 0.02, 20.0),
           ("km", True, mass * 0.005, mass * 3.0), ("kx", True, mass * 0.02, mass * 3.0)]
    if with_f_i:
        box += [("ki1", False, 0.3, 0.97), ("ki2", True, mass * 0.003, mass * 1.0)]
    box = [b for b in box if b[0] in free]
    lo = np.array([math.log(b[2]) if b[1] else b[2] for b in box])
    hi = np.array([math.log(b[3]) if b[1] else b[3] for b in box])
    pts = qmc.scale(qmc.Sobol(len(box), scramble=True, seed=7).random(n), lo, hi)
    s = windows.specs
    lo_mu, hi_mu = s["mu_TOR"].lower, s["mu_TOR"].upper
    out = []
    for x in pts:
        v = dict(base)
        for (k, log, _, _), xi in zip(box, x):
            v[k] = min(max(math.exp(xi) if log else float(xi), s[k].lower), s[k].upper)
        if "k0" in free:
            v["k0"] = min(v["k0"], v["km1"] * 1e-3)
        if "mu_TOR" in free:
            mu, cost = affine_mu_tor(windows, v, [0], lo_mu, hi_mu)
            v["mu_TOR"] = mu
        else:
            cost = windows.cost(v, [0])
        out.append((cost, v))
    out.sort(key=lambda t: t[0])
    return [v for _, v in out]
def search_starts(model: LogModel, base: dict, free: list, ref: list, ref_mass: float, rig_factor: float,
            with_f_i: bool, n_out: int = 3) -> list:
    """Data-driven starts (step 3 of the method), with or without Eq. 7.

    Quasi-random points in the shape of the friction-mass law and the consumption
    (:func:`_sample_starts`) on the first application of the reference logs, the best
    refined there; up to ``n_out`` distinct optima, each completed with the other logs'
    consumption factors (kp, kc) and the cap kx0."""
    windows = LogModel([_first_window(model.logs[i]) for i in ref], model.template, model.specs)
    shape = [k for k in ("km1", "km2", "mu_TOR", "km", "kx") if k in free]
    if with_f_i:
        shape += ["ki1", "ki2"]
    pool = _sample_starts(windows, base, free, ref_mass, with_f_i, 512 if with_f_i else 256)
    windows.fast = True
    refined = sorted((local_fit(windows, v, shape, None, max_nfev=40)[:2]
                      for v in pool[:8 if with_f_i else 5]), key=lambda t: t[1])
    # the valley of km and km2 (the masses the friction and the saturation are measured
    # against): profiled on a grid around the best point, the rest refitted at each node
    refined = sorted(_valley_grid(windows, refined[0][0], shape) + refined, key=lambda t: t[1])
    picked = []
    for v, _ in refined:  # distinct optima: some parameter differs by more than 5 %
        if all(max(abs(model.specs[k].to_x(v[k]) - model.specs[k].to_x(u[k])) for k in shape)
               > 0.05 for u in picked):
            picked.append(v)
        if len(picked) == n_out:
            break
    out = []
    others = [i for i in range(len(model.logs)) if i not in ref]
    for v in picked:
        if "rig_factor" in free:
            v = _scan_rig_factor(model, v, free)
        if others and ({"kp", "kc"} & set(free)):
            factors = _consumption_factors(model, v, others, free)
            v = _solve_kp_kc(model, v, factors, free)
        if "kx0" in free:
            v = _scan_kx0(model, v, rig_factor, ref_mass)
        if "kx" in free:  # start the cap inside the masses' reach, or the fit never sees it
            m_max, _ = mass_bounds(model, dict(v, kx=1.0))
            v["kx"] = min(v["kx"], 0.95 * m_max)
        out.append(v)
    return out
#: The valley grid of :func:`_valley_grid`: factor between nodes and nodes each side. [-]
VALLEY_GRID = (2.0, 3)
def _valley_move(values: dict, f_km: float, f_km2: float) -> dict:
    """Move along the valley: km with ki2 (their ratio, where the recovery bends, Eq. 7),
    km2 with km1 (their ratio, the rate of the recovery, Eq. 3)."""
    return dict(values, km=values["km"] * f_km, ki2=values["ki2"] * f_km,
                km2=values["km2"] * f_km2, km1=values["km1"] * f_km2)
def _valley_grid(windows: LogModel, center: dict, shape: list, grid=VALLEY_GRID) -> list:
    """A profile of the windows' cost over ln km and ln km2: the global stage of the search.

    The applied mass is the only absolute mass in a log. The friction sees the mass
    relative to km (Eq. 8), the consumption relative to m0 km2 (Eq. 3): with the others
    free, (km, km2) spans a long, curved valley whose separate basins a local fit does
    not leave (TOR-hybrid: km2 x 3 and km / 4 of the truth fit within 1 % in chi-square,
    behind a barrier of thousands). Each node of a (2 K + 1)^2 grid (factor F between
    nodes) is fitted in the other shape parameters, started from its fitted neighbour
    moved along (:func:`_valley_move`): first the line in km2 through ``center``, then
    each column in km. Returns the grid's local minima (no lower neighbour) as
    (values, cost), lowest first.
    """
    f, K = grid
    rest = [k for k in shape if k not in ("km", "km2")]
    if "km" not in shape or "km2" not in shape:
        return []
    nodes = {}
    v, c, _ = local_fit(windows, center, rest, None, max_nfev=30)
    nodes[(0, 0)] = (v, c)
    steps = list(range(1, K + 1)) + list(range(-1, -K - 1, -1))
    for j in steps:
        back = j - (1 if j > 0 else -1)
        start = _valley_move(nodes[(0, back)][0], 1.0, f ** (1 if j > 0 else -1))
        nodes[(0, j)] = local_fit(windows, clip_values(windows, start, ["km", "km2"]), rest,
                                   None, max_nfev=30)[:2]
    for j in range(-K, K + 1):
        for i in steps:
            back = i - (1 if i > 0 else -1)
            start = _valley_move(nodes[(back, j)][0], f ** (1 if i > 0 else -1), 1.0)
            nodes[(i, j)] = local_fit(windows, clip_values(windows, start, ["km", "km2"]),
                                       rest, None, max_nfev=30)[:2]
    minima = [(v, c) for (i, j), (v, c) in nodes.items()
              if all(c <= nodes[(i + a, j + b)][1] for a in (-1, 0, 1) for b in (-1, 0, 1)
                     if (i + a, j + b) in nodes)]
    return sorted(minima, key=lambda t: t[1])
#: Factors of the hops of :func:`hop_basins`.
_HOPS = (0.5, 0.7, 1.4, 2.0)
def hop_basins(model: LogModel, values: dict, cost: float, free: list, rounds: int = 1):
    """Hop between the basins of Eq. 7 that keep the friction at its step.

    With Eq. 7 the friction law can be matched by another friction mass scale km with the
    step ki2 moving along (mu(ki2) of Eq. 8 kept) and the consumption adapting: separate
    minima that a local fit does not leave. Each round scales km and ki2 together by the
    factors of :data:`_HOPS`, solves mu_TOR anew, fits briefly from each hop and keeps the
    best when it lowers chi-square by more than one.
    """
    if not {"km", "ki2", "mu_TOR"} <= set(free):
        return values, cost
    lo, hi = model.specs["mu_TOR"].lower, model.specs["mu_TOR"].upper
    n = model.n_rows
    model.fast = True
    try:
        for _ in range(rounds):
            tries = []
            for f in _HOPS:
                h = dict(values, km=values["km"] * f, ki2=values["ki2"] * f)
                h["mu_TOR"] = affine_mu_tor(model, h, None, lo, hi)[0]
                tries.append(local_fit(model, h, free, None, max_nfev=20)[:2])
            hv, hc = min(tries, key=lambda t: t[1])
            if hc >= cost - cost / n:  # not better by one unit of chi-square
                break
            values, cost = hv, hc
    finally:
        model.fast = False
    values, cost, _ = local_fit(model, values, free, None, max_nfev=60)
    return values, cost
