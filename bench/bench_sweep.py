"""Study throughput on Dask: scenarios per second against one by one in one process.

    python bench/bench_sweep.py [--scenarios 1000] [--workers 2] [--passes 100] [--length 300]

A study of 1000 field scenarios (5 products x 20 doses x 10 intervals; 100 passes over
300 m each, 104 track points), run three ways in one go:

- one by one in this process (torcreep.studies.sweep.serial_run, the same work per
  scenario: build the scenario from its dictionary, simulate, compute the metrics);
- on a LocalCluster (one worker process per core) with the default batching (about 8
  tasks per worker), writing one Parquet file per scenario;
- the same with one scenario per Dask task (--batch 1).

The Dask overhead per scenario is (workers x wall time - serial time) / scenarios: the
core time a scenario costs beyond its own computation (task traffic, serialisation,
writing its Parquet file). Cluster start-up (and loading the compiled kernel in each
worker) is timed separately; it is paid once per study.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import torcreep
from torcreep.studies.sweep import DaskSession, expand, run_sweep, serial_run

PRODUCTS = ["FM-A", "FM-B", "TOR-oil", "TOR-grease", "TOR-hybrid"]


def study(n: int, passes: int = 100, length: float = 300.0):
    doses = [f"{0.05 + 0.05 * i:.2f} g" for i in range(20)]
    every = list(range(1, 11))
    n_prod = max(1, min(len(PRODUCTS), n // (len(doses) * len(every))))
    doc = {"study": {"name": "bench"},
           "base": {"track": {"length": length}, "traffic": {"passes": passes}},
           "metrics": {"zones": [[50, 250]]},
           "grid": {"product": PRODUCTS[:n_prod], "dose": doses, "every": every}}
    st = expand(doc)
    st.specs = st.specs[:n]
    return st


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--passes", type=int, default=100)
    ap.add_argument("--length", type=float, default=300.0)
    args = ap.parse_args()
    warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
    t = time.perf_counter()
    st = study(args.scenarios, args.passes, args.length)
    t_expand = time.perf_counter() - t
    N = len(st)
    assert len({s.hash for s in st.specs}) == N and all(s.payload for s in st.specs)
    serial_run(expand({"base": {"track": {"length": 10.0}, "traffic": {"passes": 2}}}))  # warm
    t = time.perf_counter()
    ref = serial_run(st)
    t_serial = time.perf_counter() - t
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    rows = []
    try:
        with DaskSession(workers=args.workers) as session:
            t = time.perf_counter()
            run_sweep(expand({"base": {"track": {"length": 10.0}, "traffic": {"passes": 2}}}),
                      tmp / "warm", session=session, batch=1, progress=False)
            client = session.client()
            client.run(lambda: serial_run(expand({"base": {"track": {"length": 10.0},
                                                           "traffic": {"passes": 2}}})))
            t_start = time.perf_counter() - t
            n_workers = len(client.nthreads())
            for label, batch in (("Dask, batched (default)", None), ("Dask, 1 scenario/task", 1)):
                out = tmp / f"run-{batch}"
                t = time.perf_counter()
                rep = run_sweep(st, out, session=session, batch=batch, progress=False)
                wall = time.perf_counter() - t
                assert rep.computed == N and rep.errors == 0 and rep.failed == 0, rep.line()
                import pyarrow.parquet as pq

                got = {r["hash"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
                assert all(got[h]["mu_mean"] == ref[h]["mu_mean"] for h in ref)  # same numbers
                busy = sum(r["elapsed_s"] for r in got.values())  # scenario time on the workers
                rows.append((label, wall, busy))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"Study of {N} scenarios ({args.passes} passes x {args.length:g} m, "
          f"{st.specs[0].work} interactions each); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"  expanding the study (client): {t_expand:.2f} s; cluster start + warm-up "
          f"({n_workers} workers): {t_start:.2f} s")
    print(f"{'mode':<28}{'wall [s]':>10}{'scenarios/s':>13}{'x serial':>10}"
          f"{'overhead [ms/scenario]':>24}{'of it, outside scenarios':>26}")
    print(f"{'one by one, one process':<28}{t_serial:>10.2f}{N / t_serial:>13.0f}{1.0:>10.2f}"
          f"{'-':>24}{'-':>26}")
    for label, wall, busy in rows:
        over = (n_workers * wall - t_serial) / N * 1e3
        outside = (n_workers * wall - busy) / N * 1e3
        print(f"{label:<28}{wall:>10.2f}{N / wall:>13.0f}{t_serial / wall:>10.2f}{over:>24.2f}"
              f"{outside:>26.2f}")
    print("overhead = (workers x wall - serial) / scenarios; outside scenarios = (workers x wall -"
          " time the workers spent in run_scenario) / scenarios: Dask's task traffic, writing the"
          " Parquet files, idle workers")


if __name__ == "__main__":
    main()
