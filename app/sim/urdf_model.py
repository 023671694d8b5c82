"""Generator of the upper-body robot model ``worlds/robots/xperience_upper_body.urdf``.

One upright fixed-base URDF (FACTS: inverse dynamics assumes an upright base): a torso column on
the floor, two KUKA iiwa arms (pybullet_data's link geometry, inertials and limits, with joint
damping and friction 0) mounted left and right of the torso through rotated fixed joints, a wrist
force/torque joint and a two-finger hand after each arm, and a pan/tilt head on top.

Run ``python -m app.sim.urdf_model`` to rewrite the shipped file (and copy the meshes); a test
checks the shipped file matches :func:`robot_urdf_text`.

Frames (robot base = floor below the torso: x forward, y left, z up):

- ``torso`` (base link).
- ``{side}_iiwa_link_0`` .. ``{side}_iiwa_link_7``, joints ``{side}_iiwa_joint_1`` .. ``7``; the arm
  base sits at ``(0, +-0.2, 1.1)`` with its z axis pointing out to the side and down at 45 deg.
- ``{side}_wrist_ft`` (fixed, F/T sensor joint) -> ``{side}_hand`` at the iiwa flange; the palm plate
  spans hand z in [0, 0.02]; ``{side}_palm_joint`` (fixed) -> ``{side}_palm`` at the palm's outer face
  (the pushing surface and tool point); prismatic ``{side}_finger_1`` (moves along +y of the hand) and
  ``{side}_finger_2`` (along -y), each from 0 (closed) to 0.04 m.
- ``head_pan`` (revolute about z, positive looks left) -> ``head_pan_link``; ``head_tilt`` (about y,
  positive looks down) -> ``head_tilt_link``; ``head_camera_mount_joint`` (fixed) ->
  ``head_camera_mount`` (axes as the tilt link: x along the optical axis, y left, z up); the cameras
  are placed in code at +-baseline/2 along the mount's y axis.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pybullet_data

SIDES = ("left", "right")
ROBOT_URDF = Path(__file__).resolve().parents[2] / "worlds" / "robots" / "xperience_upper_body.urdf"

SHOULDER_Y = 0.2
SHOULDER_Z = 1.1
#: Roll of the arm mount about x: the arm base's z axis points out to the side and 45 deg down.
MOUNT_ROLL = {"left": -3 * math.pi / 4, "right": 3 * math.pi / 4}
TORSO_TOP_Z = 1.15
PAN_Z = TORSO_TOP_Z
TILT_HEIGHT = 0.12  # tilt axis above the pan joint
CAMERA_MOUNT_XYZ = (0.08, 0.0, 0.04)  # in the tilt link
FLANGE_Z = 0.045  # iiwa flange beyond the link-7 frame
PALM_SIZE = (0.09, 0.09, 0.02)
PALM_MASS = 0.4
FINGER_SIZE = (0.02, 0.01, 0.06)
FINGER_MASS = 0.05
FINGER_TRAVEL = 0.04
HEAD_PAN_LIMITS = (-math.pi / 2, math.pi / 2)
HEAD_TILT_LIMITS = (-math.pi / 6, 5 * math.pi / 12)

# pybullet_data/kuka_iiwa/model.urdf: (origin xyz, origin rpy, lower, upper) per joint and
# (com xyz, mass, (ixx, iyy, izz)) per link 1..7.
_PI2 = 1.57079632679
_PI = 3.14159265359
IIWA_JOINTS = (
    ((0, 0, 0.1575), (0, 0, 0), 2.96705972839),
    ((0, 0, 0.2025), (_PI2, 0, _PI), 2.09439510239),
    ((0, 0.2045, 0), (_PI2, 0, _PI), 2.96705972839),
    ((0, 0, 0.2155), (_PI2, 0, 0), 2.09439510239),
    ((0, 0.1845, 0), (-_PI2, _PI, 0), 2.96705972839),
    ((0, 0, 0.2155), (_PI2, 0, 0), 2.09439510239),
    ((0, 0.081, 0), (-_PI2, _PI, 0), 3.05432619099),
)
IIWA_LINKS = (
    ((-0.1, 0, 0.07), 5.0, (0.05, 0.06, 0.03)),
    ((0, -0.03, 0.12), 4.0, (0.1, 0.09, 0.02)),
    ((0.0003, 0.059, 0.042), 4.0, (0.05, 0.018, 0.044)),
    ((0, 0.03, 0.13), 3.0, (0.08, 0.075, 0.01)),
    ((0, 0.067, 0.034), 2.7, (0.03, 0.01, 0.029)),
    ((0.0001, 0.021, 0.076), 1.7, (0.02, 0.018, 0.005)),
    ((0, 0.0006, 0.0004), 1.8, (0.005, 0.0036, 0.0047)),
    ((0, 0, 0.02), 0.3, (0.001, 0.001, 0.001)),
)
IIWA_EFFORT = 300.0
IIWA_VELOCITY = 10.0
_LINK_MATERIAL = ("Grey", "Blue", "Blue", "Orange", "Blue", "Blue", "Orange", "Grey")


def arm_joint_names(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_iiwa_joint_{i}" for i in range(1, 8))


def finger_joint_names(side: str) -> tuple[str, str]:
    return (f"{side}_finger_1", f"{side}_finger_2")


def _f(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.12g}" for v in values)


def _box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def _inertial(com: tuple[float, ...], mass: float, diag: tuple[float, float, float]) -> str:
    return (
        f'    <inertial>\n      <origin rpy="0 0 0" xyz="{_f(com)}"/>\n      <mass value="{mass:.12g}"/>\n'
        f'      <inertia ixx="{diag[0]:.12g}" ixy="0" ixz="0" iyy="{diag[1]:.12g}" iyz="0" izz="{diag[2]:.12g}"/>\n'
        "    </inertial>\n"
    )


def _box_link(name: str, size: tuple[float, ...], xyz: tuple[float, ...], material: str, mass: float,
              com: tuple[float, ...] | None = None, collision: bool = True) -> str:
    geometry = f'<geometry><box size="{_f(size)}"/></geometry>'
    text = f'  <link name="{name}">\n'
    text += _inertial(com if com is not None else xyz, mass, _box_inertia(mass, tuple(size)))  # type: ignore[arg-type]
    text += f'    <visual>\n      <origin rpy="0 0 0" xyz="{_f(xyz)}"/>\n      {geometry}\n      <material name="{material}"/>\n    </visual>\n'
    if collision:
        text += f'    <collision>\n      <origin rpy="0 0 0" xyz="{_f(xyz)}"/>\n      {geometry}\n    </collision>\n'
    return text + "  </link>\n"


def _frame_link(name: str) -> str:
    """A massless-in-practice frame link (1 g: PyBullet gives links without inertial 1 kg)."""
    return f'  <link name="{name}">\n' + _inertial((0, 0, 0), 0.001, (1e-7, 1e-7, 1e-7)) + "  </link>\n"


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, ...], rpy: tuple[float, ...] = (0, 0, 0),
           axis: tuple[float, ...] | None = None, limits: tuple[float, float, float, float] | None = None) -> str:
    text = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    text += f'    <origin rpy="{_f(rpy)}" xyz="{_f(xyz)}"/>\n'
    if axis is not None:
        text += f'    <axis xyz="{_f(axis)}"/>\n'
    if limits is not None:
        lower, upper, effort, velocity = limits
        text += f'    <limit effort="{effort:.12g}" lower="{lower:.12g}" upper="{upper:.12g}" velocity="{velocity:.12g}"/>\n'
        text += '    <dynamics damping="0" friction="0"/>\n'
    return text + "  </joint>\n"


def _arm(side: str) -> str:
    sign = 1.0 if side == "left" else -1.0
    text = f"  <!-- {side} arm: KUKA iiwa (pybullet_data/kuka_iiwa/model.urdf), damping and friction 0 -->\n"
    text += _joint(f"{side}_iiwa_mount", "fixed", "torso", f"{side}_iiwa_link_0", (0, sign * SHOULDER_Y, SHOULDER_Z),
                   (MOUNT_ROLL[side], 0, 0))
    for i in range(8):
        com, mass, diag = IIWA_LINKS[i]
        link = f"{side}_iiwa_link_{i}"
        text += f'  <link name="{link}">\n' + _inertial(com, mass, diag)
        text += (f'    <visual>\n      <origin rpy="0 0 0" xyz="0 0 0"/>\n      <geometry><mesh filename="meshes/link_{i}.obj"/></geometry>\n'
                 f'      <material name="{_LINK_MATERIAL[i]}"/>\n    </visual>\n')
        text += ('    <collision>\n      <origin rpy="0 0 0" xyz="0 0 0"/>\n'
                 f'      <geometry><mesh filename="meshes/link_{i}.stl"/></geometry>\n    </collision>\n  </link>\n')
        if i < 7:
            xyz, rpy, limit = IIWA_JOINTS[i]
            text += _joint(f"{side}_iiwa_joint_{i + 1}", "revolute", link, f"{side}_iiwa_link_{i + 1}", xyz, rpy,
                           (0, 0, 1), (-limit, limit, IIWA_EFFORT, IIWA_VELOCITY))
    hand = f"{side}_hand"
    text += f"  <!-- {side} hand: wrist F/T sensor joint, palm plate (pusher), two prismatic fingers -->\n"
    text += _joint(f"{side}_wrist_ft", "fixed", f"{side}_iiwa_link_7", hand, (0, 0, FLANGE_Z))
    text += _box_link(hand, PALM_SIZE, (0, 0, PALM_SIZE[2] / 2), "Palm", PALM_MASS)
    text += _joint(f"{side}_palm_joint", "fixed", hand, f"{side}_palm", (0, 0, PALM_SIZE[2]))
    text += _frame_link(f"{side}_palm")
    for k, direction in ((1, 1.0), (2, -1.0)):
        finger = f"{side}_finger_{k}_link"
        text += _joint(f"{side}_finger_{k}", "prismatic", hand, finger, (0, 0, PALM_SIZE[2]), axis=(0, direction, 0),
                       limits=(0.0, FINGER_TRAVEL, 40.0, 0.2))
        centre = (0, direction * FINGER_SIZE[1] / 2, FINGER_SIZE[2] / 2)
        text += _box_link(finger, FINGER_SIZE, centre, "Finger", FINGER_MASS)
    return text


def _materials() -> str:
    text = ""
    for name, rgba in (("Grey", "0.2 0.2 0.2 1"), ("Orange", "1.0 0.423529411765 0.0392156862745 1"),
                       ("Blue", "0.5 0.7 1.0 1"), ("Torso", "0.3 0.32 0.36 1"), ("Head", "0.15 0.15 0.17 1"),
                       ("Palm", "0.25 0.25 0.28 1"), ("Finger", "0.1 0.1 0.1 1")):
        text += f'  <material name="{name}"><color rgba="{rgba}"/></material>\n'
    return text


def _upper_body() -> str:
    """Torso link, both arms and the head (everything from the ``torso`` link on)."""
    # Torso: a column on the floor with shoulder blocks; its link frame is the robot base frame.
    column = (0.22, 0.3, TORSO_TOP_Z)
    text = '  <link name="torso">\n' + _inertial((-0.05, 0, TORSO_TOP_Z / 2), 30.0, _box_inertia(30.0, column))
    for size, xyz in ((column, (-0.05, 0, TORSO_TOP_Z / 2)), ((0.16, 0.44, 0.12), (0.0, 0, SHOULDER_Z - 0.02))):
        geometry = f'<geometry><box size="{_f(size)}"/></geometry>'
        text += f'    <visual>\n      <origin rpy="0 0 0" xyz="{_f(xyz)}"/>\n      {geometry}\n      <material name="Torso"/>\n    </visual>\n'
        text += f'    <collision>\n      <origin rpy="0 0 0" xyz="{_f(xyz)}"/>\n      {geometry}\n    </collision>\n'
    text += "  </link>\n"
    for side in SIDES:
        text += _arm(side)
    text += "  <!-- pan/tilt head -->\n"
    text += _joint("head_pan", "revolute", "torso", "head_pan_link", (0, 0, PAN_Z), axis=(0, 0, 1),
                   limits=(HEAD_PAN_LIMITS[0], HEAD_PAN_LIMITS[1], 20.0, 3.0))
    text += _box_link("head_pan_link", (0.06, 0.06, TILT_HEIGHT - 0.03), (0, 0, (TILT_HEIGHT - 0.03) / 2), "Head", 0.5)
    text += _joint("head_tilt", "revolute", "head_pan_link", "head_tilt_link", (0, 0, TILT_HEIGHT), axis=(0, 1, 0),
                   limits=(HEAD_TILT_LIMITS[0], HEAD_TILT_LIMITS[1], 20.0, 3.0))
    text += _box_link("head_tilt_link", (0.1, 0.16, 0.08), (0, 0, 0.03), "Head", 0.8, collision=False)
    text += _joint("head_camera_mount_joint", "fixed", "head_tilt_link", "head_camera_mount", CAMERA_MOUNT_XYZ)
    text += _frame_link("head_camera_mount")
    return text


def robot_urdf_text() -> str:
    """The URDF document of the upper body."""
    text = '<?xml version="1.0" ?>\n<!-- Generated by app/sim/urdf_model.py: edit the generator, not this file. -->\n'
    text += '<robot name="xperience_upper_body">\n'
    text += _materials()
    text += _upper_body()
    return text + "</robot>\n"


#: The mobile robot (``worlds/robots/xperience_mobile.urdf``): the same upper body on a planar
#: holonomic base. Still one upright fixed-base URDF: the base's degrees of freedom are joints
#: ``base_x``, ``base_y`` (prismatic along the odometry frame's x and y) and ``base_yaw`` (revolute
#: about z), velocity-controlled; a position-controlled ``torso_yaw`` (waist) joint carries the
#: torso, whose frame stays on the floor so the arm mounts keep their heights.
MOBILE_URDF = ROBOT_URDF.with_name("xperience_mobile.urdf")
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
WAIST_JOINT = "torso_yaw"
PLATFORM_SIZE = (0.6, 0.5, 0.12)
PLATFORM_MASS = 40.0
BASE_TRAVEL_M = 100.0
BASE_EFFORT = 5000.0
WAIST_LIMITS = (-math.pi / 2, math.pi / 2)


def mobile_robot_urdf_text() -> str:
    """The URDF document of the upper body on the holonomic base (root link ``odom``)."""
    text = '<?xml version="1.0" ?>\n<!-- Generated by app/sim/urdf_model.py: edit the generator, not this file. -->\n'
    text += '<robot name="xperience_mobile">\n'
    text += _materials() + '  <material name="Base"><color rgba="0.35 0.35 0.4 1"/></material>\n'
    text += "  <!-- planar holonomic base: x, y along the odometry frame, then yaw -->\n"
    text += _frame_link("odom")
    text += _joint("base_x", "prismatic", "odom", "base_x_link", (0, 0, 0), axis=(1, 0, 0),
                   limits=(-BASE_TRAVEL_M, BASE_TRAVEL_M, BASE_EFFORT, 2.0))
    text += _frame_link("base_x_link")
    text += _joint("base_y", "prismatic", "base_x_link", "base_y_link", (0, 0, 0), axis=(0, 1, 0),
                   limits=(-BASE_TRAVEL_M, BASE_TRAVEL_M, BASE_EFFORT, 2.0))
    text += _frame_link("base_y_link")
    text += _joint("base_yaw", "revolute", "base_y_link", "mobile_base", (0, 0, 0), axis=(0, 0, 1),
                   limits=(-BASE_TRAVEL_M, BASE_TRAVEL_M, BASE_EFFORT, 2.0))
    text += _box_link("mobile_base", PLATFORM_SIZE, (-0.05, 0, PLATFORM_SIZE[2] / 2), "Base", PLATFORM_MASS, collision=False)
    text += _joint(WAIST_JOINT, "revolute", "mobile_base", "torso", (0, 0, 0), axis=(0, 0, 1),
                   limits=(WAIST_LIMITS[0], WAIST_LIMITS[1], 500.0, 1.0))
    text += _upper_body()
    return text + "</robot>\n"


def write_robot_urdf(path: Path = ROBOT_URDF) -> Path:
    """Write the URDF and copy the iiwa meshes beside it (``meshes/link_{0..7}.{obj,mtl,stl}``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    meshes = path.parent / "meshes"
    meshes.mkdir(exist_ok=True)
    source = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "meshes"
    for i in range(8):
        for ext in ("obj", "mtl", "stl"):
            shutil.copyfile(source / f"link_{i}.{ext}", meshes / f"link_{i}.{ext}")
    path.write_text(robot_urdf_text(), encoding="utf-8")
    path.with_name(MOBILE_URDF.name).write_text(mobile_robot_urdf_text(), encoding="utf-8")
    return path


if __name__ == "__main__":
    print(write_robot_urdf())
    print(MOBILE_URDF)

#: Home postures that suit these mounts (rad): palms down about 26 cm above a 0.72 m table at
#: (0.42, +-0.34), elbows out and up, clear of the cameras' view of the table centre.
RECOMMENDED_HOME_LEFT = (-0.94, 1.56, 0.76, -1.77, 0.92, 1.68, 0.0)
RECOMMENDED_HOME_RIGHT = (0.94, 1.56, -0.76, -1.77, -0.92, 1.68, 0.0)
