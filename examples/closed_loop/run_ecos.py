"""The closed loop as an SSP file, run by ecospy's stand-alone C++ host ``ecos``.

    python examples/closed_loop/run_ecos.py [--out dist/closed_loop] [--step-size 0.01]
                                            [--explicit]

builds both FMUs and ``ClosedLoop.ssp`` (``build_loop.py``) and runs

    LD_PRELOAD=<libpython> PYTHONPATH=<site-packages with numpy> \\
        ecos simulate --path ClosedLoop.ssp --stepSize 0.01 --stopTime 4 \\
                      --parameterSet closed_loop --noParallel

ecos couples the two units by Jacobi iteration at the fixed step (every unit
steps from t_n with the inputs transferred at t_n; t_n+1 = t_n + h), which is
what ``run_fmpy.simulate`` does too. Its own CSV (``ClosedLoop.csv``) prints
six decimals; the wheelset's ``trace_file`` keeps the exchanged values at full
precision (``ClosedLoop_trace.csv``).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from build_loop import PARAMETER_SET, build_fmus, write_ssp

#: exit statuses of a run that completed: 0 only (PythonFMU's exit-order bug is ordered
#: away by torcreep._pythonfmu_exit, docs/fmu.md "C hosts")
COMPLETED = (0,)


def ecos_executable() -> Path:
    """ecospy's ``ecos`` binary (made executable if the wheel lost the bit)."""
    import ecospy

    exe = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not os.access(exe, os.X_OK):
        exe.chmod(0o755)
    return exe


def libpython() -> str:
    """The shared libpython a C/C++ host must preload for PythonFMU units (TORCREEP_LIBPYTHON)."""
    path = os.environ.get("TORCREEP_LIBPYTHON")
    if path:
        return path
    return str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME"))


@dataclass
class EcosRun:
    """One ecos run: exit status, its CSV (six decimals), the wheelset's full-precision trace."""

    returncode: int
    stdout: str
    stderr: str
    csv: dict  # column name (ecos's, e.g. "wheelset::cx[REAL]") -> array
    trace: dict  # time, omega, cx, Fx, dFx_dcx -> array (the inputs at the last point are nan)


def _read_ecos_csv(path: Path) -> dict:
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header = [h.strip() for h in rows[0]]
    columns = {}
    for j, name in enumerate(header):
        if name.endswith("[REAL]") or name in ("time", "iterations"):
            columns[name] = np.array([float(r[j]) for r in rows[1:]])
    return columns


def run_ecos(ssp, step_size, stop_time, cwd, trace_file=None, timeout=600) -> EcosRun:
    """Run ``ssp`` with ``ecos simulate`` in folder ``cwd`` (which receives ecos's CSV).

    ``trace_file`` is the wheelset's ``trace_file`` parameter in the SSP, if
    set there; its rows are read into ``EcosRun.trace``.
    ecos divides the step count by 10 for its progress messages: fewer than 10
    steps end in SIGFPE before the first step.
    """
    cwd = Path(cwd)
    site = [p for p in sys.path if p.endswith("site-packages")]
    env = dict(os.environ, LD_PRELOAD=libpython(), PYTHONPATH=os.pathsep.join(site))
    cmd = [str(ecos_executable()), "simulate", "--path", str(Path(ssp).resolve()),
           "--stepSize", repr(float(step_size)), "--stopTime", repr(float(stop_time)),
           "--parameterSet", PARAMETER_SET, "--noParallel", "-l", "warn"]
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    results = cwd / (Path(ssp).stem + ".csv")
    data = _read_ecos_csv(results) if results.exists() else {}
    trace = {}
    if trace_file is not None and Path(trace_file).exists():
        arr = np.genfromtxt(trace_file, delimiter=",", names=True)
        trace = {n: np.atleast_1d(arr[n]) for n in arr.dtype.names}
    return EcosRun(r.returncode, r.stdout, r.stderr, data, trace)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "dist" / "closed_loop"), help="output folder")
    ap.add_argument("--step-size", type=float, default=0.01, help="communication step [s]")
    ap.add_argument("--stop-time", type=float, default=4.0, help="end of the run [s]")
    ap.add_argument("--explicit", action="store_true", help="explicit coupling (implicit=false)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rail, wheelset = build_fmus(out)
    ssp = out / "ClosedLoop.ssp"
    trace = (out / "ClosedLoop_trace.csv").resolve()
    write_ssp(ssp, rail, wheelset, {"wheelset": {"implicit": not args.explicit,
                                                 "trace_file": str(trace)}}, args.stop_time)
    run = run_ecos(ssp, args.step_size, args.stop_time, out, trace)
    if not run.csv:
        print(f"ecos wrote no results (exit status {run.returncode}):\n{run.stderr[-2000:]}",
              file=sys.stderr)
        return 1
    cx = run.trace["cx"]
    print(f"ecos: exit status {run.returncode}, {len(cx) - 1} steps, cx at end {cx[-1]:.6e}, "
          f"min/max cx {cx.min():.3e} / {cx.max():.3e}; results in {out / 'ClosedLoop.csv'}, "
          f"{trace}")
    return 0 if run.returncode in COMPLETED else 1


if __name__ == "__main__":
    sys.exit(main())
