"""One source of the equations, several backends: a function re-bound to other globals.

The physics is written once against numpy (:mod:`torcreep.physics.tor`,
:mod:`torcreep.physics.polach`). The scalar twins (:mod:`torcreep.physics._scalar`,
``np`` bound to :mod:`math`) and the numba kernels (:mod:`torcreep.sim._fastloop`,
:mod:`torcreep.sim._wavefront`, :mod:`torcreep.physics._polach_compiled`) run that same
code with some of its global names bound to something else. This module is that one
mechanism. Standard library only (the FMU path uses it); numba is imported only by
:func:`jit_rebound`.
"""

from __future__ import annotations

import types

__all__ = ["rebound", "jit_rebound", "source_tag"]


def rebound(func, globals_: dict, qualname: str | None = None):
    """A copy of ``func`` whose global names resolve in ``globals_``.

    Parameters
    ----------
    func : function
        The original; its code, defaults, closure, keyword defaults and docstring are kept.
    globals_ : dict
        The globals the copy sees (the caller builds it, usually from ``func.__globals__``).
    qualname : str, optional
        The copy's qualified name (numba keys its on-disk cache by it); ``func``'s by default.
    """
    clone = types.FunctionType(func.__code__, globals_, func.__name__, func.__defaults__,
                               func.__closure__)
    clone.__qualname__ = func.__qualname__ if qualname is None else qualname
    clone.__kwdefaults__ = func.__kwdefaults__
    clone.__doc__ = func.__doc__
    return clone


def jit_rebound(func, compiled: dict, tag: str | None = None, signature=None, **options):
    """numba-compile ``func`` with the globals ``compiled`` replaced.

    ``tag`` (appended to the qualified name) keeps numba's cache entries of different
    builds or source versions apart; ``signature`` compiles eagerly; ``options`` go to
    ``numba.njit`` as they are.
    """
    import numba

    clone = rebound(func, {**func.__globals__, **compiled},
                    None if tag is None else f"{func.__qualname__}__{tag}")
    if signature is not None:
        return numba.njit(signature, **options)(clone)
    return numba.njit(**options)(clone)


def source_tag(*objects) -> str:
    """A short hash of the sources of ``objects``: numba's cache does not notice when a
    called function's file changes, so each version gets its own cache entries (through
    the qualified name). Without source files (a frozen install) the package version."""
    import hashlib
    import inspect

    h = hashlib.sha256()
    try:
        for obj in objects:
            h.update(inspect.getsource(obj).encode())
    except OSError:
        from torcreep import __version__

        h.update(__version__.encode())
    return h.hexdigest()[:12]
