"""Calibration of a four-condition, 40 000-row twin-disc test set (goal, issue 20 point 5:
at most 10 s of CPU).

    python bench/bench_calibrate.py [--product FM-A] [--rows 40000] [--out DIR]

The four Table 6 conditions of the product, one log each of rows / 4 revolutions (every
revolution logged: 1000 clean, then applications 3000 revolutions apart), seeded noise,
a start a factor of 3 from the truth in every mass parameter. Prints the time of each
step (wall clock, and the calibration's CPU time: the machine is shared), the recovered
parameters against the truth (in standard errors), each condition's RMSE against the
noise, and the valley profile where Eq. 7 acts. The calibration runs in this process
(no workers): its CPU time is this process's; on a loaded 2-core machine it rises by
some 10-20 % (the load average is printed with it).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

from torcreep.calibration.calibrate import calibrate
from torcreep.calibration.model import PARAMETERS
from torcreep.calibration.synthetic import NOISE, suros_log, table6_conditions
from torcreep.products.catalogue import get_product

MASS = ("k0", "km1", "km2", "ki2", "km", "kx", "kx0")
#: Issue 20 point 5: CPU seconds of the calibration of the four logs.
GOAL_CPU = 10.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--product", default="FM-A")
    ap.add_argument("--rows", type=int, default=40_000)
    ap.add_argument("--out", help="also write the report here (times it)")
    args = ap.parse_args()
    truth = get_product(args.product)
    per = args.rows // 4
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the creepage dip leaves the calibrated range
        logs = [(c.label, suros_log(truth, c, cycles=per, applications=(per - 1000) // 3000 + 1,
                                    seed=20 + i)[0])
                for i, c in enumerate(table6_conditions(args.product))]
    rng = np.random.default_rng(5)
    start = {k: getattr(truth, k) * 3.0 ** rng.choice([-1, 1]) for k in MASS
             if 0 < getattr(truth, k) < 1}
    start.update(kp=truth.kp - 0.5, kc=truth.kc + 0.3)
    t1, c1 = time.perf_counter(), time.process_time()
    r = calibrate(logs, "X", starts=[start])
    t2, c2 = time.perf_counter(), time.process_time()
    t3 = t2
    if args.out:
        from torcreep.calibration.report import write_calibration

        write_calibration(r, args.out, source="bench/bench_calibrate.py")
        t3 = time.perf_counter()
    rows = sum(len(e) for _, e in logs)
    print(f"{args.product}: four Table 6 conditions, {rows} rows, start x3 in every mass")
    print(f"{'step':<34}{'seconds':>10}")
    print(f"{'make the synthetic logs':<34}{t1 - t0:>10.2f}")
    print(f"{'calibrate':<34}{t2 - t1:>10.2f}")
    print(f"{'calibrate, CPU time of this process':<34}{c2 - c1:>10.2f}")
    if args.out:
        print(f"{'report, figures, benchmark':<34}{t3 - t2:>10.2f}")
    print(f"{'parameter':<10}{'fitted':>12}{'truth':>12}{'z':>8}")
    for k in r.free:
        s = r.specs[k]
        tv = getattr(truth, k) if k in PARAMETERS else 5.0
        z = (s.to_x(r.values[k]) - s.to_x(tv)) / r.stderr_scaled[k]
        print(f"{k:<10}{r.values[k]:>12.4g}{tv:>12.4g}{z:>+8.2f}")
    for k, f in r.fixed.items():
        print(f"{k:<10}{f.value:>12.4g}  fixed: {f.reason[:70]}")
    for lg in r.logs:
        print(f"{lg.label}: RMSE {lg.rmse:.5f} = {lg.rmse / NOISE:.3f} x noise")
    if r.valley is not None:
        vl = r.valley
        print(f"valley profile in km: {len(vl['points'])} points, threshold "
              f"{vl['threshold']:.3g}, {len(vl['basins'])} basin(s), errors widened: "
              + ", ".join(f"{k} x {f:.2g}" for k, f in vl["widened"].items()))
    cpu = c2 - c1
    print(f"calibration {t2 - t1:.1f} s wall, {cpu:.1f} s CPU: "
          f"{'within' if cpu <= GOAL_CPU else 'OVER'} the {GOAL_CPU:g} s goal (issue 20 point 5); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
