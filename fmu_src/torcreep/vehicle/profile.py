"""Wheel-rail geometry of a wheelset from an equivalent profile (conical or tabulated).

A profile gives, as functions of the wheelset's lateral displacement y from the track
centre line (positive to the left), for the LEFT wheel: the rolling radius difference
dr(y) = r(y) - r0, the contact angle delta(y), the lateral position of the contact on the
rail head (from its centre line, positive towards the gauge corner) and the rail head's
transverse radius there. The right wheel is the mirror image: its values at y are the left
wheel's at -y (a symmetric wheelset on symmetric rails).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from torcreep._validation import check_range
from torcreep.defaults import DEFAULTS
from torcreep.errors import TorcreepInputError
from torcreep.physics.contact import hertz_shape

__all__ = ["EquivalentProfile", "conical_profile", "wheel_contact_geometry", "profile_slopes",
           "flange_force", "normal_lateral_force", "contact_semi_axes"]


@dataclass(frozen=True)
class EquivalentProfile:
    """Tabulated equivalent profile of the left wheel (the right one mirrors it).

    Attributes
    ----------
    y : tuple of float
        Wheelset lateral displacements, increasing (linear interpolation between them,
        held constant outside). [m]
    dr : tuple of float
        Rolling radius difference r(y) - r0 of the left wheel. [m]
    delta : tuple of float
        Contact angle of the left wheel (> 0: the normal tilts towards the track centre). [rad]
    rail_y : tuple of float
        Lateral position of the contact on the rail head, from its centre line, positive
        towards the gauge corner (TorCreep's ``wheel[k].y``). [m]
    rail_radius : tuple of float
        Transverse radius of the rail head at the contact. [m]
    r0 : float
        Nominal rolling radius (centred wheelset). [m]
    """

    y: tuple
    dr: tuple
    delta: tuple
    rail_y: tuple
    rail_radius: tuple
    r0: float = DEFAULTS.wheel_radius

    def __post_init__(self):
        n = len(self.y)
        for name in ("dr", "delta", "rail_y", "rail_radius"):
            if len(getattr(self, name)) != n:
                raise TorcreepInputError(f"profile column {name} has {len(getattr(self, name))} values; "
                                         f"accepted: as many as y ({n})")
        if n < 2 or not np.all(np.diff(np.asarray(self.y, float)) > 0):
            raise TorcreepInputError("profile column y must hold at least 2 strictly increasing values")
        if min(self.rail_radius) <= 0:
            raise TorcreepInputError(f"profile rail_radius = {min(self.rail_radius)!r} m is outside the "
                                     "accepted range: > 0 m")
        check_range("r0", self.r0, 0.1, 1.0, unit="m")


def conical_profile(conicity: float = 0.15, r0: float = DEFAULTS.wheel_radius, y_max: float = 0.02,
                    rail_radius: float = DEFAULTS.rail_profile_radius, rail_y0: float = 0.0,
                    rail_y_gain: float = 0.0) -> EquivalentProfile:
    """A conical wheel on a rail: dr = lambda y, delta = atan(lambda), constant.

    Parameters
    ----------
    conicity : float
        Equivalent conicity lambda (tread slope). [-]
    r0 : float
        Nominal rolling radius. [m]
    y_max : float
        Table range -y_max..y_max (held constant beyond). [m]
    rail_radius : float
        Transverse radius of the rail head (constant). [m]
    rail_y0, rail_y_gain : float
        Contact position on the rail head: rail_y0 + rail_y_gain y ([m], [-]). A cone on a
        round rail head touches where the head's slope equals the cone's, so the contact
        stays put on the rail (gain 0); worn profiles move it towards the gauge corner
        as the wheel moves towards its flange (gain > 0).

    Notes
    -----
    The conical wheelset of Klingel's kinematics and of the linear theory (Wickens 2003,
    Fundamentals of Rail Vehicle Dynamics; Iwnicki (ed.) 2006): r_left = r0 + lambda y,
    r_right = r0 - lambda y. A cone's contact angle does not change with y, so it has no
    gravitational stiffness.
    """
    check_range("conicity", conicity, 0.0, 1.0, lo_open=True)
    check_range("y_max", y_max, 0.0, 0.1, lo_open=True, unit="m")
    y = (-y_max, 0.0, y_max)
    return EquivalentProfile(
        y=y, dr=tuple(conicity * v for v in y), delta=(math.atan(conicity),) * 3,
        rail_y=tuple(rail_y0 + rail_y_gain * v for v in y), rail_radius=(rail_radius,) * 3,
        r0=r0)


def wheel_contact_geometry(profile: EquivalentProfile, y: float):
    """Left and right wheel contact geometry of a wheelset displaced by y.

    Parameters
    ----------
    profile : EquivalentProfile
        The equivalent profile.
    y : float
        Lateral displacement of the wheelset from the track centre line, positive to the
        left. [m]

    Returns
    -------
    tuple of (dr, delta, rail_y, rail_radius) for the left wheel, then the same for the
    right wheel: the right wheel's values are the left wheel's at -y ([m], [rad], [m], [m]).
    The right wheel's dr is its radius minus r0 (so a cone gives -lambda y).
    """
    ys = profile.y
    cols = (profile.dr, profile.delta, profile.rail_y, profile.rail_radius)
    out = []
    for yy in (y, -y):  # linear interpolation, held outside (np.interp's rule, on floats)
        j = bisect_right(ys, yy)
        if j == 0:
            out.append(tuple(c[0] for c in cols))
        elif j == len(ys):
            out.append(tuple(c[-1] for c in cols))
        else:
            w = (yy - ys[j - 1]) / (ys[j] - ys[j - 1])
            out.append(tuple(c[j - 1] + w * (c[j] - c[j - 1]) for c in cols))
    return out[0], out[1]


def profile_slopes(profile: EquivalentProfile, y: float):
    """d dr/dy and d delta/dy of the table at y (the segment holding y; 0 outside). [-], [rad/m]

    The derivative of :func:`wheel_contact_geometry`'s left-wheel columns; at a knot the
    segment to its right (``bisect_right``'s).
    """
    ys = profile.y
    j = bisect_right(ys, y)
    if j == 0 or j == len(ys):
        return 0.0, 0.0
    dy = ys[j] - ys[j - 1]
    return ((profile.dr[j] - profile.dr[j - 1]) / dy,
            (profile.delta[j] - profile.delta[j - 1]) / dy)


def flange_force(y: float, clearance: float, stiffness: float) -> float:
    """Lateral force of the rails' gauge faces on a wheelset in flange contact.

    Parameters
    ----------
    y : float
        Lateral displacement of the wheelset (positive to the left). [m]
    clearance : float
        Flangeway clearance: |y| at which a flange touches its rail. [m]
    stiffness : float
        Lateral contact stiffness of flange and rail beyond the clearance. [N/m]

    Returns
    -------
    float
        Force on the wheelset, positive to the left: -k (y - c) for y > c (left flange on
        the left rail), -k (y + c) for y < -c, else 0. [N]

    Notes
    -----
    The deadband spring, the simplest flange model of curving studies with linear
    wheelset models (e.g. Garg and Dukkipati 1984, Dynamics of Railway Vehicle Systems).
    The flange contact's own creep forces are not modelled: TorCreep gets the tread
    contact only.
    """
    if y > clearance:
        return -stiffness * (y - clearance)
    if y < -clearance:
        return -stiffness * (y + clearance)
    return 0.0


def normal_lateral_force(Q_left: float, Q_right: float, delta_left: float,
                         delta_right: float) -> float:
    """Net lateral component of the two normal forces on a wheelset. [N]

    Parameters
    ----------
    Q_left, Q_right : float
        Vertical wheel loads. [N]
    delta_left, delta_right : float
        Contact angles (normals tilted towards the track centre). [rad]

    Returns
    -------
    float
        Q_right tan(delta_right) - Q_left tan(delta_left), positive to the left. [N]

    Notes
    -----
    The normal force N of a contact inclined by delta carries N cos(delta) = Q vertically
    and N sin(delta) = Q tan(delta) laterally towards the track centre (creep forces'
    vertical components neglected). With equal loads its y-derivative is the
    gravitational stiffness of the wheelset (Wickens 2003); a cone (constant delta) has none,
    but unequal loads (cant deficiency) give a net force.
    """
    return Q_right * math.tan(delta_right) - Q_left * math.tan(delta_left)


def contact_semi_axes(Q: float, rolling_radius: float, rail_radius: float,
                      wheel_transverse_radius: float = DEFAULTS.wheel_transverse_radius):
    """Hertz contact semi-axes (a along, b across the rolling direction) of one wheel.

    Parameters
    ----------
    Q : float
        Normal load. [N]
    rolling_radius : float
        Rolling radius at the contact. [m]
    rail_radius : float
        Rail head transverse radius at the contact. [m]
    wheel_transverse_radius : float
        Wheel tread transverse radius (inf: a flat cone). [m]

    Returns
    -------
    (a, b) : tuple of float
        Semi-axes; (0, 0) for Q <= 0 (TorCreep then uses its own). [m]

    Notes
    -----
    The library's exact Hertz solution (R16, :func:`torcreep.physics.contact.hertz_shape`),
    a = ca Q^(1/3), b = cb Q^(1/3), with the curvatures at the contact.
    """
    if Q <= 0.0:
        return 0.0, 0.0
    ca, cb = hertz_shape(round(rolling_radius, 5), round(rail_radius, 5),
                         wheel_transverse_radius)
    q3 = Q ** (1.0 / 3.0)
    return ca * q3, cb * q3
