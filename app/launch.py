"""The ``xperience`` console entry point: the EGL probe starts before the command's imports.

``app.cli`` imports pybullet, OpenCV, Rerun, scikit-learn and the trees (~3 s on the 2-core
machine). A command that builds simulations first asks :func:`app.egl_probe.egl_available`, whose
child interpreter took ~0.8 s of the run's wall time inside ``build_simulation``; started here, it
runs on the other core while this process imports, and the run only collects its answer.
"""

from __future__ import annotations

import sys

from app.egl_probe import start_probe

#: The sub-commands that build a simulation (and so ask whether EGL draws).
SIMULATING_COMMANDS = frozenset({"run", "bench", "sweep", "coach"})
#: The exit status of a command interrupted by Ctrl-C (as ``app.cli``'s).
EXIT_INTERRUPTED = 130


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] in SIMULATING_COMMANDS:
        start_probe()
    try:
        from app.cli import main as cli_main
    except KeyboardInterrupt:  # Ctrl-C during the imports: nothing was written yet
        print("interrupted before the command started", file=sys.stderr)
        return EXIT_INTERRUPTED
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
