"""All tunables of a world: the trees' groups (:class:`behaviours.params.TaskParams`) and the application's own.

The application's groups tune what only the application does: the head's servos in the simulator
(``head``) and the simulated coach of the reach skills (``coach``).
"""

from __future__ import annotations

from pydantic import Field

from behaviours.params import TaskParams
from skills.config import ParamGroup


class HeadParams(ParamGroup):
    """Position-controlled pan/tilt head."""

    max_velocity_rad_s: float = Field(
        3.0, gt=0, description="Velocity limit of each head joint's position servo in rad/s."
    )
    max_force_nm: float = Field(20.0, gt=0, description="Torque limit of the head servos in N m.")


class CoachParams(ParamGroup):
    """The simulated coach: a PD pull of the hand along a minimum-jerk path to each target."""

    stiffness_n_m: float = Field(800.0, gt=0, description="Coach's pull per metre of hand error, N/m.")
    damping_ns_m: float = Field(80.0, ge=0, description="Coach's damping of hand velocity error, N s/m.")
    rot_stiffness_nm_rad: float = Field(3.0, ge=0, description="Coach's torque holding the hand's start orientation, N m/rad.")
    rot_damping_nms_rad: float = Field(
        0.3, ge=0, description="Coach's damping of hand angular velocity, N m s/rad (3 is unstable at 1 kHz: the wrist's inertia is small)."
    )
    reach_s: float = Field(3.0, gt=0, description="Duration of each guided minimum-jerk reach, s.")
    hold_s: float = Field(0.5, ge=0, description="Time the coach holds the hand at the target before letting go, s.")
    return_s: float = Field(1.5, gt=0, description="Time the robot takes to return to the start posture between demonstrations, s.")
    record_hz: float = Field(500.0, gt=0, description="Joint trajectory recording rate (the paper's 500 Hz), Hz.")
    target_offset_m: tuple[float, float, float] = Field(
        (0.06, 0.08, -0.06), description="Centre of the target cuboid relative to the start hand position (base frame), m "
        "(in front of and below the home hand, clear of the default world's objects)."
    )
    target_extent_m: tuple[float, float, float] = Field(
        (0.10, 0.10, 0.10), description="Extent of the target cuboid along x, y, z, m."
    )
    target_spacing_m: float = Field(0.05, gt=0, description="Spacing of the target grid in the cuboid, m.")
    marker_radius_m: float = Field(0.012, gt=0, description="Radius of the coloured hand marker the cameras triangulate, m.")
    marker_min_pixels: int = Field(6, ge=1, description="Marker pixels each image needs for a measurement.")
    measure_frames: int = Field(3, ge=1, description="Stereo frames averaged for a demonstration's measured end point.")
    shuffle_order: bool = Field(
        True, description="Visit the target (or object) grid in a shuffled order seeded by the world's seed: visited row by row, the "
        "session clock follows the layout, and the query selection cannot tell it from the position (ours).")


class Params(TaskParams):
    """Every group of ``[params.<group>]``: the trees' and the application's."""

    head: HeadParams = HeadParams()
    coach: CoachParams = CoachParams()
