"""Exploration by bimanual pushing (seed §2.3; second attached paper §IV-V): the task ``explore``.

The tree::

    Explore (sequence)
    ├ Look at table centre                   GazeAtPoint
    ├ Find hypotheses                        capture, stereo, on-table points, planes/cylinders; the largest
    │                                        (or the largest near ExploreParams.focus_xy_m, none else)
    └ Push until learned                     UntilPushes: SUCCESS once the object moved `pushes` times
      └ One push (sequence)
        ├ Keep object in view (selector)
        │ ├ Gaze at object                   GazeAt (the look task's), target = the object's features
        │ └ Re-gaze (sequence)               look at the table centre, relocate by descriptors, gaze again
        ├ Choose arm                         by the object's side of the target point; reach, table edge
        ├ Push                               the chosen arm's learned skill (MPG query: object x, y)
        ├ Capture                            stereo features after the push (arm back home)
        ├ Verify and accumulate              ObjectModel.update; no motion -> the next hypothesis
        └ Snapshot histograms                accumulated confirmed, visible confirmed, colour

Sensing and pushing come through two injectable objects, given to ``setup()`` as keyword
arguments (tests pass scripted stand-ins): ``explore_perception`` (:class:`ExplorePerception`,
default :class:`StereoExplorePerception` on the robot's cameras) and ``push_skill``
(:class:`PushSkill`, default :class:`LearnedPush`, the coached MPG of each arm read from
``PushParams.skill_store``). The bag-of-features vocabulary comes as ``vocabulary`` or is read
from the same store (``<skill_store>/vocabulary/vocabulary.npz``); without one the snapshots keep
the descriptors and the colour histogram only. The tree's nodes share one :class:`ExploreSession`
(made by the factory, connected in the first node's ``setup()``): learned data is read there,
once, never while ticking.

Blackboard keys (absolute, defined in :mod:`behaviours.keys`): ``/explore/model``
(:class:`ObjectModel`), ``/explore/before`` and ``/explore/after`` (:class:`Scene`),
``/explore/hypotheses`` (remaining hypotheses of the current scene), ``/explore/history`` (list of
:class:`PushRecord`), ``/explore/recoveries`` (list of str), ``/explore/misses``,
``/explore/tried``, ``/arm/side``, ``/arm/reason``, ``/object/target`` and ``/object/position``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Access, Status

from behaviours.explore_params import ExploreParams
from behaviours.gaze import GazeAt, GazeAtPoint, LookParams
from behaviours.keys import ARM_REASON
from behaviours.keys import ARM_SIDE as ARM
from behaviours.keys import EXPLORE_AFTER as AFTER
from behaviours.keys import EXPLORE_BEFORE as BEFORE
from behaviours.keys import EXPLORE_HISTORY as HISTORY
from behaviours.keys import EXPLORE_HYPOTHESES as HYPOTHESES
from behaviours.keys import EXPLORE_MISSES as MISSES
from behaviours.keys import EXPLORE_MODEL as MODEL
from behaviours.keys import EXPLORE_RECOVERIES as RECOVERIES
from behaviours.keys import EXPLORE_TRIED as TRIED
from behaviours.keys import OBJECT_POSITION as POSITION
from behaviours.keys import OBJECT_TARGET as TARGET
from behaviours.params import TaskParams
from behaviours.perception import observe
from behaviours.ports import ArmSide, ImageFeatures, Recorder, Robot, require_ports
from behaviours.push import LearnedPush, PushParams, PushSkill
from skills.control.computed_torque import ControlParams
from skills.learning.accumulation import (
    AccumulationParams,
    FeatureSet,
    FeatureState,
    ObjectModel,
    PushOutcome,
    describe_rotated,
    match_features,
)
from skills.learning.bag_of_features import BagOfFeaturesParams, Vocabulary, color_histogram
from skills.vision.masks import convex_hull_mask
from skills.vision.rigid_motion import RigidMotionParams
from skills.vision.segmentation import SegmentationParams, Sighting, TableRegion
from skills.vision.stereo import StereoMatchParams, to_gray
from skills.vision.surfaces import CylinderRansacParams, HypothesisParams, PlaneRansacParams, find_hypotheses
from skills.vision.xmeans import XMeansParams

# ------------------------------------------------------------------------------------------ data


@dataclass(frozen=True)
class Scene:
    """One capture as the exploration sees it: on-table stereo features and the left image."""

    features: FeatureSet
    image: NDArray[np.uint8] | None = None
    camera_position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Snapshot:
    """The histograms taken after one push (second paper §V-A).

    ``accumulated`` and ``visible`` are word histograms (None without a vocabulary) of all confirmed
    descriptors so far and of the confirmed features seen now; ``color`` the hue-saturation
    histogram of the image region the visible confirmed features span.
    """

    accumulated: NDArray[np.float64] | None
    visible: NDArray[np.float64] | None
    color: NDArray[np.float64] | None
    accumulated_descriptors: NDArray[np.float32]
    visible_descriptors: NDArray[np.float32]


@dataclass
class PushRecord:
    """One push of the loop: which arm and why, whether the object moved, the feature counts."""

    arm: str
    reason: str
    moved: bool
    object_xy: tuple[float, float]
    confirmed: int = 0
    candidates: int = 0
    excluded: int = 0
    motion_m: float = 0.0
    rotation_deg: float = 0.0
    match_angle_deg: float = 0.0  # the keypoint angle whose matches verified the push
    guided: int = 0  # features matched guided by the estimated motion
    hypothesis_changed: bool = False
    snapshot: Snapshot | None = None


# ----------------------------------------------------------------------------------------- ports


class ExplorePerception(Protocol):
    """What the exploration needs to see."""

    def capture(self) -> Scene:
        """Capture now; on-table features off the hands, in the base frame."""
        ...

    def hypotheses(self, scene: Scene) -> list[NDArray[np.intp]]:
        """Object hypotheses of ``scene``: feature indices, largest first."""
        ...


class StereoExplorePerception:
    """:class:`ExplorePerception` on the robot's stereo pair: the look task's observation, then hypotheses."""

    def __init__(self, robot: Robot, recorder: Recorder, table: TableRegion, segmentation: SegmentationParams,
                 stereo: StereoMatchParams, hypotheses: HypothesisParams, plane_ransac: PlaneRansacParams,
                 cylinder_ransac: CylinderRansacParams, xmeans: XMeansParams, seed: int) -> None:
        self.robot, self.recorder, self.table = robot, recorder, table
        self.segmentation, self.stereo = segmentation, stereo
        self.hypothesis_params, self.plane_ransac, self.cylinder_ransac, self.xmeans = hypotheses, plane_ransac, cylinder_ransac, xmeans
        self.rng = np.random.default_rng(seed)

    def capture(self) -> Scene:
        observation = observe(self.robot, self.recorder, self.table, self.segmentation, self.stereo)
        m = observation.matches.subset(observation.candidates)
        features = FeatureSet(m.points_base, m.uv_left, m.descriptors.astype(np.float32))
        return Scene(features, observation.frame.left, observation.frame.calibration.cyclops2base[:3, 3].copy())

    def hypotheses(self, scene: Scene) -> list[NDArray[np.intp]]:
        if len(scene.features) < self.hypothesis_params.min_points:
            return []
        found = find_hypotheses(scene.features.points_base, scene.camera_position, self.rng, self.plane_ransac,
                                self.cylinder_ransac, self.xmeans, self.hypothesis_params)
        return [np.asarray(h.indices, dtype=np.intp) for h in found]


def load_vocabulary(store: str | Path) -> Vocabulary | None:
    """The bag-of-features vocabulary of the experience store (``<store>/vocabulary/vocabulary.npz``), None if not learned."""
    path = Path(store) / "vocabulary" / "vocabulary.npz"
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        return Vocabulary(data["words"].astype(np.float32))


class ExploreSession:
    """What the nodes of one exploration tree share: the ports, the perception, the push skill, the vocabulary.

    Made by the tree factory without ports; :meth:`connect` (from each node's ``setup()``) fills it
    in on the first call for a robot — so all nodes see through one perception (one RANSAC stream)
    and push with one skill — and reads the learned data then, never while ticking.
    """

    def __init__(self, table: TableRegion, push: PushParams, control: ControlParams, segmentation: SegmentationParams,
                 stereo: StereoMatchParams, hypotheses: HypothesisParams, plane_ransac: PlaneRansacParams,
                 cylinder_ransac: CylinderRansacParams, xmeans: XMeansParams, seed: int) -> None:
        self.table = table
        self.push_params, self.control = push, control
        self._perception_groups = (segmentation, stereo, hypotheses, plane_ransac, cylinder_ransac, xmeans, seed)
        self.robot: Robot | None = None
        self.recorder: Recorder | None = None
        self.perception: ExplorePerception | None = None
        self.push_skill: PushSkill | None = None
        self.push_skill_error = ""
        self.vocabulary: Vocabulary | None = None

    def connect(self, kwargs: dict[str, Any], owner: str) -> None:
        """Take the ports from ``setup(**kwargs)``; build the defaults of what was not injected (once per robot)."""
        robot, recorder = require_ports(owner, kwargs, "robot", "recorder")
        if self.robot is robot:
            return
        self.robot, self.recorder = robot, recorder
        self.perception = kwargs.get("explore_perception") or StereoExplorePerception(robot, recorder, self.table,
                                                                                      *self._perception_groups)
        self.push_skill, self.push_skill_error = kwargs.get("push_skill"), ""
        if "push_skill" not in kwargs:
            try:
                self.push_skill = LearnedPush.from_store(robot, self.push_params, self.control)
            except FileNotFoundError as missing:
                self.push_skill_error = str(missing)
        self.vocabulary = kwargs.get("vocabulary")
        if self.vocabulary is None:
            self.vocabulary = load_vocabulary(self.push_params.skill_store)


# ------------------------------------------------------------------------------------ helpers


def _client(behaviour: py_trees.behaviour.Behaviour, read: tuple[str, ...] = (), write: tuple[str, ...] = ()):
    client = behaviour.attach_blackboard_client(behaviour.name)
    for key in read:
        client.register_key(key, access=Access.READ)
    for key in write:
        client.register_key(key, access=Access.WRITE)
    return client


def _get(client, key: str, default=None):
    return client.get(key) if client.exists(key) else default


def sighting_of(points: NDArray[np.float64], uv: NDArray[np.float64]) -> Sighting:
    """A :class:`Sighting` the gaze can track, made of the object's feature points."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    return Sighting(uv, points, np.median(points, axis=0), uv.mean(axis=0), points.mean(axis=0))


def model_sighting(model: ObjectModel) -> Sighting:
    """The object as a sighting: its visible confirmed features (else all of its features)."""
    members = [f for f in model.confirmed if f.visible] or model.confirmed or model.features
    return sighting_of(np.array([f.position for f in members]), np.array([f.uv for f in members]))


def object_position(model: ObjectModel) -> NDArray[np.float64]:
    """The object's position (3,): the median of its confirmed features, else of its candidates."""
    members = model.confirmed or model.features
    return np.median(np.array([f.position for f in members]), axis=0)


def choose_arm(object_xy: NDArray[np.float64], params: PushParams, last: ArmSide | None) -> tuple[ArmSide, str]:
    """The arm by the object's side of the target point (seed §2.3): right of it the right arm, and vice versa.

    Sideways within ``at_target_m`` of the target the arms alternate (the right arm first).
    """
    offset = float(object_xy[1] - params.target_point_m[1])  # +y is the robot's left
    if abs(offset) <= params.at_target_m:
        side = ArmSide.RIGHT if last is not ArmSide.RIGHT else ArmSide.LEFT
        return side, f"object {100 * offset:+.1f} cm sideways of the target point: at it, arms alternate ({side.value})"
    if offset < 0:
        return ArmSide.RIGHT, f"object {100 * -offset:.1f} cm right of the target point: right arm"
    return ArmSide.LEFT, f"object {100 * offset:.1f} cm left of the target point: left arm"


def hypotheses_to_push(points_base: NDArray[np.float64], hypotheses: list[NDArray[np.intp]], params: ExploreParams
                       ) -> list[NDArray[np.intp]]:
    """The hypotheses (feature indices, largest first) that may be pushed, in the order they are: ``min_features``+ features.

    Without ``focus_xy_m`` the order stays (the largest first); with it, only the hypotheses whose
    median point lies within ``focus_radius_m`` of the focus, still largest first: the task was asked
    about the object there, and pushing another one would not answer it.
    """
    kept = [h for h in hypotheses if len(h) >= params.min_features]
    if params.focus_xy_m is None:
        return kept
    focus = np.asarray(params.focus_xy_m, dtype=float)
    return [h for h in kept if float(np.linalg.norm(np.median(points_base[h, :2], axis=0) - focus)) <= params.focus_radius_m]


def take_snapshot(model: ObjectModel, scene: Scene, vocabulary: Vocabulary | None, bag_of_features: BagOfFeaturesParams) -> Snapshot:
    """The histograms of the paper after a push: all confirmed, the visible confirmed, the colour of their region."""
    confirmed = model.confirmed
    accumulated = np.concatenate([np.stack(f.descriptors) for f in confirmed]) if confirmed else np.zeros((0, 128), np.float32)
    visible_features = [f for f in confirmed if f.visible]
    visible = np.stack([f.descriptors[-1] for f in visible_features]) if visible_features else np.zeros((0, 128), np.float32)
    color = None
    if scene.image is not None and visible_features:
        mask = convex_hull_mask(scene.image.shape[:2], np.array([f.uv for f in visible_features]))
        color = color_histogram(scene.image, mask, bag_of_features)
    bof_all = vocabulary.histogram(accumulated) if vocabulary is not None else None
    bof_visible = vocabulary.histogram(visible) if vocabulary is not None else None
    return Snapshot(bof_all, bof_visible, color, accumulated.astype(np.float32), visible.astype(np.float32))


def log_model(recorder: Recorder, model: ObjectModel) -> None:
    """The object's features coloured by state, in the left image and in 3-D."""
    if not model.features:
        return
    labels = tuple(f.state.value for f in model.features)
    recorder.log_points("object/features", np.array([f.position for f in model.features]), labels)
    seen = [f for f in model.features if f.visible]
    if seen:
        recorder.log_image_features("left", ImageFeatures(np.array([f.uv for f in seen]), tuple(f.state.value for f in seen)))


# ------------------------------------------------------------------------------------ behaviours


class _Exploring(py_trees.behaviour.Behaviour):
    """A node of the exploration tree: the ports, perception and push skill come through the tree's :class:`ExploreSession`."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name)
        self.session = session

    def setup(self, **kwargs) -> None:
        self.session.connect(kwargs, self.name)

    @property
    def robot(self) -> Robot:
        return self.session.robot

    @property
    def recorder(self) -> Recorder:
        return self.session.recorder

    @property
    def perception(self) -> ExplorePerception:
        return self.session.perception

    @property
    def push_skill(self) -> PushSkill | None:
        return self.session.push_skill


def _scene_hypotheses(perception: ExplorePerception, scene: Scene, explore: ExploreParams) -> list[NDArray[np.intp]]:
    """The scene's hypotheses of ``min_features``+ features in the order they are pushed (:func:`hypotheses_to_push`)."""
    return hypotheses_to_push(scene.features.points_base, perception.hypotheses(scene), explore)


def _untried(points: NDArray[np.float64], hypotheses: list[NDArray[np.intp]], tried: list[NDArray[np.float64]],
             radius_m: float) -> list[NDArray[np.intp]]:
    """The hypotheses whose median point lies farther than ``radius_m`` from every centre in ``tried``."""
    return [h for h in hypotheses if min(float(np.linalg.norm(np.median(points[h], axis=0) - c)) for c in tried) > radius_m]


class FindHypotheses(_Exploring):
    """Capture, generate hypotheses, take the first by :func:`hypotheses_to_push` as the object; FAILURE when there is none."""

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, look: LookParams,
                 accumulation: AccumulationParams, rigid_motion: RigidMotionParams) -> None:
        super().__init__(name, session)
        self.explore, self.look, self.accumulation, self.rigid_motion = explore, look, accumulation, rigid_motion
        self.bb = _client(self, write=(MODEL, BEFORE, HYPOTHESES, TARGET, POSITION, HISTORY, RECOVERIES, MISSES, TRIED))

    def initialise(self) -> None:
        self._tries = 0

    def update(self) -> Status:
        self._tries += 1
        scene = self.perception.capture()
        hypotheses = _scene_hypotheses(self.perception, scene, self.explore)
        self.bb.set(HISTORY, [])
        self.bb.set(RECOVERIES, [])
        self.bb.set(MISSES, 0)
        self.bb.set(TRIED, [])
        if not hypotheses:
            focus = self.explore.focus_xy_m
            near = "" if focus is None else f" within {self.explore.focus_radius_m} m of the focus point {tuple(focus)}"
            self.feedback_message = (f"no hypothesis of {self.explore.min_features}+ features{near} among "
                                     f"{len(scene.features)} points ({self._tries}/{self.look.detect_attempts})")
            return Status.FAILURE if self._tries >= self.look.detect_attempts else Status.RUNNING
        start_model(self.bb, scene, hypotheses, self.accumulation, self.rigid_motion)
        self.feedback_message = f"{len(hypotheses)} hypotheses; the one pushed first has {len(hypotheses[0])} features"
        log_model(self.recorder, self.bb.get(MODEL))
        return Status.SUCCESS


def start_model(bb, scene: Scene, hypotheses: list[NDArray[np.intp]], accumulation: AccumulationParams,
                rigid_motion: RigidMotionParams) -> None:
    """Make the first of ``hypotheses`` the object being learned; the rest wait for a missed push."""
    f = scene.features
    first = hypotheses[0]
    model = ObjectModel.from_hypothesis(FeatureSet(f.points_base[first], f.uv[first], f.descriptors[first]),
                                        accumulation, rigid_motion)
    bb.set(MODEL, model)
    bb.set(BEFORE, scene)
    bb.set(HYPOTHESES, hypotheses[1:])
    bb.set(TARGET, model_sighting(model))
    bb.set(POSITION, object_position(model))


class Relocate(_Exploring):
    """Find the object again after the gaze lost it: match its descriptors in a new capture.

    FAILURE with a reason when the re-gaze attempts are used up or too few of its features are seen.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation = explore, accumulation
        self.bb = _client(self, read=(MODEL,), write=(TARGET, RECOVERIES))

    def update(self) -> Status:
        recoveries = list(_get(self.bb, RECOVERIES, []))
        if sum(r.startswith("re-gaze") for r in recoveries) >= self.explore.regaze_attempts:
            self.feedback_message = f"object lost from view; {self.explore.regaze_attempts} re-gaze attempts used up"
            return Status.FAILURE
        recoveries.append("re-gaze: object lost from view")
        self.bb.set(RECOVERIES, recoveries)
        model: ObjectModel = self.bb.get(MODEL)
        scene = self.perception.capture()
        matched = match_features([np.stack(f.descriptors) for f in model.features], scene.features.descriptors,
                                 self.accumulation)
        found = matched[matched >= 0]
        if len(found) < 3:
            self.feedback_message = f"object lost: {len(found)} of its features seen after the re-gaze"
            return Status.FAILURE
        self.bb.set(TARGET, sighting_of(scene.features.points_base[found], scene.features.uv[found]))
        self.feedback_message = f"relocated by {len(found)} features"
        return Status.SUCCESS


class ChooseArm(_Exploring):
    """Pick the arm by the object's side of the target point; FAILURE if it is off the table or out of reach.

    An unpushed hypothesis out of reach of both arms is replaced by the next one of its scene, and
    the choice made again, until one is in reach or none is left.
    """

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams, push: PushParams,
                 accumulation: AccumulationParams, rigid_motion: RigidMotionParams) -> None:
        super().__init__(name, session)
        self.table, self.explore, self.push, self.accumulation, self.rigid_motion = table, explore, push, accumulation, rigid_motion
        self.bb = _client(self, read=(HISTORY,), write=(MODEL, BEFORE, HYPOTHESES, TARGET, ARM, ARM_REASON, POSITION, RECOVERIES, TRIED))

    def update(self) -> Status:
        while True:
            status = self._choose()
            if status is not None:
                return status

    def _choose(self) -> Status | None:
        """One choice for the current object; None when it was replaced by the next hypothesis (choose again)."""
        model: ObjectModel = self.bb.get(MODEL)
        position = object_position(model)
        self.bb.set(POSITION, position)
        centre, half = np.asarray(self.table.centre_base), np.asarray(self.table.size_xy) / 2
        margin = self.explore.table_margin_m
        if np.any(np.abs(position[:2] - centre[:2]) > half - margin) or position[2] < centre[2] - margin:
            self.feedback_message = f"object off the table (at {np.array2string(position, precision=3)})"
            return Status.FAILURE
        history = _get(self.bb, HISTORY, [])
        last = ArmSide(history[-1].arm) if history else None
        side, reason = choose_arm(position[:2], self.push, last)
        if self.push_skill is not None and not self.push_skill.reachable(side, position[:2]):
            other = ArmSide.LEFT if side is ArmSide.RIGHT else ArmSide.RIGHT
            if not self.push_skill.reachable(other, position[:2]):
                if model.pushes == 0 and self._next_hypothesis(position):
                    return None  # a hypothesis not yet pushed: take the next one of the scene
                self.feedback_message = f"object out of reach of both arms at ({position[0]:.3f}, {position[1]:.3f}) m"
                return Status.FAILURE
            recoveries = list(_get(self.bb, RECOVERIES, []))
            recoveries.append(f"{side.value} arm cannot reach the object: {other.value} arm instead")
            self.bb.set(RECOVERIES, recoveries)
            reason = f"{reason}; out of its reach, so the {other.value} arm"
            side = other
        self.bb.set(ARM, side)
        self.bb.set(ARM_REASON, reason)
        # the features lie on the surface facing the camera; the skill is queried with the centre behind it
        sight = position[:2] - self.robot.stereo.calibration().cyclops2base[:2, 3]
        if np.linalg.norm(sight) > 0:
            self.bb.set(POSITION, np.concatenate([position[:2] + self.push.surface_to_centre_m * sight / np.linalg.norm(sight),
                                                  position[2:]]))
        self.recorder.log_text("explore/arm", reason)
        self.feedback_message = reason
        return Status.SUCCESS

    def _next_hypothesis(self, position: NDArray[np.float64]) -> bool:
        """Replace an unpushed hypothesis out of reach by the next one of its scene; False if there is none."""
        tried = list(_get(self.bb, TRIED, [])) + [position]
        self.bb.set(TRIED, tried)
        scene: Scene = self.bb.get(BEFORE)
        hypotheses = _untried(scene.features.points_base, _scene_hypotheses(self.perception, scene, self.explore), tried,
                              self.explore.same_hypothesis_m)
        if not hypotheses or len(tried) > self.explore.max_misses + 2:
            return False
        start_model(self.bb, scene, hypotheses, self.accumulation, self.rigid_motion)
        recoveries = list(_get(self.bb, RECOVERIES, []))
        recoveries.append(f"hypothesis at ({position[0]:.3f}, {position[1]:.3f}) m out of reach: next hypothesis")
        self.bb.set(RECOVERIES, recoveries)
        self.recorder.log_text("explore/arm", recoveries[-1], "WARN")
        return True


class Push(_Exploring):
    """Push with the chosen arm's skill: started in ``initialise()``, polled until the push and the return are done."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, read=(ARM, POSITION))

    def initialise(self) -> None:
        if self.push_skill is not None:
            self.push_skill.start(self.bb.get(ARM), self.bb.get(POSITION)[:2])

    def update(self) -> Status:
        if self.push_skill is None:
            self.feedback_message = self.session.push_skill_error or "no push skill"
            return Status.FAILURE
        if self.push_skill.done():
            self.feedback_message = f"pushed with the {self.bb.get(ARM).value} arm"
            return Status.SUCCESS
        self.feedback_message = "pushing"
        return Status.RUNNING


class Capture(_Exploring):
    """The stereo features after the push, into ``/explore/after``."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, write=(AFTER,))

    def update(self) -> Status:
        scene = self.perception.capture()
        self.bb.set(AFTER, scene)
        self.feedback_message = f"{len(scene.features)} features"
        return Status.SUCCESS


class VerifyAndAccumulate(_Exploring):
    """Verify the push by the object's rigid motion and accumulate features (:meth:`ObjectModel.update`).

    Moved: the history gains a record and the object's features become the gaze target. Not moved
    (a missed push or a hypothesis that is no object): the next hypothesis becomes the object, from
    the scene's remaining ones or from a new search; FAILURE after ``max_misses`` misses in a row.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams, sift_size_px: float) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation, self.rigid_motion, self.sift_size_px = explore, accumulation, rigid_motion, sift_size_px
        self.bb = _client(self, read=(AFTER, ARM, ARM_REASON, POSITION),
                          write=(MODEL, BEFORE, HISTORY, HYPOTHESES, TARGET, POSITION, MISSES, RECOVERIES, TRIED))
        self.rng = np.random.default_rng(explore.seed + 1)

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        before: Scene = self.bb.get(BEFORE)
        after: Scene = self.bb.get(AFTER)
        rotated = []
        if after.image is not None:  # the after frame described again at other keypoint angles (a push turns the object)
            rotated = describe_rotated(to_gray(after.image), after.features.uv, after.features.descriptors,
                                       self.accumulation.rotation_search_deg, self.sift_size_px)
        outcome: PushOutcome = model.update(before.features, after.features, self.rng, rotated)
        history = list(_get(self.bb, HISTORY, []))
        position = self.bb.get(POSITION)
        record = PushRecord(self.bb.get(ARM).value, self.bb.get(ARM_REASON), outcome.moved,
                            (float(position[0]), float(position[1])))
        if outcome.moved:
            self.bb.set(MISSES, 0)
            record.confirmed = len(model.confirmed)
            record.candidates = len(model.of_state(FeatureState.CANDIDATE))
            record.excluded = len(model.of_state(FeatureState.EXCLUDED))
            centre_after = np.array([f.position for f in model.confirmed]).mean(axis=0)  # where the object is now
            centre_before = outcome.motion.rotation.T @ (centre_after - outcome.motion.translation)
            record.motion_m = float(np.linalg.norm(centre_after - centre_before))  # the object's displacement
            record.rotation_deg = float(np.degrees(outcome.motion.angle_rad))
            record.match_angle_deg, record.guided = outcome.angle_deg, outcome.guided
            history.append(record)
            self.bb.set(HISTORY, history)
            self.bb.set(BEFORE, after)
            self.bb.set(TARGET, model_sighting(model))
            self.bb.set(POSITION, object_position(model))
            self._log(model, before, outcome)
            self.feedback_message = (f"moved {100 * record.motion_m:.1f} cm, {record.rotation_deg:.0f} deg: "
                                     f"{record.confirmed} confirmed, {outcome.candidates_added} new candidates")
            return Status.SUCCESS
        misses = int(_get(self.bb, MISSES, 0)) + 1
        self.bb.set(MISSES, misses)
        history.append(record)
        self.bb.set(HISTORY, history)
        if misses >= self.explore.max_misses:
            self.feedback_message = f"no hypothesis moved in {misses} pushes in a row"
            return Status.FAILURE
        # the hypotheses of the scene now, but the ones already tried (their centres) and the model's own
        tried = list(_get(self.bb, TRIED, []))
        tried.append(object_position(model))
        self.bb.set(TRIED, tried)
        radius = self.explore.same_hypothesis_m
        points = after.features.points_base
        hypotheses = _untried(points, [h for h in _scene_hypotheses(self.perception, after, self.explore)
                                       if not _same_object(points[h], model, radius)], tried, radius)
        if model.pushes > 0 and len(model.confirmed) >= self.explore.min_features:
            hypotheses = []  # a learned object that missed once is pushed again, not replaced
        recoveries = list(_get(self.bb, RECOVERIES, []))
        if hypotheses:
            start_model(self.bb, after, hypotheses, self.accumulation, self.rigid_motion)
            record.hypothesis_changed = True
            recoveries.append(f"push {len(history)} moved nothing: next hypothesis ({len(hypotheses[0])} features)")
            self.feedback_message = f"no motion: pushing the next hypothesis ({len(hypotheses[0])} features)"
        else:
            self.bb.set(BEFORE, after)
            recoveries.append(f"push {len(history)} moved nothing: pushing again")
            self.feedback_message = "no motion: pushing again"
        self.bb.set(RECOVERIES, recoveries)
        self.recorder.log_text("explore/verify", self.feedback_message, "WARN")
        return Status.SUCCESS

    def _log(self, model: ObjectModel, before: Scene, outcome: PushOutcome) -> None:
        log_model(self.recorder, model)
        arrows = getattr(self.recorder, "log_arrows", None)
        if arrows is not None and outcome.motion is not None:
            origins = np.array([f.position for f in model.confirmed]) if model.confirmed else np.zeros((0, 3))
            start = outcome.motion.rotation.T @ (origins - outcome.motion.translation).T if len(origins) else np.zeros((3, 0))
            arrows("motion", start.T, origins - start.T)
        self.recorder.log_scalar("explore/confirmed", float(len(model.confirmed)))
        self.recorder.log_scalar("explore/candidates", float(len(model.of_state(FeatureState.CANDIDATE))))


def _same_object(points: NDArray[np.float64], model: ObjectModel, radius_m: float) -> bool:
    """Whether a hypothesis' centre lies within ``radius_m`` of one of the model's features."""
    centre = np.median(points, axis=0)
    positions = np.array([f.position for f in model.features]).reshape(-1, 3)
    return bool(len(positions)) and float(np.min(np.linalg.norm(positions - centre, axis=1))) < radius_m


class SnapshotHistograms(_Exploring):
    """After a push that moved the object: the accumulated, visible and colour histograms into the history."""

    def __init__(self, name: str, session: ExploreSession, bag_of_features: BagOfFeaturesParams) -> None:
        super().__init__(name, session)
        self.bag_of_features = bag_of_features
        self.bb = _client(self, read=(MODEL, AFTER, HISTORY), write=(HISTORY,))

    def update(self) -> Status:
        history = list(_get(self.bb, HISTORY, []))
        if not history or not history[-1].moved:
            self.feedback_message = "nothing moved: no snapshot"
            return Status.SUCCESS
        snapshot = take_snapshot(self.bb.get(MODEL), self.bb.get(AFTER), self.session.vocabulary, self.bag_of_features)
        history[-1].snapshot = snapshot
        self.bb.set(HISTORY, history)
        charts = getattr(self.recorder, "log_histogram", None)
        if charts is not None:
            for name, values in (("accumulated", snapshot.accumulated), ("snapshot", snapshot.visible), ("color", snapshot.color)):
                if values is not None:
                    charts(name, values)
        self.feedback_message = (f"snapshot {sum(r.snapshot is not None for r in history)}: "
                                 f"{len(snapshot.accumulated_descriptors)} accumulated, {len(snapshot.visible_descriptors)} visible descriptors")
        return Status.SUCCESS


class UntilPushes(py_trees.decorators.Decorator):
    """Re-run the child until the object has moved ``pushes`` times: SUCCESS then; the child's FAILURE is FAILURE."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, pushes: int) -> None:
        super().__init__(name=name, child=child)
        self.pushes = pushes
        self.bb = _client(self, read=(MODEL,))

    def update(self) -> Status:
        if self.decorated.status == Status.FAILURE:
            self.feedback_message = self.decorated.feedback_message
            return Status.FAILURE
        if self.decorated.status == Status.SUCCESS:
            done = self.bb.get(MODEL).pushes if self.bb.exists(MODEL) else 0
            self.feedback_message = f"{done}/{self.pushes} pushes moved the object"
            if done >= self.pushes:
                return Status.SUCCESS
        return Status.RUNNING


def create_explore_subtree(name: str, params: TaskParams, table: TableRegion) -> py_trees.behaviour.Behaviour:
    """The exploration tree (see the module docstring); its :class:`ExploreSession` is ``root.session``."""
    p = params
    session = ExploreSession(table, p.push, p.control, p.segmentation, p.stereo, p.hypotheses, p.plane_ransac, p.cylinder_ransac,
                             p.xmeans, p.explore.seed)
    keep_in_view = py_trees.composites.Selector(
        "Keep object in view",
        memory=True,
        children=[
            GazeAt("Gaze at object", p.gaze, table, p.segmentation, p.stereo),
            py_trees.composites.Sequence(
                "Re-gaze",
                memory=True,
                children=[
                    GazeAtPoint("Look at table centre again", table.centre_base, p.gaze),
                    Relocate("Relocate object", session, p.explore, p.accumulation),
                    GazeAt("Gaze at object again", p.gaze, table, p.segmentation, p.stereo),
                ],
            ),
        ],
    )
    one_push = py_trees.composites.Sequence(
        "One push",
        memory=True,
        children=[
            keep_in_view,
            ChooseArm("Choose arm", session, table, p.explore, p.push, p.accumulation, p.rigid_motion),
            Push("Push", session),
            Capture("Capture", session),
            VerifyAndAccumulate("Verify and accumulate", session, p.explore, p.accumulation, p.rigid_motion, p.stereo.sift_size_px),
            SnapshotHistograms("Snapshot histograms", session, p.bag_of_features),
        ],
    )
    root = py_trees.composites.Sequence(
        name,
        memory=True,
        children=[
            GazeAtPoint("Look at table centre", table.centre_base, p.gaze),
            FindHypotheses("Find hypotheses", session, p.explore, p.look, p.accumulation, p.rigid_motion),
            UntilPushes("Push until learned", one_push, p.explore.pushes),
        ],
    )
    root.session = session  # the recognition nodes join it; tests read it
    return root
