"""Diagnosis of a 50 000-row twin-disc log (goal: within 60 s on the 2-core target).

    python bench/bench_diagnose.py [--rows 50000]
"""

from __future__ import annotations

import argparse
import time

from torcreep.diagnosis.diagnose import diagnose
from torcreep.diagnosis.synthetic import make_experiment


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", type=int, default=50_000)
    args = ap.parse_args()
    t0 = time.perf_counter()
    exp = make_experiment("twin-disc", {"drift": 0.06, "drift_cycles": 8000.0}, 0.005, seed=2,
                          n=args.rows, covariates=("temperature", "humidity"))
    t1 = time.perf_counter()
    fits = []
    d = diagnose(exp, progress=fits.append)
    t2 = time.perf_counter()
    print(f"twin-disc log, {args.rows} rows, 2 covariates, hidden effect clean_friction_drift")
    print(f"{'step':<28}{'seconds':>10}")
    print(f"{'make the synthetic log':<28}{t1 - t0:>10.2f}")
    print(f"{'diagnose (' + str(len(fits)) + ' fits)':<28}{t2 - t1:>10.2f}")
    print(f"cause: {d.cause}; held-out RMSE {d.baseline_heldout_rmse:.5f} -> "
          f"{d.extended_heldout_rmse:.5f} (goal: diagnosis within 60 s)")


if __name__ == "__main__":
    main()
