"""The whole ``torcreep field`` command with many kept passes: 1000 passes x 500 points, keep all.

    python bench/bench_field_cli.py [--passes 1000] [--points 500] [--repeat 3]

Prints the wall time of the command in a fresh process (imports included) and, in
one process, the time of each phase: reading the study, the simulation, the
profiles and summary (CSV), and the two figures. Goal (issue 15): at most 3 s for
the whole command (it took 21 s: the 1000-entry legend 16.6 s, profiles.csv 4.9 s).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=1000)
    ap.add_argument("--points", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    length = (a.points - 0.5) * 2 * math.pi * 0.46  # 500 points one wheel circumference apart
    argv = ["field", "--passes", str(a.passes), "--length", f"{length:.6f}", "--keep", "all"]
    tmp = Path(tempfile.mkdtemp(prefix="bench-field-cli-"))
    walls, cpus = [], []
    for i in range(a.repeat):
        t0, c0 = time.perf_counter(), os.times()
        subprocess.run([sys.executable, "-m", "torcreep", *argv, "--out", str(tmp / f"run{i}")],
                       check=True, stdout=subprocess.DEVNULL)
        c1 = os.times()
        walls.append(time.perf_counter() - t0)
        cpus.append((c1.children_user - c0.children_user) + (c1.children_system - c0.children_system))

    from torcreep.studies.run import profile_table, run_study, summary_table, write_table
    from torcreep.studies.scenario import study_from_dict
    from torcreep.viz.figures import plot_passes, plot_track

    phases = {}
    t = time.perf_counter()
    study = study_from_dict({"traffic": {"passes": a.passes}, "track": {"length": length},
                             "output": {"keep": "all"}}, where="")
    phases["read the study"] = time.perf_counter() - t
    run_study(study)  # compile / load the engine's cache
    t = time.perf_counter()
    result, _ = run_study(study)
    phases["simulation (warm)"] = time.perf_counter() - t
    t = time.perf_counter()
    write_table(tmp / "profiles.csv", profile_table(result), {"x_m": "%.6g"})
    write_table(tmp / "summary.csv", summary_table(result))
    phases["profiles.csv + summary.csv"] = time.perf_counter() - t
    t = time.perf_counter()
    plot_passes(result, tmp / "passes.png", mu_clean=0.58, caption="caption")
    phases["passes.png (colour scale)"] = time.perf_counter() - t
    t = time.perf_counter()
    plot_track(result, tmp / "track.png", mu_clean=0.58, caption="caption")
    phases["track.png"] = time.perf_counter() - t

    rows = len(result.kept_passes) * len(result.x)
    print(f"torcreep field, {a.passes} passes x {len(result.x)} points, all kept ({rows} profile rows)")
    print(f"{'whole command (fresh process)':34s} wall median {statistics.median(walls):6.2f} s, "
          f"CPU median {statistics.median(cpus):6.2f} s  (of {a.repeat}; goal 3 s)")
    for name, sec in phases.items():
        print(f"  {name:32s} {sec:6.2f} s")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
