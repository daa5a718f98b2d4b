"""Field simulator throughput: interactions per second of every engine, side by side.

    python bench/bench_field.py [--passes 10000] [--points 500] [--rounds 5]

All engines run the same scenario (FM-A, 0.2 g every 4th axle) in one
process, interleaved round by round, best of ``--rounds``; the reference
loop (Python) runs 40 passes once and its rate is per interaction. Ratios are
to ``diagonal`` (numpy, bit-identical to the reference loop), measured in the
same run; the compiled engines before issue 22 (``compiled-loop`` 1.7e7/s,
``compiled-libm`` 3.8e7/s) are gone. The last columns are the largest relative
difference from ``diagonal``'s results: of the kept profiles, the rail and the
per-pass summaries, and of the per-pass carried-off mass.

Where a C compiler is present, the C yardstick of the same loop
(bench/yardstick/field_loop.c, written from the equations, built with
``cc -O3 -march=native``: exp from glibc's libmvec, and from libm's scalar
exp) runs in the same rounds on the same inputs; its table gives each
engine's rate as a ratio to the C loop (issue 22's goal: >= 0.9x), its
agreement with the compiled engine and the load average when it was timed.

The lane section (``--lanes-only`` runs it alone) times the lane engines on
curve_reach's layout: ``compiled`` is the same wavefront kernel with the lateral lanes
as a dimension (the pass-by-pass compiled lane loop, 1.2e7 lane-interactions/s, is
gone), with the wall and the thread's CPU time (the machine is shared).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import torcreep
from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field, simulate_field_reference

sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import build as yardstick  # noqa: E402  (bench/yardstick: the C yardsticks)

ENGINES = (("compiled", "compiled (lanes; the default)"),
           ("diagonal", "diagonal (numpy fallback)"))
C_PROTOTYPE = 1.51e8  # issue 14: C, 16 passes in AVX-512 registers, vector exp [1/s]
TARGET = 1.1e8  # issue 22: keep today's rate [1/s]
C_GOAL = 0.9  # issue 22: the compiled engine at >= 0.9x the C loop [-]


def scenario(P, n):
    dx = 2 * math.pi * 0.46
    return FieldScenario(torcreep.get_product("FM-A"), Applicator(2e-4, every=4), Traffic(P),
                         (n - 1) * dx + 0.5 * dx)


def max_rel_diff(a, b, keys):
    """Largest |a - b| / |b| over the named outputs (0 where they are equal)."""
    worst = 0.0
    for k in keys:
        x, y = (getattr(a, k), getattr(b, k)) if hasattr(a, k) else (a.summary[k], b.summary[k])
        d = np.abs(x - y)
        worst = max(worst, float(np.max(np.where(d > 0, d / np.maximum(np.abs(y), 1e-300), 0.0),
                                        initial=0.0)))
    return worst


#: Outputs compared; the carried-off mass (~1e-9 kg of 2e-4 kg, what survives 500
#: points) is the one where relative differences are largest, so it has its own column.
PROFILES = ("mu", "m_rail", "m_wheel", "rail_final", "mu_mean", "mu_min", "mu_end", "consumed_kg")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--passes", type=int, default=10_000)
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--lane-passes", type=int, default=300,
                    help="passes of the lane section (curve_reach's layout, issue 10)")
    ap.add_argument("--lanes-only", action="store_true", help="only the lane section")
    args = ap.parse_args()
    if args.lanes_only:
        warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
        lane_section(args.lane_passes, args.rounds)
        return
    warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
    P, n = args.passes, args.points
    sc = scenario(P, n)
    assert sc.n_points == n
    keep = sorted({1, (P + 1) // 2, P})

    t = time.perf_counter()
    simulate_field_reference(scenario(40, n))
    ref_rate = 40 * n / (time.perf_counter() - t)

    results, best = {}, {}
    for engine, _ in ENGINES:  # compile or load each kernel, and keep one result
        results[engine] = simulate_field(sc, keep, engine=engine)
        best[engine] = math.inf
    c_runs, c_best, c_results, c_load = c_prepare(sc, keep)
    cpu = {k: math.inf for k in (*best, *c_best)}  # the thread's CPU time, best round [s]
    for _ in range(args.rounds):
        for engine, _ in ENGINES:
            t, c = time.perf_counter(), time.thread_time()
            simulate_field(sc, keep, engine=engine)
            best[engine] = min(best[engine], time.perf_counter() - t)
            cpu[engine] = min(cpu[engine], time.thread_time() - c)
        for variant, run in c_runs.items():  # the C loop in the same round
            t, c = time.perf_counter(), time.thread_time()
            run()
            c_best[variant] = min(c_best[variant], time.perf_counter() - t)
            cpu[variant] = min(cpu[variant], time.thread_time() - c)
            c_load[variant].append(os.getloadavg()[0])
    rate = {e: P * n / best[e] for e, _ in ENGINES}
    base = rate["diagonal"]

    print(f"Field simulator, {P} passes x {n} points = {P * n:.1e} interactions, FM-A 0.2 g "
          f"every 4th axle; best of {args.rounds} rounds")
    print(f"{'':<38}{'':>7}{'':>16}{'':>8}{'max rel diff from diagonal':>24}")
    print(f"{'engine':<38}{'passes':>7}{'interactions/s':>16}{'x diag':>8}{'profiles':>12}"
          f"{'carried off':>12}")
    print(f"{'reference loop (Python, scaled)':<38}{40:>7}{ref_rate:>16.3g}{ref_rate / base:>8.3f}")
    for engine, label in ENGINES:
        a, b = results[engine], results["diagonal"]
        print(f"{label:<38}{P:>7}{rate[engine]:>16.3g}{rate[engine] / base:>8.2f}"
              f"{max_rel_diff(a, b, PROFILES):>12.1e}"
              f"{max_rel_diff(a, b, ('carried_off_kg',)):>12.1e}")
    r = rate["compiled"]
    print(f"target (issue 22): >= {TARGET:.2g}/s: {'met' if r >= TARGET else 'NOT met'} "
          f"({r:.3g}/s; the machine is shared, quote the load average beside it)")
    print(f"C prototype (issue 14, 16 passes in AVX-512 registers, vector exp): "
          f"{C_PROTOTYPE:.3g}/s; the default engine reaches {r / C_PROTOTYPE:.0%} of it.\n"
          "  The gap: every interaction evaluates 3 exp and 4 divisions as written in\n"
          "  torcreep.physics.tor (the Table 8 decay exp(-(N-1)/Nk) is tabulated per point,\n"
          "  issue 22; no reciprocals, which change the last bit); the exp is portable\n"
          "  arithmetic (degree-13 polynomial, ~30 operations) rather than a tuned vector\n"
          "  library; each block of 32 passes pays 31 ramp steps on padding (6 % at 500\n"
          "  points); and this 2-core machine is shared: rates vary 10-30 %. The C\n"
          "  yardstick below is this machine's measure of the limit.")
    c_section(P, n, args.rounds, {e: (P * n / best[e], P * n / cpu[e]) for e in best},
              results, {v: (P * n / t, P * n / cpu[v]) for v, t in c_best.items()},
              c_results, c_load)
    lane_section(args.lane_passes, args.rounds)


def c_prepare(sc, keep):
    """The C yardstick's prepared runs (one per build), or nothing without a C compiler."""
    runs, best, results, load = {}, {}, {}, {}
    if yardstick.unavailable():
        return runs, best, results, load
    table = yardstick.pass_table(sc)
    kept0 = [k - 1 for k in keep]
    for variant in yardstick.VARIANTS:
        runs[variant] = yardstick.FieldLoop(variant).prepare(table, sc.product.params,
                                                             sc.polach.mu0, sc.n_points, kept0)
        results[variant] = runs[variant]()
        best[variant], load[variant] = math.inf, []
    return runs, best, results, load


#: Outputs of the C loop compared with the compiled engine's (summaries under the same names).
C_PROFILES = ("mu", "m_rail", "m_wheel", "rail_final", "mu_mean", "mu_min", "mu_end",
              "consumed_kg", "carried_off_kg")


def c_section(P, n, rounds, rate, results, c_rate, c_results, c_load) -> None:
    """Table of the engines against the C loop, timed in the same rounds.

    ``rate`` and ``c_rate``: (wall, CPU-time) interactions/s of each engine and C build;
    ``results``: each engine's result, which the C results are compared with.
    """
    print(f"\nC yardstick (issue 22): bench/yardstick/field_loop.c, the same {P} x {n} "
          f"interactions in the same {rounds} rounds, best of {rounds} (wall and the thread's "
          "CPU time)")
    if not c_rate:
        print(f"  skipped: {yardstick.unavailable()}")
        return
    for variant in c_rate:
        print(f"  {variant}: {yardstick.command('field_loop.c', variant)}")
    ref = c_rate["vexp"]
    print(f"{'':<73}{'max rel diff from':>18}")
    print(f"{'engine':<32}{'interactions/s':>15}{'x C':>6}{'CPU inter./s':>14}{'x C':>6}"
          f"{'compiled':>10}{'diagonal':>10}{'load avg':>11}")

    def row(label, r, tail=""):
        print(f"{label:<32}{r[0]:>15.3g}{r[0] / ref[0]:>6.2f}{r[1]:>14.3g}{r[1] / ref[1]:>6.2f}"
              + tail)

    for variant, r in c_rate.items():
        res = c_results[variant]
        diff = "".join(
            f"{max(_rel(res[k], getattr(e, k) if hasattr(e, k) else e.summary[k]) for k in C_PROFILES):>10.1e}"
            for e in (results["compiled"], results["diagonal"]))
        lo, hi = min(c_load[variant]), max(c_load[variant])
        row(f"C, exp from {variant}", r, f"{diff}{lo:>6.1f}-{hi:<4.1f}")
    for engine, label in ENGINES:
        row(label, rate[engine])
    wall, cpu = (rate["compiled"][k] / ref[k] for k in (0, 1))
    print(f"goal (issue 22): compiled >= {C_GOAL}x the C loop (exp from libmvec): "
          f"{'met' if min(wall, cpu) >= C_GOAL else 'NOT met'} ({wall:.2f}x wall, {cpu:.2f}x "
          f"CPU time; max rel diff: of the C results, over profiles and summaries; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} now)")


def _rel(x, y) -> float:
    """Largest |x - y| / |y| (0 where equal)."""
    d = np.abs(np.asarray(x) - np.asarray(y))
    return float(np.max(np.where(d > 0, d / np.maximum(np.abs(y), 1e-300), 0.0), initial=0.0))


LANE_TARGET = 1e7  # issue 10: lane-interactions/s of the field engine with lanes


def lane_section(P: int, rounds: int) -> None:
    """Lane engines on curve_reach's layout and lanes (36 lanes, edge transfer, sway)."""
    from torcreep.sim.lateral import simulate_lanes, simulate_lanes_reference
    from torcreep.studies.scenario import load_study

    study = load_study("curve_reach")
    sc = FieldScenario(study.scenario.product, study.scenario.applicator,
                       Traffic(P, cx=0.005), study.scenario.track_length)
    runs = {}
    for engine in ("compiled", "numpy"):
        simulate_lanes(sc, study.lanes, engine=engine)  # compile / warm up
        best, cpu = math.inf, math.inf
        for _ in range(rounds if engine == "compiled" else 1):
            t, c = time.perf_counter(), time.thread_time()
            r = simulate_lanes(sc, study.lanes, engine=engine)
            best = min(best, time.perf_counter() - t)
            cpu = min(cpu, time.thread_time() - c)
        runs[engine] = (r, best, cpu)
    small = FieldScenario(sc.product, sc.applicator, Traffic(3, cx=0.005), sc.track_length)
    t, c = time.perf_counter(), time.thread_time()
    ref = simulate_lanes_reference(small, study.lanes)
    runs["reference"] = (ref, time.perf_counter() - t, time.thread_time() - c)
    print(f"\nLanes (issue 10): curve_reach layout, {P} passes x {sc.n_points} points x "
          f"{study.lanes.edges.size - 1} lanes; a lane-interaction is one covered lane's "
          f"Eq. 3-9; best of {rounds} (wall and the thread's CPU time)")
    print(f"{'engine':<30}{'passes':>7}{'lane-inter./s':>15}{'CPU lane-i./s':>15}"
          f"{'interactions/s':>16}{'lanes/contact':>15}")
    for engine, (r, dt, cpu) in runs.items():
        n_pass = 3 if engine == "reference" else P
        print(f"{engine:<30}{n_pass:>7}{r.lane_interactions / dt:>15.3g}"
              f"{r.lane_interactions / cpu:>15.3g}{n_pass * sc.n_points / dt:>16.3g}"
              f"{r.lane_interactions / (n_pass * sc.n_points):>15.2f}")
    rate = runs["compiled"][0].lane_interactions / runs["compiled"][1]
    print(f"target (issue 10): >= {LANE_TARGET:.0e} lane-interactions/s: "
          f"{'met' if rate >= LANE_TARGET else 'NOT met'} ({rate:.3g}/s)")


if __name__ == "__main__":
    main()
