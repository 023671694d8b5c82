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

from app.sim.render import render_urdf, tiled_box_mesh, write_textured_box_obj
from app.sim.textures import make_texture, texture_seed
from app.world import BoxObject, CylinderObject, Render, World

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
    #: Visual-only bodies drawing the floor and table (``Render.planes_last``) -> 'floor' | 'table'.
    visuals: dict[int, str] = field(default_factory=dict)
    #: The folder of the objects' texture images (removed with the scene).
    texture_files: tempfile.TemporaryDirectory | None = None

    def body_names(self) -> dict[int, str]:
        """Segmentation id -> name ('floor', 'table', 'robot' or an object's name)."""
        names = {self.floor: "floor", self.table: "table", self.robot.body: "robot"}
        names.update({body: name for name, body in self.objects.items()})
        names.update(self.visuals)
        return names

    def bodies_of(self, name: str) -> list[int]:
        """Every body id drawn or simulated as ``name`` (the collision body first)."""
        return [body for body, label in self.body_names().items() if label == name]


def _quaternion_yaw(yaw_rad: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)]


@dataclass(frozen=True)
class _Slab:
    """A box to draw: half extents, centre (in the body frame) and colour."""

    half: list[float]
    centre: list[float]
    rgba: list[float]


#: Half extent of the placeholder visual of a body drawn by visual-only bodies, m: pybullet draws the
#: collision shapes of a body without a visual shape, so it gets a box too small to cover a pixel.
PLACEHOLDER_HALF_M = 1e-5


def _placeholder_visual(client: int) -> int:
    return pb.createVisualShape(pb.GEOM_BOX, halfExtents=[PLACEHOLDER_HALF_M] * 3, physicsClientId=client)


def _slab_visual(slab: _Slab, tile_m: float, client: int) -> int:
    if tile_m <= 0:
        return pb.createVisualShape(pb.GEOM_BOX, halfExtents=slab.half, rgbaColor=slab.rgba, visualFramePosition=slab.centre,
                                    physicsClientId=client)
    vertices, indices, normals = tiled_box_mesh(np.asarray(slab.half), tile_m)
    return pb.createVisualShape(pb.GEOM_MESH, vertices=vertices, indices=indices, normals=normals, rgbaColor=slab.rgba,
                                visualFramePosition=slab.centre, physicsClientId=client)


def _add_visual_bodies(name: str, body: int, slabs: list[_Slab], render: Render, client: int) -> dict[int, str]:
    """Visual-only copies (no collision shape: physics unchanged) of ``body``'s slabs, one body per slab."""
    position, orientation = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    return {pb.createMultiBody(0.0, -1, _slab_visual(slab, render.plane_tile_m, client), position, orientation,
                               physicsClientId=client): name for slab in slabs}


def _floor_slabs(world: World) -> list[_Slab]:
    return [_Slab([FLOOR_HALF_EXTENT_M, FLOOR_HALF_EXTENT_M, FLOOR_THICKNESS_M / 2], [0.0, 0.0, 0.0], [*world.floor_color, 1.0])]


def _add_floor(world: World, client: int, drawn: bool, meshes: Path | None = None) -> int:
    """The floor's body; with ``drawn`` false only a placeholder visual (a visual-only body draws it later); ``meshes``: a
    folder where its box is written as a mesh with flat normals and drawn from it (see :func:`_flat_box_meshes`)."""
    slab = _floor_slabs(world)[0]
    collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=slab.half, physicsClientId=client)
    if not drawn:
        visual = _placeholder_visual(client)
    elif meshes is not None:
        visual = pb.createVisualShape(pb.GEOM_MESH, fileName=_flat_box_meshes([slab], meshes, "floor")[0], rgbaColor=slab.rgba,
                                      physicsClientId=client)
    else:
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=slab.half, rgbaColor=slab.rgba, physicsClientId=client)
    return pb.createMultiBody(0.0, collision, visual, [0, 0, -FLOOR_THICKNESS_M / 2], physicsClientId=client)


def _table_slabs(world: World) -> list[_Slab]:
    """The table top and its four legs, in the body frame (centred on the top slab)."""
    t = world.table
    half_top = [t.size[0] / 2, t.size[1] / 2, t.thickness / 2]
    leg_height = t.height - t.thickness
    half_leg = [TABLE_LEG_SIDE_M / 2, TABLE_LEG_SIDE_M / 2, leg_height / 2]
    inset_x = half_top[0] - TABLE_LEG_SIDE_M
    inset_y = half_top[1] - TABLE_LEG_SIDE_M
    legs = [[sx * inset_x, sy * inset_y, -t.thickness / 2 - leg_height / 2] for sx in (-1, 1) for sy in (-1, 1)]
    leg_rgba = [0.8 * c for c in t.color] + [1.0]
    return [_Slab(half_top, [0.0, 0.0, 0.0], [*t.color, 1.0])] + [_Slab(half_leg, leg, leg_rgba) for leg in legs]


def _flat_box_meshes(slabs: list[_Slab], folder: Path, name: str) -> list[str]:
    """Each slab's box written into ``folder`` as an OBJ with flat face normals (:func:`write_textured_box_obj`): the
    EGL plugin shades a ``GEOM_BOX`` with the radial normals of its convex hull, TinyRenderer with its faces' normals."""
    return [str(write_textured_box_obj(folder / f"{name}_{k}.obj", np.asarray(slab.half))) for k, slab in enumerate(slabs)]


def _add_table(world: World, client: int, drawn: bool, meshes: Path | None = None) -> int:
    """The table's body; with ``drawn`` false only a placeholder visual (visual-only bodies draw it later); ``meshes`` as
    for :func:`_add_floor`."""
    t = world.table
    slabs = _table_slabs(world)
    halves, centres = [slab.half for slab in slabs], [slab.centre for slab in slabs]
    # One static rigid body with a compound shape (a multibody with leg links costs ~0.3 ms per step).
    collision = pb.createCollisionShapeArray([pb.GEOM_BOX] * len(slabs), halfExtents=halves, collisionFramePositions=centres,
                                             physicsClientId=client)
    if not drawn:
        visual = _placeholder_visual(client)
    elif meshes is not None:
        visual = pb.createVisualShapeArray([pb.GEOM_MESH] * len(slabs), fileNames=_flat_box_meshes(slabs, meshes, "table"),
                                           meshScales=[[1.0, 1.0, 1.0]] * len(slabs), visualFramePositions=centres,
                                           rgbaColors=[slab.rgba for slab in slabs], physicsClientId=client)
    else:
        visual = pb.createVisualShapeArray([pb.GEOM_BOX] * len(slabs), halfExtents=halves, visualFramePositions=centres,
                                           rgbaColors=[slab.rgba for slab in slabs], physicsClientId=client)
    body = pb.createMultiBody(0.0, collision, visual, [t.position[0], t.position[1], t.height - t.thickness / 2],
                              physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=t.friction, physicsClientId=client)
    return body


def _load_texture(seed: int, index: int, obj: BoxObject | CylinderObject, client: int, tmp: Path) -> tuple[int, np.ndarray]:
    """The object's texture image (RGB) made and loaded into ``client``: (texture id, image)."""
    image = make_texture(obj.texture, obj.color, texture_seed(seed, index, obj.texture))
    path = tmp / f"texture_{index}.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return pb.loadTexture(str(path), physicsClientId=client), image


def _add_object(world: World, obj: BoxObject | CylinderObject, texture_id: int, client: int, box_mesh: Path | None = None) -> int:
    """The object's body; ``box_mesh``: a box's visual is drawn from this OBJ file (written here; see
    :func:`write_textured_box_obj`) instead of a ``GEOM_BOX``."""
    white = [1.0, 1.0, 1.0, 1.0]
    if isinstance(obj, BoxObject):
        half = [s / 2 for s in obj.size]
        collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        if box_mesh is None:
            visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=white, physicsClientId=client)
        else:
            visual = pb.createVisualShape(pb.GEOM_MESH, fileName=str(write_textured_box_obj(box_mesh, np.asarray(half))),
                                          rgbaColor=white, physicsClientId=client)
    else:
        collision = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=obj.radius, height=obj.height, physicsClientId=client)
        visual = pb.createVisualShape(pb.GEOM_CYLINDER, radius=obj.radius, length=obj.height, rgbaColor=white, physicsClientId=client)
    position = [obj.position[0], obj.position[1], world.table.height + obj.height / 2]
    body = pb.createMultiBody(
        obj.mass, collision, visual, position, _quaternion_yaw(math.radians(obj.yaw_deg)), physicsClientId=client
    )
    pb.changeDynamics(body, -1, lateralFriction=obj.friction, physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=texture_id, rgbaColor=white, physicsClientId=client)
    return body


def _load_robot(urdf_path: Path, client: int, render: Render) -> RobotModel:
    with tempfile.TemporaryDirectory(prefix="xperience_render_") as tmp:
        # pybullet reads the meshes while loading: the simplified copies may go right after.
        drawn = render_urdf(urdf_path, Path(tmp), render.robot_mesh_cell_m) if render.robot_mesh_cell_m > 0 else urdf_path
        body = pb.loadURDF(
            str(drawn), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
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


def build_scene(world: World, urdf_path: Path, client: int, seed: int | None = None, renderer: str = "tiny") -> Scene:
    """Populate ``client`` with the world's floor, table, objects and robot (gravity on).

    ``seed`` (default ``world.seed``) derives the texture seeds the world file leaves open;
    ``renderer`` is the client's rasteriser ('tiny' or 'egl'): ``render.planes_last`` is a
    TinyRenderer draw-order choice, ignored under EGL (its plugin drew the tiled visual-only planes created after
    the robot as nothing: the background showed through).
    """
    seed = world.seed if seed is None else int(seed)
    render = world.robot.stereo.render
    if renderer != "tiny":
        render = render.model_copy(update={"planes_last": False})
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    # Textures before any mesh: the EGL plugin hands changeVisualShape's texture id to its renderer unmapped
    # (bullet3 discussion 3419), which matches the renderer's own numbering only for the first textures loaded.
    # The plugin also reads a texture's file only when it first draws it: the files live as long as the scene.
    folder = tempfile.TemporaryDirectory(prefix="xperience_textures_")
    textures = [_load_texture(seed, index, obj, client, Path(folder.name)) for index, obj in enumerate(world.objects)]
    # Under EGL the floor and the table are drawn from meshes with flat normals, shaded as TinyRenderer shades them.
    planes = Path(folder.name) if renderer == "egl" and render.egl_tiny_shading else None
    floor = _add_floor(world, client, drawn=not render.planes_last, meshes=planes)
    table = _add_table(world, client, drawn=not render.planes_last, meshes=planes)
    # The objects before the robot: the plugin drew a textured body created after the URDF's meshes white.
    # Under EGL a box is drawn from a mesh with TinyRenderer's texture layout: the same texels on every face on both.
    meshes = Path(folder.name) if renderer == "egl" and render.egl_box_layout else None
    objects = {obj.name: _add_object(world, obj, texture_id, client, None if meshes is None else meshes / f"box_{index}.obj")
               for index, (obj, (texture_id, _)) in enumerate(zip(world.objects, textures))}
    robot = _load_robot(urdf_path, client, render)
    scene = Scene(client, floor, table, robot, objects, {obj.name: image for obj, (_, image) in zip(world.objects, textures)},
                  texture_files=folder)
    if render.planes_last:
        # TinyRenderer draws bodies in creation order: near things first, so the depth test spares the
        # floor's and table's hidden fragments their shading. Created after every simulated body, these
        # leave the physics world's body order (and so the simulation) as it was.
        scene.visuals.update(_add_visual_bodies("table", table, _table_slabs(world), render, client))
        scene.visuals.update(_add_visual_bodies("floor", floor, _floor_slabs(world), render, client))
    return scene
