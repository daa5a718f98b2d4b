"""What the benchmark's two empty slaves share: TorCreep's variables, a doStep doing nothing.

bench/torcreep_empty_slave.py (PythonFMU's own get/set) and
bench/torcreep_empty_direct_slave.py (TorCreep's direct get/set,
torcreep/fmu/access.py) define their classes (``Fmi2Slave``, with or without
:class:`torcreep.fmu.access.DirectRealAccess`) over these functions;
bench/bench_fmu.py ships this file in both FMUs (a project file). (The classes
stay in the scripts: with a mixin class imported from here PythonFMU 0.7
loses the script module on the second instantiation in one process.)
"""

from torcreep._pythonfmu_exit import order_exit
from torcreep._threadstate import keep_thread_state
from torcreep.fmu.access import DirectRealAccess
from torcreep.fmu.variables import complete_model_description, register_variables, variable_specs
from torcreep.sim.rail import INPUTS, OUTPUTS, RailParameters


def init_empty(slave, n_wheels: int) -> None:
    """The rest of an empty slave's ``__init__`` (after ``Fmi2Slave.__init__``).

    With :class:`DirectRealAccess` among the slave's bases the inputs are kept
    as TorCreep keeps them for its direct get/set (rows of lists, the outputs one
    flat list); without it as PythonFMU's getters and setters address them (an
    array of rows).
    """
    order_exit(slave.resources)  # as TorCreep: PythonFMU's exit-order bug (_pythonfmu_exit.py)
    slave.params = RailParameters()
    slave.specs = variable_specs(n_wheels)
    slave.y = tuple((0.0,) * n_wheels for _ in OUTPUTS)  # rows of tuples, as TorCreep keeps them
    direct = isinstance(slave, DirectRealAccess)
    if direct:
        slave.u = [[0.0] * n_wheels for _ in INPUTS]
        slave.yf = [0.0] * (n_wheels * len(OUTPUTS))  # wheel-major, as TorCreep keeps them
    else:
        import numpy as np

        slave.u = np.zeros((len(INPUTS), n_wheels))
    register_variables(slave, slave.specs)
    if direct:
        slave.index_variables(slave.specs)


def model_description(xml, slave):
    """The slave's model description completed as TorCreep's."""
    return complete_model_description(xml, slave.specs)


def do_step() -> bool:
    """An empty doStep: the same C-host call overhead as TorCreep (no-op under fmpy)."""
    keep_thread_state()
    return True
