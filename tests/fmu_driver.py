"""Helpers that drive the TorCreep FMU through fmpy's low-level FMI 2.0 API."""

from __future__ import annotations

import shutil
from ctypes import byref

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]

# fmpy's native logger proxy (it formats the variadic message) keeps one
# process-wide pointer to the Python logger: install one callback structure
# for the whole process and route each message to its instance by name.
_DRIVERS: dict = {}
_COUNTER = [0]


def _route(env, name, status, category, message):
    d = _DRIVERS.get(name.decode())
    if d is not None:
        d.log.append((STATUS[status], message.decode("utf-8", "replace")))


_LOGGER = fmi2CallbackLoggerTYPE(_route)
_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = _LOGGER
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
try:
    from fmpy.logging import addLoggerProxy

    addLoggerProxy(byref(_CALLBACKS))
except Exception:  # pragma: no cover - the proxy only formats varargs
    pass


class Driver:
    """One instance of an FMU with a log, value references by name and a time counter."""

    def __init__(self, fmu_path, instance_name="rail", params=None, logging=True, unzipdir=None):
        self.md = read_model_description(str(fmu_path))
        self.unzipdir = unzipdir or extract(str(fmu_path))
        self._own_dir = unzipdir is None
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log = []
        _COUNTER[0] += 1
        instance_name = f"{instance_name}#{_COUNTER[0]}"
        _DRIVERS[instance_name] = self
        self.name = instance_name
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=_CALLBACKS, loggingOn=logging)
        self.t = 0.0
        self.params = params or {}

    def set(self, **values):
        for name, value in values.items():
            self.set_named(name, value)

    def set_named(self, name, value):
        t = self.types[name]
        if t == "Real":
            self.fmu.setReal([self.vr[name]], [float(value)])
        elif t == "Integer":
            self.fmu.setInteger([self.vr[name]], [int(value)])
        else:
            self.fmu.setString([self.vr[name]], [str(value)])

    def get(self, name):
        t = self.types[name]
        if t == "Real":
            return self.fmu.getReal([self.vr[name]])[0]
        if t == "Integer":
            return self.fmu.getInteger([self.vr[name]])[0]
        return self.fmu.getString([self.vr[name]])[0].decode()

    def init(self):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in self.params.items():
            self.set_named(name, value)
        self.fmu.exitInitializationMode()

    def step(self, h):
        """One doStep; returns the FMI status name ('ok', 'discard', ...)."""
        try:
            self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        except FMICallException as exc:
            return STATUS[exc.status]
        self.t += h
        return "ok"

    def outputs(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set_reals(self, names, values):
        """One fmi2SetReal for many Real variables (as a multibody host sets its inputs)."""
        self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def serialized_state(self) -> bytes:
        """The FMU state as fmi2SerializeFMUstate writes it."""
        state = self.fmu.getFMUstate()
        try:
            return bytes(self.fmu.serializeFMUstate(state))
        finally:
            self.fmu.freeFMUstate(state)

    def restore(self, blob: bytes, t: float) -> None:
        """fmi2DeSerializeFMUstate + fmi2SetFMUstate; the host's clock goes back to ``t``."""
        state = self.fmu.deSerializeFMUstate(blob)
        try:
            self.fmu.setFMUstate(state)
        finally:
            self.fmu.freeFMUstate(state)
        self.t = t

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        _DRIVERS.pop(self.name, None)
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
