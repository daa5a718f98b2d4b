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

Logs as they come (:func:`load_experiment`):

- the delimiter is detected (``,`` ``;`` tab ``|`` or spaces; a decimal comma
  with ``;``), and named in the message when a column is still missing;
- a row of units below the header (or ``name [unit]`` in the header) is read
  and converted to SI where the unit is known (MPa, kN, km/h, rpm, g, %, ...);
- rigs may give ``time`` [s] or ``revolutions`` instead of ``cycle``: cycles
  are counted from the speed and the disc (twin-disc) or wheel radius;
- missing values (empty, NaN, NA) are an error, or with ``drop_missing`` the
  row is left out of the fit and listed (:attr:`Experiment.dropped`);
- plausibility ranges per rig kind: a twin-disc at 150 m/s is refused with a
  hint, values outside the usual range give a warning (:attr:`Experiment.warnings`);
- applications may come in their own file (:func:`read_applications`) with
  the weighing uncertainty; an event between logged cycles is simulated at
  its own cycle and warned about, never dropped silently.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torcreep._units import unit_factor
from torcreep._validation import read_toml
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError
from torcreep.physics.polach import check_slope_reductions

__all__ = ["KINDS", "META_DEFAULTS", "Experiment", "load_experiment", "read_meta",
           "survey_lanes", "read_applications", "INDEX_ALTERNATIVES", "UNITS", "SI_UNITS",
           "MISSING_TOKENS"]

KINDS = {
    "twin-disc": ("cycle", "mu", "creepage", "p0", "speed", "applied_mass"),
    "full-scale": ("cycle", "mu", "Q", "creepage", "speed", "applied_mass"),
    "field": ("pass", "x", "mu", "Q", "speed", "creepage", "applied_mass"),
}
#: Rig logs may count load cycles by one of these instead of ``cycle``.
INDEX_ALTERNATIVES = {"cycle": ("revolutions", "time")}
META_DEFAULTS = {
    "kind": None, "product": None, "catalogue": "",
    **{k: getattr(DEFAULTS, k) for k in ("wheel_radius", "rail_profile_radius", "E", "nu",
                                         "mu_clean", "polach_kA", "polach_kS", "polach_A",
                                         "polach_B", "rig_factor")},
    "disc_radius": 0.0235, "disc_width": 0.010,
    "pickup_efficiency": 1.0, "track_length": 0.0, "description": "",
    # field surveys: the lateral layout (lanes, edge transfer; docs/measured.md): a TOML
    # file as for `torcreep field --layout`, or [track] (and [lanes]) tables here
    "layout": "", "track": None, "lanes": None,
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
# per kind: column -> (hard low, hard high, hint) refused outside, and (usual low, usual high)
# warned outside. Sources: SUROS rolls at 400 rpm on 47 mm discs (0.98 m/s, R21); full-scale
# rigs reach tens of m/s; 120 m/s is 432 km/h, above any service speed.
_PLAUSIBLE_KIND = {
    "twin-disc": {
        "speed": ((0.0, 30.0, "a twin-disc rolls at about 0.1-10 m/s (SUROS: 400 rpm on 23.5 mm "
                   "discs is 0.98 m/s); a value like 150 is rpm or km/h: give m/s, or a units "
                   "row with 'rpm' or 'km/h'"), (0.0, 10.0)),
        "p0": (None, (3e8, 3e9)),
        "creepage": (None, (-0.2, 0.2)),
    },
    "full-scale": {
        "speed": ((0.0, 60.0, "a full-scale rig runs up to about 40 m/s; a value above 60 is "
                   "km/h: give m/s, or a units row with 'km/h'"), (0.0, 40.0)),
        "Q": (None, (5e3, 3e5)),
        "creepage": (None, (-0.2, 0.2)),
    },
    "field": {
        "speed": ((0.0, 120.0, "120 m/s is 432 km/h; a larger value is km/h: give m/s, or a "
                   "units row with 'km/h'"), (0.0, 90.0)),
        "Q": (None, (1e4, 3e5)),
        "creepage": (None, (-0.2, 0.2)),
    },
}
#: Units accepted per column: the unit as written (lower case, no spaces) -> the unit in
#: torcreep._units' syntax, whose factor to the column's SI unit (:data:`SI_UNITS`) that
#: parser gives. ``rpm`` (None) is converted with the disc (twin-disc) or wheel radius;
#: covariates keep their own unit.
_PLAIN = {"": "", "-": "", "1": ""}
_MASS = {"kg": "kg", "g": "g", "mg": "mg"}
UNITS = {
    "mu": _PLAIN,
    "creepage": _PLAIN | {"%": "%"},
    "p0": {"pa": "Pa", "kpa": "kPa", "mpa": "MPa", "gpa": "GPa", "n/mm2": "N/mm**2",
           "n/mm^2": "N/mm**2", "n/mm²": "N/mm**2"},
    "Q": {"n": "N", "kn": "kN", "mn": "MN"},
    "speed": {"m/s": "m/s", "km/h": "km/h", "mm/s": "mm/s", "rpm": None},
    "applied_mass": _MASS, "mass": _MASS, "mass_uncertainty": _MASS,
    "x": {"m": "m", "km": "km"},
    "cycle": _PLAIN | {"cycles": ""},
    "pass": _PLAIN | {"passes": ""},
    "revolutions": _PLAIN | {"rev": "", "revs": "", "revolutions": ""},
    "time": {"s": "s", "ms": "ms", "min": "min", "h": "h"},
}
#: The SI unit of each column of :data:`UNITS`.
SI_UNITS = {"mu": "", "creepage": "", "p0": "Pa", "Q": "N", "speed": "m/s", "applied_mass": "kg",
            "mass": "kg", "mass_uncertainty": "kg", "x": "m", "cycle": "", "pass": "",
            "revolutions": "", "time": "s"}
#: Values read as missing (case-insensitive, after stripping).
MISSING_TOKENS = frozenset({"", "nan", "-nan", "na", "n/a", "#n/a", "null", "none", "missing"})
_DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab", "|": "'|'", " ": "space"}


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
    fit_rows : ndarray of bool or None
        Rows used in the fit (None: all); rows with a missing value are False
        under ``drop_missing``.
    file_rows : ndarray of int or None
        The file line of each row (header = 1), for messages and reports.
    dropped : list of dict
        Rows left out: ``{"row": file line, "columns": [...], "action": ...}``.
    warnings : list of str
        Implausible but accepted values, events between logged cycles, ...
    notes : list of str
        How the file was read (delimiter, units converted, cycles from time).
    applications : dict or None
        From an applications file: ``cycle`` (or ``pass``), ``mass`` [kg],
        ``uncertainty`` [kg, one standard deviation]; None: the
        ``applied_mass`` column.
    index_source : str
        ``cycle``, ``revolutions``, ``time`` or ``pass``: what the log counted.
    """

    kind: str
    meta: dict
    data: dict
    covariates: list
    path: Path = field(default_factory=Path)
    fit_rows: np.ndarray | None = None
    file_rows: np.ndarray | None = None
    dropped: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    applications: dict | None = None
    index_source: str = ""

    @property
    def index_name(self) -> str:
        return "pass" if self.kind == "field" else "cycle"

    def __len__(self) -> int:
        return len(self.data["mu"])

    @property
    def use(self) -> np.ndarray:
        """Boolean mask of the rows the fit uses (all rows unless some were left out)."""
        if self.fit_rows is None:
            return np.ones(len(self), dtype=bool)
        return np.asarray(self.fit_rows, dtype=bool)

    def file_row(self, i: int) -> int:
        """File line of row ``i`` (header = line 1)."""
        return int(self.file_rows[i]) if self.file_rows is not None else int(i) + 2


def read_meta(path) -> dict:
    """Read and check the experiment's TOML file."""
    path = Path(path)
    doc = read_toml(path, "meta")
    unknown = sorted(set(doc) - set(META_DEFAULTS))
    if unknown:
        guess = difflib.get_close_matches(unknown[0], META_DEFAULTS, n=1)
        raise TorcreepInputError(f"{path}: unknown key '{unknown[0]}'"
                                 + (f" (did you mean '{guess[0]}'?)" if guess else ""))
    meta = dict(META_DEFAULTS)
    meta.update(doc)
    if meta["kind"] not in KINDS:
        raise TorcreepInputError(f"{path}: kind = {meta['kind']!r} is not one of {', '.join(KINDS)}")
    if not isinstance(meta["product"], str) or not meta["product"]:
        raise TorcreepInputError(f"{path}: product is missing (a catalogue name such as 'FM-A')")
    for key, default in META_DEFAULTS.items():
        if isinstance(default, float) and not isinstance(meta[key], (int, float)) or \
                isinstance(meta[key], bool):
            raise TorcreepInputError(f"{path}: {key} = {meta[key]!r} is not a number")
    try:  # Polach's kS <= kA (the ranges are checked where the parameters are built)
        check_slope_reductions(meta["polach_kA"], meta["polach_kS"], ("polach_kA", "polach_kS"))
    except ValueError as exc:
        raise TorcreepInputError(f"{path}: {exc}") from None
    if meta["layout"] or meta["track"] is not None or meta["lanes"] is not None:
        if meta["layout"]:
            if not isinstance(meta["layout"], str):
                raise TorcreepInputError(f"{path}: layout = {meta['layout']!r} is not a file name")
            meta["layout"] = str((path.parent / meta["layout"]).resolve())
        survey_lanes(meta, where=str(path))  # a bad layout is refused here, naming the file
    return meta


def survey_lanes(meta: dict, where: str = "meta"):
    """The lateral model a survey's meta names, or None (the report's one-lane model).

    Parameters
    ----------
    meta : dict
        The survey's meta values: ``layout`` (a TOML file with a ``[track]``
        table or its keys at the top, and optionally ``[lanes]``: the format
        of ``torcreep field --layout``; in a meta file absolute or relative to
        the meta file, which :func:`read_meta` resolves before calling this; a
        path given here directly is opened as it is), or ``track`` (rail, wander [m], seed, segments) and
        ``lanes`` (head_width [m], lane_width [m], edge_share [-]) tables.
        A ``[lanes]`` table given beside a layout file wins over the file's.
    where : str
        The file named in messages.

    Returns
    -------
    torcreep.sim.lateral.Lanes or None
    """
    from torcreep.sim.lateral import Lanes

    track, lanes = meta.get("track"), meta.get("lanes")
    if meta.get("layout"):
        if track is not None:
            raise TorcreepInputError(f"{where}: give the layout as a file (layout) or as a [track] "
                                     "table, not both")
        doc = read_toml(meta["layout"], "layout")
        where = str(meta["layout"])
        track = doc.get("track", {k: v for k, v in doc.items() if k != "lanes"})
        if lanes is None:
            lanes = doc.get("lanes")
    if track is None and lanes is None:
        return None
    track = dict(track or {})
    track.pop("length", None)  # the survey's track length is its own (track_length)
    return Lanes.from_table(lanes, where, track)


# --- reading a table ----------------------------------------------------------------------

def _detect_delimiter(path: Path, first_line: str) -> str:
    """The delimiter of a CSV file from its header line."""
    counts = {d: first_line.count(d) for d in (",", ";", "\t", "|")}
    best = max(counts, key=counts.get)
    if counts[best] > 0:
        return best
    if len(first_line.split()) > 1:
        return " "
    return ","


def _split_header_unit(name: str) -> tuple[str, str | None]:
    """``'p0 [MPa]'`` or ``'p0 (MPa)'`` -> ('p0', 'MPa'); a plain name -> (name, None)."""
    m = re.fullmatch(r"\s*([^\[\(]+?)\s*[\[\(]\s*([^\]\)]*)\s*[\]\)]\s*", name)
    if m:
        return m.group(1).strip(), m.group(2).strip()
    return name.strip(), None


def _parse_number(text: str, decimal_comma: bool) -> float:
    t = text.strip()
    if decimal_comma and "," in t and "." not in t:
        t = t.replace(",", ".")
    return float(t)


def _is_missing(text: str) -> bool:
    return text.strip().strip('"').lower() in MISSING_TOKENS


def _read_table(path: Path, what: str = "data"):
    """Header, unit per column (or None), data rows (text) with their file lines, notes."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise TorcreepInputError(f"{what} = '{path}' does not exist") from None
    except UnicodeDecodeError:
        raise TorcreepInputError(f"{path}: not a text (UTF-8) file") from None
    lines = text.splitlines()
    while lines and not lines[0].strip():
        lines.pop(0)
    if not lines:
        raise TorcreepInputError(f"{path}: the file is empty")
    delim = _detect_delimiter(path, lines[0])
    notes = []
    if delim == " ":
        rows = [ln.split() for ln in lines]
    else:
        rows = list(csv.reader(lines, delimiter=delim))
    if delim != ",":
        notes.append(f"read as {_DELIMITERS[delim]}-separated ('{delim}')")
    raw_header = [h.strip() for h in rows[0]]
    header, units = [], []
    for h in raw_header:
        name, unit = _split_header_unit(h)
        header.append(name)
        units.append(unit)
    if len(header) == 1 and header[0]:
        raise TorcreepInputError(f"{path}: row 1 has one column '{header[0]}': no delimiter found "
                                 "(accepted: comma, semicolon, tab, '|' or spaces)")
    for i, name in enumerate(header):
        if not name:
            raise TorcreepInputError(f"{path}: column {i + 1} has no name (row 1)")
        if header.count(name) > 1:
            raise TorcreepInputError(f"{path}: column '{name}' appears twice (row 1)")
    body = [(r, row) for r, row in enumerate(rows[1:], start=2) if any(c.strip() for c in row)]
    decimal_comma = delim == ";"
    if body and _looks_like_unit_row(body[0][1], decimal_comma):
        r, row = body.pop(0)
        cells = list(row) + [""] * (len(header) - len(row))
        units = [u if u is not None else c.strip().strip("[]()").strip()
                 for u, c in zip(units, cells)]
        notes.append(f"row {r} read as units")
    return header, units, body, notes, delim, decimal_comma


def _looks_like_unit_row(row, decimal_comma) -> bool:
    cells = [c.strip() for c in row]
    if not any(cells):
        return False
    for c in cells:
        if not c:
            continue
        try:
            _parse_number(c, decimal_comma)
            return False
        except ValueError:
            pass
        if c.lower() in MISSING_TOKENS - {""}:
            return False
    return True


def _unit_factor(path, name, unit, meta, kind):
    """SI factor of ``unit`` for column ``name`` (None: no unit given)."""
    if unit is None:
        return 1.0, None
    accepted = UNITS.get(name)
    if accepted is None:
        return 1.0, None  # a covariate keeps its unit
    key = unit.strip().lower().replace(" ", "")
    if key not in accepted:
        shown = ", ".join(k if k else "(none)" for k in accepted)
        raise TorcreepInputError(f"{path}: column '{name}': unit '{unit}' is not one of {shown} "
                                 "(units given below the header or in brackets)")
    if accepted[key] is None:  # rpm
        radius = meta["disc_radius"] if kind == "twin-disc" else meta["wheel_radius"]
        f = 2.0 * math.pi * radius / 60.0
        return f, f"speed in rpm converted to m/s with radius {radius:g} m"
    f = unit_factor(accepted[key], SI_UNITS[name])  # the one units parser's factor
    if f != 1.0:
        return f, f"{name} in {unit} converted to SI (x {f:g})"
    return f, None


def _columns(path, header, units, body, decimal_comma, meta, kind):
    """Numeric columns (NaN where missing) and, per row, the names of missing columns."""
    n = len(header)
    cols = {h: np.full(len(body), np.nan) for h in header}
    missing: list[list[str]] = [[] for _ in body]
    for k, (r, row) in enumerate(body):
        if len(row) != n:
            raise TorcreepInputError(f"{path}: row {r} has {len(row)} values for {n} columns")
        for name, text in zip(header, row):
            if _is_missing(text):
                missing[k].append(name)
                continue
            try:
                v = _parse_number(text, decimal_comma)
            except ValueError:
                raise TorcreepInputError(f"{path}: column '{name}' row {r}: {text.strip()!r} is not a "
                                         "number") from None
            if not math.isfinite(v):
                raise TorcreepInputError(f"{path}: column '{name}' row {r}: {text.strip()!r} is not a "
                                         "finite number")
            cols[name][k] = v
    notes = []
    for name, unit in zip(header, units):
        f, note = _unit_factor(path, name, unit, meta, kind)
        if f != 1.0:
            cols[name] = cols[name] * f
        if note:
            notes.append(note)
    return cols, missing, notes


def read_applications(path, meta: dict, kind: str) -> tuple[dict, list]:
    """An applications table: one row per application of product.

    Columns: ``cycle`` (rigs; or ``revolutions`` or ``time`` [s], as in the
    log) or ``pass`` (field), ``mass`` [kg] (or ``applied_mass``), and
    optionally ``mass_uncertainty`` [kg], the weighing's standard deviation.
    A units row is accepted as in the log.

    Returns
    -------
    (table, notes) : dict of ndarray, list of str
        ``{index: ..., "mass": ..., "uncertainty": ...}`` and how it was read.
    """
    path = Path(path)
    header, units, body, notes, _, decimal_comma = _read_table(path, "applications")
    header = ["mass" if h == "applied_mass" else h for h in header]
    index_names = ("pass",) if kind == "field" else ("cycle",) + INDEX_ALTERNATIVES["cycle"]
    idx = [h for h in header if h in index_names]
    if len(idx) != 1 or "mass" not in header:
        raise TorcreepInputError(f"{path}: an applications file needs one of {', '.join(index_names)} "
                                 f"and 'mass' [kg] (optional 'mass_uncertainty' [kg]); it has "
                                 f"{', '.join(header)}")
    if not body:
        raise TorcreepInputError(f"{path}: no applications")
    cols, missing, unit_notes = _columns(path, header, units, body, decimal_comma, meta, kind)
    for k, (r, _) in enumerate(body):
        if missing[k]:
            raise TorcreepInputError(f"{path}: column '{missing[k][0]}' row {r}: the value is missing")
    mass = cols["mass"]
    unc = cols.get("mass_uncertainty", np.zeros(len(body)))
    for name, v in (("mass", mass), ("mass_uncertainty", unc)):
        bad = np.nonzero((v < 0) | (v > 1e-2))[0]
        if bad.size:
            i = int(bad[0])
            raise TorcreepInputError(f"{path}: column '{name}' row {body[i][0]}: {v[i]:g} is outside "
                                     "0-0.01 (masses are in kg: 0.05 g is 5e-5; a value like 0.05 is g)")
    return {idx[0]: cols[idx[0]], "mass": mass, "uncertainty": unc,
            "file_rows": np.array([r for r, _ in body])}, notes + unit_notes


# --- the experiment -----------------------------------------------------------------------

def load_experiment(csv_path, meta_path, *, drop_missing: bool = False,
                    applications=None) -> Experiment:
    """Read, check and return a measured experiment.

    Parameters
    ----------
    csv_path, meta_path : path
        The log (CSV) and what is fixed (TOML).
    drop_missing : bool
        Leave rows with a missing value out of the fit (listed in
        :attr:`Experiment.dropped`) instead of refusing the file. Their
        conditions are held from the row before (rigs) or taken from the
        pass's other rows (field), so the simulation keeps every cycle; a
        missing ``applied_mass`` counts as no application, with a warning.
    applications : path, optional
        An applications file (:func:`read_applications`) instead of the
        ``applied_mass`` column.

    Raises
    ------
    ValueError
        One line naming the column and the row (file line) of the first problem:
        a missing or unknown column, a non-numeric value, unsorted or duplicate
        cycles or passes, or a value in the wrong unit where that can be told.
    """
    meta = read_meta(meta_path)
    kind = meta["kind"]
    path = Path(csv_path)
    header, units, body, notes, delim, decimal_comma = _read_table(path)
    required = list(KINDS[kind])
    index_source = required[0]
    if kind != "field" and "cycle" not in header:
        alt = [h for h in INDEX_ALTERNATIVES["cycle"] if h in header]
        if len(alt) > 1:
            raise TorcreepInputError(f"{path}: columns '{alt[0]}' and '{alt[1]}' both count cycles "
                                     "(row 1); keep one")
        if alt:
            index_source = alt[0]
            required[0] = alt[0]
    if applications is not None and "applied_mass" not in header:
        required.remove("applied_mass")
    missing_cols = [c for c in required if c not in header]
    if missing_cols:
        extra = [h for h in header if h not in required]
        guess = difflib.get_close_matches(missing_cols[0], extra, n=1, cutoff=0.6)
        hint = f"; unknown column '{guess[0]}' looks like it" if guess else ""
        read_as = "" if delim == "," else f"; read as {_DELIMITERS[delim]}-separated"
        needs = list(KINDS[kind])
        alts = "" if missing_cols[0] != "cycle" else " (or revolutions or time instead of cycle)"
        raise TorcreepInputError(f"{path}: column '{missing_cols[0]}' is missing (row 1; {kind} needs "
                                 f"{', '.join(needs)}{alts}{read_as}){hint}")
    if not body:
        raise TorcreepInputError(f"{path}: no data rows")
    cols, missing, unit_notes = _columns(path, header, units, body, decimal_comma, meta, kind)
    notes += unit_notes
    file_rows = np.array([r for r, _ in body], dtype=np.int64)
    exp_warnings: list[str] = []
    dropped: list[dict] = []
    index_col = required[0]
    # rows with a missing value
    any_missing = [k for k, m in enumerate(missing) if m]
    if any_missing and not drop_missing:
        k = any_missing[0]
        name = missing[k][0]
        text = body[k][1][header.index(name)].strip()
        shown = "no value" if not text else f"{text!r} is missing"
        raise TorcreepInputError(f"{path}: column '{name}' row {file_rows[k]}: {shown} (--drop-missing "
                                 "leaves such rows out of the fit and lists them in the report)")
    keep = np.ones(len(body), dtype=bool)  # rows kept in the data at all
    fit = np.ones(len(body), dtype=bool)  # rows used in the fit
    position_cols = [index_col] + (["x"] if kind == "field" else [])
    for k in any_missing:
        cols_k = missing[k]
        if any(c in position_cols for c in cols_k):
            keep[k] = False
            fit[k] = False
            action = f"removed ({', '.join(c for c in cols_k if c in position_cols)} unknown)"
            am = cols.get("applied_mass")
            if am is not None and np.isfinite(am[k]) and am[k] > 0:
                exp_warnings.append(f"row {file_rows[k]}: an application of {am[k]:g} kg is lost: "
                                    f"its {index_col} is missing")
        else:
            fit[k] = False
            action = "left out of the fit"
            if "applied_mass" in cols_k:
                exp_warnings.append(f"row {file_rows[k]}: applied_mass is missing: taken as no "
                                    "application")
        dropped.append({"row": int(file_rows[k]), "columns": list(cols_k), "action": action})
    if not keep.all():
        cols = {h: v[keep] for h, v in cols.items()}
        file_rows, fit = file_rows[keep], fit[keep]
    if len(file_rows) == 0:
        raise TorcreepInputError(f"{path}: no data rows with a {index_col}")
    data = cols
    # cycles from time stamps or revolution counts
    if kind != "field" and index_source != "cycle":
        data, file_rows, fit, more = _cycles_from(path, kind, meta, data, file_rows, fit,
                                                  index_source, header)
        notes += more
    _fill_missing(kind, data, header, required, fit)
    _check_index(path, kind, data, file_rows)
    for name, (lo, hi, hint) in _PLAUSIBLE.items():
        if name not in data or name not in required:
            continue
        v = data[name]
        bad = np.nonzero((v < lo) | (v > hi))[0]
        if bad.size:
            i = int(bad[0])
            raise TorcreepInputError(f"{path}: column '{name}' row {file_rows[i]}: {v[i]:g} is outside "
                                     f"{lo:g}-{hi:g} ({hint})")
    for name, (hard, usual) in _PLAUSIBLE_KIND[kind].items():
        if name not in data:
            continue
        v = data[name]
        if hard is not None:
            lo, hi, hint = hard
            bad = np.nonzero((v < lo) | (v > hi))[0]
            if bad.size:
                i = int(bad[0])
                raise TorcreepInputError(f"{path}: column '{name}' row {file_rows[i]}: {v[i]:g} is outside "
                                         f"{lo:g}-{hi:g} for a {kind} ({hint})")
        lo, hi = usual
        bad = np.nonzero((v < lo) | (v > hi))[0]
        if bad.size:
            i = int(bad[0])
            exp_warnings.append(f"column '{name}': {bad.size} rows outside the usual {lo:g}-{hi:g} "
                                f"for a {kind} (first: row {file_rows[i]}, {v[i]:g}); check the "
                                "unit")
    skip = set(required) | set(INDEX_ALTERNATIVES["cycle"]) | {"cycle"}
    covariates = [h for h in header if h not in skip]
    exp = Experiment(kind=kind, meta=meta, data=data, covariates=covariates, path=path,
                     fit_rows=None if fit.all() else fit, file_rows=file_rows, dropped=dropped,
                     warnings=exp_warnings, notes=notes, index_source=index_source)
    if applications is not None:
        _attach_applications(exp, Path(applications), header)
    return exp


def _fill_missing(kind, data, header, required, fit):
    """Give rows left out of the fit usable conditions for the simulation."""
    if fit.all():
        return
    for name in header:
        v = data[name]
        bad = ~np.isfinite(v)
        if not bad.any() or name == "mu":
            continue
        if kind == "field" and name in ("Q", "speed", "creepage", "applied_mass"):
            passes = data["pass"]  # a pass's conditions from its other rows
            for i in np.nonzero(bad)[0]:
                same = np.nonzero((passes == passes[i]) & np.isfinite(v))[0]
                if same.size:
                    v[i] = v[same[0]]
            bad = ~np.isfinite(v)
        if name == "applied_mass":
            v[bad] = 0.0
            continue
        good = np.nonzero(~bad)[0]
        if good.size == 0:
            raise TorcreepInputError(f"column '{name}' has no values")
        # hold the previous row's value (the first rows take the first value given)
        idx = np.maximum.accumulate(np.where(~bad, np.arange(v.size), -1))
        idx = np.where(idx < 0, good[0], idx)
        data[name] = v[idx]


def _cycles_from(path, kind, meta, data, file_rows, fit, source, header):
    """Load cycles from time stamps or revolution counts; rows in one cycle are merged."""
    notes = []
    t = data[source]
    d = np.diff(t)
    bad = np.nonzero(d < 0)[0]
    if bad.size:
        i = bad[0] + 1
        raise TorcreepInputError(f"{path}: column '{source}' row {file_rows[i]}: {t[i]:g} follows "
                                 f"{t[i - 1]:g} ({source} must not decrease)")
    if source == "revolutions":
        cyc = np.floor(t - t[0] + 1e-6)  # a revolution counted to 1e-6 is complete
        notes.append("cycles from revolution counts (one load cycle per revolution)")
    else:
        radius = meta["disc_radius"] if kind == "twin-disc" else meta["wheel_radius"]
        v = data["speed"]
        v = np.where(np.isfinite(v), v, 0.0)
        turns = np.concatenate([[0.0], np.cumsum(v[:-1] * d / (2.0 * math.pi * radius))])
        cyc = np.floor(turns + 1e-6)  # time stamps printed to 10 digits
        notes.append(f"cycles from time stamps: speed / (2 pi x {radius:g} m) revolutions per "
                     f"second, the {'disc' if kind == 'twin-disc' else 'wheel'} radius")
    data = dict(data)
    data["cycle"] = cyc
    same = np.concatenate([[False], np.diff(cyc) == 0])
    if same.any():
        group = np.cumsum(~same) - 1
        first = np.nonzero(~same)[0]
        merged = {}
        for name, v in data.items():
            if name in ("mu",) or (name not in KINDS[kind] and name not in ("cycle", source)):
                w = np.isfinite(v) & (fit if name == "mu" else True)
                s = np.bincount(group, np.where(w, v, 0.0))
                c = np.bincount(group, w.astype(float))
                merged[name] = np.where(c > 0, s / np.maximum(c, 1), np.nan)
            elif name == "applied_mass":
                merged[name] = np.bincount(group, np.where(np.isfinite(v), v, 0.0))
            else:
                merged[name] = v[first]
        fit_m = np.bincount(group, fit.astype(float)) > 0
        notes.append(f"{int(same.sum())} rows share a load cycle with the row before (the log "
                     "samples faster than once a revolution): merged, mu and covariates "
                     "averaged, applications added")
        data, file_rows, fit = merged, file_rows[first], fit_m
    return data, file_rows, fit, notes


def _attach_applications(exp: Experiment, path: Path, header):
    """Place an applications file's events on the simulated cycles or passes (warn, never drop)."""
    table, notes = read_applications(path, exp.meta, exp.kind)
    exp.notes += [f"applications file {path.name}: {n}" for n in notes]
    d = exp.data
    if "applied_mass" in header and np.any(d["applied_mass"] > 0):
        raise TorcreepInputError(f"{exp.path}: column 'applied_mass' gives applications and so does "
                                 f"'{path}'; use one of them")
    if exp.kind == "field":
        at = table["pass"]
        frac = np.nonzero(at != np.round(at))[0]
        if frac.size:
            raise TorcreepInputError(f"{path}: column 'pass' row {table['file_rows'][frac[0]]}: "
                                     f"{at[frac[0]]:g} is not a whole number")
        P = int(d["pass"].max())
        outside = (at < 1) | (at > P)
        for i in np.nonzero(outside)[0]:
            exp.warnings.append(f"application of {table['mass'][i]:g} kg at pass {at[i]:g} "
                                f"({path.name} row {table['file_rows'][i]}) lies outside the "
                                f"survey's passes 1-{P}: not simulated")
        per_pass = np.zeros(P)
        np.add.at(per_pass, at[~outside].astype(int) - 1, table["mass"][~outside])
        d["applied_mass"] = per_pass[d["pass"].astype(int) - 1]
        exp.applications = {"pass": at[~outside], "mass": table["mass"][~outside],
                            "uncertainty": table["uncertainty"][~outside]}
        return
    # rigs: the event's cycle, from the same counter as the log
    key = next(k for k in ("cycle",) + INDEX_ALTERNATIVES["cycle"] if k in table)
    if key != exp.index_source and not (key == "cycle"):
        raise TorcreepInputError(f"{path}: applications counted by '{key}' but the log by "
                                 f"'{exp.index_source}'; use the same")
    if key == "cycle":
        at = table["cycle"]
    else:
        src = d[exp.index_source]
        at = np.floor(np.interp(table[key], src, d["cycle"]) + 1e-6)
    frac = np.nonzero(at != np.round(at))[0]
    if frac.size:
        raise TorcreepInputError(f"{path}: column 'cycle' row {table['file_rows'][frac[0]]}: "
                                 f"{at[frac[0]]:g} is not a whole number")
    cyc = d["cycle"]
    c0, c1 = cyc[0], cyc[-1]
    logged = np.isin(at, cyc)
    mass, unc, rows = table["mass"], table["uncertainty"], table["file_rows"]
    placed = at.copy()
    for i in np.nonzero(~logged)[0]:
        if at[i] < c0:
            placed[i] = c0
            exp.warnings.append(f"application of {mass[i]:g} kg at cycle {at[i]:g} ({path.name} "
                                f"row {rows[i]}) comes before the log's first cycle {c0:g}: "
                                "simulated at the first cycle")
        elif at[i] > c1:
            placed[i] = np.nan
            exp.warnings.append(f"application of {mass[i]:g} kg at cycle {at[i]:g} ({path.name} "
                                f"row {rows[i]}) comes after the log's last cycle {c1:g}: "
                                "nothing left to predict, not simulated")
        else:
            j = int(np.searchsorted(cyc, at[i]))
            exp.warnings.append(f"application of {mass[i]:g} kg at cycle {at[i]:g} ({path.name} "
                                f"row {rows[i]}) falls between logged cycles {cyc[j - 1]:g} and "
                                f"{cyc[j]:g}: simulated at cycle {at[i]:g}")
    ok = np.isfinite(placed)
    exp.applications = {"cycle": placed[ok], "mass": mass[ok], "uncertainty": unc[ok]}
    row_mass = np.zeros(len(cyc))
    on_row = np.searchsorted(cyc, placed[ok])
    hit = (on_row < len(cyc)) & (cyc[np.minimum(on_row, len(cyc) - 1)] == placed[ok])
    np.add.at(row_mass, on_row[hit], mass[ok][hit])
    d["applied_mass"] = row_mass


def _check_index(path, kind, data, file_rows=None):
    def row(i):
        return int(file_rows[i]) if file_rows is not None else i + 2

    idx_name = "pass" if kind == "field" else "cycle"
    idx = data[idx_name]
    frac = np.nonzero(idx != np.round(idx))[0]
    if frac.size:
        raise TorcreepInputError(f"{path}: column '{idx_name}' row {row(frac[0])}: {idx[frac[0]]:g} is not a "
                                 "whole number")
    if kind == "field":
        d_pass = np.diff(idx)
        bad = np.nonzero(d_pass < 0)[0]
        if bad.size:
            i = bad[0] + 1
            raise TorcreepInputError(f"{path}: column 'pass' row {row(i)}: {idx[i]:g} follows {idx[i - 1]:g} "
                                     "(passes must not decrease)")
        same = d_pass == 0
        dx = np.diff(data["x"])
        bad = np.nonzero(same & (dx <= 0))[0]
        if bad.size:
            i = bad[0] + 1
            word = "repeats" if dx[bad[0]] == 0 else "follows"
            raise TorcreepInputError(f"{path}: column 'x' row {row(i)}: {data['x'][i]:g} {word} "
                                     f"{data['x'][i - 1]:g} within pass {idx[i]:g} (x must increase)")
        if idx[0] < 1:
            raise TorcreepInputError(f"{path}: column 'pass' row {row(0)}: {idx[0]:g} (passes count from 1)")
        return
    d = np.diff(idx)
    bad = np.nonzero(d <= 0)[0]
    if bad.size:
        i = bad[0] + 1
        word = "repeats" if d[bad[0]] == 0 else "follows"
        raise TorcreepInputError(f"{path}: column 'cycle' row {row(i)}: {idx[i]:g} {word} {idx[i - 1]:g} "
                                 "(cycles must increase)")
    if idx[0] < 0:
        raise TorcreepInputError(f"{path}: column 'cycle' row {row(0)}: {idx[0]:g} is negative")
