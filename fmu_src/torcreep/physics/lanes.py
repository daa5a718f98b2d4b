"""Lanes across the rail head and the wheel tread: the lateral extension of Eq. 3-9.

An extension beyond the report (its section 5 names the lateral position as
the next step). The rail head of width ``head_width`` is cut into lanes of
equal width; the product mass is kept per lane on the rail (per track point)
and on the wheel. The Hertz patch at lateral position ``y`` with lateral
half-width ``b`` covers the lanes within [y - b, y + b], each with its share
of the normal load. Each covered lane interacts by the report's Eq. 3-9
(:func:`torcreep.physics.tor.interaction_kernel`, not rewritten), read per unit of
load share (docs/model.md, "Lanes"); with every product lane covered at a
fixed position the result is the report's one-lane model.
"""

from __future__ import annotations

import numpy as np

from torcreep._validation import check_range
from torcreep.errors import TorcreepInputError
from torcreep.physics.tor import TINY, interaction_kernel

__all__ = ["lane_edges", "check_lanes_fit", "lane_centres", "hertz_lateral_line_load",
           "hertz_lane_shares", "lane_interaction", "outer_lane", "share_interaction",
           "edge_lanes", "lane_shares_window", "lane_interaction_window", "LANE_WIDTH",
           "HEAD_WIDTH"]

#: Default lane width: 2 mm, about a fifth of the patch width 2b = 10 mm at 80 kN
#: (R21 geometry), so that the Hertz load distribution is resolved by ~5 lanes. [m]
LANE_WIDTH = 2e-3
#: Default rail head width: 72 mm, the head of a 60E1 (UIC 60) rail (EN 13674-1). [m]
HEAD_WIDTH = 72e-3


def lane_edges(head_width=HEAD_WIDTH, lane_width=LANE_WIDTH):
    """Lateral edges of the lanes across the rail head, centred on y = 0.

    Parameters
    ----------
    head_width : float
        Width of the rail head carrying lanes. [m]
    lane_width : float
        Width of one lane. [m]

    Returns
    -------
    ndarray, shape (n_lanes + 1,)
        Edges from -n w / 2 to +n w / 2 with n = round(head_width / lane_width). [m]
    """
    check_range("head_width", head_width, 0.0, lo_open=True, unit="m")
    check_range("lane_width", lane_width, 0.0, head_width, lo_open=True, unit="m")
    n = max(1, int(round(head_width / lane_width)))
    return (np.arange(n + 1) - n / 2.0) * lane_width


def check_lanes_fit(lane_count, lane_width, head_width) -> None:
    """Raise ValueError unless ``lane_count`` lanes of ``lane_width`` fit on the head.

    Parameters
    ----------
    lane_count : int
        Number of lanes. [-]
    lane_width : float
        Width of one lane. [m]
    head_width : float
        Rail head width the lanes must fit on. [m]

    Notes
    -----
    The cross-parameter rule n x lane_width <= head_width (relative slack
    1e-9 for decimal widths, 36 x 0.002 = 0.072), the one rule of the FMU's
    lanes (:mod:`torcreep.sim.rail`) and of a model.toml's ``[lanes]``
    (:func:`torcreep.sim.extensions.read_model_lanes`), so that the FMU and
    ``torcreep field --model`` accept and refuse the same file. The message
    names the three parameters.
    """
    width = lane_count * lane_width
    if width > head_width * (1.0 + 1e-9):
        raise TorcreepInputError(f"lane_count x lane_width = {lane_count} x {lane_width!r} m = "
                                 f"{width:g} m is wider than head_width = {head_width!r} m "
                                 "(accepted: lanes that fit on the rail head)")


def lane_centres(edges):
    """Centres of the lanes between ``edges`` [m]. [m]"""
    edges = np.asarray(edges, dtype=float)
    return 0.5 * (edges[1:] + edges[:-1])


def hertz_lateral_line_load(y, b):
    """Normalised lateral line load of a Hertz ellipse, q(y) / Q.

    Parameters
    ----------
    y : float or ndarray
        Lateral coordinate from the patch centre. [m]
    b : float
        Lateral semi-axis. [m]

    Returns
    -------
    float or ndarray
        q(y) / Q = 3 / (4 b) (1 - (y/b)^2) inside |y| < b, 0 outside. [1/m]

    Notes
    -----
    Hertz: p(x, y) = p0 sqrt(1 - (x/a)^2 - (y/b)^2). Integrated over x at a
    given y, from -a s to a s with s = sqrt(1 - (y/b)^2):
    q(y) = p0 a s^2 pi / 2 = (pi/2) p0 a (1 - (y/b)^2). With Q = (2/3) pi a b p0,
    q(y) / Q = 3 / (4 b) (1 - (y/b)^2), whose integral over [-b, b] is 1.
    """
    u = np.asarray(y, dtype=float) / b
    return np.where(np.abs(u) < 1.0, 0.75 / b * (1.0 - u * u), 0.0)


def load_primitive(u):
    # primitive of (3/4)(1 - u^2) on [-1, 1], clipped: G(-1) = -1/2, G(1) = 1/2
    # (minimum/maximum: np.clip's values, without its Python-level dispatch)
    u = np.minimum(np.maximum(u, -1.0), 1.0)
    return 0.75 * (u - u * u * u / 3.0)


def hertz_lane_shares(y, b, edges):
    """Share of the normal load carried by each lane (the Hertz line load integrated).

    Parameters
    ----------
    y : float
        Lateral position of the patch centre on the rail head. [m]
    b : float
        Lateral semi-axis of the patch. [m]
    edges : ndarray, shape (n_lanes + 1,)
        Lane edges (:func:`lane_edges`). [m]

    Returns
    -------
    ndarray, shape (n_lanes,)
        s_l = G(u_{l+1}) - G(u_l), u = (edge - y)/b clipped to [-1, 1],
        G(u) = (3/4)(u - u^3/3), normalised to sum 1 (a patch reaching
        beyond the outer lanes puts that load on the lanes it covers). [-]

    Notes
    -----
    :func:`hertz_lateral_line_load` integrated over each lane's width.
    """
    check_range("b", b, 0.0, lo_open=True, unit="m")
    g = load_primitive((np.asarray(edges, dtype=float) - y) / b)
    s = np.diff(g)
    total = s.sum()
    if not total > 0.0:
        raise TorcreepInputError(f"y = {y!r} m puts the patch (half-width b = {b:g} m) off the lanes "
                                 f"[{edges[0]:g}, {edges[-1]:g}] m")
    return s / total


def outer_lane(y, n_lanes):
    """The lane that receives an application whose contact patch covers no lane.

    Parameters
    ----------
    y : float
        Lateral position of the patch centre on the rail head (lanes centred
        on y = 0, :func:`lane_edges`). [m]
    n_lanes : int
        Number of lanes. [-]

    Returns
    -------
    int
        The outer lane on the patch's side: 0 (the lane at the most negative
        y) for y < 0, else ``n_lanes - 1``. [-]

    Notes
    -----
    The rule for an application at x_0 before a pass whose patch lies
    entirely beside the lanes (docs/model.md, "Lanes and curves"): the
    applicator's product is not lost but lies on the rail head's outermost
    lane on that side, so that the mass ledger closes. Every lane engine of
    the field simulator (:mod:`torcreep.sim.lateral`, the compiled
    :mod:`torcreep.sim._wavefront`, which compiles this very function) and
    the FMU's rail (:mod:`torcreep.sim.rail`) call it; scalar Python only, so
    that numba compiles it.
    """
    return 0 if y < 0.0 else n_lanes - 1


def lane_interaction(m_rail, m_wheel, shares, N, m0, product, mu_clean, f_p, f_c,
                     edge_share=0.0):
    """One wheel/rail interaction at one track point, over the lanes (Eq. 3-9 per lane).

    Parameters
    ----------
    m_rail, m_wheel : ndarray, shape (n_lanes,)
        Product mass per lane on the rail and on the wheel entering the contact. [kg]
    shares : ndarray, shape (n_lanes,)
        Load share of each lane (:func:`hertz_lane_shares`), sum 1. [-]
    N : float
        Interactions of the wheel point since the applicator. [-]
    m0 : float
        Most recent application's mass into the running band (R7). [kg]
    product : Product
        Table 7 and 8 parameters.
    mu_clean : float
        Clean friction coefficient. [-]
    f_p, f_c : float or ndarray, shape (n_lanes,)
        Pressure and creepage factors (Eq. 5, 6), per lane or for the contact. [-]
    edge_share : float
        Share of the product entering each covered lane that is squeezed out
        to the band's edges and rides on the wheel in the first lane outside
        the patch on either side (half each). 0 is the report's model. [-]

    Returns
    -------
    (m_rail_out, m_wheel_out, dm, mu, mu_lanes) : tuple
        Masses per lane leaving on rail and wheel [kg], mass consumed per lane
        [kg], friction of the contact (load-weighted mean of the lanes) [-],
        friction per lane (mu_clean where uncovered) [-].
        sum(m_rail_out + m_wheel_out + dm) = sum(m_rail + m_wheel) to round-off.

    Notes
    -----
    Per unit of load share (docs/model.md, "Lanes"): lane l with share s_l
    interacts as a whole contact with the masses m_l / s_l (the mass the
    band would carry at the lane's density per load), by Eq. 3-9
    (:func:`torcreep.physics.tor.interaction_kernel`); its results are scaled back
    by s_l. If the lane masses are proportional to the shares,
    m_l = s_l M, every lane gives s_l times the one-lane result for M, and
    their sum is the report's model. Uncovered lanes do not interact.
    """
    m_rail = np.asarray(m_rail, dtype=float)
    m_wheel = np.asarray(m_wheel, dtype=float)
    s = np.asarray(shares, dtype=float)
    if not (type(edge_share) is float and 0.0 <= edge_share <= 1.0):  # the common case, fast
        check_range("edge_share", edge_share, 0.0, 1.0)
    cov = (s > 0.0).nonzero()[0]  # (np.flatnonzero's values, without its dispatch)
    r_out, w_out = m_rail.copy(), m_wheel.copy()
    dm = np.zeros(m_rail.shape)
    mu_l = np.full(m_rail.shape, float(mu_clean))
    if cov.size == 0:
        return r_out, w_out, dm, float(mu_clean), mu_l
    sc = s[cov]
    r_in, w_in = m_rail[cov], m_wheel[cov]
    squeezed = 0.0
    if edge_share > 0.0:
        keep = 1.0 - edge_share
        squeezed = float((r_in + w_in).sum()) * edge_share
        r_in, w_in = r_in * keep, w_in * keep
    fp = f_p if type(f_p) is float or np.ndim(f_p) == 0 else np.asarray(f_p)[cov]
    fc = f_c if type(f_c) is float or np.ndim(f_c) == 0 else np.asarray(f_c)[cov]
    r_out[cov], w_out[cov], dm[cov], mu = share_interaction(r_in, w_in, sc, N, m0, product,
                                                            mu_clean, fp, fc)
    mu_l[cov] = mu
    if squeezed > 0.0:
        lo, hi = edge_lanes(cov[0], cov[-1], m_rail.size)
        w_out[lo] += 0.5 * squeezed
        w_out[hi] += 0.5 * squeezed
    return r_out, w_out, dm, float(np.dot(sc, mu)), mu_l


def share_interaction(r, w, s, N, m0, product, mu_clean, f_p, f_c):
    """Eq. 3-9 of a lane (or of lanes, elementwise) read per unit of its load share.

    Parameters
    ----------
    r, w : float or ndarray
        Product mass of the lane on the rail and on the wheel entering it (after
        any edge transfer). [kg]
    s : float or ndarray
        The lane's load share, > 0. [-]
    N, m0, product, mu_clean, f_p, f_c
        As :func:`lane_interaction`.

    Returns
    -------
    (r_out, w_out, dm, mu) : tuple
        The lane's masses leaving on rail and wheel and consumed [kg], its friction [-].

    Notes
    -----
    The lane interacts as a whole contact with the masses r / s and w / s
    (:func:`torcreep.physics.tor.interaction_kernel`, Eq. 3-9); the masses it
    returns are scaled back by s (docs/model.md, "Lanes"). Elementwise, so
    that the numpy paths call it on arrays of lanes and
    :mod:`torcreep.physics._scalar` twins it for one lane on Python floats.
    """
    r, w, d, mu = interaction_kernel(r / s, w / s, N, m0, product, mu_clean, f_p, f_c)
    return r * s, w * s, d * s, mu


def edge_lanes(first, last, n_lanes):
    """Lanes that receive the product squeezed to the band's edges.

    Parameters
    ----------
    first, last : int
        First and last covered lane. [-]
    n_lanes : int
        Number of lanes. [-]

    Returns
    -------
    (lo, hi) : tuple of int
        The first lane outside the covered ones on either side, the outer lane
        where the band reaches it (:func:`lane_interaction`'s edge transfer). [-]
    """
    return max(first - 1, 0), min(last + 1, n_lanes - 1)


def lane_shares_window(y, b, edges):
    """Load shares of the lanes near one patch, as :func:`torcreep.sim.lateral._shares`.

    Parameters
    ----------
    y : float
        Lateral position of the patch centre. [m]
    b : float
        Lateral semi-axis of the patch, > 0. [m]
    edges : sequence of float
        Equally spaced lane edges (:func:`lane_edges`), a list for the scalar twin. [m]

    Returns
    -------
    (lo, shares) : tuple
        The first lane of the window and the shares of the lanes ``lo``,
        ``lo + 1``, ... (every lane outside the window carries 0: it lies at
        least one lane width beyond the patch). ``shares`` is empty if the
        window holds no lane. [-]

    Notes
    -----
    s_l = G(u_{l+1}) - G(u_l), u = (edge - y) / b, G = :func:`load_primitive`, normalised by
    max(sum, TINY): the field simulator's ``_shares`` evaluated on the lanes the
    patch can reach only (the others give G(1) - G(1) = 0 or G(-1) - G(-1) = 0
    exactly). Plain Python over the window so that
    :mod:`torcreep.physics._scalar` twins it (the sum of the shares is taken
    in lane order: round-off differences from numpy's pairwise sum, ~1e-16).
    """
    n = len(edges) - 1
    e0, width = edges[0], edges[1] - edges[0]
    lo = max(int((y - b - e0) // width) - 1, 0)
    hi = min(int((y + b - e0) // width) + 1, n - 1)
    if lo > hi:
        return 0, []
    g = [load_primitive((edges[l] - y) / b) for l in range(lo, hi + 2)]
    s = [g[j + 1] - g[j] for j in range(hi - lo + 1)]
    total = 0.0
    for v in s:
        total += v
    total = np.maximum(total, TINY)
    return lo, [v / total for v in s]


def lane_interaction_window(m_rail, m_wheel, lo, shares, N, m0, product, mu_clean, f_p, f_c,
                            edge_share):
    """:func:`lane_interaction` for one contact on Python lists, covered lanes only.

    Parameters
    ----------
    m_rail, m_wheel : list of float
        Product mass per lane on the rail and on the wheel entering the contact
        (read, not changed). [kg]
    lo, shares : int, list of float
        Load shares of the lanes ``lo``, ``lo + 1``, ... (:func:`lane_shares_window`);
        every other lane carries 0. [-]
    N, m0, product, mu_clean : float, float, Product, float
        As :func:`lane_interaction`.
    f_p, f_c : float
        Pressure and creepage factors of the contact (Eq. 5, 6). [-]
    edge_share : float
        As :func:`lane_interaction`, 0 to 1. [-]

    Returns
    -------
    (m_rail_out, m_wheel_out, covered, dm, mu) : tuple
        New lists of the masses per lane leaving on rail and wheel [kg]; the
        covered lanes [-] and the mass each consumed [kg] (lists); the
        friction of the contact (load-weighted over the covered lanes,
        ``mu_clean`` if none) [-].

    Notes
    -----
    The same steps as :func:`lane_interaction` (the edge transfer's share
    taken off the covered lanes, :func:`share_interaction` per covered lane,
    the squeezed product into :func:`edge_lanes`), one lane at a time: on
    ~6 covered lanes numpy's fixed cost per call is most of the work. The
    FMU's rail calls its scalar twin (:mod:`torcreep.physics._scalar`).
    """
    r_out, w_out = list(m_rail), list(m_wheel)
    covered = [lo + j for j, s in enumerate(shares) if s > 0.0]
    if not covered:
        return r_out, w_out, covered, [], mu_clean
    keep, squeezed = 1.0, 0.0
    if edge_share > 0.0:
        keep = 1.0 - edge_share
        for l in covered:
            squeezed += m_rail[l] + m_wheel[l]
        squeezed = squeezed * edge_share
    dm, mu_sum = [], 0.0
    for l in covered:
        s = shares[l - lo]
        r_in, w_in = (m_rail[l] * keep, m_wheel[l] * keep) if edge_share > 0.0 else (m_rail[l],
                                                                                    m_wheel[l])
        r_out[l], w_out[l], d, mu = share_interaction(r_in, w_in, s, N, m0, product, mu_clean,
                                                      f_p, f_c)
        dm.append(d)
        mu_sum += s * mu
    if squeezed > 0.0:
        e_lo, e_hi = edge_lanes(covered[0], covered[-1], len(m_rail))
        w_out[e_lo] += 0.5 * squeezed
        w_out[e_hi] += 0.5 * squeezed
    return r_out, w_out, covered, dm, mu_sum
