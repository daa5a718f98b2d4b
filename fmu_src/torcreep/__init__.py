"""torcreep: wheel-rail creep forces with top-of-rail (TOR) friction products.

The model of Trummer, Lewis, Six et al. (FRA report, "Modeling the Effects of
Top-of-Rail Products on Creep Forces in the Wheel-Rail Interface"): Polach's
creep force model scaled by mu/mu_clean (Eq. 2), TOR product consumption per
load cycle (Eq. 3-7), product mass to friction (Eq. 8), pick-up and carry-on
between wheel and rail (Eq. 9, Table 8) and the twin-disc variant (Eq. 10).
See docs/model.md for every equation and reading.
"""

from ._validation import CalibrationRangeWarning, reset_warnings
from .catalogue import Product, get_product, load_catalogue
from .contact import (
    ContactEllipse,
    contact_modulus,
    hertz_ellipse,
    kalker_coefficients,
    line_contact_half_width,
    line_contact_load,
    shear_modulus,
    twin_disc_ellipse,
)
from .creep import (
    WheelRailGeometry,
    adhesion_coefficient,
    tor_creep_force,
    tor_creep_force_jacobian,
    tor_creep_force_vec,
)
from .polach import (
    POLACH_1999,
    POLACH_DRY,
    POLACH_REPORT,
    POLACH_WET,
    CreepStiffness,
    PolachParameters,
    polach_creep_force,
    polach_creep_force_jacobian,
    polach_creep_force_vec,
    polach_friction_coefficient,
)
from .tor import (
    capped_mass,
    consumption_rate,
    creepage_factor,
    distribution_ratio,
    interaction_factor,
    pressure_factor,
    scale_creep_curve,
    tor_friction_coefficient,
    wheel_rail_interaction,
)
from .twindisc import TwinDiscResult, TwinDiscRig, simulate_twin_disc

__version__ = "0.1.0"

__all__ = [name for name in dir() if not name.startswith("_")]  # noqa: F822 (the public API)
