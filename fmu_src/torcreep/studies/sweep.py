"""Studies of many field scenarios on Dask: sites x products x doses x intervals x traffic x layouts.

A study file (TOML) expands to a list of field scenarios, each one the same
dictionary a scenario file holds (:mod:`torcreep.studies.scenario`), so that
``torcreep field --scenario`` reruns any one of them (``--write-scenarios``).
The scenarios run on a Dask cluster (a LocalCluster on this machine by
default, or an existing scheduler) in tasks of about a second of work each, and
each task's rows are written, as soon as it is done, as one Parquet file of the
results/ dataset. A rerun skips the scenarios whose rows are there (by content
hash); a worker that dies loses only the task in progress (Dask runs it again
elsewhere). A scenario that fails is a
row with its error; it never stops the study.

Study file layout::

    [study]        name, description, base (a scenario file or a built-in name),
                   catalogue (a product catalogue file), density ("1.0 g/ml": for
                   doses by volume; default the catalogue entry's density)
    [base]         a scenario inline: [base.traffic], [base.track], ... (over ``base``)
    [metrics]      zones [[start, end], ...] m, passes [first, last], band [low, high],
                   reach_tolerance (torcreep.studies.metrics)
    [output]       profiles = false | true (the window's passes) | [pass, ...]
    [sites.NAME]   overrides by scenario section: [sites.curve.track] length = 600;
                   [sites.NAME.traffic] keys apply over the traffic mix (a curve's
                   lateral_creepage = 0.004), and load_factor, speed_factor,
                   creepage_factor there scale the mix's per-axle values
    [layouts.NAME] the same, a second axis (e.g. applicator position, geometry)
    [traffic.NAME] a traffic mix: consists + timetable (torcreep.studies.traffic),
                   or a scenario's traffic keys
    [grid]         axes: site, layout, traffic, product, dose, every, and any
                   "section.key" of a scenario ("model.mu_clean"), "product.PARAM"
                   (a Table 7/8 parameter), "traffic.load_factor",
                   "traffic.speed_factor", "traffic.creepage_factor"
    [[scenarios]]  rows with the same keys (and ``name``); the study is every
                   row crossed with the grid (no rows: the grid alone)

Doses: "2 g" or "3 ml" per activation (a volume needs a density), or
"0.3 L per 1000 axles" / "90 g per 1000 axles" (the dose per activation is
then that amount x every / 1000). A plain number is kg per activation.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from torcreep._validation import check_keys, read_toml
from torcreep.errors import TorcreepInputError
from torcreep.studies.metrics import METRICS, MetricSettings
from torcreep.studies.units import parse_density, parse_dose

__all__ = ["AXES", "FACTORS", "ScenarioSpec", "SweepStudy", "SweepReport", "DaskSession", "load_sweep",
           "warm", "threads_pay",
           "sweep_from_dict", "expand", "run_sweep", "run_scenario", "run_batch",
           "read_results", "export_scenario", "RESULT_COLUMNS", "serial_run"]

#: Version of the hashed content; bump when the meaning of a scenario changes.
SCHEMA_VERSION = 1
#: Named axes of a study.
AXES = ("site", "layout", "traffic", "product", "dose", "every")
#: Traffic scale factors a row may set (multiply the mix's per-axle values).
FACTORS = {"traffic.load_factor": "load", "traffic.speed_factor": "speed",
           "traffic.creepage_factor": "creepage"}
_SECTIONS = {"study", "base", "metrics", "output", "sites", "layouts", "traffic", "grid",
             "scenarios"}
_STUDY_KEYS = {"name", "description", "base", "catalogue", "density"}
#: Label columns of a result row (strings), then numbers about the scenario.
_LABELS = ("name", "site", "layout", "traffic", "product", "dose")


def _schema():
    import pyarrow as pa

    fields = [pa.field("hash", pa.string())]
    fields += [pa.field(k, pa.string()) for k in _LABELS]
    fields += [pa.field("dose_kg", pa.float64()), pa.field("every", pa.int64()),
               pa.field("n_axles", pa.int64()), pa.field("track_length_m", pa.float64()),
               pa.field("params", pa.string())]
    fields += [pa.field(k, pa.bool_() if k == "reached" else pa.float64()) for k in METRICS]
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string()),
               pa.field("warnings", pa.string()), pa.field("elapsed_s", pa.float64()),
               pa.field("worker", pa.string())]
    return pa.schema(fields)


#: Columns of a result row, in order.
RESULT_COLUMNS = (("hash",) + _LABELS + ("dose_kg", "every", "n_axles", "track_length_m", "params")
                  + tuple(METRICS) + ("status", "error", "warnings", "elapsed_s", "worker"))


@dataclass
class ScenarioSpec:
    """One scenario of a study, ready to send to a worker.

    Attributes
    ----------
    index : int
        Row number in the study (0-based).
    labels : dict
        The row's axis values as written (and ``name``).
    hash : str
        Content hash of what determines the result (scenario, product
        parameters, density, metric settings, torcreep version).
    payload : dict or None
        What the worker runs; None if the row could not be expanded.
    error : str
        Why the row could not be expanded ("" if it could).
    work : int
        passes x track points, to balance the batches. [-]
    """

    index: int
    labels: dict
    hash: str
    payload: dict | None
    error: str = ""
    work: int = 1


@dataclass
class SweepStudy:
    """A study: its scenarios and the metric settings they share."""

    name: str
    description: str
    specs: list
    settings: MetricSettings
    profiles: object = False
    source: Path | None = None

    def __len__(self):
        return len(self.specs)


@dataclass
class SweepReport:
    """What a run did: counts, time, where the results are.

    ``total`` rows, ``unique`` distinct scenarios; ``skipped`` were done before;
    ``computed`` finished in this run (status "ok" or "error", ``errors`` of them
    "error"); ``failed`` could not be run (the next run tries them again).
    """

    out: Path
    total: int
    unique: int
    skipped: int
    computed: int
    errors: int
    failed: int
    seconds: float
    scheduler: str
    computed_hashes: list = field(default_factory=list)

    def line(self) -> str:
        """One line for the terminal."""
        return (f"{self.total} scenario(s) ({self.unique} distinct): {self.computed} computed, "
                f"{self.skipped} already done, {self.errors} with errors, {self.failed} failed "
                f"to run; {self.seconds:.1f} s on {self.scheduler}")


# --------------------------------------------------------------------------- expansion

def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _hash(obj) -> str:
    return hashlib.sha256(_canonical(obj).encode()).hexdigest()[:32]


@functools.lru_cache(maxsize=256)
def _json_key(key: str) -> str:
    return json.dumps(key)


def _tables(doc: dict) -> dict:
    """A copy of a scenario dictionary down to its tables: the tables are new, their values
    (numbers, text, lists) shared. Expansion changes tables, never a value in place, so
    this is all the copying a row needs (a deepcopy of per-axle traffic lists cost as much
    as simulating a small scenario)."""
    return {k: dict(v) if isinstance(v, dict) else v for k, v in doc.items()}


def _merged(doc: dict) -> dict:
    """The scenario dictionary with every default filled in (no validation: the worker does it)."""
    from torcreep.studies.scenario import DEFAULTS as SCENARIO_DEFAULTS

    out = {}
    for section, table in SCENARIO_DEFAULTS.items():
        out[section] = dict(table)
        if isinstance(doc.get(section), dict):
            out[section].update(doc[section])
    for section in doc:  # unknown sections stay, so the worker's validation names them
        if section not in out:
            out[section] = doc[section]
    return out


def _overlay(doc: dict, over: dict, where: str) -> None:
    for section, table in over.items():
        if section == "description":
            continue
        if not isinstance(table, dict):
            raise TorcreepInputError(f"{where}: '{section}' must be a table of scenario keys "
                                     f"([{where}.{section}])")
        doc.setdefault(section, {}).update(table)  # values shared: never changed in place


def _product_text(product, overrides: dict) -> str:
    """A one-product catalogue (TOML) with ``overrides`` on the product's parameters."""
    import tomli_w

    from torcreep.products import catalogue
    from torcreep.products.catalogue import PRODUCT_KEYS

    entry = {k: float(overrides.get(k, getattr(product, k))) for k in PRODUCT_KEYS}
    for k in getattr(catalogue, "PROPERTY_KEYS", {}):  # density (SI, the [units] default)
        if getattr(product, k, None) is not None:
            entry[k] = float(getattr(product, k))
    entry.update(description=product.description, type=product.type, k_source=product.k_source)
    return tomli_w.dumps({"format": 1, "products": {product.name: entry}})


def _n_points(doc: dict) -> int:
    try:
        r = float(doc["geometry"]["wheel_radius"])
        return int(math.floor(float(doc["track"]["length"]) / (2 * math.pi * r) * (1 + 1e-12))) + 1
    except (TypeError, ValueError, KeyError, ZeroDivisionError):
        return 1


def _n_passes(doc: dict) -> int:
    p = doc.get("traffic", {}).get("passes", 1)
    return p if isinstance(p, int) and not isinstance(p, bool) and p > 0 else 1


class _Context:
    """What every row of a study shares: base, named overrides, catalogue, caches."""

    def __init__(self, doc: dict, base_dir: Path | None, where: str):
        from torcreep.products.catalogue import load_catalogue
        from torcreep.studies.scenario import builtin_scenarios

        self.where = where
        self.base_dir = base_dir
        st = doc.get("study", {})
        base: dict = {}
        if st.get("base"):
            p = self._path(st["base"])
            if not p.exists() and str(st["base"]) in builtin_scenarios():
                p = builtin_scenarios()[str(st["base"])]
            base = read_toml(p, "study.base")
        _overlay(base, doc.get("base", {}), "base")
        base.pop("output", None)
        base.pop("compare", None)
        self.base = base
        cat = st.get("catalogue") or base.get("product", {}).get("catalogue") or None
        self.catalogue = load_catalogue(self._path(cat) if cat else None)
        self.density = parse_density(st["density"], "study.density") if "density" in st else None
        self.sites = doc.get("sites", {})
        self.layouts = doc.get("layouts", {})
        self.traffic_tables = doc.get("traffic", {})
        self._traffic: dict = {}
        self._products: dict = {}
        self._canon: dict = {}  # canonical JSON of the scenario tables seen
        self._metrics: dict = {}  # settings -> their to_dict(), one table for every row
        self._catalogue_text: dict = {}  # ... and of the catalogues

    def _path(self, p) -> Path:
        p = Path(p)
        return p if p.is_absolute() or self.base_dir is None else self.base_dir / p

    def traffic(self, name: str) -> dict:
        from torcreep.studies.traffic import traffic_mix

        if name not in self._traffic:
            self._traffic[name] = traffic_mix(self.traffic_tables[name], self.base_dir,
                                              f"traffic.{name}")
        return dict(self._traffic[name])  # a new table; its values are never changed in place

    def metrics(self, settings: MetricSettings) -> dict:
        """``settings.to_dict()``, one object for all the rows (never changed in place)."""
        if settings not in self._metrics:
            self._metrics[settings] = settings.to_dict()
        return self._metrics[settings]

    def product_text(self, product, overrides: dict) -> str:
        """:func:`_product_text`, once per product and overrides."""
        key = (product.name, _canonical(overrides))
        if key not in self._products:
            self._products[key] = _product_text(product, overrides)
        return self._products[key]

    def payload_hash(self, payload: dict) -> str:
        """:func:`_hash` of a row's payload with the schema and version, the same text
        composed from each scenario table's canonical JSON, made once per distinct table
        (by :func:`_identity`; json's output is compositional) and the catalogue's once."""
        top = {"v": SCHEMA_VERSION, "torcreep": _version(), **payload}
        parts = []
        for k in sorted(top):
            v = top[k]
            if k == "scenario":
                text = "{" + ",".join(f"{_json_key(sec)}:{self._table_text(v[sec])}"
                                      for sec in sorted(v)) + "}"
            elif k == "catalogue":
                if v not in self._catalogue_text:
                    self._catalogue_text[v] = _canonical(v)
                text = self._catalogue_text[v]
            else:
                text = _canonical(v)
            parts.append(f"{_json_key(k)}:{text}")
        return hashlib.sha256(("{" + ",".join(parts) + "}").encode()).hexdigest()[:32]

    def _table_text(self, table) -> str:
        if not isinstance(table, dict):
            return _canonical(table)
        return self._shared(table)[0]

    def _shared(self, table: dict) -> tuple:
        """(canonical JSON, the first table seen equal to ``table``)."""
        key = _identity(table)
        hit = self._canon.get(key)
        if hit is None:  # the table stays referenced: the ids in its key stay its own
            hit = self._canon[key] = (_canonical(table), table)
        return hit

    def share_tables(self, doc: dict) -> None:
        """Make each of a scenario's tables the first one seen equal to it (by
        :func:`_identity`): the rows of a study then share their tables (a study of
        100 000 scenarios holds each distinct table once; a task's pickle sends it once;
        a worker finds a kind by the tables' identity)."""
        for sec, table in doc.items():
            if isinstance(table, dict):
                doc[sec] = self._shared(table)[1]

    def product_density(self, product) -> float | None:
        """The study's density where it states one, else the catalogue entry's. [kg/m^3]"""
        if self.density is not None:
            return self.density
        d = getattr(product, "density", None)
        return float(d) if d else None


def _check_names(rows, ctx: _Context):
    for i, row in enumerate(rows):
        for axis, table, what in (("site", ctx.sites, "sites"), ("layout", ctx.layouts, "layouts"),
                                  ("traffic", ctx.traffic_tables, "traffic")):
            if axis in row and row[axis] not in table:
                raise TorcreepInputError(f"{ctx.where}: row {i}: {axis} = {row[axis]!r} is not defined "
                                         f"([{what}.NAME]; defined: {', '.join(table) or 'none'})")


def _expand_row(i: int, row: dict, ctx: _Context, settings: MetricSettings) -> ScenarioSpec:
    from torcreep.products.catalogue import PRODUCT_KEYS

    labels = {k: row[k] for k in row}
    doc = _tables(ctx.base)
    if "traffic" in row:  # the mix first: a site's [traffic] keys apply over it
        doc["traffic"] = ctx.traffic(row["traffic"])
    for axis, table in (("site", ctx.sites), ("layout", ctx.layouts)):
        if axis in row:
            _overlay(doc, table[row[axis]], f"{axis}s.{row[axis]}")
    factors = {}
    for what in FACTORS.values():  # a site's traffic factors ([sites.curve.traffic] creepage_factor)
        f = doc.get("traffic", {}).pop(f"{what}_factor", None)
        if f is not None:
            if isinstance(f, bool) or not isinstance(f, (int, float)) or f < 0:
                raise TorcreepInputError(f"traffic.{what}_factor = {f!r} is outside the accepted range >= 0")
            factors[what] = float(f)
    if "product" in row:
        doc.setdefault("product", {})["name"] = row["product"]
    if "every" in row:
        doc.setdefault("application", {})["every"] = row["every"]
    overrides = {}
    for key, value in row.items():
        if key in AXES or key == "name":
            continue
        if key in FACTORS:
            factors[FACTORS[key]] = factors.get(FACTORS[key], 1.0) * value \
                if isinstance(value, (int, float)) and not isinstance(value, bool) else value
            continue
        section, _, name = key.partition(".")
        if section == "product" and name in PRODUCT_KEYS:
            overrides[name] = value
        else:
            doc.setdefault(section, {})[name] = value
    doc = _merged(doc)
    for what, factor in factors.items():
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor < 0:
            raise TorcreepInputError(f"traffic.{what}_factor = {factor!r} is outside the accepted range >= 0")
        v = doc["traffic"][what]
        doc["traffic"][what] = [float(x) * factor for x in v] if isinstance(v, list) \
            else float(v) * factor
    name = str(doc["product"]["name"])
    if name not in ctx.catalogue:
        raise TorcreepInputError(f"product = {name!r} is not in the catalogue; known products: "
                                 f"{', '.join(ctx.catalogue)}")
    product = ctx.catalogue[name]
    for k, v in overrides.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TorcreepInputError(f"product.{k} = {v!r} is not a number")
    density = ctx.product_density(product)
    app = doc["application"]
    every = app["every"]
    dose_text = row.get("dose", app["dose"])
    dose = parse_dose(dose_text, "dose")
    if dose.per_axles is not None and (isinstance(every, bool) or not isinstance(every, int)):
        raise TorcreepInputError(f"every = {every!r} is not a whole number (needed for dose {dose_text!r})")
    app["dose"] = dose.per_activation_kg(every, density, "dose")
    doc["product"]["catalogue"] = ""
    catalogue = ctx.product_text(product, overrides)
    P = _n_passes(doc)
    settings.window(P)  # a window beyond this scenario's traffic is this row's error
    settings.check_track(float(doc["track"]["length"]))
    payload = {"scenario": doc, "catalogue": catalogue, "metrics": ctx.metrics(settings),
               "density": density}
    h = ctx.payload_hash(payload)
    ctx.share_tables(doc)
    labels.setdefault("dose", dose_text)
    return ScenarioSpec(index=i, labels=labels, hash=h, payload=payload,
                        work=P * _n_points(doc))


def _version() -> str:
    from torcreep import __version__

    return __version__


def _rows(doc: dict, where: str) -> list[dict]:
    grid = doc.get("grid", {})
    if not isinstance(grid, dict):
        raise TorcreepInputError(f"{where}: [grid] must be a table of axis = [values]")
    axes = []
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise TorcreepInputError(f"{where}: grid.{key} must be a non-empty list of values")
        _check_axis(key, where)
        axes.append((key, values))
    table = doc.get("scenarios", [{}])
    if not isinstance(table, list) or not all(isinstance(r, dict) for r in table):
        raise TorcreepInputError(f"{where}: [[scenarios]] must be a list of tables")
    for r in table:
        for key in r:
            if key != "name":
                _check_axis(key, where)
    rows = []
    for base_row in table or [{}]:
        for combo in itertools.product(*(vals for _, vals in axes)):
            row = dict(base_row)
            row.update({k: v for (k, _), v in zip(axes, combo)})
            rows.append(row)
    return rows


def _check_axis(key: str, where: str):
    from torcreep.studies.scenario import DEFAULTS as SCENARIO_DEFAULTS

    if key in AXES or key in FACTORS:
        return
    section, dot, name = key.partition(".")
    if dot and section in SCENARIO_DEFAULTS and section not in ("output", "compare"):
        from torcreep.products.catalogue import PRODUCT_KEYS

        if section == "extensions" or name in SCENARIO_DEFAULTS[section] or \
                (section == "product" and name in PRODUCT_KEYS):
            return
    raise TorcreepInputError(f"{where}: unknown axis '{key}'; known: {', '.join(AXES)}, "
                             f"{', '.join(FACTORS)}, 'product.PARAM' (Table 7/8) or a scenario's "
                             "'section.key' such as 'model.mu_clean'")


def expand(doc: dict, base_dir: Path | None = None, where: str = "study") -> SweepStudy:
    """Expand a study dictionary into its scenarios (see the module's layout).

    A row that cannot be made into a scenario (an unknown product, a volume
    dose without a density, a zone off that site's track) becomes a spec with
    its ``error``, recorded as a result row; a mistake in the study itself (an
    unknown section or axis, an undefined site) is a ValueError.
    """
    unknown = set(doc) - _SECTIONS
    if unknown:
        raise TorcreepInputError(f"{where}: unknown section(s) {', '.join(sorted(unknown))}; known: "
                                 f"{', '.join(sorted(_SECTIONS))}")
    st = doc.get("study", {})
    check_keys(st, _STUDY_KEYS, where, "study")
    settings = MetricSettings.from_dict(doc.get("metrics", {}), "metrics")
    out = doc.get("output", {})
    if set(out) - {"profiles"}:
        raise TorcreepInputError(f"{where}: [output] knows only 'profiles'")
    profiles = out.get("profiles", False)
    if not (isinstance(profiles, bool) or (isinstance(profiles, list)
                                           and all(isinstance(p, int) for p in profiles))):
        raise TorcreepInputError(f"output.profiles = {profiles!r}: accepted true, false or a list of passes")
    ctx = _Context(doc, base_dir, where)
    rows = _rows(doc, where)
    _check_names(rows, ctx)
    specs = []
    for i, row in enumerate(rows):
        try:
            specs.append(_expand_row(i, row, ctx, settings))
        except ValueError as exc:
            msg = str(exc).splitlines()[0]
            h = _hash({"v": SCHEMA_VERSION, "row": row, "error": msg})
            specs.append(ScenarioSpec(index=i, labels=dict(row), hash=h, payload=None, error=msg))
    return SweepStudy(name=str(st.get("name", "")), description=str(st.get("description", "")),
                      specs=specs, settings=settings, profiles=profiles)


def sweep_from_dict(doc: dict, base_dir=None, where: str = "study") -> SweepStudy:
    """Alias of :func:`expand` (a study dictionary, as read from TOML)."""
    return expand(doc, Path(base_dir) if base_dir else None, where)


def load_sweep(path) -> SweepStudy:
    """Read and expand a study file."""
    p = Path(path)
    doc = read_toml(p, "study")
    study = expand(doc, p.parent, f"study '{p}'")
    study.source = p
    return study


# --------------------------------------------------------------------------- the worker side

def _catalogue_file(text: str) -> Path:
    import tempfile

    d = Path(tempfile.gettempdir()) / "torcreep-sweep"
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{hashlib.sha256(text.encode()).hexdigest()[:24]}.toml"
    if not p.exists():
        tmp = p.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, p)
    return p


def _scenario_doc(payload: dict, catalogue_path) -> dict:
    """The payload's scenario with its catalogue path; new tables where it differs, the
    payload's values shared otherwise (study_from_dict reads them, never changes them)."""
    doc = dict(payload["scenario"])
    doc["product"] = dict(doc["product"], catalogue=str(catalogue_path))
    return doc


#: Values a kind's key holds by value (anything else by identity).
_VALUE_TYPES = frozenset((int, float, str, bool, type(None)))


def _identity(table):
    """A key for a scenario table: scalars by type and value, lists and tables by identity
    (the scenarios of one task share their traffic lists: one object after unpickling).
    In the table's order: expansion builds every row's tables in the same order (a table
    in another order would only be a kind of its own)."""
    if not isinstance(table, dict):
        return ("id", id(table))
    return tuple((k, v.__class__, v if v.__class__ in _VALUE_TYPES else id(v))
                 for k, v in table.items())


class _Builder:
    """Builds the scenarios of one task, each distinct one without [application] once.

    The first scenario of a kind builds its Study with the default [application]
    (:func:`torcreep.studies.scenario.study_from_dict`, every check, its warnings
    recorded); each scenario then gets its own applicator on it
    (:func:`torcreep.studies.scenario.with_application`: that table's checks), and
    the kind's warnings. A kind with active extensions is built whole every time.
    """

    def __init__(self):
        self._kinds: dict = {}
        self._catalogues: dict = {}
        self._settings: dict = {}  # id([metrics] table) -> (table, canonical JSON, settings)
        self._by_text: dict = {}  # canonical JSON -> MetricSettings
        self._keep = []  # the payloads keyed by identity stay alive while the task runs
        self._ids: dict = {}  # id(table) -> (table, _identity(table)): a shared table once
        self._by_ids: dict = {}  # catalogue and ids of a payload's tables -> its kind

    def identity(self, table):
        """:func:`_identity` of a table, once per table object (the scenarios of a task
        share their tables: expansion makes equal tables one object, pickling keeps that)."""
        hit = self._ids.get(id(table))
        if hit is None or hit[0] is not table:
            hit = self._ids[id(table)] = (table, _identity(table))
        return hit[1]

    def catalogue(self, text: str) -> Path:
        if text not in self._catalogues:
            self._catalogues[text] = _catalogue_file(text)
        return self._catalogues[text]

    def settings(self, d: dict) -> MetricSettings:
        return self.metrics(d)[1]

    def metrics(self, d: dict) -> tuple:
        """(canonical JSON, MetricSettings) of a payload's [metrics], once per table object."""
        hit = self._settings.get(id(d))
        if hit is None or hit[0] is not d:
            key = _canonical(d)
            if key not in self._by_text:
                self._by_text[key] = MetricSettings.of(d)
            hit = self._settings[id(d)] = (d, key, self._by_text[key])
        return hit[1:]

    def kind(self, payload: dict, doc: dict | None = None):
        """(template Study without [application] or None, warning messages) of a payload's
        kind; ``doc``: its :func:`_scenario_doc` (made here if needed)."""
        from torcreep.studies._recording import first_lines, recorded
        from torcreep.studies.scenario import study_from_dict, with_application

        tables = [(sec, tab) for sec, tab in payload["scenario"].items() if sec != "application"]
        ids = (payload["catalogue"],) + tuple((sec, id(tab)) for sec, tab in tables)
        hit = self._by_ids.get(ids)  # the tables of a kind seen before (shared objects)
        if hit is not None:
            return hit
        self._keep.append(payload)  # its tables' ids stay theirs while the task runs
        key = (payload["catalogue"],) + tuple((sec, self.identity(tab)) for sec, tab in tables)
        if key not in self._kinds:
            doc = doc or _scenario_doc(payload, self.catalogue(payload["catalogue"]))
            with recorded() as caught:
                try:
                    template = study_from_dict(dict(doc, application={}))
                    with_application(template, {})  # extensions active: ValueError, build whole
                except ValueError:
                    template = None
                self._kinds[key] = (template, first_lines(caught))
        self._by_ids[ids] = self._kinds[key]
        return self._kinds[key]

    def study(self, payload: dict):
        """(Study, warning messages of its kind) of a payload."""
        from torcreep.studies.scenario import study_from_dict, with_application

        doc = _scenario_doc(payload, self.catalogue(payload["catalogue"]))
        template, msgs = self.kind(payload, doc)
        if template is None:
            return study_from_dict(doc), set()
        return with_application(template, doc["application"]), msgs


def run_scenario(payload: dict, profiles=False, engine: str = "auto",
                 builder: _Builder | None = None) -> tuple[dict, dict | None]:
    """Run one scenario and compute its metrics (what a worker does).

    Parameters
    ----------
    payload : dict
        A :class:`ScenarioSpec`'s payload.
    profiles : bool or list of int
        Also return the profiles of the window's passes (True) or of these passes.
    engine : str
        The field simulator's engine (:func:`torcreep.sim.field.simulate_field`).
    builder : _Builder, optional
        Shared by the scenarios of one task (:func:`run_batch`): what they share is
        built and checked once.

    Returns
    -------
    (dict, dict or None)
        The metrics with ``status`` "ok" (or "error" and the message), and the
        profiles (pass, x_m, mu, adhesion, m_rail_kg, m_wheel_kg) if asked for.
    """
    from torcreep._validation import reset_warnings
    from torcreep.sim.field import simulate_field
    from torcreep.studies._recording import first_lines, recorded
    from torcreep.studies.metrics import scenario_metrics

    t0 = time.perf_counter()
    builder = builder or _Builder()
    worker = _worker_name()
    kind_msgs: set = set()
    with recorded() as caught:  # one thread at a time (an in-process cluster's threads)
        reset_warnings()  # calibration warnings are once per process; record them per scenario
        try:
            study, kind_msgs = builder.study(payload)
            sc = study.scenario
            settings = builder.settings(payload["metrics"])
            window = settings.window(sc.traffic.n_passes)
            result = simulate_field(sc, keep=window, summaries=False, engine=engine)
            row = scenario_metrics(sc, result, settings, payload["density"])
            row.update(status="ok", error="")
            prof = _profiles(result, profiles) if profiles else None
        except Exception as exc:  # recorded in the row, never raised: the study goes on
            row, prof = {"status": "error",
                         "error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}, None
        msgs = sorted(kind_msgs | first_lines(caught))
    row.update(warnings="; ".join(msgs), elapsed_s=time.perf_counter() - t0, worker=worker)
    return row, prof


def _worker_name() -> str:
    import socket

    return f"{socket.gethostname()}:{os.getpid()}"


def _run_kinds(specs: list, builder: _Builder, engine: str) -> dict:
    """Rows of the specs that run together with the others of their kind
    (:mod:`torcreep.studies._batched`): index in ``specs`` -> row."""
    from torcreep.studies import _batched

    groups: dict = {}
    for k, s in enumerate(specs):
        try:
            template, msgs = builder.kind(s.payload)
        except Exception:  # run_scenario records the error
            continue
        if template is None:
            continue
        metrics, settings = builder.metrics(s.payload["metrics"])
        key = (id(template), metrics)
        if key not in groups:
            groups[key] = (template, msgs, settings, []) if _batched.eligible(template, engine) \
                else None
        if groups[key] is not None:
            groups[key][3].append(k)
    rows, worker, cache = {}, _worker_name(), {}
    for template, msgs, settings, ks in filter(None, groups.values()):
        got = _batched.run_kind(template, msgs, [specs[k].payload for k in ks], settings, worker,
                                cache)
        rows.update((k, row) for k, row in zip(ks, got) if row is not None)
    return rows


def _profiles(result, which) -> dict:
    import numpy as np

    rows = list(range(len(result.kept_passes)))
    if isinstance(which, list):
        rows = [r for r, p in enumerate(result.kept_passes) if p in set(which)]
    n = result.x.size
    return {"pass": np.repeat([result.kept_passes[r] for r in rows], n).astype(np.int64),
            "x_m": np.tile(result.x, len(rows)),
            "mu": result.mu[rows].ravel(), "adhesion": result.adhesion[rows].ravel(),
            "m_rail_kg": result.m_rail[rows].ravel(), "m_wheel_kg": result.m_wheel[rows].ravel()}


def run_batch(specs: list, profiles=False, engine: str = "auto", out=None, token=None,
              part: str | None = None) -> list:
    """Run several scenarios in turn (one Dask task) and store them as one Parquet file.

    Parameters
    ----------
    specs : list of ScenarioSpec
        The scenarios.
    profiles, engine
        As :func:`run_scenario`.
    out : str, optional
        The study's output folder, as the client sees it.
    token : str, optional
        Name of a file the client put in ``out``: where this worker sees it, the
        two share the folder, and the worker writes the batch's file
        (results/<part>.parquet) itself, right after computing it; a batch whose
        file is already there (a task run again after its first worker died just
        after writing it) is not computed again.
    part : str, optional
        The batch's file name (:func:`_part_name`).

    Returns
    -------
    list of (hash, row, profiles, state)
        ``state`` "written" (stored here; ``row`` is the status), "exists" (stored
        before; nothing computed; ``row`` None) or "returned" (the client stores
        ``row`` and ``profiles``).
    """
    part = part or _part_name([s.hash for s in specs])
    shared = out is not None and token is not None and (Path(out) / token).exists()
    if shared and _part(Path(out), part).exists():
        return [(s.hash, None, None, "exists") for s in specs]
    done = []
    builder = _Builder()
    fast = {} if profiles else _run_kinds(specs, builder, engine)  # a kind's scenarios together
    for k, spec in enumerate(specs):
        row, prof = (fast[k], None) if k in fast else run_scenario(spec.payload, profiles, engine,
                                                                   builder)
        done.append((spec, row, prof))
    # the run that sent this task still runs (its marker is there): a task that outlived
    # it (a worker thread of an interrupted command's cluster) writes nothing
    if shared and (Path(out) / token).exists():
        _store_part(Path(out), part, done)
        return [(s.hash, row["status"], None, "written") for s, row, _ in done]
    return [(s.hash, row, prof, "returned") for s, row, prof in done]


# --------------------------------------------------------------------------- storage

def _part_name(hashes) -> str:
    """A batch's file name: from its scenarios' hashes, so a task run again writes the same file."""
    return "part-" + _hash(sorted(hashes))


def _part(out: Path, name: str) -> Path:
    return out / "results" / f"{name}.parquet"


def _write_atomic_table(table, path: Path) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _row(spec: ScenarioSpec, result: dict) -> dict:
    labels = spec.labels
    payload = spec.payload or {}
    sc = payload.get("scenario", {})
    app = sc.get("application", {})
    row = {k: None for k in RESULT_COLUMNS}
    row.update({k: math.nan for k in METRICS})
    row["reached"] = None
    row["hash"] = spec.hash
    row["name"] = str(labels.get("name") or _default_name(labels))
    for k in _LABELS[1:]:
        row[k] = "" if labels.get(k) is None else str(labels.get(k))
    if not row["product"]:
        row["product"] = str(sc.get("product", {}).get("name", ""))
    if not row["dose"] and "dose" in app:
        row["dose"] = str(app["dose"])
    dose = app.get("dose")
    row["dose_kg"] = float(dose) if isinstance(dose, (int, float)) else math.nan
    every = app.get("every")
    row["every"] = every if isinstance(every, int) and not isinstance(every, bool) else None
    row["n_axles"] = _n_passes(sc) if sc else None
    length = sc.get("track", {}).get("length")
    row["track_length_m"] = float(length) if isinstance(length, (int, float)) else math.nan
    row["params"] = _params_text(labels)
    row.update(result)
    return row


def _params_text(labels: dict) -> str:
    """The ``params`` column: a row's labels other than the named axes, as JSON."""
    params = {k: v for k, v in labels.items() if k not in AXES and k != "name"}
    return _canonical(params) if params else "{}"


def _default_name(labels: dict) -> str:
    return " ".join(f"{k}={labels[k]}" for k in labels if k != "name") or "base"


def _failed_part(out: Path, name: str) -> Path:
    return out / "failed" / f"{name}.parquet"


def _profile_part(out: Path, h: str) -> Path:
    return out / "profiles" / f"{h}.parquet"


def _store_part(out: Path, name: str, done: list, failed: bool = False) -> None:
    """Write a batch's rows as one Parquet file (and each scenario's profiles), atomically.

    ``done``: (spec, result, profiles) per scenario. Finished scenarios (status "ok"
    or "error") go to results/<name>.parquet, scenarios that could not be run
    ("failed") to failed/<name>.parquet, so results/ only ever holds finished
    scenarios, each once. The profiles are written first: a batch whose file
    exists has them all.
    """
    import pyarrow as pa

    for spec, _, prof in done:
        if prof is not None:
            _write_atomic_table(pa.table(prof), _profile_part(out, spec.hash))
    table = _rows_table([_row(spec, result) for spec, result, _ in done])
    _write_atomic_table(table, _failed_part(out, name) if failed else _part(out, name))


def _index(folder: Path) -> dict:
    """hash -> (file, status) of every row stored in ``folder`` (results/ or failed/).

    A file that cannot be read (foreign, damaged) is left out: its scenarios count
    as not done. Files of the layout before batches (one row each, named by the
    scenario's hash) are read the same way.
    """
    out = {}
    if not folder.is_dir():
        return out
    for p in sorted(folder.glob("*.parquet")):
        for h, st in _index_file(p).items():
            out[h] = (p, st)
    return out


def _drop_rows(index: dict, hashes) -> None:
    """Remove these scenarios' rows from their files (to be computed again), atomically."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    by_file: dict = {}
    for h in hashes:
        if h in index:
            by_file.setdefault(index[h][0], set()).add(h)
    for p, hs in by_file.items():
        t = pq.read_table(p)
        keep = t.filter(pc.invert(pc.is_in(t.column("hash"), value_set=_pa_strings(hs))))
        if keep.num_rows:
            _write_atomic_table(keep, p)
        else:
            p.unlink()
        for h in hs:
            del index[h]


def _pa_strings(values):
    import pyarrow as pa

    return pa.array(sorted(values), type=pa.string())


def _rows_table(rows: list):
    """Result rows (dictionaries) as a Table of the result schema, column by column (a key
    left out is null; pyarrow's from_pylist takes ~50 us a row, this ~3)."""
    import pyarrow as pa

    schema = _schema()
    return pa.Table.from_arrays([pa.array([r.get(f.name) for r in rows], type=f.type)
                                 for f in schema], schema=schema)


def _conform(table):
    """A stored table in the result schema (columns in its order; one it lacks: null)."""
    import pyarrow as pa

    cols = []
    for f in _schema():
        if f.name in table.column_names:
            c = table.column(f.name)
            cols.append(c if c.type == f.type else c.cast(f.type))
        else:
            cols.append(pa.nulls(table.num_rows, f.type))
    return pa.Table.from_arrays(cols, schema=_schema())


def _folder_rows(folder: Path, wanted):
    """The rows stored in ``folder`` (results/ or failed/) whose hash is in ``wanted`` (an
    Arrow array), as one Table of the result schema; each file read once, in name order
    (a file that cannot be read is left out, as :func:`_index` does)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    tables = []
    for p in sorted(folder.glob("*.parquet")) if folder.is_dir() else ():
        try:
            t = pq.read_table(p, use_threads=False)  # small files: no thread pool
        except Exception:  # a foreign or damaged file: its scenarios count as not done
            continue
        if "hash" in t.column_names:
            tables.append(_conform(t.filter(pc.is_in(t.column("hash"), value_set=wanted))))
    return _concat(tables)


def _concat(tables: list):
    """Tables of the result schema as one (an empty one for none)."""
    import pyarrow as pa

    return pa.concat_tables(tables) if tables else _schema().empty_table()


def _write_manifest(out: Path, study: SweepStudy) -> None:
    rows = [{"index": s.index, "hash": s.hash, "labels": s.labels} for s in study.specs]
    doc = {"name": study.name, "description": study.description,
           "metrics": study.settings.to_dict(), "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".manifest.json.{os.getpid()}.tmp"
    # a row per line, each by json's C encoder (indent= takes its Python one: 0.1 ms a row)
    head = json.dumps(dict(doc, rows=[]), default=str)[:-3]  # without "[]}"
    tmp.write_text(head + "[\n" + ",\n".join(json.dumps(r, default=str) for r in rows) + "\n]}\n")
    os.replace(tmp, out / "manifest.json")


def read_results(out, study: SweepStudy | None = None):
    """The study's results as one pyarrow Table: a row per scenario, in the study's order.

    Parameters
    ----------
    out : path-like
        The study's output folder.
    study : SweepStudy, optional
        Which rows; default the folder's manifest.json (the last run's study).

    Notes
    -----
    A scenario not run yet has status "missing"; one whose task failed, "failed".
    """
    import pyarrow as pa

    out = Path(out)
    if study is not None:
        rows = [(s.hash, s.labels) for s in study.specs]
    else:
        man = json.loads((out / "manifest.json").read_text())
        rows = [(r["hash"], r["labels"]) for r in man["rows"]]
    wanted = _pa_strings({h for h, _ in rows})
    found = pa.concat_tables([_folder_rows(out / "failed", wanted),
                              _folder_rows(out / "results", wanted)])
    pos = {h: i for i, h in enumerate(found.column("hash").to_pylist())}  # a finished row
    at = [pos.get(h) for h, _ in rows]  # over an older failure; None: not stored
    table = found.take(pa.array(at, type=pa.int64())) if found.num_rows else \
        pa.Table.from_arrays([pa.nulls(len(rows), f.type) for f in _schema()], schema=_schema())
    labels = [lab for _, lab in rows]
    status = table.column("status").to_pylist()
    new = {"hash": [h for h, _ in rows],
           "status": ["missing" if i is None else st for i, st in zip(at, status)],
           "name": [str(lab.get("name") or _default_name(lab)) for lab in labels],
           "params": [_params_text(lab) for lab in labels]}
    for k in _LABELS[1:]:
        if any(k in lab for lab in labels):
            new[k] = [str(lab[k]) if k in lab else v
                      for lab, v in zip(labels, table.column(k).to_pylist())]
    for k, values in new.items():
        i = table.schema.get_field_index(k)
        table = table.set_column(i, table.schema.field(i), pa.array(values, pa.string()))
    extra = {k: None for lab in labels for k in lab if k not in AXES and k != "name"}
    for k in extra:
        values = [lab.get(k) for lab in labels]
        try:
            col = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types: as text
            col = pa.array([None if v is None else str(v) for v in values])
        table = table.append_column(k, col)
    return table


def export_scenario(spec: ScenarioSpec, folder, window: list | None = None) -> Path:
    """Write a spec as a scenario file (and its one-product catalogue) for ``torcreep field``.

    The scenario's [output] keep is the metric window (``window``, default all of it),
    so ``torcreep field --scenario FILE`` writes the profiles the metrics were taken from.
    """
    import tomli_w

    if spec.payload is None:
        raise TorcreepInputError(f"scenario {spec.index} has no payload: {spec.error}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cat = folder / f"{spec.hash}.catalogue.toml"
    cat.write_text(spec.payload["catalogue"])
    doc = _scenario_doc(spec.payload, cat.resolve())
    settings = MetricSettings.of(spec.payload["metrics"])
    doc["output"] = {"keep": window or settings.window(_n_passes(doc))}
    doc["compare"] = {"products": [], "creepages": [], "patterns": [], "keep": []}
    doc["scenario"] = {"name": spec.hash, "description": _default_name(spec.labels)}
    if isinstance(doc["geometry"].get("wheel_transverse_radius"), float) and \
            math.isinf(doc["geometry"]["wheel_transverse_radius"]):
        doc["geometry"] = dict(doc["geometry"], wheel_transverse_radius="inf")
    path = folder / f"{spec.hash}.toml"
    with open(path, "wb") as fh:
        tomli_w.dump(doc, fh)
    return path


# --------------------------------------------------------------------------- running

#: A Dask task's work, about: long enough that task traffic is small beside it, short
#: enough that a worker that dies loses little and the workers stay balanced. [s]
TASK_SECONDS = 1.0
#: Estimated cost of a scenario: a fixed part (its applicator, metrics, its row, with the
#: scenarios of its kind: torcreep.studies._batched) [s] and interactions per second of
#: the compiled kernel on one core, conservatively. [1/s]
_SCENARIO_S, _INTERACTIONS_PER_S = 3e-4, 2e7


def _kind_key(spec: ScenarioSpec) -> tuple:
    """What a worker's kind is made of (torcreep.studies._batched), by the identity of the
    tables that expansion shares between rows: scenarios with the same key run together."""
    p = spec.payload
    return (p["catalogue"], id(p["metrics"])) + tuple(
        (sec, id(tab)) for sec, tab in p["scenario"].items() if sec != "application")


def _by_kind(items: list) -> list:
    """The specs with each kind's together, kinds in the order they first appear."""
    groups: dict = {}
    for s in items:
        groups.setdefault(_kind_key(s), []).append(s)
    return items if len(groups) == 1 else [s for g in groups.values() for s in g]


def _batches(items: list, n_threads: int, batch: int | None) -> list[list]:
    """Group specs into Dask tasks: ``batch`` scenarios each, or about TASK_SECONDS of work.

    The scenarios of a kind (sharing all but their [application]) are put together, so
    that a task runs them in few compiled calls. Work is estimated from passes x track
    points (:attr:`ScenarioSpec.work`); a study too small to give every worker thread
    four tasks of TASK_SECONDS gets shorter tasks.
    """
    if not items:
        return []
    items = _by_kind(items)
    if batch:
        return [items[i:i + batch] for i in range(0, len(items), batch)]
    cost = [_SCENARIO_S + s.work / _INTERACTIONS_PER_S for s in items]
    target = min(TASK_SECONDS, sum(cost) / (4 * max(1, n_threads)))
    out, cur, acc = [], [], 0.0
    for s, c in zip(items, cost):
        cur.append(s)
        acc += c
        if acc >= target:
            out.append(cur)
            cur, acc = [], 0.0
    if cur:
        out.append(cur)
    return out


#: No dashboard; the scheduler's small HTTP server on a free loopback port (not 8787).
_NO_HTTP = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}


def threads_pay(specs: list, profiles=False) -> bool:
    """Whether a LocalCluster of threads in this process runs these scenarios faster
    than one of worker processes.

    Threads: the cluster is ready in well under a second (processes: about 3 s, each
    importing numba, distributed and torcreep), and the scenarios reach the workers
    without a copy through a socket. But only the compiled calls that release Python's
    lock run side by side: those of the scenarios advanced together as SIMD lanes
    (:mod:`torcreep.studies._scenario_lanes`, kinds of a vector of scenarios or more);
    the field engine's own kernel (a scenario on its own, profiles, a small kind) and
    the Python around it run one thread at a time. So: threads when at least half of
    the scenarios are in kinds of a vector or more and no profiles are asked for.
    """
    from collections import Counter

    from torcreep.studies._scenario_lanes import LANES

    if profiles or not specs:
        return False
    sizes = Counter(_kind_key(s) for s in specs if s.payload is not None)
    return 2 * sum(c for c in sizes.values() if c >= LANES) >= len(specs)


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int | None, n_tasks: int,
                 warm_payload: dict | None = None, processes: bool = True):
    from torcreep._extras import require

    require("dask")
    distributed = require("distributed")
    import logging

    if scheduler == "inprocess":  # the same Dask path, worker threads in this process
        with distributed.LocalCluster(n_workers=1, threads_per_worker=workers or 1,
                                      processes=False, dashboard_address=None,
                                      scheduler_kwargs=_NO_HTTP,
                                      silence_logs=logging.ERROR) as cluster, \
                distributed.Client(cluster) as client:
            yield client, "an in-process Dask cluster"
        return
    if scheduler:
        with distributed.Client(scheduler, timeout="30s") as client:
            yield client, scheduler
        return
    n = workers or min(os.cpu_count() or 1, max(1, n_tasks))
    _shared_numba_cache()
    warm(payload=warm_payload)  # compiled here once, into numba's cache: the workers load it
    import dask

    with dask.config.set(_QUIET):
        with _local_cluster(distributed, n, processes) as got:
            yield got


#: A LocalCluster's workers without their statistical profiler (a sample of every thread's
#: stack each 10 ms, for the dashboard this cluster does not serve) and with the system
#: monitor's samples each 2 s instead of 0.5 s: CPU the scenarios' threads would wait for.
_QUIET = {"distributed.worker.profile.enabled": False,
          "distributed.admin.system-monitor.interval": "2s",
          "distributed.admin.system-monitor.gil.enabled": False}


@contextlib.contextmanager
def _local_cluster(distributed, n: int, processes: bool):
    """(client, description) of a LocalCluster of ``n`` workers on this machine."""
    import logging

    if not processes:  # threads of this process: the kernels warm() loaded, no copies
        import threading


        # pyarrow's Parquet writer (and pandas, which its first table imports) loaded while
        # the cluster starts, as a worker process's preload does
        threading.Thread(target=parquet_writer, name="torcreep-parquet-import", daemon=True).start()
        with distributed.LocalCluster(n_workers=1, threads_per_worker=n, processes=False,
                                      dashboard_address=None, scheduler_kwargs=_NO_HTTP,
                                      silence_logs=logging.ERROR) as cluster, \
                distributed.Client(cluster) as client:
            yield client, f"a LocalCluster of {n} worker(s) (threads of this process)"
        return
    with _workers_import_this_torcreep(), distributed.LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, scheduler_kwargs=_NO_HTTP, silence_logs=logging.ERROR,
            preload=["torcreep.studies._worker_setup"]) as cluster, \
            distributed.Client(cluster) as client:
        yield client, f"a LocalCluster of {n} worker(s) (processes)"


def _shared_numba_cache() -> None:
    """Where torcreep's folder is not writable (an installed package), numba cannot cache
    its kernels beside the sources: point NUMBA_CACHE_DIR (unless set) at a user folder,
    before numba is imported here, so the client and its workers share one cache."""
    import sys

    import torcreep

    if os.environ.get("NUMBA_CACHE_DIR") or "numba" in sys.modules:
        return
    if not os.access(Path(torcreep.__file__).parent, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = str(Path.home() / ".cache" / "torcreep-numba")


def parquet_writer() -> None:
    """Write a one-cell table to memory: imports what the first Parquet file needs (a
    worker's preload, :mod:`torcreep.studies._worker_setup`, and a threaded cluster's
    start run it in a thread)."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": pa.array([0.0])}), io.BytesIO())


def warm(engine: str = "auto", payload: dict | None = None) -> None:
    """Run one tiny scenario in this process (and ``payload``'s, a study's first): imports,
    and loads (or compiles into numba's cache) the kernels and the compiled Polach a
    sweep's scenarios run, so the first real scenario pays none of it. numba compiles a
    kernel per kind of argument (per-axle traffic arrays or constants): a study's own
    scenario compiles what its workers will load. Its warnings are not shown."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tiny = expand({"base": {"track": {"length": 10.0}, "traffic": {"passes": 2}}})
        serial_run(tiny, engine)  # one scenario at a time (simulate_field)
        run_batch(tiny.specs, False, engine)  # a kind's scenarios together (_batched)
        if payload is not None:
            run_scenario(payload, False, engine)


@contextlib.contextmanager
def _workers_import_this_torcreep():
    """Put the folder this process imported torcreep from first on sys.path while a
    LocalCluster runs: its worker processes start with a copy of sys.path, and must run
    the same torcreep as this process, not another copy found earlier on the path (an
    FMU's resources folder, which an in-process FMU host puts there, holds a partial one)."""
    import sys

    import torcreep

    root = str(Path(torcreep.__file__).resolve().parents[1])
    added = not sys.path or sys.path[0] != root
    if added:
        sys.path.insert(0, root)
    try:
        yield
    finally:
        if added and root in sys.path:
            sys.path.remove(root)


class DaskSession:
    """A Dask client opened on first use and closed when the ``with`` block ends.

    Several sweeps (the planner's rounds, a benchmark) share one cluster; a
    sweep with nothing left to run starts none.

    Parameters
    ----------
    scheduler : str, optional
        A running scheduler's address; "inprocess" for a cluster of threads in
        this process; default a LocalCluster on this machine.
    workers : int, optional
        LocalCluster workers (default: the cores, at most the first sweep's tasks).
    processes : bool, optional
        A LocalCluster of worker processes (True) or of worker threads in this process
        (False); default: chosen by the first sweep's scenarios (:func:`threads_pay`).
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None,
                 processes: bool | None = None):
        self.scheduler, self.workers, self.processes = scheduler, workers, processes
        self._stack = contextlib.ExitStack()
        self._client = None
        self.where = "nothing to run"

    def client(self, n_tasks: int = 1, warm_payload: dict | None = None, specs=None,
               profiles=False):
        """The client, starting the cluster (or connecting) the first time.

        ``warm_payload``: a scenario of the study, run here before a LocalCluster starts
        so that its kernels are in numba's cache for the workers (:func:`warm`).
        ``specs``, ``profiles``: the scenarios to run and whether their profiles are
        asked for, to choose threads or processes (:func:`threads_pay`) where the
        session leaves it open.
        """
        if self._client is None:
            processes = self.processes
            if processes is None:
                processes = not (specs is not None and threads_pay(specs, profiles))
            self._client, self.where = self._stack.enter_context(
                _dask_client(self.scheduler, self.workers, n_tasks, warm_payload, processes))
        return self._client

    def close(self):
        self._stack.close()
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _sweep_todo(out: Path, study: SweepStudy, retry_errors: bool):
    """What a run has to do: (unique scenarios by hash, those to run, how many are done).

    A scenario whose row is stored (status ok, or error unless ``retry_errors``; with its
    profile where asked for) is done; the rows of the others are removed from their files
    (so the dataset holds each once), and the failed/ records of this study's scenarios
    too (they run again now).
    """
    unique: dict = {}
    for s in study.specs:
        unique.setdefault(s.hash, s)
    statuses = ("ok", "error") if not retry_errors else ("ok",)
    stored = _index(out / "results")
    todo, skipped = [], 0
    for h, s in unique.items():
        st = stored.get(h, (None, None))[1]
        if st in statuses and not (study.profiles and st == "ok" and s.payload is not None
                                   and not _profile_part(out, h).exists()):
            skipped += 1
        else:
            todo.append(s)
    _drop_rows(stored, [s.hash for s in todo])  # rows run again (errors retried): stored once
    old_failed = _index(out / "failed")
    for p in {p for h, (p, _) in old_failed.items() if h in unique}:  # run again now
        p.unlink(missing_ok=True)
    return unique, todo, skipped


def _failed_rows(group, msg: str) -> list:
    """The rows of a task that could not be run, as a task returns them ("failed")."""
    return [(s.hash, {"status": "failed", "error": msg, "warnings": "",
                      "elapsed_s": math.nan, "worker": ""}, None, "returned")
            for s in group]


def _task_rows(out, fut, finished, part, group, specs, no_workers_timeout):
    """(results, status per scenario) of one finished (or given up) task, its batch stored."""
    lost = False
    if not finished:  # given up: no worker to run it
        results = _failed_rows(group, f"no Dask worker for {no_workers_timeout:g} s "
                                     "(workers died or never started)")
        lost = True
    else:
        try:
            results = fut.result()
        except Exception as exc:  # the task could not be run (workers died, ...)
            msg = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            results = _failed_rows(group, msg)
            lost = True
    states = {state for *_, state in results}
    if "returned" in states:  # this process stores the batch
        _store_part(out, part, [(specs[h], row, prof) for h, row, prof, _ in results],
                    failed=lost)
        status = [row["status"] for _, row, _, _ in results]
    elif "exists" in states:  # stored by an earlier run of this task
        stored_now = _index_file(_part(out, part))
        status = [stored_now.get(h) for h, *_ in results]
    else:
        status = [row for _, row, _, _ in results]
    return results, status


def run_sweep(study: SweepStudy, out, *, scheduler: str | None = None, workers: int | None = None,
              batch: int | None = None, progress: bool | None = None, retry_errors: bool = False,
              write_scenarios: bool = False, engine: str = "auto",
              session: DaskSession | None = None,
              no_workers_timeout: float = 300.0, processes: bool | None = None) -> SweepReport:
    """Run a study on Dask; write each result as it arrives; return what was done.

    Parameters
    ----------
    study : SweepStudy
        The scenarios (:func:`load_sweep`).
    out : path-like
        Output folder: results/part-<hash>.parquet (the Parquet dataset, one file
        per task, a row per distinct scenario), profiles/<hash>.parquet (on
        request), manifest.json,
        results.parquet (the study's table, a row per scenario in order) and,
        with ``write_scenarios``, scenarios/<hash>.toml.
    scheduler : str, optional
        Address of a running Dask scheduler ("tcp://127.0.0.1:8786"); default a
        LocalCluster on this machine, started and stopped here; "inprocess": a
        Dask cluster of threads in this process (small studies, tests).
    workers : int, optional
        LocalCluster workers (default: the cores, at most the tasks).
    batch : int, optional
        Scenarios per Dask task; default about :data:`TASK_SECONDS` of work each
        (estimated from passes x points), shorter for a small study.
    progress : bool, optional
        Progress on standard error (default on; False: none): a bar on a terminal,
        a plain line every 10 s elsewhere (torcreep._progress).
    retry_errors : bool
        Run again the scenarios whose recorded result is an error.
    write_scenarios : bool
        Also write every scenario as a scenario file (``torcreep field --scenario``).
    engine : str
        The field simulator's engine.
    session : DaskSession, optional
        A cluster to use (and leave running); default one for this call.
    no_workers_timeout : float
        Give up on the tasks left when the cluster has had no worker for this
        long (they are recorded as "failed"); the study never waits forever. [s]
    processes : bool, optional
        The LocalCluster's workers: processes (True) or threads of this process
        (False); default chosen by the scenarios (:func:`threads_pay`). Threads start
        in well under a second and run the scenarios advanced together side by side;
        a process that dies is replaced, a thread cannot die alone (the command then
        stops, and the same command resumes).

    Notes
    -----
    A scenario is done when a file of results/ holds its row (status "ok" or
    "error"; and its profile file exists, when profiles are asked for). Files are
    written to a temporary name and renamed, so a file that exists is complete, and
    a task's file is named by its scenarios, so a task run twice writes one file.
    Workers that share the output folder with this process (a LocalCluster,
    workers on this machine) write each task's file themselves as soon as it is
    computed, so a worker that dies loses at most the task it was computing;
    others return their rows and this process writes them. Tasks lost with a
    worker are run again by Dask (skipping a task whose file is written); a task
    Dask gives up on is recorded in failed/ and run again by the next run. A row
    run again (--retry-errors, missing profiles) is first removed from its file,
    so the dataset holds every scenario once.
    """
    import sys

    out = Path(out)
    t0 = time.perf_counter()
    _write_manifest(out, study)
    if write_scenarios:
        for s in study.specs:
            if s.payload is not None:
                export_scenario(s, out / "scenarios")
    unique, todo, skipped = _sweep_todo(out, study, retry_errors)
    errors = failed = computed = 0
    # rows that could not be expanded: recorded at once, nothing to run
    bad = [s for s in todo if s.payload is None]
    if bad:
        _store_part(out, _part_name([s.hash for s in bad]),
                    [(s, {"status": "error", "error": s.error, "warnings": "", "elapsed_s": 0.0,
                          "worker": ""}, None) for s in bad])
        errors += len(bad)
        computed += len(bad)
    todo = [s for s in todo if s.payload is not None]
    computed_hashes = [s.hash for s in bad]
    where = "nothing to run"
    if todo:
        from torcreep._progress import Progress

        bar = Progress(total=len(todo), unit="scenario", desc=study.name or "sweep",
                       enabled=progress)
        token = f".sweep-{os.getpid()}-{time.time_ns()}"
        (out / token).write_text("workers that see this file write their results here\n")
        with contextlib.ExitStack() as stack:
            stack.callback(lambda: (out / token).unlink(missing_ok=True))
            stack.callback(bar.close)
            if session is None:
                session = stack.enter_context(DaskSession(scheduler, workers, processes))
            # removed first on the way out, before the cluster closes: a task still running
            # then (a worker thread) writes nothing (run_batch)
            stack.callback(lambda: (out / token).unlink(missing_ok=True))
            client = session.client(len(todo), todo[0].payload, todo, study.profiles)
            where = session.where
            n_threads = sum(client.nthreads().values()) or 1
            groups = _batches(todo, n_threads, batch)
            by_key = {}
            futures = []
            for g in groups:
                part = _part_name([s.hash for s in g])
                fut = client.submit(run_batch, g, study.profiles, engine, str(out.resolve()),
                                    token, part, key="torcreep-sweep-" + part[5:], pure=False)
                by_key[fut.key] = (part, g)
                futures.append(fut)
            specs = {s.hash: s for s in todo}

            try:
                for fut, finished in _completed(client, futures, no_workers_timeout):
                    part, group = by_key[fut.key]
                    results, status = _task_rows(out, fut, finished, part, group, specs,
                                                 no_workers_timeout)
                    errors += status.count("error")
                    failed += status.count("failed")
                    computed += len(status) - status.count("failed")
                    computed_hashes += [h for (h, *_), st in zip(results, status) if st != "failed"]
                    bar.update(len(group))
                    fut.release()
            except KeyboardInterrupt:  # say how to resume, then stop (the CLI exits with 130)
                bar.close()
                sys.stderr.write(_resume_hint(out, computed + failed - len(bad), len(todo)))
                sys.stderr.flush()
                raise
    table = read_results(out, study)
    _write_atomic_table(table, out / "results.parquet")
    return SweepReport(out=out, total=len(study.specs), unique=len(unique), skipped=skipped,
                       computed=computed, errors=errors, failed=failed,
                       seconds=time.perf_counter() - t0, scheduler=where,
                       computed_hashes=computed_hashes)


def _index_file(path: Path) -> dict:
    """hash -> status of one stored batch file (empty if it cannot be read)."""
    import pyarrow.parquet as pq

    try:
        t = pq.read_table(path, columns=["hash", "status"])
    except Exception:  # a foreign or damaged file: its scenarios count as not done
        return {}
    return dict(zip(t.column("hash").to_pylist(), t.column("status").to_pylist()))


def _resume_hint(out: Path, stored: int, todo: int) -> str:
    """What an interrupted sweep says: how much is stored and how to resume."""
    return (f"\ninterrupted: {stored} of the {todo} scenario(s) of this run arrived (workers "
            f"may have stored more) in {out / 'results'}; to resume, run the same command "
            "again with the same --out: the stored scenarios are skipped\n")


def _completed(client, futures, no_workers_timeout: float):
    """Yield (future, True) as each finishes; after ``no_workers_timeout`` seconds without
    a worker in the cluster, (future, False) for each one still pending."""
    from asyncio import TimeoutError as AsyncioTimeoutError  # not the built-in one before 3.11

    from distributed import wait

    pending = set(futures)
    idle_since = None
    while pending:
        try:
            done, pending = wait(pending, timeout=min(10.0, no_workers_timeout),
                                 return_when="FIRST_COMPLETED")
        except (TimeoutError, AsyncioTimeoutError):  # distributed raises asyncio's (3.10)
            done = set()
        for f in done:
            yield f, True
        if done or client.scheduler_info().get("workers"):
            idle_since = None
            continue
        idle_since = idle_since or time.monotonic()
        if time.monotonic() - idle_since >= no_workers_timeout:
            for f in list(pending):
                yield f, False
            return


def serial_run(study: SweepStudy, engine: str = "auto") -> dict:
    """Every distinct scenario run one by one in this process: hash -> metrics (for checks, bench)."""
    out = {}
    builder = _Builder()
    for s in study.specs:
        if s.payload is not None and s.hash not in out:
            out[s.hash] = run_scenario(s.payload, False, engine, builder)[0]
    return out


def replace_metrics(study: SweepStudy, settings: MetricSettings) -> SweepStudy:
    """The same scenarios with other metric settings (new hashes)."""
    specs = []
    for s in study.specs:
        if s.payload is None:
            specs.append(s)
            continue
        payload = dict(s.payload, metrics=settings.to_dict())
        h = _hash({"v": SCHEMA_VERSION, "torcreep": _version(), **payload})
        specs.append(dataclasses.replace(s, payload=payload, hash=h))
    return dataclasses.replace(study, specs=specs, settings=settings)
