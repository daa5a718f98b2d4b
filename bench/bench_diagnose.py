"""Diagnosis of a 50 000-row twin-disc log (goal, issue 20 point 5: at most 2 s of CPU).

    python bench/bench_diagnose.py [--rows 50000] [--repeat 1]

Prints wall and CPU seconds for one and for two fitting processes (the default
takes two for logs of 20 000 rows or more when a second core is free), and where
the time goes: the clean Polach
curve with its per-row constants computed once (Kalker's c11 once per distinct
a/b) against the general vectorised force, the contact-mass cache, and BLAS
held to one thread while fitting. Wall times depend on what else the machine
runs; CPU seconds of one process do not, much (on a loaded 2-core machine they
rise by some 10-20 %: the load average is printed with them).

What keeps a long log within the goal (diagnosis/diagnose.py): each candidate's
starts are searched and fitted on a thinned subset of 5000 rows (thinned_rows)
and the best polished on every row; Eq. 5 and 6 are taken on the distinct test
conditions; the contact mass is cached by what Eq. 10 and 4 use.
"""

from __future__ import annotations

import argparse
import itertools
import os
import resource
import time
import warnings

import numpy as np

from torcreep.diagnosis.diagnose import RepeatedContactPredictor, diagnose
from torcreep.diagnosis.synthetic import make_experiment

#: Issue 20 point 5: CPU seconds of one diagnosis of the 50 000-row log.
GOAL_CPU = 2.0


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the fitting workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _per_call(f, repeat=20):
    f()
    t0 = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - t0) / repeat * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", type=int, default=50_000)
    ap.add_argument("--repeat", type=int, default=1, help="diagnoses per configuration (best kept)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    exp = make_experiment("twin-disc", {"drift": 0.06, "drift_cycles": 8000.0}, 0.005, seed=2,
                          n=args.rows, covariates=("temperature", "humidity"))
    t_make = time.perf_counter() - t0
    print(f"twin-disc log, {args.rows} rows, 2 covariates, hidden effect clean_friction_drift; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print(f"{'step':<44}{'wall s':>9}{'cpu s':>9}")
    print(f"{'make the synthetic log':<44}{t_make:>9.2f}")
    results = {}
    for label, workers in (("diagnose, one process", 1), ("diagnose, two processes", 2)):
        best = None
        for _ in range(args.repeat):
            fits = []
            w0, c0 = time.perf_counter(), _cpu()
            d = diagnose(exp, progress=fits.append, workers=workers)
            wall, cpu = time.perf_counter() - w0, _cpu() - c0
            if best is None or wall < best[0]:
                best = (wall, cpu, d, len(fits))
        results[label] = best
        print(f"{label + ' (' + str(best[3]) + ' fits)':<44}{best[0]:>9.2f}{best[1]:>9.2f}")
    d = results["diagnose, one process"][2]
    pred = RepeatedContactPredictor(exp)
    mu_c = np.full(len(exp), 0.6)
    from torcreep.sim.twindisc import clean_adhesion

    general = _per_call(lambda: clean_adhesion(pred.cx, pred.Q, pred.a, pred.b, pred.v, mu_c,
                                               pred.polach, 210e9, 0.3), 5)
    fast = _per_call(lambda: pred.clean_curve.adhesion(mu_c, pred.polach))
    n_cycles = itertools.count(100)  # a new clean friction each call: the mass from the cache
    cached = _per_call(lambda: pred.predict({"drift": 0.05, "drift_cycles": next(n_cycles)}))
    fresh = _per_call(lambda: (pred._mass_cache.clear(), pred._clean_cache.clear(),
                               pred._true_cache.clear(),
                               pred.predict({"mass_scale": 1.3})), 10)
    print()
    print(f"{'one prediction of the log':<44}{'ms':>9}")
    print(f"{'clean curve, general force (per-row Kalker)':<44}{general:>9.2f}")
    print(f"{'clean curve, per-row constants once':<44}{fast:>9.2f}")
    print(f"{'predict, contact mass from the cache':<44}{cached:>9.2f}")
    print(f"{'predict, nothing cached':<44}{fresh:>9.2f}")
    cpu = results["diagnose, one process"][1]
    print()
    print(f"cause: {d.cause}; verdict {d.adequacy['verdict']}; held-out RMSE "
          f"{d.baseline_heldout_rmse:.5f} -> {d.extended_heldout_rmse:.5f}; one process "
          f"{cpu:.2f} s CPU: {'within' if cpu <= GOAL_CPU else 'OVER'} the {GOAL_CPU:g} s goal "
          f"(issue 20 point 5); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
