"""Helpers of the FMU rail's atomic-step tests (tests/test_fmu_host.py, tests/test_fmu_lanes.py):
a fault injector and a placed RailCoSimulation."""

import numpy as np

from torcreep.sim.rail import INPUTS, RailCoSimulation, RailParameters

#: axle positions of two bogies [m]
SPACING = np.array([0.0, 2.5, 17.5, 20.0])


class Fault:
    """Wrap a function so that its n-th call raises (a fault deep inside a step)."""

    def __init__(self, target, n):
        self.target, self.n, self.calls = target, n, 0

    def __call__(self, *args, **kw):
        self.calls += 1
        if self.calls == self.n:
            raise RuntimeError("injected fault")
        return self.target(*args, **kw)


def rail_model(n_wheels=4, **params):
    """A FM-A rail applying every axle (plus ``params``), its wheels placed 1 m before the
    track (two bogies): Q 80 kN, v 10 m/s, cx 0.02, cy 0.001. Returns (model, inputs)."""
    m = RailCoSimulation(RailParameters(product="FM-A", apply_every=1, **params), n_wheels)
    u = np.zeros((len(INPUTS), n_wheels))
    u[0], u[1], u[2], u[3] = 80e3, 10.0, 0.02, 0.001
    u[5] = -1.0 - SPACING[:n_wheels]
    m.place(u)
    return m, u
