"""Exploration by bimanual pushing (seed §2.3; second attached paper §IV-V): the task ``explore``.

The tree (every recovery is a branch of its own, so it has its own status lane in the recording; a
recovery logs a WARN line and is appended to ``/explore/recoveries``, a failure logs an ERROR line)::

    Explore (sequence)
    ├ Look at table centre                   GazeAtPoint
    ├ Find hypotheses (sequence)
    │ ├ Detect (selector)
    │ │ ├ Detect hypotheses                  capture, stereo, on-table points, planes/cylinders (near
    │ │ │                                    ExploreParams.focus_xy_m only, when given), largest first
    │ │ ├ Hypotheses at the focus            none there: the hypotheses of the points near the focus
    │ │ │                                    alone, else the points chained at the focus, else those
    │ │ │                                    there and on its near side, as the object
    │ │ └ Uncover the focus (sequence)       a hypothesis in front hides the focus: push it aside once
    │ │   ├ Push aside what hides the focus  (an arm that reaches it), look again; the failure says
    │ │   ├ Look at table centre after ...   what was seen at the focus and why nothing was pushed
    │ │   └ Detect after uncovering          (selector) Detect hypotheses / Hypotheses at the focus again
    │ └ Choose target (selector)             the largest hypothesis an arm can push (or bring back)
    │   ├ Largest hypothesis in reach
    │   ├ Skip out-of-reach hypotheses       the next largest in reach; each one skipped, with its reason
    │   └ No hypothesis in reach             FAILURE, saying so
    └ Push until learned                     UntilPushes: SUCCESS once the object moved `pushes` times
      └ One push (sequence)
        ├ Keep object in view (selector)
        │ ├ Gaze at object                   GazeAt (the look task's), target = the object's features
        │ ├ Re-gaze (sequence)               look at the table centre, relocate by descriptors, gaze again
        │ └ Search the table (sequence)
        │   ├ Look for it (selector)
        │   │ ├ Search at <point> (sequence) look there, re-identify the object among the hypotheses (and the
        │   │ │   ...                        chains of points no surface took) by its accumulated descriptors
        │   │ │                              and colour (one per search point)
        │   │ ├ Find it by colour where    none did: of the hypotheses those views saw that stand where
        │   │ │ something moved            nothing stood before the push, the one of the object's colour
        │   │ └ Object gone                  FAILURE: off the table, or out of every view
        │   └ Gaze at object found
        ├ Keep object in reach (selector)
        │ ├ Object in reach                  an arm's push skill reaches it
        │ ├ Bring back (sequence)            the skill's bring-back (a pull or sweep) until in reach again; a
        │ │                                  bring-back not followed by the features, its old place empty: the model
        │ │                                  re-seeded where it was found on its path ("Found where the bring-back took it")
        │ └ Out of reach                     FAILURE "object out of reach of both arms at (x, y)"
        ├ Choose arm (selector)
        │ ├ Other arm frees a jam            the last push moved nothing of the object pushed again: the other arm
        │ │                                  (pushing it the other way), when it reaches it and keeps it pushable
        │ ├ Arm on the object's side         the seed's rule, when its push leaves the object pushable
        │ ├ Other arm keeps it in reach      else the other arm, when its push does
        │ └ Arm in reach                     else an arm that reaches it, one whose push a bring-back undoes first
        ├ Push                               the chosen arm's learned skill, told the object's height
        ├ Capture                            stereo features after the push (arm back home)
        ├ Verify push (selector)
        │ ├ Verify and accumulate            ObjectModel.update; no motion -> the next hypothesis; tip-over?
        │ └ Found where the push took it     no motion verified and its old place empty: the model re-seeded
        │                                    where it was found by colour, where something moved
        ├ Stay upright (selector)
        │ ├ Object upright
        │ ├ Learn it as it lies              a fallen object re-seeded where it lies, descriptors kept
        │ └ Tipped over                      FAILURE (ExploreParams.tip_over_action "fail")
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

Tip-overs are seen two ways: a verified motion that turns the object by more than
``tip_over_tilt_deg`` about a horizontal axis (the model followed it: learning goes on), or a push
whose verification failed while a hypothesis that is the object (descriptors or colour) lies near
its old place much lower, or with its longest extent turned horizontal (the object fell: the model
is re-seeded there and the old model's descriptors are kept in ``/explore/retained``).

Blackboard keys (absolute, defined in :mod:`behaviours.keys`): ``/explore/model``
(:class:`ObjectModel`), ``/explore/before`` and ``/explore/after`` (:class:`Scene`),
``/explore/candidates`` (the first scene's hypotheses), ``/explore/hypotheses`` (remaining
hypotheses of the current scene), ``/explore/history`` (list of :class:`PushRecord`),
``/explore/recoveries`` (list of str), ``/explore/misses``, ``/explore/tried``,
``/explore/tipped`` (:class:`TipOver` or None), ``/explore/retained``, ``/explore/color``,
``/explore/pushed_from`` (:class:`Scene`: the one before the push from where the model was last
seen), ``/explore/moved_to`` (:class:`MovedFind` or None), ``/explore/searched`` (list of (Scene,
hypotheses)),
``/arm/side``, ``/arm/reason``, ``/arm/predicted_end``, ``/object/target``, ``/object/position``
and ``/object/height_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Access, Status

from behaviours.explore_focus import near_side_at_focus, occluder_of_focus, search_candidates
from behaviours.explore_params import ExploreParams
from behaviours.explore_target import choose_target, direct_first, jammed_arm, motion_on_path, on_push_path
from behaviours.gaze import GazeAt, GazeAtPoint, LookParams
from behaviours.keys import ARM_PREDICTED_END as PREDICTED_END
from behaviours.keys import ARM_REASON
from behaviours.keys import ARM_SIDE as ARM
from behaviours.keys import EXPLORE_AFTER as AFTER
from behaviours.keys import EXPLORE_BEFORE as BEFORE
from behaviours.keys import EXPLORE_CANDIDATES as CANDIDATES
from behaviours.keys import EXPLORE_COLOR as COLOR
from behaviours.keys import EXPLORE_HISTORY as HISTORY
from behaviours.keys import EXPLORE_HYPOTHESES as HYPOTHESES
from behaviours.keys import EXPLORE_MISSES as MISSES
from behaviours.keys import EXPLORE_MODEL as MODEL
from behaviours.keys import EXPLORE_MOVED_TO as MOVED_TO
from behaviours.keys import EXPLORE_PUSHED_FROM as PUSHED_FROM
from behaviours.keys import EXPLORE_RECOVERIES as RECOVERIES
from behaviours.keys import EXPLORE_RETAINED as RETAINED
from behaviours.keys import EXPLORE_SEARCHED as SEARCHED
from behaviours.keys import EXPLORE_TIPPED as TIPPED
from behaviours.keys import EXPLORE_TRIED as TRIED
from behaviours.keys import OBJECT_HEIGHT as HEIGHT
from behaviours.keys import OBJECT_POSITION as POSITION
from behaviours.keys import OBJECT_TARGET as TARGET
from behaviours.params import TaskParams
from behaviours.perception import grown_from, in_front_of, observe
from behaviours.ports import ArmSide, ImageFeatures, Recorder, Robot, require_ports
from behaviours.push import LearnedPush, PushParams, PushSkill, push_meets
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
from skills.learning.bag_of_features import BagOfFeaturesParams, Vocabulary, chi2_distance, color_histogram
from skills.motion.push_planning import MeasuredPush, corrected_end, end_offset
from skills.vision.masks import convex_hull_mask
from skills.vision.regions import RegionParams, region_histogram
from skills.vision.reidentify import RegionMatch, centroid_motion, centroid_slide, refine_motion, reidentify_by_region
from skills.vision.footprint import Footprint, FootprintParams, outline_footprint
from skills.vision.rigid_motion import RigidMotion, RigidMotionParams, estimate_rigid_motion
from skills.vision.segmentation import SegmentationParams, Sighting, TableRegion
from skills.vision.stereo import StereoMatchParams, to_gray
from skills.vision.surfaces import CylinderRansacParams, HypothesisParams, PlaneRansacParams, find_hypotheses, join_by_region, point_colours
from skills.vision.xmeans import XMeansParams

# ------------------------------------------------------------------------------------------ data


@dataclass(frozen=True)
class Scene:
    """One capture as the exploration sees it: on-table stereo features and the left image.

    ``model_seen``: False for a scene the next push is verified from although the learned model
    was not seen in it (a push that verified nothing): no reference of where things stood.
    ``region_labels`` (n,): per feature, the uniform region whose outline it lies on (-1: a point feature; None: unknown).
    """

    features: FeatureSet
    image: NDArray[np.uint8] | None = None
    camera_position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    model_seen: bool = True
    region_labels: NDArray[np.intp] | None = None


@dataclass(frozen=True)
class Snapshot:
    """The histograms taken after one push (second paper §V-A).

    ``accumulated`` and ``visible`` are word histograms (None without a vocabulary) of all confirmed
    descriptors so far (with those kept from a re-seeded model) and of the confirmed features seen
    now; ``color`` the hue-saturation histogram of the image region the visible confirmed features span;
    ``regions`` (issue 18) the region histogram of that image region with the region features on, else None.
    """

    accumulated: NDArray[np.float64] | None
    visible: NDArray[np.float64] | None
    color: NDArray[np.float64] | None
    accumulated_descriptors: NDArray[np.float32]
    visible_descriptors: NDArray[np.float32]
    regions: NDArray[np.float64] | None = None


@dataclass
class PushRecord:
    """One push (or bring-back) of the loop: which arm and why, whether the object moved, the feature counts.

    ``kind`` is ``"push"`` or ``"bring back"``; ``height_m`` the object's measured top above the
    table when the arm was chosen, m; ``tipped`` says how the push tipped the object over ("" if not).
    """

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
    kind: str = "push"
    height_m: float | None = None
    tilt_deg: float = 0.0  # the estimated motion's turn about a horizontal axis
    tipped: str = ""
    predicted_end: tuple[float, float] | None = None  # where the arm choice expected the push to leave the centre, m
    measured_end: tuple[float, float] | None = None  # the centre as measured after a verified push, m


@dataclass(frozen=True)
class TipOver:
    """A push that tipped the object over.

    Attributes
    ----------
    kind : str
        ``"turned"`` (a verified motion turned it about a horizontal axis; the model followed) or
        ``"fell"`` (verification failed; the object lies near its old place, lower).
    detail : str
        What was seen, for the log.
    hypothesis : ndarray, shape (k,), or None
        ``"fell"``: indices into the after scene's features of the hypothesis where it lies.
    """

    kind: str
    detail: str
    hypothesis: NDArray[np.intp] | None = None


@dataclass(frozen=True)
class Identification:
    """How much a hypothesis looks like the object being learned.

    Attributes
    ----------
    matches : int
        Object descriptors matched into the hypothesis at the best keypoint angle.
    color_distance : float or None
        Chi-squared distance of the colour histograms (None when either is unknown).
    rows, indices : ndarray, shape (matches,)
        The matched pairs: rows of the object's descriptor stacks, indices of the scene's features.
    """

    matches: int
    color_distance: float | None
    rows: NDArray[np.intp]
    indices: NDArray[np.intp]

    def describe(self) -> str:
        colour = "unknown" if self.color_distance is None else f"{self.color_distance:.2f}"
        return f"{self.matches} descriptor matches, colour distance {colour}"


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
        labels = None if observation.region_labels is None else observation.region_labels[observation.candidates]
        return Scene(features, observation.frame.left, observation.frame.calibration.cyclops2base[:3, 3].copy(), region_labels=labels)

    def hypotheses(self, scene: Scene) -> list[NDArray[np.intp]]:
        if len(scene.features) < self.hypothesis_params.min_points:
            return []
        colours = None  # the points' colours split flat neighbours that share a plane
        if scene.image is not None and self.hypothesis_params.colour_split:
            colours = point_colours(scene.image, scene.features.uv, self.hypothesis_params)
        found = find_hypotheses(scene.features.points_base, scene.camera_position, self.rng, self.plane_ransac,
                                self.cylinder_ransac, self.xmeans, self.hypothesis_params, colours,
                                edge_chains=self.segmentation.regions.enabled)  # issue 18: uniform objects' edge points
        out = [np.asarray(h.indices, dtype=np.intp) for h in found]
        if scene.region_labels is not None and self.hypothesis_params.region_join:  # one uniform face's edges: one object
            out = join_by_region(out, scene.region_labels, self.hypothesis_params.region_join_min_points)
        return out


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
        self.hypothesis_params = hypotheses  # the search's loose chains step as the surfaces' pieces do
        self.regions: RegionParams = segmentation.regions  # issue 18: re-identification by region where descriptors fail
        self.outline_centre = False  # ExploreParams.outline_centre: set by the tree factory
        self.outline_share = 0.0  # of the hypothesis the model was started or re-seeded from (outline_centre)
        self.footprint: FootprintParams | None = None  # ExploreParams.outline_footprint on: set by the tree factory
        self.footprint_min_share = 1.0  # ExploreParams.outline_footprint_min_share
        self.model_outlined = False  # the model's hypothesis was outline-dominated (outline_footprint)
        self.footprint_offset: NDArray[np.float64] | None = None  # its footprint centre from its median, (along, across) the sight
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
                for note in self.push_skill.notes:  # push13: optional skills the store lacks (the old behaviour for them)
                    recorder.log_text("explore/push", note, "WARN")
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
    """The hypotheses (feature indices) that may be pushed, in the order they are tried: ``min_features``+ features.

    Without ``focus_xy_m`` the order stays (the largest first). With it, only the hypotheses that have
    a point within ``focus_radius_m`` of the focus (on the table plane), the one whose points' median
    lies nearest the focus first: the task was asked about the object there, and pushing another one
    would not answer it. The nearest point, not the median, decides who is there, because a large
    object's features lie on its camera-facing faces, up to half its size from its centre.
    """
    kept = [h for h in hypotheses if len(h) >= params.min_features]
    if params.focus_xy_m is None:
        return kept
    focus = np.asarray(params.focus_xy_m, dtype=float)

    def nearest(h: NDArray[np.intp]) -> float:
        return float(np.min(np.linalg.norm(points_base[h, :2] - focus, axis=1)))

    def median_distance(h: NDArray[np.intp]) -> float:
        return float(np.linalg.norm(np.median(points_base[h, :2], axis=0) - focus))

    near = [h for h in kept if nearest(h) <= params.focus_radius_m]
    return sorted(near, key=median_distance)


def snapshot_features(model: ObjectModel, regions: RegionParams | None = None) -> list:
    """The features a snapshot's visible histogram and colour describe: the visible confirmed ones.

    With the region features on and ``regions.reseeded_query``, a model re-seeded by region after a push (none of its
    features confirmed yet) is described by its visible features, as an initial hypothesis is.
    """
    visible = [f for f in model.confirmed if f.visible]
    if not visible and regions is not None and regions.enabled and regions.reseeded_query:
        return [f for f in model.features if f.visible]
    return visible


def take_snapshot(model: ObjectModel, scene: Scene, vocabulary: Vocabulary | None, bag_of_features: BagOfFeaturesParams,
                  retained: list[NDArray[np.float32]] | None = None, regions: RegionParams | None = None) -> Snapshot:
    """The histograms of the paper after a push: all confirmed, the visible confirmed, the colour of their region.

    ``retained``: descriptor stacks (k, 128) kept from a model re-seeded after a tip-over; they count as accumulated.
    ``regions``: with the region features enabled, the region histogram of that region too (:func:`region_histogram`).
    """
    confirmed = model.confirmed
    stacks = [np.stack(f.descriptors) for f in confirmed] + list(retained or [])
    accumulated = np.concatenate(stacks) if stacks else np.zeros((0, 128), np.float32)
    visible_features = snapshot_features(model, regions)
    visible = np.stack([f.descriptors[-1] for f in visible_features]) if visible_features else np.zeros((0, 128), np.float32)
    color = None
    region = [f for f in visible_features if f.observed] if bag_of_features.color_observed_only else visible_features
    if scene.image is not None and region:
        color = region_color(scene.image, np.array([f.uv for f in region]), bag_of_features)
    bof_all = vocabulary.histogram(accumulated) if vocabulary is not None else None
    bof_visible = vocabulary.histogram(visible) if vocabulary is not None else None
    term = None
    if regions is not None and regions.enabled and color is not None:
        term = region_histogram(scene.image, np.array([f.uv for f in visible_features]), regions)
    return Snapshot(bof_all, bof_visible, color, accumulated.astype(np.float32), visible.astype(np.float32), term)


def log_model(recorder: Recorder, model: ObjectModel) -> None:
    """The object's features coloured by state, in the left image and in 3-D."""
    if not model.features:
        return
    labels = tuple(f.state.value for f in model.features)
    recorder.log_points("object/features", np.array([f.position for f in model.features]), labels)
    seen = [f for f in model.features if f.visible]
    if seen:
        recorder.log_image_features("left", ImageFeatures(np.array([f.uv for f in seen]), tuple(f.state.value for f in seen)))




def region_color(image: NDArray[np.uint8], uv: NDArray[np.float64], bag_of_features: BagOfFeaturesParams) -> NDArray[np.float64]:
    """Hue-saturation histogram of the convex hull of image points ``uv`` (n, 2) in ``image`` (h, w, 3)."""
    return color_histogram(image, convex_hull_mask(image.shape[:2], np.asarray(uv, dtype=float).reshape(-1, 2)), bag_of_features)


def object_centre_xy(position: NDArray[np.float64], camera_xy: NDArray[np.float64], surface_to_centre_m: float,
                     outline: float = 0.0) -> NDArray[np.float64]:
    """The object's centre (2,) from the median (3,) of its features, which lie on its camera-facing surface.

    The centre is taken ``surface_to_centre_m`` behind that point along the horizontal line of
    sight from the camera at ``camera_xy`` (2,): it is what the push skill is queried with. ``outline`` (0-1): the share of
    the features that are region edge points, which outline the object rather than cover its near surface
    (``ExploreParams.outline_centre``): the shift is cut by that share.
    """
    xy = np.asarray(position, dtype=float)[:2]
    sight = xy - np.asarray(camera_xy, dtype=float)[:2]
    norm = float(np.linalg.norm(sight))
    return xy + surface_to_centre_m * (1.0 - outline) * sight / norm if norm > 0 else xy.copy()


def outline_share(scene: Scene, hypothesis: NDArray[np.intp]) -> float:
    """The share (0-1) of a hypothesis' points that are region edge points (``Scene.region_labels`` >= 0; 0 unknown)."""
    if scene.region_labels is None or not len(hypothesis):
        return 0.0
    return float(np.mean(np.asarray(scene.region_labels)[hypothesis] >= 0))


def feature_height(points: NDArray[np.float64], table_z: float, percentile: float) -> float:
    """The top (m, >= 0) above the table of an object whose features are ``points`` (n, 3): their ``percentile`` height."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(points):
        return 0.0
    return max(0.0, float(np.percentile(points[:, 2], percentile)) - table_z)


def object_height(model: ObjectModel, table_z: float, percentile: float) -> float:
    """The learned object's top above the table, m, from its confirmed features (else all of them)."""
    members = model.confirmed or model.features
    return feature_height(np.array([f.position for f in members]), table_z, percentile)


def extents(points: NDArray[np.float64], percentile: float) -> tuple[float, float]:
    """(horizontal, vertical) extent of a feature cloud (n, 3), m: its spread between the ``100 - percentile``
    and ``percentile`` percentiles along its main horizontal axis and along z."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) < 2:
        return 0.0, 0.0
    low = 100.0 - percentile
    vertical = float(np.percentile(points[:, 2], percentile) - np.percentile(points[:, 2], low))
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    axis = np.linalg.svd(xy, full_matrices=False)[2][0]  # the main horizontal direction
    along = xy @ axis
    return float(np.percentile(along, percentile) - np.percentile(along, low)), vertical


def tilt_deg(rotation: NDArray[np.float64]) -> float:
    """How far a rotation (3, 3) turns the vertical, deg: its turn about a horizontal axis (a spin about z is 0)."""
    return float(np.degrees(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0))))


def nudged_centre(centre: NDArray[np.float64], push: PushParams) -> NDArray[np.float64]:
    """The object's estimated centre (2,) moved ``centre_tolerance_m`` towards the target point (not past it), m.

    The centre is guessed from the features on the object's camera-facing surface and is off by a
    few centimetres; an object whose nudged centre a push skill reaches is pushed (the skill's query
    is held inside its coached range, :meth:`behaviours.push.LearnedPush.start`).
    """
    xy = np.asarray(centre, dtype=float)[:2]
    to_target = np.asarray(push.target_point_m, dtype=float) - xy
    distance = float(np.linalg.norm(to_target))
    if distance == 0.0:
        return xy.copy()
    return xy + to_target * min(push.centre_tolerance_m, distance) / distance


def reaches(push_skill: PushSkill, side: ArmSide, *places: NDArray[np.float64]) -> bool:
    """Whether ``side``'s push skill reaches an object at any of ``places`` (each (2,)).

    An object is given by two places: its estimated centre and the median of its features (its
    near face): the centre is a guess ``surface_to_centre_m`` behind the features, and the skill
    reaches an object when it reaches either (the check of the features alone, the seed's, stays).
    The first place is the centre, the second (if given) the features' median: the push must still meet the object there
    (push13: :func:`behaviours.push.push_meets`).
    """
    return any(push_skill.reachable(side, p) for p in places) and push_meets(push_skill, side, *places[:2])


def pushable(push_skill: PushSkill | None, *places: NDArray[np.float64]) -> bool:
    """Whether an arm's push skill reaches an object at ``places`` (:func:`reaches`); True without a skill (nothing to ask)."""
    return push_skill is None or any(reaches(push_skill, side, *places) for side in ArmSide)


def can_handle(push_skill: PushSkill | None, centre: NDArray[np.float64], *places: NDArray[np.float64]) -> bool:
    """Whether an arm can push the object centred at ``centre`` (2,) (or at ``places``), or a recovery skill can bring it back."""
    return pushable(push_skill, centre, *places) or push_skill.bring_back_side(centre) is not None


def on_table(xy: NDArray[np.float64], table: TableRegion, margin_m: float) -> bool:
    """Whether (x, y) lies on the table top, at least ``margin_m`` from its edges."""
    centre, half = np.asarray(table.centre_base, dtype=float), np.asarray(table.size_xy, dtype=float) / 2
    return bool(np.all(np.abs(np.asarray(xy, dtype=float)[:2] - centre[:2]) <= half - margin_m))


def off_table(position: NDArray[np.float64], table: TableRegion, margin_m: float) -> bool:
    """Whether an object at ``position`` (3,) is about to fall off the table (``margin_m`` from its edge) or below its top."""
    return not on_table(position[:2], table, margin_m) or float(position[2]) < table.centre_base[2] - margin_m


def descriptor_stacks(model: ObjectModel, retained: list[NDArray[np.float32]] | None = None) -> list[NDArray[np.float32]]:
    """The object's descriptors, one stack (k, 128) per feature: the model's features first, then the retained ones."""
    return [np.stack(f.descriptors) for f in model.features] + list(retained or [])


def identify(stacks: list[NDArray[np.float32]], color: NDArray[np.float64] | None, scene: Scene,
             hypotheses: list[NDArray[np.intp]], explore: ExploreParams, accumulation: AccumulationParams,
             bag_of_features: BagOfFeaturesParams, sift_size_px: float) -> list[Identification]:
    """How much each hypothesis of ``scene`` looks like the object whose descriptors are ``stacks`` and colour ``color``.

    The object's descriptors are matched (:func:`match_features`: ratio test, cross-check) into
    the whole scene, upright and described again at ``explore.reidentify_angles_deg`` (a lost or
    fallen object may lie turned); a hypothesis' count is the matches landing in it at its best
    angle. Its colour distance is the chi-squared distance of the colour histograms of the object
    and of the hypothesis' image region.
    """
    f = scene.features
    options = [f.descriptors]
    if scene.image is not None and len(f) and explore.reidentify_angles_deg:
        options += [d for _, d in describe_rotated(to_gray(scene.image), f.uv, f.descriptors, explore.reidentify_angles_deg,
                                                   sift_size_px)]
    empty = np.zeros(0, np.intp)
    best = [(empty, empty) for _ in hypotheses]
    for descriptors in options:
        matched = match_features(stacks, descriptors, accumulation)
        rows = np.flatnonzero(matched >= 0)
        for k, h in enumerate(hypotheses):
            inside = rows[np.isin(matched[rows], h)]
            if len(inside) > len(best[k][0]):
                best[k] = (inside, matched[inside])
    out = []
    for h, (rows, indices) in zip(hypotheses, best):
        distance = None
        if color is not None and scene.image is not None and len(h):
            distance = float(chi2_distance(color, region_color(scene.image, f.uv[h], bag_of_features)))
        out.append(Identification(len(rows), distance, rows, indices))
    return out


def is_the_object(identification: Identification, explore: ExploreParams) -> bool:
    """A searched-for hypothesis is the object: ``reidentify_min_matches`` descriptor matches and, when known, a close colour."""
    colour_ok = identification.color_distance is None or identification.color_distance <= explore.reidentify_max_color_distance
    return identification.matches >= explore.reidentify_min_matches and colour_ok


def looks_like(identification: Identification, explore: ExploreParams) -> bool:
    """A hypothesis where the object fell is the object by descriptors or by colour (the place already speaks for it)."""
    colour = identification.color_distance
    return identification.matches >= explore.reidentify_min_matches or (
        colour is not None and colour <= explore.reidentify_max_color_distance)


def find_by_region(model: ObjectModel, color: NDArray[np.float64] | None, scene: Scene, hypotheses: list[NDArray[np.intp]],
                   pushed: bool, regions: RegionParams, bag_of_features: BagOfFeaturesParams) -> RegionMatch | str:
    """Issue 18: the hypothesis that is the object by colour, place and size (:func:`reidentify_by_region`), when the region
    features are on (an object without texture: its descriptors do not survive a change of view); else why not."""
    if not regions.enabled:
        return "region features off"
    if color is None or scene.image is None:
        return "no colour of the object known"
    f = scene.features
    distances = [float(chi2_distance(color, region_color(scene.image, f.uv[h], bag_of_features))) if len(h) else None
                 for h in hypotheses]
    return reidentify_by_region(np.array([x.position for x in model.features]).reshape(-1, 3), distances,
                                [f.points_base[h] for h in hypotheses], pushed, regions.reidentify)


def relocate_model(model: ObjectModel, scene: Scene, identification: Identification, rigid_motion: RigidMotionParams,
                   rng: np.random.Generator) -> RigidMotion | None:
    """Move the model's features by the rigid motion its matched pairs agree on (RANSAC); None (model unchanged) if none does.

    Relocation is no verification: feature states stay as they are.
    """
    keep = identification.rows < len(model.features)
    rows, indices = identification.rows[keep], identification.indices[keep]
    if len(rows) < max(3, rigid_motion.min_inliers):
        return None
    old = np.array([model.features[r].position for r in rows])
    motion = estimate_rigid_motion(old, scene.features.points_base[indices], rigid_motion, rng)
    if motion is None:
        return None
    seen = {int(r): int(j) for r, j, ok in zip(rows, indices, motion.inliers) if ok}
    for r, feature in enumerate(model.features):
        feature.position = motion.apply(feature.position)[0]
        feature.visible = feature.observed = r in seen
        if r in seen:
            feature.position = scene.features.points_base[seen[r]].copy()
            feature.uv = scene.features.uv[seen[r]].copy()
    return motion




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

    def note(self, bb, path: str, text: str, level: str = "WARN") -> None:
        """A recovery: appended to ``/explore/recoveries`` (``bb`` writes it) and logged at ``level``."""
        recoveries = list(_get(bb, RECOVERIES, []))
        recoveries.append(text)
        bb.set(RECOVERIES, recoveries)
        self.recorder.log_text(path, text, level)

    def fail(self, path: str, text: str) -> Status:
        """FAILURE with ``text`` as the reason, logged as an ERROR."""
        self.feedback_message = text
        self.recorder.log_text(path, text, "ERROR")
        return Status.FAILURE

    def nudged(self, centre: NDArray[np.float64]) -> NDArray[np.float64]:
        """``centre`` (2,) moved ``centre_tolerance_m`` towards the target point (:func:`nudged_centre`)."""
        return nudged_centre(centre, self.session.push_params)

    def hypothesis_centre(self, scene: Scene, hypothesis: NDArray[np.intp]) -> NDArray[np.float64]:
        """A hypothesis' centre (2,) as the push skill would be queried with it (:func:`hypothesis_centre_xy`)."""
        s = self.session
        return hypothesis_centre_xy(scene, hypothesis, s.push_params, s.outline_centre, s.footprint, s.footprint_min_share)

    def centre_xy(self, model: ObjectModel) -> NDArray[np.float64]:
        """The learned object's centre (2,) as the push skill is queried with it (:func:`object_centre_xy`)."""
        s = self.session
        camera = self.robot.stereo.calibration().cyclops2base[:2, 3]
        if s.footprint_offset is not None:  # outline-dominated: its median moved as its footprint centre lay from it
            return offset_from_sight(object_position(model), camera, s.footprint_offset)
        return object_centre_xy(object_position(model), camera, s.push_params.surface_to_centre_m, s.outline_share)


def _scene_hypotheses(perception: ExplorePerception, scene: Scene, explore: ExploreParams) -> list[NDArray[np.intp]]:
    """The scene's hypotheses of ``min_features``+ features in the order they are pushed (:func:`hypotheses_to_push`)."""
    return hypotheses_to_push(scene.features.points_base, perception.hypotheses(scene), explore)


def _untried(points: NDArray[np.float64], hypotheses: list[NDArray[np.intp]], tried: list[NDArray[np.float64]],
             radius_m: float) -> list[NDArray[np.intp]]:
    """The hypotheses whose median point lies farther than ``radius_m`` from every centre in ``tried``."""
    return [h for h in hypotheses if min(float(np.linalg.norm(np.median(points[h], axis=0) - c)) for c in tried) > radius_m]


def _xy(v) -> str:
    return f"({float(v[0]):.3f}, {float(v[1]):.3f}) m"


def outlined(scene: Scene, hypothesis: NDArray[np.intp], min_share: float) -> bool:
    """Whether a hypothesis' points are mostly region edge points (issue 18: its :func:`outline_share` >= ``min_share``)."""
    return len(hypothesis) > 0 and outline_share(scene, hypothesis) >= min_share


def region_outline(scene: Scene, hypothesis: NDArray[np.intp], radius_m: float) -> NDArray[np.intp]:
    """A hypothesis' points and the scene's points (indices) on the outline of the region most of its edge points outline
    that lie within ``radius_m`` (horizontally) of its median. A uniform cylinder's silhouette edges are often hypotheses
    of their own (a line, or part of one, each, a diameter apart); its region's outline joins them (the table's region
    outlines every object: hence the radius)."""
    labels = np.asarray(scene.region_labels)
    own = labels[hypothesis][labels[hypothesis] >= 0]
    if not len(own):
        return np.asarray(hypothesis, dtype=np.intp)
    values, counts = np.unique(own, return_counts=True)
    points = scene.features.points_base
    near = np.linalg.norm(points[:, :2] - np.median(points[hypothesis, :2], axis=0), axis=1) <= radius_m
    return np.union1d(hypothesis, np.flatnonzero((labels == values[np.argmax(counts)]) & near))


def hypothesis_footprint(scene: Scene, hypothesis: NDArray[np.intp], footprint: FootprintParams,
                         min_share: float) -> Footprint | None:
    """The footprint (:func:`skills.vision.footprint.outline_footprint`) of an :func:`outlined` hypothesis' regions'
    outline (:func:`region_outline`), seen from the scene's camera; None when not outlined or nothing fits."""
    if not outlined(scene, hypothesis, min_share):
        return None
    points = scene.features.points_base[region_outline(scene, hypothesis, footprint.region_radius_m)]
    return outline_footprint(points, footprint, scene.camera_position[:2])


def sight_frame(position: NDArray[np.float64], camera_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows (2, 2): the horizontal unit line of sight from ``camera_xy`` (2,) to ``position`` (2+,) and its left normal."""
    sight = np.asarray(position, dtype=float)[:2] - np.asarray(camera_xy, dtype=float)[:2]
    sight = sight / max(float(np.linalg.norm(sight)), 1e-9)
    return np.array([sight, [-sight[1], sight[0]]])


def offset_from_sight(position: NDArray[np.float64], camera_xy: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
    """``position``'s (x, y) moved by ``offset`` (2,): (along, across) its line of sight from ``camera_xy``, m."""
    return np.asarray(position, dtype=float)[:2] + np.asarray(offset, dtype=float) @ sight_frame(position, camera_xy)


def hypothesis_centre_xy(scene: Scene, hypothesis: NDArray[np.intp], push: PushParams, outline_centre: bool = False,
                         footprint: FootprintParams | None = None, footprint_min_share: float = 1.0) -> NDArray[np.float64]:
    """A hypothesis' centre (2,) as the push skill would be queried with it (``outline_centre``: ExploreParams').

    With ``footprint`` (``ExploreParams.outline_footprint``) a hypothesis whose points are mostly region edge points
    (:func:`outlined` by ``footprint_min_share``) is centred on the footprint its edge points trace
    (:func:`skills.vision.footprint.outline_footprint`); without a footprint found, as without it.
    """
    if footprint is not None:
        found = hypothesis_footprint(scene, hypothesis, footprint, footprint_min_share)
        if found is not None:
            return found.centre
    return object_centre_xy(np.median(scene.features.points_base[hypothesis], axis=0), scene.camera_position,
                            push.surface_to_centre_m, outline_share(scene, hypothesis) if outline_centre else 0.0)


def _note_outline(session: ExploreSession | None, scene: Scene, hypothesis: NDArray[np.intp]) -> None:
    if session is not None:
        session.outline_share = outline_share(scene, hypothesis) if session.outline_centre else 0.0
        session.model_outlined = session.footprint is not None and outlined(scene, hypothesis, session.footprint_min_share)
        session.footprint_offset = None
        if session.model_outlined:  # where its footprint centre lies from its median, in its line of sight's frame
            found = hypothesis_footprint(scene, hypothesis, session.footprint, session.footprint_min_share)
            if found is not None:
                median = np.median(scene.features.points_base[hypothesis], axis=0)
                session.footprint_offset = sight_frame(median, scene.camera_position) @ (found.centre - median[:2])


def start_model(bb, scene: Scene, hypotheses: list[NDArray[np.intp]], accumulation: AccumulationParams,
                rigid_motion: RigidMotionParams, bag_of_features: BagOfFeaturesParams | None = None, *,
                session: ExploreSession | None = None) -> None:
    """Make the first of ``hypotheses`` the object being learned; the rest wait for a missed push.

    With ``bag_of_features`` and an image, ``/explore/color`` becomes the hypothesis' colour histogram. With ``session``
    its ``outline_share`` becomes the hypothesis' (with ``outline_centre``).
    """
    f = scene.features
    first = hypotheses[0]
    _note_outline(session, scene, first)
    model = ObjectModel.from_hypothesis(FeatureSet(f.points_base[first], f.uv[first], f.descriptors[first]),
                                        accumulation, rigid_motion)
    bb.set(MODEL, model)
    bb.set(BEFORE, scene)
    bb.set(HYPOTHESES, hypotheses[1:])
    bb.set(TARGET, model_sighting(model))
    bb.set(POSITION, object_position(model))
    if bag_of_features is not None:
        bb.set(COLOR, region_color(scene.image, f.uv[first], bag_of_features) if scene.image is not None else None)


def reseed_model(bb, scene: Scene, hypothesis: NDArray[np.intp], accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams, moved: bool = False, *,
                 session: ExploreSession | None = None) -> tuple[ObjectModel, int]:
    """The object seen anew as ``hypothesis`` of ``scene``: a new model there, its count of pushes and the old descriptors kept.

    With ``session`` its ``outline_share`` becomes the hypothesis' (with ``outline_centre``).

    The old model's confirmed features' descriptor stacks join ``/explore/retained`` (re-identification
    and the accumulated histogram use them); ``moved`` (the push emptied the old model's place and the
    object was found where it went: its features were the object's, confirmed or not) keeps every
    feature's. Returns the new model and the number of stacks kept.
    """
    _note_outline(session, scene, hypothesis)
    old: ObjectModel = bb.get(MODEL)
    kept = [np.stack(f.descriptors) for f in (old.features if moved else old.confirmed)]
    retained = list(_get(bb, RETAINED, [])) + kept
    f = scene.features
    model = ObjectModel.from_hypothesis(FeatureSet(f.points_base[hypothesis], f.uv[hypothesis], f.descriptors[hypothesis]),
                                        accumulation, rigid_motion)
    model.pushes = old.pushes  # the pushes that taught the object still count
    bb.set(MODEL, model)
    bb.set(RETAINED, retained)
    bb.set(BEFORE, scene)
    bb.set(TARGET, model_sighting(model))
    bb.set(POSITION, object_position(model))
    return model, len(kept)


class FindHypotheses(_Exploring):
    """Capture and generate hypotheses (:func:`hypotheses_to_push`) into ``/explore/candidates``; FAILURE when there are none.

    Resets the run's history, recoveries and counters (``keep_recoveries``: all but the recoveries, for a
    detection after a recovery such as :class:`PushOccluderAside`).
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, look: LookParams,
                 keep_recoveries: bool = False) -> None:
        super().__init__(name, session)
        self.explore, self.look, self.keep_recoveries = explore, look, keep_recoveries
        self.bb = _client(self, write=(CANDIDATES, BEFORE, HISTORY, RECOVERIES, MISSES, TRIED, TIPPED, RETAINED, COLOR,
                                       PUSHED_FROM, MOVED_TO, SEARCHED))

    def initialise(self) -> None:
        self._tries = 0

    def update(self) -> Status:
        self._tries += 1
        scene = self.perception.capture()
        hypotheses = _scene_hypotheses(self.perception, scene, self.explore)
        for key, empty in ((HISTORY, []), (RECOVERIES, []), (MISSES, 0), (TRIED, []), (TIPPED, None), (RETAINED, []), (COLOR, None),
                           (PUSHED_FROM, None), (MOVED_TO, None), (SEARCHED, [])):
            if not (key == RECOVERIES and self.keep_recoveries and self.bb.exists(RECOVERIES)):
                self.bb.set(key, empty)
        if not hypotheses:
            focus = self.explore.focus_xy_m
            near = "" if focus is None else f" within {self.explore.focus_radius_m} m of the focus point {tuple(focus)}"
            self.feedback_message = (f"no hypothesis of {self.explore.min_features}+ features{near} among "
                                     f"{len(scene.features)} points ({self._tries}/{self.look.detect_attempts})")
            return Status.FAILURE if self._tries >= self.look.detect_attempts else Status.RUNNING
        self.bb.set(BEFORE, scene)
        self.bb.set(CANDIDATES, hypotheses)
        self.feedback_message = f"{len(hypotheses)} hypotheses, the largest of {len(hypotheses[0])} features"
        return Status.SUCCESS


def focus_pool(points_base: NDArray[np.float64], focus_xy: NDArray[np.float64], radius_m: float) -> NDArray[np.intp]:
    """Indices of the points of ``points_base`` (n, 3) within ``radius_m`` of ``focus_xy`` (2,) on the table plane."""
    near = np.linalg.norm(np.asarray(points_base, dtype=float)[:, :2] - np.asarray(focus_xy, dtype=float)[:2], axis=1) <= radius_m
    return np.flatnonzero(near).astype(np.intp)


def linked_from(points: NDArray[np.float64], start: int, link_m: float) -> NDArray[np.intp]:
    """Indices (k,) of ``points`` (n, 3) reached from point ``start`` by steps of at most ``link_m`` (single linkage), sorted."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    reached = np.zeros(len(p), dtype=bool)
    reached[start] = True
    frontier = [start]
    while frontier:
        near = np.linalg.norm(p[:, None, :] - p[frontier][None, :, :], axis=2).min(axis=1) <= link_m
        new = np.flatnonzero(near & ~reached)
        reached[new] = True
        frontier = list(new)
    return np.flatnonzero(reached).astype(np.intp)


def scene_subset(scene: Scene, indices: NDArray[np.intp]) -> Scene:
    """``scene`` with only its features ``indices`` (k,) (same image and camera)."""
    f = scene.features
    labels = None if scene.region_labels is None else scene.region_labels[indices]
    return Scene(FeatureSet(f.points_base[indices], f.uv[indices], f.descriptors[indices]), scene.image, scene.camera_position,
                 region_labels=labels)


class HypothesesAtFocus(_Exploring):
    """A recovery when no hypothesis of the whole scene lies at the focus point: look at the points there alone.

    The planes and cylinders of a crowded scene may take a flat or weakly textured object's few points
    into a surface of its neighbours (a round's inliers leave the pool): the hypotheses are searched
    again among the points within ``focus_pool_m`` of the focus only. When none comes of them either,
    the points of the pool linked (steps of ``focus_link_m`` at most) to the one nearest the focus are
    the object (the step grown up to ``focus_link_max_m`` when that chains ``min_features`` of them,
    :func:`grown_from`, unless the grown chain's median then lies farther than ``focus_radius_m`` from the
    focus: mostly a neighbour), if that point lies within ``focus_radius_m`` of it and there are ``min_features``+ of
    them (the task named the object there; the pushes' verification keeps only what moves with it).
    When that chain is short too, the points at the focus and on its near side are the object
    (:func:`behaviours.explore_focus.near_side_at_focus`: a large box or book shows most of its points on the
    faces turned to the camera). FAILURE (saying how many points lie there) otherwise, or without a focus point.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams) -> None:
        super().__init__(name, session)
        self.explore = explore
        self.bb = _client(self, write=(CANDIDATES, BEFORE, RECOVERIES))

    def update(self) -> Status:
        if self.explore.focus_xy_m is None:
            self.feedback_message = "no focus point"
            return Status.FAILURE
        scene = self.perception.capture()
        focus = np.asarray(self.explore.focus_xy_m, dtype=float)
        pool = focus_pool(scene.features.points_base, focus, self.explore.focus_pool_m)
        hypotheses: list[NDArray[np.intp]] = []
        how = ""
        if len(pool) >= self.explore.min_features:
            found = self.perception.hypotheses(scene_subset(scene, pool))
            hypotheses = hypotheses_to_push(scene.features.points_base, [pool[h] for h in found], self.explore)
            how = f"{len(hypotheses)} hypotheses among the {len(pool)} points within {self.explore.focus_pool_m} m of it"
        if not hypotheses:
            at = self.linked_at_focus(scene.features.points_base, pool, focus)
            how = f"the {len(at)} points linked at it taken as the object"
            if len(at) < self.explore.min_features:
                side = near_side_at_focus(scene.features.points_base, scene.camera_position, focus,
                                          float(self.session.table.centre_base[2]), self.explore)
                if len(side) < self.explore.min_features:
                    self.feedback_message = (f"no hypothesis at the focus point {tuple(self.explore.focus_xy_m)}, even among the "
                                             f"points near it alone: {len(at)} points linked there, fewer than "
                                             f"{self.explore.min_features}, and {len(side)} there and on its near side; "
                                             f"{self.hidden(scene, focus)}")
                    return Status.FAILURE
                how = (f"the {len(side)} points there and on its near side taken as the object (only {len(at)} linked at "
                       "it)")
                at = side
            hypotheses = [at]
        self.bb.set(BEFORE, scene)
        self.bb.set(CANDIDATES, hypotheses)
        self.note(self.bb, "explore/target", f"no hypothesis of the scene at the focus point {tuple(self.explore.focus_xy_m)}: {how}")
        self.feedback_message = how
        return Status.SUCCESS

    def hidden(self, scene: Scene, focus: NDArray[np.float64]) -> str:
        """Whether something in front hides the focus point from this view (:func:`in_front_of`), for the failure."""
        points = scene.features.points_base
        at = np.array([focus[0], focus[1], self.session.table.centre_base[2]])
        near = int(np.sum(np.linalg.norm(points[:, :2] - focus, axis=1) <= self.explore.focus_radius_m))
        front = in_front_of(points, scene.camera_position, at, self.explore.focus_radius_m)
        if not len(front):
            return f"{near} points within {self.explore.focus_radius_m} m of it and none in front of it: too few features there"
        where = np.median(points[front], axis=0)
        return (f"{near} points within {self.explore.focus_radius_m} m of it and {len(front)} in front of it (around "
                f"({where[0]:.3f}, {where[1]:.3f}, {where[2]:.3f}) m): hidden from this view behind another object, or the "
                f"near side of a large one there")

    def linked_at_focus(self, points: NDArray[np.float64], pool: NDArray[np.intp], focus: NDArray[np.float64]) -> NDArray[np.intp]:
        """The points of ``pool`` linked to its point nearest ``focus`` (2,), if that one is within ``focus_radius_m``; else none."""
        if not len(pool):
            return pool
        distance = np.linalg.norm(points[pool, :2] - focus, axis=1)
        nearest = int(np.argmin(distance))
        if distance[nearest] > self.explore.focus_radius_m:
            return pool[:0]
        e = self.explore
        grown = pool[grown_from(points[pool], nearest, e.focus_link_m, e.focus_link_max_m, e.min_features)]
        # a longer step that reaches mostly another object moves the chain's middle away from the focus: keep the short one
        if np.linalg.norm(np.median(points[grown, :2], axis=0) - focus) > e.focus_radius_m:
            return pool[grown_from(points[pool], nearest, e.focus_link_m, e.focus_link_m, e.min_features)]
        return grown


class PushOccluderAside(_Exploring):
    """A recovery when the focus point is hidden: push the hypothesis in front of it aside once, so that it can be seen.

    The seed's robot pushes to perceive. In ``initialise()`` the scene is captured and the hypothesis
    that hides the focus (:func:`behaviours.explore_focus.occluder_of_focus`) is pushed by the arm on
    its side of the target point (the other arm when that one does not reach it): the push skills
    swing objects sideways, off the line of sight. The push is polled until done; the tree then looks
    at the focus again. FAILURE without a focus point, with ``focus_uncover`` off, when nothing hides
    it, or when no arm reaches what does, saying why after what ``at_focus`` (the recovery before it)
    saw; nothing of the push is learned.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, at_focus: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name, session)
        self.explore, self.at_focus = explore, at_focus
        self.bb = _client(self, write=(RECOVERIES,))
        self._why = ""
        self._side: ArmSide | None = None

    def initialise(self) -> None:
        self._side, self._why = None, ""
        e = self.explore
        if e.focus_xy_m is None or not e.focus_uncover:
            self._why = "no focus point" if e.focus_xy_m is None else "uncovering the focus is off (explore.focus_uncover)"
            return
        if self.push_skill is None:
            self._why = self.session.push_skill_error or "no push skill"
            return
        scene = self.perception.capture()
        points = scene.features.points_base
        hypotheses = self.perception.hypotheses(scene)
        table_z = float(self.session.table.centre_base[2])
        found = occluder_of_focus(points, scene.camera_position, hypotheses, np.asarray(e.focus_xy_m), table_z, e)
        if found is None:
            self._why = f"nothing in front of the focus point {tuple(e.focus_xy_m)} to push aside"
            return
        k, front = found
        h = hypotheses[k]
        centre = self.nudged(self.hypothesis_centre(scene, h))
        median = np.median(points[h, :2], axis=0)
        side, _ = choose_arm(centre, self.session.push_params, None)
        sides = [s for s in (side, ArmSide.LEFT if side is ArmSide.RIGHT else ArmSide.RIGHT) if reaches(self.push_skill, s, centre, median)]
        if not sides:
            self._why = f"the hypothesis hiding the focus point (at {_xy(median)}, {front} points in front of it) is out of reach"
            return
        self._side = sides[0]
        height = feature_height(points[h], table_z, e.height_percentile)
        self.push_skill.start(self._side, centre, height_m=height)
        self.note(self.bb, "explore/target", f"the focus point {tuple(e.focus_xy_m)} is hidden behind a hypothesis at {_xy(median)} "
                  f"({len(h)} features, {front} in front of it): pushing it aside with the {self._side.value} arm, then looking again")

    def update(self) -> Status:
        if self._side is None:
            seen = self.at_focus.feedback_message
            self.feedback_message = f"{seen}; {self._why}" if seen else self._why
            return Status.FAILURE
        if self.push_skill.done():
            self.feedback_message = f"pushed aside with the {self._side.value} arm"
            return Status.SUCCESS
        self.feedback_message = "pushing aside"
        return Status.RUNNING


class _Targeting(_Exploring):
    """A node of the target choice: the hypotheses of ``/explore/candidates``, in reach or not (:func:`choose_target`)."""

    def __init__(self, name: str, session: ExploreSession, accumulation: AccumulationParams, rigid_motion: RigidMotionParams,
                 bag_of_features: BagOfFeaturesParams, explore: ExploreParams | None = None) -> None:
        super().__init__(name, session)
        self.accumulation, self.rigid_motion, self.bag_of_features = accumulation, rigid_motion, bag_of_features
        self.keep_order = explore is not None and explore.focus_xy_m is not None  # a focus names the object: its order stands
        self.bb = _client(self, read=(CANDIDATES,), write=(MODEL, BEFORE, HYPOTHESES, TARGET, POSITION, RECOVERIES, COLOR))

    def candidates(self) -> tuple[Scene, list[NDArray[np.intp]], list[NDArray[np.float64]], list[bool], list[bool]]:
        """The scene, its hypotheses, their centres (2,), whether an arm pushes each directly and whether one can be pushed
        or brought back."""
        scene: Scene = self.bb.get(BEFORE)
        hypotheses = list(self.bb.get(CANDIDATES))
        centres = [self.hypothesis_centre(scene, h) for h in hypotheses]
        faces = [np.median(scene.features.points_base[h, :2], axis=0) for h in hypotheses]
        direct = [pushable(self.push_skill, c, f, self.nudged(c)) for c, f in zip(centres, faces)]
        handled = [d or can_handle(self.push_skill, c, f, self.nudged(c)) for d, c, f in zip(direct, centres, faces)]
        return scene, hypotheses, centres, direct, handled

    def chosen(self) -> tuple[Scene, list[NDArray[np.intp]], list[NDArray[np.float64]], list[bool], list[bool], int | None]:
        """:meth:`candidates` and the index :func:`choose_target` takes (None: none can be handled)."""
        scene, hypotheses, centres, direct, handled = self.candidates()
        return scene, hypotheses, centres, direct, handled, choose_target(direct, handled, self.keep_order)

    def take(self, scene: Scene, hypotheses: list[NDArray[np.intp]], handled: list[bool], chosen: int) -> None:
        """The ``chosen`` hypothesis becomes the object; the others that can be handled wait for a missed push, in order."""
        rest = [h for k, (h, good) in enumerate(zip(hypotheses, handled)) if good and k != chosen]
        start_model(self.bb, scene, [hypotheses[chosen], *rest], self.accumulation, self.rigid_motion, self.bag_of_features, session=self.session)
        log_model(self.recorder, self.bb.get(MODEL))


class TakeLargest(_Targeting):
    """The largest hypothesis becomes the object when an arm can push it (directly, or nothing can be: a bring-back; with a
    focus point, the one nearest it when it can be pushed or brought back); FAILURE, saying why, if not."""

    def update(self) -> Status:
        scene, hypotheses, centres, direct, handled, chosen = self.chosen()
        if chosen != 0:
            why = "out of reach of both arms" if not handled[0] else "in reach only by a bring-back, and another hypothesis is not"
            self.feedback_message = f"the largest hypothesis ({len(hypotheses[0])} features) at {_xy(centres[0])} is {why}"
            return Status.FAILURE
        self.take(scene, hypotheses, handled, chosen)
        self.feedback_message = f"the largest hypothesis ({len(hypotheses[0])} features) at {_xy(centres[0])}"
        return Status.SUCCESS


class SkipUnreachable(_Targeting):
    """The largest hypothesis an arm can push becomes the object (:func:`choose_target`); each one skipped is a recovery
    with its reason (out of reach, or in reach only by a bring-back while this one is pushed directly)."""

    def update(self) -> Status:
        scene, hypotheses, centres, direct, handled, chosen = self.chosen()
        if chosen is None:
            self.feedback_message = "no hypothesis in reach"
            return Status.FAILURE
        for k in range(chosen):
            why = "out of reach of both arms" if not handled[k] else "only a bring-back would bring it into reach"
            self.note(self.bb, "explore/target", f"hypothesis {k + 1} ({len(hypotheses[k])} features) at {_xy(centres[k])} "
                      f"{why}: skipped")
        self.take(scene, hypotheses, handled, chosen)
        self.feedback_message = f"hypothesis {chosen + 1} ({len(hypotheses[chosen])} features) at {_xy(centres[chosen])}"
        return Status.SUCCESS


class NoneInReach(_Targeting):
    """FAILURE: no hypothesis of the scene can be pushed, saying where they are."""

    def update(self) -> Status:
        _, hypotheses, centres, _, _ = self.candidates()
        where = ", ".join(_xy(c) for c in centres)
        return self.fail("explore/target", f"no hypothesis within reach of an arm: all {len(hypotheses)} hypotheses are out of "
                         f"reach of both arms (at {where})")


class Relocate(_Exploring):
    """Find the object again after the gaze lost it: match its descriptors in a new capture, move the model there.

    Too few descriptor matches, with the region features on (an object without texture): the
    hypothesis that is it by colour, place and size (:func:`find_by_region`) re-seeds the model there,
    its descriptors kept. FAILURE with a reason when the re-gaze attempts are used up or it is not seen.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams, bag_of_features: BagOfFeaturesParams | None = None) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation, self.rigid_motion = explore, accumulation, rigid_motion
        self.bag_of_features = bag_of_features or BagOfFeaturesParams()
        self.bb = _client(self, read=(COLOR, HISTORY), write=(MODEL, TARGET, RECOVERIES, BEFORE, POSITION, RETAINED))
        self.rng = np.random.default_rng(explore.seed + 3)

    def update(self) -> Status:
        recoveries = list(_get(self.bb, RECOVERIES, []))
        if sum(r.startswith("re-gaze") for r in recoveries) >= self.explore.regaze_attempts:
            self.feedback_message = f"object lost from view; {self.explore.regaze_attempts} re-gaze attempts used up"
            return Status.FAILURE
        self.note(self.bb, "explore/view", "re-gaze: object lost from view")
        model: ObjectModel = self.bb.get(MODEL)
        scene = self.perception.capture()
        matched = match_features(descriptor_stacks(model), scene.features.descriptors, self.accumulation)
        rows = np.flatnonzero(matched >= 0)
        if len(rows) < max(3, self.rigid_motion.min_inliers):
            return self.by_region(model, scene, len(rows))
        found = matched[rows]
        if relocate_model(model, scene, Identification(len(rows), None, rows, found), self.rigid_motion, self.rng) is not None:
            self.bb.set(BEFORE, scene)  # the model moved to where it is seen: the next push is verified from here
            self.bb.set(POSITION, object_position(model))
        self.bb.set(TARGET, sighting_of(scene.features.points_base[found], scene.features.uv[found]))
        self.feedback_message = f"relocated by {len(found)} features"
        return Status.SUCCESS

    def by_region(self, model: ObjectModel, scene: Scene, matches: int) -> Status:
        """The object re-identified by colour, place and size, the model re-seeded there; FAILURE when it is not."""
        if not self.session.regions.enabled:
            self.feedback_message = f"object lost: {matches} of its features seen after the re-gaze"
            return Status.FAILURE
        hypotheses = [h for h in self.perception.hypotheses(scene) if len(h) >= self.explore.min_features]
        before: Scene | None = _get(self.bb, BEFORE)
        pushed = bool(_get(self.bb, HISTORY, [])) and before is not None and not before.model_seen
        found = find_by_region(model, _get(self.bb, COLOR), scene, hypotheses, pushed, self.session.regions, self.bag_of_features)
        if isinstance(found, str):
            self.feedback_message = f"object lost: {matches} of its features seen after the re-gaze; by region: {found}"
            return Status.FAILURE
        _, kept = reseed_model(self.bb, scene, hypotheses[found.index], self.accumulation, self.rigid_motion, session=self.session)
        self.note(self.bb, "explore/view", f"re-gaze: object re-identified by region ({found.describe()}): re-seeded there "
                  f"({len(hypotheses[found.index])} features, {kept} descriptor stacks kept)")
        self.feedback_message = f"relocated by region ({found.describe()})"
        return Status.SUCCESS


def search_points(table: TableRegion, explore: ExploreParams) -> list[tuple[str, tuple[float, float, float]]]:
    """The search's gaze points on the table top (``search_gaze_frac``), each with a name a user reads."""
    centre, half = np.asarray(table.centre_base, dtype=float), np.asarray(table.size_xy, dtype=float) / 2
    out = []
    for fx, fy in explore.search_gaze_frac:
        words = [w for w, on in (("far", fx > 0), ("near", fx < 0), ("left", fy > 0), ("right", fy < 0)) if on]
        name = "table centre" if not words else f"the table's {' '.join(words)} part"
        out.append((name, (float(centre[0] + fx * half[0]), float(centre[1] + fy * half[1]), float(centre[2]))))
    return out


class ReidentifyObject(_Exploring):
    """Look for the lost object among the hypotheses seen from here: by its accumulated descriptors and its colour.

    The hypothesis with the most descriptor matches that :func:`is_the_object` becomes the object:
    the model moves there by the motion its matches agree on (re-seeded there when they agree on
    none, its descriptors kept) and it becomes the gaze target. The candidates are the view's hypotheses
    and the chains of points none of them took (:func:`behaviours.explore_focus.search_candidates`).
    FAILURE when no candidate is it.
    """

    def __init__(self, name: str, session: ExploreSession, where: str, explore: ExploreParams, accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams, bag_of_features: BagOfFeaturesParams, sift_size_px: float) -> None:
        super().__init__(name, session)
        self.where, self.explore, self.accumulation, self.rigid_motion = where, explore, accumulation, rigid_motion
        self.bag_of_features, self.sift_size_px = bag_of_features, sift_size_px
        self.bb = _client(self, read=(COLOR, HISTORY), write=(MODEL, BEFORE, TARGET, POSITION, RECOVERIES, RETAINED, SEARCHED))
        self.rng = np.random.default_rng(explore.seed + 4)

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        scene = self.perception.capture()
        # the surfaces' hypotheses, then the chains of points no surface took (a box's sparse faces after a large push)
        hypotheses, loose = search_candidates(scene.features.points_base, self.perception.hypotheses(scene), self.explore,
                                              self.session.hypothesis_params)
        found = identify(descriptor_stacks(model, _get(self.bb, RETAINED, [])), _get(self.bb, COLOR), scene, hypotheses,
                         self.explore, self.accumulation, self.bag_of_features, self.sift_size_px)
        matches = [k for k, i in enumerate(found) if is_the_object(i, self.explore)]
        if not matches and self.session.regions.enabled:  # an object without texture: by colour, place and size
            before: Scene | None = _get(self.bb, BEFORE)
            pushed = bool(_get(self.bb, HISTORY, [])) and before is not None and not before.model_seen
            region = find_by_region(model, _get(self.bb, COLOR), scene, hypotheses, pushed, self.session.regions,
                                    self.bag_of_features)
            if isinstance(region, RegionMatch):
                self.bb.set(SEARCHED, [])
                h = hypotheses[region.index]
                _, kept = reseed_model(self.bb, scene, h, self.accumulation, self.rigid_motion, session=self.session)
                self.bb.set(TARGET, sighting_of(scene.features.points_base[h], scene.features.uv[h]))
                self.note(self.bb, "explore/search", f"search: object re-identified by region from {self.where} among "
                          f"{len(hypotheses)} hypotheses ({region.describe()}): re-seeded there ({len(h)} features, {kept} "
                          "descriptor stacks kept)")
                self.feedback_message = f"re-identified by region ({region.describe()})"
                return Status.SUCCESS
        if not matches:
            best = max(found, key=lambda i: i.matches, default=None)
            self.feedback_message = (f"not among the {len(hypotheses)} hypotheses seen from {self.where}"
                                     + (f" ({loose} of them loose chains of points)" if loose else "")
                                     + ("" if best is None else f" (the likest: {best.describe()})"))
            self.recorder.log_text("explore/search", self.feedback_message)
            self.bb.set(SEARCHED, list(_get(self.bb, SEARCHED, [])) + [(scene, hypotheses)])  # for the search by colour
            return Status.FAILURE
        self.bb.set(SEARCHED, [])
        k = max(matches, key=lambda j: (found[j].matches, -(found[j].color_distance or 0.0)))
        h = hypotheses[k]
        if relocate_model(model, scene, found[k], self.rigid_motion, self.rng) is not None:
            how = "the model moved there"
            self.bb.set(BEFORE, scene)
            self.bb.set(POSITION, object_position(model))
        else:
            _, kept = reseed_model(self.bb, scene, h, self.accumulation, self.rigid_motion, session=self.session)
            how = f"re-seeded there ({len(h)} features, {kept} descriptor stacks kept)"
        where = np.median(scene.features.points_base[h], axis=0)
        self.bb.set(TARGET, sighting_of(scene.features.points_base[h], scene.features.uv[h]))
        self.note(self.bb, "explore/search", f"search: object re-identified at {_xy(where)} from {self.where} among "
                  f"{len(hypotheses)} hypotheses by {found[k].describe()}: {how}")
        self.feedback_message = f"re-identified by {found[k].describe()}"
        return Status.SUCCESS


def stood_before(points: NDArray[np.float64], before: NDArray[np.float64], radius_m: float) -> NDArray[np.bool_]:
    """Which of ``points`` (n, 3) lie within ``radius_m`` of a point of ``before`` (m, 3): something stood there already."""
    if not len(before) or not len(points):
        return np.zeros(len(points), bool)
    d2 = ((points[:, None, :] - before[None, :, :]) ** 2).sum(axis=2)  # (n, m): a view's few hundred points at most
    return d2.min(axis=1) <= radius_m ** 2


@dataclass(frozen=True)
class MovedFind:
    """The object found by colour where something moved (:func:`find_moved`).

    Attributes
    ----------
    scene : Scene
        The view it was found in.
    hypothesis : ndarray, shape (k,)
        Indices into ``scene``'s features.
    color_distance : float
        Chi-squared distance of its colour histogram to the object's.
    rival : float or None
        The next moved hypothesis elsewhere's colour distance.
    still : int
        Hypotheses that stood where they stood before the push.
    off_path : int
        Moved hypotheses left out because they lie off the push's path (``find_moved``'s ``plausible``).
    """

    scene: Scene
    hypothesis: NDArray[np.intp]
    color_distance: float
    rival: float | None
    still: int
    off_path: int = 0
    sole: bool = False

    @property
    def where(self) -> NDArray[np.float64]:
        return np.median(self.scene.features.points_base[self.hypothesis], axis=0)

    def describe(self) -> str:
        rival = "" if self.rival is None else f", the next elsewhere {self.rival:.2f}"
        off = f", {self.off_path} moved off the push's path" if self.off_path else ""
        sole = ", the only hypothesis that moved" if self.sole else ""
        return f"colour distance {self.color_distance:.2f}{rival}; {self.still} hypotheses stood still{off}{sole}"


def _half_extent(points_xy: NDArray[np.float64]) -> float:
    """The largest horizontal distance of points (n, 2) from their median, m: another view of the same object lies within it."""
    return float(np.max(np.linalg.norm(points_xy - np.median(points_xy, axis=0), axis=1))) if len(points_xy) else 0.0


def find_moved(color: NDArray[np.float64] | None, views: list[tuple[Scene, list[NDArray[np.intp]]]],
               before: NDArray[np.float64], own: NDArray[np.float64], explore: ExploreParams,
               bag_of_features: BagOfFeaturesParams, plausible: Callable[[NDArray[np.float64]], bool] | None = None,
               sole: bool = False) -> MovedFind | str:
    """The object by colour among the hypotheses of ``views`` that stand where nothing stood before the push, or why not.

    ``before`` (m, 3): the points seen before the push; those within ``same_hypothesis_m`` of the
    object's own features ``own`` (k, 3) are its old place, no neighbour's. A hypothesis
    ``static_frac`` of whose points lie within ``static_point_m`` of the others stood still. Of the
    rest, the one nearest the object's colour ``color`` is it when within
    ``reidentify_moved_max_color_distance`` and nearer by ``reidentify_color_margin`` than every other
    moved hypothesis elsewhere (beyond ``same_hypothesis_m`` plus its half extent). ``plausible(points_xy)``
    ((k, 2) -> bool), when given, leaves out the moved hypotheses where the object cannot be (off the
    push's path: :func:`behaviours.explore_target.on_push_path`), rivals included. ``sole`` (the push's own
    verification, the object's old place empty): when exactly one hypothesis of the views moved, and it lies on the
    push's path, it is the object whatever its colour - the push moved something, and a face never seen before can
    differ in colour from the faces the object's colour was taken from; nothing else moved to tell it from.
    """
    if color is None:
        return "no colour of the object known"
    e = explore
    if len(before) and len(own):
        before = before[~stood_before(before, own, e.same_hypothesis_m)]
    moved = []  # (colour distance, scene, hypothesis)
    still = off_path = 0
    for scene, hypotheses in views:
        if scene.image is None:
            continue
        points = scene.features.points_base
        for h in hypotheses:
            if float(np.mean(stood_before(points[h], before, e.static_point_m))) >= e.static_frac:
                still += 1
                continue
            if plausible is not None and not plausible(points[h, :2]):
                off_path += 1
                continue
            distance = float(chi2_distance(color, region_color(scene.image, scene.features.uv[h], bag_of_features)))
            moved.append((distance, scene, h))
    if not moved:
        off = f" or moved off the push's path ({off_path})" if off_path else ""
        return f"every one of the {still + off_path} hypotheses seen stood where it stood before the push{off}"
    moved.sort(key=lambda m: m[0])
    distance, scene, h = moved[0]
    where = np.median(scene.features.points_base[h], axis=0)
    reach = e.same_hypothesis_m + _half_extent(scene.features.points_base[h, :2])  # farther: another object, not another view

    def elsewhere(m) -> bool:
        return float(np.linalg.norm(np.median(m[1].features.points_base[m[2]], axis=0)[:2] - where[:2])) > reach

    rival = min((m[0] for m in moved[1:] if elsewhere(m)), default=None)
    alone = sole and plausible is not None and len(moved) == 1 and not off_path
    found = MovedFind(scene, h, distance, rival, still, off_path, alone)
    if alone:
        return found
    if distance > e.reidentify_moved_max_color_distance or (rival is not None and rival - distance < e.reidentify_color_margin):
        return (f"none of the {len(moved)} moved hypotheses has the object's colour (the nearest at {_xy(where)}: "
                f"{found.describe()})")
    return found


class ReidentifyMoved(_Exploring):
    """The object found by colour where something moved, when no view of the search re-identified it by descriptors.

    A large push can show the object from a side never seen, or so obliquely that no descriptor
    matches; its colour stays. :func:`find_moved` over the hypotheses the search's views saw
    (``/explore/searched``) against the scene before the push (``/explore/pushed_from``); the model
    is re-seeded where it is found (its descriptors kept in ``/explore/retained``). FAILURE when it
    is not found.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams, bag_of_features: BagOfFeaturesParams) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation, self.rigid_motion = explore, accumulation, rigid_motion
        self.bag_of_features = bag_of_features
        self.bb = _client(self, read=(COLOR, PUSHED_FROM),
                          write=(MODEL, BEFORE, TARGET, POSITION, RECOVERIES, RETAINED, SEARCHED))

    def update(self) -> Status:
        searched = list(_get(self.bb, SEARCHED, []))
        self.bb.set(SEARCHED, [])  # the next search starts afresh
        model: ObjectModel = self.bb.get(MODEL)
        pushed_from: Scene | None = _get(self.bb, PUSHED_FROM)
        before = np.zeros((0, 3)) if pushed_from is None else pushed_from.features.points_base
        found = find_moved(_get(self.bb, COLOR), searched, before, np.array([f.position for f in model.features]).reshape(-1, 3),
                           self.explore, self.bag_of_features)
        if isinstance(found, str):
            self.feedback_message = found
            self.recorder.log_text("explore/search", found)
            return Status.FAILURE
        _, kept = reseed_model(self.bb, found.scene, found.hypothesis, self.accumulation, self.rigid_motion, session=self.session)
        self.note(self.bb, "explore/search", f"search: object re-identified by colour at {_xy(found.where)} where something moved "
                  f"({found.describe()}): re-seeded there ({len(found.hypothesis)} features, {kept} descriptor stacks kept)")
        self.feedback_message = f"re-identified by colour ({found.describe()})"
        return Status.SUCCESS


class ObjectGone(_Exploring):
    """FAILURE: the search did not find the object: off the table (it was last at, or pushed past, the edge) or out of every view."""

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams) -> None:
        super().__init__(name, session)
        self.table, self.explore = table, explore
        self.bb = _client(self, read=(MODEL, PREDICTED_END))

    def update(self) -> Status:
        last = object_position(self.bb.get(MODEL))
        end = _get(self.bb, PREDICTED_END)
        views = len(self.explore.search_gaze_frac)
        margin = self.explore.table_margin_m
        if not on_table(last[:2], self.table, margin) or (end is not None and not on_table(end, self.table, margin)):
            where = "" if end is None else f", the last push was to leave it at {_xy(end)}"
            return self.fail("explore/search", f"object lost off the table: last seen at {_xy(last)}{where}, at or past the "
                             f"table's edge; not seen in any of {views} views of the table")
        return self.fail("explore/search", f"object lost: not seen in any of {views} views of the table, nor re-identified "
                         f"among their hypotheses (last seen at {_xy(last)})")


def verify_push(model: ObjectModel, before: Scene, after: Scene, rng: np.random.Generator, accumulation: AccumulationParams,
                sift_size_px: float, prior: RigidMotion | None = None, members: NDArray[np.intp] | None = None,
                plausible: Callable[[RigidMotion], bool] | None = None) -> PushOutcome:
    """:meth:`ObjectModel.update` across a push, the after frame also described at other keypoint angles (a push turns the object);
    ``prior`` and ``members``: the motion and the after points of the object found by its regions; ``plausible``: whether a
    motion can be the push's (:func:`push_plausible`)."""
    rotated = []
    if after.image is not None:
        rotated = describe_rotated(to_gray(after.image), after.features.uv, after.features.descriptors,
                                   accumulation.rotation_search_deg, sift_size_px)
    return model.update(before.features, after.features, rng, rotated, prior, members, plausible)


def push_plausible(model: ObjectModel, start_xy: NDArray[np.float64], end_xy: NDArray[np.float64] | None,
                   explore: ExploreParams) -> Callable[[RigidMotion], bool] | None:
    """Whether a motion of ``model`` (as it stands before the push) can be a push's from ``start_xy`` (2,) (the centre the skill
    was queried with) towards about ``end_xy`` (2,): the motion moves the features' centre, and the object's centre with
    it, forward along the push and near its path (:func:`behaviours.explore_target.motion_on_path`). None (any motion)
    with ``forward_pushes`` off or without a predicted end."""
    if not explore.forward_pushes or end_xy is None:
        return None
    members = model.confirmed or model.features
    if not members:
        return None
    centre = np.array([f.position for f in members]).mean(axis=0)
    start, end = np.asarray(start_xy, dtype=float)[:2], np.asarray(end_xy, dtype=float)[:2]

    def plausible(motion: RigidMotion) -> bool:
        moved = start + (motion.apply(centre)[0] - centre)[:2]
        return motion_on_path(start, moved, end, explore.push_path_radius_m, explore.push_back_m)

    return plausible


def region_motion(model: ObjectModel, color: NDArray[np.float64] | None, after: Scene, hypotheses: list[NDArray[np.intp]],
                  regions: RegionParams, bag_of_features: BagOfFeaturesParams
                  ) -> tuple[RigidMotion, RegionMatch, NDArray[np.intp]] | None:
    """Issue 18: the push's motion from regions, which checks the descriptors' (uniform edges' descriptors look alike): the
    object re-identified in ``after`` by colour, place and size (that hypothesis is returned too), its points aligned from
    the centroids (:func:`refine_motion`), and of that the slide of its centroid (:func:`centroid_slide`)."""
    found = find_by_region(model, color, after, hypotheses, True, regions, bag_of_features)
    if isinstance(found, str):
        return None
    old = np.array([f.position for f in model.features]).reshape(-1, 3)
    new = after.features.points_base[hypotheses[found.index]]
    aligned = refine_motion(old, new, centroid_motion(old, new, regions.reidentify), regions.reidentify)
    return centroid_slide(old, aligned), found, hypotheses[found.index]


def fill_moved(record: PushRecord, model: ObjectModel, outcome: PushOutcome) -> None:
    """The feature counts and the object's motion of a push that moved it, into its record."""
    record.confirmed = len(model.confirmed)
    record.candidates = len(model.of_state(FeatureState.CANDIDATE))
    record.excluded = len(model.of_state(FeatureState.EXCLUDED))
    centre_after = np.array([f.position for f in (model.confirmed or model.features)]).mean(axis=0)  # where the object is now
    centre_before = outcome.motion.rotation.T @ (centre_after - outcome.motion.translation)
    record.motion_m = float(np.linalg.norm(centre_after - centre_before))  # the object's displacement
    record.rotation_deg = float(np.degrees(outcome.motion.angle_rad))
    record.tilt_deg = tilt_deg(outcome.motion.rotation)
    record.match_angle_deg, record.guided = outcome.angle_deg, outcome.guided


class ObjectInReach(_Exploring):
    """SUCCESS when an arm's push skill reaches the learned object; FAILURE (off the table, or out of reach) otherwise."""

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams) -> None:
        super().__init__(name, session)
        self.table, self.explore = table, explore
        self.bb = _client(self, read=(MODEL,))

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        position, centre = object_position(model), self.centre_xy(model)
        if off_table(position, self.table, self.explore.table_margin_m):
            self.feedback_message = f"object off the table (at {np.array2string(position, precision=3)})"
            return Status.FAILURE
        if not pushable(self.push_skill, centre, position[:2], self.nudged(centre)):
            self.feedback_message = f"object out of reach of both arms at {_xy(centre)}"
            return Status.FAILURE
        self.feedback_message = f"object at {_xy(centre)}, in reach"
        return Status.SUCCESS


class BringBackAvailable(_Exploring):
    """SUCCESS when the push skill has a recovery (pull or sweep) that brings the object back from where it is."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, read=(MODEL,))

    def update(self) -> Status:
        centre = self.centre_xy(self.bb.get(MODEL))
        side = None if self.push_skill is None else self.push_skill.bring_back_side(centre)
        if side is None:
            self.feedback_message = f"no recovery skill brings an object at {_xy(centre)} back"
            return Status.FAILURE
        self.feedback_message = f"the {side.value} arm can bring it back"
        return Status.SUCCESS


class BringBack(_Exploring):
    """Bring the object back into reach with the recovery skill's arm: started in ``initialise()``, polled until done."""

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams) -> None:
        super().__init__(name, session)
        self.table, self.explore = table, explore
        self.bb = _client(self, read=(MODEL,), write=(ARM, ARM_REASON, POSITION, HEIGHT, RECOVERIES, PREDICTED_END))
        self._side: ArmSide | None = None

    def initialise(self) -> None:
        model: ObjectModel = self.bb.get(MODEL)
        centre = self.centre_xy(model)
        height = object_height(model, self.table.centre_base[2], self.explore.height_percentile)
        self._side = None if self.push_skill is None else self.push_skill.bring_back_side(centre)
        if self._side is None:
            return
        reason = f"object out of reach at {_xy(centre)}: the {self._side.value} arm brings it back"
        end = getattr(self.push_skill, "bring_back_end", None)  # where the object may be looked for if it is not followed
        for key, value in ((ARM, self._side), (ARM_REASON, reason), (POSITION, np.array([*centre, object_position(model)[2]])),
                           (HEIGHT, height), (PREDICTED_END, None if end is None else np.asarray(end(centre, height), dtype=float))):
            self.bb.set(key, value)
        self.note(self.bb, "explore/reach", reason)
        self.push_skill.start_bring_back(self._side, centre, height_m=height)

    def update(self) -> Status:
        if self._side is None:
            self.feedback_message = "no recovery skill brings the object back from here"
            return Status.FAILURE
        if self.push_skill.done():
            self.feedback_message = f"brought back with the {self._side.value} arm"
            return Status.SUCCESS
        self.feedback_message = "bringing the object back"
        return Status.RUNNING


class VerifyBringBack(_Exploring):
    """Verify the bring-back by the object's rigid motion (features accumulate as after a push; it is no learning push).

    FAILURE when the object was not seen to move. A bring-back carries the object far (from out of
    reach to near the target point) and may turn it, so that no feature matches afterwards: when its
    old place is then empty and :func:`find_moved` finds it on the bring-back's path (from where it
    stood to the skill's predicted end, ``push_path_radius_m``; the sole hypothesis that moved, or the
    one of its colour), ``/explore/moved_to`` names it and :class:`FoundWhereThePushTookIt` re-seeds
    the model there (bench explore, default seed, world 10: a sweep took a box from (0.69, 0.25) m
    to (0.55, 0.05) m, turned it 70 deg, and the same sweep was tried again where it no longer stood).
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams,
                 sift_size_px: float, bag_of_features: BagOfFeaturesParams) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation, self.sift_size_px = explore, accumulation, sift_size_px
        self.bag_of_features = bag_of_features
        self.bb = _client(self, read=(AFTER, ARM, ARM_REASON, POSITION, HEIGHT, PREDICTED_END, COLOR, PUSHED_FROM),
                          write=(MODEL, BEFORE, HISTORY, TARGET, POSITION, MOVED_TO))
        self.rng = np.random.default_rng(explore.seed + 2)

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        after: Scene = self.bb.get(AFTER)
        before: Scene = self.bb.get(BEFORE)
        own = np.array([f.position for f in model.features]).reshape(-1, 3)  # before the update changes the model
        outcome = verify_push(model, before, after, self.rng, self.accumulation, self.sift_size_px)
        position = self.bb.get(POSITION)
        record = PushRecord(self.bb.get(ARM).value, self.bb.get(ARM_REASON), outcome.moved, (float(position[0]), float(position[1])),
                            kind="bring back", height_m=_get(self.bb, HEIGHT))
        self.bb.set(HISTORY, list(_get(self.bb, HISTORY, [])) + [record])
        self.bb.set(MOVED_TO, None)
        if not outcome.moved:
            self.feedback_message = "the bring-back moved nothing that was seen" + self._follow(after, before, own, position)
            return Status.FAILURE
        model.pushes -= 1  # a bring-back verifies features, but it is not one of the pushes the object is learned by
        fill_moved(record, model, outcome)
        self.bb.set(BEFORE, after)
        self.bb.set(TARGET, model_sighting(model))
        self.bb.set(POSITION, object_position(model))
        log_model(self.recorder, model)
        self.feedback_message = f"brought back {100 * record.motion_m:.1f} cm"
        return Status.SUCCESS

    def _follow(self, after: Scene, before: Scene, own: NDArray[np.float64], position: NDArray[np.float64]) -> str:
        """Look for the object where the bring-back took it (``/explore/moved_to``); the log's reason, "" when found."""
        if not self.explore.follow_bring_back:
            return ""
        occupied = float(np.mean(stood_before(own, after.features.points_base, self.explore.static_point_m))) if len(own) else 1.0
        if occupied >= self.explore.static_frac:
            return f" ({100 * occupied:.0f} % of its old place still occupied)"
        last_seen: Scene = _get(self.bb, PUSHED_FROM) or before
        end = _get(self.bb, PREDICTED_END)
        sized = [h for h in self.perception.hypotheses(after) if len(h) >= self.explore.min_features]
        moved = find_moved(_get(self.bb, COLOR), [(after, sized)], last_seen.features.points_base, own, self.explore,
                           self.bag_of_features,
                           lambda xy: on_push_path(xy, position[:2], end, self.explore.push_path_radius_m,
                                                   self.explore.follow_back_m),
                           sole=True)
        if isinstance(moved, MovedFind):
            self.bb.set(MOVED_TO, moved)
            return f", but the object left its place: found by colour at {_xy(moved.where)}"
        return f"; its old place empty, but not followed: {moved}"


class OutOfReach(_Exploring):
    """FAILURE: the object is out of reach of both arms and no bring-back brought it back."""

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams) -> None:
        super().__init__(name, session)
        self.table, self.explore = table, explore
        self.bb = _client(self, read=(MODEL, HISTORY))

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        position, centre = object_position(model), self.centre_xy(model)
        if off_table(position, self.table, self.explore.table_margin_m):
            return self.fail("explore/reach", f"object off the table (at {np.array2string(position, precision=3)})")
        history = _get(self.bb, HISTORY, [])
        tries = 0
        for record in reversed(history):  # the bring-backs since the last push
            if record.kind != "bring back":
                break
            tries += 1
        why = f"; {tries} bring-backs did not bring it back" if tries else "; no recovery skill brings it back"
        return self.fail("explore/reach", f"object out of reach of both arms at ({centre[0]:.3f}, {centre[1]:.3f}) m{why}")


@dataclass(frozen=True)
class _Situation:
    """What the arm choice looks at: the object's centre (2,), height, position (3,) and the seed's arm for it."""

    centre: NDArray[np.float64]
    height_m: float
    position: NDArray[np.float64]
    seed_side: ArmSide
    seed_reason: str


class _ArmChoice(_Exploring):
    """A node of the arm choice: each arm's reach and where its push would leave the object (``predicted_end``)."""

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams, push: PushParams) -> None:
        super().__init__(name, session)
        self.table, self.explore, self.push = table, explore, push
        self.bb = _client(self, read=(MODEL, HISTORY), write=(ARM, ARM_REASON, PREDICTED_END, POSITION, HEIGHT, RECOVERIES))

    def situation(self) -> _Situation:
        model: ObjectModel = self.bb.get(MODEL)
        position = object_position(model)
        pushes = [r for r in _get(self.bb, HISTORY, []) if r.kind == "push"]
        last = ArmSide(pushes[-1].arm) if pushes else None
        side, reason = choose_arm(position[:2], self.push, last)
        return _Situation(self.centre_xy(model), object_height(model, self.table.centre_base[2], self.explore.height_percentile),
                          position, side, reason)

    def leaves_pushable(self, side: ArmSide, s: _Situation) -> tuple[bool, NDArray[np.float64] | None]:
        """Whether ``side`` reaches the object and its push leaves it where an arm can push it next; the predicted end."""
        if self.push_skill is None:
            return True, None
        if not reaches(self.push_skill, side, s.centre, s.position[:2], self.nudged(s.centre)):
            return False, None
        end = self.predicted_end(side, s)
        return pushable(self.push_skill, end, end - (s.centre - s.position[:2])), end  # judged there as here: centre or face

    def predicted_end(self, side: ArmSide, s: _Situation) -> NDArray[np.float64]:
        """Where (2,) ``side``'s push leaves the object: the skill's prediction moved by the run's measured ends
        (:func:`skills.motion.push_planning.end_offset`), m."""
        predicted = np.asarray(self.push_skill.predicted_end(side, s.centre), dtype=float)
        return corrected_end(s.centre, predicted, self.end_offset())

    def end_offset(self) -> NDArray[np.float64]:
        """The (along, across) correction (2,), m, of the next push's predicted end from this run's verified pushes."""
        measured = [MeasuredPush(r.object_xy, r.predicted_end, r.measured_end) for r in _get(self.bb, HISTORY, [])
                    if r.kind == "push" and r.moved and r.predicted_end is not None and r.measured_end is not None]
        return end_offset(measured, self.explore.end_correction_prior_pushes, self.explore.end_correction_max_m)

    def commit(self, side: ArmSide, reason: str, s: _Situation, end: NDArray[np.float64] | None, recovery: bool) -> Status:
        self.bb.set(ARM, side)
        self.bb.set(ARM_REASON, reason)
        self.bb.set(PREDICTED_END, end)
        self.bb.set(HEIGHT, s.height_m)
        self.bb.set(POSITION, np.array([s.centre[0], s.centre[1], s.position[2]]))  # the skill is queried with the centre
        if recovery:
            self.note(self.bb, "explore/arm", reason)
        else:
            self.recorder.log_text("explore/arm", reason)
        self.feedback_message = reason
        return Status.SUCCESS


class FreeJam(_ArmChoice):
    """After a push that moved nothing of an object pushed again (:func:`behaviours.explore_target.jammed_arm`) that earlier
    pushes moved (a hypothesis never moved may be no object, or missed), the other arm, which pushes it the other way: what
    blocks it lies in the first push's direction (``ExploreParams.jam_other_arm``).

    The other arm counts as reaching it when it reaches the centre nudged ``jam_reach_extra_m`` farther towards the target
    point (its query held at its range's edge; the push line must still meet the object), and its push must leave the
    object pushable. FAILURE otherwise: the seed's rule chooses.
    """

    def update(self) -> Status:
        history = _get(self.bb, HISTORY, [])
        blocked = jammed_arm([r.kind for r in history], [r.moved for r in history],
                             [r.hypothesis_changed or bool(r.tipped) for r in history], [r.arm for r in history])
        model: ObjectModel = self.bb.get(MODEL)
        if not self.explore.jam_other_arm or blocked is None or self.push_skill is None or model.pushes == 0:
            self.feedback_message = "no jammed push to free"  # a hypothesis never moved may be no object: not a jam
            return Status.FAILURE
        s = self.situation()
        other = ArmSide.LEFT if blocked == ArmSide.RIGHT.value else ArmSide.RIGHT
        farther = nudged_centre(s.centre, self.push.model_copy(
            update={"centre_tolerance_m": self.push.centre_tolerance_m + self.explore.jam_reach_extra_m}))
        if not reaches(self.push_skill, other, s.centre, s.position[:2], self.nudged(s.centre), farther):
            self.feedback_message = f"push {len(history)} moved nothing; the {other.value} arm cannot reach the object at {_xy(s.centre)}"
            return Status.FAILURE
        end = self.predicted_end(other, s)
        if not pushable(self.push_skill, end, end - (s.centre - s.position[:2])):
            self.feedback_message = f"push {len(history)} moved nothing; the {other.value} arm's push would leave it at {_xy(end)}"
            return Status.FAILURE
        return self.commit(other, f"push {len(history)} by the {blocked} arm moved nothing: the {other.value} arm pushes it the "
                           f"other way ({s.seed_reason})", s, end, recovery=True)


class ArmBySide(_ArmChoice):
    """The seed's rule (:func:`choose_arm`), when that arm reaches the object and its push leaves it pushable."""

    def update(self) -> Status:
        s = self.situation()
        ok, end = self.leaves_pushable(s.seed_side, s)
        if ok:
            return self.commit(s.seed_side, s.seed_reason, s, end, recovery=False)
        side = s.seed_side.value
        self.feedback_message = (f"{side} arm cannot reach the object at {_xy(s.centre)}" if end is None else
                                 f"{side} arm's push would leave the object at {_xy(end)}, out of reach of both arms")
        return Status.FAILURE


class OtherArm(_ArmChoice):
    """The other arm, when it reaches the object and its push leaves it pushable (a recovery)."""

    def update(self) -> Status:
        s = self.situation()
        other = ArmSide.LEFT if s.seed_side is ArmSide.RIGHT else ArmSide.RIGHT
        ok, end = self.leaves_pushable(other, s)
        if not ok:
            self.feedback_message = f"the {other.value} arm does not keep the object in reach either"
            return Status.FAILURE
        seed_ok = reaches(self.push_skill, s.seed_side, s.centre, s.position[:2], self.nudged(s.centre))
        why = (f"{s.seed_side.value} arm's push would leave the object at "
               f"{_xy(self.predicted_end(s.seed_side, s))}, out of reach of both arms" if seed_ok else
               f"{s.seed_side.value} arm cannot reach the object")
        return self.commit(other, f"{why}: {other.value} arm instead ({s.seed_reason})", s, end, recovery=True)


class AnyArmInReach(_ArmChoice):
    """An arm that reaches the object though its push leaves it out of reach: a bring-back follows. The seed's arm first,
    unless only the other arm's push leaves it where a recovery skill can bring it back (else that bring-back never comes)."""

    def update(self) -> Status:
        s = self.situation()
        other = ArmSide.LEFT if s.seed_side is ArmSide.RIGHT else ArmSide.RIGHT
        ends = {side: self.predicted_end(side, s) for side in (s.seed_side, other)
                if reaches(self.push_skill, side, s.centre, s.position[:2], self.nudged(s.centre))}
        if not ends:
            self.feedback_message = f"object out of reach of both arms at {_xy(s.centre)}"
            return Status.FAILURE
        recoverable = [side for side, end in ends.items() if self.push_skill.bring_back_side(end) is not None]
        side = recoverable[0] if recoverable else next(iter(ends))
        why = "; a recovery skill brings it back from there" if recoverable else ""
        return self.commit(side, f"no arm's push keeps the object in reach: {side.value} arm, to leave it at {_xy(ends[side])}"
                           f"{why} ({s.seed_reason})", s, ends[side], recovery=True)


class Push(_Exploring):
    """Push with the chosen arm's skill, told the object's height: started in ``initialise()``, polled until the push and the return are done."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, read=(ARM, POSITION, HEIGHT))

    def initialise(self) -> None:
        if self.push_skill is not None:
            self.push_skill.start(self.bb.get(ARM), self.bb.get(POSITION)[:2], height_m=_get(self.bb, HEIGHT))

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
    """Verify the push by the object's rigid motion and accumulate features (:meth:`ObjectModel.update`); see tip-overs.

    Moved: the history gains a record and the object's features become the gaze target; a motion
    that turns the object's vertical by more than ``tip_over_tilt_deg`` is a tip-over
    (``/explore/tipped``). Not moved: when a hypothesis that looks like the object lies near its
    old place with its top much lower (or its longest extent turned horizontal), and did not stand
    there before the push (``static_point_m``, ``static_frac``: a low neighbour is no fallen object),
    the push tipped it over; else (a missed push or a hypothesis that is no object) the next hypothesis becomes the
    object, from the scene's remaining ones or from a new search; FAILURE after ``max_misses``
    misses in a row, or when its old place is empty and :func:`find_moved` found it elsewhere in the
    after scene (``/explore/moved_to``: :class:`FoundWhereThePushTookIt` follows it there).

    With the region features on (issue 18, an object without texture) the object is also
    re-identified in the after scene by colour, place and size, and the slide of its aligned points
    (:func:`region_motion`) checks the descriptors' motion (``ObjectModel.update``'s ``prior``): the
    descriptors of uniform edges look alike and agree on wrong motions. A push verified so keeps the
    model's confirmed features (those near that hypothesis' points where the motion puts them are seen
    again) and adds the hypothesis' other points as candidates; only when fewer confirmed features
    than a motion needs (``RigidMotionParams.min_inliers``) are seen again (the motion put them where
    the object is not) is the model re-seeded at that hypothesis (its pushes and descriptors kept).
    """

    def __init__(self, name: str, session: ExploreSession, table: TableRegion, explore: ExploreParams,
                 accumulation: AccumulationParams, rigid_motion: RigidMotionParams, bag_of_features: BagOfFeaturesParams,
                 sift_size_px: float) -> None:
        super().__init__(name, session)
        self.table, self.explore, self.accumulation, self.rigid_motion = table, explore, accumulation, rigid_motion
        self.bag_of_features, self.sift_size_px = bag_of_features, sift_size_px
        self.bb = _client(self, read=(AFTER, ARM, ARM_REASON, HEIGHT, PREDICTED_END),
                          write=(MODEL, BEFORE, HISTORY, HYPOTHESES, TARGET, POSITION, MISSES, RECOVERIES, TRIED, TIPPED, COLOR,
                                 PUSHED_FROM, MOVED_TO, RETAINED))
        self.rng = np.random.default_rng(explore.seed + 1)

    def update(self) -> Status:
        model: ObjectModel = self.bb.get(MODEL)
        before: Scene = self.bb.get(BEFORE)
        after: Scene = self.bb.get(AFTER)
        if before.model_seen:  # where everything stood when the object was last seen: tells the moved from the still
            self.bb.set(PUSHED_FROM, before)
        height = _get(self.bb, HEIGHT)
        stacks = descriptor_stacks(model, _get(self.bb, RETAINED, []))  # before the update changes the model
        points_before = np.array([f.position for f in (model.confirmed or model.features)])
        z_before = {f.id: float(f.position[2]) for f in model.features}
        position = self.bb.get(POSITION)  # where it was before the push (a model re-seeded by region moves it)
        found, by_region = None, None
        if self.session.regions.enabled:  # an object without texture: its motion from its regions checks the descriptors'
            found = self.perception.hypotheses(after)
            by_region = region_motion(model, _get(self.bb, COLOR), after, [h for h in found if len(h) >= self.explore.min_features],
                                      self.session.regions, self.bag_of_features)
        outcome = verify_push(model, before, after, self.rng, self.accumulation, self.sift_size_px,
                              *((None, None) if by_region is None else (by_region[0], by_region[2])),
                              plausible=push_plausible(model, position[:2], _get(self.bb, PREDICTED_END), self.explore))
        if outcome.implausible:
            self.recorder.log_text("explore/verify", f"{outcome.implausible} motions that no push makes (behind where the object "
                                   "stood, or off the push's path) passed over")
        if by_region is not None and outcome.motion is by_region[0]:
            seen = sum(f.visible for f in model.confirmed)
            how = f"{seen} confirmed features seen again, {outcome.candidates_added} candidates from its {len(by_region[2])} points"
            if seen < self.rigid_motion.min_inliers:  # too few seen where the motion puts them to bear it out: re-seeded
                model, kept = reseed_model(self.bb, after, by_region[2], self.accumulation, self.rigid_motion, session=self.session)
                how = f"{seen} confirmed features seen again: re-seeded there ({len(by_region[2])} features, {kept} descriptor stacks kept)"
            self.recorder.log_text("explore/verify", f"push verified by region ({by_region[1].describe()}): {how}")
        history = list(_get(self.bb, HISTORY, []))
        predicted = _get(self.bb, PREDICTED_END)
        record = PushRecord(self.bb.get(ARM).value, self.bb.get(ARM_REASON), outcome.moved,
                            (float(position[0]), float(position[1])), height_m=height,
                            predicted_end=None if predicted is None else (float(predicted[0]), float(predicted[1])))
        self.bb.set(TIPPED, None)
        self.bb.set(MOVED_TO, None)
        if outcome.moved:
            self.bb.set(MISSES, 0)
            fill_moved(record, model, outcome)
            record.measured_end = tuple(float(v) for v in self.centre_xy(model))  # as the next push's query is taken
            history.append(record)
            self.bb.set(HISTORY, history)
            self.bb.set(BEFORE, after)
            self.bb.set(TARGET, model_sighting(model))
            self.bb.set(POSITION, object_position(model))
            visible = [f for f in model.confirmed if f.visible]
            if after.image is not None and visible:
                self.bb.set(COLOR, region_color(after.image, np.array([f.uv for f in visible]), self.bag_of_features))
            self._log(model, before, outcome)
            self.feedback_message = (f"moved {100 * record.motion_m:.1f} cm, {record.rotation_deg:.0f} deg: "
                                     f"{record.confirmed} confirmed, {outcome.candidates_added} new candidates")
            record.tipped = self._turned(len(history), record.tilt_deg, model, z_before)
            if record.tipped:
                self.bb.set(TIPPED, TipOver("turned", record.tipped))
                self.feedback_message += f"; {record.tipped}: tipped over"
            return Status.SUCCESS
        found = self.perception.hypotheses(after) if found is None else found  # once: the tip-over check and the next hypothesis share them
        sized = [h for h in found if len(h) >= self.explore.min_features]  # a fallen object may lie outside the focus
        fallen = self._fallen(stacks, points_before, height, after, sized)
        if fallen is not None:
            record.tipped = fallen.detail
            history.append(record)
            self.bb.set(HISTORY, history)
            self.bb.set(TIPPED, fallen)
            self.feedback_message = f"no motion verified: {fallen.detail}: tipped over"
            return Status.SUCCESS
        misses = int(_get(self.bb, MISSES, 0)) + 1
        self.bb.set(MISSES, misses)
        history.append(record)
        self.bb.set(HISTORY, history)
        if misses >= self.explore.max_misses:
            self.feedback_message = f"no hypothesis moved in {misses} pushes in a row"
            return Status.FAILURE
        own = np.array([f.position for f in model.features]).reshape(-1, 3)
        occupied = float(np.mean(stood_before(own, after.features.points_base, self.explore.static_point_m))) if len(own) else 1.0
        why = f"; {100 * occupied:.0f} % of its old place still occupied"  # the log says why no motion was taken
        if occupied < self.explore.static_frac:  # its old place empty: the push took it out of its features' sight
            last_seen: Scene = _get(self.bb, PUSHED_FROM, before)
            end = _get(self.bb, PREDICTED_END)  # only where the push can have taken it (explore_target.on_push_path)
            moved = find_moved(_get(self.bb, COLOR), [(after, sized)], last_seen.features.points_base, own, self.explore,
                               self.bag_of_features, lambda xy: on_push_path(xy, position[:2], end, self.explore.push_path_radius_m,
                                                                             self.explore.follow_back_m),
                               sole=True)
            if isinstance(moved, MovedFind):
                self.bb.set(MOVED_TO, moved)
                self.feedback_message = f"no motion verified, but the object left its place: found by colour at {_xy(moved.where)}"
                return Status.FAILURE
            why = f"; its old place empty, but not followed: {moved}"
        # the hypotheses of the scene now, but the ones already tried (their centres), the model's own, those out of reach
        tried = list(_get(self.bb, TRIED, []))
        tried.append(object_position(model))
        self.bb.set(TRIED, tried)
        radius = self.explore.same_hypothesis_m
        points = after.features.points_base

        def handled(h: NDArray[np.intp]) -> bool:
            centre = self.hypothesis_centre(after, h)
            return can_handle(self.push_skill, centre, np.median(points[h, :2], axis=0), self.nudged(centre))

        hypotheses = _untried(points, [h for h in hypotheses_to_push(points, found, self.explore)
                                       if not _same_object(points[h], model, radius) and handled(h)],
                              tried, radius)
        direct = [pushable(self.push_skill, c, np.median(points[h, :2], axis=0), self.nudged(c))
                  for h, c in ((h, self.hypothesis_centre(after, h)) for h in hypotheses)]
        hypotheses = direct_first(hypotheses, direct, self.explore.focus_xy_m is not None)  # a bring-back only if none is in reach
        if model.pushes > 0 and len(model.confirmed) >= self.explore.min_features:
            hypotheses = []  # a learned object that missed once is pushed again, not replaced
        if hypotheses:
            start_model(self.bb, after, hypotheses, self.accumulation, self.rigid_motion, self.bag_of_features, session=self.session)
            record.hypothesis_changed = True
            self.feedback_message = f"no motion: pushing the next hypothesis ({len(hypotheses[0])} features)"
            self.note(self.bb, "explore/verify", f"push {len(history)} moved nothing: next hypothesis ({len(hypotheses[0])} features){why}")
        else:
            self.bb.set(BEFORE, replace(after, model_seen=False))  # the model stays where it was last seen (pushed_from)
            self.feedback_message = "no motion: pushing again"
            self.note(self.bb, "explore/verify", f"push {len(history)} moved nothing: pushing again{why}")
        return Status.SUCCESS

    def _turned(self, push: int, tilt: float, model: ObjectModel, z_before: dict[int, float]) -> str:
        """How a verified push tipped the object over ("" if it did not).

        Either the motion turned it more than ``tip_over_tilt_deg`` about a horizontal axis, or the
        top of the features it verified came down as a fallen object's does (``tip_over_height_ratio``,
        ``tip_over_min_drop_m``; their heights before and after: the same features, so a subset
        verified is no drop) - a motion estimated from a few features can understate the turn.
        """
        if tilt > self.explore.tip_over_tilt_deg:
            return f"push {push} turned the object {tilt:.0f} deg about a horizontal axis"
        same = [f for f in model.confirmed if f.id in z_before]
        if not same:
            return ""
        table_z, e = self.table.centre_base[2], self.explore
        before = feature_height(np.array([[0.0, 0.0, z_before[f.id]] for f in same]), table_z, e.height_percentile)
        after = feature_height(np.array([f.position for f in same]), table_z, e.height_percentile)
        if before - after >= e.tip_over_min_drop_m and after <= e.tip_over_height_ratio * before:
            return (f"push {push} tipped the object over: the top of its verified features came down from {100 * before:.1f} "
                    f"to {100 * after:.1f} cm (turned {tilt:.0f} deg about a horizontal axis)")
        return ""

    def _fallen(self, stacks: list[NDArray[np.float32]], points_before: NDArray[np.float64], height_before: float | None,
                after: Scene, hypotheses: list[NDArray[np.intp]]) -> TipOver | None:
        """The object fallen near its old place, if a hypothesis of ``after`` shows it so (see the class docstring)."""
        if height_before is None or not len(points_before) or not hypotheses:
            return None
        e = self.explore
        table_z = self.table.centre_base[2]
        start = np.median(points_before, axis=0)[:2]
        end = _get(self.bb, PREDICTED_END)
        horizontal_before, vertical_before = extents(points_before, e.height_percentile)
        upright = vertical_before > horizontal_before
        near = [h for h in hypotheses  # a fallen object lies within its height of its path, from where it stood to the push's end
                if _to_segment(np.median(after.features.points_base[h], axis=0)[:2], start, start if end is None else end)
                <= height_before + e.same_hypothesis_m]
        last_seen: Scene | None = _get(self.bb, PUSHED_FROM)
        if last_seen is not None:  # a neighbour that stood there before the push did not fall (the object's old place aside)
            still = last_seen.features.points_base
            still = still[~stood_before(still, points_before, e.same_hypothesis_m)]
            near = [h for h in near if float(np.mean(stood_before(after.features.points_base[h], still, e.static_point_m)))
                    < e.static_frac]
        if not near:
            return None
        found = identify(stacks, _get(self.bb, COLOR), after, near, e, self.accumulation, self.bag_of_features, self.sift_size_px)
        for h, identification in sorted(zip(near, found), key=lambda p: -p[1].matches):
            points = after.features.points_base[h]
            height = feature_height(points, table_z, e.height_percentile)
            horizontal, vertical = extents(points, e.height_percentile)
            lower = height <= e.tip_over_height_ratio * height_before
            turned = upright and horizontal > vertical
            if height_before - height >= e.tip_over_min_drop_m and (lower or turned) and looks_like(identification, e):
                where = np.median(points, axis=0)
                return TipOver("fell", f"the object fell: its top came down from {100 * height_before:.1f} to {100 * height:.1f} cm, "
                               f"it lies at {_xy(where)} ({identification.describe()})", h)
        return None

    def _log(self, model: ObjectModel, before: Scene, outcome: PushOutcome) -> None:
        log_model(self.recorder, model)
        arrows = getattr(self.recorder, "log_arrows", None)
        if arrows is not None and outcome.motion is not None:
            origins = np.array([f.position for f in model.confirmed]) if model.confirmed else np.zeros((0, 3))
            start = outcome.motion.rotation.T @ (origins - outcome.motion.translation).T if len(origins) else np.zeros((3, 0))
            arrows("motion", start.T, origins - start.T)
        self.recorder.log_scalar("explore/confirmed", float(len(model.confirmed)))
        self.recorder.log_scalar("explore/candidates", float(len(model.of_state(FeatureState.CANDIDATE))))


class FoundWhereThePushTookIt(_Exploring):
    """A push that took the object out of its features' sight: the model re-seeded where it was found by colour.

    :class:`VerifyAndAccumulate` fails when no motion verified while the object's old place is
    empty and :func:`find_moved` found it in the after scene (``/explore/moved_to``): a large push
    showed it from a side never seen. The model is re-seeded there (its descriptors kept), the push
    counted a miss (it verified nothing), and the next push learns from there. Without
    ``/explore/moved_to`` the verification's failure stands (FAILURE with its message).
    """

    def __init__(self, name: str, session: ExploreSession, accumulation: AccumulationParams, rigid_motion: RigidMotionParams,
                 verify: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name, session)
        self.accumulation, self.rigid_motion, self.verify = accumulation, rigid_motion, verify
        self.bb = _client(self, read=(MOVED_TO, HISTORY), write=(MODEL, BEFORE, TARGET, POSITION, RECOVERIES, RETAINED, MOVED_TO))

    def update(self) -> Status:
        moved: MovedFind | None = _get(self.bb, MOVED_TO)
        if moved is None:
            self.feedback_message = self.verify.feedback_message
            return Status.FAILURE
        self.bb.set(MOVED_TO, None)
        _, kept = reseed_model(self.bb, moved.scene, moved.hypothesis, self.accumulation, self.rigid_motion, moved=True, session=self.session)
        history = _get(self.bb, HISTORY, [])
        what = history[-1].kind if history else "push"  # a push, or a bring-back
        self.note(self.bb, "explore/verify", f"{what} {len(history)} took the object out of its features' sight: found by colour at "
                  f"{_xy(moved.where)} where something moved ({moved.describe()}): re-seeded there ({len(moved.hypothesis)} "
                  f"features, {kept} descriptor stacks kept)")
        self.feedback_message = f"re-seeded where the {what} took it ({moved.describe()})"
        return Status.SUCCESS


def _to_segment(point: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Distance from ``point`` to the segment from ``a`` to ``b`` (all (2,)), m."""
    d = np.asarray(b, dtype=float) - a
    t = 0.0 if float(d @ d) == 0 else float(np.clip((point - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(point - (a + t * d)))


def _same_object(points: NDArray[np.float64], model: ObjectModel, radius_m: float) -> bool:
    """Whether a hypothesis' centre lies within ``radius_m`` of one of the model's features."""
    centre = np.median(points, axis=0)
    positions = np.array([f.position for f in model.features]).reshape(-1, 3)
    return bool(len(positions)) and float(np.min(np.linalg.norm(positions - centre, axis=1))) < radius_m


class ObjectUpright(_Exploring):
    """SUCCESS when the last push did not tip the object over."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, read=(TIPPED,))

    def update(self) -> Status:
        tipped: TipOver | None = _get(self.bb, TIPPED)
        self.feedback_message = "upright" if tipped is None else f"tipped over: {tipped.detail}"
        return Status.SUCCESS if tipped is None else Status.FAILURE


class LearnAsItLies(_Exploring):
    """After a tip-over learning goes on with the object as it lies (``tip_over_action`` "learn_as_it_lies").

    Turned (the model followed the verified motion): nothing to change. Fell: the model is re-seeded
    from the hypothesis where it lies, the old model's descriptors and count of pushes kept.
    """

    def __init__(self, name: str, session: ExploreSession, explore: ExploreParams, accumulation: AccumulationParams,
                 rigid_motion: RigidMotionParams) -> None:
        super().__init__(name, session)
        self.explore, self.accumulation, self.rigid_motion = explore, accumulation, rigid_motion
        self.bb = _client(self, read=(TIPPED, AFTER), write=(MODEL, BEFORE, TARGET, POSITION, RETAINED, RECOVERIES))

    def update(self) -> Status:
        tipped: TipOver = self.bb.get(TIPPED)
        if self.explore.tip_over_action != "learn_as_it_lies":
            self.feedback_message = f"tip_over_action is {self.explore.tip_over_action!r}"
            return Status.FAILURE
        if tipped.kind == "fell":
            model, kept = reseed_model(self.bb, self.bb.get(AFTER), tipped.hypothesis, self.accumulation, self.rigid_motion, session=self.session)
            log_model(self.recorder, model)
            how = f"re-seeded where it lies ({len(model.features)} features), {kept} descriptor stacks kept"
        else:
            how = "its features followed the motion"
        self.note(self.bb, "explore/tip", f"tipped over ({tipped.detail}): learning goes on as it lies, {how}")
        self.feedback_message = f"learning it as it lies: {how}"
        return Status.SUCCESS


class TippedOver(_Exploring):
    """FAILURE: the push tipped the object over, saying how."""

    def __init__(self, name: str, session: ExploreSession) -> None:
        super().__init__(name, session)
        self.bb = _client(self, read=(TIPPED,))

    def update(self) -> Status:
        return self.fail("explore/tip", f"tipped over: {self.bb.get(TIPPED).detail}")


class SnapshotHistograms(_Exploring):
    """After a push that moved the object: the accumulated, visible and colour histograms into the history."""

    def __init__(self, name: str, session: ExploreSession, bag_of_features: BagOfFeaturesParams) -> None:
        super().__init__(name, session)
        self.bag_of_features = bag_of_features
        self.bb = _client(self, read=(MODEL, AFTER, HISTORY, RETAINED), write=(HISTORY,))

    def update(self) -> Status:
        history = list(_get(self.bb, HISTORY, []))
        if not history or not history[-1].moved:
            self.feedback_message = "nothing moved: no snapshot"
            return Status.SUCCESS
        snapshot = take_snapshot(self.bb.get(MODEL), self.bb.get(AFTER), self.session.vocabulary, self.bag_of_features,
                                 _get(self.bb, RETAINED, []), self.session.regions)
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
    session.outline_centre = p.explore.outline_centre
    session.footprint = p.footprint if p.explore.outline_footprint else None
    session.footprint_min_share = p.explore.outline_footprint_min_share
    sift = p.stereo.sift_size_px
    sequence = py_trees.composites.Sequence
    selector = py_trees.composites.Selector

    def targeting(kind, label):
        return kind(label, session, p.accumulation, p.rigid_motion, p.bag_of_features, p.explore)

    at_focus = HypothesesAtFocus("Hypotheses at the focus", session, p.explore)
    find = sequence("Find hypotheses", memory=True, children=[
        selector("Detect", memory=True, children=[
            FindHypotheses("Detect hypotheses", session, p.explore, p.look),
            at_focus,
            sequence("Uncover the focus", memory=True, children=[
                PushOccluderAside("Push aside what hides the focus", session, p.explore, at_focus),
                GazeAtPoint("Look at table centre after uncovering", table.centre_base, p.gaze),
                selector("Detect after uncovering", memory=True, children=[
                    FindHypotheses("Detect hypotheses after uncovering", session, p.explore, p.look, keep_recoveries=True),
                    HypothesesAtFocus("Hypotheses at the focus after uncovering", session, p.explore),
                ]),
            ]),
        ]),
        selector("Choose target", memory=True, children=[
            targeting(TakeLargest, "Largest hypothesis in reach"),
            targeting(SkipUnreachable, "Skip out-of-reach hypotheses"),
            targeting(NoneInReach, "No hypothesis in reach"),
        ]),
    ])
    # issue 18: region points come and go; the gazes at an object just re-identified in a fresh capture hold its place
    by_place = p.explore.gaze_by_place and p.segmentation.regions.enabled
    searches = [
        sequence(f"Search at {where}", memory=True, children=[
            GazeAtPoint(f"Look at {where} for it", point, p.gaze),
            ReidentifyObject(f"Re-identify object from {where}", session, where, p.explore, p.accumulation, p.rigid_motion,
                             p.bag_of_features, sift),
        ])
        for where, point in search_points(table, p.explore)
    ]
    keep_in_view = selector("Keep object in view", memory=True, children=[
        GazeAt("Gaze at object", p.gaze, table, p.segmentation, p.stereo, p.explore.anchored_gaze),
        sequence("Re-gaze", memory=True, children=[
            GazeAtPoint("Look at table centre again", table.centre_base, p.gaze),
            Relocate("Relocate object", session, p.explore, p.accumulation, p.rigid_motion, p.bag_of_features),
            GazeAt("Gaze at object again", p.gaze, table, p.segmentation, p.stereo, p.explore.anchored_gaze, by_place),
        ]),
        sequence("Search the table", memory=True, children=[
            selector("Look for it", memory=True, children=[
                *searches,
                ReidentifyMoved("Find it by colour where something moved", session, p.explore, p.accumulation, p.rigid_motion,
                                p.bag_of_features),
                ObjectGone("Object gone", session, table, p.explore),
            ]),
            GazeAt("Gaze at object found", p.gaze, table, p.segmentation, p.stereo, p.explore.anchored_gaze, by_place),
        ]),
    ])
    verify_back = VerifyBringBack("Verify bring-back motion", session, p.explore, p.accumulation, sift, p.bag_of_features)
    keep_in_reach = selector("Keep object in reach", memory=True, children=[
        ObjectInReach("Object in reach", session, table, p.explore),
        sequence("Bring back", memory=True, children=[
            BringBackAvailable("Recovery skill for it", session),
            py_trees.decorators.Retry("Bring back until in reach", sequence("Bring back once", memory=True, children=[
                BringBack("Bring object back", session, table, p.explore),
                Capture("Capture after bring-back", session),
                selector("Verify bring-back", memory=True, children=[
                    verify_back,
                    FoundWhereThePushTookIt("Found where the bring-back took it", session, p.accumulation, p.rigid_motion,
                                            verify_back),
                ]),
                ObjectInReach("Back in reach", session, table, p.explore),
            ]), p.explore.bring_back_attempts),
        ]),
        OutOfReach("Out of reach", session, table, p.explore),
    ])
    choose_arm_ = selector("Choose arm", memory=True, children=[
        FreeJam("Other arm frees a jam", session, table, p.explore, p.push),
        ArmBySide("Arm on the object's side", session, table, p.explore, p.push),
        OtherArm("Other arm keeps it in reach", session, table, p.explore, p.push),
        AnyArmInReach("Arm in reach", session, table, p.explore, p.push),
    ])
    stay_upright = selector("Stay upright", memory=True, children=[
        ObjectUpright("Object upright", session),
        LearnAsItLies("Learn it as it lies", session, p.explore, p.accumulation, p.rigid_motion),
        TippedOver("Tipped over", session),
    ])
    verify = VerifyAndAccumulate("Verify and accumulate", session, table, p.explore, p.accumulation, p.rigid_motion,
                                 p.bag_of_features, sift)
    one_push = sequence("One push", memory=True, children=[
        keep_in_view,
        keep_in_reach,
        choose_arm_,
        Push("Push", session),
        Capture("Capture", session),
        selector("Verify push", memory=True, children=[
            verify,
            FoundWhereThePushTookIt("Found where the push took it", session, p.accumulation, p.rigid_motion, verify),
        ]),
        stay_upright,
        SnapshotHistograms("Snapshot histograms", session, p.bag_of_features),
    ])
    root = sequence(name, memory=True, children=[
        GazeAtPoint("Look at table centre", table.centre_base, p.gaze),
        find,
        UntilPushes("Push until learned", one_push, p.explore.pushes),
    ])
    root.session = session  # the recognition nodes join it; tests read it
    return root
