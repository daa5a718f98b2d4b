"""The twin-disc rig's compiled mass history (numba), built from the library's own physics.

numba compiles :func:`torcreep.physics.tor.consumption_kernel` from its own source
through the kernel factory (:func:`torcreep._kernels.compile_kernel`) for the Eq. 10
loop of :func:`torcreep.sim.twindisc.mass_history` (R14). That loop is not the field
model on a one-point track: one mass stays in the contact and only consumption takes
from it, where the field's wheel arrives clean and carries its share of the mass off
(docs/model.md, "Engines"); and a single repeated contact is one dependent chain, with
nothing for the wavefront's staircase to run side by side. It stays for a measured
need: the calibration and the diagnosis evaluate it in every residual, and it runs
4.8e7 cycles/s against the Python loop's 1.9e5. The field simulator's and the lane
field's compiled engine is :mod:`torcreep.sim._wavefront`.
"""

from __future__ import annotations

import functools

from torcreep._kernels import available as _numba_installed
from torcreep._kernels import compile_kernel
from torcreep.physics import tor

__all__ = ["available", "mass_history", "import_numba_without_scipy"]


def available() -> bool:
    """True if numba is installed (found without importing it)."""
    return _numba_installed()


def import_numba_without_scipy() -> None:
    """Import numba's numpy support without importing scipy (some 0.2 s of a short command).

    ``numba.np.arraymath`` imports ``scipy.linalg.cython_blas`` when it is first
    imported, only to learn whether a BLAS is there: with scipy 1.17 that pulls
    in scipy.linalg, its array-API layer and numpy.f2py. Without it numba
    compiles the inner product of ``np.cov``, ``np.correlate`` and the like as a
    plain loop; ``np.dot`` and ``np.linalg`` import scipy themselves when they
    are compiled, so they still work. The field simulator uses none of them.

    For a command-line process only (``torcreep field``): a program that
    compiles its own numba code keeps numba's default by not calling this. Does
    nothing when numba's numpy support or scipy.linalg is already imported,
    or without numba. If the trick fails (a numba whose BLAS probe no longer
    catches the ImportError, or that looks elsewhere: any ImportError or
    AttributeError), numba's numpy support is imported the plain way, with
    scipy; should that fail too, nothing is raised here and numba's own import
    where it is used reports it.
    """
    import sys

    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules or not available():
        return
    name = "scipy.linalg.cython_blas"
    sys.modules[name] = None  # importing it raises ImportError: numba takes "no BLAS"
    try:
        try:
            import numba.np.arraymath  # noqa: F401
        finally:
            del sys.modules[name]  # a later `import scipy.linalg` works as usual
    except (ImportError, AttributeError):
        try:  # the plain import (scipy's BLAS found as numba expects)
            import numba.np.arraymath  # noqa: F401, F811
        except (ImportError, AttributeError):
            pass


@functools.lru_cache(maxsize=1)
def _kernels():
    f_i = compile_kernel(tor.interaction_factor)
    cons = compile_kernel(tor.consumption_kernel, {"interaction_factor": f_i})
    return compile_kernel(_mass_history_source, {"consumption_kernel": cons})


def _mass_history_source(applied, f_p, f_c, p, m_init, mass, consumed):
    # Eq. 10, R14: m^j + dm^j = m^{j-1} + m_a^j; friction uses the entering mass
    m = m_init
    m0 = 0.0
    for j in range(applied.size):
        if applied[j] > 0.0:
            m += applied[j]
            m0 = applied[j]
        mass[j] = m
        dm = consumption_kernel(m, m0, p, f_p[j], f_c[j])  # noqa: F821 (bound by _kernels)
        consumed[j] = dm
        m -= dm


def mass_history(*args):
    """The compiled Eq. 10 loop; see :func:`torcreep.sim.twindisc.mass_history`."""
    return _kernels()(*args)
