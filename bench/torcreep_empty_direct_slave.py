"""An empty PythonFMU slave with TorCreep's variables and TorCreep's direct get/set.

Its doStep does nothing, and it reads and writes its variables as TorCreep does
(torcreep/fmu/access.py): the floor of a TorCreep cycle under a host, the
interface alone. bench/torcreep_empty_slave.py is the same with PythonFMU's
own get/set (what they share: bench/_empty_slave.py).
"""

import _empty_slave as empty
from pythonfmu import Fmi2Slave

from torcreep.fmu.access import DirectRealAccess


class TorCreepEmptyDirect(DirectRealAccess, Fmi2Slave):

    description = "Empty slave with the TorCreep interface and direct get/set (benchmark floor)"

    def __init__(self, n_wheels: int = 4, **kwargs):
        super().__init__(**kwargs)
        empty.init_empty(self, n_wheels)

    def global_value(self, name):
        return 0

    def to_xml(self, model_options=dict()):
        return empty.model_description(super().to_xml(model_options), self)

    def do_step(self, current_time, step_size):
        return empty.do_step()
