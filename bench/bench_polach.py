"""Polach creep force throughput: scalar, numpy and compiled paths (contacts per second).

    python bench/bench_polach.py [--repeats 7]

One table, medians of ``--repeats`` timings in one run: the scalar path (one
contact per call, the FMU's), the numpy path, and the same formulas compiled
by numba in one pass (:mod:`torcreep.physics._polach_compiled`), on one and on
two threads. Issue 14's goal: >= 1.5e7 contacts/s single-threaded at 1e6
contacts. Then what the first compiled call of a process costs (measured in
fresh interpreters), which sets ``COMPILED_MIN_CONTACTS``, the size from which
``engine="auto"`` compiles.

Where a C compiler is present, the C yardstick (bench/yardstick/polach.c, the
same formulas, ``cc -O3 -march=native``, exp and atan from glibc's vector
library libmvec, and from libm's scalar functions) runs on the same 1e6
contacts, interleaved with the compiled and numpy paths round by round: the
table gives contacts/s (best round, wall and the thread's CPU time), the ratio
to the C loop (issue 22's goal: compiled >= 0.7x, judged with both writing into given
arrays, as the C function does; the library's API returns new arrays and is shown
beside it) and the agreement.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import torcreep
from torcreep.physics import _polach_compiled

sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import build as yardstick  # noqa: E402  (bench/yardstick: the C yardsticks)

E, NU = 210e9, 0.3
C_GOAL = 0.7  # issue 22: the compiled path at >= 0.7x the C loop with vector exp/atan [-]


def rate(fn, n_items, repeats, min_time=0.2, clock=time.perf_counter):
    """Median contacts/s of ``repeats`` timings, each of at least ``min_time`` seconds.

    ``clock``: wall time, or ``time.thread_time`` for the CPU time of this thread
    (what a single-threaded call costs however many other processes share the cores).
    """
    rates = []
    for _ in range(repeats):
        reps = 0
        t0, c0 = time.perf_counter(), clock()
        while time.perf_counter() - t0 < min_time:
            fn()
            reps += 1
        rates.append(n_items * reps / (clock() - c0))
    return statistics.median(rates)


def contacts(rng, n):
    return (rng.uniform(40e3, 120e3, n), rng.uniform(1, 40, n), rng.uniform(-0.05, 0.05, n),
            rng.uniform(-0.01, 0.01, n), rng.uniform(-1, 1, n))


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
if {warm}:  # numba already at work in the process (the field engine, the diagnosis)
    import numpy
    numba.njit(lambda x: x.sum())(numpy.zeros(1))
t2 = time.perf_counter()
from torcreep.physics import _polach_compiled
_polach_compiled.load()
t3 = time.perf_counter()
print(t1 - t0, t3 - t2)
"""


def first_call_costs(warm):
    """(import numba, load the kernel from numba's cache) in a fresh interpreter [s], median of 3."""
    runs = []
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", _FIRST_CALL.format(warm=warm)],
                             capture_output=True, text=True, check=True).stdout.split()
        runs.append([float(x) for x in out])
    return [statistics.median(r[k] for r in runs) for k in range(2)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--yardstick-only", action="store_true",
                    help="only the table against the C yardstick")
    args = ap.parse_args()
    ell = torcreep.hertz_ellipse(80e3)
    c = torcreep.kalker_coefficients(ell.a / ell.b, NU)
    G = torcreep.shear_modulus(E, NU)
    rng = np.random.default_rng(1)
    if args.yardstick_only:
        c_section(rng, ell, c, G, args.repeats)
        return
    compiled = _polach_compiled.available()
    t0 = time.perf_counter()
    if compiled:
        _polach_compiled.load()  # compiled or loaded from cache before timing
    t_load = time.perf_counter() - t0

    m = 2000
    Qs = rng.uniform(40e3, 120e3, m)
    scalar_args = [(float(Qs[i]), 10.0, 0.01, 0.001, 0.1) for i in range(m)]

    def scalar():
        for a in scalar_args:
            torcreep.polach_creep_force(*a, ell.a, ell.b, *c, G, check=False)

    def jacobian():
        for a in scalar_args:
            torcreep.polach_creep_force_jacobian(*a, ell.a, ell.b, *c, G, check=False)

    rows = [("scalar (math module)", 1, rate(scalar, m, args.repeats), None, None),
            ("scalar forces + Jacobian", 1, rate(jacobian, m, args.repeats), None, None)]
    geom = torcreep.WheelRailGeometry()
    for n, per_load in ((1, False), (100, False), (10_000, False), (20_000, False),
                        (50_000, False), (100_000, False), (1_000_000, False), (1_000_000, True)):
        Q, v, cx, cy, sp = contacts(rng, n)
        a, b = geom.semi_axes(Q) if per_load else (ell.a, ell.b)  # one ellipse, or each load's
        cargs = (Q, v, cx, cy, sp, a, b, *c, G)
        vec = rate(lambda: torcreep.polach_creep_force_vec(*cargs, check=False, engine="numpy"), n,
                   args.repeats)
        one = two = None
        if compiled:
            one = rate(lambda: torcreep.polach_creep_force_vec(*cargs, check=False,
                                                               engine="compiled"), n, args.repeats)
            two = rate(lambda: _polach_compiled.polach_creep_force(*cargs, torcreep.POLACH_REPORT, threads=2), n,
                       args.repeats)
        rows.append(("vectorised, a, b per load" if per_load else "vectorised", n, vec, one, two))

    print("Polach creep force throughput (contacts per second, median of "
          f"{args.repeats}; unchecked inputs)")
    print(f"{'path':<28}{'contacts/call':>14}{'numpy':>12}{'compiled':>12}{'2 threads':>12}"
          f"{'compiled/numpy':>16}")
    for name, n, vec, one, two in rows:
        if name.startswith("scalar"):
            print(f"{name:<28}{n:>14}{vec:>12.3g}{'':>12}{'':>12}")
            continue
        cols = f"{one:>12.3g}{two:>12.3g}{one / vec:>16.2f}" if one else f"{'-':>12}{'-':>12}"
        print(f"{name:<28}{n:>14}{vec:>12.3g}{cols}")
    if compiled:
        n_best = rows[-2][3]
        cargs = (*contacts(rng, 1_000_000), ell.a, ell.b, *c, G)
        cpu = rate(lambda: torcreep.polach_creep_force_vec(*cargs, check=False, engine="compiled"),
                   1_000_000, args.repeats, clock=time.thread_time)
        cpu_np = rate(lambda: torcreep.polach_creep_force_vec(*cargs, check=False, engine="numpy"),
                      1_000_000, args.repeats, clock=time.thread_time)
        verdict = ("met" if n_best >= 1.5e7 else
                   "met by CPU time, not by wall time: the cores were shared" if cpu >= 1.5e7
                   else "NOT met")
        print(f"goal: >= 1.5e7 contacts/s single-threaded at 1e6 contacts: {n_best:.3g} wall, "
              f"{cpu:.3g} by the thread's CPU time (numpy {cpu_np:.3g}): {verdict}")
        print(f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
              "(wall-time rates fall with it, CPU-time rates much less)")
        imp, cold = first_call_costs(False)
        _, warm = first_call_costs(True)
        print(f"first compiled call of a process: import numba {imp:.2f} s, then the kernel from "
              f"numba's cache {cold:.2f} s, {warm:.3f} s where numba already ran a function "
              f"(this run, compiling if the cache was cold: {t_load:.2f} s)")
        print(f"engine='auto' compiles from COMPILED_MIN_CONTACTS = "
              f"{_polach_compiled.COMPILED_MIN_CONTACTS} contacts")
    else:
        print("numba not installed (pip install 'torcreep[fast]'): numpy path only")
    c_section(rng, ell, c, G, args.repeats)
    # creep stiffness at the defaults (WheelRailGeometry, Q 80 kN, v 10 m/s, clean rail)
    k = -torcreep.tor_creep_force_jacobian(80e3, 10.0, 0.0, 0.0, 0.0, 0.58, ell.a, ell.b).dFx_dcx
    print(f"creep stiffness dFx/dcx at cx -> 0: {k:.4g} N; explicit coupling to a wheel "
          f"(J 100 kg m^2, R 0.46 m, v 10 m/s) stable for h < 2 J v/(R^2 k) = "
          f"{2 * 100.0 * 10.0 / (0.46 ** 2 * k) * 1e3:.3g} ms")


def c_section(rng, ell, coeffs, G, rounds, n=1_000_000) -> None:
    """The compiled and numpy paths against the C yardstick, interleaved, best of ``rounds``."""
    print(f"\nC yardstick (issue 22): bench/yardstick/polach.c, {n:.0e} contacts, one ellipse, "
          f"interleaved rounds, best of {rounds}")
    if yardstick.unavailable():
        print(f"  skipped: {yardstick.unavailable()}")
        return
    for variant in yardstick.VARIANTS:
        print(f"  {variant}: {yardstick.command('polach.c', variant)}")
    cargs = (*contacts(rng, n), ell.a, ell.b, *coeffs, G)
    p = torcreep.POLACH_REPORT  # the default parameters of polach_creep_force_vec
    out = (np.empty(n), np.empty(n))
    # the C loop writes into given arrays; the library's functions return new ones, whose
    # fresh pages cost ~1 300 page faults and ~5 ms of system time per call of 1e6 contacts
    # (measured): the like-for-like row is the compiled loop into given arrays, the API's
    # row shows the rest
    paths = {f"C, exp/atan from {v}": (lambda f=yardstick.PolachForce(v): f(*cargs, p, out=out))
             for v in yardstick.VARIANTS}
    c_new = "C (vexp), new arrays"
    paths[c_new] = lambda f=yardstick.PolachForce("vexp"): f(*cargs, p)
    loop_key = "compiled, into given arrays"
    if _polach_compiled.available():
        paths[loop_key] = lambda: _polach_compiled.polach_creep_force(*cargs, p, out=out)
        paths["compiled, new arrays (API)"] = lambda: torcreep.polach_creep_force_vec(
            *cargs, check=False, engine="compiled")
    paths["numpy"] = lambda: torcreep.polach_creep_force_vec(*cargs, check=False, engine="numpy")
    results = {k: tuple(np.array(x) for x in f()) for k, f in paths.items()}
    wall = {k: 0.0 for k in paths}
    cpu = dict(wall)
    loads = []
    for _ in range(rounds):
        for k, f in paths.items():
            wall[k] = max(wall[k], rate(f, n, 1))
            cpu[k] = max(cpu[k], rate(f, n, 1, clock=time.thread_time))
        loads.append(os.getloadavg()[0])
    ref_key = "C, exp/atan from vexp"
    ref = results["numpy"]
    print(f"{'path':<30}{'contacts/s':>12}{'x C (vexp)':>12}{'CPU contacts/s':>16}"
          f"{'x C (vexp)':>12}{'max rel diff':>14}")
    for k in paths:
        diff = max(float(np.max(np.abs(x - y) / np.maximum(np.abs(y), 1e-300))) for x, y in
                   zip(results[k], ref))
        print(f"{k:<30}{wall[k]:>12.3g}{wall[k] / wall[ref_key]:>12.2f}{cpu[k]:>16.3g}"
              f"{cpu[k] / cpu[ref_key]:>12.2f}{diff:>14.1e}")
    if loop_key in paths:
        r, r_cpu = (x[loop_key] / x[ref_key] for x in (wall, cpu))
        api, api_cpu = (x["compiled, new arrays (API)"] / x[c_new] for x in (wall, cpu))
        print(f"goal (issue 22): compiled >= {C_GOAL}x the C loop: "
              f"{'met' if min(r, r_cpu) >= C_GOAL else 'NOT met'} ({r:.2f}x wall, {r_cpu:.2f}x "
              f"CPU time, both into given arrays; both into new arrays {api:.2f}x, "
              f"{api_cpu:.2f}x; max rel diff from the numpy path; load average "
              f"{min(loads):.1f}-{max(loads):.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
