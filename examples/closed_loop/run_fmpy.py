"""The closed loop under an fmpy master: TorCreep and Wheelset, Jacobi coupling at a fixed step.

    python examples/closed_loop/run_fmpy.py [--out dist/closed_loop] [--figure FILE]

builds both FMUs (``build_loop.py``), runs the three cases of the figure

* h = 10 ms, linearly implicit coupling with TorCreep's creep stiffness,
* h = 10 ms, explicit coupling (fails: the creepage oscillates and changes sign),
* h = 0.1 ms, explicit coupling: the reference,

writes one CSV per case (time first, then the exchanged signals) and a figure
of cx(t) and Fx(t). The master is :func:`simulate`.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from build_loop import CONNECTIONS, STIFFNESS, build_fmus, has_variable

#: recorded signals: column name -> (component, variable)
SIGNALS = {
    "wheelset.cx": ("wheelset", "cx"),
    "wheelset.omega": ("wheelset", "omega"),
    "wheelset.T": ("wheelset", "T"),
    "wheelset.x": ("wheelset", "x"),
    "rail.wheel[1].Fx": ("rail", "wheel[1].Fx"),
    "rail.wheel[1].mu": ("rail", "wheel[1].mu"),
    "rail.wheel[1].adhesion": ("rail", "wheel[1].adhesion"),
    "wheelset.dFx_dcx": ("wheelset", "dFx_dcx"),
}

#: the three cases of the figure: label -> (step size [s], implicit)
CASES = {
    "implicit_10ms": (0.01, True),
    "explicit_10ms": (0.01, False),
    "explicit_0.1ms": (1e-4, False),
}


@dataclass
class Result:
    """Signals at the communication points (``SIGNALS`` plus ``time``) and how the run ended."""

    signals: dict = field(default_factory=dict)
    status: str = "ok"  # "ok", or the message of the step that failed
    stiffness: str = ""  # where dFx_dcx came from

    def __getitem__(self, name):
        return self.signals[name]


class _Unit:
    """One FMU instance driven through fmpy's FMI 2.0 co-simulation API."""

    def __init__(self, fmu, name):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(fmu))
        self.dir = extract(str(fmu))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate()

    def vr(self, name):
        return self.vars[name].valueReference

    def set(self, values: dict):
        for name, value in values.items():
            typ = self.vars[name].type
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[typ]
            setter([self.vr(name)], [value])

    def get(self, name):
        return self.fmu.getReal([self.vr(name)])[0]

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


def _step(unit, t, h):
    """doStep; a Discard (or worse) raises with the FMU's status."""
    from fmpy.fmi1 import FMICallException

    try:
        unit.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
    except FMICallException as exc:
        raise RuntimeError(f"{unit.fmu.instanceName}.doStep at t = {t:g} s: {exc}") from None


def _stiffness_by_differences(rail, t, h, cx, delta=1e-7):
    """dFx/dcx at the step's input cx, by central differences from TorCreep's FMU state.

    Only for a TorCreep FMU without the ``wheel[1].dFx_dcx`` output: the step
    is taken from the saved state with cx + delta and cx - delta, then the
    state is restored. [N]
    """
    state = rail.fmu.getFMUstate()
    forces = []
    for c in (cx + delta, cx - delta):
        rail.set({"wheel[1].cx": c})
        _step(rail, t, h)
        forces.append(rail.get("wheel[1].Fx"))
        rail.fmu.setFMUstate(state)
    rail.fmu.freeFMUstate(state)
    rail.set({"wheel[1].cx": cx})
    return (forces[0] - forces[1]) / (2 * delta)


def simulate(rail_fmu, wheelset_fmu, step_size, stop_time=4.0, implicit=True,
             wheelset_params=None, rail_params=None, stiffness="auto"):
    """Run the loop with Jacobi coupling at a fixed communication step.

    At every communication point t_n the master reads both units' outputs,
    sets each one's inputs from the other's (``build_loop.CONNECTIONS``, and the
    stiffness) and steps both from t_n to t_n + h; the signals are recorded at
    every t_n (t_n+1 = t_n + h, accumulated as ecos does). During
    initialisation the wheelset is initialised first and its outputs are the
    rail's initial inputs.

    Parameters
    ----------
    rail_fmu, wheelset_fmu : path
        TorCreep (1 wheel) and Wheelset FMUs.
    step_size : float
        Communication step h. [s]
    stop_time : float
        End of the run. [s]
    implicit : bool
        The wheelset's ``implicit`` parameter.
    wheelset_params, rail_params : dict, optional
        Further start values by variable name.
    stiffness : str
        Where the wheelset's dFx_dcx comes from: "output" (TorCreep's
        ``wheel[1].dFx_dcx``), "differences" (central differences through the
        rail's FMU state, :func:`_stiffness_by_differences`), "none", or "auto":
        the output if the FMU has it, else differences when implicit, else none.
        (An explicit wheelset ignores its stiffness input.)

    Returns
    -------
    Result
        The signals at t_0 ... t_N (N = round(stop_time / h)) or up to the
        last completed step, and the status.
    """
    has_output = has_variable(rail_fmu, STIFFNESS[1])
    if stiffness == "auto":
        stiffness = "output" if has_output else "differences" if implicit else "none"
    if stiffness == "output" and not has_output:
        raise ValueError(f"stiffness = 'output' but {rail_fmu} has no output {STIFFNESS[1]}")
    n_steps = round(stop_time / step_size)
    rail, wheelset = _Unit(rail_fmu, "rail"), _Unit(wheelset_fmu, "wheelset")
    units = {"rail": rail, "wheelset": wheelset}
    connections = CONNECTIONS + ((STIFFNESS,) if stiffness == "output" else ())
    rec = {name: [] for name in ("time",) + tuple(SIGNALS)}
    result = Result(stiffness=stiffness)
    try:
        for unit, params in ((wheelset, dict(wheelset_params or {}, implicit=bool(implicit))),
                             (rail, rail_params or {})):
            unit.fmu.setupExperiment(startTime=0.0)
            unit.fmu.enterInitializationMode()
            unit.set(params)
        wheelset.fmu.exitInitializationMode()
        rail.set({vb: wheelset.get(va) for a, va, b, vb in CONNECTIONS if b == "rail"})
        rail.fmu.exitInitializationMode()
        k, t = 0.0, 0.0
        for n in range(n_steps + 1):
            if n > 0:
                t += step_size  # accumulated, as ecos does: both pass the same t_n bit for bit
            values = {(b, vb): units[a].get(va) for a, va, b, vb in connections}
            for (b, vb), value in values.items():
                units[b].set({vb: value})
            if stiffness == "differences" and n > 0:
                wheelset.set({"dFx_dcx": k})  # TorCreep's stiffness at its last step's input
            rec["time"].append(t)
            for name, (unit, var) in SIGNALS.items():
                rec[name].append(units[unit].get(var))
            if n == n_steps:
                break
            if stiffness == "differences":
                k = _stiffness_by_differences(rail, t, step_size, values[("rail", "wheel[1].cx")])
            try:
                _step(wheelset, t, step_size)
                _step(rail, t, step_size)
            except RuntimeError as exc:
                result.status = str(exc)
                break
    finally:
        rail.close()
        wheelset.close()
    result.signals = {name: np.array(values) for name, values in rec.items()}
    return result


def write_csv(path, result: Result) -> None:
    """One row per communication point: time, then ``SIGNALS`` (quoted names)."""
    names = ["time"] + list(SIGNALS)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, quoting=csv.QUOTE_NONNUMERIC)
        w.writerow(names)
        for row in zip(*(result[n] for n in names)):
            w.writerow([float(x) for x in row])


def plot(results: dict, path) -> None:
    """cx(t) in full and zoomed, and Fx(t), of the cases (``CASES``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style = {"implicit_10ms": {"color": "C0", "lw": 2.0, "marker": "o", "ms": 3, "markevery": 10},
             "explicit_10ms": {"color": "C3", "lw": 0.7, "alpha": 0.8},
             "explicit_0.1ms": {"color": "k", "lw": 1.0, "ls": "--"}}
    label = {"implicit_10ms": "h = 10 ms, linearly implicit (stiffness dFx/dcx)",
             "explicit_10ms": "h = 10 ms, explicit",
             "explicit_0.1ms": "h = 0.1 ms, explicit (reference)"}
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    for name, res in results.items():
        t = res["time"]
        lab = label[name] + ("" if res.status == "ok" else " - stopped: Discard")
        axes[0].plot(t, res["wheelset.cx"] * 100, label=lab, **style[name])
        if name != "explicit_10ms":
            axes[1].plot(t, res["wheelset.cx"] * 100, label=lab, **style[name])
        axes[2].plot(t, res["rail.wheel[1].Fx"] / 1e3, **style[name])
    axes[0].set_ylabel("creepage cx [%]")
    axes[1].set_ylabel("cx [%], stable runs")
    axes[2].set_ylabel("creep force Fx [kN]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(loc="lower left", fontsize=8)
    axes[1].legend(loc="lower left", fontsize=8)
    axes[0].set_title("TorCreep + Wheelset, Jacobi coupling, traction torque ramp "
                      "(J = 100 kg m², R = 0.46 m, v = 10 m/s, Q = 80 kN)", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "dist" / "closed_loop"),
                    help="folder for the FMUs, CSVs and figure (default dist/closed_loop)")
    ap.add_argument("--figure", default=None, help="figure file (default OUT/closed_loop.png)")
    ap.add_argument("--stop-time", type=float, default=4.0, help="end of the runs [s]")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rail, wheelset = build_fmus(out)
    results = {}
    for name, (h, implicit) in CASES.items():
        res = results[name] = simulate(rail, wheelset, h, args.stop_time, implicit)
        write_csv(out / f"{name}.csv", res)
        cx = res["wheelset.cx"]
        print(f"{name:15s} h = {h * 1e3:g} ms  steps {len(cx) - 1:6d}  stiffness "
              f"{res.stiffness or '-':11s} cx at end {cx[-1]: .6e}  min/max cx "
              f"{np.min(cx): .3e} / {np.max(cx): .3e}  status: {res.status}")
    figure = Path(args.figure) if args.figure else out / "closed_loop.png"
    plot(results, figure)
    print(f"wrote {figure} and {', '.join(f'{n}.csv' for n in CASES)} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
