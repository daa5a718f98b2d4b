"""Cost of one communication step of the 4-wheel TorCreep FMU beside an empty PythonFMU
slave with the same variables (bench/torcreep_empty_slave.py), both under fmpy.

    python bench/bench_fmu.py [--steps 20000]

One step as a host does it: fmi2SetReal of all 24 inputs, fmi2DoStep,
fmi2GetReal of all outputs. The vehicle runs at 20 m/s over the track.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=20000)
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


if __name__ == "__main__":
    main()
