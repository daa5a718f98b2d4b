"""The field simulator's compiled loop (numba), built from the library's own physics.

numba compiles the same Python source as :mod:`torcreep.physics.tor` (the functions
there use only arithmetic that numba and numpy both accept), so there is one
implementation of the physics. A function that calls others is compiled with
its globals rebound to their compiled versions (:func:`_jit_rebound`).

Why a compiled dependency: one anti-diagonal of a 500-point track holds at
most 500 independent interactions; numpy's fixed cost per call (about 1.7 us
for each of ~35 array operations) caps that scheme at about 8e6 interactions
per second on the 2-core target machine (measured; see bench/). The compiled
plain loop runs far above the 1e7 target.
"""

from __future__ import annotations

import functools

from torcreep.physics import tor
from torcreep.physics._rebind import jit_rebound

__all__ = ["available", "field_loop", "mass_history", "import_numba_without_scipy"]


def available() -> bool:
    """True if numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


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


def _jit_rebound(func, **compiled):
    return jit_rebound(func, compiled, cache=True)


@functools.lru_cache(maxsize=1)
def compiled_interaction():
    """The compiled interaction of Eq. 3-9 (R11) and consumption rate, from tor.py's source.

    Returns
    -------
    (interaction, consumption_rate)
        numba functions of :func:`torcreep.physics.tor._interaction` and
        :func:`torcreep.physics.tor._consumption_rate` with their callees compiled.
    """
    import numba

    jit = numba.njit(cache=True)
    fric = jit(tor.tor_friction_coefficient)
    f_i = jit(tor.interaction_factor)
    dist = jit(tor.distribution_ratio)
    cons = _jit_rebound(tor._consumption_rate, interaction_factor=f_i)
    inter = _jit_rebound(tor._interaction, tor_friction_coefficient=fric,
                         _consumption_rate=cons, distribution_ratio=dist)
    return inter, cons


@functools.lru_cache(maxsize=1)
def _kernels():
    inter, cons = compiled_interaction()
    return (_jit_rebound(_loop_source, _interaction=inter),
            _jit_rebound(_mass_history_source, _consumption_rate=cons))


def _loop_source(j0, j1, n, apply, band, m0, f_p, f_c, loaded, p, mu_clean, rail,
                 kept, kptr, out_mu, out_rail, out_wheel, summaries,
                 mu_sum, mu_min, mu_end, cons, off, acc):
    # acc = [consumed, its compensation, carried, its compensation]: Kahan sums,
    # so the mass ledger closes to round-off over millions of interactions (R15)
    consumed, c_comp, carried, w_comp = acc[0], acc[1], acc[2], acc[3]
    for j in range(j0, j1):
        if apply[j]:
            rail[0] += band[j]
        row = -1
        if kptr < kept.size and kept[kptr] == j:
            row = kptr
            kptr += 1
        w = 0.0  # every wheel arrives clean at the applicator (R12)
        for i in range(n):
            if loaded[j]:
                r, w, dm, mu = _interaction(rail[i], w, i + 1.0, m0[j], p, mu_clean,  # noqa: F821
                                            f_p[j], f_c[j])  # (bound by _jit_rebound)
                rail[i] = r
            else:  # an unloaded wheel passes without interacting
                dm = 0.0
                mu = mu_clean
            y = dm - c_comp
            t = consumed + y
            c_comp = (t - consumed) - y
            consumed = t
            if summaries:
                mu_sum[j] += mu
                if mu < mu_min[j]:
                    mu_min[j] = mu
                cons[j] += dm
            if row >= 0:
                out_mu[row, i] = mu
                out_rail[row, i] = rail[i]
                out_wheel[row, i] = w
        if summaries:
            mu_end[j] = mu
            off[j] = w
        y = w - w_comp
        t = carried + y
        w_comp = (t - carried) - y
        carried = t
    acc[0], acc[1], acc[2], acc[3] = consumed, c_comp, carried, w_comp
    return kptr


def _mass_history_source(applied, f_p, f_c, p, m_init, mass, consumed):
    # Eq. 10, R14: m^j + dm^j = m^{j-1} + m_a^j; friction uses the entering mass
    m = m_init
    m0 = 0.0
    for j in range(applied.size):
        if applied[j] > 0.0:
            m += applied[j]
            m0 = applied[j]
        mass[j] = m
        dm = _consumption_rate(m, m0, p, f_p[j], f_c[j])  # noqa: F821 (bound by _jit_rebound)
        consumed[j] = dm
        m -= dm


def field_loop(*args):
    """Run passes j0..j1-1 of the compiled loop; see :func:`torcreep.sim.field.simulate_field`."""
    return _kernels()[0](*args)


def mass_history(*args):
    """The compiled Eq. 10 loop; see :func:`torcreep.sim.twindisc.mass_history`."""
    return _kernels()[1](*args)
