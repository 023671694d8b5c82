"""The PyBullet scene of a world file: floor, table, textured objects and the robot.

Every pybullet call names its client explicitly (FACTS: never the default client).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb

from app.sim.textures import make_texture, texture_seed
from app.world import BoxObject, CylinderObject, World

FLOOR_HALF_EXTENT_M = 2.5
FLOOR_THICKNESS_M = 0.02
TABLE_LEG_SIDE_M = 0.04


@dataclass
class RobotModel:
    """Index maps of the loaded robot body."""

    body: int
    joint_index: dict[str, int]  # every joint (fixed too) by URDF name
    link_index: dict[str, int]  # every link by URDF name; the base link is -1
    movable: tuple[str, ...]  # movable joints in PyBullet's DOF order (inverse-dynamics order)

    @property
    def movable_indices(self) -> list[int]:
        return [self.joint_index[name] for name in self.movable]


@dataclass
class Scene:
    """Body ids of a built scene and the names the evaluation interface reports them by."""

    client: int
    floor: int
    table: int
    robot: RobotModel
    objects: dict[str, int] = field(default_factory=dict)  # name -> body id
    textures: dict[str, np.ndarray] = field(default_factory=dict)  # name -> RGB texture applied

    def body_names(self) -> dict[int, str]:
        """Segmentation id -> name ('floor', 'table', 'robot' or an object's name)."""
        names = {self.floor: "floor", self.table: "table", self.robot.body: "robot"}
        names.update({body: name for name, body in self.objects.items()})
        return names


def _quaternion_yaw(yaw_rad: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)]


def _add_floor(world: World, client: int) -> int:
    half = [FLOOR_HALF_EXTENT_M, FLOOR_HALF_EXTENT_M, FLOOR_THICKNESS_M / 2]
    collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[*world.floor_color, 1.0], physicsClientId=client)
    return pb.createMultiBody(0.0, collision, visual, [0, 0, -FLOOR_THICKNESS_M / 2], physicsClientId=client)


def _add_table(world: World, client: int) -> int:
    t = world.table
    half_top = [t.size[0] / 2, t.size[1] / 2, t.thickness / 2]
    colour = [*t.color, 1.0]
    leg_height = t.height - t.thickness
    half_leg = [TABLE_LEG_SIDE_M / 2, TABLE_LEG_SIDE_M / 2, leg_height / 2]
    inset_x = half_top[0] - TABLE_LEG_SIDE_M
    inset_y = half_top[1] - TABLE_LEG_SIDE_M
    corners = [[sx * inset_x, sy * inset_y, -t.thickness / 2 - leg_height / 2] for sx in (-1, 1) for sy in (-1, 1)]
    # One static rigid body with a compound shape (a multibody with leg links costs ~0.3 ms per step).
    collision = pb.createCollisionShapeArray(
        [pb.GEOM_BOX] * 5, halfExtents=[half_top] + [half_leg] * 4, collisionFramePositions=[[0, 0, 0]] + corners,
        physicsClientId=client,
    )
    visual = pb.createVisualShapeArray(
        [pb.GEOM_BOX] * 5, halfExtents=[half_top] + [half_leg] * 4, visualFramePositions=[[0, 0, 0]] + corners,
        rgbaColors=[colour] + [[0.8 * c for c in t.color] + [1.0]] * 4, physicsClientId=client,
    )
    body = pb.createMultiBody(0.0, collision, visual, [t.position[0], t.position[1], t.height - t.thickness / 2],
                              physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=t.friction, physicsClientId=client)
    return body


def _add_object(world: World, seed: int, index: int, obj: BoxObject | CylinderObject, client: int, tmp: Path) -> tuple[int, np.ndarray]:
    white = [1.0, 1.0, 1.0, 1.0]
    if isinstance(obj, BoxObject):
        half = [s / 2 for s in obj.size]
        collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=white, physicsClientId=client)
    else:
        collision = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=obj.radius, height=obj.height, physicsClientId=client)
        visual = pb.createVisualShape(pb.GEOM_CYLINDER, radius=obj.radius, length=obj.height, rgbaColor=white, physicsClientId=client)
    position = [obj.position[0], obj.position[1], world.table.height + obj.height / 2]
    body = pb.createMultiBody(
        obj.mass, collision, visual, position, _quaternion_yaw(math.radians(obj.yaw_deg)), physicsClientId=client
    )
    pb.changeDynamics(body, -1, lateralFriction=obj.friction, physicsClientId=client)
    image = make_texture(obj.texture, obj.color, texture_seed(seed, index, obj.texture))
    path = tmp / f"texture_{index}.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    texture_id = pb.loadTexture(str(path), physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=texture_id, rgbaColor=white, physicsClientId=client)
    return body, image


def _load_robot(urdf_path: Path, client: int) -> RobotModel:
    body = pb.loadURDF(
        str(urdf_path), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
        physicsClientId=client,
    )
    joint_index, link_index, movable = {}, {pb.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}, []
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        info = pb.getJointInfo(body, j, physicsClientId=client)
        name, kind, link = info[1].decode(), info[2], info[12].decode()
        joint_index[name] = j
        link_index[link] = j
        if kind != pb.JOINT_FIXED:
            movable.append(name)
    for link in link_index.values():
        # Neither joint damping nor link velocity damping is in the inverse-dynamics model.
        pb.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=client)
    return RobotModel(body, joint_index, link_index, tuple(movable))


def build_scene(world: World, urdf_path: Path, client: int, seed: int | None = None) -> Scene:
    """Populate ``client`` with the world's floor, table, objects and robot (gravity on).

    ``seed`` (default ``world.seed``) derives the texture seeds the world file leaves open.
    """
    seed = world.seed if seed is None else int(seed)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    floor = _add_floor(world, client)
    table = _add_table(world, client)
    robot = _load_robot(urdf_path, client)
    scene = Scene(client, floor, table, robot)
    with tempfile.TemporaryDirectory(prefix="xperience_textures_") as tmp:
        for index, obj in enumerate(world.objects):
            body, image = _add_object(world, seed, index, obj, client, Path(tmp))
            scene.objects[obj.name] = body
            scene.textures[obj.name] = image
    return scene
