"""What a run of a world shares with coaching and the studies: its output paths, its scene context, its idle posture.

- :func:`recording_path` and :func:`summary_path_for`: where a run writes (``recordings/<world>.rrd``
  and ``<out>.summary.json`` beside it);
- :func:`task_context`: what the robot is told about the scene (the tunables, where the table top is);
- :func:`hold_home_posture`: each arm's idle controller;
- :func:`object_shapes`: how the recorder draws the world's objects.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.sim import Simulation
from app.sim.mobile import object_reach_m
from app.telemetry import ObjectShape
from app.world import World
from behaviours.ports import ArmSide
from behaviours.trees import TaskContext
from skills.control.computed_torque import ComputedTorqueController, HoldPosture
from skills.vision.segmentation import TableRegion

RECORDINGS_DIR = Path("recordings")
RECORDING_SUFFIX = ".rrd"
SUMMARY_SUFFIX = ".summary.json"


def recording_path(world_path: str | Path, out: str | Path | None = None) -> Path:
    """``out`` with ``.rrd`` appended when missing; by default ``recordings/<world stem>.rrd``."""
    recording = Path(out) if out is not None else RECORDINGS_DIR / f"{Path(world_path).stem}{RECORDING_SUFFIX}"
    if recording.suffix != RECORDING_SUFFIX:
        recording = recording.with_name(recording.name + RECORDING_SUFFIX)
    return recording


def summary_path_for(recording: Path) -> Path:
    """``recordings/x.rrd`` → ``recordings/x.summary.json``."""
    return recording.with_suffix("").with_name(recording.with_suffix("").name + SUMMARY_SUFFIX)


def object_shapes(world: World) -> dict[str, ObjectShape]:
    """How the recorder draws each object of the world file."""
    shapes = {}
    for obj in world.objects:
        if obj.shape == "box":
            shapes[obj.name] = ObjectShape.box(obj.size, obj.color)
        else:
            shapes[obj.name] = ObjectShape.cylinder(obj.radius, obj.height, obj.color)
    return shapes


def hold_home_posture(sim: Simulation, world: World) -> None:
    """Give each arm a computed-torque controller holding its home posture (the idle behaviour)."""
    homes = {ArmSide.LEFT: world.robot.home_left, ArmSide.RIGHT: world.robot.home_right}
    for side, arm in sim.robot.arms.items():
        arm.set_controller(ComputedTorqueController(arm.dynamics, HoldPosture(np.array(homes[side])), world.params.control))


def task_context(world: World) -> TaskContext:
    """The scene layout the robot is told about: the tunables and where the table top is."""
    table = world.table
    extra = {}
    if world.carry is not None:
        extra = {"object_reach_m": object_reach_m(world), "carry_predictive": world.carry.mode == "predictive"}
    return TaskContext(
        params=world.params, table=TableRegion((table.position[0], table.position[1], table.height), table.size), **extra
    )
