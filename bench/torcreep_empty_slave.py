"""An empty PythonFMU slave with TorCreep's variables: the benchmark's baseline.

Its doStep does nothing; the difference to TorCreep is the cost of the model.
PythonFMU's own get/set (bench/_empty_slave.py holds what it shares with
bench/torcreep_empty_direct_slave.py).
"""

import _empty_slave as empty
from pythonfmu import Fmi2Slave


class TorCreepEmpty(Fmi2Slave):

    description = "Empty slave with the TorCreep interface (benchmark baseline)"

    def __init__(self, n_wheels: int = 4, **kwargs):
        super().__init__(**kwargs)
        empty.init_empty(self, n_wheels)

    def global_value(self, name):
        return 0

    def to_xml(self, model_options=dict()):
        return empty.model_description(super().to_xml(model_options), self)

    def do_step(self, current_time, step_size):
        return empty.do_step()
