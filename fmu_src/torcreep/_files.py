"""All-or-nothing output folders: write into a temporary folder, move in when complete."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["atomic_output"]


@contextlib.contextmanager
def atomic_output(out):
    """Yield a temporary folder beside ``out``; on success move its files into ``out``.

    On any error the temporary folder is removed and ``out`` is left as it
    was. The list of moved files is available as the context's ``written``
    attribute after the block (``with atomic_output(d) as tmp: ...; tmp.written``).
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = _Tmp(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
            tmp.written.append(out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class _Tmp(type(Path())):
    """A Path with the list of files moved out of it."""

    def __new__(cls, *args):
        obj = super().__new__(cls, *args)
        obj.written = []
        return obj
