"""``torcreep demo``: creep curves for clean rail and a product."""

from __future__ import annotations

from torcreep import __version__
from torcreep.defaults import NOMINAL

__all__ = ["add_demo_parser"]


def _cmd_demo(args) -> int:
    """Print creep curves (adhesion against creepage) for clean rail and a product."""
    import numpy as np

    from torcreep._units import to_si
    from torcreep._validation import check_range
    from torcreep.physics.creep import WheelRailGeometry, adhesion_coefficient, tor_creep_force_vec
    from torcreep.physics.polach import POLACH_REPORT
    from torcreep.physics.tor import capped_mass, tor_friction_coefficient
    from torcreep.products.catalogue import get_product

    product = get_product(args.product, args.catalogue)
    geom = WheelRailGeometry()
    Q = check_range("--load", to_si(args.load, "force", "--load"), 0.0, lo_open=True, unit="N")
    v = check_range("--speed", to_si(args.speed, "speed", "--speed"), 0.0, unit="m/s")
    a, b = geom.semi_axes(Q)
    creepages = np.array([0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1])
    masses_g = [0.0, 0.05, 0.1, 0.2]
    mu_clean = POLACH_REPORT.mu0
    print(f"torcreep {__version__}: creep curves, Polach (kA = kS = {POLACH_REPORT.kA}, "
          f"mu_clean = {mu_clean}) scaled by Eq. 2")
    print(f"wheel load Q = {Q:g} N, speed {v:g} m/s, contact a = {float(a) * 1e3:.2f} mm, "
          f"b = {float(b) * 1e3:.2f} mm (Hertz, R = {geom.wheel_radius:.2f} m on a "
          f"{geom.rail_profile_radius:.2f} m rail head)")
    print(f"product {product.name}: mu_TOR = {product.mu_TOR}, km = {product.km:g} kg\n")
    cols = []
    for mg in masses_g:
        mu = tor_friction_coefficient(capped_mass(mg * 1e-3, product.kx), mu_clean,
                                      product.mu_TOR, product.km)
        Fx, Fy = tor_creep_force_vec(Q, v, creepages, 0.0, 0.0, mu, a, b)
        cols.append((mg, float(mu), adhesion_coefficient(Fx, Fy, Q)))
    header = "creepage [-] | " + " | ".join(
        ("clean" if mg == 0 else f"{product.name} {mg:g} g").rjust(12) for mg, _, _ in cols)
    print(header)
    print("             | " + " | ".join(f"mu={mu:.3f}".rjust(12) for _, mu, _ in cols))
    print("-" * len(header))
    for i, c in enumerate(creepages):
        print(f"{c:12.4f} | " + " | ".join(f"{adh[i]:12.4f}" for _, _, adh in cols))
    print("\ncolumns: adhesion coefficient T/N [-]; mu from Eq. 8 with the product mass in the contact")
    return 0


def add_demo_parser(sub) -> None:
    demo = sub.add_parser("demo", help="print creep curves for clean rail and a product",
                          description=_cmd_demo.__doc__)
    demo.add_argument("--product", default="FM-A", help="product name (default FM-A)")
    demo.add_argument("--catalogue", default=None, metavar="FILE",
                      help="your own product catalogue (TOML), added to the built-in one")
    load, speed = f"{NOMINAL.wheel_load:g}", f"{NOMINAL.speed:g}"
    demo.add_argument("--load", default=load, help=f"wheel load Q, e.g. 80kN [N] (default {load})")
    demo.add_argument("--speed", default=speed, help=f"speed, e.g. 36km/h [m/s] (default {speed})")
    demo.set_defaults(func=_cmd_demo)
