"""``torcreep fmu-run``: run a reference scenario through the TorCreep FMU with fmpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["add_fmu_parser"]


def _cmd(args) -> int:
    from torcreep.fmu.reference import SCENARIOS, band_outside, read_csv, simulate_scenario
    from torcreep.viz.figures import plot_fmu_run

    fmu = Path(args.fmu)
    if not fmu.is_file():
        raise ValueError(f"fmu = '{fmu}' does not exist (build it: python build_fmu.py)")
    if args.scenario not in SCENARIOS:
        raise ValueError(f"scenario = {args.scenario!r} is not one of {', '.join(SCENARIOS)}")
    sc = SCENARIOS[args.scenario]
    res = simulate_scenario(fmu, sc)
    print(f"{fmu.name}: scenario {sc.name} - {sc.description}")
    print(f"{'time [s]':>9} {'x1 [m]':>8} {'mu':>7} {'Fx [N]':>10} {'m_rail [g]':>11} "
          f"{'m_wheel [g]':>12} {'consumed [g]':>13}")
    x1 = -1.0 + 10.0 * res["time"] if sc.name == "one_wheel_fm_a" else np.full(len(res), np.nan)
    for i in range(0, len(res), max(1, len(res) // 12)):
        r = res[i]
        print(f"{r['time']:9.2f} {x1[i]:8.1f} {r['wheel[1].mu']:7.3f} {r['wheel[1].Fx']:10.0f} "
              f"{r['wheel[1].m_rail'] * 1e3:11.5f} {r['wheel[1].m_wheel'] * 1e3:12.5f} "
              f"{r['consumed_mass'] * 1e3:13.5f}")
    status = 0
    ref_file = Path(args.references) / sc.name / "TorCreep_ref.csv"
    if ref_file.is_file():
        ref = read_csv(ref_file)
        bad = [n for n in sc.outputs if band_outside(res["time"], res[n], ref["time"], ref[n]) > 0]
        print(f"reference {ref_file}: " + ("all outputs inside the band (rtol 1e-9)" if not bad
                                           else "OUTSIDE the band: " + ", ".join(bad)))
        status = 1 if bad else 0
    else:
        print(f"no reference results at {ref_file} (they are in a source checkout's "
              "reference_results/): ran the scenario without comparing it")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "results.csv", "w") as fh:
            fh.write(",".join(f'"{n}"' for n in res.dtype.names) + "\n")
            for r in res:
                fh.write(",".join(f"{float(v):.12g}" for v in r) + "\n")
        plot_fmu_run(res, out / "fmu_run.png", title=f"TorCreep FMU: {sc.name}")
        print(f"wrote results.csv, fmu_run.png to {out}")
    return status


def add_fmu_parser(sub) -> None:
    from torcreep.fmu.reference import SCENARIOS

    p = sub.add_parser("fmu-run", help="run a reference scenario through the TorCreep FMU (fmpy)",
                       description="Simulate one of the reference scenarios with the built FMU "
                                   "and compare it with reference_results/. Exit code 1 if it "
                                   "leaves the reference band.")
    p.add_argument("--fmu", default="dist/TorCreep.fmu", help="the FMU (default dist/TorCreep.fmu)")
    p.add_argument("--scenario", default="one_wheel_fm_a", help=f"one of {', '.join(SCENARIOS)}")
    p.add_argument("--references", default="reference_results", metavar="DIR",
                   help="reference results folder (default reference_results)")
    p.add_argument("--out", metavar="DIR", help="write results.csv and a figure here")
    p.set_defaults(func=_cmd)
