"""PyBullet adapter: the only package that imports pybullet.

- :func:`build_simulation` / :class:`Simulation`: scene + robot ports + ground truth, stepped by ``advance``.
- ``Simulation.robot`` implements :class:`behaviours.ports.Robot`.
- ``Simulation.evaluation`` (:class:`GroundTruth`) is for summaries, the recorder and tests only.
"""

import ctypes
import os as _os
import sys as _sys


def _import_pybullet_quietly() -> None:
    """Import pybullet with its C-level "pybullet build time" banner kept off standard output.

    The CLI's standard output is for results people pipe into other tools.
    """
    _sys.stdout.flush()
    saved = _os.dup(1)
    devnull = _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 1)
        import pybullet  # noqa: F401

        ctypes.CDLL(None).fflush(None)  # the banner sits in C's stdio buffer until flushed
    finally:
        _os.dup2(saved, 1)
        _os.close(saved)
        _os.close(devnull)


_import_pybullet_quietly()

from app.sim.evaluation import CaptureGroundTruth  # noqa: E402, GroundTruth, ObjectPose, ObjectShape
from app.sim.simulation import Simulation, build_simulation  # noqa: E402

__all__ = ["Simulation", "build_simulation", "GroundTruth", "ObjectPose", "ObjectShape", "CaptureGroundTruth"]
