"""Children of the signal tests get Ctrl-C back.

A shell without job control starts an asynchronous command (``make test &``, a CI harness's
background job) with SIGINT ignored, and every process below inherits that; Python then leaves
SIGINT ignored, so a test that sends SIGINT to its child would wait for nothing.
"""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` for a child that must receive SIGINT: its default disposition, not an inherited ignore."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
