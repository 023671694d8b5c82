"""Files the project writes: always atomically (a temporary file in the same folder, then a rename).

A crash or a signal leaves either the old file or the new one, never half of one. Beside the
writers, the pieces every writer shares:

- the two error families the command line maps to exit statuses: :class:`InputError` (bad input
  found before anything was written, exit 2) and :class:`StorageError` (the store or the disk
  failed, exit 3), each carrying a one-line message for the user;
- :class:`PathLock`, an exclusive ``flock`` on ``<path>.lock`` so that two processes never write the
  same output (a run's recording, a skill of the experience store) at once;
- :func:`check_writable_dir`, asked before minutes of work rather than after;
- :func:`deferred_signals`, which holds SIGTERM and SIGINT back while a group of files is replaced,
  so a signal never leaves half of the group new;
- :func:`public_file_mode`: every file written is ``0666 & ~umask`` (``0644`` under the usual umask),
  like any file ``open()`` creates, though ``mkstemp`` creates ``0600``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import signal
import tempfile
import threading
from pathlib import Path
from typing import Any, Iterator

import numpy as np

LOCK_SUFFIX = ".lock"
#: Errors of the disk rather than of the program: no space, file too large, quota, read-only, I/O.
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EIO})


class InputError(ValueError):
    """Bad input found before anything was written; ``str(error)`` is the one-line message (exit status 2)."""


class StorageError(RuntimeError):
    """The experience store or the disk failed (damaged file, no space, read-only); one-line message (exit status 3)."""


def public_file_mode() -> int:
    """``0666`` less the process's umask: the mode ``open()`` would give a new file."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_output(path: Path, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[Any]:
    """A handle on a temporary file beside ``path``, renamed to ``path`` when the block ends without error."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, public_file_mode())
        with os.fdopen(fd, mode, encoding=None if "b" in mode else encoding) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())  # the rename must not publish a file whose data is still in flight
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file in the same folder and a rename."""
    with atomic_output(Path(path)) as handle:
        json.dump(data, handle, indent=2, sort_keys=True, default=_json_default)
        handle.write("\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def describe_os_error(error: OSError) -> str:
    """``strerror: filename`` of an OSError, on one line (``[Errno 28] No space left on device: 'x'`` style without the number)."""
    reason = error.strerror or (errno.errorcode.get(error.errno or 0) if error.errno else None) or str(error)
    return f"{reason}: {error.filename}" if error.filename else reason


def check_writable_dir(folder: Path) -> None:
    """Create ``folder`` if needed and write, then remove, a probe file in it; OSError when that fails."""
    folder.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=folder)
    os.close(fd)
    os.unlink(probe)


class LockHeld(Exception):
    """Another process holds the lock; ``holder`` is what it wrote into the lock file (its pid)."""

    def __init__(self, path: Path, holder: str) -> None:
        super().__init__(f"{path} is locked by process {holder or '?'}")
        self.path, self.holder = path, holder


class PathLock:
    """An exclusive advisory lock on ``<path>.lock`` (``fcntl.flock``), held from :meth:`acquire` to :meth:`release`.

    The lock file holds the holder's pid and is removed on release. Removing it is safe because
    :meth:`acquire` re-checks, once it holds the lock, that the file it locked is still the one at the
    path (a process that opened the old file before it was removed retries on the new one). The
    kernel drops the lock when its holder dies, even by SIGKILL: a stale lock file never blocks.

    Parameters
    ----------
    path : Path
        The output guarded; the lock file is ``path`` with ``.lock`` appended.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + LOCK_SUFFIX)
        self._fd: int | None = None

    def acquire(self, wait: bool = False) -> "PathLock":
        """Take the lock; :class:`LockHeld` if another process has it and ``wait`` is false (else block until it is free)."""
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, public_file_mode())
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
                os.close(fd)
                raise LockHeld(self.lock_path, holder) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the holder removed the file we locked: lock the one at the path now
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (idempotent)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            self.lock_path.unlink(missing_ok=True)
        finally:
            os.close(fd)

    def __enter__(self) -> "PathLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


@contextlib.contextmanager
def deferred_signals(signals: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)) -> Iterator[None]:
    """Hold ``signals`` back for the block (a group of files replaced together); deliver them after it.

    A signal arriving inside the block is remembered and re-raised to the handler that was in place
    once the block ends, so an orderly shutdown still happens, just not half-way through the group.
    Outside the main thread (where handlers cannot be set) the block runs unguarded.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: pending.append(signum)) for sig in signals}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)
