"""The slave's direct get/set (torcreep/fmu/access.py) against value-by-value access.

Hosts set the whole input list and read the whole output list in value-reference
order (the fast paths); others set and read single variables or any selection in any
order (the index maps), and parameters, global outputs and wrong types go through
PythonFMU's own methods. Every path must give the same values, bit for bit, and
the same errors as PythonFMU's.
"""

import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmu_driver import Driver

PARAMS = {"product": "FM-A", "dose": 2e-4}


def _names(d, causality):
    return [v.name for v in d.md.modelVariables
            if v.causality == causality and v.type == "Real"]


def _inputs(names, t):
    """Inputs at time t: 20 m/s, some creepage, spin and load changes per wheel."""
    values = {}
    for name in names:
        k = int(name[6:name.index("]")])
        q = name.split(".", 1)[1]
        values[name] = {"Q": 80e3 + 1e3 * k + 5e3 * np.sin(t + k), "v": 20.0,
                        "cx": 0.01 * k * np.cos(3 * t), "cy": 1e-3 * np.sin(2 * t + k),
                        "spin": 0.05 * k, "x": 20.0 * t + (-1.0, -3.5, -18.5, -21.0)[k - 1],
                        "a": 0.0, "b": 0.0, "y": 0.0}[q]
    return values


def test_every_selection_and_order_gives_the_whole_lists_values(fmu_path):
    whole, scattered = (Driver(fmu_path, instance_name=n, params=PARAMS)
                        for n in ("whole", "scattered"))
    whole.init()
    scattered.init()
    ins, outs = _names(whole, "input"), _names(whole, "output")
    assert [whole.vr[n] for n in ins] == sorted(whole.vr[n] for n in ins)  # the fast path's order
    rng = random.Random(9)
    for i in range(1, 150):
        t = 0.01 * i
        u = _inputs(ins, t)
        whole.set_reals(ins, [u[n] for n in ins])  # one call, value-reference order
        order = ins[:]
        rng.shuffle(order)
        half = len(order) // 2
        for n in order[:half]:  # one by one ...
            scattered.set_reals([n], [u[n]])
        scattered.set_reals(order[half:], [u[order[half + j]] for j in range(len(order) - half)])
        assert whole.step(0.01) == "ok" and scattered.step(0.01) == "ok"
        ref = dict(zip(outs, whole.fmu.getReal([whole.vr[n] for n in outs])))
        pick = rng.sample(outs, 17) + ["dose", outs[0], "wheel[2].cx"]  # any mix, repeats
        got = scattered.fmu.getReal([scattered.vr[n] for n in pick])
        expect = [ref.get(n, u.get(n, PARAMS.get(n))) for n in pick]
        assert np.array_equal(np.array(got), np.array(expect)), i  # bit for bit (no nan)
        wheel_outs = [n for n in outs if n.startswith("wheel[")]
        assert list(scattered.fmu.getReal([scattered.vr[n] for n in wheel_outs])) == [
            ref[n] for n in wheel_outs]
    assert whole.serialized_state() == scattered.serialized_state()
    whole.close()
    scattered.close()


def test_inputs_read_back_and_outputs_before_initialisation(fmu_path):
    d = Driver(fmu_path, instance_name="fresh")
    starts = {v.name: float(v.start) for v in d.md.modelVariables
              if v.causality == "input"}
    names = list(starts)
    assert d.fmu.getReal([d.vr[n] for n in names]) == [starts[n] for n in names]
    outs = _names(d, "output")
    assert d.fmu.getReal([d.vr[n] for n in outs]) == [0.0] * len(outs)
    d.set_reals(["wheel[3].cx", "wheel[1].Q"], [0.02, 5e4])
    assert d.fmu.getReal([d.vr["wheel[1].Q"], d.vr["wheel[3].cx"]]) == [5e4, 0.02]
    d.close()


_WRONG = """
import os, sys
sys.path.insert(0, {tests!r})
from fmpy.fmi1 import FMICallException
from fmu_driver import Driver
d = Driver({fmu!r}, instance_name="wrong")
d.init()
try:
    {call}
except FMICallException as exc:
    print("status", exc.status)
else:
    print("no error")
sys.stdout.flush()
os._exit(0)  # PythonFMU releases an instance's objects on any exception: never free it
"""


@pytest.mark.parametrize("call", [
    'd.fmu.setReal([d.vr["wheel[1].Fx"]], [1.0])',  # an output has no setter
    'd.fmu.setReal([d.vr["wheel[1].Q"], d.vr["apply_every"]], [1.0, 2.0])',  # an Integer
    'd.fmu.getReal([d.vr["product"]])',  # a String
    'd.fmu.getReal([d.vr["wheel[1].Fx"], d.vr["axles_counted"]])',  # an Integer
])
def test_wrong_variables_are_errors_as_in_pythonfmu(fmu_path, call):
    # PythonFMU turns the TypeError of its own get/set into an error status (fmi2Error
    # or fmi2Fatal) and releases the instance's Python objects: run in a subprocess.
    tests = str(Path(__file__).resolve().parent)
    r = subprocess.run([sys.executable, "-c", _WRONG.format(tests=tests, fmu=str(fmu_path),
                                                            call=call)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[:1] == ["status"] and int(r.stdout.split()[1]) >= 3, r.stdout
