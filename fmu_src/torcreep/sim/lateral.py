"""Field simulation with lanes across the rail head: track layout, wander, edge transfer.

An extension beyond the report (docs/model.md, "Lanes and curves"). The
track of :mod:`torcreep.sim.field` gets a lateral dimension: product mass per
(track point, lane) on the rail and per lane on each wheel; the contact band
of each pass sits at the layout's lateral position of the simulated rail plus
the pass's wander; each interaction is
:func:`torcreep.physics.lanes.lane_interaction`.

Engines: :func:`simulate_lanes_reference` (the plain double loop over passes
and points, one lane interaction at a time: the specification) and
:func:`simulate_lanes`: the field simulator's compiled wavefront kernel with the
lateral lanes as a dimension (:func:`torcreep.sim._wavefront.lane_wavefront`), or
without numba numpy, one call per anti-diagonal over all its interactions and
lanes, as :func:`torcreep.sim.field.simulate_field`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from torcreep._validation import check_choice, check_range
from torcreep.errors import TorcreepInputError
from torcreep.physics.lanes import (
    HEAD_WIDTH,
    LANE_WIDTH,
    lane_edges,
    lane_interaction,
    load_primitive,
    outer_lane,
)
from torcreep.physics.tor import TINY, interaction_kernel
from torcreep.sim.field import FieldScenario, _apply_drift, _keep_list, mass_ledger, prepare_passes

__all__ = ["Segment", "TrackLayout", "Lanes", "LaneResult", "simulate_lanes",
           "simulate_lanes_reference", "KINDS", "WANDER_KINDS", "LANE_KEYS", "lane_table"]

KINDS = ("tangent", "transition", "curve")
#: distributions of the per-pass wander (:attr:`TrackLayout.wander_kind`)
WANDER_KINDS = ("normal", "uniform")
#: Default band position on the high (outer) rail of a curve: 12 mm towards the
#: gauge corner. An illustrative assumption, not a measured value. [m]
Y_HIGH = 12e-3
#: Default band position on the low (inner) rail of a curve: 8 mm towards the
#: field side. An illustrative assumption, not a measured value. [m]
Y_LOW = -8e-3


@dataclass(frozen=True)
class Segment:
    """One piece of track layout.

    Attributes
    ----------
    kind : {"tangent", "transition", "curve"}
        Straight track, a transition (the band position goes linearly from
        the previous segment's to the next one's), or a curve.
    length : float
        Segment length. [m]
    radius : float
        Curve radius (descriptive; the band positions are given). [m]
    direction : {"left", "right"}
        Direction of a curve; its outer (high) rail is the other side's rail.
    y_high, y_low : float
        Band position on the high and low rail in a curve, positive towards
        the gauge corner. [m]
    y : float
        Band position on tangent track (both rails). [m]
    sway : float
        Amplitude of a lateral oscillation of the band along the segment,
        A sin(2 pi x / sway_wavelength + phase of the pass) (the wheelset's
        lateral motion in a curve; an illustrative assumption). [m]
    sway_wavelength : float
        Wavelength of the sway. [m]
    """

    kind: str
    length: float
    radius: float = math.inf
    direction: str = "left"
    y_high: float = Y_HIGH
    y_low: float = Y_LOW
    y: float = 0.0
    sway: float = 0.0
    sway_wavelength: float = 30.0

    def __post_init__(self):
        check_choice("kind", self.kind, KINDS)
        check_range("sway", self.sway, 0.0, unit="m")
        check_range("sway_wavelength", self.sway_wavelength, 0.0, lo_open=True, unit="m")
        check_choice("direction", self.direction, ("left", "right"))
        check_range("length", self.length, 0.0, lo_open=True, unit="m")
        check_range("radius", self.radius, 0.0, lo_open=True, unit="m", allow_inf=True)

    def band_y(self, rail: str) -> float:
        """Band position of ``rail`` ("left" or "right") on this segment. [m]"""
        if self.kind == "curve":
            return self.y_low if rail == self.direction else self.y_high
        return self.y


@dataclass(frozen=True)
class TrackLayout:
    """Segments from the applicator on, the simulated rail and the per-pass wander.

    Attributes
    ----------
    segments : tuple of Segment
        From the applicator; beyond the last one its position holds.
    rail : {"left", "right"}
        The rail simulated.
    wander : float
        Standard deviation of the per-pass lateral offset of the band
        (seeded; see ``wander_kind``). [m]
    seed : int
        Seed of the wander. [-]
    wander_kind : {"normal", "uniform"}
        Distribution of the per-pass offset: normal clipped at 3 sigma (the
        default), or uniform on [-sqrt(3) sigma, sqrt(3) sigma] (the same
        standard deviation ``wander``). [-]
    """

    segments: tuple = (Segment("tangent", 1e9),)
    rail: str = "left"
    wander: float = 0.0
    seed: int = 0
    wander_kind: str = "normal"

    def __post_init__(self):
        check_choice("rail", self.rail, ("left", "right"))
        check_choice("wander_kind", self.wander_kind, WANDER_KINDS)
        check_range("wander", self.wander, 0.0, unit="m")
        if not self.segments:
            raise TorcreepInputError("segments is empty; accepted: one or more segments")

    def band_position(self, x) -> np.ndarray:
        """Band position [m] of the rail at track positions ``x`` [m], without wander."""
        x = np.asarray(x, dtype=float)
        segs = self.segments
        ends = np.cumsum([s.length for s in segs])
        starts = ends - np.array([s.length for s in segs])
        ys = np.array([s.band_y(self.rail) for s in segs])
        y = np.full(x.shape, ys[-1])
        for k, s in enumerate(segs):
            inside = (x >= starts[k]) & (x < ends[k])
            if s.kind == "transition":
                y0 = ys[k - 1] if k > 0 else 0.0
                y1 = ys[k + 1] if k + 1 < len(segs) else y0
                t = (x[inside] - starts[k]) / s.length
                y[inside] = y0 + (y1 - y0) * t
            else:
                y[inside] = ys[k]
        return y

    def _per_point(self, x, attr):
        x = np.asarray(x, dtype=float)
        ends = np.cumsum([s.length for s in self.segments])
        k = np.minimum(np.searchsorted(ends, x, side="right"), len(self.segments) - 1)
        return np.array([getattr(s, attr) for s in self.segments])[k]

    def sway_amplitude(self, x) -> np.ndarray:
        """Sway amplitude [m] at track positions ``x`` [m] (that of the segment there)."""
        return self._per_point(x, "sway")

    def sway_angle(self, x) -> np.ndarray:
        """2 pi x / sway_wavelength at track positions ``x`` [m] (the pass's phase added later)."""
        return 2.0 * np.pi * np.asarray(x, dtype=float) / self._per_point(x, "sway_wavelength")

    def phases(self, n_passes: int) -> np.ndarray:
        """Per-pass sway phases [rad], uniform, seeded (seed + 1)."""
        return np.random.default_rng(self.seed + 1).uniform(0.0, 2.0 * np.pi, n_passes)

    def offsets(self, n_passes: int) -> np.ndarray:
        """Per-pass wander offsets [m] (seeded: normal clipped at 3 sigma, or uniform)."""
        if self.wander == 0.0:
            return np.zeros(n_passes)
        if self.wander_kind == "uniform":
            u = np.random.default_rng(self.seed).uniform(-1.0, 1.0, n_passes)
            return self.wander * math.sqrt(3.0) * u
        z = np.random.default_rng(self.seed).standard_normal(n_passes)
        return self.wander * np.clip(z, -3.0, 3.0)

    @classmethod
    def from_dict(cls, doc: dict) -> TrackLayout:
        """From a ``[track]``-style table: ``rail``, ``wander`` [m], ``seed``, ``segments``
        (a list of tables with ``kind``, ``length`` [m], ``radius`` [m], ``direction``,
        ``y_high``, ``y_low``, ``y`` [m])."""
        known = {"rail", "wander", "seed", "segments", "wander_kind"}
        for k in doc:
            if k not in known:
                raise TorcreepInputError(f"layout key {k!r} is unknown; accepted: {sorted(known)}")
        seg_keys = {f.name for f in dataclasses.fields(Segment)}
        for i, s in enumerate(doc.get("segments", [])):
            if not isinstance(s, dict) or "kind" not in s or "length" not in s:
                raise TorcreepInputError(f"segments[{i}] must be a table with at least 'kind' and "
                                         "'length'")
            bad = sorted(set(s) - seg_keys)
            if bad:
                raise TorcreepInputError(f"segments[{i}]: unknown key(s) {', '.join(bad)}; accepted: "
                                         f"{', '.join(sorted(seg_keys))}")
        segs = tuple(Segment(**s) for s in doc.get("segments", [{"kind": "tangent",
                                                                  "length": 1e9}]))
        return cls(segments=segs, rail=doc.get("rail", "left"),
                   wander=float(doc.get("wander", 0.0)), seed=int(doc.get("seed", 0)),
                   wander_kind=str(doc.get("wander_kind", "normal")))


#: Keys of a ``[lanes]`` table (:class:`Lanes`'s numbers): head_width [m], lane_width [m],
#: edge_share [-]
LANE_KEYS = ("head_width", "lane_width", "edge_share")


def lane_table(table, where: str, keys=LANE_KEYS) -> dict:
    """A ``[lanes]`` table's entries, checked: known keys, numbers.

    Parameters
    ----------
    table : dict
        The table (a scenario's, a survey's, a layout file's or a model.toml's).
    where : str
        The file (or source) named in messages, as ``{where}: unknown key
        'lanes.k'; known: ...`` and ``{where}: lanes.k = v is not a number``.
    keys : tuple of str
        The accepted keys (default :data:`LANE_KEYS`; a model.toml adds
        ``lane_count``).

    Returns
    -------
    dict
        The table's entries as given (numbers; their ranges are checked where
        they are used, e.g. :class:`Lanes`).

    Notes
    -----
    The one parser of ``[lanes]`` tables (:meth:`Lanes.from_table`,
    :func:`torcreep.sim.extensions.read_model_lanes`). Standard library only
    (on the FMU's path).
    """
    if not isinstance(table, dict):
        raise TorcreepInputError(f"{where}: lanes must be a table")
    for k, v in table.items():
        if k not in keys:
            raise TorcreepInputError(f"{where}: unknown key 'lanes.{k}'; known: {', '.join(keys)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TorcreepInputError(f"{where}: lanes.{k} = {v!r} is not a number")
    return dict(table)


@dataclass(frozen=True)
class Lanes:
    """The lateral model: lanes, layout and edge transfer.

    Attributes
    ----------
    head_width : float
        Rail head width carrying lanes (default 72 mm, 60E1). [m]
    lane_width : float
        Lane width (default 2 mm). [m]
    edge_share : float
        Share of the product entering each covered lane squeezed to the
        band's edges onto the wheel (0: the report's model). [-]
    layout : TrackLayout
        Band position along the track and per-pass wander.
    """

    head_width: float = HEAD_WIDTH
    lane_width: float = LANE_WIDTH
    edge_share: float = 0.0
    layout: TrackLayout = field(default_factory=TrackLayout)

    def __post_init__(self):
        check_range("edge_share", self.edge_share, 0.0, 1.0)
        lane_edges(self.head_width, self.lane_width)  # validates

    @classmethod
    def from_table(cls, table, where: str, track=None) -> Lanes:
        """Lanes from a ``[lanes]`` table and a ``[track]``-style table.

        Parameters
        ----------
        table : dict or None
            ``head_width`` [m], ``lane_width`` [m], ``edge_share`` [-]
            (:func:`lane_table`); missing ones keep their defaults.
        where : str
            The file (or source) named in messages.
        track : dict or None
            The layout (:meth:`TrackLayout.from_dict`); None: the default
            layout (a tangent, no wander).

        Returns
        -------
        Lanes

        Notes
        -----
        Every error names ``where``: unknown keys and non-numbers as
        :func:`lane_table`, a bad layout as ``{where}: layout: ...``, a value
        out of range as ``{where}: lanes: ...``.
        """
        values = {k: float(v) for k, v in lane_table(table or {}, where).items()}
        try:
            layout = TrackLayout.from_dict(dict(track)) if track is not None else TrackLayout()
        except (TypeError, ValueError) as exc:
            raise TorcreepInputError(f"{where}: layout: {exc}") from None
        try:
            return cls(layout=layout, **values)
        except ValueError as exc:
            raise TorcreepInputError(f"{where}: lanes: {exc}") from None

    @property
    def edges(self) -> np.ndarray:
        """Lane edges across the head. [m]"""
        return lane_edges(self.head_width, self.lane_width)


@dataclass
class LaneResult:
    """Result of a lane field simulation.

    Attributes
    ----------
    x : ndarray, shape (n_points,)
        Track positions. [m]
    y : ndarray, shape (n_lanes,)
        Lane centres. [m]
    kept_passes : list of int
        1-based kept passes.
    mu : ndarray, shape (len(kept), n_points)
        Friction of each kept pass's contact (load-weighted over its lanes). [-]
    band_y : ndarray, shape (len(kept), n_points)
        Band centre of each kept pass. [m]
    m_rail, m_wheel : ndarray, shape (len(kept), n_points, n_lanes)
        Rail mass after the pass and wheel mass leaving each point, per lane. [kg]
    rail_final : ndarray, shape (n_points, n_lanes)
        Rail mass after the last pass. [kg]
    summary : dict of ndarray, shape (n_passes,)
        ``mu_mean``, ``mu_end``, ``consumed_kg``, ``carried_off_kg``.
    ledger : dict
        As :class:`torcreep.sim.field.FieldResult`'s.
    lane_interactions : int
        Covered-lane interactions (one lane's Eq. 3-9) evaluated.
    """

    x: np.ndarray
    y: np.ndarray
    kept_passes: list
    mu: np.ndarray
    band_y: np.ndarray
    m_rail: np.ndarray
    m_wheel: np.ndarray
    rail_final: np.ndarray
    summary: dict
    ledger: dict
    lane_interactions: int = 0


def _setup(sc: FieldScenario, lanes: Lanes):
    pre = prepare_passes(sc)._asdict()  # PassTable (a NamedTuple) by field name
    P = sc.traffic.n_passes
    _, b = sc.geometry.semi_axes(sc.traffic.per_pass("Q"))
    b = np.broadcast_to(np.where(b > 0, b, 1.0), (P,))
    lay = lanes.layout
    y0 = lay.band_position(sc.x)
    yp = lay.offsets(P)
    sway = (lay.sway_amplitude(sc.x), lay.sway_angle(sc.x), lay.phases(P))
    return pre, np.asarray(b, dtype=float), y0, yp, sway


def _band_y(y0, yp, sway, i, j):
    """Band centre [m] of pass(es) j at point(s) i: layout + wander + sway."""
    amp, ang, ph = sway
    return y0[i] + yp[j] + amp[i] * np.sin(ang[i] + ph[j])


def _shares(y, b, edges):
    """Load shares per lane for patch centres y [m] (any shape) and half-widths b [m]."""
    u = (edges - np.asarray(y)[..., None]) / np.asarray(b)[..., None]
    g = load_primitive(u)
    s = g[..., 1:] - g[..., :-1]  # np.diff's values, without its Python-level overhead
    return s / np.maximum(s.sum(axis=-1, keepdims=True), TINY)


def application_shares(shares, y):
    """Shares by which an application at x_0 enters the rail lanes.

    Parameters
    ----------
    shares : ndarray, shape (n_lanes,)
        Load shares of the passing wheel's patch at x_0 (:func:`_shares`). [-]
    y : float
        Lateral position of that patch's centre. [m]

    Returns
    -------
    ndarray, shape (n_lanes,)
        ``shares`` itself if the patch covers a lane (the first wheel spreads
        the band by its load shares), else 1 on the outer lane on the patch's
        side (:func:`torcreep.physics.lanes.outer_lane`) and 0 elsewhere. [-]

    Notes
    -----
    The one rule "which lanes receive an application" (docs/model.md, "Lanes
    and curves"), called by :func:`simulate_lanes_reference`, the numpy
    engine of :func:`simulate_lanes` and the FMU's rail
    (:mod:`torcreep.sim.rail`); the compiled engine (:mod:`torcreep.sim._wavefront`)
    tests "covers no lane" on the shares it computes and calls the compiled
    :func:`~torcreep.physics.lanes.outer_lane`. It sums to 1 in both cases,
    so no application is lost and the mass ledger closes.
    """
    if (shares > 0.0).any():
        return shares
    s = np.zeros(shares.shape)
    s[outer_lane(y, s.size)] = 1.0
    return s


def _lane_result(sc, pre, kept, edges, rail, out, summ, consumed, carried, count):
    """What every lane engine returns: the ledger, the clean-friction drift, a LaneResult.

    ``consumed`` and ``carried`` are the engine's totals [kg]; ``out`` and ``summ`` its
    kept profiles and per-pass summaries, rescaled in place by the drift extension.
    """
    ledger = mass_ledger(math.fsum(pre["band"]), math.fsum(pre["dispensed"]), rail.ravel(), 0.0,
                     consumed, carried)
    if sc.mu_clean_drift is not None:
        _apply_drift(sc, pre, kept, out, summ)
    return LaneResult(x=sc.x, y=0.5 * (edges[1:] + edges[:-1]), kept_passes=kept,
                      rail_final=rail, summary=summ, ledger=ledger, lane_interactions=count,
                      **out)


def simulate_lanes_reference(sc: FieldScenario, lanes: Lanes, keep=None) -> LaneResult:
    """The plain double loop over passes and points, one lane interaction at a time.

    Parameters
    ----------
    sc : FieldScenario
        Product, applicator, traffic and track.
    lanes : Lanes
        Lanes, layout and edge transfer.
    keep : iterable of int, "all" or None
        1-based passes whose profiles are returned; default the last pass.

    Returns
    -------
    LaneResult

    Notes
    -----
    R11-R13 per lane: the application of pass j goes into the rail lanes at
    x_0 by pass j's load shares there (the first wheel spreads the band), or
    into the outer lane on its side if that patch covers no lane
    (:func:`application_shares`); every wheel arrives clean. Obviously
    correct and slow. A ``clean_friction_drift`` (``sc.mu_clean_drift``) is
    applied to the frictions afterwards, as by the one-lane simulator
    (:func:`torcreep.sim.field._apply_drift`; Eq. 8 is affine in the clean
    friction at a given mass, lane by lane).
    """
    P, n = sc.traffic.n_passes, sc.n_points
    kept = _keep_list(keep, P)
    pre, b, y0, yp, sway = _setup(sc, lanes)
    edges = lanes.edges
    nl = edges.size - 1
    prod, mu_clean = sc.product, sc.polach.mu0
    rail = np.zeros((n, nl))
    out = dict(mu=np.zeros((len(kept), n)), band_y=np.zeros((len(kept), n)),
               m_rail=np.zeros((len(kept), n, nl)), m_wheel=np.zeros((len(kept), n, nl)))
    summ = dict(mu_mean=np.zeros(P), mu_end=np.zeros(P), consumed_kg=np.zeros(P),
                carried_off_kg=np.zeros(P))
    consumed, carried = [], []
    count = 0
    for j in range(P):
        if pre["apply"][j]:
            ya = _band_y(y0, yp, sway, 0, j)
            rail[0] += pre["band"][j] * application_shares(_shares(ya, b[j], edges), ya)
        wheel = np.zeros(nl)
        mus = []
        for i in range(n):
            y = _band_y(y0, yp, sway, i, j)
            if pre["loaded"][j]:
                s = _shares(y, b[j], edges)
                count += int(np.count_nonzero(s > 0.0))
                r, w, dm, mu, _ = lane_interaction(rail[i], wheel, s, i + 1.0, pre["m0"][j],
                                                   prod, mu_clean, pre["f_p"][j],
                                                   pre["f_c"][j], lanes.edge_share)
            else:
                r, w, dm, mu = rail[i], wheel, np.zeros(nl), mu_clean
            rail[i], wheel = r, w
            consumed.append(math.fsum(dm))
            summ["consumed_kg"][j] += math.fsum(dm)
            mus.append(mu)
            if j + 1 in kept:
                kk = kept.index(j + 1)
                out["mu"][kk, i], out["band_y"][kk, i] = mu, y
                out["m_rail"][kk, i], out["m_wheel"][kk, i] = r, w
        carried.append(math.fsum(wheel))
        summ["carried_off_kg"][j] = carried[-1]
        summ["mu_mean"][j], summ["mu_end"][j] = np.mean(mus), mus[-1]
    return _lane_result(sc, pre, kept, edges, rail, out, summ, math.fsum(consumed),
                        math.fsum(carried), count)


def _interaction_lanes(r_in, w_in, s, N, m0, prod, mu_clean, f_p, f_c, edge_share):
    """lane_interaction over rows: r_in, w_in, s of shape (L, n_lanes); N, m0, f_p, f_c (L,)."""
    cov = s > 0.0
    ss = np.where(cov, s, 1.0)
    if edge_share > 0.0:
        squeezed = np.sum(np.where(cov, r_in + w_in, 0.0), axis=1) * edge_share
        keep = np.where(cov, 1.0 - edge_share, 1.0)
        r_e, w_e = r_in * keep, w_in * keep
    else:
        r_e, w_e = r_in, w_in
    r, w, dm, mu = interaction_kernel(r_e / ss, w_e / ss, N[:, None], m0[:, None], prod, mu_clean,
                                f_p[:, None], f_c[:, None])
    r_out = np.where(cov, r * ss, r_in)
    w_out = np.where(cov, w * ss, w_in)
    dm_out = np.where(cov, dm * ss, 0.0)
    mu_c = np.sum(np.where(cov, s * mu, 0.0), axis=1)
    mu_c = np.where(cov.any(axis=1), mu_c, mu_clean)  # a patch covering no lane: clean
    if edge_share > 0.0:
        nl = s.shape[1]
        idx = np.arange(nl)
        first = np.min(np.where(cov, idx, nl), axis=1)
        last = np.max(np.where(cov, idx, -1), axis=1)
        rows = np.arange(s.shape[0])
        np.add.at(w_out, (rows, np.maximum(first - 1, 0)), 0.5 * squeezed)
        np.add.at(w_out, (rows, np.minimum(last + 1, nl - 1)), 0.5 * squeezed)
    return r_out, w_out, dm_out, mu_c


#: Engines of :func:`simulate_lanes` ("auto": "compiled" where numba is installed).
LANE_ENGINES = ("auto", "compiled", "numpy")


def simulate_lanes(sc: FieldScenario, lanes: Lanes, keep=None, engine: str = "auto"
                   ) -> LaneResult:
    """Lane field simulation (fast paths).

    Same parameters and result as :func:`simulate_lanes_reference`, plus
    ``engine``: ``"numpy"`` evaluates all interactions of one anti-diagonal
    j + i = d and all their lanes in one numpy call (their inputs are
    independent, as in :func:`torcreep.sim.field.simulate_field`);
    ``"compiled"`` is the field simulator's wavefront kernel over the lanes
    (:func:`torcreep.sim._wavefront.lane_wavefront`: 32 passes side by side, each
    pass's covered lanes gathered into one vector, equal to the reference to
    round-off), covered lanes only; ``"auto"``:
    ``"compiled"`` where numba is installed. The result's ``lane_interactions``
    counts the covered-lane interactions evaluated (compiled engine; the
    numpy engine evaluates every lane and counts the covered ones).
    """
    check_choice("engine", engine, LANE_ENGINES)
    if sc.consumption_along is not None:
        raise TorcreepInputError("consumption_along (a factor per pass and point) is not run with "
                                 "lanes; accepted: None")
    if engine == "auto":
        from torcreep.sim import _fastloop

        engine = "compiled" if _fastloop.available() else "numpy"
    if engine == "compiled":
        return _simulate_lanes_compiled(sc, lanes, keep)
    P, n = sc.traffic.n_passes, sc.n_points
    kept = _keep_list(keep, P)
    kept0 = np.array(kept, dtype=np.int64) - 1
    pre, b, y0, yp, sway = _setup(sc, lanes)
    edges = lanes.edges
    nl = edges.size - 1
    prod, mu_clean = sc.product, sc.polach.mu0
    rail, wout, w_in = np.zeros((n, nl)), np.zeros((n, nl)), np.zeros((n, nl))
    N = np.arange(1, n + 1, dtype=float)
    out = dict(mu=np.zeros((len(kept), n)), band_y=np.zeros((len(kept), n)),
               m_rail=np.zeros((len(kept), n, nl)), m_wheel=np.zeros((len(kept), n, nl)))
    summ = dict(mu_mean=np.zeros(P), mu_end=np.zeros(P), consumed_kg=np.zeros(P),
                carried_off_kg=np.zeros(P))
    consumed, carried = [], []
    apply, band, m0 = pre["apply"], pre["band"], pre["m0"]
    f_p, f_c, loaded = (np.asarray(pre[k]) for k in ("f_p", "f_c", "loaded"))
    count = 0
    for d in range(P + n - 1):
        i_lo, i_hi = max(0, d - (P - 1)), min(n - 1, d)
        j_lo, j_hi = d - i_hi, d - i_lo
        if i_lo == 0 and apply[d]:
            ya = _band_y(y0, yp, sway, 0, d)
            rail[0] += band[d] * application_shares(_shares(ya, b[d], edges), ya)
        sl = slice(i_lo, i_hi + 1)
        jj = np.arange(j_hi, j_lo - 1, -1)  # pass of each point i_lo .. i_hi
        L = i_hi - i_lo + 1
        if i_lo == 0:
            w_in[0] = 0.0
            w_in[1:L] = wout[0:i_hi]
        else:
            w_in[:L] = wout[i_lo - 1:i_hi]
        y = _band_y(y0, yp, sway, sl, jj)
        s = _shares(y, b[jj], edges)
        s = np.where(loaded[jj][:, None], s, 0.0)  # an unloaded wheel does not interact
        count += int(np.count_nonzero(s > 0.0))
        r, w, dm, mu = _interaction_lanes(rail[sl], w_in[:L], s, N[sl], m0[jj], prod,
                                          mu_clean, f_p[jj], f_c[jj], lanes.edge_share)
        mu = np.where(loaded[jj], mu, mu_clean)
        rail[sl] = r
        wout[sl] = w
        dsum = dm.sum(axis=1)
        consumed.append(math.fsum(dsum))
        summ["consumed_kg"][jj] += dsum
        summ["mu_mean"][jj] += mu / n
        if i_hi == n - 1:
            carried.append(math.fsum(w[-1]))
            summ["mu_end"][j_lo] = mu[-1]
            summ["carried_off_kg"][j_lo] = carried[-1]
        a_, b_ = np.searchsorted(kept0, [j_lo, j_hi + 1])
        for kk in range(a_, b_):
            idx = d - kept0[kk] - i_lo
            out["mu"][kk, idx + i_lo] = mu[idx]
            out["band_y"][kk, idx + i_lo] = y[idx]
            out["m_rail"][kk, idx + i_lo] = r[idx]
            out["m_wheel"][kk, idx + i_lo] = w[idx]
    return _lane_result(sc, pre, kept, edges, rail, out, summ, math.fsum(consumed),
                        math.fsum(carried), count)


def _simulate_lanes_compiled(sc, lanes, keep):
    from torcreep.sim import _wavefront

    P, n = sc.traffic.n_passes, sc.n_points
    kept = _keep_list(keep, P)
    pre, b, y0, yp, sway = _setup(sc, lanes)
    edges = np.ascontiguousarray(lanes.edges)
    nl = edges.size - 1
    rail = np.zeros((n, nl))
    out = dict(mu=np.zeros((len(kept), n)), band_y=np.zeros((len(kept), n)),
               m_rail=np.zeros((len(kept), n, nl)), m_wheel=np.zeros((len(kept), n, nl)))
    mu_sum, mu_min = np.zeros(P), np.full(P, np.inf)
    summ = dict(mu_mean=None, mu_end=np.zeros(P), consumed_kg=np.zeros(P),
                carried_off_kg=np.zeros(P))
    acc, count = np.zeros(4), np.zeros(1)
    c = lambda k: np.ascontiguousarray(np.broadcast_to(np.asarray(pre[k]), (P,)))  # noqa: E731
    f = lambda v: np.ascontiguousarray(v, dtype=float)  # noqa: E731
    amp, ang, ph = sway
    arrays = _wavefront.FieldArrays(
        apply=c("apply"), band=f(c("band")), m0=f(c("m0")), f_p=f(c("f_p")), f_c=f(c("f_c")),
        loaded=c("loaded"), rail=rail, kept=np.array(kept, dtype=np.int64) - 1,
        out_mu=out["mu"], out_rail=out["m_rail"], out_wheel=out["m_wheel"], mu_sum=mu_sum,
        mu_min=mu_min, mu_end=summ["mu_end"], cons=summ["consumed_kg"],
        off=summ["carried_off_kg"], acc=acc)
    width = float(lanes.lane_width)
    if not np.array_equal(edges, (np.arange(nl + 1) - nl / 2.0) * width):  # the kernel's edges
        raise RuntimeError("lane edges are not lane_edges(head_width, lane_width)")
    geometry = _wavefront.LaneGeometry(
        edges=edges, width=width, b=f(b), yp=f(yp), sin_p=f(np.sin(ph)), cos_p=f(np.cos(ph)), y0=f(y0),
        amp=f(amp), sin_a=f(np.sin(ang)), cos_a=f(np.cos(ang)), out_y=out["band_y"],
        count=count)
    _wavefront.lane_wavefront(arrays, geometry, sc.product.params, sc.polach.mu0,
                              float(lanes.edge_share))
    summ["mu_mean"] = mu_sum / n
    return _lane_result(sc, pre, kept, edges, rail, out, summ, float(acc[0]), float(acc[2]),
                        int(count[0]))
