"""Double-precision URDF forward kinematics: moved to :mod:`skills.motion.kinematics` (pure numpy).

Kept as a re-export so the adapter's imports stay as they were.
"""

from skills.motion.kinematics import SerialChain, UrdfJoint, UrdfKinematics  # noqa: F401

__all__ = ["SerialChain", "UrdfJoint", "UrdfKinematics"]
