"""The product catalogue: the report's Tables 7 and 8 as a validated data file (R2, R3)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import NamedTuple

from torcreep._validation import did_you_mean, read_toml, toml_module
from torcreep.defaults import DEFAULTS

tomllib = toml_module()

__all__ = ["Product", "ProductParams", "load_catalogue", "get_product", "builtin_catalogue_path", "PRODUCT_KEYS"]

# key: (SI unit, lower bound, lower bound open, upper bound, description)
PRODUCT_KEYS: dict[str, tuple[str, float | None, bool, float | None, str]] = {
    "k0": ("kg", 0.0, False, None, "constant consumption per load cycle (Eq. 3)"),
    "km1": ("kg", 0.0, False, None, "mass-dependent consumption per load cycle (Eq. 3)"),
    "km2": ("1", 0.0, True, None, "consumption saturation mass relative to m0 (Eq. 3)"),
    "kp": ("1", None, False, None, "pressure sensitivity of consumption (Eq. 5)"),
    "kc": ("1", None, False, None, "creepage sensitivity of consumption (Eq. 6)"),
    "ki1": ("1", 0.0, False, 1.0, "consumption reduction for little product (Eq. 7)"),
    "ki2": ("kg", 0.0, False, None, "mass below which ki1 applies (Eq. 7)"),
    "mu_TOR": ("1", 0.0, True, 1.5, "friction coefficient with much product (Eq. 8)"),
    "km": ("kg", 0.0, True, None, "decay mass of friction with product (Eq. 8)"),
    "kx": ("kg", 0.0, True, math.inf, "cap of the mass in the contact (Eq. 4)"),
    "kx0": ("kg", 0.0, True, math.inf, "cap of the applied mass m0 (Eq. 4)"),
    "k_mass_scale": ("kg", 0.0, True, None, "mass constant of k(m, N) (Table 8, R1)"),
    "k_cycle_scale": ("1", 0.0, True, None, "cycle constant of k(m, N) (Table 8)"),
    "k_transfer": ("1", 0.0, False, 0.5, "share of the mass difference that can move, 0.5 in "
                   "Table 8 (optional)"),
}
#: Keys a catalogue may leave out, with their defaults.
OPTIONAL_KEYS = {"k_transfer": 0.5}
_UNIT_FACTORS = {"kg": {"kg": 1.0, "g": 1e-3}, "1": {"1": 1.0, "-": 1.0, "": 1.0},
                 "kg/m^3": {"kg/m^3": 1.0, "g/cm^3": 1e3, "g/ml": 1e3}}
#: Optional physical properties (not model parameters, so not in ProductParams):
#: key -> (SI unit, lower bound (open), upper bound, description, default)
PROPERTY_KEYS = {
    "density": ("kg/m^3", 0.0, 30000.0, "density, to turn a dose in ml into a mass",
                DEFAULTS.product_density),
}


#: The numeric parameters of a :class:`Product` (same names and units, in
#: PRODUCT_KEYS order) as a plain tuple of floats that compiled code (numba) accepts.
ProductParams = NamedTuple("ProductParams", [(k, float) for k in PRODUCT_KEYS])


@dataclass(frozen=True)
class Product:
    """One TOR product's model parameters (Table 7 and Table 8), in SI units.

    Attributes
    ----------
    name : str
        Catalogue name (``"FM-A"``).
    k0 : float
        Constant consumption per load cycle. [kg]
    km1 : float
        Mass-dependent consumption per load cycle. [kg]
    km2 : float
        Saturation of consumption, relative to m0. [-]
    kp : float
        Pressure sensitivity of consumption, Eq. 5. [-]
    kc : float
        Creepage sensitivity of consumption, Eq. 6. [-]
    ki1 : float
        Fractional consumption reduction for little product, Eq. 7. [-]
    ki2 : float
        Mass below which ki1 applies, Eq. 7. [kg]
    mu_TOR : float
        Friction coefficient with much product, Eq. 8. [-]
    km : float
        Decay mass of friction with product mass, Eq. 8. [kg]
    kx : float
        Cap of the mass in the contact, Eq. 4. [kg]
    kx0 : float
        Cap of the applied mass m0, Eq. 4. [kg]
    k_mass_scale : float
        Mass constant of the distribution function k(m, N), Table 8. [kg]
    k_cycle_scale : float
        Cycle constant of k(m, N), Table 8. [-]
    k_transfer : float
        Largest share of the mass difference that moves in one interaction:
        0.5 in every Table 8 function (the surfaces end equal); a lateral
        wander share w makes it 0.5 w (``lateral_wander``). [-]
    description, type, k_source : str
        Free text; ``k_source`` says whether k(m, N) was measured (R3).
    density : float
        Density of the product, used only to turn a dose given as a volume
        into a mass; the catalogue key is optional and defaults to
        ``DEFAULTS.product_density`` (1000 kg/m^3, an assumption: the report
        gives no densities). [kg/m^3]
    """

    name: str
    k0: float
    km1: float
    km2: float
    kp: float
    kc: float
    ki1: float
    ki2: float
    mu_TOR: float
    km: float
    kx: float
    kx0: float
    k_mass_scale: float
    k_cycle_scale: float
    k_transfer: float = 0.5
    description: str = ""
    type: str = ""
    k_source: str = ""
    density: float = DEFAULTS.product_density

    @property
    def params(self) -> ProductParams:
        """The numeric parameters as a :class:`ProductParams` tuple."""
        return ProductParams(*(float(getattr(self, k)) for k in ProductParams._fields))


def builtin_catalogue_path() -> Path:
    """Path of the catalogue shipped with torcreep (Tables 7 and 8)."""
    return Path(str(resources.files("torcreep").joinpath("products/data/products.toml")))


def _bound_text(lo, lo_open, hi, unit):
    u = "" if unit == "1" else f" {unit}"
    if hi is not None and not math.isinf(hi):
        return f"{'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}{u}"
    return f"any finite number{u}"


def _parse_file(path: Path) -> dict[str, Product]:
    return _parse_doc(read_toml(path, "catalogue_file"), path)


# Read once at import: inside an FMU the package folder may be deleted by the
# host after the first instance, while the module stays in sys.modules.
_BUILTIN_TEXT = builtin_catalogue_path().read_text()


def _parse_text(text: str, path) -> dict[str, Product]:
    return _parse_doc(tomllib.loads(text), path)


def _parse_doc(doc: dict, path) -> dict[str, Product]:
    units = doc.get("units", {})
    products = doc.get("products")
    if not isinstance(products, dict) or not products:
        raise ValueError(f"{path}: no [products.\"NAME\"] table found")
    factors = {}
    for key, (si, *_rest) in PRODUCT_KEYS.items():
        declared = units.get(key, si)
        if declared not in _UNIT_FACTORS[si]:
            raise ValueError(
                f"{path}: [units] {key} = '{declared}' is not accepted; "
                f"accepted units: {', '.join(repr(u) for u in _UNIT_FACTORS[si] if u)}"
            )
        factors[key] = _UNIT_FACTORS[si][declared]
    out: dict[str, Product] = {}
    for name, table in products.items():
        if not isinstance(table, dict):
            raise ValueError(f"{path}: products.'{name}' must be a table")
        values = {}
        for key, (si, lo, lo_open, hi, desc) in PRODUCT_KEYS.items():
            if key not in table and key in OPTIONAL_KEYS:
                values[key] = OPTIONAL_KEYS[key]
                continue
            if key not in table:
                raise ValueError(
                    f"{path}: product '{name}' is missing key '{key}' [{si}] ({desc})")
            raw = table[key]
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise ValueError(
                    f"{path}: product '{name}' key '{key}' = {raw!r} is not a number")
            v = float(raw) * factors[key]
            bad = math.isnan(v) or (math.isinf(v) and not (hi is not None and math.isinf(hi)))
            if not bad and lo is not None:
                bad = v <= lo if lo_open else v < lo
            if not bad and hi is not None:
                bad = v > hi
            if bad:
                raise ValueError(
                    f"{path}: product '{name}' key '{key}' = {raw!r} is outside the "
                    f"accepted range {_bound_text(lo, lo_open, hi, si)}")
            values[key] = v
        for key, (si, lo, hi, desc, default) in PROPERTY_KEYS.items():
            declared = units.get(key, si)
            if declared not in _UNIT_FACTORS[si]:
                raise ValueError(
                    f"{path}: [units] {key} = '{declared}' is not accepted; "
                    f"accepted units: {', '.join(repr(u) for u in _UNIT_FACTORS[si])}")
            raw = table.get(key, default / _UNIT_FACTORS[si][declared])
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise ValueError(f"{path}: product '{name}' key '{key}' = {raw!r} is not a number")
            v = float(raw) * _UNIT_FACTORS[si][declared]
            if not (lo < v <= hi):
                raise ValueError(
                    f"{path}: product '{name}' key '{key}' = {raw!r} is outside the "
                    f"accepted range ({lo:g}, {hi:g}] {si} ({desc})")
            values[key] = v
        known = set(PRODUCT_KEYS) | set(PROPERTY_KEYS) | {"description", "type", "k_source"}
        extra = set(table) - known
        if extra:
            raise ValueError(
                f"{path}: product '{name}' has unknown key(s) "
                f"{', '.join(k + did_you_mean(k, sorted(known)) for k in sorted(extra))}")
        out[name] = Product(name=name, description=str(table.get("description", "")),
                            type=str(table.get("type", "")),
                            k_source=str(table.get("k_source", "")), **values)
    return out


def load_catalogue(path: str | os.PathLike | None = None,
                   include_builtin: bool = True) -> dict[str, Product]:
    """Load the product catalogue.

    Parameters
    ----------
    path : path-like, optional
        A user's catalogue file (same layout as the built-in one). Its products
        are added to the built-in ones; a product of the same name replaces it.
    include_builtin : bool
        Start from the built-in catalogue (Tables 7 and 8).

    Returns
    -------
    dict
        Product name to :class:`Product`.

    Raises
    ------
    ValueError
        A missing key, an out-of-range or non-numeric value or an unknown
        unit; the message names the file, the product and the key.
    """
    cat: dict[str, Product] = {}
    if include_builtin:
        cat.update(_parse_text(_BUILTIN_TEXT, builtin_catalogue_path()))
    if path is not None and str(path) != "":
        cat.update(_parse_file(Path(path)))
    return cat


def get_product(name: str, catalogue_file: str | os.PathLike | None = None) -> Product:
    """One product by name from the built-in catalogue plus ``catalogue_file``.

    Raises
    ------
    ValueError
        ``name`` is not in the catalogue; the message lists the known names.
    """
    cat = load_catalogue(catalogue_file)
    if name not in cat:
        src = f"{builtin_catalogue_path().name}" + (f" + {catalogue_file}" if catalogue_file else "")
        raise ValueError(
            f"product = {name!r} is not in the catalogue ({src}); "
            f"known products: {', '.join(cat)}{did_you_mean(name, cat)}")
    return cat[name]

