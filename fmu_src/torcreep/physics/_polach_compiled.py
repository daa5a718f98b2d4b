"""Polach's creep forces compiled by numba: one loop over the contacts, one pass.

numba compiles the source of :func:`torcreep.physics._polach_formulas.polach_elements`,
a loop calling :func:`torcreep.physics._polach_formulas.polach_forces` for one contact at a
time with the scalar backend; the backend (``MATH``) and the called
functions are rebound to numba-compiled versions by the kernel factory
(:func:`torcreep._kernels.compile_kernel`). There is still one definition of the
formulas: the scalar path, the numpy path, this one and the stiffness all run
:func:`~torcreep.physics._polach_formulas.polach_core`.

Why: the numpy path makes about 76 passes over the arrays (one per array
operation, each with a temporary); the compiled loop makes one, with every
intermediate in registers. Measured in ``bench/bench_polach.py`` (issue 14).

The loop vectorises: LLVM's loop vectoriser runs it four contacts to an
instruction (AVX2; ``<4 x double>`` in the IR, tests/test_polach.py checks
that no call is left in it). For that the loop holds no call: exp and atan are
:func:`torcreep.physics._vmath.vexp` and :func:`~torcreep.physics._vmath.vatan`,
written in arithmetic and selects (<= 1 ulp, like the platform's libm, whose
scalar calls kept the four contacts one after the other: 0.32x the C yardstick
before, issue 22), and every ``where`` is a select. The IEEE operations and
their order are otherwise the scalar path's; results agree with it to the
last bits of exp and atan (tested to 1e-12 of |F|).

The inputs come in three groups (:data:`GROUPS`): the contact's state always as
arrays, the ellipse with the material and Polach's parameters each as floats
when every contact shares them (one kernel per combination, compiled the first
time it is needed). A shared group is loop-invariant, so LLVM computes its terms
(k_psi with its exp, K_m with its square root and division) once, before the
loop, as the C yardstick does. An input shared within a group given per contact
is written out to a buffer of :data:`CHUNK` values, and the contacts are handed
to the kernel a chunk at a time: a length-1 input indexed as
``x[min(i, size - 1)]`` instead kept the loop scalar, at half the speed.

No ``fastmath``: it lets the compiler reorder the arithmetic (issue 14
measured relative errors up to 1 in the field engine). ``error_model="numpy"``:
a division by zero gives inf or nan as in numpy, not an exception.

numba is imported only inside the functions here: importing this module is
cheap, and the FMU's path never calls them (its contacts are scalars, and
:func:`use_compiled` declines small arrays).
"""

from __future__ import annotations

import functools
import math
import types

import numpy as np

from torcreep import _kernels
from torcreep.physics import _polach_formulas as formulas
from torcreep.physics import _vmath

__all__ = ["COMPILED_MIN_CONTACTS", "available", "load", "polach_creep_force", "use_compiled"]

#: Contacts per call from which ``engine="auto"`` takes the compiled path.
#: Measured on the 2-core machine (CPU time; bench/bench_polach.py prints the
#: rates at these sizes and the first-call costs): at 20 000
#: contacts a call costs ~2 ms with numpy and ~1 ms compiled, at 50 000 ~5.3
#: and ~2 ms; both ~0.1 ms for a handful of contacts. The first compiled call of a
#: process loads the kernel from numba's cache: ~0.04 s where numba already runs
#: (the field engine, the diagnosis), ~1 s in a fresh interpreter (numba's import
#: and start-up), 2-3 s once when the cache is cold. So mid-size calls pay back
#: the load within some tens of calls, and small ones (the explorer, field
#: summaries, the FMU's scalar traffic) never load numba. [-]
COMPILED_MIN_CONTACTS = 20_000

#: Contacts per kernel call: shared inputs are written out to buffers of this
#: length (16 inputs x 128 kB at most, within the L2 cache); flat from 8192 to
#: 65536 in bench/bench_polach.py. [-]
CHUNK = 16384

#: The inputs in three groups, each passed to the kernel as arrays of the contacts or as
#: floats all contacts share (one kernel per combination, compiled when first needed):
#: the contact's state, the ellipse and material, Polach's parameters.
GROUPS = (("Q", "v", "cx", "cy", "spin"), ("a", "b", "c11", "c22", "c23", "G"),
          ("mu0", "kA", "kS", "A", "B"))


def available() -> bool:
    """True if numba is installed (found without importing it)."""
    return _kernels.available()


def use_compiled(n_contacts: int) -> bool:
    """Whether ``engine="auto"`` compiles: numba installed and at least
    :data:`COMPILED_MIN_CONTACTS` contacts.

    The choice depends on the call alone, not on what ran before, so a call
    gives the same bits whenever it is made.
    """
    return n_contacts >= COMPILED_MIN_CONTACTS and available()


def _compile(func, *, inline="never", signature=None, cache=True, **bind):
    """The kernel factory's numba function of ``func`` with the globals ``bind`` replaced."""
    return _kernels.compile_kernel(func, bind, signature=signature, cache=cache,
                                   error_model="numpy", nogil=True, inline=inline)


def _element(x, i):
    """:func:`~torcreep.physics._polach_formulas.element`, as the compiled loop binds it.

    numba compiles it by the type of ``x`` (:func:`_element_overload`): ``x[i]`` for an
    array, ``x`` for a float. Defined here, so that the loop's cache tag covers this file.
    """
    return formulas.element(x, i)


@functools.lru_cache(maxsize=1)
def _element_overload():
    from numba import types as nt
    from numba.extending import overload

    @overload(_element, inline="always")
    def _ov(x, i):
        if isinstance(x, nt.Array):
            return lambda x, i: x[i]
        if isinstance(x, nt.Float):
            return lambda x, i: x
    return _element


@functools.lru_cache(maxsize=None)
def _kernel(shared=(False, True, True)):
    """The compiled :func:`~torcreep.physics._polach_formulas.polach_elements` (compiled or
    loaded once), for the :data:`GROUPS` shared as floats (True) or given per contact."""
    return build_kernel(shared)


def build_kernel(shared, cache=True):
    """Compile :func:`~torcreep.physics._polach_formulas.polach_elements` for ``shared``
    (see :func:`_kernel`); ``cache=False`` compiles afresh (its code can be inspected)."""
    from numba import types as nt

    # the scalar backend as numba sees it: a module whose attributes it resolves
    # at compile time (sqrt numba's own, abs a builtin, exp and atan from arithmetic,
    # so that the loop has no call and vectorises)
    xp = types.ModuleType("torcreep_polach_numba_backend")
    xp.sqrt, xp.abs = math.sqrt, abs
    xp.exp, xp.atan = _vmath.compiled(), _vmath.compiled_atan()
    xp.where = _compile(formulas.where_scalar, inline="always")
    core = _compile(formulas.polach_forces, inline="always",
                    force_terms=_compile(formulas.force_terms, inline="always"),
                    polach_core=_compile(formulas.polach_core, inline="always"))
    x_in = nt.Array(nt.float64, 1, "C", readonly=True)  # writable arrays convert to it
    x_out = nt.Array(nt.float64, 1, "C")
    kinds = [nt.float64 if s else x_in for s, g in zip(shared, GROUPS) for _ in g]
    sig = nt.void(*kinds, x_out, x_out)
    return _compile(formulas.polach_elements, signature=sig, cache=cache, MATH=xp,
                    polach_forces=core, element=_element_overload())


def load() -> None:
    """Compile the kernel, or load it from numba's cache (no contacts evaluated).

    The kernel of one ellipse and one parameter set (arrays of contacts); the other
    combinations of :data:`GROUPS` load at their first call.
    """
    _kernel()


def _flat_inputs(values):
    """The inputs as 1-D float64 arrays of length 1 or n, and the broadcast shape."""
    arrays = [np.asarray(x, dtype=float) for x in values]
    shape = np.broadcast_shapes(*(x.shape for x in arrays))
    flat = []
    for x in arrays:
        if x.size == 1:
            x = x.reshape(1)
        elif x.shape != shape:  # broadcast along some axis: materialise it
            x = np.broadcast_to(x, shape)
        flat.append(np.ascontiguousarray(x).reshape(-1))
    return flat, shape


def polach_creep_force(Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                       params, *, threads=1, out=None):
    """Polach's creep forces on the wheel, arrays of contacts, compiled (unchecked).

    Same parameters, units and results as
    :func:`torcreep.physics.polach.polach_creep_force_vec` (which validates and
    then calls this); every argument, and every field of ``params``, broadcasts.

    Parameters
    ----------
    threads : int
        Threads that share the contacts (the kernel releases the GIL). [-]
    out : (ndarray, ndarray), optional
        Contiguous float64 arrays of the broadcast size to write Fx and Fy into (a
        caller that reuses them saves the fresh pages of two new arrays per call). [N]

    Returns
    -------
    (Fx, Fy) : tuple of ndarray
        Force of the rail on the wheel, opposing the creepage; ``out`` reshaped to the
        broadcast shape if given. [N]
    """
    p = params
    flat, shape = _flat_inputs((Q, v, cx, cy, spin, a, b, c11, c22, c23, G,
                                p.mu0, p.kA, p.kS, p.A, p.B))
    n = math.prod(shape)
    Fx, Fy = (np.empty(n), np.empty(n)) if out is None else (x.reshape(n) for x in out)
    if n == 0:
        return Fx.reshape(shape), Fy.reshape(shape)
    c = min(n, CHUNK)
    # a group all of whose inputs are shared goes in as floats (LLVM computes its terms once,
    # before the loop); otherwise each shared input of it as a buffer of one chunk's worth
    ellipse, params = (all(x.size == 1 for x in flat[j:k]) for j, k in ((5, 11), (11, 16)))
    shared = (False, ellipse, params)  # the contact's state: arrays always
    kernel = _kernel(shared)
    as_float = [s for s, g in zip(shared, GROUPS) for _ in g]
    inputs = [float(x[0]) if f else x if x.size == n else np.full(c, x[0])
              for f, x in zip(as_float, flat)]

    def run(j0):
        j1 = min(n, j0 + c)
        kernel(*(x if f else x[j0:j1] if x.size == n else x[:j1 - j0]
                 for f, x in zip(as_float, inputs)), Fx[j0:j1], Fy[j0:j1])

    starts = range(0, n, c)
    threads = max(1, min(int(threads), len(starts)))
    if threads == 1:
        for j0 in starts:
            run(j0)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(run, starts))
    return Fx.reshape(shape), Fy.reshape(shape)
