"""Direct get/set of a TorCreep slave's Real inputs and outputs (PythonFMU).

PythonFMU 0.7's ``Fmi2Slave.set_real``/``get_real`` look every value
reference up in a dictionary, check its type and call one Python closure per
variable: for the 36 inputs (9 per wheel) and 60 Real outputs (14 per wheel and
4 global ones) of a 4-wheel TorCreep that is most of a host cycle's cost outside
the model. :class:`DirectRealAccess` replaces both with index maps built once
from the variable table (:func:`torcreep.fmu.variables.variable_specs`): the
whole input list in value-reference order (what hosts send every step) becomes
the input rows by slices (one per input row, len(INPUTS) = 9 of them), the whole
output list is the slave's flat list of the wheels'
outputs (the rail model keeps them so) plus the global outputs, and any other
selection goes value by value through the maps.
Everything that is neither a wheel input nor a wheel output (parameters, the
global outputs, a wrong type, an unknown reference) goes through PythonFMU's
own methods, so its values, conversions and errors are unchanged.
"""

from __future__ import annotations

from pythonfmu import Fmi2Slave

__all__ = ["DirectRealAccess"]


class DirectRealAccess:
    """Mixin for a PythonFMU slave holding ``u`` and ``yf`` (see :meth:`index_variables`).

    Put it before ``Fmi2Slave`` in the bases. The slave keeps its inputs in
    ``u``, a list of rows (:data:`torcreep.sim.rail.INPUTS` order) of Python
    lists, one float per wheel, and its outputs in ``yf``, one flat list of
    floats, wheel-major, :data:`torcreep.sim.rail.OUTPUTS` order within a wheel
    (replaced, never changed in place). A slave may override
    :meth:`global_reals` to read its global Real outputs in one go.
    """

    def index_variables(self, specs) -> None:
        """Build the index maps; call after registering ``specs`` (value reference = position)."""
        by_name = {var.name: vr for vr, var in self.vars.items()}
        in_pos, out_pos, in_vrs, out_vrs, glob, glob_names = {}, {}, [], [], [], []
        rows = 0
        for spec in specs:
            vr = by_name[spec.name]
            kind = spec.key[0]
            if kind == "in":
                in_pos[vr] = (spec.key[1], spec.key[2])
                in_vrs.append(vr)
                rows = max(rows, spec.key[1] + 1)
            elif kind == "out":
                out_pos[vr] = (spec.key[2], spec.key[1])  # (wheel, row)
                out_vrs.append(vr)
            elif kind == "global" and spec.type == "Real":
                glob.append(vr)
                glob_names.append(spec.key[1])
        n_wheels = len(in_vrs) // rows
        # the whole input list in value-reference order: wheel-major, rows within a wheel
        whole_in = sorted(in_vrs) == in_vrs and all(
            in_pos[vr] == (i % rows, i // rows) for i, vr in enumerate(in_vrs))
        self._in_pos = in_pos
        self._in_rows = rows
        self._in_whole = in_vrs if whole_in else None
        n_out = len(out_vrs) // n_wheels if n_wheels else 0
        whole_out = sorted(out_vrs) == out_vrs and all(
            out_pos[vr] == (i // n_out, i % n_out) for i, vr in enumerate(out_vrs))
        self._out_pos = {vr: k * n_out + r for vr, (k, r) in out_pos.items()}  # index into yf
        # all Real outputs in value-reference order: the wheels' outputs, then the globals
        all_real = out_vrs + glob
        self._out_whole = all_real if whole_out and sorted(all_real) == all_real else None
        self._out_whole_wheels = out_vrs if whole_out else None
        self._glob_getters = [self.vars[vr].getter for vr in glob]
        self._glob_names = tuple(glob_names)

    def global_reals(self, names: tuple) -> list:
        """The global Real outputs ``names`` (value-reference order), as floats.

        This default calls each variable's getter; a slave may read them faster.
        """
        return [float(g()) for g in self._glob_getters]

    def set_real(self, vrs, values):
        if vrs == self._in_whole:  # every input, in order: the rows by slices
            rows = self._in_rows
            if type(values) is not list:
                values = [float(v) for v in values]
            self.u = [values[r::rows] for r in range(rows)]
            return
        pos, u = self._in_pos, self.u
        for vr, value in zip(vrs, values):
            rk = pos.get(vr)
            if rk is None:
                Fmi2Slave.set_real(self, [vr], [value])
            else:
                u[rk[0]][rk[1]] = float(value)

    def get_real(self, vrs):
        if vrs == self._out_whole:
            return self.yf + self.global_reals(self._glob_names)
        if vrs == self._out_whole_wheels:
            return list(self.yf)
        pos, yf = self._out_pos, self.yf
        out = []
        for vr in vrs:
            i = pos.get(vr)
            if i is None:
                out += Fmi2Slave.get_real(self, [vr])
            else:
                out.append(yf[i])
        return out
