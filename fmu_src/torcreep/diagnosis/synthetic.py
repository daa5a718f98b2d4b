"""Synthetic measured data: the model with a known effect and seeded noise.

Used by the tests (hide an effect, require :func:`torcreep.diagnosis.diagnose.diagnose`
to find it blind) and for the worked example in docs/.
"""

from __future__ import annotations

import csv

import numpy as np
import tomli_w

from torcreep.defaults import DEFAULTS
from torcreep.diagnosis.measured import META_DEFAULTS, Experiment

__all__ = ["protocol", "make_experiment", "write_experiment"]


def protocol(kind: str = "twin-disc", n: int = 6000, seed: int = 0, covariates=()) -> dict:
    """Test conditions: SUROS-like applications of 0.05 g, pressure and creepage levels.

    Parameters
    ----------
    kind : {"twin-disc", "full-scale"}
        Rig.
    n : int
        Cycles (one row each). [-]
    seed : int
        Seed of the covariates' random walk.
    covariates : iterable of str
        Extra columns: ``temperature`` [degC] (a slow daily swing) and
        ``humidity`` [%] (a random walk).

    Returns
    -------
    dict of ndarray
        The columns of the log, ``mu`` zero.
    """
    rng = np.random.default_rng(seed)
    cyc = np.arange(n, dtype=float)
    applied = np.zeros(n)
    every = max(n // 8, 200)
    applied[np.arange(n // 16, n, every)] = 0.05e-3 if kind == "twin-disc" else 0.3e-3
    block = (cyc // max(n // 12, 1)).astype(int)
    cx = np.array([0.005, 0.01, 0.02, 0.05])[block % 4]
    data = {"cycle": cyc, "mu": np.zeros(n), "creepage": cx}
    if kind == "twin-disc":
        data["p0"] = np.array([900e6, 1200e6, 1500e6, 1800e6])[(block // 2) % 4]
        data["speed"] = np.full(n, 0.98)
    else:
        data["Q"] = np.array([60e3, 80e3, 100e3, 120e3])[(block // 2) % 4]
        data["speed"] = np.array([0.1, 1.0, 3.0, 6.0])[(block // 3) % 4]
    data["applied_mass"] = applied
    if "temperature" in covariates:
        data["temperature"] = 20.0 + 10.0 * np.sin(2 * np.pi * cyc / n * 1.5)
    if "humidity" in covariates:
        data["humidity"] = (60.0 + 25.0 * np.sin(2 * np.pi * 7.3 * cyc / n)
                            + rng.normal(0.0, 3.0, n))
    return data


def make_experiment(kind="twin-disc", knobs=None, noise=0.005, seed=1, n=6000,
                    covariates=(), additive=None, product="FM-A", meta=None) -> Experiment:
    """An experiment whose ``mu`` is the model with ``knobs`` plus seeded Gaussian noise.

    Parameters
    ----------
    knobs : dict, optional
        Extension knobs of :class:`torcreep.diagnosis.diagnose.RepeatedContactPredictor`
        (for example ``{"gain": 1.2, "offset": 0.0}``); none for the baseline.
    noise : float
        Standard deviation of the measurement noise. [-]
    additive : callable, optional
        ``f(data) -> array`` added to the truth (an effect outside every candidate).
    """
    from torcreep.diagnosis.diagnose import RepeatedContactPredictor

    data = protocol(kind, n, seed, covariates)
    m = dict(META_DEFAULTS)
    m.update(kind=kind, product=product, **(meta or {}))
    exp = Experiment(kind, m, data, [c for c in data if c in covariates])
    truth = RepeatedContactPredictor(exp).predict(knobs or {})
    if additive is not None:
        truth = truth + additive(data)
    rng = np.random.default_rng(seed + 1000)
    data["mu"] = truth + rng.normal(0.0, noise, n)
    return exp


def write_experiment(exp: Experiment, csv_path, meta_path, product: str | None = None) -> None:
    """Write an experiment as its CSV and TOML files (meta keys at their defaults left out).

    ``product``, if given, is written as the meta's product instead of the experiment's.
    """
    names = list(exp.data)
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(exp.data[n] for n in names)):
            w.writerow([f"{v:.10g}" for v in row])
    meta = {k: v for k, v in exp.meta.items() if v != META_DEFAULTS.get(k) or k in ("kind", "product")}
    if product is not None:
        meta["product"] = product
    with open(meta_path, "wb") as fh:
        tomli_w.dump(meta, fh)


def field_protocol(passes: int = 60, seed: int = 0, covariates=(), every: int = 2,
                   dose: float = 2e-4, spacing_points: int = 3, length: float = 150.0) -> dict:
    """A field survey: every pass measured at every ``spacing_points``-th track point.

    Load 60-120 kN, speed 5-25 m/s and creepage 0.5-5 % vary from pass to pass
    (seeded); ``dose`` is applied before every ``every``-th pass.
    """
    rng = np.random.default_rng(seed)
    dx = 2 * np.pi * DEFAULTS.wheel_radius
    xs = np.arange(0, int(length / dx) + 1, spacing_points) * dx
    Q = rng.choice([60e3, 80e3, 100e3, 120e3], passes)
    v = rng.choice([5.0, 10.0, 18.0, 25.0], passes)
    cx = rng.choice([0.005, 0.01, 0.02, 0.05], passes)
    applied = np.where(np.arange(passes) % every == 0, dose, 0.0)
    cols = {"pass": [], "x": [], "mu": [], "Q": [], "speed": [], "creepage": [], "applied_mass": []}
    temp = 12.0 + 8.0 * np.sin(np.arange(passes) / passes * 2 * np.pi)
    for j in range(passes):
        for x in xs:
            cols["pass"].append(j + 1.0)
            cols["x"].append(x)
            cols["mu"].append(0.0)
            cols["Q"].append(Q[j])
            cols["speed"].append(v[j])
            cols["creepage"].append(cx[j])
            cols["applied_mass"].append(applied[j])
    data = {k: np.array(v_) for k, v_ in cols.items()}
    if "temperature" in covariates:
        data["temperature"] = temp[data["pass"].astype(int) - 1]
    if "humidity" in covariates:
        data["humidity"] = 60.0 + 25.0 * np.sin(data["pass"] * 1.7) + rng.normal(0, 3.0, data["x"].size)
    return data


def make_field_experiment(knobs=None, noise=0.005, seed=1, passes=60, covariates=(),
                          product="FM-A", meta=None) -> Experiment:
    """A field survey whose ``mu`` is the model with ``knobs`` plus seeded noise."""
    from torcreep.diagnosis.field import FieldPredictor

    data = field_protocol(passes, seed, covariates)
    m = dict(META_DEFAULTS)
    m.update(kind="field", product=product, **(meta or {}))
    exp = Experiment("field", m, data, [c for c in data if c in covariates])
    truth = FieldPredictor(exp).predict(knobs or {})
    rng = np.random.default_rng(seed + 1000)
    data["mu"] = truth + rng.normal(0.0, noise, truth.size)
    return exp
