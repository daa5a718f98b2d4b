"""An empty PythonFMU slave with TorCreep's variables and TorCreep's direct get/set.

Its doStep does nothing, and it reads and writes its variables as TorCreep does
(torcreep/fmu/access.py): the floor of a TorCreep cycle under a host, the
interface alone. bench/torcreep_empty_slave.py is the same with PythonFMU's
own get/set.
"""

from pythonfmu import Fmi2Slave

from torcreep._pythonfmu_exit import order_exit
from torcreep._threadstate import keep_thread_state
from torcreep.fmu.access import DirectRealAccess
from torcreep.fmu.variables import complete_model_description, register_variables, variable_specs
from torcreep.sim.rail import INPUTS, OUTPUTS, RailParameters


class TorCreepEmptyDirect(DirectRealAccess, Fmi2Slave):

    description = "Empty slave with the TorCreep interface and direct get/set (benchmark floor)"

    def __init__(self, n_wheels: int = 4, **kwargs):
        super().__init__(**kwargs)
        order_exit(self.resources)  # as TorCreep: PythonFMU's exit-order bug (_pythonfmu_exit.py)
        self.params = RailParameters()
        self.specs = variable_specs(n_wheels)
        self.u = [[0.0] * n_wheels for _ in INPUTS]
        self.y = tuple((0.0,) * n_wheels for _ in OUTPUTS)
        self.yf = [0.0] * (n_wheels * len(OUTPUTS))  # wheel-major, as TorCreep keeps them
        register_variables(self, self.specs)
        self.index_variables(self.specs)

    def global_value(self, name):
        return 0

    def to_xml(self, model_options=dict()):
        return complete_model_description(super().to_xml(model_options), self.specs)

    def do_step(self, current_time, step_size):
        keep_thread_state()  # the same C-host call overhead as TorCreep (no-op under fmpy)
        return True
