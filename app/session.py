"""What a run of a world shares with coaching and the studies: its output paths, its scene context, its idle posture.

- :func:`recording_path` and :func:`summary_path_for`: where a run writes (``recordings/<world>.rrd``
  and ``<out>.summary.json`` beside it);
- :func:`task_context`: what the robot is told about the scene (the tunables, where the table top is);
- :func:`hold_home_posture`: each arm's idle controller;
- :func:`object_shapes`: how the recorder draws the world's objects;
- :func:`partner_prior` and :func:`store_partner_experience`: a carry run's partner model, read
  from the experience store before the run and stored after a successful one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from app.experience import ExperienceStore, file_sha256
from app.sim import Simulation
from app.sim.mobile import object_reach_m
from app.telemetry import ObjectShape
from app.world import World
from behaviours.ports import ArmSide
from behaviours.trees import TaskContext
from skills.control.computed_torque import ComputedTorqueController, HoldPosture
from skills.motion.partner_model import PartnerModel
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


def task_context(world: World, partner_prior: PartnerModel | None = None) -> TaskContext:
    """The scene layout the robot is told about: the tunables and where the table top is (and a carry's partner prior)."""
    table = world.table
    extra = {}
    if world.carry is not None:
        extra = {"object_reach_m": object_reach_m(world), "carry_predictive": world.carry.mode == "predictive",
                 "partner_prior": partner_prior}
    return TaskContext(
        params=world.params, table=TableRegion((table.position[0], table.position[1], table.height), table.size), **extra
    )


def partner_prior(world: World) -> tuple[PartnerModel | None, dict[str, Any] | None]:
    """A carry's partner model from the experience store (``[params.prediction]`` ``prior``, ``store_dir``) and where it
    came from (path, revision, SHA-256, evidence, runs); (None, None) when the task is not ``carry``, the prior is off
    or none is stored.

    Raises
    ------
    StorageError
        One line naming the file when the stored model is damaged.
    """
    p = world.params.prediction
    if world.task.name != "carry" or not p.prior:
        return None, None
    found = ExperienceStore(p.store_dir).load_partner_model()
    return (None, None) if found is None else found


def store_partner_experience(world: World, world_path: Path, root: py_trees.behaviour.Behaviour, status: str,
                             prior: dict[str, Any] | None) -> dict[str, Any] | None:
    """After a successful carry with ``learn`` on, store what its partner model learned (from ``prior`` on) as the next
    revision of ``partner_model``; what was stored (path, revision, SHA-256, evidence, runs), or None."""
    p = world.params.prediction
    session = getattr(root, "session", None)
    if world.task.name != "carry" or not p.learn or status != "SUCCESS" or session is None:
        return None
    model = session.predictor.experience()
    if model.evidence_s <= 0:
        return None
    world_sha = file_sha256(world_path) if Path(world_path).is_file() else None
    config = {"world": str(world_path), "world_sha256": world_sha, "seed": world.seed,
              "prior": None if prior is None else {k: prior[k] for k in ("revision", "sha256")},
              "params": {"prediction": p.model_dump()}}
    return ExperienceStore(p.store_dir).save_partner_model(model, config)
