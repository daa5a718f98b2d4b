"""Blind cases for ``torcreep diagnose``, generated independently of torcreep.diagnosis.

The generator below is this module's own small re-implementation of the
report's model, written from the equations (docs/model.md), not from
torcreep's code paths:

- twin-disc and full-scale rigs: the repeated-contact mass recursion
  (Eq. 10: m^j + dm^j = m^{j-1} + m_a^j, friction from the entering mass),
  Eq. 3-8 for consumption and friction, and Polach's clean curve for pure
  longitudinal creepage (Polach 2005 eqs. 8 and 12), scaled by mu/mu_clean
  (Eq. 2);
- field surveys: a plain Python loop over passes and track points with the
  wheel-rail interaction of R11 (friction, consumption shared in proportion,
  Table 8's distribution of the difference).

- field surveys with a lateral layout: the same loop over lanes across the
  rail head (docs/model.md 8: Hertz load shares G(u) = (3/4)(u - u^3/3), each
  covered lane interacting per unit of load share, edge transfer to the first
  lane outside the patch on either side).

From torcreep it takes only data and geometry: the product's Table 7/8
parameters (the catalogue), Kalker's tabulated c11, the Hertz ellipse of a
wheel on a rail (contact shape is not what these cases test) and, for a
layout, the band position of each pass at each point (TrackLayout: segments,
seeded wander and sway phases). The effects
hidden in the cases follow each candidate's stated formula (docs/measured.md);
the effects "outside the candidates" follow none.

Every log is written as files (CSV and TOML, sometimes a separate
applications file) in the shapes real logs come in: semicolon-separated with
decimal commas, a units row, time stamps or revolution counts instead of
cycles, irregular sampling, missing values, outliers.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torcreep.physics.contact import kalker_coefficients
from torcreep.physics.creep import WheelRailGeometry
from torcreep.products.catalogue import get_product

FMA = get_product("FM-A")
E, NU = 210e9, 0.3
G = E / (2.0 * (1.0 + NU))
E_STAR = E / (2.0 * (1.0 - NU * NU))  # two equal bodies (Johnson 1985, eq. 4.22)
MU_CLEAN, KA, KS = 0.58, 0.85, 0.85  # the report's clean curve (R4)
R_DISC, W_DISC, RIG_FACTOR = 0.0235, 0.010, 5.0  # SUROS (R21) and Eq. 10's factor (R14)
R_WHEEL = 0.46
P_REF, C_REF = 1178e6, 0.01  # Eq. 5 and 6 references


@functools.lru_cache(maxsize=None)
def _c11(ratio: float) -> float:
    return kalker_coefficients(ratio, NU)[0]


def polach_adhesion(Q, v, cx, a, b, mu0, A=1.0, B=1.0):
    """T/N of Polach's clean curve, pure longitudinal creepage (Polach 2005 eqs. 8, 12)."""
    c11 = np.array([_c11(float(r)) for r in np.asarray(a / b).ravel()]).reshape(np.shape(a))
    s = np.abs(cx)
    mu = mu0 * ((1.0 - A) * np.exp(-B * v * s) + A)
    eps = math.pi * G * a * b * c11 * s / (4.0 * Q * mu)
    return 2.0 * mu / math.pi * (KA * eps / (1.0 + (KA * eps) ** 2) + np.arctan(KS * eps))


def consumption(m, m0, f_p, f_c, p=FMA):
    """Eq. 3 with Eq. 4 and 7: product consumed in one load cycle. [kg]"""
    mc = min(m, p.kx)
    sat = 1.0 - math.exp(-mc / (min(m0, p.kx0) * p.km2)) if m0 > 0 else (1.0 if mc > 0 else 0.0)
    fi = 1.0 - p.ki1 * (1.0 + np.sign(p.ki2 - mc)) / 2.0
    return min(m, p.k0 + p.km1 * sat * f_p * f_c * fi)


def friction(m, mu_c, p=FMA):
    """Eq. 8 with Eq. 4."""
    return p.mu_TOR + (mu_c - p.mu_TOR) * math.exp(-min(m, p.kx) / p.km)


def factors(p_mean, c, exps=None, p=FMA):
    """Eq. 5 and 6, or the power law of consumption_nonlinearity."""
    if exps is None:
        return (np.maximum(0.0, 1.0 + p.kp * (p_mean / P_REF - 1.0)),
                np.maximum(0.0, 1.0 + p.kc * (np.abs(c) / C_REF - 1.0)))
    return (p_mean / P_REF) ** exps[0], (np.abs(c) / C_REF) ** exps[1]


def rig_mass_recursion(applied_eff, f_p, f_c, mu_c, ageing=None):
    """Eq. 10 cycle by cycle: friction of each cycle from the mass entering it.

    ``ageing`` (cycles, an effect outside every candidate): the product loses its
    effect as it ages, km of Eq. 8 growing as km (1 + age / ageing), age the cycles
    since the last application (a film that dries or oxidises between doses)."""
    m, m0, last = 0.0, 0.0, 0
    out = np.empty(applied_eff.size)
    for j in range(applied_eff.size):
        if applied_eff[j] > 0:
            m += applied_eff[j]
            m0 = applied_eff[j]
            last = j
        if ageing is None:
            out[j] = friction(m, mu_c[j])
        else:
            km = FMA.km * (1.0 + (j - last) / ageing)
            out[j] = FMA.mu_TOR + (mu_c[j] - FMA.mu_TOR) * math.exp(-min(m, FMA.kx) / km)
        m -= consumption(m, m0, f_p[j], f_c[j])
    return out


# --- rig protocols -----------------------------------------------------------------------

def rig_protocol(kind, n, seed, every=300, block=None, schedule=None, speeds=None):
    """Every cycle of a test: conditions, applications (weighed mass) and covariates.

    ``speeds``: the rig's speed levels, one drawn per block (default: the
    twin-disc at 0.98 m/s, SUROS's 400 rpm; the full-scale rig at 0.5-6 m/s)."""
    rng = np.random.default_rng(seed)
    cyc = np.arange(n)
    block = block or max(n // 16, 50)
    seg = cyc // block
    nseg = int(seg.max()) + 1
    cx_levels = np.array([0.005, 0.01, 0.02, 0.05])
    cx = cx_levels[rng.integers(0, 4, nseg)][seg] if schedule is None else schedule(cyc)
    out = {"cycle": cyc.astype(float), "creepage": cx}
    if kind == "twin-disc":
        out["p0"] = np.array([900e6, 1200e6, 1500e6, 1800e6])[rng.integers(0, 4, nseg)][seg]
        out["speed"] = np.full(n, 0.98) if speeds is None else \
            np.asarray(speeds, dtype=float)[rng.integers(0, len(speeds), nseg)][seg]
        dose = 0.05e-3
    else:
        out["Q"] = np.array([60e3, 80e3, 100e3, 120e3])[rng.integers(0, 4, nseg)][seg]
        levels = np.asarray(speeds or (0.5, 2.0, 4.0, 6.0), dtype=float)
        out["speed"] = levels[rng.integers(0, levels.size, nseg)][seg]
        dose = 0.3e-3
    applied = np.zeros(n)
    applied[np.arange(every // 2, n, every)] = dose
    out["applied_mass"] = applied
    # covariates: a slow temperature (mean about 25 degC), humidity as a random walk
    out["temperature"] = 25.0 + 6.0 * np.sin(2 * np.pi * cyc / n * 1.3 + rng.uniform(0, 6)) \
        + 0.3 * rng.normal(size=n)
    walk = np.cumsum(rng.normal(0, 1.0, n))
    out["humidity"] = 60.0 + 20.0 * (walk - walk.mean()) / (np.ptp(walk) + 1e-9) * 2.0
    out["decoy"] = rng.normal(0, 1, n)
    return out


def rig_truth(kind, proto, effects):
    """Measured adhesion (noise-free) of every cycle, with ``effects`` hidden in it."""
    n = proto["cycle"].size
    cx, v = proto["creepage"], proto["speed"]
    if kind == "twin-disc":
        p0 = proto["p0"]
        a = 2.0 * (R_DISC / 2.0) * p0 / E_STAR  # Hertz line contact half-width
        Q = math.pi * a * W_DISC * p0 / 2.0
        b = np.full(n, 2.0 * W_DISC / math.pi)  # equivalent ellipse (R17)
        p_mean = math.pi * p0 / 4.0
        rig = RIG_FACTOR
    else:
        Q = proto["Q"]
        a, b = WheelRailGeometry(R_WHEEL, 0.30, math.inf, E, NU).semi_axes(Q)
        p_mean = Q / (math.pi * a * b)
        rig = 1.0
    N = proto["cycle"] - proto["cycle"][0] + 1.0
    mu_c = np.full(n, MU_CLEAN)
    if "drift" in effects:
        d, nd = effects["drift"]
        mu_c = mu_c + d * (1.0 - np.exp(-N / nd))
    if "cov_mu" in effects:
        col, beta, ref = effects["cov_mu"]
        mu_c = mu_c * (1.0 + beta * (proto[col] - ref))
    f_p, f_c = factors(p_mean, cx, effects.get("exps"))
    if "cov_cons" in effects:
        col, beta, ref = effects["cov_cons"]
        f_c = f_c * np.exp(beta * (proto[col] - ref))
    applied = proto["applied_mass"] * rig * effects.get("mass_scale", 1.0)
    mu = rig_mass_recursion(applied, f_p, f_c, mu_c, effects.get("ageing"))
    A, B = effects.get("falling", (1.0, 1.0))
    y = polach_adhesion(Q, v, cx, a, b, mu_c, A, B) * mu / mu_c
    if "additive" in effects:
        y = y + effects["additive"](proto)
    if "force_offset" in effects:  # a zero offset of the tangential force channel [N]:
        # outside every candidate, it reads as an adhesion offset that varies with the load
        y = y + effects["force_offset"] / Q
    g, o = effects.get("gain", (1.0, 0.0))
    return g * y + o


# --- field --------------------------------------------------------------------------------

def field_protocol(passes, length, seed, every=2, dose=2e-4):
    rng = np.random.default_rng(seed)
    dx = 2.0 * math.pi * R_WHEEL
    n_points = int(math.floor(length / dx)) + 1
    return {"dx": dx, "n_points": n_points, "passes": passes,
            "Q": rng.choice([60e3, 80e3, 100e3, 120e3], passes),
            "speed": rng.choice([5.0, 10.0, 18.0, 25.0], passes),
            "creepage": rng.choice([0.005, 0.01, 0.02, 0.05], passes),
            "applied": np.where(np.arange(passes) % every == 0, dose, 0.0),
            "temperature": 12.0 + 6.0 * np.sin(np.arange(passes) / passes * 5.0
                                               + rng.uniform(0, 6))}


def field_truth(proto, effects, position_cov=None):
    """Friction of every (pass, point): R11's interaction in a plain loop, then the adhesion."""
    p = FMA
    w_share = effects.get("wander", 1.0)
    k_t = p.k_transfer * w_share
    P, n = proto["passes"], proto["n_points"]
    Q, v, cx = proto["Q"], proto["speed"], proto["creepage"]
    geom = WheelRailGeometry(R_WHEEL, 0.30, math.inf, E, NU)
    a, b = geom.semi_axes(Q)
    f_p, f_c = factors(Q / (math.pi * a * b), cx, effects.get("exps"))
    rail = np.zeros(n)
    mu = np.empty((P, n))
    m0 = 0.0
    band = proto["applied"] * effects.get("mass_scale", 1.0) * w_share  # pick-up x wander
    along = np.ones(n)  # consumption x exp(beta (z(x) - ref)) of a column along the track
    if position_cov is not None and "cov_cons" in effects:
        _, beta, ref = effects["cov_cons"]
        along = np.exp(beta * (position_cov(np.arange(n) * proto["dx"]) - ref))
    for j in range(P):
        if band[j] > 0:
            rail[0] += band[j]
            m0 = band[j]
        w = 0.0  # the wheel arrives clean at the applicator
        for i in range(n):
            m = rail[i] + w
            mu[j, i] = friction(m, MU_CLEAN)
            dm = consumption(m, m0, f_p[j], f_c[j] * along[i])
            keep = 1.0 - dm / max(m, 1e-300)
            r, ww = rail[i] * keep, w * keep
            k = 1.0 - k_t * math.exp(-i / p.k_cycle_scale) * (1.0 - math.exp(-max(r, ww)
                                                                           / p.k_mass_scale))
            move = (1.0 - k) * (r - ww)
            rail[i], w = r - move, ww + move
    x = np.arange(n) * proto["dx"]
    mu_c = np.full((P, n), MU_CLEAN)
    if "drift" in effects:
        d, nd = effects["drift"]
        mu_c = mu_c + d * (1.0 - np.exp(-np.arange(1, P + 1) / nd))[:, None]
    if position_cov is not None and "cov_mu" in effects:
        _, beta, ref = effects["cov_mu"]
        mu_c = mu_c * (1.0 + beta * (position_cov(x)[None, :] - ref))
    # Eq. 8 is linear in mu_clean - mu_TOR at a given mass
    mu = p.mu_TOR + (mu_c - p.mu_TOR) * (mu - p.mu_TOR) / (MU_CLEAN - p.mu_TOR)
    if "tail" in effects:
        # product reaches far further than R11 carries it: edge liquid carried on the wheel
        # and picked up again where a curve moves the running band (issue 10; the field
        # finding: not detectable 200 m past the unit, detectable on the curve beyond). An
        # extra mass e(x) = mass x presence x exp(-((x - centre) / width)^2) acts in Eq. 8,
        # in proportion to the product present at the applicator (0 clean, 1 saturated)
        extra, centre, width = effects["tail"]
        presence = (mu_c[:, 0] - mu[:, 0]) / (mu_c[:, 0] - p.mu_TOR)
        shape = np.exp(-((x - centre) / width) ** 2)
        e = extra * presence[:, None] * shape[None, :]
        mu = p.mu_TOR + (mu - p.mu_TOR) * np.exp(-e / p.km)
    A, B = effects.get("falling", (1.0, 1.0))
    adh = np.array([polach_adhesion(np.full(n, Q[j]), np.full(n, v[j]), np.full(n, cx[j]),
                                    np.full(n, a[j]), np.full(n, b[j]), mu_c[j], A, B)
                    for j in range(P)])
    g, o = effects.get("gain", (1.0, 0.0))
    return g * adh * mu / mu_c + o, x


def field_lane_truth(proto, edge_share, layout_doc, lane_width=2e-3, head_width=72e-3):
    """Friction of every (pass, point) with lanes across the rail head and edge transfer.

    A plain loop written from docs/model.md 8: the patch at band centre y with
    lateral semi-axis b loads lane [y1, y2] with s = G((y2 - y)/b) - G((y1 - y)/b),
    G(u) = (3/4)(u - u^3/3) on u clipped to [-1, 1], normalised to sum 1; the
    share ``edge_share`` of the product entering each covered lane (rail and
    wheel) is taken out and put on the wheel's first lane outside the patch on
    either side (half each); each covered lane interacts as a whole contact with
    its masses divided by s (R11), scaled back by s; friction is sum s mu_lane.
    An application goes into the rail lanes at x_0 by the pass's shares there.
    """
    from torcreep.sim.lateral import TrackLayout

    p = FMA
    lay = TrackLayout.from_dict(layout_doc)
    P, n = proto["passes"], proto["n_points"]
    x = np.arange(n) * proto["dx"]
    y0, yp = lay.band_position(x), lay.offsets(P)
    amp, ang, ph = lay.sway_amplitude(x), lay.sway_angle(x), lay.phases(P)
    nl = max(1, int(round(head_width / lane_width)))
    edges = (np.arange(nl + 1) - nl / 2.0) * lane_width
    Q, cx = proto["Q"], proto["creepage"]
    geom = WheelRailGeometry(R_WHEEL, 0.30, math.inf, E, NU)
    a, b = geom.semi_axes(Q)
    f_p, f_c = factors(Q / (math.pi * a * b), cx)

    def shares(y, bj):
        u = np.clip((edges - y) / bj, -1.0, 1.0)
        g = 0.75 * (u - u ** 3 / 3.0)
        s = np.diff(g)
        return s / s.sum()

    rail = np.zeros((n, nl))
    mu = np.empty((P, n))
    m0 = 0.0
    for j in range(P):
        if proto["applied"][j] > 0:
            rail[0] += proto["applied"][j] * shares(y0[0] + yp[j] + amp[0] * math.sin(ang[0] + ph[j]),
                                                    b[j])
            m0 = proto["applied"][j]
        w = np.zeros(nl)  # the wheel arrives clean
        for i in range(n):
            s = shares(y0[i] + yp[j] + amp[i] * math.sin(ang[i] + ph[j]), b[j])
            cov = np.nonzero(s > 0.0)[0]
            squeezed = edge_share * float(np.sum(rail[i, cov] + w[cov]))
            rail[i, cov] *= 1.0 - edge_share
            w[cov] *= 1.0 - edge_share
            total = 0.0
            for lane in cov:
                sl = s[lane]
                r_, w_ = rail[i, lane] / sl, w[lane] / sl
                m = r_ + w_
                total += sl * friction(m, MU_CLEAN)
                dm = consumption(m, m0, f_p[j], f_c[j])
                keep = 1.0 - dm / max(m, 1e-300)
                r_, w_ = r_ * keep, w_ * keep
                k = 1.0 - p.k_transfer * math.exp(-i / p.k_cycle_scale) * (
                    1.0 - math.exp(-max(r_, w_) / p.k_mass_scale))
                move = (1.0 - k) * (r_ - w_)
                rail[i, lane], w[lane] = (r_ - move) * sl, (w_ + move) * sl
            if squeezed > 0.0:
                w[max(cov[0] - 1, 0)] += 0.5 * squeezed
                w[min(cov[-1] + 1, nl - 1)] += 0.5 * squeezed
            mu[j, i] = total
    adh = np.array([polach_adhesion(np.full(n, Q[j]), np.full(n, proto["speed"][j]),
                                    np.full(n, cx[j]), np.full(n, a[j]), np.full(n, b[j]),
                                    MU_CLEAN) for j in range(P)])
    return adh * mu / MU_CLEAN, x


# --- files --------------------------------------------------------------------------------

def _fmt(v, decimal_comma=False):
    t = f"{v:.10g}"
    return t.replace(".", ",") if decimal_comma else t


def write_csv(path, cols: dict, *, delimiter=",", decimal_comma=False, units=None, blank=None):
    """A log as real logs come: any delimiter, decimal commas, a units row, blank cells."""
    names = list(cols)
    blank = blank or {}
    lines = [delimiter.join(names)]
    if units:
        lines.append(delimiter.join(units.get(nm, "") for nm in names))
    n = len(cols[names[0]])
    holes = {nm: set(int(i) for i in rows) for nm, rows in blank.items()}
    for i in range(n):
        lines.append(delimiter.join("" if i in holes.get(nm, ()) else
                                    _fmt(cols[nm][i], decimal_comma) for nm in names))
    Path(path).write_text("\n".join(lines) + "\n")


@dataclass
class Case:
    """One blind case and what a right answer is."""

    name: str
    kind: str
    effects: dict = field(default_factory=dict)
    expected: frozenset = frozenset()
    unexplained: bool = False
    truths: dict = field(default_factory=dict)  # (candidate, parameter): value
    n: int = 2400
    noise: float = 0.005
    covariates: tuple = ("temperature", "humidity")
    seed: int = 0
    options: dict = field(default_factory=dict)  # diagnose options
    fmt: dict = field(default_factory=dict)  # how the files are written
    check: object = None  # extra check of the diagnosis: f(d, exp) -> None


def ar1_noise(rng, n: int, sd: float, phi: float) -> np.ndarray:
    """AR(1) noise x_t = phi x_(t-1) + e_t of marginal standard deviation ``sd`` (stationary
    from the first value: x_0 ~ N(0, sd^2), e_t ~ N(0, sd^2 (1 - phi^2)))."""
    e = rng.normal(0.0, sd * math.sqrt(1.0 - phi * phi), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sd)
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


def make_rig_case(case: Case, folder: Path):
    """Write the case's files; return (csv, toml, applications or None, protocol)."""
    rng = np.random.default_rng(case.seed + 7)
    fmt = case.fmt
    proto = rig_protocol(case.kind, case.n, case.seed, every=fmt.get("every", 300),
                         schedule=fmt.get("schedule"), speeds=fmt.get("speeds"))
    if "temperature_ramp" in fmt:
        proto["temperature"] = 15.0 + 20.0 * proto["cycle"] / case.n
    y = rig_truth(case.kind, proto, case.effects)
    if fmt.get("heavy_tails"):
        y = y + case.noise * rng.standard_t(5, y.size) / math.sqrt(5 / 3)
    elif fmt.get("ar1"):  # serially correlated noise of marginal sd `noise`, row to row
        y = y + ar1_noise(rng, y.size, case.noise, fmt["ar1"])
    else:
        y = y + rng.normal(0.0, case.noise, y.size)
    if "outliers" in fmt:
        k = int(fmt["outliers"] * y.size)
        at = rng.choice(y.size, k, replace=False)
        y[at] += rng.choice([-1, 1], k) * rng.uniform(0.05, 0.15, k)
        proto["outlier_rows"] = at
    rows = np.arange(case.n)
    if "keep_share" in fmt:  # irregular sampling: a random share of the cycles is logged,
        # and, as a logger does, every cycle where a setting changes
        keep = rng.random(case.n) < fmt["keep_share"]
        for c in ("creepage", "p0", "Q", "speed"):
            if c in proto:
                keep[np.nonzero(np.diff(proto[c]) != 0)[0] + 1] = True
        keep[0] = True
        rows = np.nonzero(keep)[0]
    cols = {}
    index = fmt.get("index", "cycle")
    if index == "time":
        radius = R_DISC if case.kind == "twin-disc" else R_WHEEL
        turns_per_s = proto["speed"] / (2 * math.pi * radius)
        dt = np.concatenate([[0.0], np.diff(proto["cycle"][rows]) / turns_per_s[rows][:-1]])
        cols["time"] = 12.5 + np.cumsum(dt)
    elif index == "revolutions":
        cols["revolutions"] = proto["cycle"][rows] + 1000.0
    else:
        cols["cycle"] = proto["cycle"][rows]
    cols["mu"] = y[rows]
    for c in ("creepage", "p0", "Q", "speed"):
        if c in proto:
            cols[c] = proto[c][rows]
    apps = None
    if fmt.get("applications_file"):
        at = np.nonzero(proto["applied_mass"] > 0)[0]
        apps = folder / "applications.csv"
        u = fmt.get("weighing", 0.0)
        Path(apps).write_text("cycle,mass,mass_uncertainty\n" + "".join(
            f"{int(c)},{proto['applied_mass'][c]:.10g},{u * proto['applied_mass'][c]:.10g}\n"
            for c in at))
    else:
        cols["applied_mass"] = proto["applied_mass"][rows]
    for c in case.covariates:
        cols[c] = proto[c][rows]
    units = None
    if fmt.get("units"):
        units = {"mu": "-", "creepage": "%", "p0": "MPa", "Q": "kN", "speed": "km/h",
                 "applied_mass": "g", "time": "s", "temperature": "degC", "humidity": "%"}
        scale = {"creepage": 100.0, "p0": 1e-6, "Q": 1e-3, "speed": 3.6, "applied_mass": 1e3}
        cols = {k: v * scale.get(k, 1.0) for k, v in cols.items()}
    blank = {}
    if "missing" in fmt:
        for col, share in fmt["missing"].items():
            blank[col] = rng.choice(len(rows), int(share * len(rows)), replace=False)
    csv_path = folder / "log.csv"
    write_csv(csv_path, cols, delimiter=fmt.get("delimiter", ","),
              decimal_comma=fmt.get("decimal_comma", False), units=units, blank=blank)
    toml = folder / "log.toml"
    toml.write_text(f'kind = "{case.kind}"\nproduct = "FM-A"\n')
    return csv_path, toml, apps, proto


def make_field_case(case: Case, folder: Path):
    fmt = case.fmt
    proto = field_protocol(fmt.get("passes", 40), fmt.get("length", 150.0), case.seed,
                           every=fmt.get("every", 2), dose=fmt.get("dose", 2e-4))
    pos_cov = fmt.get("position_cov")
    if "layout" in fmt:  # lanes across the rail head; the survey's meta names the layout
        mu, x = field_lane_truth(proto, case.effects.get("edge_share", 0.0), fmt["layout"])
    else:
        mu, x = field_truth(proto, case.effects, pos_cov)
    rng = np.random.default_rng(case.seed + 11)
    every = fmt.get("spacing", 3)
    pts = np.arange(0, proto["n_points"], every)
    cols = {k: [] for k in ("pass", "x", "mu", "Q", "speed", "creepage", "applied_mass")}
    extra = {c: [] for c in case.covariates}
    for j in range(proto["passes"]):
        for i in pts:
            cols["pass"].append(j + 1)
            cols["x"].append(x[i])
            cols["mu"].append(mu[j, i] + rng.normal(0.0, case.noise))
            for c in ("Q", "speed", "creepage"):
                cols[c].append(proto[c][j])
            cols["applied_mass"].append(proto["applied"][j])
            for c in case.covariates:
                extra[c].append(proto[c][j] if c in proto else pos_cov(x[i]))
    cols.update(extra)
    csv_path = folder / "survey.csv"
    write_csv(csv_path, {k: np.array(v, dtype=float) for k, v in cols.items()})
    toml = folder / "survey.toml"
    toml.write_text('kind = "field"\nproduct = "FM-A"\n')
    if "layout" in fmt:
        import tomli_w

        (folder / "layout.toml").write_text(tomli_w.dumps({"track": fmt["layout"]}))
        toml.write_text(toml.read_text() + 'layout = "layout.toml"\n')
    return csv_path, toml, None, proto
