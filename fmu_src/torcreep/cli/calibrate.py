"""``torcreep calibrate``: fit a new product's Table 7 parameters to rig logs."""

from __future__ import annotations

import argparse
from pathlib import Path

from torcreep.defaults import DEFAULTS

__all__ = ["add_calibrate_parser"]

HELP = """\
Fit a product's whole Table 7 parameter set (k0, km1, km2, kp, kc, ki1, ki2,
mu_TOR, km, kx, kx0; optionally the twin-disc rig factor, 5 by default, Eq. 10)
jointly to its twin-disc and full-scale rig logs, with standard errors.

TESTS.toml lists the logs (CSV + meta TOML each, the formats torcreep diagnose
reads, docs/measured.md):

  product = "FM-X"
  rig_factor = 5.0          # optional (R14)
  fit_rig_factor = false    # optional: needs a full-scale log
  [fixed]                   # optional: parameters held at given values [SI]
  [start]                   # optional: a start point [SI]
  [[log]]
  label = "condition 1"
  data = "c1.csv"
  meta = "c1.toml"

Writes to --out: product.toml (a catalogue entry for --catalogue, with standard
errors and the correlation matrix), report.md (parameters, what the logs cannot
identify and which test would, fit statistics, per-condition residuals, the
benchmark against Table 7), calibration.json and figures.

Example:
  torcreep calibrate docs/examples/calibration/TESTS.toml --out out/fm-x
  torcreep field --catalogue out/fm-x/product.toml --product FM-X --out out/fm-x-field
"""


def _cmd(args) -> int:
    from torcreep._progress import Progress
    from torcreep.calibration.calibrate import calibrate_plan
    from torcreep.calibration.plan import load_tests
    from torcreep.calibration.report import write_calibration

    plan = load_tests(args.tests)
    if args.fit_rig_factor:
        plan.fit_rig_factor = True
    if args.rig_factor is not None:
        plan.rig_factor = args.rig_factor
    with Progress(desc="calibrate", unit="step", enabled=args.progress) as bar:
        def say(msg):  # a bar on a terminal, a line every 10 s in a log
            bar.update(1)
            bar.stage(msg)
            if args.verbose:
                print(f"  {msg}", flush=True)

        result = calibrate_plan(plan, progress=say)
    written = write_calibration(result, Path(args.out), source=str(args.tests))
    print(f"{result.product.name}: {len(result.logs)} logs, {result.n} rows, "
          f"reduced chi-square {result.redchi:.3f} (against each log's white noise"
          f"{'; MISFIT, see report.md' if result.misfit else ''}), BIC {result.bic:.1f}")
    for k in result.free:
        flags = "; ".join(result.flags.get(k, []))
        print(f"  {k:10s} = {result.values[k]:.5g} +- {result.stderr[k]:.2g}"
              + (f"  ({flags})" if flags else ""))
    for k, f in result.fixed.items():
        print(f"  {k:10s} = {f.value:g} fixed: {f.reason}")
    for lg in result.logs:
        print(f"  {lg.label}: RMSE {lg.rmse:.5f} (noise {lg.noise:.5f}), bias {lg.bias:+.5f}")
    print(f"  wrote {', '.join(p.name for p in written)} to {args.out}")
    return 0


def add_calibrate_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="fit a new product's Table 7 parameters to rig logs",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tests", metavar="TESTS.toml", help="the logs of one product and the options")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder for product.toml, report.md, calibration.json and figures")
    p.add_argument("--fit-rig-factor", action="store_true",
                   help="fit the twin-disc rig factor (needs a full-scale log; default: fixed)")
    p.add_argument("--rig-factor", type=float, metavar="S",
                   help=f"twin-disc rig factor, fixed or the start of its fit (default {DEFAULTS.rig_factor:g}, R14)")
    p.add_argument("--verbose", action="store_true", help="say what is being fitted")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress (default: on): a bar on a terminal, a line every 10 s in a "
                   "log (TORCREEP_PROGRESS_INTERVAL)")
    p.set_defaults(func=_cmd)
