"""Reaching and grasping under perturbation (Forte et al. §3.3 on the KUKA LWR; the moving object of §3.2).

Tree (``create_reach_tree``)::

    Reach                                 Sequence (memory)
    ├── Find object                       Selector: the look subtree (find, fixate, locate), else locate
    │                                     from the coaching view without fixating
    ├── Look from the coaching view       the head back to where it looked while coaching (same stereo bias)
    ├── Load grasp library                the left and right MPG models from the experience store
    ├── Grasp (retry once)                RetryGrasp: a failed hold is retried, a safety stop never
    │   └── Attempt                       Sequence (memory)
    │       ├── Prepare                   open the gripper; back home first on a retry
    │       ├── Relocate on a retry       a retry finds the object afresh near its last estimate (FAILURE if it fell)
    │       ├── Reach with torque monitor Parallel: succeeds with Reach, fails with any child
    │       │   ├── Torque monitor        external torque and stiffness mode; FAILURE on the hard limit
    │       │   ├── Track object          stereo every frame -> /reach/object_position; re-queries the goal;
    │       │   │                         FAILURE if the estimate sank fall_drop_m (the object fell over)
    │       │   └── Reach                 ReachController in the control loop; SUCCESS at the goal
    │       ├── Close gripper
    │       ├── Lift
    │       └── Check hold                wrist load (the object's weight) and hand height
    ├── Return home
    └── Check hold at home                the wrist still carries the object (not dropped on the way)

The long motion runs in the control loop (:class:`skills.control.reach_controller.ReachController`):
the observer, the stiffness switch, the DMP and the computed torque at 1 kHz, and while compliant an
MPG regeneration from the current state every ``regen_period_s``. Behaviours start it in
``initialise()`` and poll it in ``update()``. The object is tracked by
:class:`skills.vision.tracking.DisplacementTracker`; the grasp library is read from the experience
store in ``setup()``, never while ticking. Behaviours share state through the blackboard only.

Blackboard keys (absolute, defined in :mod:`behaviours.keys`): ``/reach/library`` (side ->
:class:`GraspPrimitive`), ``/reach/home`` (joint positions), ``/reach/controller`` (the running
controller), ``/reach/object_position`` (tracked estimate, base frame), ``/reach/goal_requeries``
(how often the tracker asked the reach to re-query its goal), ``/reach/wrist_tare`` and
``/reach/lift_start_m`` (what the hold check compares with), ``/reach/record``
(:class:`ReachRecord`: what the figures read).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Access, ParallelPolicy, Status
from scipy.spatial import cKDTree

from behaviours.gaze import DetectObjects, EstimatePosition, GazeAtPoint, SelectNearest, create_look_subtree
from behaviours.keys import OBJECT_POSITION as POSITION
from behaviours.keys import OBJECT_TARGET as TARGET
from behaviours.keys import PERCEPTION_SIGHTINGS as SIGHTINGS
from behaviours.keys import REACH_CONTROLLER as CONTROLLER
from behaviours.keys import REACH_HOME as HOME
from behaviours.keys import REACH_LIBRARY as LIBRARY
from behaviours.keys import REACH_LIFT_START as LIFT_START
from behaviours.keys import REACH_OBJECT as OBJECT
from behaviours.keys import REACH_RECORD as RECORD
from behaviours.keys import REACH_REQUERIES as REQUERIES
from behaviours.keys import REACH_TARE as WRIST_TARE
from behaviours.params import TaskParams
from behaviours.perception import Observation, nearest_sighting, observe, reacquire
from behaviours.ports import ArmSide, Recorder, Robot, require_ports
from behaviours.reach_params import ReachParams
from behaviours.signals import OBJECT_POSITION_QUERY, SIGNALS, SignalParams, SignalSources, measure
from skills.control.computed_torque import ControlParams
from skills.control.gaze import GazeParams
from skills.control.observer import ObserverParams
from skills.control.reach_controller import MinimumJerkReference, ReachController, Via, choose_side
from skills.control.stiffness import StiffnessMode, StiffnessParams
from skills.motion.generalize import MPG, load_npz
from skills.motion.point_ik import PointIKParams, solve_point
from skills.vision.segmentation import SegmentationParams, Sighting, TableRegion
from skills.vision.stereo import StereoMatchParams
from skills.vision.feature_tracking import FeatureDisplacementTracker
from skills.vision.tracking import DisplacementTracker

SIDES = ("left", "right")


def query_names(model: MPG) -> tuple[str, ...]:
    """The named signals ``model`` is indexed by: the ones chosen when it was coached, else the seed's hand choice (the object's position)."""
    return model.query_names if model.query_names is not None else OBJECT_POSITION_QUERY


@dataclass
class GraspPrimitive:
    """One side's grasp library: the joint-space MPG, the hand-path MPG and the demonstrations' hand paths.

    Each model is queried with the named signals it was coached with (:func:`query_names`),
    measured by the one provider :func:`behaviours.signals.measure`: a model whose chosen query
    has another dimension needs no other code.
    """

    side: str
    model: MPG
    hand_model: MPG | None = None
    queries: NDArray[np.float64] | None = None  # the hand paths' object positions (3,), for drawing the nearby ones
    paths: list[NDArray[np.float64]] = field(default_factory=list)
    signals: SignalParams = field(default_factory=SignalParams)

    def query(self, sources: SignalSources) -> NDArray[np.float64]:
        """The joint-space model's query (m,) from what was measured."""
        return measure(query_names(self.model), sources, self.signals)

    def hand_query(self, sources: SignalSources) -> NDArray[np.float64]:
        """The hand-path model's query (m,) from what was measured."""
        return measure(query_names(self.hand_model), sources, self.signals)

    def grasp_point(self, sources: SignalSources) -> NDArray[np.float64]:
        """Where the palm goes to grasp the object (base frame, m), by the hand-path model.

        The coached grasp point is above the object's true centre, so this is the object's position
        with stereo's systematic error taken out (the model learned it); without a hand model, the object's estimate.
        """
        if self.hand_model is None:
            return np.asarray(sources.object_position, dtype=float)
        return self.hand_model.goal(self.hand_query(sources))

    def nearby_paths(self, position: NDArray[np.float64], k: int = 5) -> list[NDArray[np.float64]]:
        """The hand paths of the ``k`` demonstrations whose object was nearest ``position`` (3,)."""
        if self.queries is None or not self.paths:
            return []
        order = np.argsort(np.linalg.norm(self.queries[:, :3] - position, axis=1))[:k]
        return [self.paths[i] for i in order]


@dataclass
class ReachRecord:
    """What the reach did, for the summary figures (the controllers' logs of every attempt, the grasp)."""

    logs: list[Any] = field(default_factory=list)
    attempts: int = 0
    grasped: bool = False
    grasp_hand_position: NDArray[np.float64] | None = None
    failure: str | None = None
    hold_load_n: float | None = None
    hold_rise_m: float | None = None
    requeries: int = 0
    reach_starts_s: list[float] = field(default_factory=list)
    fell: bool = False  # the object fell over while the arm reached: the attempt is not retried
    # the current attempt's reach as it went, (hand (3,) m, joints (n,) rad) per tick; emptied when it reaches its goal
    reach_path: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = field(default_factory=list)
    max_drop_m: float = 0.0  # how far the tracked estimate sank below the attempt's first one, m (the fall check's margin)
    first_height_m: float | None = None  # the first attempt's first full-window estimate's height, m (a retry's relocation compares)


def load_library(store_dir: str | Path, skill: str, signals: SignalParams | None = None) -> dict[str, GraspPrimitive]:
    """Read ``<store>/<skill>_{left,right}/`` (written by ``xperience coach grasp``); FileNotFoundError naming what is missing.

    ValueError if a model is indexed by a signal the trees cannot measure.
    """
    library = {}
    for side in SIDES:
        folder = Path(store_dir) / f"{skill}_{side}"
        model_path = folder / "mpg.npz"
        if not model_path.exists():
            raise FileNotFoundError(f"no grasp library {model_path} (run: xperience coach grasp)")
        primitive = GraspPrimitive(side, MPG.load(model_path), signals=signals if signals is not None else SignalParams())
        if (folder / "hand_mpg.npz").exists():
            primitive.hand_model = MPG.load(folder / "hand_mpg.npz")
        for model in (primitive.model, primitive.hand_model):
            unknown = [n for n in query_names(model) if n not in SIGNALS] if model is not None else []
            if unknown:
                raise ValueError(f"{folder}: indexed by signals the trees cannot measure: {unknown}")
        if (folder / "hand_paths.npz").exists():
            _, arrays = load_npz(folder / "hand_paths.npz", "hand_paths")
            bounds = np.concatenate([[0], np.cumsum(arrays["lengths"])])
            primitive.queries = arrays["queries"]
            primitive.paths = [arrays["points"][a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        library[side] = primitive
    return library


class _ArmBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour on the reaching arm; ports arrive in ``setup()``."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name)
        self.reach = reach
        self.robot: Robot | None = None
        self.recorder: Recorder | None = None
        self.blackboard = self.attach_blackboard_client(name)

    def setup(self, **kwargs) -> None:
        self.robot, self.recorder = require_ports(self.name, kwargs, "robot", "recorder")

    @property
    def arm(self):
        return self.robot.arms[ArmSide(self.reach.arm)]

    def now(self) -> float:
        return self.robot.clock.now_s()


class LoadGraspLibrary(_ArmBehaviour):
    """The grasp library into ``/reach/library``, the arm's current posture into ``/reach/home``; FAILURE if not coached.

    The library is read from the experience store in ``setup()``; ticking only publishes it.
    """

    def __init__(self, name: str, reach: ReachParams, signals: SignalParams | None = None) -> None:
        super().__init__(name, reach)
        for key in (LIBRARY, HOME, RECORD):
            self.blackboard.register_key(key, access=Access.WRITE)
        self.signals = signals if signals is not None else SignalParams()
        self.library: dict[str, GraspPrimitive] | None = None
        self.error = ""

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        try:
            self.library, self.error = load_library(self.reach.store_dir, self.reach.skill, self.signals), ""
        except (FileNotFoundError, ValueError) as error:
            self.library, self.error = None, str(error)

    def update(self) -> Status:
        if self.library is None:
            self.feedback_message = self.error
            return Status.FAILURE
        library = self.library
        self.blackboard.set(LIBRARY, library)
        self.blackboard.set(HOME, self.arm.joint_state().position.copy())
        self.blackboard.set(RECORD, ReachRecord())
        self.feedback_message = ", ".join(f"{s}: {p.model.database.size} demonstrations, query {list(query_names(p.model))}"
                                          for s, p in library.items())
        return Status.SUCCESS


class Prepare(_ArmBehaviour):
    """Open the gripper; on a retry first back off and go home so the new reach starts where the library's did.

    The back-off (``release_s``) is the lift's motion (``lift_fraction`` of the joint-space way home,
    up and away) with the gripper opening, so fingers resting on the object leave it upwards instead
    of dragging it along the way home; then home over ``return_s``. After a reach that stopped short
    of its goal (timed out against the object) the back-off retraces the reach instead, to the
    posture it passed ``retreat_m`` before (:meth:`back_off`).
    """

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(HOME, access=Access.READ)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(RECORD, access=Access.WRITE)
        self._until = 0.0
        self._home_at: float | None = None

    def initialise(self) -> None:
        self.arm.set_gripper(self.reach.open_opening_m)
        record: ReachRecord = self.blackboard.get(RECORD)
        record.attempts += 1
        self._home_at = None
        if record.attempts > 1 and self.blackboard.exists(CONTROLLER):
            controller: ReachController = self.blackboard.get(CONTROLLER)
            q = self.arm.joint_state().position
            controller.switching_enabled = False
            controller.follow(MinimumJerkReference(q, self.back_off(q, record), self.reach.release_s))
            self._home_at = self.now() + self.reach.release_s
            self._until = self._home_at + self.reach.return_s + self.reach.return_settle_s
        else:
            self._until = self.now() + self.reach.prepare_s

    def back_off(self, q: NDArray[np.float64], record: ReachRecord) -> NDArray[np.float64]:
        """Where the retry's back-off goes from joints ``q`` (n,): back along a reach that stopped short, else the lift's way, rad."""
        if self.reach.retreat_m is None or not record.reach_path:
            return q + self.reach.lift_fraction * (self.blackboard.get(HOME) - q)
        hand = self.arm.hand2base()[:3, 3]
        for passed, joints in reversed(record.reach_path):
            if np.linalg.norm(passed - hand) >= self.reach.retreat_m:
                return joints.copy()
        return record.reach_path[0][1].copy()  # it stopped within retreat_m of its start: back to the start

    def update(self) -> Status:
        record: ReachRecord = self.blackboard.get(RECORD)
        self.feedback_message = f"attempt {record.attempts}"
        if self._home_at is not None and self.now() >= self._home_at:
            self._home_at = None
            self.blackboard.get(CONTROLLER).follow(MinimumJerkReference(self.arm.joint_state().position, self.blackboard.get(HOME),
                                                                        self.reach.return_s))
        return Status.SUCCESS if self.now() >= self._until else Status.RUNNING


class Reach(_ArmBehaviour):
    """Reach the grasp pose with the side's generalised primitive, regenerated under perturbation.

    ``initialise()`` picks the side from where the hand is relative to the object, queries its MPG
    with the named signals the primitive was coached with (measured from the object's estimate and
    sighting, the other sightings, the hand's start, the table and the clock: :class:`SignalSources`)
    and installs a :class:`ReachController` (with this behaviour's planner)
    on the arm. ``update()`` logs the executed path and succeeds when the controller is at its
    goal; FAILURE after ``reach_timeout_s``. A primitive past its predicted tau keeps running (the
    DMP's spring part): the goal follows the tracked object until it is reached.
    """

    def __init__(self, name: str, reach: ReachParams, control: ControlParams, stiffness: StiffnessParams,
                 observer: ObserverParams, table_height_m: float | None = None, signals: SignalParams | None = None) -> None:
        super().__init__(name, reach)
        self.control, self.stiffness, self.observer = control, stiffness, observer
        self.table_height_m = table_height_m
        self.signals = signals if signals is not None else SignalParams()
        for key, access in ((LIBRARY, Access.READ), (OBJECT, Access.WRITE), (POSITION, Access.READ), (CONTROLLER, Access.WRITE),
                            (RECORD, Access.WRITE), (REQUERIES, Access.READ), (TARGET, Access.READ), (SIGHTINGS, Access.READ)):
            self.blackboard.register_key(key, access=access)
        self._rng = np.random.default_rng(self.signals.draw_seed)
        self._hand_start: NDArray[np.float64] | None = None
        self._start_clock_s: float | None = None
        self._draw_value: float | None = None
        self.controller: ReachController | None = None
        self._requeries_seen = 0
        self._start_s = 0.0
        self._path: list[NDArray[np.float64]] = []
        self.generalized: NDArray[np.float64] | None = None
        self._drawn_regens = 0
        self._drawn_side: str | None = None
        self._object_y_cache: tuple[tuple[tuple[str, ...], bytes], float] | None = None
        self.point_ik = PointIKParams()

    def sources(self) -> SignalSources:
        """What the tree measured for this reach: the named signals' sources (the hand, clock and draw of the attempt's start)."""
        target = self.blackboard.get(TARGET) if self.blackboard.exists(TARGET) else None
        sightings = self.blackboard.get(SIGHTINGS) if self.blackboard.exists(SIGHTINGS) else []
        return SignalSources(
            object_position=np.asarray(self.blackboard.get(OBJECT), dtype=float),
            object_points=None if target is None else np.asarray(target.points_base, dtype=float),
            others=[np.asarray(s.position_base, dtype=float) for s in sightings], hand_start=self._hand_start,
            table_height_m=self.table_height_m, clock_s=self._start_clock_s, draw=self._draw_value)

    # the planner runs inside the control loop (every regen_period_s while compliant)
    def _object_y(self, library, sources: SignalSources, side: str) -> float:
        """The object's centre line y (base frame) for the side choice, cached per query.

        ``side_centre`` 'both': the mean of both primitives' grasp points for the estimate (the same for either running
        side); 'current': the grasp point of ``side``'s primitive.
        """
        sides = SIDES if self.reach.side_centre == "both" else (side,)
        queries = [library[s].hand_query(sources) if library[s].hand_model is not None else sources.object_position for s in sides]
        key = (sides, b"".join(np.asarray(q, dtype=float).tobytes() for q in queries))
        if self._object_y_cache is None or self._object_y_cache[0] != key:
            self._object_y_cache = (key, float(np.mean([library[s].grasp_point(sources)[1] for s in sides])))
        return self._object_y_cache[1]

    def plan(self, q: NDArray[np.float64]):
        library = self.blackboard.get(LIBRARY)
        sources = self.sources()
        hand = self.arm.hand2base()[:3, 3]
        current = self.controller.side if self.controller is not None else "right"
        # The hysteresis keeps the compliant spell's regenerations from flipping at the line; the one as the arm stiffens
        # commits (no other follows until the next push): a hand past the centre line switches.
        committing = self.controller is not None and self.controller.committing and not self.reach.side_commit_hysteresis
        margin = 0.0 if committing else self.reach.side_margin_m
        if self.controller is not None and self.controller.via_taken and self._over_grasp(library[current], sources, hand):
            side = current  # came down from a via point: a touch on the way down is no push to another side
        else:
            side = choose_side(float(hand[1]), self._object_y(library, sources, current), current, margin)
        answer = library[side].model.query(library[side].query(sources), y0=q)
        return answer.dmp, side

    def approach(self, q: NDArray[np.float64], dmp, side: str, start: NDArray[np.float64]) -> Via | None:
        """The via point for the arm at ``q`` (n,) as a push ends, with ``side``'s newest primitive ``dmp``; None if not needed.

        The hand at the primitive's goal posture is the grasp point; the via posture puts it ``via_clearance_m`` straight
        above (inverse kinematics from the goal posture, so the hand keeps the goal's orientation). None when the hand is
        within ``via_skip_radius_m`` of the grasp point on the table plane (already over it), when the arm cannot answer
        ``hand_pose_at`` or when the via point is out of reach. ``start`` (the reach's start joints) is not needed here.
        """
        fk = getattr(self.arm, "hand_pose_at", None)
        if fk is None:
            return None
        r = self.reach
        grasp = fk(dmp.goal)[:3, 3]
        hand = self.arm.hand2base()[:3, 3]
        if float(np.linalg.norm(hand[:2] - grasp[:2])) <= r.via_skip_radius_m:
            return None
        above = grasp + np.array([0.0, 0.0, r.via_clearance_m])
        limits = getattr(self.arm.dynamics, "joint_limits", None)
        margin = self.stiffness.limit_margin_rad  # clear of the soft limits the compliant arm keeps
        bounds = None if limits is None else (np.asarray(limits[0], float) + margin, np.asarray(limits[1], float) - margin)
        q_via, error = solve_point(fk, above, dmp.goal, self.point_ik, bounds)
        if error > r.via_skip_radius_m:
            return None
        duration = max(r.via_min_s, float(np.linalg.norm(above - hand)) / r.via_speed_m_s,
                       float(np.max(np.abs(q_via - q))) / r.via_joint_speed_rad_s)
        return Via(q_via, r.via_resume_taus * dmp.tau, duration)

    def _over_grasp(self, primitive: GraspPrimitive, sources: SignalSources, hand: NDArray[np.float64]) -> bool:
        """Whether the hand (3,) is within via_skip_radius_m of ``primitive``'s grasp point on the table plane."""
        grasp = primitive.grasp_point(sources)
        return float(np.linalg.norm(hand[:2] - grasp[:2])) <= self.reach.via_skip_radius_m

    def _follow_object(self) -> None:
        """The tracker asked for a re-query since the last poll (the object moved): re-query the running primitive."""
        asked = self.blackboard.get(REQUERIES) if self.blackboard.exists(REQUERIES) else 0
        if asked > self._requeries_seen:
            self._requeries_seen = asked
            self.requery()

    def requery(self) -> None:
        """The object moved: the current side's primitive for its new estimate (the goal follows through the runner's filter)."""
        if self.controller is None:
            return
        library = self.blackboard.get(LIBRARY)
        side = self.controller.side
        primitive = library[side]
        self.controller.set_primitive(primitive.model.query(primitive.query(self.sources()), y0=self.controller.position).dmp, side)

    def initialise(self) -> None:
        # A re-query the tracker asked for as this attempt began goes to the controller still installed (the last attempt's).
        self._follow_object()
        if not self.blackboard.exists(OBJECT):
            self.blackboard.set(OBJECT, np.asarray(self.blackboard.get(POSITION), dtype=float))
        library = self.blackboard.get(LIBRARY)
        hand = self.arm.hand2base()[:3, 3]
        # the attempt's own start: the hand, the clock and the draw stay as they were when the reach began
        self._hand_start, self._start_clock_s, self._draw_value = hand.copy(), self.now(), float(self._rng.uniform())
        sources = self.sources()
        object_y = self._object_y(library, sources, "right")
        side = choose_side(float(hand[1]), object_y, "right" if hand[1] < object_y else "left", 0.0)
        q = self.arm.joint_state().position
        self.controller = ReachController(self.arm.dynamics, library[side].model.query(library[side].query(sources), y0=q).dmp, side, self.plan,
                                          self.control, self.stiffness, self.observer, self.reach, time_s=self.robot.clock.now_s,
                                          approach=self.approach)
        self.arm.set_controller(self.controller)
        self.blackboard.set(CONTROLLER, self.controller)
        self.blackboard.get(RECORD).logs.append(self.controller.log)
        self.blackboard.get(RECORD).reach_starts_s.append(self.now())
        self.blackboard.get(RECORD).reach_path = []
        self._start_s = self.now()
        self._path = []
        self._drawn_regens = 0
        self._drawn_side = None
        self._draw(library, sources, hand, side)

    def _draw(self, library, sources: SignalSources, hand, side) -> None:
        primitive = library[side]
        nearby = primitive.nearby_paths(sources.object_position)
        if nearby:
            self.recorder.log_points("trajectories/demos", np.concatenate(nearby), ["demonstration"] * sum(len(p) for p in nearby))
        if primitive.hand_model is not None:
            dmp = primitive.hand_model.query(primitive.hand_query(sources), y0=hand).dmp
            _, path, _, _ = dmp.rollout(0.02)
            self.generalized = path
            self.recorder.log_points("trajectories/generalized", path, ["generalized"] * len(path))
        self._drawn_side = side

    def update(self) -> Status:
        self._follow_object()
        controller = self.controller
        hand = self.arm.hand2base()[:3, 3]
        self._path.append(hand.copy())
        record: ReachRecord = self.blackboard.get(RECORD)
        record.reach_path.append((hand.copy(), self.arm.joint_state().position.copy()))
        if len(self._path) % 3 == 1:
            self.recorder.log_points("trajectories/actual", np.array(self._path), ["actual"] * len(self._path))
        regens = len(controller.log.regen_times_s)
        if regens > self._drawn_regens or controller.side != self._drawn_side:  # at most one drawing per tick
            self._drawn_regens = regens
            self._draw(self.blackboard.get(LIBRARY), self.sources(), hand, controller.side)
        self.recorder.log_scalar("reach/side_left", 1.0 if controller.side == "left" else 0.0)
        self.recorder.log_scalar("reach/regenerations", float(regens))
        if controller.stopped:
            self.feedback_message = "safety stop"
            return Status.RUNNING  # the torque monitor reports it
        if (self.reach.via_touch_fails and controller.via_taken and controller.via is None
                and controller.mode is StiffnessMode.LOW
                and self._over_grasp(self.blackboard.get(LIBRARY)[controller.side], self.sources(), hand)):
            self.feedback_message = record.failure = "touched the object on the way down from the via point"
            return Status.FAILURE
        if controller.reached():
            record.grasp_hand_position = hand.copy()
            record.reach_path = []  # reached: a later retry backs off the lift's way
            self.feedback_message = f"reached with the {controller.side} primitive"
            return Status.SUCCESS
        if self.now() - self._start_s > self.reach.reach_timeout_s:
            self.feedback_message = f"goal not reached within {self.reach.reach_timeout_s} s"
            return Status.FAILURE
        self.feedback_message = f"{controller.side} primitive, {controller.mode.value} stiffness, {regens} regenerations"
        return Status.RUNNING


class TorqueMonitor(_ArmBehaviour):
    """The external-torque estimate and the stiffness mode of the running controller, every tick.

    RUNNING while the estimate stays below ``hard_torque_limit_nm``; once the controller has
    latched a safety stop (it holds the arm compliant) FAILURE with the torque in the message.
    """

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(RECORD, access=Access.WRITE)

    def update(self) -> Status:
        if not self.blackboard.exists(CONTROLLER):
            return Status.RUNNING
        controller: ReachController = self.blackboard.get(CONTROLLER)
        peak = float(np.max(np.abs(controller.external_torque)))
        self.recorder.log_scalar("reach/external_torque_Nm", peak)
        self.recorder.log_scalar("reach/stiffness_low", 1.0 if controller.mode is StiffnessMode.LOW else 0.0)
        if controller.stopped:
            reason = (f"hard torque limit: external torque {controller.log.safety_torque_nm:.1f} N m > "
                      f"{self.reach.hard_torque_limit_nm:.1f} N m; arm stopped compliant")
            self.blackboard.get(RECORD).failure = reason
            self.feedback_message = reason
            return Status.FAILURE
        self.feedback_message = f"{controller.mode.value} stiffness, |tau_ext| {peak:.2f} N m"
        return Status.RUNNING


class TrackObject(_ArmBehaviour):
    """Re-estimate the object from the stereo images every ``track_every_ticks`` ticks; ask for a re-query when it moved.

    Each sighting goes to a :class:`~skills.vision.tracking.DisplacementTracker` (installed in
    ``initialise()``): the first ``track_window`` sightings (the arm still near home, as while
    coaching) make its reference, and later ones give the object's displacement from it, robust to
    which of the box's few stereo points are matched. The estimate is the median of the last
    ``track_window`` positions; when the object is not seen, or too few of its points pair with the
    reference, the last estimate stands. An estimate farther than ``goal_requery_m`` from the last
    one queried counts up ``/reach/goal_requeries``, which the reach polls. It runs as long as the
    reach, past the predicted tau, and fails only when the estimate sank ``fall_drop_m`` below the
    attempt's first one: the object fell over (``ReachRecord.fell``; not retried).
    """

    def __init__(self, name: str, reach: ReachParams, gaze: GazeParams, table: TableRegion, segmentation: SegmentationParams,
                 stereo: StereoMatchParams) -> None:
        super().__init__(name, reach)
        if reach.track_hand_clearance_m is not None:  # the reach's own hand filter for its tracking
            segmentation = segmentation.model_copy(update={"hand_clearance_m": reach.track_hand_clearance_m})
        self.gaze, self.table, self.segmentation, self.stereo = gaze, table, segmentation, stereo
        for key, access in ((TARGET, Access.WRITE), (POSITION, Access.READ), (OBJECT, Access.WRITE), (REQUERIES, Access.WRITE),
                            (RECORD, Access.WRITE)):
            self.blackboard.register_key(key, access=access)
        self._ticks = 0
        self._history: list[NDArray[np.float64]] = []
        self._queried: NDArray[np.float64] | None = None
        self._first_z: float | None = None  # the attempt's first full-window estimate's height, m (what a fall is measured from)
        self.tracker: DisplacementTracker | FeatureDisplacementTracker | None = None

    def initialise(self) -> None:
        self._ticks = 0
        start = np.asarray(self.blackboard.get(OBJECT) if self.blackboard.exists(OBJECT) else self.blackboard.get(POSITION), float)
        self._history = []  # only estimates from this (the coaching) viewpoint
        r = self.reach
        self.tracker = (FeatureDisplacementTracker(r.track_window, r.track_search_m, r.track_min_pairs, self.stereo.ratio)
                        if r.track_features else DisplacementTracker(r.track_window, r.track_match_m, r.track_min_pairs))
        self._queried = start
        self._first_z = None
        self.blackboard.set(OBJECT, start)

    def update(self) -> Status:
        self._ticks += 1
        if self._ticks % self.reach.track_every_ticks:
            return Status.RUNNING
        observation = observe(self.robot, self.recorder, self.table, self.segmentation, self.stereo)
        if not self.blackboard.exists(TARGET):
            return Status.RUNNING
        # twice the gaze's radius: the arm passing through the images breaks the object's sightings up more than a still scene
        previous = self.blackboard.get(TARGET)
        target = reacquire(observation.sightings, previous, 2 * self.gaze.track_radius_m)
        if target is None and self.reach.track_loose_points:
            target = loose_sighting(observation, previous, 2 * self.gaze.track_radius_m, self.reach.track_min_pairs)
        if target is None:
            self.feedback_message = "object not seen: last estimate stands"
            return Status.RUNNING
        self.blackboard.set(TARGET, target)
        points = np.asarray(target.points_base, float)
        if isinstance(self.tracker, FeatureDisplacementTracker):
            # the sighting's points are rows of the frame's matches: their SIFT descriptors pair them by feature
            _, rows = cKDTree(observation.matches.points_base).query(points)
            position, pairs = self.tracker.update(points, observation.matches.descriptors[rows], target.position_base)
        else:
            position, pairs = self.tracker.update(points, target.position_base)
        if position is None:
            self.feedback_message = f"object seen, but only {pairs} of its points pair with the reference: last estimate stands"
            return Status.RUNNING
        self._history = (self._history + [position])[-self.reach.track_window:]
        estimate = np.median(np.array(self._history), axis=0)
        self.blackboard.set(OBJECT, estimate)
        if self._fell(float(estimate[2])):
            return Status.FAILURE
        self.recorder.log_points("object/target", target.points_base, ["object"] * len(target.points_base))
        moved = float(np.linalg.norm(estimate - self._queried))
        self.feedback_message = f"object at {np.array2string(estimate, precision=3)} ({pairs} points paired with the reference)"
        if moved > self.reach.goal_requery_m:
            self._queried = estimate
            asked = self.blackboard.get(REQUERIES) if self.blackboard.exists(REQUERIES) else 0
            self.blackboard.set(REQUERIES, asked + 1)
            self.feedback_message += f", moved {1e3 * moved:.0f} mm: goal re-queried"
        return Status.RUNNING


    @property
    def first_height_m(self) -> float | None:
        """The attempt's first full-window estimate's height (what a fall is measured from), m; None before it."""
        return self._first_z

    def _fell(self, z: float) -> bool:
        """Whether the estimate's height ``z`` (m) sank ``fall_drop_m`` below the attempt's first full-window one (the object fell over).

        The first height is taken once the tracker has its reference and the window is full (the
        median of ``track_window`` estimates), so a single frame's stereo noise neither sets it nor trips it.
        """
        if len(self._history) < self.reach.track_window or not self.tracker.has_reference:
            return False
        record: ReachRecord = self.blackboard.get(RECORD)
        if self._first_z is None:
            self._first_z = z
            if record.first_height_m is None:
                record.first_height_m = z
        drop = self._first_z - z
        record.max_drop_m = max(record.max_drop_m, drop)
        if self.reach.fall_drop_m is None or drop <= self.reach.fall_drop_m:
            return False
        record.fell = True
        self.feedback_message = record.failure = (f"object fell over: its estimate sank {1e3 * drop:.0f} mm "
                                                  f"(> {1e3 * self.reach.fall_drop_m:.0f} mm) while reaching")
        return True


def loose_sighting(observation: Observation, previous: Sighting, radius_m: float, min_points: int) -> Sighting | None:
    """The tracked object's own candidate points in a frame where they make no sighting; None if fewer than ``min_points``.

    The small box gives 3-9 stereo points a frame, which the segmentation's grouping often splits
    into groups below its ``min_points`` (no sighting at all, for frames on end while it slides);
    a known object needs no grouping: its points are the candidates within ``radius_m`` of one of
    the previous target's points. The sighting's ``centroid_base`` is its points' median (no gaze
    aims at it while reaching).

    Parameters
    ----------
    observation : Observation
        The frame's matches (``matches.points_base`` (n, 3), ``uv_left`` (n, 2)) and its candidate mask (n,).
    previous : Sighting
        The target as last seen (its ``points_base`` (m, 3)).
    radius_m : float
        Largest distance from a previous point, m.
    min_points : int
        Points the sighting needs.
    """
    index = np.flatnonzero(observation.candidates)
    if len(index) < min_points or len(previous.points_base) == 0:
        return None
    distance, _ = cKDTree(np.asarray(previous.points_base, float)).query(observation.matches.points_base[index],
                                                                          distance_upper_bound=radius_m)
    members = index[np.isfinite(distance)]
    if len(members) < min_points:
        return None
    points, uv = observation.matches.points_base[members], observation.matches.uv_left[members]
    position = np.median(points, axis=0)
    return Sighting(uv, points, position, uv.mean(axis=0), position)


class Relocate(_ArmBehaviour):
    """On a retry, find the object afresh before the new reach (``relocate_on_retry``); SUCCESS at once on a first attempt.

    A push may carry the object off, or knock it over, while the hand is in the images and the
    tracker loses it: the last estimate then stands where the object no longer is. With the arm back
    home the view is clear: the sighting nearest (on the table plane) the last estimate within
    ``relocate_radius_m`` (of at least ``min_points`` points if any is), the median of its positions over ``frames`` captures, becomes the estimate
    (``/reach/object_position``, ``/object/position``, ``/object/target``). FAILURE when the estimate
    lies ``fall_drop_m`` below the first attempt's first one (the object fell over: ``ReachRecord.fell``)
    or when no such sighting is seen for ``lost_ticks`` captures in a row.
    """

    def __init__(self, name: str, reach: ReachParams, frames: int, lost_ticks: int, min_points: int, table: TableRegion,
                 segmentation: SegmentationParams, stereo: StereoMatchParams) -> None:
        super().__init__(name, reach)
        self.frames, self.lost_ticks, self.min_points = frames, lost_ticks, min_points
        self.table, self.segmentation, self.stereo = table, segmentation, stereo
        for key, access in ((RECORD, Access.WRITE), (OBJECT, Access.WRITE), (POSITION, Access.WRITE), (TARGET, Access.WRITE)):
            self.blackboard.register_key(key, access=access)
        self._active = False
        self._reference: NDArray[np.float64] | None = None
        self._positions: list[NDArray[np.float64]] = []
        self._misses = 0

    def initialise(self) -> None:
        record: ReachRecord = self.blackboard.get(RECORD)
        self._active = self.reach.relocate_on_retry and record.attempts > 1
        last = OBJECT if self.blackboard.exists(OBJECT) else POSITION
        self._reference = np.asarray(self.blackboard.get(last), float) if self._active else None
        self._positions, self._misses = [], 0

    def update(self) -> Status:
        if not self._active:
            self.feedback_message = "first attempt (or relocate_on_retry off): the last estimate"
            return Status.SUCCESS
        record: ReachRecord = self.blackboard.get(RECORD)
        observation = observe(self.robot, self.recorder, self.table, self.segmentation, self.stereo)
        target = nearest_sighting(observation.sightings, self._reference, self.reach.relocate_radius_m, planar=True,
                                  min_points=self.min_points)  # a fragment only when nothing larger is near
        if target is None:
            self._misses += 1
            self.feedback_message = (f"object not seen within {1e3 * self.reach.relocate_radius_m:.0f} mm of its last estimate "
                                     f"({self._misses}/{self.lost_ticks})")
            if self._misses >= self.lost_ticks:
                record.failure = f"object not found again within {1e3 * self.reach.relocate_radius_m:.0f} mm of its last estimate"
                return Status.FAILURE
            return Status.RUNNING
        self._misses = 0
        self.blackboard.set(TARGET, target)
        self._positions.append(np.asarray(target.position_base, float))
        if len(self._positions) < self.frames:
            self.feedback_message = f"relocating: {len(self._positions)}/{self.frames} frames"
            return Status.RUNNING
        estimate = np.median(np.array(self._positions), axis=0)
        moved = float(np.linalg.norm(estimate[:2] - self._reference[:2]))
        if self.reach.fall_drop_m is not None and record.first_height_m is not None:
            drop = record.first_height_m - float(estimate[2])
            record.max_drop_m = max(record.max_drop_m, drop)
            if drop > self.reach.fall_drop_m:
                record.fell = True
                self.feedback_message = record.failure = (f"object fell over: found again {1e3 * drop:.0f} mm lower "
                                                          f"(> {1e3 * self.reach.fall_drop_m:.0f} mm), {1e3 * moved:.0f} mm away")
                return Status.FAILURE
        self.blackboard.set(OBJECT, estimate)
        self.blackboard.set(POSITION, estimate)
        self.feedback_message = f"found again at {np.array2string(estimate, precision=3)}, {1e3 * moved:.0f} mm from the last estimate"
        return Status.SUCCESS


class CloseGripper(_ArmBehaviour):
    """Tare the wrist, close the gripper at the end pose, wait ``close_s``; stiffness switching off from here on."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(WRIST_TARE, access=Access.WRITE)
        self._until = 0.0

    def initialise(self) -> None:
        self.blackboard.get(CONTROLLER).switching_enabled = False
        self.blackboard.set(WRIST_TARE, self.arm.hand2base()[:3, :3] @ self.arm.wrist_wrench()[:3])
        self.arm.set_gripper(self.reach.closed_opening_m)
        self._until = self.now() + self.reach.close_s

    def update(self) -> Status:
        return Status.SUCCESS if self.now() >= self._until else Status.RUNNING


class Lift(_ArmBehaviour):
    """Move ``lift_fraction`` of the joint-space way home over ``lift_s``, then settle ``settle_s``."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(HOME, access=Access.READ)
        self.blackboard.register_key(LIFT_START, access=Access.WRITE)
        self._until = 0.0

    def initialise(self) -> None:
        q = self.arm.joint_state().position
        goal = q + self.reach.lift_fraction * (self.blackboard.get(HOME) - q)
        self.blackboard.set(LIFT_START, float(self.arm.hand2base()[2, 3]))
        self.blackboard.get(CONTROLLER).follow(MinimumJerkReference(q, goal, self.reach.lift_s))
        self._until = self.now() + self.reach.lift_s + self.reach.settle_s

    def update(self) -> Status:
        return Status.SUCCESS if self.now() >= self._until else Status.RUNNING


class _WristLoad(_ArmBehaviour):
    """A behaviour reading the wrist's extra vertical load since the gripper closed (the object's weight when held)."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(RECORD, access=Access.WRITE)
        self.blackboard.register_key(WRIST_TARE, access=Access.READ)

    def load_n(self) -> float:
        """Vertical wrist force (base frame) minus its tare before closing, N."""
        force = self.arm.hand2base()[:3, :3] @ self.arm.wrist_wrench()[:3]
        tare = self.blackboard.get(WRIST_TARE) if self.blackboard.exists(WRIST_TARE) else np.zeros(3)
        # The wrist reads what the arm exerts on the hand: holding more weight means more upward force.
        return float(force[2] - tare[2])


class CheckHold(_WristLoad):
    """Held when the hand rose ``min_lift_m`` and the wrist carries ``min_load_n`` more downward force than before closing."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(LIFT_START, access=Access.READ)

    def update(self) -> Status:
        record: ReachRecord = self.blackboard.get(RECORD)
        load = self.load_n()
        rise = float(self.arm.hand2base()[2, 3]) - (self.blackboard.get(LIFT_START) if self.blackboard.exists(LIFT_START) else 0.0)
        record.hold_load_n, record.hold_rise_m = load, rise
        self.recorder.log_scalar("reach/hold_load_N", load)
        if rise < self.reach.min_lift_m:
            self.feedback_message = record.failure = f"not lifted: hand rose {1e3 * rise:.0f} mm < {1e3 * self.reach.min_lift_m:.0f} mm"
            return Status.FAILURE
        if abs(load) < self.reach.min_load_n:
            self.feedback_message = record.failure = (f"object not held: wrist load {load:.2f} N below {self.reach.min_load_n:.2f} N "
                                                      f"(hand rose {1e3 * rise:.0f} mm)")
            return Status.FAILURE
        record.grasped = True
        record.failure = None
        self.feedback_message = f"held: load {load:.2f} N, rose {1e3 * rise:.0f} mm"
        return Status.SUCCESS


class RetryGrasp(py_trees.decorators.Decorator):
    """Run the attempt; a failed grasp is retried ``retries`` times, a safety stop (hard torque limit) or a fallen object never.

    FAILURE after the last attempt, its message naming the reason of the last failure.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, reach: ReachParams) -> None:
        super().__init__(name=name, child=child)
        self.reach = reach
        self.failures = 0
        self.blackboard = self.attach_blackboard_client(name)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(RECORD, access=Access.READ)

    def initialise(self) -> None:
        self.failures = 0

    def _reason(self) -> str:
        tip = self.decorated.tip()
        record = self.blackboard.get(RECORD) if self.blackboard.exists(RECORD) else None
        if record is not None and record.failure:
            return record.failure
        return tip.feedback_message if tip is not None else "unknown"

    def update(self) -> Status:
        status = self.decorated.status
        if status is not Status.FAILURE:
            self.feedback_message = self.decorated.feedback_message
            return status
        reason = self._reason()
        record = self.blackboard.get(RECORD) if self.blackboard.exists(RECORD) else None
        stopped = self.blackboard.exists(CONTROLLER) and self.blackboard.get(CONTROLLER).stopped
        self.failures += 1
        if stopped or (record is not None and record.fell):  # a safety stop, or an object the library cannot grasp
            self.feedback_message = reason
            return Status.FAILURE
        if self.failures > self.reach.retries:
            self.feedback_message = f"grasp failed {self.failures} times: {reason}"
            return Status.FAILURE
        self.feedback_message = f"attempt {self.failures} failed ({reason}); retrying"
        self.decorated.stop(Status.INVALID)
        return Status.RUNNING


class ReturnHome(_ArmBehaviour):
    """Back to the home posture over ``return_s`` with the object in hand."""

    def __init__(self, name: str, reach: ReachParams) -> None:
        super().__init__(name, reach)
        self.blackboard.register_key(CONTROLLER, access=Access.READ)
        self.blackboard.register_key(HOME, access=Access.READ)
        self._until = 0.0

    def initialise(self) -> None:
        home = self.blackboard.get(HOME)
        self.blackboard.get(CONTROLLER).follow(MinimumJerkReference(self.arm.joint_state().position, home, self.reach.return_s))
        self._until = self.now() + self.reach.return_s + self.reach.return_settle_s

    def update(self) -> Status:
        return Status.SUCCESS if self.now() >= self._until else Status.RUNNING


class CheckStillHeld(_WristLoad):
    """Back home: SUCCESS while the wrist still carries the object's weight (``min_load_n``); FAILURE if it was dropped on the way.

    The hold check after the lift proves a grasp at that moment only: an object that slips out
    while the arm carries it home must not leave the task reporting success.
    """

    def update(self) -> Status:
        record: ReachRecord = self.blackboard.get(RECORD)
        load = self.load_n()
        if abs(load) < self.reach.min_load_n:
            record.grasped = False
            self.feedback_message = record.failure = (f"object dropped on the way home: wrist load {load:.2f} N below "
                                                      f"{self.reach.min_load_n:.2f} N")
            return Status.FAILURE
        self.feedback_message = f"still held at home: load {load:.2f} N"
        return Status.SUCCESS


def create_reach_tree(params: TaskParams, table: TableRegion, look: bool = True) -> py_trees.behaviour.Behaviour:
    """Task ``reach``: look at the object, reach it with the side's primitive under a torque monitor, grasp, lift, check, return."""
    r = params.reach
    reach = Reach("Reach", r, params.control, params.stiffness, params.observer, table.centre_base[2], params.signals)
    monitor = TorqueMonitor("Torque monitor", r)
    track = TrackObject("Track object", r, params.gaze, table, params.segmentation, params.stereo)
    moving = py_trees.composites.Parallel("Reach with torque monitor", policy=ParallelPolicy.SuccessOnSelected([reach]),
                                          children=[monitor, track, reach])
    close = CloseGripper("Close gripper", r)
    lift = Lift("Lift", r)
    attempt = py_trees.composites.Sequence("Attempt", memory=True, children=[
        Prepare("Prepare", r), Relocate("Relocate on a retry", r, params.look.estimate_frames, params.gaze.lost_ticks,
                                        params.look.min_target_points, table,
                                        params.segmentation, params.stereo),
        moving, close, lift, CheckHold("Check hold", r)])
    children: list[py_trees.behaviour.Behaviour] = []
    gc = params.grasp_coach
    view = (gc.centre_m[0], gc.centre_m[1], table.centre_base[2] + gc.view_height_m)
    if look:
        p = params
        # A small object gives few stereo points and the fixating gaze may lose it: then locate it from the coaching view.
        fallback = py_trees.composites.Sequence("Locate from the coaching view", memory=True, children=[
            GazeAtPoint("Look at the grasp workspace", view, p.gaze),
            DetectObjects("Detect objects again", table, p.segmentation, p.stereo, p.look.detect_attempts),
            SelectNearest("Choose nearest to the workspace", view, p.look.min_target_points),
            EstimatePosition("Estimate position from the view", p.look.estimate_frames, p.gaze, table, p.segmentation, p.stereo),
        ])
        children.append(py_trees.composites.Selector("Find object", memory=True, children=[
            create_look_subtree("Look", table, p.look, p.gaze, p.segmentation, p.stereo), fallback]))
    # Exactly the coaching view: the queries of the library were measured from it (stereo's bias depends on the view).
    coaching_gaze = params.gaze.model_copy(update={"tolerance_deg": gc.view_tolerance_deg, "gain": 1.0})  # the coach's full-step aim
    children += [GazeAtPoint("Look from the coaching view", view, coaching_gaze), LoadGraspLibrary("Load grasp library", r, params.signals),
                 RetryGrasp("Grasp (retry once)", attempt, r), ReturnHome("Return home", r), CheckStillHeld("Check hold at home", r)]
    return py_trees.composites.Sequence("Reach", memory=True, children=children)
