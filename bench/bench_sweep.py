"""A study on Dask against a plain loop over the library, measured side by side in one run.

    python bench/bench_sweep.py [--scenarios 1000|5000|20000] [--workers 2] [--passes 100]
                                [--length 300] [--profile]

A study of N field scenarios (5 products x 20 doses x 10 intervals, repeated over
mu_clean values beyond 1000; 100 passes over 300 m each, 104 track points), run two ways:

- a plain Python loop over the library, what a user would write instead of a study:
  FieldScenario + simulate_field + the mean friction over a zone, scenario after
  scenario in this process;
- ``torcreep sweep``'s path (run_sweep) on a fresh LocalCluster of ``--workers`` workers,
  threads of this process or worker processes as ``torcreep sweep`` chooses
  (``--threads``, ``--processes`` force one), cluster start included (warming numba's
  cache in this process, worker processes loading the kernels), writing the Parquet
  dataset and results.parquet, with every metric of a row (friction, reach, ledger,
  T-gamma, FI_surf).

Printed: both wall times, their ratio (plain / sweep: above 1, the sweep is faster) and
the overhead per scenario, (workers x sweep wall - plain loop) / scenarios: the core
time a scenario costs in the sweep beyond what the plain loop spends on it. With
``--profile``: the CPU time per scenario of a worker's task (run_batch: building,
simulating, metrics, the task's Parquet file) against the compiled kernels' alone (the
scenario lanes the task runs), and against the field engine's kernel a scenario on its
own runs (simulate_field's wavefront).

Timings on a shared machine are noisy: the load average is printed with them.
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
from torcreep.studies.sweep import DaskSession, expand, run_sweep, warm

PRODUCTS = ["FM-A", "FM-B", "TOR-oil", "TOR-grease", "TOR-hybrid"]


def study(n: int, passes: int = 100, length: float = 300.0):
    """N distinct scenarios: products x doses x intervals (x mu_clean beyond 1000)."""
    doses = [f"{0.05 + 0.05 * i:.2f} g" for i in range(20)]
    every = list(range(1, 11))
    per = len(PRODUCTS) * len(doses) * len(every)
    n_prod = max(1, min(len(PRODUCTS), -(-n // (len(doses) * len(every)))))
    grid = {"product": PRODUCTS[:n_prod], "dose": doses, "every": every}
    if n > per:
        grid["model.mu_clean"] = [round(0.58 - 0.002 * k, 4) for k in range(-(-n // per))]
    doc = {"study": {"name": "bench"},
           "base": {"track": {"length": length}, "traffic": {"passes": passes}},
           "metrics": {"zones": [[50, 250]]}, "grid": grid}
    st = expand(doc)
    st.specs = st.specs[:n]
    return st


def plain_loop(st) -> dict:
    """The loop a user would write: FieldScenario + simulate_field + a zone mean, each."""
    import numpy as np

    from torcreep.physics.polach import PolachParameters
    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import Applicator, FieldScenario, Traffic, simulate_field

    out = {}
    for s in st.specs:
        d = s.payload["scenario"]
        tr, app = d["traffic"], d["application"]
        sc = FieldScenario(product=get_product(d["product"]["name"]),
                           applicator=Applicator(dose=app["dose"], every=app["every"]),
                           traffic=Traffic(n_passes=tr["passes"], Q=tr["load"], v=tr["speed"],
                                           cx=tr["creepage"]),
                           track_length=d["track"]["length"],
                           polach=PolachParameters(mu0=d["model"]["mu_clean"]))
        r = simulate_field(sc, keep=list(range(1, tr["passes"] + 1)), summaries=False)
        zone = (r.x >= 50) & (r.x <= 250)
        out[s.hash] = float(np.mean(r.mu[:, zone]))
    return out


def _timed(module, name: str, spent: list):
    """Replace ``module.name`` by a wrapper adding its CPU time to ``spent[0]``; the original."""
    kernel = getattr(module, name)

    def timed(*a, **k):
        t = time.process_time()
        try:
            return kernel(*a, **k)
        finally:
            spent[0] += time.process_time() - t

    setattr(module, name, timed)
    return kernel


def field_kernel(st, n: int = 200) -> float:
    """CPU per scenario of the field engine's compiled kernel alone (what simulate_field
    runs: the wavefront over one scenario's passes), on the study's first ``n`` scenarios."""
    from torcreep.sim import _wavefront, field

    spent = [0.0]
    kernel = _timed(_wavefront, "wavefront_loop", spent)
    try:
        specs = st.specs[:n]
        plain_loop(type(st)(st.name, st.description, specs, st.settings))
    finally:
        _wavefront.wavefront_loop = kernel
    assert field.simulate_field  # the loop above ran through it
    return spent[0] / len(specs)


def profile(st, n_threads: int) -> str:
    """CPU per scenario of the workers' tasks (in this process, one after the other)
    against the compiled kernels': the scenario lanes the tasks run, and the field
    engine's wavefront a scenario on its own runs."""
    from torcreep.sim import _wavefront
    from torcreep.studies import _scenario_lanes, sweep

    spent, wave = [0.0], [0.0]
    out = Path(tempfile.mkdtemp(prefix="bench_sweep-profile-"))
    (out / "token").write_text("")
    lanes = _timed(_scenario_lanes, "run_lanes", spent)
    kernel = _timed(_wavefront, "wavefront_loop", wave)
    try:
        groups = sweep._batches(st.specs, n_threads, None)
        t = time.process_time()
        for k, g in enumerate(groups):
            sweep.run_batch(g, False, "auto", str(out), "token", f"p{k}")
        cpu = time.process_time() - t
    finally:
        _scenario_lanes.run_lanes = lanes
        _wavefront.wavefront_loop = kernel
        shutil.rmtree(out, ignore_errors=True)
    N = len(st)
    k = spent[0] + wave[0]
    alone = field_kernel(st)
    return (f"CPU per scenario in a worker's task: {cpu / N * 1e3:.3f} ms, of it the compiled kernels "
            f"{k / N * 1e3:.3f} ms (scenario lanes {spent[0] / N * 1e3:.3f}, wavefront "
            f"{wave[0] / N * 1e3:.3f}): {cpu / k:.2f} x those kernels ({len(groups)} tasks); the "
            f"field engine's kernel alone (simulate_field's wavefront, one scenario a call): "
            f"{alone * 1e3:.3f} ms a scenario, the task {cpu / N / alone:.2f} x it")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=int, default=1000, help="1000, 5000, 20000, ...")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--passes", type=int, default=100)
    ap.add_argument("--length", type=float, default=300.0)
    ap.add_argument("--profile", action="store_true", help="also CPU per scenario vs the kernel")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--processes", dest="processes", action="store_true", default=None,
                      help="a LocalCluster of worker processes")
    mode.add_argument("--threads", dest="processes", action="store_false",
                      help="a LocalCluster of worker threads in this process")
    args = ap.parse_args()
    warnings.simplefilter("ignore", torcreep.CalibrationRangeWarning)
    t = time.perf_counter()
    st = study(args.scenarios, args.passes, args.length)
    t_expand = time.perf_counter() - t
    N = len(st)
    assert len({s.hash for s in st.specs}) == N and all(s.payload for s in st.specs)
    warm()  # the plain loop's compile is not timed either
    load0 = os.getloadavg()[0]
    t, c = time.perf_counter(), time.process_time()
    ref = plain_loop(st)
    t_plain, c_plain = time.perf_counter() - t, time.process_time() - c
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    try:
        t = time.perf_counter()
        with DaskSession(workers=args.workers, processes=args.processes) as session:
            client = session.client(args.workers, specs=st.specs)  # as run_sweep chooses
            t_start = time.perf_counter() - t
            # worker processes' CPU, or none apart from this process's (threads)
            own = set(client.run(os.getpid).values()) == {os.getpid()}
            cpu0 = 0.0 if own else sum(client.run(time.process_time).values()), time.process_time()
            rep = run_sweep(st, tmp / "out", session=session, progress=False)
            t_sweep = time.perf_counter() - t  # cluster start included
            cpu1 = 0.0 if own else sum(client.run(time.process_time).values()), time.process_time()
            n_workers = sum(client.nthreads().values())
            where = session.where
        assert rep.computed == N and rep.errors == 0 and rep.failed == 0, rep.line()
        import pyarrow.parquet as pq

        got = {r["hash"]: r for r in pq.read_table(tmp / "out" / "results.parquet").to_pylist()}
        worst = max(abs(got[h]["mu_mean"] - ref[h]) for h in ref)
        assert worst < 1e-12, worst  # the same numbers (a zone mean summed in another order)
        n_files = len(list((tmp / "out" / "results").glob("*.parquet")))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()[0]
    print(f"Study of {N} scenarios ({args.passes} passes x {args.length:g} m, "
          f"{st.specs[0].work} interactions each); load average {load0:.1f} before, "
          f"{load1:.1f} after, on {os.cpu_count()} cores")
    print(f"  expanding the study: {t_expand:.2f} s ({t_expand / N * 1e3:.2f} ms/scenario); "
          f"cluster ready ({where}, kernels loaded): {t_start:.2f} s; {n_files} Parquet files")
    print(f"{'run':<44}{'wall [s]':>10}{'scenarios/s':>13}{'plain / run':>13}")
    print(f"{'plain loop (FieldScenario + simulate_field)':<44}{t_plain:>10.2f}{N / t_plain:>13.0f}"
          f"{1.0:>13.2f}")
    print(f"{'torcreep sweep path, cluster start included':<44}{t_sweep:>10.2f}{N / t_sweep:>13.0f}"
          f"{t_plain / t_sweep:>13.2f}")
    over = (n_workers * t_sweep - t_plain) / N * 1e3
    print(f"overhead per scenario: (workers x sweep wall - plain loop) / scenarios = {over:.2f} ms")
    c_workers, c_client = (cpu1[0] - cpu0[0]) / N, (cpu1[1] - cpu0[1]) / N
    who = "this process (command and worker threads)" if own else \
        f"workers {c_workers * 1e3:.2f} ms + this process"
    print(f"CPU per scenario (less sensitive to load than wall time): plain loop "
          f"{c_plain / N * 1e3:.2f} ms; after the cluster was ready, {who} {c_client * 1e3:.2f} ms "
          f"= {(c_workers + c_client) * 1e3:.2f} ms "
          f"(plain / sweep CPU: {c_plain / N / (c_workers + c_client):.2f})")
    if args.profile:
        print(profile(st, n_workers))


if __name__ == "__main__":
    main()
