"""Summary metrics of one field scenario: friction over zones, reach, product use, Tγ.

Every metric is taken over a window of passes (axles) and, where it is about
friction, over chosen zones of the track (intervals of distance from the
applicator). The metric columns and their units are listed in :data:`METRICS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torcreep._reach import reach as shared_reach
from torcreep._reach import reach_index
from torcreep._validation import check_range
from torcreep.defaults import REACH_TOLERANCE
from torcreep.errors import TorcreepInputError

__all__ = ["METRICS", "MetricSettings", "zone_mask", "reach", "share_in_band", "scenario_metrics",
           "profile_metrics", "clean_damage_rows", "summary_row"]

#: metric column -> (unit, description)
METRICS: dict[str, tuple[str, str]] = {
    "mu_mean": ("-", "mean friction over the zones and the window's passes"),
    "mu_min": ("-", "lowest friction over the zones and the window's passes"),
    "mu_max": ("-", "highest friction over the zones and the window's passes"),
    "share_in_band": ("-", "share of the window's axles whose friction stays inside the band "
                           "at every zone point (NaN without a band)"),
    "reach_m": ("m", "distance from the applicator beyond which the window-mean friction "
                     "stays within reach_tolerance of mu_clean (the track end if it never does)"),
    "reached": ("-", "whether friction returns within reach_tolerance of mu_clean on the track"),
    "dispensed_kg": ("kg", "product dispensed by the applicator (dose x activations)"),
    "applied_kg": ("kg", "product put into the running band (x pick-up efficiency)"),
    "consumed_kg": ("kg", "product consumed in the contacts"),
    "carried_off_kg": ("kg", "product carried off the end of the track by the wheels"),
    "on_rail_kg": ("kg", "product left on the rail after the last axle"),
    "product_g_per_1000_axles": ("g", "product dispensed per 1000 axles"),
    "product_L_per_1000_axles": ("L", "product dispensed per 1000 axles, by volume "
                                      "(NaN without a density)"),
    "activations": ("-", "applicator activations"),
    "tgamma_mean_N": ("N", "mean Tγ = -(Fx cx + Fy cy) per contact over the zones and window "
                           "(torcreep.sim.damage.field_damage)"),
    "tgamma_max_N": ("N", "highest Tγ per contact over the zones and window"),
    "fi_surf_mean": ("-", "mean surface fatigue index FI_surf over the zones and window "
                          "(torcreep.physics.damage; shear yield 300 MPa, an assumption)"),
    "fi_surf_max": ("-", "highest FI_surf over the zones and window (> 0: surface fatigue "
                         "beyond shakedown)"),
}


def _pair(value, name: str) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise TorcreepInputError(f"{name} = {value!r} is not a pair of numbers [low, high]")
    return float(value[0]), float(value[1])


@dataclass(frozen=True)
class MetricSettings:
    """What the metrics are taken over.

    Attributes
    ----------
    zones : tuple of (float, float), or None
        Intervals [start, end] of distance from the applicator; None for the
        whole track. [m]
    passes : (int, int)
        First and last pass (axle) of the window, 1-based; last 0 = the last pass. [-]
    band : (float, float) or None
        Target friction band [low, high] for ``share_in_band``. [-]
    reach_tolerance : float
        Friction within this of mu_clean counts as returned (``reach_m``). [-]
    """

    zones: tuple | None = None
    passes: tuple = (1, 0)
    band: tuple | None = None
    reach_tolerance: float = REACH_TOLERANCE

    def __post_init__(self):
        if self.zones is not None:
            if not self.zones:
                raise TorcreepInputError("zones = [] is empty: give at least one [start, end] in m")
            for i, (a, b) in enumerate(self.zones):
                if not (math.isfinite(a) and math.isfinite(b) and a < b):
                    raise TorcreepInputError(f"zones[{i}] = [{a:g}, {b:g}] m is empty: accepted start < end")
        first, last = self.passes
        if first < 1 or last < 0 or (last and last < first):
            raise TorcreepInputError(f"passes = [{first}, {last}] is not a window of passes: accepted "
                                     "1 <= first <= last, or last = 0 for the last pass")
        if self.band is not None:
            lo, hi = self.band
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise TorcreepInputError(f"band = [{lo:g}, {hi:g}] is empty: accepted low < high")
        check_range("reach_tolerance", self.reach_tolerance, 0.0, lo_open=True)

    @classmethod
    def from_dict(cls, d: dict, where: str = "metrics") -> "MetricSettings":
        """From the study file's [metrics] table (zones, passes, band, reach_tolerance)."""
        if not isinstance(d, dict):
            raise TorcreepInputError(f"{where} must be a table")
        unknown = set(d) - {"zones", "passes", "band", "reach_tolerance"}
        if unknown:
            raise TorcreepInputError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; known: "
                                     "zones, passes, band, reach_tolerance")
        zones = d.get("zones")
        if zones is not None:
            if not isinstance(zones, list):
                raise TorcreepInputError(f"{where}.zones = {zones!r} is not a list of [start, end] in m")
            if zones and isinstance(zones[0], (int, float)):
                zones = [zones]  # one zone written as [start, end]
            zones = tuple(_pair(z, f"zones[{i}]") for i, z in enumerate(zones))
        passes = d.get("passes", [1, 0])
        if not (isinstance(passes, list) and len(passes) == 2
                and all(isinstance(p, int) and not isinstance(p, bool) for p in passes)):
            raise TorcreepInputError(f"{where}.passes = {passes!r} is not [first, last] (whole numbers; "
                                     "last 0 = the last pass)")
        band = d.get("band")
        rt = d.get("reach_tolerance", REACH_TOLERANCE)
        if isinstance(rt, bool) or not isinstance(rt, (int, float)):
            raise TorcreepInputError(f"{where}.reach_tolerance = {rt!r} is not a number")
        return cls(zones=zones, passes=tuple(passes),
                   band=None if band is None else _pair(band, "band"), reach_tolerance=float(rt))

    def to_dict(self) -> dict:
        """The settings as plain data (for hashing and sending to workers)."""
        return {"zones": None if self.zones is None else [list(z) for z in self.zones],
                "passes": list(self.passes),
                "band": None if self.band is None else list(self.band),
                "reach_tolerance": self.reach_tolerance}

    @classmethod
    def of(cls, d: dict) -> "MetricSettings":
        """Inverse of :meth:`to_dict`."""
        return cls(zones=None if d["zones"] is None else tuple(tuple(z) for z in d["zones"]),
                   passes=tuple(d["passes"]), band=None if d["band"] is None else tuple(d["band"]),
                   reach_tolerance=d["reach_tolerance"])

    def window(self, n_passes: int) -> list[int]:
        """The window's passes (1-based) for a scenario of ``n_passes`` passes."""
        first, last = self.passes
        last = last or n_passes
        if last > n_passes:
            raise TorcreepInputError(f"passes = [{first}, {last}] is off the traffic: the scenario has "
                                     f"{n_passes} passes")
        return list(range(first, last + 1))

    def check_track(self, track_length: float, x: np.ndarray | None = None) -> None:
        """ValueError if a zone is off the track [0, track_length] or holds no track point."""
        for i, (a, b) in enumerate(self.zones or ()):
            if a < 0 or b > track_length * (1 + 1e-12):
                raise TorcreepInputError(f"zones[{i}] = [{a:g}, {b:g}] m is off the track (0 to "
                                         f"{track_length:g} m from the applicator)")
        if x is not None and self.zones is not None and not zone_mask(x, self.zones).any():
            raise TorcreepInputError(f"zones = {[list(z) for z in self.zones]} m hold no track point "
                                     f"(points every {x[1] - x[0] if x.size > 1 else 0:.3g} m)")


def zone_mask(x, zones) -> np.ndarray:
    """Track points inside any zone [start, end] (inclusive).

    Parameters
    ----------
    x : ndarray
        Track point positions. [m]
    zones : iterable of (float, float) or None
        Intervals; None for the whole track. [m]
    """
    x = np.asarray(x, dtype=float)
    if zones is None:
        return np.ones(x.shape, dtype=bool)
    mask = np.zeros(x.shape, dtype=bool)
    for a, b in zones:
        mask |= (x >= a) & (x <= b)
    return mask


def reach(x, mu_profile, mu_clean: float, tolerance: float = REACH_TOLERANCE) -> tuple[float, bool]:
    """Where friction has returned within ``tolerance`` of clean and stays there.

    The one-sided rule of :func:`torcreep._reach.reach` (returned means
    mu >= mu_clean - tolerance; friction above clean counts as returned),
    measured from the applicator.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Track point positions. [m]
    mu_profile : ndarray, shape (n,)
        Friction along the track. [-]
    mu_clean : float
        Clean-rail friction. [-]
    tolerance : float
        Returned means mu >= mu_clean - tolerance. [-]

    Returns
    -------
    (float, bool)
        The first point from which friction stays returned [m] (0 when it is
        everywhere; the last point when it never returns), and whether it returns.
    """
    return shared_reach(x, mu_profile, lower=mu_clean - tolerance, beyond="end", everywhere=0.0)


def share_in_band(mu, mask, band) -> float:
    """Share of the passes (rows of ``mu``) whose friction is inside ``band`` at every zone point.

    Parameters
    ----------
    mu : ndarray, shape (passes, n)
        Friction per pass and track point. [-]
    mask : ndarray of bool, shape (n,)
        Zone points.
    band : (float, float)
        Inclusive band [low, high]. [-]
    """
    z = np.asarray(mu)[:, mask]
    ok = np.all((z >= band[0]) & (z <= band[1]), axis=1)
    return float(np.mean(ok)) if ok.size else math.nan


def _zone_view(mu, mask):
    """``mu[..., mask]``: a view where the zone points are one run of points, else a copy."""
    idx = np.flatnonzero(mask)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return mu[..., idx[0]:idx[-1] + 1]
    return mu[..., mask]


def clean_damage_rows(sc, passes) -> tuple:
    """What :func:`profile_metrics` needs of a scenario's clean rail at ``passes`` (1-based):
    T-gamma [N], FI_surf's slope and offset in mu / mu_clean [-], and mu_clean [-] of each
    (torcreep.sim.damage.clean_damage and clean_friction; Eq. 2)."""
    from torcreep.sim.damage import clean_damage, clean_friction

    rows = np.asarray(passes, dtype=np.int64) - 1
    tg0, fi0, off = clean_damage(sc)
    return tg0[rows], (fi0 - off)[rows], off[rows], clean_friction(sc)[rows]


def profile_metrics(x, mu, mask, mu_clean, tolerance: float, band, damage) -> dict:
    """The friction, reach and damage metrics of S scenarios of one track at once.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Track points. [m]
    mu : ndarray, shape (S, K, n)
        Friction of the window's K passes of each scenario. [-]
    mask : ndarray of bool, shape (n,)
        Zone points (:func:`zone_mask`).
    mu_clean : ndarray, shape (S,)
        Each scenario's clean friction (for the reach). [-]
    tolerance : float
        reach_tolerance. [-]
    band : (float, float) or None
        Friction band of ``share_in_band``. [-]
    damage : tuple of ndarray, shape (K,)
        :func:`clean_damage_rows` of the window's passes (the same for the S scenarios).

    Returns
    -------
    dict of ndarray, shape (S,)
        The metrics of :data:`METRICS` that come from the profiles.

    Notes
    -----
    Per pass of the zones: the sum, the highest and the lowest friction. T-gamma and
    FI_surf are affine in a contact's friction at a pass's conditions (Eq. 2, as
    torcreep.sim.damage.field_damage: slope x mu / mu_clean + offset), so their zone
    maxima are their values at the pass's highest or lowest friction (by the slope's
    sign: the same rounded products as point by point) and their means come from the
    pass sums. One scenario (S = 1, :func:`scenario_metrics`) and many (a study's
    batch, torcreep.studies._batched) give the same numbers bit for bit.
    """
    z = _zone_view(mu, mask)
    S, K, m = z.shape
    rs, zmax, zmin = z.sum(axis=2), z.max(axis=2), z.min(axis=2)  # (S, K)
    out = {"mu_mean": rs.sum(axis=1) / (K * m), "mu_min": zmin.min(axis=1),
           "mu_max": zmax.max(axis=1)}
    if band is not None:  # inside the band at every zone point
        out["share_in_band"] = ((zmin >= band[0]) & (zmax <= band[1])).mean(axis=1)
    else:
        out["share_in_band"] = np.full(S, math.nan)
    n = mu.shape[2]  # the rule of reach(), for S profiles at once
    i = reach_index(mu.mean(axis=1), lower=(np.asarray(mu_clean, dtype=float) - tolerance)[:, None])
    out["reach_m"] = np.where(i == 0, 0.0, np.asarray(x, dtype=float)[np.minimum(i, n - 1)])
    out["reached"] = i < n
    tg0, slope, off, mu_c = damage
    out["tgamma_mean_N"] = (tg0 * (rs / mu_c)).sum(axis=1) / (K * m)
    out["tgamma_max_N"] = (tg0 * (np.where(tg0 >= 0, zmax, zmin) / mu_c)).max(axis=1)
    out["fi_surf_mean"] = (slope * (rs / mu_c) + m * off).sum(axis=1) / (K * m)
    out["fi_surf_max"] = (slope * (np.where(slope >= 0, zmax, zmin) / mu_c) + off).max(axis=1)
    return out


def summary_row(profile: dict, i: int, ledger: dict, activations: int, n_passes: int,
                density: float | None) -> dict:
    """The metric dictionary (:data:`METRICS`) of scenario ``i`` of :func:`profile_metrics`'
    arrays, with its ledger (torcreep.sim.field's) and applicator activations."""
    per_axle = ledger["dispensed_kg"] / n_passes
    row = {k: float(v[i]) for k, v in profile.items()}
    row["reached"] = bool(profile["reached"][i])
    row.update({k: float(ledger[k]) for k in ("dispensed_kg", "applied_kg", "consumed_kg",
                                              "carried_off_kg", "on_rail_kg")})
    row.update(product_g_per_1000_axles=per_axle * 1e3 * 1000,
               product_L_per_1000_axles=per_axle / density * 1e3 * 1000 if density else math.nan,
               activations=float(activations))
    return {k: row[k] for k in METRICS}


def scenario_metrics(sc, result, settings: MetricSettings, density: float | None) -> dict:
    """The summary metrics (:data:`METRICS`) of one field result.

    Parameters
    ----------
    sc : FieldScenario
        The scenario simulated.
    result : FieldResult
        Its result, with profiles kept for exactly the window's passes.
    settings : MetricSettings
        Zones, window, band, reach tolerance.
    density : float or None
        Product density for the volume per 1000 axles. [kg/m^3]
    """
    from torcreep.sim.field import application_passes

    P = sc.traffic.n_passes
    window = settings.window(P)
    if list(result.kept_passes) != window:
        raise TorcreepInputError("the result's kept passes are not the metric window")
    settings.check_track(sc.track_length, result.x)
    mask = zone_mask(result.x, settings.zones)
    prof = profile_metrics(result.x, np.asarray(result.mu)[None], mask, np.array([sc.polach.mu0]),
                           settings.reach_tolerance, settings.band,
                           clean_damage_rows(sc, window))
    activations = int(np.count_nonzero(application_passes(sc.applicator, P))) \
        if sc.applied is None else int(np.count_nonzero(np.asarray(sc.applied) > 0))
    return summary_row(prof, 0, result.ledger, activations, P, density)
