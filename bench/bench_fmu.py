"""Cost of one communication step of the 4-wheel TorCreep FMU beside empty PythonFMU
slaves with the same variables, under fmpy and in a C host (issue 9's speed goals),
and with lanes (issue 10's goal: a cycle with lanes <= 1.3x without).

    python bench/bench_fmu.py [--steps 1400] [--runs 7] [--no-c] [--instructions]

One step as a host does it: fmi2SetReal of all 36 inputs, fmi2DoStep, fmi2GetReal
of all 60 Real outputs (forces, friction, masses, the creep stiffness, Tgamma, FI_surf, the ledger).
The vehicle runs at 20 m/s over the default 300 m track, communication step 10 ms;
the default 1400 steps keep all four wheels on the track throughout (the front
wheel from -1 m to 279 m), so every step computes product-film friction and the
steps where a wheel enters a track point run its interaction.

``TorCreep/lanes`` is the same FMU with 36 lanes of 2 mm (``lane_count = 36``, the
field simulator's default lanes) and edge transfer (``edge_share = 0.04``, the
curve_reach study's), each wheel's ``y`` swaying +-10 mm over 30 m of track so that
the patch moves across the lanes; ``TorCreep`` gets the same ``y`` (it does not act
without lanes). The ratio lanes / no lanes is of CPU times.

Baselines, both with doStep doing nothing:

* ``empty``: bench/torcreep_empty_slave.py, PythonFMU's own get/set (issue 9's
  baseline: goal TorCreep <= 1.3x this under fmpy);
* ``empty/direct``: bench/torcreep_empty_direct_slave.py, TorCreep's direct
  get/set (torcreep/fmu/access.py): the interface alone, the floor of a cycle.

The machine this runs on may be shared: every figure is the minimum over
``--runs`` runs, the slaves alternating within each round, and is given both as
the calling thread's CPU time (what the cycle itself costs: the FMU's Python
runs on the caller's thread) and as wall time (which on a loaded machine also
holds the time other processes ran). The ratios are of CPU times.

The C section compiles the test suite's C host (tests/c_host/torcreep_host.c, its
``bench`` mode) with the system compiler and runs it with libpython preloaded,
with one Python thread state kept per host thread (the default,
torcreep/_threadstate.py; goal: TorCreep cycle <= 30 us), beside the FMU-free
floor of the same loop in C.

``--instructions`` adds what a loaded machine cannot blur: the instructions one fmpy
cycle executes, counted by valgrind's callgrind (the process's count with ``--steps``
cycles minus its count with 200, per cycle; both prepare the same ``--steps`` rows of
inputs, hash seed 0, one OpenBLAS thread: spinning workers would be counted too). Other
processes do not change it (a few hundred instructions from run to run), so it compares
two versions of the FMU, e.g. before and after a change, to about 0.1 %. It is no
substitute for the time ratio of the goal: the empty slave's cycle executes about as
many instructions as TorCreep's in far less time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "fmu_src"))
# build_fmu (and so torcreep) is imported in main(), after the --_cycle child has returned:
# that child runs the FMU's own torcreep, from its resources, not this tree's


def build_empty(dest: Path, script: str = "torcreep_empty_slave.py") -> Path:
    from pythonfmu import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    return Path(FmuBuilder.build_FMU(ROOT / "bench" / script, dest=dest,
                                     project_files=[ROOT / "fmu_src" / "torcreep",
                                                    ROOT / "bench" / "_empty_slave.py"],
                                     canGetAndSetFMUstate=True, canSerializeFMUstate=True))


#: the lane run's parameters (Integer and Real)
LANE_PARAMS = {"lane_count": 36, "edge_share": 0.04}


def measure(fmu_path: Path, steps: int, dt: float, params: dict | None = None,
            cycles: int | None = None) -> dict:
    """Per-cycle figures of ``steps`` host cycles [us] (the first ``cycles`` only, if given,
    of the ``steps`` rows of inputs prepared: what --instructions counts)."""
    md = read_model_description(str(fmu_path))
    d = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    by_name = {v.name: v for v in md.modelVariables}
    for name, value in (params or {}).items():
        v = by_name[name]
        if v.type == "Integer":
            fmu.setInteger([v.valueReference], [int(value)])
        else:
            fmu.setReal([v.valueReference], [float(value)])
    fmu.exitInitializationMode()
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    in_vr = [v.valueReference for v in inputs]
    out_vr = [v.valueReference for v in md.modelVariables
              if v.causality == "output" and v.type == "Real"]
    base = np.array([float(v.start) for v in inputs])
    x_idx = [i for i, v in enumerate(inputs) if v.name.endswith(".x")]
    cx_idx = [i for i, v in enumerate(inputs) if v.name.endswith(".cx")]
    y_idx = [i for i, v in enumerate(inputs) if v.name.endswith(".y")]
    values = base.copy()
    values[cx_idx] = 0.03
    rows = []
    for k in range(steps):  # the inputs prepared outside the timed loop
        values[x_idx] = base[x_idx] + 20.0 * k * dt
        values[y_idx] = 0.01 * np.sin(2 * np.pi * values[x_idx] / 30.0)  # +-10 mm sway
        rows.append(values.tolist())
    rows = rows[:cycles]
    steps = len(rows)
    set_real, do_step, get_real = fmu.setReal, fmu.doStep, fmu.getReal
    t = 0.0
    t_do = 0.0
    clock = time.thread_time
    c_start, w_start = clock(), time.perf_counter()
    for row in rows:
        set_real(in_vr, row)
        t0 = clock()
        do_step(currentCommunicationPoint=t, communicationStepSize=dt)
        t_do += clock() - t0
        get_real(out_vr)
        t += dt
    cpu, wall = clock() - c_start, time.perf_counter() - w_start
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(d, ignore_errors=True)
    return {"cycle_cpu": cpu / steps * 1e6, "cycle_wall": wall / steps * 1e6,
            "dostep_cpu": t_do / steps * 1e6}


def min_of_runs(measure_one, names, runs):
    """Each name measured ``runs`` times, alternating; the minimum of every figure."""
    best = {name: {} for name in names}
    for _ in range(runs):
        for name in names:
            for key, value in measure_one(name).items():
                best[name][key] = min(value, best[name].get(key, float("inf")))
    return best


def compile_c_host(dest: Path) -> Path | None:
    """tests/c_host/torcreep_host.c built with the system compiler, or None (reason printed)."""
    import fmpy

    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    include = Path(fmpy.__file__).parent / "c-code"
    if not cc:
        print("C host: skipped, no C compiler (cc) on PATH")
        return None
    exe = dest / "torcreep_host"
    r = subprocess.run([cc, "-std=c11", "-O2", "-ffp-contract=off", f"-I{include}", "-o", str(exe),
                        str(ROOT / "tests" / "c_host" / "torcreep_host.c"), "-ldl", "-lpthread",
                        "-lm"], capture_output=True, text=True)
    if r.returncode != 0:
        print(f"C host: skipped, compilation failed: {r.stderr.strip()[-500:]}")
        return None
    return exe


def c_host_env(keep: bool) -> dict | None:
    lib = os.environ.get("TORCREEP_LIBPYTHON") or os.path.join(
        sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("INSTSONAME") or "")
    if not os.path.isfile(lib):
        return None
    site = [p for p in sys.path if p.endswith("site-packages")]
    return dict(os.environ, LD_PRELOAD=lib, PYTHONPATH=os.pathsep.join(site),
                TORCREEP_KEEP_THREAD_STATE="1" if keep else "0")


def measure_c(exe: Path, fmu_dir: Path, steps: int, dt: float, keep: bool) -> dict:
    r = subprocess.run([str(exe), "bench", str(fmu_dir), str(steps), repr(dt)],
                       env=c_host_env(keep), capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"C host exit status {r.returncode}: {r.stderr.strip()[-800:]}")
    return {k: float(v) for k, v in (line.split() for line in r.stdout.splitlines())}


def c_section(tmp: Path, fmus: dict, steps: int, runs: int) -> None:
    exe = compile_c_host(tmp)
    if exe is None:
        return
    if c_host_env(True) is None:
        print("C host: skipped, this Python has no shared libpython to preload")
        return
    dirs = {}
    for name, fmu in fmus.items():
        dirs[name] = tmp / f"{name.replace('/', '_')}_unzipped"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dirs[name])
    best = min_of_runs(lambda name: measure_c(exe, dirs[name], steps, DT, True), list(fmus), runs)
    print()
    print(f"C host (tests/c_host/torcreep_host.c), 4 wheels, {steps} steps of {DT * 1e3:g} ms, "
          f"thread state kept, min of {runs} alternating runs, per cycle [us]")
    print(f"{'slave':<14}{'set':>8}{'doStep':>9}{'get':>8}{'cycle (wall)':>14}{'cycle (CPU)':>13}")
    for name in fmus:
        m = best[name]
        print(f"{name:<14}{m['set']:>8.1f}{m['step']:>9.1f}{m['get']:>8.1f}{m['cycle']:>14.1f}"
              f"{m['cycle_cpu']:>13.1f}")
    m = best["TorCreep"]
    print(f"C floor, the same loop without an FMU: {m['floor_empty']:.3f} us (inputs copied, "
          f"outputs read), {m['floor_polach']:.3f} us (a Polach creep force per wheel in C)")
    print(f"issue 9 goal: TorCreep cycle <= 30 us in a C host: {m['cycle_cpu']:.1f} us CPU, "
          f"{m['cycle']:.1f} us wall")


DT = 0.01  # communication step [s]
#: steps of the short run whose count is subtracted (--instructions)
_BASE_STEPS = 200


def instructions_per_cycle(fmu_path: Path, steps: int) -> float | None:
    """Instructions of one fmpy cycle of ``fmu_path`` under callgrind, None without valgrind."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        return None
    counts = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (_BASE_STEPS, steps):
            r = subprocess.run([valgrind, "--tool=callgrind", f"--callgrind-out-file={tmp}/cg",
                                sys.executable, __file__, "--_cycle", str(fmu_path),
                                str(steps), str(n)],
                               env=dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1",
                                        OMP_NUM_THREADS="1"), capture_output=True,
                               text=True, timeout=1800)
            refs = [line for line in r.stderr.splitlines() if "refs:" in line]
            if r.returncode != 0 or not refs:
                raise RuntimeError(f"callgrind run failed: {r.stderr.strip()[-800:]}")
            counts.append(int(refs[-1].split("refs:")[1].replace(",", "")))
    return (counts[1] - counts[0]) / (steps - _BASE_STEPS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1400,
                    help="steps per run (beyond 1500 the wheels leave the 300 m track)")
    ap.add_argument("--runs", type=int, default=7, help="alternating runs; the minimum is shown")
    ap.add_argument("--no-c", action="store_true", help="skip the C host section")
    ap.add_argument("--instructions", action="store_true",
                    help="also count the instructions of one fmpy cycle with valgrind's callgrind")
    ap.add_argument("--_cycle", nargs=3, metavar=("FMU", "STEPS", "CYCLES"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._cycle:  # the child that --instructions runs under callgrind
        measure(Path(args._cycle[0]), int(args._cycle[1]), DT, cycles=int(args._cycle[2]))
        return
    import build_fmu
    print("load average (1, 5, 15 min) at the start: " +
          ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {"TorCreep": build_fmu.build(4, Path(tmp) / "TorCreep.fmu"),
                "empty": build_empty(Path(tmp) / "empty"),
                "empty/direct": build_empty(Path(tmp) / "direct",
                                            "torcreep_empty_direct_slave.py")}
        runs = {name: (path, None) for name, path in fmus.items()}
        runs["TorCreep/lanes"] = (fmus["TorCreep"], LANE_PARAMS)
        best = min_of_runs(lambda name: measure(runs[name][0], args.steps, DT, runs[name][1]),
                           list(runs), args.runs)
        print(f"fmpy, 4 wheels, {args.steps} steps of {DT * 1e3:g} ms, min of {args.runs} "
              f"alternating runs, per cycle [us]")
        print(f"{'slave':<16}{'doStep (CPU)':>13}{'cycle (wall)':>14}{'cycle (CPU)':>13}"
              f"{'TorCreep / this':>17}")
        full = best["TorCreep"]
        for name in runs:
            m = best[name]
            print(f"{name:<16}{m['dostep_cpu']:>13.1f}{m['cycle_wall']:>14.1f}"
                  f"{m['cycle_cpu']:>13.1f}{full['cycle_cpu'] / m['cycle_cpu']:>17.2f}")
        print(f"issue 9 goal: TorCreep cycle <= 1.3x empty under fmpy: "
              f"{full['cycle_cpu'] / best['empty']['cycle_cpu']:.2f}x")
        lanes = best["TorCreep/lanes"]
        print(f"issue 10 goal: cycle with lanes ({LANE_PARAMS}) <= 1.3x without under fmpy: "
              f"{lanes['cycle_cpu'] / full['cycle_cpu']:.2f}x (doStep "
              f"{lanes['dostep_cpu'] / full['dostep_cpu']:.2f}x)")
        print("load average (1, 5, 15 min) at the end: " +
              ", ".join(f"{x:.2f}" for x in os.getloadavg()))
        if not args.no_c:
            c_section(Path(tmp), fmus, args.steps, args.runs)
        if args.instructions:
            instructions_section(fmus, args.steps)


def instructions_section(fmus: dict, steps: int) -> None:
    print()
    counts = {name: instructions_per_cycle(fmus[name], steps) for name in ("TorCreep", "empty")}
    if counts["TorCreep"] is None:
        print("instructions: skipped, no valgrind on PATH")
        return
    print(f"fmpy cycle, instructions per step (callgrind, {steps} - {_BASE_STEPS} steps): "
          + ", ".join(f"{name} {n:,.0f}" for name, n in counts.items()))


if __name__ == "__main__":
    main()
