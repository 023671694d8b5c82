"""Looking: find objects, choose one, fixate it in closed loop, locate it. Reused by the exploration task.

Blackboard keys (all absolute, defined in :mod:`behaviours.keys`):

* ``/perception/sightings``: list of :class:`~skills.vision.segmentation.Sighting` of the last detection.
* ``/object/target``: the chosen :class:`Sighting`, kept up to date while tracking.
* ``/object/gaze_error_deg``: angle between the target's image centroid and the optical axis, degrees.
* ``/object/position``: the target's estimated 3-D position in the base frame, (3,), m.
"""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status
from pydantic import Field

from behaviours.keys import OBJECT_GAZE_ERROR as GAZE_ERROR
from behaviours.keys import OBJECT_POSITION as POSITION
from behaviours.keys import OBJECT_TARGET as TARGET
from behaviours.keys import PERCEPTION_SIGHTINGS as SIGHTINGS
from behaviours.perception import nearest_sighting, observe, reacquire
from behaviours.ports import Recorder, Robot, require_ports
from skills.config import ParamGroup
from skills.control.gaze import GazeParams, gaze_step
from skills.vision.segmentation import SegmentationParams, TableRegion, angle_to_axis_deg
from skills.vision.stereo import StereoMatchParams


class LookParams(ParamGroup):
    """The ``look`` task: find the object nearest the table centre, gaze at it, locate it."""

    detect_attempts: int = Field(
        15, ge=1, description="Ticks spent trying to see any object before the task fails."
    )
    min_target_points: int = Field(
        8, ge=1, description="Stereo points a sighting needs to be preferred as the target."
    )
    estimate_frames: int = Field(
        5, ge=1, description="Stereo frames averaged for the final 3-D position estimate."
    )


class _Perceiving(py_trees.behaviour.Behaviour):
    """A behaviour that sees through the robot's stereo camera; ports arrive in ``setup()``."""

    def __init__(self, name: str, table: TableRegion, segmentation: SegmentationParams, stereo: StereoMatchParams) -> None:
        super().__init__(name)
        self.table = table
        self.segmentation = segmentation
        self.stereo = stereo
        self.robot: Robot | None = None
        self.recorder: Recorder | None = None

    def setup(self, **kwargs) -> None:
        self.robot, self.recorder = require_ports(self.name, kwargs, "robot", "recorder")

    def observe(self):
        return observe(self.robot, self.recorder, self.table, self.segmentation, self.stereo)


class GazeAtPoint(py_trees.behaviour.Behaviour):
    """Turn the head until a known point (e.g. the table centre) is within ``tolerance_deg`` of the optical axis.

    The point's direction comes from the head's encoders through the stereo calibration, so no
    image is rendered. SUCCESS when centred, FAILURE if the head's limits or ``timeout_s`` stop it.
    """

    def __init__(self, name: str, point_base: tuple[float, float, float], gaze: GazeParams) -> None:
        super().__init__(name)
        self.point_base = np.asarray(point_base, dtype=float)
        self.gaze = gaze
        self.robot: Robot | None = None
        self._start_s = 0.0

    def setup(self, **kwargs) -> None:
        (self.robot,) = require_ports(self.name, kwargs, "robot")

    def initialise(self) -> None:
        self._start_s = self.robot.clock.now_s()

    def update(self) -> Status:
        cyclops2base = self.robot.stereo.calibration().cyclops2base
        total, horizontal, vertical = angle_to_axis_deg(self.point_base, cyclops2base)
        self.feedback_message = f"error {total:.2f} deg"
        if total <= self.gaze.tolerance_deg:
            return Status.SUCCESS
        if self.robot.clock.now_s() - self._start_s > self.gaze.timeout_s:
            self.feedback_message = f"point not centred within {self.gaze.timeout_s} s"
            return Status.FAILURE
        pan, tilt = self.robot.head.joint_state().position
        self.robot.head.set_target(*gaze_step(pan, tilt, horizontal, vertical, self.gaze, self.robot.head.limits()))
        return Status.RUNNING


class DetectObjects(_Perceiving):
    """Look until any object is seen: SUCCESS with ``/perception/sightings``, FAILURE after ``attempts`` ticks."""

    def __init__(
        self, name: str, table: TableRegion, segmentation: SegmentationParams, stereo: StereoMatchParams, attempts: int
    ) -> None:
        super().__init__(name, table, segmentation, stereo)
        self.attempts = attempts
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(SIGHTINGS, access=Access.WRITE)
        self._tries = 0

    def initialise(self) -> None:
        self._tries = 0

    def update(self) -> Status:
        self._tries += 1
        sightings = self.observe().sightings
        if sightings:
            self.blackboard.set(SIGHTINGS, sightings)
            self.feedback_message = f"{len(sightings)} objects"
            return Status.SUCCESS
        self.feedback_message = f"nothing seen ({self._tries}/{self.attempts})"
        return Status.FAILURE if self._tries >= self.attempts else Status.RUNNING


class SelectNearest(py_trees.behaviour.Behaviour):
    """Choose the sighting nearest a reference point on the table (planar distance) as ``/object/target``.

    Sightings of at least ``min_points`` points are preferred: a handful of points is often a
    fragment of an object that the next frame does not show again.
    """

    def __init__(self, name: str, reference_base: tuple[float, float, float], min_points: int) -> None:
        super().__init__(name)
        self.reference_base = np.asarray(reference_base, dtype=float)
        self.min_points = min_points
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(SIGHTINGS, access=Access.READ)
        self.blackboard.register_key(TARGET, access=Access.WRITE)

    def update(self) -> Status:
        sightings = self.blackboard.get(SIGHTINGS) if self.blackboard.exists(SIGHTINGS) else []
        target = nearest_sighting(sightings, self.reference_base, planar=True, min_points=self.min_points)
        if target is None:
            self.feedback_message = "no sightings"
            return Status.FAILURE
        self.blackboard.set(TARGET, target)
        self.feedback_message = "target at " + np.array2string(target.position_base, precision=3)
        return Status.SUCCESS


class GazeAt(_Perceiving):
    """Turn the head until ``/object/target`` is within ``tolerance_deg`` of the optical axis.

    Each tick it captures, re-finds the target (the sighting with a point nearest its last
    position, within ``track_radius_m``), measures the angle of the target's image centroid from the cyclopean
    optical axis and commands the head. SUCCESS after ``settle_ticks`` centred ticks in a row;
    FAILURE after ``lost_ticks`` ticks without the target or after ``timeout_s``.

    ``by_place`` (``ExploreParams.gaze_by_place``): a frame without the target steers the head towards the
    target's last centroid instead (the object stands still while the head turns) and counts as centred when that
    place is; the target is kept, ``lost_ticks`` such frames in a row still fail.
    """

    def __init__(
        self, name: str, gaze: GazeParams, table: TableRegion, segmentation: SegmentationParams, stereo: StereoMatchParams,
        anchored: bool = False, by_place: bool = False,
    ) -> None:
        super().__init__(name, table, segmentation, stereo)
        self.gaze = gaze
        self.anchored = anchored  # re-find the target as it was when the gaze began (perception.reacquire_anchored)
        self.by_place = by_place  # a frame without the target: steer to its last place (an object of few, flickering points)
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(TARGET, access=Access.WRITE)
        self.blackboard.register_key(GAZE_ERROR, access=Access.WRITE)
        self._start_s = 0.0
        self._lost = 0
        self._centred = 0
        self._anchor = None

    def initialise(self) -> None:
        self._start_s = self.robot.clock.now_s()
        self._lost = 0
        self._centred = 0
        self._anchor = self.blackboard.get(TARGET) if self.anchored and self.blackboard.exists(TARGET) else None

    def update(self) -> Status:
        if not self.blackboard.exists(TARGET):
            self.feedback_message = "no target chosen"
            return Status.FAILURE
        if self.robot.clock.now_s() - self._start_s > self.gaze.timeout_s:
            self.feedback_message = f"not centred within {self.gaze.timeout_s} s"
            return Status.FAILURE
        observation = self.observe()
        previous = self.blackboard.get(TARGET)
        target = reacquire(observation.sightings, previous, self.gaze.track_radius_m, self._anchor)
        if target is None:
            self._lost += 1
            self.feedback_message = f"target lost ({self._lost}/{self.gaze.lost_ticks})"
            if self._lost >= self.gaze.lost_ticks:
                return Status.FAILURE
            if not self.by_place:
                self._centred = 0
                return Status.RUNNING
            target = previous  # by its last place: the object stands still while the head turns
            self.feedback_message += ": by its last place"
        else:
            self._lost = 0
            self.blackboard.set(TARGET, target)
        total, horizontal, vertical = angle_to_axis_deg(target.centroid_base, observation.frame.calibration.cyclops2base)
        self.blackboard.set(GAZE_ERROR, total)
        self.recorder.log_scalar("gaze/error_deg", total)
        self.feedback_message = f"error {total:.2f} deg" if not self._lost else f"{self.feedback_message}, error {total:.2f} deg"
        if total <= self.gaze.tolerance_deg:
            self._centred += 1
            if self._centred >= self.gaze.settle_ticks:
                return Status.SUCCESS
            return Status.RUNNING
        self._centred = 0
        pan, tilt = self.robot.head.joint_state().position
        self.robot.head.set_target(*gaze_step(pan, tilt, horizontal, vertical, self.gaze, self.robot.head.limits()))
        return Status.RUNNING


class EstimatePosition(_Perceiving):
    """The median over ``frames`` captures of the target's stereo points, into ``/object/position``.

    The median of the points is robust to the odd mismatch and to a blob that holds two faces of
    one object; it marks the centre of the visible textured surface.
    """

    def __init__(
        self,
        name: str,
        frames: int,
        gaze: GazeParams,
        table: TableRegion,
        segmentation: SegmentationParams,
        stereo: StereoMatchParams,
    ) -> None:
        super().__init__(name, table, segmentation, stereo)
        self.frames = frames
        self.gaze = gaze
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(TARGET, access=Access.WRITE)
        self.blackboard.register_key(POSITION, access=Access.WRITE)
        self._positions: list[np.ndarray] = []
        self._misses = 0

    def initialise(self) -> None:
        self._positions = []
        self._misses = 0

    def update(self) -> Status:
        if not self.blackboard.exists(TARGET):
            self.feedback_message = "no target chosen"
            return Status.FAILURE
        observation = self.observe()
        target = reacquire(observation.sightings, self.blackboard.get(TARGET), self.gaze.track_radius_m)
        if target is None:
            self._misses += 1
            self.feedback_message = f"target not seen ({self._misses}/{self.gaze.lost_ticks})"
            return Status.FAILURE if self._misses >= self.gaze.lost_ticks else Status.RUNNING
        self.blackboard.set(TARGET, target)
        self._positions.append(target.position_base)
        self.recorder.log_points("object/target", target.points_base, ["object"] * len(target.points_base))
        if len(self._positions) < self.frames:
            self.feedback_message = f"{len(self._positions)}/{self.frames} frames"
            return Status.RUNNING
        position = np.median(np.array(self._positions), axis=0)
        self.blackboard.set(POSITION, position)
        self.feedback_message = "at " + np.array2string(position, precision=3)
        return Status.SUCCESS


def create_look_subtree(
    name: str,
    table: TableRegion,
    look: LookParams,
    gaze: GazeParams,
    segmentation: SegmentationParams,
    stereo: StereoMatchParams,
) -> py_trees.behaviour.Behaviour:
    """Look at the table centre → detect → choose the object nearest it → gaze at that → estimate its position."""
    return py_trees.composites.Sequence(
        name,
        memory=True,
        children=[
            GazeAtPoint("Look at table centre", table.centre_base, gaze),
            DetectObjects("Detect objects", table, segmentation, stereo, look.detect_attempts),
            SelectNearest("Choose nearest to table centre", table.centre_base, look.min_target_points),
            GazeAt("Gaze at target", gaze, table, segmentation, stereo),
            EstimatePosition("Estimate position", look.estimate_frames, gaze, table, segmentation, stereo),
        ],
    )
