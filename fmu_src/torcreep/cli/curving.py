"""``torcreep curving``: a bogie through a curve, clean rail and with a TOR product."""

from __future__ import annotations

import time
from pathlib import Path

from torcreep.defaults import NOMINAL
from torcreep.errors import TorcreepInputError

__all__ = ["add_curving_parser"]

HELP = """\
A two-axle bogie (the TorCreepVehicle FMU) runs on two TorCreep FMUs, one per rail,
through a tangent, a transition and a curve, once on clean rail and once with a
product applied before every axle at an applicator before the curve (and 40
preceding axles of traffic that conditioned the rail). An fmpy master couples the
three FMUs with a linearly implicit step on TorCreep's creep stiffness (docs/curving.md).

Writes to --out: history.csv (per case, wheel and point: forces, creepages, angle of
attack, lateral position, mu, T-gamma, FI_surf), summary.csv (one row per case x axle x
side: means over the second half of the curve body), scenario.json, and the figures
curving_lateral_force.png, curving_aoa.png, curving_tgamma.png.

The vehicle's parameters are illustrative, not calibrated to any vehicle.

Examples:
  torcreep curving --out out/curving
  torcreep curving --scenario my_curve.toml --product TOR-hybrid --out out/hybrid
"""


def _scenario(path):
    from torcreep._validation import read_toml
    from torcreep.vehicle.simulation import CurvingScenario

    if path is None:
        return CurvingScenario(), {}
    table = dict(read_toml(Path(path), "--scenario"))
    study = table.pop("study", {})
    try:
        return CurvingScenario.from_dict(table), study
    except (TypeError, ValueError) as exc:
        raise TorcreepInputError(f"--scenario = '{path}': {exc}") from None


def _cmd(args) -> int:
    from torcreep._validation import check_keys
    from torcreep.studies.curving import CurvingCase, run_study, write_study
    from torcreep.viz.curving import plot_curving

    scenario, study = _scenario(args.scenario)
    check_keys(study, ("product", "dose", "preceding_axles", "step"), "--scenario", "study")
    product = args.product or study.get("product", "FM-A")
    dose = float(study.get("dose", NOMINAL.dose) if args.dose is None else args.dose)
    step = float(study.get("step", 0.005) if args.step is None else args.step)
    if not 1e-5 <= step <= 0.02:
        raise TorcreepInputError(f"--step = {step!r} s is outside the accepted range 1e-5 to 0.02 s")
    from torcreep.products.catalogue import get_product

    get_product(product)  # an unknown product fails here, naming it
    cases = [CurvingCase(name="clean", product=product),
             CurvingCase(name=product, product=product, dose=dose, clean=False,
                         preceding_axles=int(study.get("preceding_axles", 40)))]
    t0 = time.perf_counter()
    out = Path(args.out)
    results = run_study(scenario, cases, step, folder=out / "fmus")
    files = write_study(out, scenario, results)
    if not args.no_figures:
        files += plot_curving(results, scenario, out)
    elapsed = time.perf_counter() - t0
    from torcreep.studies.curving import summary_rows

    print(f"{'case':>12s} axle side   Fy [kN]  L [kN]  aoa [mrad]  Tgamma [N]   mu")
    for name, res in results.items():
        for r in summary_rows(res, scenario, name):
            print(f"{r['case']:>12s} {r['axle']:4d} {r['side']:5s} {r['Fy_N'] / 1e3:8.2f} "
                  f"{r['L_N'] / 1e3:7.2f} {r['aoa_mrad']:10.2f} {r['tgamma_N']:11.1f} "
                  f"{r['mu']:5.3f}")
    print(f"wrote {', '.join(f.name for f in files)} in {out} ({elapsed:.1f} s, step "
          f"{step * 1e3:g} ms)")
    return 0


def add_curving_parser(sub) -> None:
    import argparse

    p = sub.add_parser("curving", help="a bogie through a curve, clean rail vs a TOR product "
                       "(three coupled FMUs)", description=HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/curving", help="output folder (default out/curving)")
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="TOML: top-level keys of CurvingScenario, [layout], [bogie] and "
                        "[study] (product, dose, preceding_axles, step)")
    p.add_argument("--product", default=None, help="product of the second case (default FM-A)")
    p.add_argument("--dose", type=float, default=None, help=f"dose per axle [kg] (default {NOMINAL.dose:g})")
    p.add_argument("--step", type=float, default=None,
                   help="communication step [s] (default 0.005)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd)
