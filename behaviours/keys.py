"""Every blackboard key of the trees, defined once; behaviours and the app's readers import them from here.

Keys are absolute and namespaced by what they describe (DESIGN.md): ``/perception/...`` and
``/object/...`` for what is seen, ``/arm/...`` for the arm chosen, ``/explore/...``,
``/recognize/...``, ``/reach/...``, ``/carry/...`` and ``/guide/...`` for each task's own state.
The behaviour modules re-export the keys they own under their short names (``carry.ROLE``), so
readers may use either spelling; the string itself lives only here.
"""

from __future__ import annotations

# --- perception and the object being looked at (behaviours.gaze) ---------------------------------
PERCEPTION_SIGHTINGS = "/perception/sightings"  #: list of Sighting of the last detection
OBJECT_TARGET = "/object/target"  #: the chosen Sighting, kept up to date while tracking
OBJECT_GAZE_ERROR = "/object/gaze_error_deg"  #: target centroid's angle from the optical axis, deg
OBJECT_POSITION = "/object/position"  #: the target's estimated position (3,), base frame, m
OBJECT_HEIGHT = "/object/height_m"  #: the object's top above the table, measured from its features, m

# --- the arm chosen to act (behaviours.explore) --------------------------------------------------
ARM_SIDE = "/arm/side"  #: ArmSide of the next push
ARM_REASON = "/arm/reason"  #: why that arm, as text
ARM_PREDICTED_END = "/arm/predicted_end"  #: where (x, y) the chosen push is expected to leave the object (2,), m

# --- exploration by pushing (behaviours.explore) -------------------------------------------------
EXPLORE_MODEL = "/explore/model"  #: ObjectModel being learned
EXPLORE_BEFORE = "/explore/before"  #: Scene before the push
EXPLORE_AFTER = "/explore/after"  #: Scene after the push
EXPLORE_HYPOTHESES = "/explore/hypotheses"  #: remaining hypotheses of the current scene
EXPLORE_HISTORY = "/explore/history"  #: list of PushRecord
EXPLORE_RECOVERIES = "/explore/recoveries"  #: list of str
EXPLORE_MISSES = "/explore/misses"  #: pushes in a row that moved nothing
EXPLORE_TRIED = "/explore/tried"  #: centres (3,) of hypotheses already tried in this scene
EXPLORE_CANDIDATES = "/explore/candidates"  #: hypotheses (feature indices) of the first scene, before the target choice
EXPLORE_TIPPED = "/explore/tipped"  #: TipOver of the last push, or None (the object stayed upright)
EXPLORE_RETAINED = "/explore/retained"  #: descriptor stacks (k, 128) kept from models re-seeded after a tip-over or a search
EXPLORE_COLOR = "/explore/color"  #: colour histogram of the object's image region when last verified, or None
EXPLORE_PUSHED_FROM = "/explore/pushed_from"  #: Scene the object was last seen in before a push (where all stood), or None
EXPLORE_MOVED_TO = "/explore/moved_to"  #: MovedFind: where a push that verified nothing took the object (by colour), or None
EXPLORE_SEARCHED = "/explore/searched"  #: list of (Scene, hypotheses) the current search saw and found no descriptor match in

# --- recognition (behaviours.recognize) ----------------------------------------------------------
RECOGNIZE_RESULTS = "/recognize/results"  #: list of RecognitionStep

# --- reaching and grasping (behaviours.reach) ----------------------------------------------------
REACH_LIBRARY = "/reach/library"  #: side -> GraspPrimitive
REACH_HOME = "/reach/home"  #: the arm's home joint positions (7,), rad
REACH_CONTROLLER = "/reach/controller"  #: the running ReachController
REACH_OBJECT = "/reach/object_position"  #: tracked object estimate (3,), base frame, m
REACH_RECORD = "/reach/record"  #: ReachRecord, what the figures read
REACH_REQUERIES = "/reach/goal_requeries"  #: count of object moves that ask the reach to re-query its goal
REACH_TARE = "/reach/wrist_tare"  #: wrist force (3,) in the base frame just before closing, N
REACH_LIFT_START = "/reach/lift_start_m"  #: the hand's height when the lift began, m

# --- cooperative carrying (behaviours.carry) -----------------------------------------------------
CARRY_TARE = "/carry/tare"  #: side -> wrist wrench (6,) averaged standing still
CARRY_WRENCH = "/carry/wrench"  #: interaction wrench (fx, fy, mz), robot frame, filtered
CARRY_FORCE = "/carry/force_n"  #: planar magnitude of it, N
CARRY_PARTNER = "/carry/partner_xy"  #: the partner's estimated intended position (2,), odometry frame, m
CARRY_PREDICTION = "/carry/prediction"  #: Prediction of the partner's motion, or None
CARRY_ROLE = "/carry/role"  #: idle, follower, leader or stopped
CARRY_ROLE_REASON = "/carry/role_reason"  #: why the role condition answered as it did last, as text
CARRY_SWITCHES = "/carry/switches"  #: list of (t, from, to, reason)
CARRY_LEAD_S = "/carry/lead_s"  #: time spent leading, s
CARRY_CARRY_S = "/carry/carry_s"  #: time spent carrying, s
CARRY_TRAVEL = "/carry/travel_m"  #: distance the base travelled, m

# --- whole-body guiding (behaviours.carry) -------------------------------------------------------
GUIDE_TARE = "/guide/tare"  #: side -> hand weight and bias (3,), odometry frame, N
GUIDE_FORCE = "/guide/hand_force_n"  #: the stronger hand force now, N
GUIDE_S = "/guide/guided_s"  #: time spent being guided, s
