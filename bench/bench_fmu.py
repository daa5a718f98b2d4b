"""Cost of one communication step of the 4-wheel TorCreep FMU beside an empty PythonFMU
slave with the same variables (bench/torcreep_empty_slave.py), under fmpy and in a C host.

    python bench/bench_fmu.py [--steps 20000] [--no-c]

One step as a host does it: fmi2SetReal of all 24 inputs, fmi2DoStep,
fmi2GetReal of all outputs. The vehicle runs at 20 m/s over the track.

The C section compiles the test suite's C host (tests/c_host/torcreep_host.c, its
``bench`` mode) with the system compiler and runs it with libpython preloaded:
each slave with one Python thread state kept per host thread (the default,
torcreep/_threadstate.py) and with PythonFMU's thread state per call
(TORCREEP_KEEP_THREAD_STATE=0), beside the FMU-free floor of the same loop in C.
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

import build_fmu  # noqa: E402


def build_empty(dest: Path) -> Path:
    from pythonfmu import FmuBuilder

    return Path(FmuBuilder.build_FMU(ROOT / "bench" / "torcreep_empty_slave.py", dest=dest,
                                     project_files=[ROOT / "fmu_src" / "torcreep"],
                                     canGetAndSetFMUstate=True, canSerializeFMUstate=True))


def measure(fmu_path: Path, steps: int, dt: float) -> dict:
    md = read_model_description(str(fmu_path))
    d = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    in_vr = [v.valueReference for v in inputs]
    out_vr = [v.valueReference for v in md.modelVariables
              if v.causality == "output" and v.type == "Real"]
    base = np.array([float(v.start) for v in inputs])
    x_idx = [i for i, v in enumerate(inputs) if v.name.endswith(".x")]
    cx_idx = [i for i, v in enumerate(inputs) if v.name.endswith(".cx")]
    values = base.copy()
    values[cx_idx] = 0.03
    t = 0.0
    t_do = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        values[x_idx] = base[x_idx] + 20.0 * t
        fmu.setReal(in_vr, list(values))
        t0 = time.perf_counter()
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        t_do += time.perf_counter() - t0
        fmu.getReal(out_vr)
        t += dt
    total = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(d, ignore_errors=True)
    assert vr  # keep the mapping used
    return {"cycle_us": total / steps * 1e6, "dostep_us": t_do / steps * 1e6}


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


def c_section(tmp: Path, fmus: dict, steps: int) -> None:
    exe = compile_c_host(tmp)
    if exe is None:
        return
    if c_host_env(True) is None:
        print("C host: skipped, this Python has no shared libpython to preload")
        return
    dirs = {}
    for name, fmu in fmus.items():
        dirs[name] = tmp / f"{name}_unzipped"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dirs[name])
    print()
    print(f"C host (tests/c_host/torcreep_host.c), 4 wheels, {steps} steps, per call [us] "
          "(goal of issue 9: cycle <= 30 us)")
    print(f"{'step':>8} {'slave':<10}{'thread state':<14}{'set':>8}{'doStep':>9}{'get':>8}"
          f"{'cycle':>9}")
    floor = []
    for dt in (0.001, 0.01):
        for name in fmus:
            for keep in (True, False):
                m = measure_c(exe, dirs[name], steps, dt, keep)
                floor.append((m["floor_empty"], m["floor_polach"]))
                print(f"{dt * 1e3:>6g} ms {name:<10}{'kept' if keep else 'per call':<14}"
                      f"{m['set']:>8.1f}{m['step']:>9.1f}{m['get']:>8.1f}{m['cycle']:>9.1f}")
    empty_loop = min(f[0] for f in floor)
    polach = min(f[1] for f in floor)
    print(f"C floor, the same loop without an FMU: {empty_loop:.3f} us (inputs copied, outputs "
          f"read), {polach:.3f} us (a Polach creep force per wheel in C)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--no-c", action="store_true", help="skip the C host section")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        full = build_fmu.build(4, Path(tmp) / "TorCreep.fmu")
        empty = build_empty(Path(tmp) / "TorCreepEmpty.fmu")
        print(f"TorCreep FMU (4 wheels) vs empty PythonFMU slave with the same variables, "
              f"{args.steps} steps, fmpy")
        print(f"{'step':>8} {'slave':<10}{'doStep [us]':>12}{'set+doStep+get [us]':>22}")
        for dt in (0.001, 0.01):
            e = measure(empty, args.steps, dt)
            f = measure(full, args.steps, dt)
            print(f"{dt * 1e3:>6g} ms {'empty':<10}{e['dostep_us']:>12.1f}{e['cycle_us']:>22.1f}")
            print(f"{dt * 1e3:>6g} ms {'TorCreep':<10}{f['dostep_us']:>12.1f}{f['cycle_us']:>22.1f}")
            print(f"{'':>9}{'ratio':<10}{f['dostep_us'] / e['dostep_us']:>12.2f}"
                  f"{f['cycle_us'] / e['cycle_us']:>22.2f}")
        if not args.no_c:
            c_section(Path(tmp), {"empty": empty, "TorCreep": full}, args.steps)


if __name__ == "__main__":
    main()
