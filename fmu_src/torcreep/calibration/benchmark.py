"""Benchmark of products at the reference condition (report 4.3): friction reached, cycles
to recover, consumption, with 95 % intervals from a catalogue's covariance.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from torcreep._validation import check_range
from torcreep.calibration.model import PARAMETERS
from torcreep.defaults import DEFAULTS
from torcreep.physics.tor import (
    ConsumptionLaw,
    capped_mass,
    consumption_rate,
    tor_friction_coefficient,
)
from torcreep.products.catalogue import PRODUCT_KEYS, Product, load_catalogue

__all__ = ["REFERENCE_CONDITION", "BenchmarkRow", "benchmark_metrics", "benchmark",
           "catalogue_uncertainty", "all_products"]

# A parameter is added (Eq. 7) only when it lowers BIC by more than BIC_THRESHOLD
# (torcreep.fitting, the diagnosis's threshold too: Kass & Raftery 1995).
#: The benchmark's reference condition: SUROS condition 1 with the control test's dose.
REFERENCE_CONDITION = {"p0": 1500e6, "creepage": 0.01, "dose": 0.05e-3,
                       "rig_factor": DEFAULTS.rig_factor}
@dataclass
class BenchmarkRow:
    """A product at the benchmark's reference condition.

    Attributes
    ----------
    name : str
    friction_reached : float
        Lowest friction coefficient after the dose (Eq. 8). [-]
    cycles_to_recover : float
        Cycles from the dose until friction has recovered 90 % of its drop
        (inf if not within the simulated cycles). [-]
    consumption : float
        Consumption in the first cycle after the dose (Eq. 3 at m = m0). [kg]
    cycles_to_consume : float
        Cycles until 90 % of the dose is consumed. [-]
    intervals : dict
        name -> (2.5 %, 97.5 %) from the parameter covariance, where known.
    cycles, mu : ndarray
        Friction after the dose at log-spaced cycles (0 = the dose), for the figure. [-]
    """

    name: str
    friction_reached: float
    cycles_to_recover: float
    consumption: float
    cycles_to_consume: float
    intervals: dict = field(default_factory=dict)
    cycles: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    mu: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def as_dict(self) -> dict:
        return {"name": self.name, "friction_reached": self.friction_reached,
                "cycles_to_recover": self.cycles_to_recover, "consumption_kg": self.consumption,
                "cycles_to_consume": self.cycles_to_consume,
                "intervals": {k: list(v) for k, v in self.intervals.items()}}
def benchmark_metrics(product: Product, *, p0: float = REFERENCE_CONDITION["p0"],
                      creepage: float = REFERENCE_CONDITION["creepage"],
                      dose: float = REFERENCE_CONDITION["dose"],
                      rig_factor: float = REFERENCE_CONDITION["rig_factor"],
                      mu_clean: float = DEFAULTS.mu_clean, max_cycles: int = 2_000_000,
                      keep_trace: bool = True) -> BenchmarkRow:
    """Friction reached, cycles to recover and consumption after one dose (twin-disc, Eq. 10).

    Parameters
    ----------
    product : Product
        The parameter set.
    p0 : float
        Peak pressure (SUROS condition 1: 1500 MPa). [Pa]
    creepage : float
        Creepage (1 %). [-]
    dose : float
        Weighed dose (the control test's 0.05 g). [kg]
    rig_factor : float
        Twin-disc factor on the dose (R14). [-]
    mu_clean : float
        Clean friction (R4). [-]
    max_cycles : int
        Longest run simulated. [-]

    Returns
    -------
    BenchmarkRow

    Notes
    -----
    The library's Eq. 10 loop (:func:`torcreep.sim.twindisc.mass_history`) with
    f_p, f_c of Eq. 5, 6 at p_m = (pi/4) p0 (R9), friction from Eq. 4 and 8.
    Recovery: mu >= mu_min + 0.9 (mu_clean - mu_min).
    """
    from torcreep.sim.twindisc import mass_history

    check_range("dose", dose, 0.0, lo_open=True, unit="kg")
    m0 = dose * rig_factor
    f_p, f_c = ConsumptionLaw.of(product).factors(0.25 * math.pi * p0, creepage, 0.0)
    n = 20_000
    while True:
        applied = np.zeros(n)
        applied[0] = m0
        mass, consumed = mass_history(product, applied, f_p, f_c)
        mu = tor_friction_coefficient(capped_mass(mass, product.kx), mu_clean, product.mu_TOR,
                                      product.km)
        mu_min = float(mu.min())
        target = mu_min + 0.9 * (mu_clean - mu_min)
        j_min = int(np.argmin(mu))
        rec = np.nonzero(mu[j_min:] >= target)[0]
        used = np.cumsum(consumed)
        cons = np.nonzero(used >= 0.9 * m0)[0]
        if (rec.size and cons.size and n >= 2 * (j_min + rec[0])) or n >= max_cycles:
            break
        n = min(max(n * 4, 2 * (j_min + int(rec[0])) if rec.size else 0), max_cycles)
    first = float(consumption_rate(m0, m0, product, f_p, f_c))
    t_rec = float(j_min + rec[0]) if rec.size else math.inf
    cycles = mu_s = np.zeros(0)
    if keep_trace:
        end = min(n - 1, int(4 * t_rec) if math.isfinite(t_rec) else n - 1)
        cycles = np.unique(np.concatenate([[0], np.geomspace(1, max(end, 2), 800).astype(int)]))
        mu_s = mu[cycles]
    return BenchmarkRow(product.name, mu_min, t_rec, first,
                        float(cons[0] + 1) if cons.size else math.inf, cycles=cycles, mu=mu_s)
def benchmark(products, *, uncertainty: dict | None = None, samples: int = 200, seed: int = 0,
              **condition) -> list:
    """:func:`benchmark_metrics` for each product; 95 % intervals where a covariance is given.

    Parameters
    ----------
    products : iterable of Product
    uncertainty : dict, optional
        name -> (free, scales, covariance in the fitted scale): parameter sets are
        drawn from the normal distribution it describes (``samples`` of them,
        seeded) and the metrics' 2.5 and 97.5 % quantiles reported.
    **condition
        p0, creepage, dose, rig_factor, mu_clean of :func:`benchmark_metrics`.
    """
    rows = []
    for p in products:
        row = benchmark_metrics(p, **condition)
        unc = (uncertainty or {}).get(p.name)
        if unc is not None:
            row.intervals = _intervals(p, unc, samples, seed, condition)
        rows.append(row)
    return rows
def _intervals(p: Product, unc, samples: int, seed: int, condition: dict) -> dict:
    free, scales, cov = unc
    idx = [i for i, k in enumerate(free) if k in PARAMETERS]
    if not idx:
        return {}
    names = [free[i] for i in idx]
    c = np.asarray(cov, dtype=float)[np.ix_(idx, idx)]
    if not np.all(np.isfinite(c)):
        return {}
    x0 = np.array([math.log(getattr(p, k)) if s == "log" else getattr(p, k)
                   for k, s in zip(names, [scales[i] for i in idx])])
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(x0, c, size=samples, method="eigh")
    vals = {"friction_reached": [], "cycles_to_recover": [], "consumption": [],
            "cycles_to_consume": []}
    for d in draws:
        ch = {}
        for k, s, x in zip(names, [scales[i] for i in idx], d):
            v = math.exp(x) if s == "log" else float(x)
            lo, hi = PRODUCT_KEYS[k][1], PRODUCT_KEYS[k][3]
            if lo is not None:
                v = max(v, lo)
            if hi is not None and math.isfinite(hi):
                v = min(v, hi)
            ch[k] = v
        ch["mu_TOR"] = min(ch.get("mu_TOR", p.mu_TOR), condition.get("mu_clean",
                                                                       DEFAULTS.mu_clean) - 1e-3)
        r = benchmark_metrics(dataclasses.replace(p, **ch), keep_trace=False, **condition)
        for key in vals:
            vals[key].append(getattr(r, key))
    return {k: (float(np.quantile(v, 0.025)), float(np.quantile(v, 0.975)))
            for k, v in vals.items()}
def catalogue_uncertainty(path) -> dict:
    """name -> (free, scales, covariance) from a catalogue file's stderr and correlation tables.

    The covariance is rebuilt in the fitted scale: a log-scaled parameter's standard
    error there is stderr / value (:func:`torcreep.products.catalogue.load_uncertainty`).
    """
    from torcreep.products.catalogue import load_uncertainty

    cat = load_catalogue(path)
    out = {}
    for name, u in load_uncertainty(path).items():
        if "stderr" not in u or "correlation" not in u:
            continue
        corr = u["correlation"]
        e = []
        for k, sc in zip(corr["parameters"], corr["scale"]):
            v = u["stderr"].get(k, 0.0)
            value = float(getattr(cat[name], k)) if k in PRODUCT_KEYS else 1.0
            e.append(v / value if sc == "log" and value > 0 else v)
        e = np.array(e)
        out[name] = (corr["parameters"], corr["scale"],
                     np.array(corr["matrix"], dtype=float) * np.outer(e, e))
    return out
def all_products(catalogue: str | None = None) -> dict:
    """Built-in catalogue plus ``catalogue`` (for ``torcreep benchmark``)."""
    return load_catalogue(catalogue)
