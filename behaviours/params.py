"""The tunables a task's tree uses, assembled from the groups that live beside what they tune.

Each group (a frozen pydantic model, units in each field's description, the seed's values as
defaults) is defined in the module it tunes: the skills' groups in ``skills/<area>/<module>.py``,
the tasks' groups beside their behaviours. A world file overrides any field under
``[params.<group>]``; unknown keys are rejected. The application adds its own groups
(:class:`app.params.Params`).
"""

from __future__ import annotations

from behaviours.carry import CarryParams
from behaviours.explore_params import ExploreParams
from behaviours.gaze import LookParams
from behaviours.push import PushParams
from behaviours.reach_params import GraspCoachParams, ReachParams
from behaviours.signals import SignalParams
from skills.config import ParamGroup
from skills.control.admittance import AdmittanceParams
from skills.control.computed_torque import ControlParams
from skills.control.gaze import GazeParams
from skills.control.guiding import GuidingParams
from skills.control.observer import ObserverParams
from skills.control.stiffness import StiffnessParams
from skills.control.whole_body import WholeBodyParams
from skills.learning.accumulation import AccumulationParams
from skills.learning.bag_of_features import BagOfFeaturesParams
from skills.motion.dmp import DMPParams
from skills.motion.generalize import GPParams
from skills.motion.ik import IKParams
from skills.motion.lwr import LWRParams
from skills.motion.prediction import PredictionParams
from skills.motion.select import QuerySelectionParams
from skills.vision.footprint import FootprintParams
from skills.vision.rigid_motion import RigidMotionParams
from skills.vision.segmentation import SegmentationParams
from skills.vision.stereo import StereoMatchParams
from skills.vision.surfaces import CylinderRansacParams, HypothesisParams, PlaneRansacParams
from skills.vision.xmeans import XMeansParams


class TaskParams(ParamGroup):
    """The groups the behaviour trees and skills use, by ``[params.<group>]`` name."""

    control: ControlParams = ControlParams()
    segmentation: SegmentationParams = SegmentationParams()
    stereo: StereoMatchParams = StereoMatchParams()
    gaze: GazeParams = GazeParams()
    look: LookParams = LookParams()
    dmp: DMPParams = DMPParams()
    gp: GPParams = GPParams()
    lwr: LWRParams = LWRParams()
    ik: IKParams = IKParams()
    guiding: GuidingParams = GuidingParams()
    plane_ransac: PlaneRansacParams = PlaneRansacParams()
    cylinder_ransac: CylinderRansacParams = CylinderRansacParams()
    xmeans: XMeansParams = XMeansParams()
    hypotheses: HypothesisParams = HypothesisParams()
    footprint: FootprintParams = FootprintParams()
    rigid_motion: RigidMotionParams = RigidMotionParams()
    accumulation: AccumulationParams = AccumulationParams()
    bag_of_features: BagOfFeaturesParams = BagOfFeaturesParams()
    observer: ObserverParams = ObserverParams()
    stiffness: StiffnessParams = StiffnessParams()
    admittance: AdmittanceParams = AdmittanceParams()
    prediction: PredictionParams = PredictionParams()
    carry: CarryParams = CarryParams()
    whole_body: WholeBodyParams = WholeBodyParams()
    reach: ReachParams = ReachParams()
    grasp_coach: GraspCoachParams = GraspCoachParams()
    push: PushParams = PushParams()
    explore: ExploreParams = ExploreParams()
    signals: SignalParams = SignalParams()
    query_selection: QuerySelectionParams = QuerySelectionParams()
