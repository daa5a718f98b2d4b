"""Field simulator throughput: interactions per second, and the ratio to the reference loop.

    python bench/bench_field.py [--passes 10000] [--points 500]
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import torcreep
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field, simulate_field_reference


def scenario(P, n):
    dx = 2 * math.pi * 0.46
    return FieldScenario(torcreep.get_product("FM-A"), Applicator(2e-4, every=4), Traffic(P),
                         (n - 1) * dx + 0.5 * dx)


def timed(fn, repeat=3):
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--passes", type=int, default=10_000)
    ap.add_argument("--points", type=int, default=500)
    args = ap.parse_args()
    warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
    big = scenario(args.passes, args.points)
    assert big.n_points == args.points
    work = args.passes * args.points
    small = scenario(40, args.points)  # the reference loop is slow: time it on fewer passes
    t_ref = timed(lambda: simulate_field_reference(small), repeat=1)
    ref_rate = 40 * args.points / t_ref
    simulate_field(scenario(2, 10), engine="compiled")  # load or compile the kernel once
    rows = [("reference loop (Python)", 40, ref_rate)]
    for label, engine, P in (("compiled (numba)", "compiled", args.passes),
                             ("diagonal (numpy)", "diagonal", min(args.passes, 2000))):
        sc = big if P == args.passes else scenario(P, args.points)
        t = timed(lambda: simulate_field(sc, summaries=True, engine=engine))
        rows.append((label, P, P * args.points / t))
    print(f"Field simulator, {args.points} track points, FM-A 0.2 g every 4th axle "
          f"(target: >= 1e7 interactions/s for {args.passes} x {args.points} = {work:.1e})")
    print(f"{'engine':<26}{'passes':>8}{'interactions/s':>16}{'x reference':>13}")
    for name, P, r in rows:
        print(f"{name:<26}{P:>8}{r:>16.3g}{r / ref_rate:>13.0f}")


if __name__ == "__main__":
    main()
