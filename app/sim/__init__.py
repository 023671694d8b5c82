"""PyBullet adapter: the only package that imports pybullet.

- :func:`build_simulation` / :class:`Simulation`: scene + robot ports + ground truth, stepped by ``advance``.
- ``Simulation.robot`` implements :class:`behaviours.ports.Robot`.
- ``Simulation.evaluation`` (:class:`GroundTruth`) is for summaries, the recorder and tests only.
"""

from app.sim.banner import quiet_import

quiet_import("pybullet")  # before any module below imports it: its banner would precede the command's output

from app.sim.evaluation import CaptureGroundTruth, GroundTruth, ObjectPose, ObjectShape
from app.sim.factory import build_simulation
from app.sim.simulation import Simulation

__all__ = ["Simulation", "build_simulation", "GroundTruth", "ObjectPose", "ObjectShape", "CaptureGroundTruth"]
