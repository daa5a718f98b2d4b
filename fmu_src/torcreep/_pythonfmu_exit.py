"""Shut PythonFMU's embedded Python down in the right order at process exit (Linux).

Why
---
PythonFMU 0.7's binary (``PySlaveInstance.cpp``) keeps its interpreter owner
in a global ``std::shared_ptr<PyState> pyState`` and releases it twice at
exit: once by the global's C++ static destructor (registered with
``__cxa_atexit`` when the library is loaded) and once more by
``__attribute__((destructor)) onLibraryUnload()``, which calls the exported
``finalizePythonInterpreter()`` (``pyState = nullptr``). The library holds
C++ ``STB_GNU_UNIQUE`` symbols, so glibc never unloads it on ``dlclose``
and both run at ``exit()``, in that order: ``exit`` runs the ``__cxa_atexit``
list (the static destructor frees the ``make_shared`` block: the PyState,
and Python's shutdown on PyState's worker thread) before ``_dl_fini`` runs
the library destructors, and then ``finalizePythonInterpreter`` finds the
destroyed ``shared_ptr`` still pointing at the freed block and decrements its
use count there (``lock xadd`` on freed heap memory). Whether the process
then dies depends on where malloc put the freed block: in the unsorted bin
the decrement corrupts the bin's list and the next ``free`` aborts
("corrupted double-linked list", "free(): corrupted unsorted chunks"), in
practice inside libgfortran's destructor (``close_units``), the next library
to free memory -- scipy's copy, or numpy's own bundled one. gdb shows the
order: ``~shared_ptr<PyState>`` from ``__run_exit_handlers``, then
``onLibraryUnload`` from ``_dl_fini``, then ``malloc_printerr``; valgrind
reports the invalid access in ``finalizePythonInterpreter`` to a block
freed in ``__run_exit_handlers`` and allocated in ``createInstance``.
C hosts (fmusim, ecos) and Python hosts (fmpy) are all exposed.

What :func:`order_exit` does
----------------------------
It registers the library's own ``finalizePythonInterpreter`` with
``__cxa_atexit``. Handlers run last-registered first, and this one is
registered after the library was loaded (from the slave's ``__init__``), so
it runs before the static destructor: it releases ``pyState`` once, the
intended way (PyState shuts Python down on its worker thread, then the block
is freed), and leaves it null, so that the static destructor and
``onLibraryUnload`` find nothing to release. The library is first marked
``RTLD_NODELETE`` (it is never unloaded anyway), so the handler's code is
still mapped at exit. Once per library file; nothing on other systems, or
if the library is not loaded or has no ``finalizePythonInterpreter``.
"""

from __future__ import annotations

import glob
import os
import sys

__all__ = ["order_exit"]

_registered: set = set()  # library files whose handler is registered


def order_exit(resources: str) -> None:
    """Register PythonFMU's ``finalizePythonInterpreter`` to run early at exit.

    Parameters
    ----------
    resources : str
        The FMU's unzipped ``resources`` folder (``Fmi2Slave.resources``); the
        binary is looked for in ``../binaries/linux64/*.so``.
    """
    if not sys.platform.startswith("linux") or not resources:
        return
    folder = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", "linux64")
    for path in glob.glob(os.path.join(folder, "*.so")):
        key = os.path.realpath(path)
        if key in _registered:
            continue
        try:
            import ctypes

            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NODELETE | os.RTLD_LAZY)
            handler = ctypes.cast(lib.finalizePythonInterpreter, ctypes.c_void_p)
            register = ctypes.CDLL(None).__cxa_atexit
            register.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            register.restype = ctypes.c_int
        except (OSError, AttributeError):  # not loaded here, or not a PythonFMU binary
            continue
        if register(handler, None, None) == 0:
            _registered.add(key)
