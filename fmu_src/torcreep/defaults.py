"""The model's defaults, in one place (SI units).

Every module takes its defaults from :data:`DEFAULTS`; the readings they come
from are in docs/model.md (R4: mu_clean, Polach's kA, kS, A, B; R14: the
twin-disc rig factor; R16 and R21: the wheel-rail geometry and steel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Defaults", "DEFAULTS", "Nominal", "NOMINAL", "REACH_TOLERANCE"]


@dataclass(frozen=True)
class Defaults:
    """Default values of the model's parameters.

    Attributes
    ----------
    wheel_radius : float
        Wheel rolling radius (R21). [m]
    rail_profile_radius : float
        Rail head transverse profile radius (R21). [m]
    wheel_transverse_radius : float
        Wheel tread transverse radius; inf for a plain (conical) tread. [m]
    E : float
        Young's modulus of wheel and rail steel (R16). [Pa]
    nu : float
        Poisson's ratio (R16). [-]
    mu_clean : float
        Clean-rail friction coefficient (R4). [-]
    polach_kA, polach_kS : float
        Polach's reductions of the initial slope in adhesion and slip (R4). [-]
    polach_A : float
        Polach's ratio of friction at infinite slip velocity to mu0 (R4). [-]
    polach_B : float
        Polach's rate of friction decrease with slip velocity (R4). [s/m]
    rig_factor : float
        Twin-disc applied-mass factor (Eq. 10, R14). [-]
    product_density : float
        Density of a TOR product whose catalogue entry gives none, used only to
        turn a dose given as a volume ("3ml") into a mass. An assumption: the
        report gives doses in ml and g (Table 2; the rig tests weighed each
        syringe dose) but no densities; the friction modifiers are water-based
        suspensions, so water's 1000 kg/m^3 is taken. [kg/m^3]
    """

    wheel_radius: float = 0.46
    rail_profile_radius: float = 0.30
    wheel_transverse_radius: float = math.inf
    E: float = 210e9
    nu: float = 0.3
    mu_clean: float = 0.58
    polach_kA: float = 0.85
    polach_kS: float = 0.85
    polach_A: float = 1.0
    polach_B: float = 1.0
    rig_factor: float = 5.0
    product_density: float = 1000.0


#: The defaults used throughout torcreep.
DEFAULTS = Defaults()


@dataclass(frozen=True)
class Nominal:
    """The operating point a run starts from when none is given.

    Not model parameters (the FMU does not expose them as such): the traffic and
    the application of a field scenario, a study file, the FMU's rail and its
    inputs' start values, the command line and the explorer without options.

    Attributes
    ----------
    wheel_load : float
        Vertical wheel load Q. [N]
    speed : float
        Rolling speed v. [m/s]
    creepage : float
        Longitudinal creepage cx. [-]
    dose : float
        Product per activation (0.2 g). [kg]
    passes : int
        Wheel passes (axles) of a field run. [-]
    track_length : float
        Track behind the applicator. [m]
    """

    wheel_load: float = 80e3
    speed: float = 10.0
    creepage: float = 0.05
    dose: float = 2e-4
    passes: int = 100
    track_length: float = 300.0


#: The operating point used throughout torcreep.
NOMINAL = Nominal()

#: Accept an extension (a diagnosis candidate, a calibration's Eq. 7 term) when it lowers
#: BIC by more than this: Kass and Raftery (1995), "very strong" evidence. [-]
#: Defined here, beside the other defaults, so that the command line's help reads it
#: without importing numpy; torcreep.fitting re-exports it.
BIC_THRESHOLD = 10.0

#: Friction within this of clean counts as returned to clean: the reach of a field study
#: (torcreep.studies.metrics, ``reach_tolerance``) and of a survey's diagnosis
#: (torcreep.diagnosis.adequacy). [-]
REACH_TOLERANCE = 0.01
