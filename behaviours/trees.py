"""Tree factories: one plain ``create_<task>_tree`` function per task, built without a simulator.

Each factory takes the task's :class:`TaskContext` (the world's tunables and the scene layout the
robot is told about, never object ground truth) and returns the root. Ports are connected later by
``root.setup(robot=..., recorder=...)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import py_trees

from behaviours.carry import create_carry_tree as _carry_tree
from behaviours.carry import create_guide_tree as _guide_tree
from behaviours.explore import create_explore_subtree
from behaviours.gaze import create_look_subtree
from behaviours.params import TaskParams
from behaviours.reach import create_reach_tree as _reach_tree
from behaviours.recognize import create_recognize_subtree
from skills.motion.partner_model import PartnerModel
from skills.vision.segmentation import TableRegion


@dataclass(frozen=True)
class TaskContext:
    """What a task tree is built from.

    Attributes
    ----------
    params : TaskParams
        All tunables of the world.
    table : TableRegion
        Where the table top is: the scene layout the robot is told (objects on it are unknown).
    object_reach_m : float
        ``carry``: how far ahead of the hands the partner holds the carried object, m (the object's
        length the robot is told).
    carry_predictive : bool
        ``carry``: lead when the partner's motion is predictable (else always follow).
    partner_prior : PartnerModel or None
        ``carry``: the partner model learned in earlier runs the predictor starts from (None: none).
    """

    params: TaskParams = field(default_factory=TaskParams)
    table: TableRegion = TableRegion((0.62, 0.0, 0.72), (0.6, 1.0))
    object_reach_m: float = 1.12
    carry_predictive: bool = True
    partner_prior: PartnerModel | None = None


def create_look_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``look``: find the object nearest the table centre, fixate it within the gaze tolerance, locate it."""
    p = context.params
    return create_look_subtree("Look", context.table, p.look, p.gaze, p.segmentation, p.stereo)


def create_carry_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``carry``: carry a long object with a partner, following its pull or leading on a prediction of it."""
    p = context.params
    return _carry_tree(p.admittance, p.prediction, p.carry, p.control, context.object_reach_m, context.carry_predictive,
                       context.partner_prior)


def create_guide_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``guide``: whole-body kinesthetic guiding — forces on the hands move arms, waist and base."""
    p = context.params
    return _guide_tree(p.whole_body, p.carry, p.control)


def create_reach_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``reach``: reach and grasp an object with the side's coached primitive, compliant and regenerating when pushed."""
    return _reach_tree(context.params, context.table)


def create_explore_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``explore``: learn the largest object hypothesis by pushing it with one arm or the other, verifying and accumulating."""
    return create_explore_subtree("Explore", context.params, context.table)


def create_recognize_tree(context: TaskContext) -> py_trees.behaviour.Behaviour:
    """Task ``recognize``: segment the object at the focus point (else the largest hypothesis) by pushing, classify it after every push."""
    return create_recognize_subtree("Recognize", context.params, context.table)


TREE_FACTORIES: dict[str, Callable[[TaskContext], py_trees.behaviour.Behaviour]] = {
    "explore": create_explore_tree,
    "recognize": create_recognize_tree,
    "look": create_look_tree,
    "carry": create_carry_tree,
    "guide": create_guide_tree,
    "reach": create_reach_tree,
}


def create_tree(task: str, context: TaskContext) -> py_trees.behaviour.Behaviour:
    """The root of ``task``'s tree; raises ``ValueError`` naming the known tasks otherwise."""
    try:
        factory = TREE_FACTORIES[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}, expected one of {', '.join(sorted(TREE_FACTORIES))}") from None
    return factory(context)
