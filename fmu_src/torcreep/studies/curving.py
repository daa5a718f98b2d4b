"""Curving study: a bogie (TorCreepVehicle FMU) on two TorCreep FMUs, under an fmpy master.

The master couples three FMI 2.0 co-simulation units by Jacobi iteration at a fixed
communication step h: the vehicle sends each wheel's contact to the TorCreep instance of
its rail (2 wheels per rail), the rails send back the creep forces and the creep
stiffness, and the vehicle takes a linearly implicit step with them (docs/curving.md).
Each FMU is unpacked once per run, into a folder kept until the run ends (PythonFMU units
share ``sys.modules``; a deleted folder of an earlier unit must never be imported from).
"""

from __future__ import annotations

import csv
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torcreep.defaults import NOMINAL
from torcreep.errors import TorcreepInputError
from torcreep.vehicle.simulation import CONTACT_OUTPUTS, WHEELS, CurvingScenario

__all__ = ["build_curving_fmus", "CurvingCase", "run_coupled", "summary_rows", "run_study",
           "write_study", "wheel_history", "FORCE_OUTPUTS", "RECORDED", "HISTORY_COLUMNS"]

#: TorCreep outputs the vehicle takes (its inputs of the same names)
FORCE_OUTPUTS = ("Fx", "Fy", "dFx_dcx", "dFx_dcy", "dFx_dspin", "dFy_dcx", "dFy_dcy",
                 "dFy_dspin")
#: TorCreep outputs recorded per wheel besides the forces
RECORDED = ("mu", "Tgamma", "FI_surf")


def build_curving_fmus(folder) -> tuple[Path, Path]:
    """Build TorCreep (2 wheels: one rail of one bogie) and TorCreepVehicle into ``folder``."""
    from torcreep.fmu.build import build_fmu, build_vehicle_fmu

    folder = Path(folder)
    return (build_fmu(2, folder / "TorCreep2.fmu"),
            build_vehicle_fmu(folder / "TorCreepVehicle.fmu"))


@dataclass(frozen=True)
class CurvingCase:
    """One case of the study: clean rail, or a product applied before the curve.

    Attributes
    ----------
    name : str
        ``clean`` or the product's name (the summary's ``case``).
    product : str
        TorCreep's product (any, for clean: it is never applied).
    dose : float
        Mass per activation [kg] (before every axle).
    preceding_axles : int
        Traffic that conditioned the rail before the bogie (with the product applied). [-]
    clean : bool
        True: the applicator never fires and no traffic preceded.
    rail_params : dict
        Further TorCreep parameters (by name).
    """

    name: str = "clean"
    product: str = "FM-A"
    dose: float = NOMINAL.dose
    preceding_axles: int = 40
    clean: bool = True
    rail_params: dict = field(default_factory=dict)

    def parameters(self, sc: CurvingScenario) -> dict:
        p = {"product": self.product, "dose": self.dose,
             "track_length": sc.layout.length - sc.applicator + 10.0,
             "wheel_radius": sc.r0, "rail_profile_radius": sc.rail_radius}
        if self.clean:
            p.update(apply_first_axle=2 ** 30, preceding_axles=0)
        else:
            p.update(preceding_axles=self.preceding_axles, preceding_Q=65e3,
                     preceding_v=sc.speed, preceding_cx=0.005)
        p.update(self.rail_params)
        return p


class _Unit:
    """One FMU instance through fmpy's FMI 2.0 API, unpacked into ``folder`` (kept)."""

    def __init__(self, fmu, name, folder):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(fmu))
        self.dir = extract(str(fmu), unzipdir=str(Path(folder) / name))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def vrs(self, names):
        return [self.vars[n].valueReference for n in names]

    def set(self, values: dict):
        for name, value in values.items():
            typ = self.vars[name].type
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[typ]
            setter([self.vars[name].valueReference], [value])

    def step(self, t, h):
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            raise RuntimeError(f"{self.fmu.instanceName}.doStep at t = {t:g} s: {exc}") from None

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


def _wiring(rails, vehicle):
    """Value references: vehicle contact outputs -> rail inputs, rail outputs -> vehicle."""
    to_rail, to_vehicle = {}, {}
    for rail in ("left", "right"):
        ks = [k for r, k, _i, _s in WHEELS if r == rail]
        v_out = [f"{rail}.wheel[{k}].{n}" for k in ks for n in CONTACT_OUTPUTS]
        r_in = [f"wheel[{k}].{n}" for k in ks for n in CONTACT_OUTPUTS]
        to_rail[rail] = (vehicle.vrs(v_out), rails[rail].vrs(r_in))
        r_out = [f"wheel[{k}].{n}" for k in ks for n in FORCE_OUTPUTS]
        v_in = [f"{rail}.wheel[{k}].{n}" for k in ks for n in FORCE_OUTPUTS]
        to_vehicle[rail] = (rails[rail].vrs(r_out), vehicle.vrs(v_in))
    return to_rail, to_vehicle


def run_coupled(fmus, scenario: CurvingScenario, case: CurvingCase, step_size: float,
                stop_time: float | None = None, implicit: bool = True, every: int = 1,
                unpack_dir=None):
    """Run the bogie on two TorCreep rails with Jacobi coupling at a fixed step.

    Parameters
    ----------
    fmus : (path, path)
        TorCreep (2 wheels) and TorCreepVehicle FMUs (:func:`build_curving_fmus`).
    scenario : CurvingScenario
    case : CurvingCase
    step_size : float
        Communication step h. [s]
    stop_time : float, optional
        End of the run (default: the scenario's duration). [s]
    implicit : bool
        The vehicle's linearly implicit step (False: explicit, for comparison).
    every : int
        Record every n-th communication point.
    unpack_dir : path, optional
        Folder to unpack the FMUs into, kept after the run (a study of several runs in
        one process keeps every unpacked FMU until its end: PythonFMU units share
        ``sys.modules``). Default: a temporary folder removed after the run.

    Returns
    -------
    dict of ndarray
        ``time``, ``s``; per wheel ``{rail}.wheel[k].{name}`` for the contact outputs,
        the forces and ``mu``, ``Tgamma``, ``FI_surf``; per wheelset ``wheelset[i].{y, psi,
        aoa, F_flange}``.
    """
    rail_fmu, vehicle_fmu = fmus
    stop = scenario.duration if stop_time is None else stop_time
    n_steps = int(round(stop / step_size))
    tmp = tempfile.mkdtemp(prefix="torcreep-curving-", dir=unpack_dir)
    units = []
    try:
        vehicle = _Unit(vehicle_fmu, "vehicle", tmp)
        units.append(vehicle)
        rails = {}
        for rail in ("left", "right"):
            rails[rail] = _Unit(rail_fmu, f"rail_{rail}", tmp)
            units.append(rails[rail])
        vehicle.set({"scenario": scenario.to_json(), "implicit": bool(implicit),
                     "force_lag": 1})
        vehicle.fmu.exitInitializationMode()
        to_rail, to_vehicle = _wiring(rails, vehicle)
        for rail, unit in rails.items():
            unit.set(case.parameters(scenario))
            src, dst = to_rail[rail]
            unit.fmu.setReal(dst, vehicle.fmu.getReal(src))
            unit.fmu.exitInitializationMode()
        rec_names = ["s"] + [f"wheelset[{i}].{n}" for i in (1, 2)
                             for n in ("y", "psi", "aoa", "F_flange")]
        rec_v = vehicle.vrs(rec_names)
        rec_r = {rail: [f"wheel[{k}].{n}" for r, k, _i, _s in WHEELS if r == rail
                        for n in FORCE_OUTPUTS[:2] + RECORDED] for rail in rails}
        rec_r_vr = {rail: rails[rail].vrs(rec_r[rail]) for rail in rails}
        c_names = [f"{r}.wheel[{k}].{n}" for r, k, _i, _s in WHEELS for n in CONTACT_OUTPUTS]
        c_vr = vehicle.vrs(c_names)
        names = (["time"] + rec_names + c_names
                 + [f"{rail}.{n}" for rail in rails for n in rec_r[rail]])
        rows = []
        t = 0.0
        for n in range(n_steps + 1):
            if n > 0:
                t += step_size
            for rail in rails:
                src, dst = to_rail[rail]
                rails[rail].fmu.setReal(dst, vehicle.fmu.getReal(src))
                src, dst = to_vehicle[rail]
                vehicle.fmu.setReal(dst, rails[rail].fmu.getReal(src))
            if n % every == 0 or n == n_steps:
                row = [t] + vehicle.fmu.getReal(rec_v) + vehicle.fmu.getReal(c_vr)
                for rail in rails:
                    row += rails[rail].fmu.getReal(rec_r_vr[rail])
                rows.append(row)
            if n == n_steps:
                break
            for unit in units:
                unit.step(t, step_size)
    finally:
        for unit in units:
            unit.close()
        if unpack_dir is None:
            shutil.rmtree(tmp, ignore_errors=True)
    arr = np.array(rows, float)
    return {name: arr[:, j] for j, name in enumerate(names)}


def summary_rows(result: dict, scenario: CurvingScenario, case_name: str):
    """Means over the steady curve body, one row per axle (from the leading) and side.

    The steady body: the bogie centre in the second half of the circular curve
    (after the transients of entry). ``side`` outer / inner from the curve's direction.
    Columns: case, axle, side; Fy_N, the lateral creep force of the rail on the wheel
    (TorCreep's), positive towards the inside of the curve; L_N, the same plus the
    flange force on this wheel (the lateral force of the rail on the wheel's tread and
    flange, without the lateral component of the tread's normal force, Q tan(delta)
    towards the track centre, which a measured wheel-rail lateral force contains);
    aoa_mrad (the wheelset's yaw, nose towards the outer rail positive);
    tgamma_N and fi_surf (TorCreep's Tgamma, FI_surf); Fx_N (Kalker's sign); y_mm (the
    wheelset's lateral position, towards the outer rail positive); mu.
    """
    L = scenario.layout
    s = result["s"]
    start = L.body_start + 0.5 * L.body
    end = L.body_start + L.body if L.exit else L.length - scenario.bogie.a
    sel = (s >= start) & (s <= end)
    if not np.any(sel):
        raise TorcreepInputError(f"the run never reached the steady curve body (s {start:g} to {end:g} m)")
    inward = 1.0 if L.radius > 0 else -1.0  # +y points to the inside of a left-hand curve
    outer_rail = "right" if L.radius > 0 else "left"
    rows = []
    for axle in (1, 2):
        for side in ("outer", "inner"):
            rail = outer_rail if side == "outer" else ("left" if outer_rail == "right" else "right")
            pre = f"{rail}.wheel[{axle}]."
            fy = inward * result[pre + "Fy"][sel]
            flange = inward * result[f"wheelset[{axle}].F_flange"][sel]
            # the flange force acts on the wheel whose flange touches: the outer one
            lat = fy + (flange if side == "outer" else 0.0)
            rows.append({
                "case": case_name, "axle": axle, "side": side,
                "Fy_N": float(np.mean(fy)),
                "L_N": float(np.mean(lat)),
                "aoa_mrad": 1e3 * float(np.mean(result[f"wheelset[{axle}].aoa"][sel])),
                "tgamma_N": float(np.mean(result[pre + "Tgamma"][sel])),
                "Fx_N": float(np.mean(result[pre + "Fx"][sel])),
                "y_mm": -inward * 1e3 * float(np.mean(result[f"wheelset[{axle}].y"][sel])),
                "mu": float(np.mean(result[pre + "mu"][sel])),
                "fi_surf": float(np.mean(result[pre + "FI_surf"][sel])),
            })
    return rows




#: per-wheel time-history columns: column -> (source, scale); source names below
HISTORY_COLUMNS = ("Fx_N", "Fy_N", "cx", "cy", "spin_per_m", "aoa_mrad", "y_mm", "Q_N",
                   "mu", "tgamma_N", "fi_surf")


def wheel_history(result: dict, scenario: CurvingScenario):
    """Long-format rows (s, time, axle, side and :data:`HISTORY_COLUMNS`) of a run.

    Signs: Fy_N positive towards the inside of the curve; y_mm (the wheelset's lateral
    position) positive towards the outer rail; aoa_mrad positive nose towards the outer
    rail; Fx_N as TorCreep's (Kalker's sign, forward positive).
    """
    inward = 1.0 if scenario.layout.radius > 0 else -1.0
    outer_rail = "right" if scenario.layout.radius > 0 else "left"
    inner_rail = "left" if outer_rail == "right" else "right"
    cols = {}
    for axle in (1, 2):
        for side, rail in (("outer", outer_rail), ("inner", inner_rail)):
            pre = f"{rail}.wheel[{axle}]."
            cols[(axle, side)] = [
                result[pre + "Fx"], inward * result[pre + "Fy"], result[pre + "cx"],
                inward * result[pre + "cy"], result[pre + "spin"],
                1e3 * result[f"wheelset[{axle}].aoa"],
                -inward * 1e3 * result[f"wheelset[{axle}].y"], result[pre + "Q"],
                result[pre + "mu"], result[pre + "Tgamma"], result[pre + "FI_surf"]]
    rows = []
    for j in range(len(result["time"])):
        for (axle, side), c in cols.items():
            rows.append([float(result["s"][j] + scenario.bogie.offsets[axle - 1]),
                         float(result["time"][j]), axle, side] + [float(v[j]) for v in c])
    return rows


def run_study(scenario: CurvingScenario, cases, step_size: float = 0.005, fmus=None,
              folder=None, every: int = 4):
    """Run every case (one coupled run each) and return {case name: result}.

    ``fmus`` from :func:`build_curving_fmus` (built into ``folder`` or a temporary one
    when not given).
    """
    tmp = tempfile.mkdtemp(prefix="torcreep-curving-study-")
    try:
        if fmus is None:
            fmus = build_curving_fmus(folder if folder is not None else tmp)
        # every run's unpacked FMUs are kept until the study ends
        return {case.name: run_coupled(fmus, scenario, case, step_size, every=every,
                                       unpack_dir=tmp) for case in cases}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_study(out, scenario: CurvingScenario, results: dict) -> list[Path]:
    """history.csv (every case, wheel and recorded point) and summary.csv in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hist = out / "history.csv"
    with open(hist, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "s_m", "time_s", "axle", "side", *HISTORY_COLUMNS])
        for name, res in results.items():
            for row in wheel_history(res, scenario):
                w.writerow([name] + [f"{v:.9g}" if isinstance(v, float) else v for v in row])
    rows = [r for name, res in results.items() for r in summary_rows(res, scenario, name)]
    summary = out / "summary.csv"
    with open(summary, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    (out / "scenario.json").write_text(scenario.to_json() + "\n")
    return [hist, summary, out / "scenario.json"]


#: name of the SSP parameter set of every component (ecos applies a set only when it is
#: named on its command line: ``--parameterSet curving``)
SSP_PARAMETER_SET = "curving"


def ssp_connections():
    """(start element, connector, end element, connector) of the curving system."""
    out = []
    for rail, k, _i, _s in WHEELS:
        for n in CONTACT_OUTPUTS:
            out.append(("vehicle", f"{rail}.wheel[{k}].{n}", f"rail_{rail}", f"wheel[{k}].{n}"))
        for n in FORCE_OUTPUTS:
            out.append((f"rail_{rail}", f"wheel[{k}].{n}", "vehicle", f"{rail}.wheel[{k}].{n}"))
    return out


#: component -> its FMU inside the package
SSP_COMPONENTS = {"vehicle": "resources/TorCreepVehicle.fmu",
                  "rail_left": "resources/TorCreep2.fmu",
                  "rail_right": "resources/TorCreep2.fmu"}


def system_structure(parameters: dict, stop_time: float) -> str:
    """SystemStructure.ssd (SSP 1.0) of the vehicle and the two rails, with their parameters.

    ``parameters``: {component: {variable: value}}, written as one inline parameter set
    per component named :data:`SSP_PARAMETER_SET` (:func:`torcreep.fmu.ssp.system_structure`).
    """
    from torcreep.fmu.ssp import system_structure as ssd

    return ssd("Curving", "A bogie (TorCreepVehicle) on two rails (TorCreep, 2 wheels each): "
               "Jacobi coupling at a fixed step", SSP_COMPONENTS, ssp_connections(), parameters,
               SSP_PARAMETER_SET, stop_time)


def write_ssp(path, fmus, scenario: CurvingScenario, case: CurvingCase,
              stop_time: float | None = None) -> Path:
    """The SSP package (SystemStructure.ssd, resources/*.fmu) of one case of the study.

    The vehicle gets the scenario as JSON (empty for the default scenario), both rails
    the case's TorCreep parameters.
    """
    from torcreep.fmu.ssp import write_ssp as write_package

    rail_p = case.parameters(scenario)
    params = {"vehicle": {"scenario": "" if scenario == CurvingScenario() else
                          scenario.to_json()},
              "rail_left": rail_p, "rail_right": rail_p}
    if not params["vehicle"]["scenario"]:
        del params["vehicle"]
    stop = scenario.duration if stop_time is None else stop_time
    return write_package(path, system_structure(params, stop),
                         {"resources/TorCreep2.fmu": fmus[0],
                          "resources/TorCreepVehicle.fmu": fmus[1]})
