"""Measured data: one CSV per experiment plus a small TOML file of what is fixed.

Kinds and their required columns (SI units; ``mu`` is always the measured
adhesion coefficient, tangential over normal force):

- ``twin-disc``: cycle, mu, creepage, p0 [Pa], speed [m/s], applied_mass [kg]
- ``full-scale``: cycle, mu, Q [N], creepage, speed [m/s], applied_mass [kg]
- ``field``: pass, x [m], mu, Q [N], speed [m/s], creepage, applied_mass [kg per pass]

Any further numeric column (temperature, humidity, ...) is a covariate. The
TOML names ``kind`` and ``product`` and may set geometry and model parameters
with the FMU's names (``wheel_radius``, ``rail_profile_radius``, ``E``, ``nu``,
``mu_clean``, ``polach_kA``, ``polach_kS``, ``polach_A``, ``polach_B``,
``pickup_efficiency``, ``track_length``) plus ``disc_radius``, ``disc_width``
and ``rig_factor`` for the twin-disc; anything not given takes its default.
Every problem is one line naming the column and the file row.
"""

from __future__ import annotations

import csv
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torcreep._validation import read_toml
from torcreep.defaults import DEFAULTS

__all__ = ["KINDS", "META_DEFAULTS", "Experiment", "load_experiment", "read_meta"]

KINDS = {
    "twin-disc": ("cycle", "mu", "creepage", "p0", "speed", "applied_mass"),
    "full-scale": ("cycle", "mu", "Q", "creepage", "speed", "applied_mass"),
    "field": ("pass", "x", "mu", "Q", "speed", "creepage", "applied_mass"),
}
META_DEFAULTS = {
    "kind": None, "product": None, "catalogue": "",
    **{k: getattr(DEFAULTS, k) for k in ("wheel_radius", "rail_profile_radius", "E", "nu",
                                         "mu_clean", "polach_kA", "polach_kS", "polach_A",
                                         "polach_B", "rig_factor")},
    "disc_radius": 0.0235, "disc_width": 0.010,
    "pickup_efficiency": 1.0, "track_length": 0.0, "description": "",
}
# (lowest plausible, highest plausible, hint when outside) per column in SI units
_PLAUSIBLE = {
    "mu": (0.0, 2.0, "the adhesion coefficient T/N lies between 0 and 2"),
    "creepage": (-1.0, 1.0, "creepage is a fraction (0.01 for 1 %), not percent"),
    "p0": (1e7, 1e10, "p0 is in Pa: 1500 MPa is 1.5e9; a value like 1500 is MPa"),
    "speed": (0.0, 200.0, "speed is in m/s"),
    "applied_mass": (0.0, 1e-2, "applied_mass is in kg: 0.05 g is 5e-5; a value like 0.05 is g"),
    "Q": (1e2, 1e6, "Q is in N: 80 kN is 80000; a value like 80 is kN"),
    "x": (0.0, 1e5, "x is in m from the applicator"),
}


@dataclass
class Experiment:
    """A validated measured experiment.

    Attributes
    ----------
    kind : str
        ``twin-disc``, ``full-scale`` or ``field``.
    meta : dict
        The TOML values merged over :data:`META_DEFAULTS`.
    data : dict of ndarray
        Every column, required and covariate, by name (SI units).
    covariates : list of str
        The extra numeric columns.
    path : Path
        The CSV file.
    """

    kind: str
    meta: dict
    data: dict
    covariates: list
    path: Path = field(default_factory=Path)

    @property
    def index_name(self) -> str:
        return "pass" if self.kind == "field" else "cycle"

    def __len__(self) -> int:
        return len(self.data["mu"])


def read_meta(path) -> dict:
    """Read and check the experiment's TOML file."""
    path = Path(path)
    doc = read_toml(path, "meta")
    unknown = sorted(set(doc) - set(META_DEFAULTS))
    if unknown:
        guess = difflib.get_close_matches(unknown[0], META_DEFAULTS, n=1)
        raise ValueError(f"{path}: unknown key '{unknown[0]}'"
                         + (f" (did you mean '{guess[0]}'?)" if guess else ""))
    meta = dict(META_DEFAULTS)
    meta.update(doc)
    if meta["kind"] not in KINDS:
        raise ValueError(f"{path}: kind = {meta['kind']!r} is not one of {', '.join(KINDS)}")
    if not isinstance(meta["product"], str) or not meta["product"]:
        raise ValueError(f"{path}: product is missing (a catalogue name such as 'FM-A')")
    for key, default in META_DEFAULTS.items():
        if isinstance(default, float) and not isinstance(meta[key], (int, float)) or \
                isinstance(meta[key], bool):
            raise ValueError(f"{path}: {key} = {meta[key]!r} is not a number")
    return meta


def load_experiment(csv_path, meta_path) -> Experiment:
    """Read, check and return a measured experiment.

    Raises
    ------
    ValueError
        One line naming the column and the row (file line) of the first problem:
        a missing or unknown column, a non-numeric value, unsorted or duplicate
        cycles or passes, or a value in the wrong unit where that can be told.
    """
    meta = read_meta(meta_path)
    kind = meta["kind"]
    required = KINDS[kind]
    path = Path(csv_path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise ValueError(f"data = '{path}' does not exist") from None
    if not rows:
        raise ValueError(f"{path}: the file is empty")
    header = [h.strip() for h in rows[0]]
    for i, name in enumerate(header):
        if not name:
            raise ValueError(f"{path}: column {i + 1} has no name (row 1)")
        if header.count(name) > 1:
            raise ValueError(f"{path}: column '{name}' appears twice (row 1)")
    missing = [c for c in required if c not in header]
    if missing:
        extra = [h for h in header if h not in required]
        guess = difflib.get_close_matches(missing[0], extra, n=1, cutoff=0.6)
        hint = f"; unknown column '{guess[0]}' looks like it" if guess else ""
        raise ValueError(f"{path}: column '{missing[0]}' is missing (row 1; {kind} needs "
                         f"{', '.join(required)}){hint}")
    if len(rows) < 2:
        raise ValueError(f"{path}: no data rows")
    cols: dict[str, list] = {h: [] for h in header}
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}: row {r} has {len(row)} values for {len(header)} columns")
        for name, text in zip(header, row):
            try:
                v = float(text)
            except ValueError:
                raise ValueError(f"{path}: column '{name}' row {r}: {text.strip()!r} is not a "
                                 "number") from None
            if not math.isfinite(v):
                raise ValueError(f"{path}: column '{name}' row {r}: {text.strip()!r} is not a "
                                 "finite number")
            cols[name].append(v)
    data = {k: np.array(v) for k, v in cols.items()}
    _check_index(path, kind, data)
    for name, (lo, hi, hint) in _PLAUSIBLE.items():
        if name not in data or name not in required:
            continue
        bad = np.nonzero((data[name] < lo) | (data[name] > hi))[0]
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{path}: column '{name}' row {i + 2}: {data[name][i]:g} is outside "
                             f"{lo:g}-{hi:g} ({hint})")
    covariates = [h for h in header if h not in required]
    return Experiment(kind=kind, meta=meta, data=data, covariates=covariates, path=path)


def _check_index(path, kind, data):
    idx_name = "pass" if kind == "field" else "cycle"
    idx = data[idx_name]
    frac = np.nonzero(idx != np.round(idx))[0]
    if frac.size:
        raise ValueError(f"{path}: column '{idx_name}' row {frac[0] + 2}: {idx[frac[0]]:g} is not a "
                         "whole number")
    if kind == "field":
        d_pass = np.diff(idx)
        bad = np.nonzero(d_pass < 0)[0]
        if bad.size:
            i = bad[0] + 1
            raise ValueError(f"{path}: column 'pass' row {i + 2}: {idx[i]:g} follows {idx[i - 1]:g} "
                             "(passes must not decrease)")
        same = d_pass == 0
        dx = np.diff(data["x"])
        bad = np.nonzero(same & (dx <= 0))[0]
        if bad.size:
            i = bad[0] + 1
            word = "repeats" if dx[bad[0]] == 0 else "follows"
            raise ValueError(f"{path}: column 'x' row {i + 2}: {data['x'][i]:g} {word} "
                             f"{data['x'][i - 1]:g} within pass {idx[i]:g} (x must increase)")
        if idx[0] < 1:
            raise ValueError(f"{path}: column 'pass' row 2: {idx[0]:g} (passes count from 1)")
        return
    d = np.diff(idx)
    bad = np.nonzero(d <= 0)[0]
    if bad.size:
        i = bad[0] + 1
        word = "repeats" if d[bad[0]] == 0 else "follows"
        raise ValueError(f"{path}: column 'cycle' row {i + 2}: {idx[i]:g} {word} {idx[i - 1]:g} "
                         "(cycles must increase)")
    if idx[0] < 0:
        raise ValueError(f"{path}: column 'cycle' row 2: {idx[0]:g} is negative")
