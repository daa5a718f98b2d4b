"""Warnings recorded per scenario, one thread at a time.

A study records the warnings of each scenario in its row (``warnings`` column).
:func:`warnings.catch_warnings` changes the interpreter's global warning state, so two
threads recording at once (the worker threads of an in-process Dask cluster,
torcreep.studies.sweep) would each restore the other's state and see the other's
warnings. Every recording of a study goes through :func:`recorded`, which holds one
process-wide lock while it records: the checks and set-up that warn run one thread at
a time (they hold Python's lock anyway), the compiled kernels, which release it and
never warn, run outside.
"""

from __future__ import annotations

import contextlib
import threading
import warnings

__all__ = ["recorded", "first_lines"]

_LOCK = threading.RLock()


@contextlib.contextmanager
def recorded():
    """``warnings.catch_warnings(record=True)`` with every warning shown ("always"),
    holding the process-wide lock; yields the list the warnings are appended to."""
    with _LOCK, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def first_lines(caught) -> set:
    """The first line of each recorded warning's message."""
    return {str(w.message).splitlines()[0] for w in caught}
