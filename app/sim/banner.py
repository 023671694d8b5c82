"""Import pybullet without its banner.

``import pybullet`` prints ``pybullet build time: ...`` through C's stdio onto standard error
(descriptor 2, measured), so a command's one-line error read as two lines. :func:`quiet_import`
points descriptors 1 and 2 at ``/dev/null`` for the import and flushes C's buffers there before
putting them back. ``app/sim/__init__`` calls it before any of its modules imports pybullet.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import sys
from types import ModuleType


def quiet_import(name: str = "pybullet") -> ModuleType:
    """``importlib.import_module(name)`` with descriptors 1 and 2 silenced (a no-op once the module is loaded)."""
    if name in sys.modules:
        return sys.modules[name]
    sys.stdout.flush()
    sys.stderr.flush()
    libc = ctypes.CDLL(None)
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        return importlib.import_module(name)
    finally:
        libc.fflush(None)  # whatever C buffered goes to /dev/null, not to the restored descriptors
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
