"""The reach of a product: where a profile along the track is back inside a band, for good.

One rule, used by the field studies (``reach_m``, ``reached`` of
torcreep.studies.metrics: window-mean friction against ``mu_clean - tolerance``,
one-sided) and by the diagnosis of a survey (torcreep.diagnosis.adequacy.reach:
the friction deficit within ``+-tolerance``, two-sided). The callers differ only
in the band they pass and in what they report for a profile that is inside
everywhere or is still outside at its last point; those are arguments here.
"""

from __future__ import annotations

import math

import numpy as np

from torcreep.errors import TorcreepInputError

__all__ = ["reach_index", "reach", "BEYOND_RULES"]

#: What :func:`reach` gives for a profile still outside the band at its last point.
BEYOND_RULES = ("none", "end")


def reach_index(values, lower=-math.inf, upper=math.inf) -> np.ndarray:
    """Index of the first point from which every later value is inside [lower, upper].

    Parameters
    ----------
    values : array_like, shape (..., n)
        Profiles along the track, the points on the last axis (friction [-], a
        friction deficit [-], ...).
    lower, upper : float or array_like
        The band, inclusive, in the unit of ``values``; broadcast against
        ``values`` (shape (..., 1) for one band per profile). -inf or inf leaves
        a side open (a one-sided rule). A NaN value counts as inside.

    Returns
    -------
    ndarray of int, shape (...)
        0 when every point is inside; ``n`` when the last point is outside (the
        profile never returns within the track); else one past the last point
        outside. [-]
    """
    v = np.asarray(values, dtype=float)
    outside = (v < lower) | (v > upper)
    n = outside.shape[-1]
    last = n - 1 - np.argmax(outside[..., ::-1], axis=-1)  # the last point outside
    return np.where(outside.any(axis=-1), last + 1, 0)


def reach(x, values, lower=-math.inf, upper=math.inf, *, beyond: str, everywhere=None):
    """Where a profile has returned inside [lower, upper] and stays there.

    Parameters
    ----------
    x : array_like, shape (n,)
        Track point positions, increasing. [m]
    values : array_like, shape (n,)
        The profile at those points (friction, or a friction deficit). [-]
    lower, upper : float
        The band, inclusive (see :func:`reach_index`); one side at -inf or inf
        for a one-sided rule. [-]
    beyond : {"none", "end"}
        What a profile still outside at its last point gives: ``"none"``, position
        None (the reach lies beyond the survey); ``"end"``, the last position
        ``x[-1]`` (the reach is cut at the track end). Either way ``reached`` is False.
    everywhere : float, optional
        The position given when every point is inside; default ``x[0]``. [m]

    Returns
    -------
    (float or None, bool)
        The first position from which every later value is inside [m], and
        whether the profile returns on the track.
    """
    if beyond not in BEYOND_RULES:
        raise TorcreepInputError(f"beyond = {beyond!r} is not one of {', '.join(BEYOND_RULES)}")
    x = np.asarray(x, dtype=float)
    i = int(reach_index(values, lower, upper))
    if i == 0:
        return (float(x[0]) if everywhere is None else float(everywhere)), True
    if i >= x.size:
        return (None if beyond == "none" else float(x[-1])), False
    return float(x[i]), True
