"""Turn SIGTERM into an orderly shutdown so a recording gets its footer.

A Rerun 0.41 file cut off by SIGTERM's default action lacks its footer and fails
``rerun rrd verify``. :func:`install_termination_handler` replaces that default: on the signal it
calls an optional callback (e.g. ``recorder.close``) and raises :class:`SystemExit`, so ``finally``
blocks and ``with`` blocks unwind as on a normal exit.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable, Iterable

__all__ = ["install_termination_handler", "raise_if_requested", "restore_handlers", "TerminationRequested"]

#: Signals received by a handler of :func:`install_termination_handler` and not yet acted on.
_REQUESTED: list[int] = []


def raise_if_requested() -> None:
    """Raise :class:`TerminationRequested` for a signal whose handler's exception was swallowed.

    A signal handler's exception raised while the interpreter runs a ``__del__`` (rerun's
    ``RecordingStream.__del__``, measured) is printed as "Exception ignored" and lost; a loop that
    calls this every iteration still stops.
    """
    if _REQUESTED:
        signum = _REQUESTED.pop()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise TerminationRequested(signum)


class TerminationRequested(SystemExit):
    """Raised in the main thread when a termination signal arrives; exit status 128 + signum."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum


def install_termination_handler(
    callback: Callable[[], None] | None = None,
    signals: Iterable[int] = (signal.SIGTERM,),
) -> dict[int, object]:
    """Install a handler for ``signals`` (SIGTERM by default) in the main thread.

    On the first signal it runs ``callback`` (errors are swallowed: shutdown must proceed) and
    raises :class:`TerminationRequested` (a ``SystemExit``); a repeated signal during shutdown is
    ignored. Returns the previous handlers, for :func:`restore_handlers`.
    """
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("install_termination_handler must be called from the main thread")
    state = {"fired": False}

    def handler(signum: int, frame: object) -> None:
        if state["fired"]:
            return
        state["fired"] = True
        _REQUESTED.append(signum)  # if the raise below lands in a __del__ and is swallowed, raise_if_requested() repeats it
        if callback is not None:
            try:
                callback()
            except Exception:
                pass
        raise TerminationRequested(signum)

    def interrupt(signum: int, frame: object) -> None:  # Ctrl-C as before, but remembered like SIGTERM
        _REQUESTED.append(signum)  # a KeyboardInterrupt swallowed in a __del__ (seen once) is raised again
        raise KeyboardInterrupt

    previous: dict[int, object] = {}
    for sig in signals:
        previous[int(sig)] = signal.signal(sig, handler)
    if int(signal.SIGINT) not in previous and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[int(signal.SIGINT)] = signal.signal(signal.SIGINT, interrupt)
    return previous


def restore_handlers(previous: dict[int, object]) -> None:
    """Put back handlers returned by :func:`install_termination_handler`."""
    for sig, old in previous.items():
        signal.signal(sig, old if old is not None else signal.SIG_DFL)  # type: ignore[arg-type]
    _REQUESTED.clear()
