"""World files: one TOML file describes a run, validated into typed models that reject unknown keys.

Units are SI unless the field name says otherwise (``yaw_deg``, ``width_px``). Lengths in metres,
masses in kilograms, times in seconds. Positions are in the robot base frame: x forward, y to the
robot's left, z up, the origin on the floor below the torso.

A bad file raises :class:`WorldFileError` whose message is one line naming the file, the field and
the reason, e.g. ``worlds/x.toml: objects[2].size: expected 3 lengths in metres within [0.005, 0.5]``.
"""

from __future__ import annotations

import math
import os
import tomllib
import typing
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Annotated, Any, Callable, Literal, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from app.params import Params
from app.storage import InputError

WORLDS_DIR = Path(__file__).resolve().parents[1] / "worlds"
TASKS = ("look", "carry", "guide", "reach", "explore", "recognize")
#: Tasks that need the robot on its holonomic base (``robots/xperience_mobile.urdf``).
MOBILE_TASKS = ("carry", "guide")


#: The longest string any field takes (a file name's parts are bounded by ``MAX_NAME`` too), characters.
MAX_STRING = 1024
#: The longest part of a path (``NAME_MAX`` of Linux file systems), characters.
MAX_NAME = 255
#: The deepest nesting of tables and arrays a world file may use (the schema needs 5).
MAX_DEPTH = 16
#: The largest world file or robot model read, bytes (the shipped ones are below 60 kB).
MAX_FILE_BYTES = 4 * 2**20
#: Two objects may touch at the start but not interpenetrate by more than this, m.
OVERLAP_TOLERANCE_M = 1e-6
#: Joints the adapter drives or reads on every robot (``app/sim``: arms, fingers, wrist sensors, head).
REQUIRED_JOINTS = tuple(
    [f"{side}_iiwa_joint_{i}" for side in ("left", "right") for i in range(1, 8)]
    + [f"{side}_finger_{i}" for side in ("left", "right") for i in (1, 2)]
    + [f"{side}_wrist_ft" for side in ("left", "right")]
    + ["head_pan", "head_tilt"]
)
#: Links whose poses the adapter computes (palms, hands, the stereo rig's mount).
REQUIRED_LINKS = ("left_palm", "right_palm", "left_hand", "right_hand", "head_camera_mount")
#: Joints of the holonomic base and the waist that the mobile tasks drive (``robots/xperience_mobile.urdf``).
MOBILE_JOINTS = ("base_x", "base_y", "base_yaw", "torso_yaw")
#: Tasks that act on an object of the table, so a world of theirs needs one.
OBJECT_TASKS = ("reach", "explore", "recognize")


class WorldFileError(InputError):
    """A world file that cannot be used; ``str(error)`` is the one-line message for the user."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _vector(n: int, what: str, check: Callable[[float], bool] = math.isfinite) -> Any:
    """A tuple of exactly ``n`` floats passing ``check``, whose error message says ``what`` it must hold."""

    def validate(values: tuple[float, ...]) -> tuple[float, ...]:
        if len(values) != n or not all(check(v) for v in values):
            raise ValueError(f"expected {what}")
        return values

    return Annotated[tuple[float, ...], AfterValidator(validate)]


def _within(low: float, high: float) -> Callable[[float], bool]:
    return lambda v: math.isfinite(v) and low <= v <= high


Vec2 = _vector(2, "2 coordinates in metres within [-10, 10]", _within(-10.0, 10.0))
Offset3 = _vector(3, "3 coordinates in metres within [-2, 2]", _within(-2.0, 2.0))
Force3 = _vector(3, "3 force components in newtons within [-2000, 2000]", _within(-2000.0, 2000.0))
Bias3 = _vector(3, "3 components within [-100, 100]", _within(-100.0, 100.0))
TableSize = _vector(2, "2 lengths in metres within [0.2, 3]", _within(0.2, 3.0))
ObjectSize = _vector(3, "3 lengths in metres within [0.005, 0.5]", _within(0.005, 0.5))
Colour = _vector(3, "3 components between 0 and 1 (RGB)", lambda v: 0.0 <= v <= 1.0)
Posture = _vector(7, "7 joint angles in radians within [-pi, pi]", lambda v: math.isfinite(v) and abs(v) <= math.pi)


class Render(_Model):
    """How the simulator draws the camera images (pybullet's EGL plugin or TinyRenderer, both in software here).

    TinyRenderer tests every pixel of each triangle's screen bounding box and shades every fragment
    that passes the depth test, so a capture's cost is set by large triangles drawn early (the floor
    and the table top) and by the triangle count (the iiwa's visual meshes). Each choice below keeps
    the old path available; the defaults were measured with ``xperience bench sim`` (README, Rendering).
    """

    renderer: Literal["auto", "egl", "tiny"] = Field(
        "auto", description="Rasteriser: 'auto' EGL where pybullet's eglRenderer plugin loads and draws (probed once per "
                            "process), else TinyRenderer; 'egl' the plugin (OpenGL; Mesa llvmpipe without a GPU), stopping "
                            "where it is missing; 'tiny' TinyRenderer (the old path). The run's summary says which one drew "
                            "(`renderer`). With the egl_* image flags below EGL draws TinyRenderer's image (1.7 grey levels "
                            "apart on average, the same body at every pixel; tests/sim/test_render_worlds.py), ~6x cheaper: "
                            "640x480, both cameras, EGL ~41 ms CPU, TinyRenderer ~250 ms on the 2-core machine (README, Rendering). "
                            "Default 'auto': the studies with the grasp library coached through EGL (README, session 8).")
    egl_scissor: bool = Field(
        True, description="Under EGL, clear only the requested image's pixels of the plugin's 2560x2048 off-screen buffer "
                          "before each drawing (a scissor box): the same images; measured on the 2-core machine, one 640x480 "
                          "camera 39 -> 25 ms CPU, a 32x24 one 22 -> 4.5 ms (README, Rendering); false clears the whole "
                          "buffer (the old path).")
    egl_shadow_map: bool = Field(
        False, description="Under EGL, let the plugin draw its shadow-map pass before every image, although the "
                           "cameras ask for no shadow (TinyRenderer draws none): true is the old path (a stray shadow "
                           "across the table); false skips it, ~7 ms CPU less per 640x480 camera (README, Rendering).")
    egl_box_layout: bool = Field(
        True, description="Under EGL, draw a textured box from a mesh with TinyRenderer's texture layout (each face its "
                          "quarter x quarter of the image), so both rasterisers show the same texels on every face; false "
                          "keeps the plugin's own box mapping (the old path: other texture, turned, on every face, so "
                          "SIFT views and grasps coached on TinyRenderer images did not carry over).")
    egl_nearest_textures: bool = Field(
        True, description="Under EGL, sample textures at the nearest texel as TinyRenderer does; false keeps the plugin's "
                          "trilinear mipmapped filtering (the old path), which blurs a 512 px texture drawn on a few dozen "
                          "pixels into smooth blobs: fewer Harris corners, other SIFT descriptors than the ones coached.")
    egl_tiny_pixel_grid: bool = Field(
        True, description="Under EGL, shift the projection by half a pixel so OpenGL's pixel centres fall where "
                          "TinyRenderer samples (its pixel corners): both draw the same pixel grid and have the same "
                          "principal point; false keeps OpenGL's grid (the old path, principal point at the ideal "
                          "((w-1)/2, (h-1)/2)), where every texel and edge lands half a pixel off TinyRenderer's.")
    egl_tiny_shading: bool = Field(
        True, description="Under EGL, shade with TinyRenderer's law (texel x (0.6 + 0.35 max(0, n.l) + 0.05)) by rewriting "
                          "one line of the plugin's fragment shader, and draw the table and the floor from meshes with flat "
                          "normals (the plugin gives a GEOM_BOX the radial normals of its convex hull: a brightness gradient "
                          "across the table); false keeps the plugin's half-Lambert law (0.75 + 0.25 n.l) and its boxes "
                          "(the old path): other contrast between objects and table, other Harris corners.")
    egl_tiny_background: bool = Field(
        True, description="Under EGL, clear to TinyRenderer's white where no body is drawn; false keeps the plugin's pale "
                          "lavender (the old path), which lowered the contrast of every silhouette against the background "
                          "and so moved which Harris corners pass the detector's quality level (relative to the strongest).")
    planes_last: bool = Field(
        False, description="Draw the floor and the table after the robot and the objects (visual-only bodies created last), so the depth "
                           "test rejects their hidden fragments before shading: the same pixels, ~1.4x cheaper captures (TinyRenderer only: "
                           "ignored under EGL). Off by default: "
                           "the extra bodies join the physics world and perturb contacts by ~1e-16, so runs are not bit-identical "
                           "to the old path (false).")
    plane_tile_m: float = Field(
        0.25, ge=0, description="Split the faces of the floor and table boxes into tiles of at most this edge, m, so no triangle's "
                                "screen bounding box spans the image; 0 keeps one box per part (the old path). Same pixels.")
    robot_mesh_cell_m: float = Field(
        0.0, ge=0, description="Draw the robot's visual meshes simplified by vertex clustering on a grid of this cell, m (collision "
                                 "geometry untouched); 0 draws pybullet_data's full meshes (~15k triangles per arm, the old path).")
    worker: bool = Field(
        True, description="Draw the stereo pair in a render process beside the simulation (its own pybullet client "
                          "mirroring the scene's visual bodies, started at the first drawing): at latency_frames >= 1 it is "
                          "fed the poses at each exposure, so a capture is drawn on the other core while physics and control "
                          "go on and handed over one camera period later; at 0 (and for the viewer's images) it draws the "
                          "right camera while the simulation draws the left. The same images as false, drawn in the "
                          "simulation's process (the old path). make run, main-thread CPU (loaded): TinyRenderer "
                          "getCameraImage 11.5 -> 6.5 s, EGL 1.35 -> 0.46 s with its waits for llvmpipe (README, make "
                          "run, session 7).")
    worker_reuse: bool = Field(
        True, description="Keep the render process when a simulation closes and build the next simulation's scene in it "
                          "(a fresh client in the same interpreter: a study's worker runs its episodes one after the "
                          "other), instead of starting an interpreter per simulation and waiting for it to exit at the "
                          "end: the same images; the start-up it saves (imports ~1.5-2.6 s CPU, on the other core) and "
                          "the wait at the end are in README, Rendering. False: a process per simulation (the old path).")
    worker_prestart: bool = Field(
        True, description="With worker_reuse, start the render process's interpreter when the simulation is built if "
                          "none is left over (it loads its modules on the other core during the build; the scene is "
                          "still built at the first drawing, a simulation that never draws builds none): the first "
                          "captures of a process's first run draw the right camera there sooner. False starts it at "
                          "the first drawing (the old path). The same images.")
    worker_prebuild: bool = Field(
        True, description="With worker_reuse and worker_prestart, a tree run (xperience run, a study's episode) has the render "
                          "process build its scene as soon as the simulation is built, while the tree is set up, instead of at "
                          "the first drawing: the first captures' right images are drawn there too (explore drew 7 of its "
                          "first 21 pairs wholly in the simulation's process without it). The same images; false: built at "
                          "the first drawing (the old path). Simulations outside a tree run (benches, coaching) are unchanged.")
    worker_prefetch_frames: int = Field(
        2, ge=0, le=30, description="With the worker, draw each exposure ahead while the tree captured within this many "
                                    "camera periods (beyond latency_frames + 1) in simulated time; otherwise a capture "
                                    "asks for its frame and waits. Changes only speed, never the images. Frames.")
    noise: Literal["table", "float"] = Field(
        "float", description="Pixel noise: 'table' draws 16 random bits per channel through the rounded normal quantile table "
                             "(same distribution as 'float', 19.6 -> 4.5 ms CPU a 640x480 image, a different realisation); "
                             "'float' rounds float32 normal samples (the old path).")
    noise_prefetch: bool = Field(
        True, description="With 'float' noise, draw the next stereo pair's normal samples on a background thread while "
                          "the simulation goes on (numpy draws them without the interpreter lock): the same samples in "
                          "the same order, so the same pixels; the main thread only adds them (320x240: ~2.4 -> ~0.5 ms "
                          "CPU an image, README, Rendering). False draws them at the capture (the old path).")
    noise_ahead_images: int = Field(
        4, ge=0, le=16, description="With noise_prefetch, keep this many images' noise drawn ahead, one draw per image queued "
                                    "on the background thread in the generator's order (the same samples, so the same "
                                    "pixels): a capture waits only for its own images' draws (the left image's is ready "
                                    "before the right's) and a burst of captures takes from the stock; 0 draws a whole "
                                    "pair after the pair was taken (the old path). 640x480: ~12 ms CPU an image on this "
                                    "machine (README, issue 16's performance section).")


class StereoRig(_Model):
    """The rectified stereo pair on the head (the seed's Karlsruhe head has a 9 cm baseline)."""

    baseline: float = Field(0.09, gt=0, le=0.5, description="Distance between the optical centres, m.")
    width_px: int = Field(320, ge=32, le=1920, description="Image width, px.")
    height_px: int = Field(240, ge=24, le=1440, description="Image height, px.")
    fovy_deg: float = Field(50.0, gt=5, lt=150, description="Vertical field of view, degrees.")
    pixel_noise_std: float = Field(2.0, ge=0, le=64, description="Gaussian pixel noise, grey levels (0-255).")
    near: float = Field(0.05, gt=0, description="Near clipping distance, m.")
    far: float = Field(5.0, gt=0, description="Far clipping distance, m.")
    jpeg_quality: int = Field(85, ge=10, le=100, description="JPEG quality of the recorded images.")
    viewer_hz: float = Field(
        1.0, ge=0, le=30, description="While the tree takes no picture (a push, a reach), the recording still gets a fresh "
        "image of both cameras this often in simulated time: rendered for the viewer only, noise-free, never seen by the "
        "robot (0: none), Hz.")
    viewer_scale: float = Field(
        0.5, gt=0, le=1, description="The viewer-only images (viewer_hz) are drawn at this fraction of width_px x "
        "height_px, with the same field of view (their pinhole scaled alike): only the recording shows them, and on "
        "llvmpipe a 640x480 pair costs about 4 times a 320x240 one. 1 draws them at the cameras' size (the old path).")
    camera_hz: float = Field(
        30.0, gt=0, le=1000, description="Frame rate of the cameras (the seed's 30 Hz): they expose at multiples of "
        "1/camera_hz of simulated time, Hz.")
    latency_frames: int = Field(
        0, ge=0, le=10, description="A capture hands over the newest frame exposed at least this many camera periods "
        "ago (the robot's camera, transfer and processing take one period: the seed's 30 Hz loop); 0 renders the "
        "scene as it is at the call (the old path). Frames.")
    render: Render = Field(Render(), description="Rendering speed choices (robot.stereo.render.*).")

    @model_validator(mode="after")
    def _near_far(self) -> "StereoRig":
        if self.near >= self.far:
            raise ValueError("near must be below far")
        return self


class Head(_Model):
    pan_deg: float = Field(0.0, ge=-90, le=90, description="Initial pan, degrees (positive: to the left).")
    tilt_deg: float = Field(35.0, ge=-30, le=75, description="Initial tilt, degrees (positive: down).")


class WristSensor(_Model):
    """Noise and bias of the wrist force/torque sensors (the simulator's readings are exact)."""

    force_noise_std: float = Field(0.2, ge=0, description="Force noise, N (standard deviation).")
    torque_noise_std: float = Field(0.01, ge=0, description="Moment noise, N m (standard deviation).")
    force_bias: Bias3 = Field((0.0, 0.0, 0.0), description="Constant force bias, N.")
    torque_bias: Bias3 = Field((0.0, 0.0, 0.0), description="Constant moment bias, N m.")


class Robot(_Model):
    urdf: str = Field(
        "robots/xperience_upper_body.urdf", min_length=1, max_length=MAX_STRING,
        description="Robot model, relative to the world file (else to the shipped worlds/ folder), or absolute.",
    )
    home_left: Posture = Field(
        (-0.94, 1.56, 0.76, -1.77, 0.92, 1.68, 0.0), description="Initial left-arm joint angles, rad (palm down above the table, elbow out)."
    )
    home_right: Posture = Field(
        (0.94, 1.56, -0.76, -1.77, -0.92, 1.68, 0.0), description="Initial right-arm joint angles, rad (mirror of the left)."
    )
    head: Head = Head()
    stereo: StereoRig = StereoRig()
    wrist: WristSensor = WristSensor()


class Table(_Model):
    position: Vec2 = Field((0.62, 0.0), description="Centre of the table top in the base frame (x, y), m.")
    size: TableSize = Field((0.6, 1.0), description="Table top extent along x and y, m.")
    height: float = Field(0.72, gt=0.2, lt=1.5, description="Height of the table top above the floor, m.")
    thickness: float = Field(0.04, ge=0.005, lt=0.3, description="Thickness of the table top, m.")
    color: Colour = Field((0.55, 0.42, 0.3), description="Plain RGB colour of the top.")
    friction: float = Field(0.6, ge=0, le=3, description="Coulomb friction coefficient.")


class Texture(_Model):
    seed: int | None = Field(None, ge=0, description="Texture seed; default derived from the world seed and the object's index.")
    shapes: int = Field(220, ge=0, le=2000, description="Random ellipses, rectangles and lines drawn on the texture.")
    text_lines: int = Field(4, ge=0, le=50, description="Lines of random text drawn on the texture.")


class _Object(_Model):
    name: str = Field(
        min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_\-]+$", description="Unique name (letters, digits, _ and -)."
    )
    position: Vec2 = Field(description="Centre of the object's footprint on the table (x, y), m.")
    yaw_deg: float = Field(0.0, ge=-360, le=360, description="Rotation about the vertical, degrees.")
    mass: float = Field(0.3, ge=0.001, le=20, description="Mass, kg (1 g to 20 kg: what the arms can push and the solver keeps stable).")
    friction: float = Field(0.5, ge=0, le=3, description="Coulomb friction coefficient.")
    color: Colour = Field((0.8, 0.8, 0.8), description="Base RGB colour of the texture.")
    texture: Texture = Texture()


class BoxObject(_Object):
    shape: Literal["box"] = Field(description="`box` or `cylinder`; picks the fields below.")
    size: ObjectSize = Field(description="Extent along the object's x, y and z axes, m.")

    @property
    def height(self) -> float:
        return self.size[2]

    def footprint(self) -> tuple[str, tuple[float, float], tuple[float, ...], float]:
        """(``box``, centre (x, y) m, half extents (2,) m, yaw rad): the object's outline on the table."""
        return "box", self.position, (self.size[0] / 2, self.size[1] / 2), math.radians(self.yaw_deg)


class CylinderObject(_Object):
    shape: Literal["cylinder"] = Field(description="`box` or `cylinder`; picks the fields below.")
    radius: float = Field(ge=0.005, le=0.5, description="Radius, m.")
    height: float = Field(ge=0.005, le=1.0, description="Height, m.")

    def footprint(self) -> tuple[str, tuple[float, float], tuple[float, ...], float]:
        """(``circle``, centre (x, y) m, (radius,) m, 0): the object's outline on the table."""
        return "circle", self.position, (self.radius,), 0.0


SceneObject = Annotated[Union[BoxObject, CylinderObject], Field(discriminator="shape")]


class Task(_Model):
    name: Literal["look", "carry", "guide", "reach", "explore", "recognize"] = Field("look", description="Which task tree runs: " + ", ".join(TASKS) + ".")


class MobileBase(_Model):
    """The planar holonomic base of ``robots/xperience_mobile.urdf`` (velocity-servoed x, y, yaw joints)."""

    max_speed_m_s: float = Field(1.5, gt=0, le=5, description="Hardware limit of the base's planar speed, m/s.")
    max_yaw_rate_rad_s: float = Field(1.5, gt=0, le=10, description="Hardware limit of the base's yaw rate, rad/s.")
    motor_force_n: float = Field(5000.0, gt=0, description="Force of the x and y velocity servos, N.")
    motor_torque_nm: float = Field(3000.0, gt=0, description="Torque of the yaw velocity servo, N m.")
    waist_max_velocity_rad_s: float = Field(1.0, gt=0, le=5, description="Speed limit of the torso_yaw position servo, rad/s.")
    waist_max_torque_nm: float = Field(500.0, gt=0, description="Torque limit of the torso_yaw position servo, N m.")


class CarriedObject(_Model):
    """The long object carried with the partner: a plank held by both hands at its near end."""

    length_m: float = Field(1.2, ge=0.5, le=3.0, description="Length along the robot's forward axis, m.")
    width_m: float = Field(0.5, ge=0.1, le=1.0, description="Width across, m (the hands hold its near corners).")
    thickness_m: float = Field(0.03, gt=0, le=0.2, description="Thickness, m.")
    mass: float = Field(4.0, gt=0, le=20, description="Mass, kg.")
    grip_limit_n: float = Field(
        400.0, gt=0, description="Force between a hand and the object beyond which the grasp slips: the object drops, N."
    )
    color: Colour = Field((0.72, 0.55, 0.35), description="Plain RGB colour.")
    mode: Literal["predictive", "follower"] = Field(
        "predictive", description="`follower` (the partner always leads) or `predictive` (the robot leads when it can predict the partner)."
    )


class PathSegment(_Model):
    """One piece of the partner's intended path; ``kind`` picks which fields matter."""

    kind: Literal["straight", "turn", "stop"] = Field(description="`straight`, `turn` (an arc) or `stop` (stand still).")
    distance_m: float = Field(1.0, gt=0, le=100, description="Length of a straight segment, m.")
    speed_m_s: float = Field(0.6, gt=0, le=2.0, description="Walking speed on a straight or turn segment, m/s.")
    angle_deg: float = Field(90.0, ge=-360, le=360, description="Heading change of a turn, degrees (positive: to the left).")
    radius_m: float = Field(1.5, gt=0.2, le=50, description="Radius of a turn, m.")
    duration_s: float = Field(1.0, gt=0, le=60, description="Duration of a stop, s.")


class Partner(_Model):
    """The simulated partner: a compliant body whose hand pulls the object's far end towards its intended path."""

    stiffness_n_m: float = Field(400.0, gt=0, description="Horizontal pull per metre of lag behind the intended path, N/m.")
    damping_ns_m: float = Field(60.0, ge=0, description="Horizontal damping of the hand's velocity error, N s/m.")
    vertical_stiffness_n_m: float = Field(2000.0, gt=0, description="Vertical stiffness holding its end at the start height, N/m.")
    vertical_damping_ns_m: float = Field(150.0, ge=0, description="Vertical damping, N s/m.")
    max_force_n: float = Field(300.0, gt=0, description="Strongest pull the partner exerts, N.")
    accel_m_s2: float = Field(0.8, gt=0, le=5, description="Acceleration and deceleration between segment speeds, m/s^2.")
    start_s: float = Field(2.0, ge=0, le=60, description="Time the partner stands still before walking, s.")
    grip_from_end_m: float = Field(0.05, ge=0, le=0.5, description="Partner's grip from the object's far end, m.")
    path: tuple[PathSegment, ...] = Field(
        (PathSegment(kind="straight"),), min_length=1, max_length=64, description="`[[partner.path]]` segments, walked in order."
    )


class GuidePush(_Model):
    """A force a coach applies to a hand over a time window (whole-body guiding)."""

    hand: Literal["left", "right", "both"] = Field(description="Which palm is pushed (`both`: each gets the force).")
    start_s: float = Field(ge=0, le=3600, description="Start of the push, s.")
    duration_s: float = Field(gt=0, le=600, description="Duration, s.")
    force_n: Force3 = Field(description="Force in the odometry frame (x forward at the start, y left, z up), N.")


class Guide(_Model):
    """Whole-body kinesthetic guiding: scripted coach forces on the hands."""

    pushes: tuple[GuidePush, ...] = Field(min_length=1, max_length=64, description="`[[guide.pushes]]`, applied in time order.")


class PushEvent(_Model):
    """A person's hand pushing the arm: a sphere that appears beside a robot link and moves along a line.

    At ``start_s`` the sphere is placed at the link's position plus ``offset_m`` (base frame), moves
    by ``displacement_m`` over ``duration_s`` (minimum-jerk), then withdraws ``retreat_m`` against the
    push direction over ``retreat_s`` and leaves the scene. It is held on its path by a constraint of
    at most ``max_force_n`` (the person's strength), so the contact force it meets is measured.
    """

    kind: Literal["push"] = Field(description="`push` or `move_object`; picks the fields below.")
    start_s: float = Field(ge=0, le=3600, description="Start of the push, s.")
    duration_s: float = Field(gt=0, le=60, description="Duration of the pushing motion, s.")
    link: str = Field("right_palm", min_length=1, max_length=MAX_NAME, description="Robot link the push starts beside (URDF name).")
    offset_m: Offset3 = Field((0.0, -0.1, 0.0), description="Start of the sphere's centre relative to the link, base frame, m.")
    displacement_m: Offset3 = Field(description="Motion of the sphere over the push, base frame, m.")
    radius_m: float = Field(0.035, gt=0.005, le=0.2, description="Radius of the pushing sphere, m.")
    max_force_n: float = Field(200.0, gt=0, le=2000, description="Strongest force the person's hand exerts on its path, N.")
    stiffness_n_m: float = Field(5000.0, gt=0, description="Contact stiffness of the person's hand (soft tissue), N/m.")
    damping_ns_m: float = Field(100.0, ge=0, description="Contact damping of the person's hand, N s/m.")
    retreat_m: float = Field(0.12, ge=0, le=1, description="Withdrawal against the push direction after the push, m.")
    retreat_s: float = Field(0.3, gt=0, le=10, description="Duration of the withdrawal, s.")


class MoveObjectEvent(_Model):
    """An object slid over the table by a scripted hand (kinematically), e.g. while the arm reaches for it."""

    kind: Literal["move_object"] = Field(description="`push` or `move_object`; picks the fields below.")
    object: str = Field(min_length=1, max_length=64, description="Name of the object moved.")
    start_s: float = Field(ge=0, le=3600, description="Start of the motion, s.")
    duration_s: float = Field(gt=0, le=60, description="Duration of the motion (minimum-jerk), s.")
    displacement_m: Vec2 = Field(description="Planar displacement (x, y), m.")


Event = Annotated[Union[PushEvent, MoveObjectEvent], Field(discriminator="kind")]


class Run(_Model):
    max_sim_s: float = Field(20.0, gt=0, le=3600, description="Simulated-time limit, s.")
    tick_hz: float = Field(30.0, gt=0, le=1000, description="Behaviour-tree tick rate (the seed's camera rate), Hz.")


class World(_Model):
    """A whole world file."""

    description: str = Field(min_length=1, max_length=200, description="One line shown by `xperience worlds`.")
    seed: int = Field(0, ge=0, lt=2**32, description="Seeds textures, sensor noise and every random choice.")
    run: Run = Run()
    task: Task = Task()
    robot: Robot = Robot()
    table: Table = Table()
    floor_color: Colour = Field((0.75, 0.75, 0.78), description="Plain RGB colour of the floor.")
    objects: tuple[SceneObject, ...] = Field((), max_length=32, description="`[[objects]]` tables: the unknown objects on the table.")
    base: MobileBase = MobileBase()
    carry: CarriedObject | None = None
    partner: Partner | None = None
    guide: Guide | None = None
    events: tuple[Event, ...] = Field((), max_length=64, description="`[[events]]`: scripted pushes and object motions.")
    params: Params = Params()  # every tunable, see app/params.py

    @model_validator(mode="after")
    def _scene_consistent(self) -> "World":
        names = [obj.name for obj in self.objects]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"objects: duplicate name {duplicates[0]!r}")
        half = (self.table.size[0] / 2, self.table.size[1] / 2)
        for index, obj in enumerate(self.objects):
            dx = obj.position[0] - self.table.position[0]
            dy = obj.position[1] - self.table.position[1]
            if abs(dx) > half[0] or abs(dy) > half[1]:
                raise ValueError(f"objects[{index}].position: ({obj.position[0]}, {obj.position[1]}) is off the table top")
            reach_x, reach_y = _footprint_extent(obj.footprint())
            if abs(dx) + reach_x > half[0] + OVERLAP_TOLERANCE_M or abs(dy) + reach_y > half[1] + OVERLAP_TOLERANCE_M:
                raise ValueError(f"objects[{index}] ({obj.name}): overhangs the table top (it must stand on it whole)")
        for i, first in enumerate(self.objects):
            for j in range(i + 1, len(self.objects)):
                if _footprints_overlap(first.footprint(), self.objects[j].footprint()):
                    raise ValueError(f"objects[{j}] ({self.objects[j].name}): overlaps objects[{i}] ({first.name}) at the start")
        if self.task.name in OBJECT_TASKS and not self.objects:
            raise ValueError(f"objects: task {self.task.name} needs an object on the table ([[objects]])")
        if self.task.name == "carry":
            for section in ("carry", "partner"):
                if getattr(self, section) is None:
                    raise ValueError(f"{section}: task carry needs a [{section}] section")
        if self.task.name == "guide" and self.guide is None:
            raise ValueError("guide: task guide needs a [guide] section with [[guide.pushes]]")
        for index, event in enumerate(self.events):
            if event.kind == "move_object" and event.object not in names:
                raise ValueError(f"events[{index}].object: no object named {event.object!r}")
        if self.params.control.control_hz < self.run.tick_hz:
            raise ValueError("params.control.control_hz: must not be below run.tick_hz")
        return self


Footprint = tuple[str, tuple[float, float], tuple[float, ...], float]


def _corners(footprint: Footprint) -> list[tuple[float, float]]:
    """The four corners (x, y) of a box footprint, m."""
    _, (x, y), (hx, hy), yaw = footprint
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]


def _footprint_extent(footprint: Footprint) -> tuple[float, float]:
    """Half extents (x, y) of the footprint's axis-aligned bounding box, m."""
    kind, (x, y), size, _ = footprint
    if kind == "circle":
        return size[0], size[0]
    corners = _corners(footprint)
    return max(abs(cx - x) for cx, _ in corners), max(abs(cy - y) for _, cy in corners)


def _box_axes(footprint: Footprint) -> list[tuple[float, float]]:
    yaw = footprint[3]
    return [(math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))]


def _footprints_overlap(a: Footprint, b: Footprint) -> bool:
    """Whether two footprints interpenetrate by more than ``OVERLAP_TOLERANCE_M`` (separating axes; circles exactly)."""
    if a[0] == "circle" and b[0] == "circle":
        return math.dist(a[1], b[1]) < a[2][0] + b[2][0] - OVERLAP_TOLERANCE_M
    if a[0] == "circle":
        a, b = b, a
    if b[0] == "circle":  # box a, circle b: the box's point nearest the circle's centre, in the box frame
        (x, y), (hx, hy), yaw = a[1], a[2], a[3]
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = c * (b[1][0] - x) + s * (b[1][1] - y), -s * (b[1][0] - x) + c * (b[1][1] - y)
        nearest = (min(max(u, -hx), hx), min(max(v, -hy), hy))
        return math.dist((u, v), nearest) < b[2][0] - OVERLAP_TOLERANCE_M
    corners_a, corners_b = _corners(a), _corners(b)
    for ax, ay in _box_axes(a) + _box_axes(b):
        pa = [ax * px + ay * py for px, py in corners_a]
        pb = [ax * px + ay * py for px, py in corners_b]
        if min(max(pa), max(pb)) - max(min(pa), min(pb)) <= OVERLAP_TOLERANCE_M:
            return False  # a separating axis
    return True


def _format_location(location: tuple[Any, ...]) -> str:
    text = ""
    for part in location:
        if isinstance(part, int):
            text += f"[{part}]"
        elif part in ("box", "cylinder", "push", "move_object") or str(part).startswith(("function-", "tagged-union")):
            continue  # discriminator tags and validator wrappers are not fields
        else:
            text += ("." if text else "") + str(part)
    return text or "(top level)"


def _format_error(error: dict[str, Any]) -> str:
    location = _format_location(tuple(error.get("loc", ())))
    kind = error.get("type", "")
    message = str(error.get("msg", "invalid"))
    if kind == "extra_forbidden":
        return f"{location}: unknown key"
    if kind == "missing":
        return f"{location}: required key is missing"
    if kind in ("union_tag_invalid", "union_tag_not_found") and location.startswith("events"):
        return f"{location}.kind: expected 'push' or 'move_object'"
    if kind == "union_tag_invalid":
        tag = error.get("ctx", {}).get("tag", "?")
        return f"{location}.shape: unknown shape {tag!r}, expected 'box' or 'cylinder'"
    if kind == "union_tag_not_found":
        return f"{location}.shape: required key is missing ('box' or 'cylinder')"
    if kind == "literal_error" and location.endswith("task.name"):
        return f"{location}: unknown task {error.get('input')!r}, expected one of {', '.join(TASKS)}"
    if kind == "finite_number":
        return f"{location}: expected a finite number, got {error.get('input')!r}"
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix) :]
    # A model validator's message already starts with the field it names.
    if location == "(top level)" and ":" in message:
        return message
    return f"{location}: {message[:1].lower()}{message[1:]}"


def _flat_types(annotation: Any) -> set[Any]:
    """Every type named anywhere in ``annotation`` (through Annotated, unions, tuples, Optional)."""
    found = {annotation}
    for arg in typing.get_args(annotation):
        found |= _flat_types(arg)
    origin = typing.get_origin(annotation)
    if origin is not None:
        found.add(origin)
    return found


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    return [t for t in _flat_types(annotation) if isinstance(t, type) and issubclass(t, BaseModel)]


def _check_document(value: Any, models: list[type[BaseModel]], annotation: Any, location: str, depth: int = 0) -> None:
    """What pydantic would let through or choke on: nesting beyond ``MAX_DEPTH``, strings longer than
    ``MAX_STRING``, and booleans where the schema wants a number (pydantic reads ``true`` as 1.0).

    ``models`` are the schema models ``value`` may be (a table), ``annotation`` the type of a scalar
    or array; ValueError naming ``location``.
    """
    where = location or "(top level)"
    if depth > MAX_DEPTH:
        raise ValueError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, str):
        if len(value) > MAX_STRING:
            raise ValueError(f"{where}: longer than {MAX_STRING} characters")
    elif isinstance(value, bool):
        types = _flat_types(annotation)
        if bool not in types and Any not in types:
            raise ValueError(f"{where}: expected a number, got the boolean {str(value).lower()}")
    elif isinstance(value, dict):
        for key, item in value.items():
            fields = [m.model_fields[key] for m in models if isinstance(key, str) and key in m.model_fields]
            inner = Union[tuple(f.annotation for f in fields)] if fields else Any  # unknown keys: pydantic names them
            _check_document(item, [m for f in fields for m in _models_in(f.annotation)], inner,
                            f"{location}.{key}" if location else str(key), depth + 1)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _check_document(item, models, annotation, f"{location}[{index}]", depth + 1)


def with_stereo(world: World, **updates: Any) -> World:
    """``world`` with ``robot.stereo`` fields replaced (e.g. ``latency_frames=0`` for a scripted still capture)."""
    stereo = StereoRig.model_validate({**world.robot.stereo.model_dump(), **updates})
    return world.model_copy(update={"robot": world.robot.model_copy(update={"stereo": stereo})})


def parse_world(data: dict[str, Any], source: str = "<world>") -> World:
    """Validate a parsed TOML document; raise :class:`WorldFileError` with a one-line message."""
    try:
        _check_document(data, [World], World, "")
        return World.model_validate(data)
    except ValidationError as error:
        errors = error.errors()
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise WorldFileError(f"{source}: {_format_error(errors[0])}{more}") from None
    except ValueError as error:
        raise WorldFileError(f"{source}: {error}") from None
    except RecursionError:
        raise WorldFileError(f"{source}: nested too deeply") from None


def _check_path_length(path: str, what: str) -> None:
    """ValueError when ``path`` or one of its parts is longer than the file system takes."""
    if len(path) > MAX_STRING or any(len(part) > MAX_NAME for part in path.split("/")):
        raise ValueError(f"{what}: path too long (at most {MAX_STRING} characters, {MAX_NAME} per part)")


def _read_bounded(path: Path, what: str) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``MAX_FILE_BYTES``; ValueError otherwise."""
    try:
        if not path.is_file():
            raise ValueError(f"{what}: no such file")
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ValueError(f"{what}: larger than {MAX_FILE_BYTES // 2**20} MiB")
        return path.read_bytes()
    except OSError as error:
        raise ValueError(f"{what}: cannot read it ({error.strerror or error})") from None


def urdf_names(text: bytes, what: str) -> tuple[set[str], set[str]]:
    """(joint names, link names that are a joint's child) of a URDF document; ValueError if it is none.

    Only a joint's child link gets a link index in PyBullet (the root link has none), so these
    are the links an event can name.
    """
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ValueError(f"{what}: not a URDF file (XML error: {error})") from None
    if root.tag != "robot":
        raise ValueError(f"{what}: not a URDF file (its root element is <{root.tag}>, not <robot>)")
    joints = {j.get("name", "") for j in root.findall("joint")}
    children = {c.get("link", "") for c in root.findall("joint/child")}
    return joints, children


def check_robot(world: World, urdf: Path) -> None:
    """The robot model parses and has every joint and link the world's task and events use; ValueError naming the first missing one."""
    joints, links = urdf_names(_read_bounded(urdf, f"robot.urdf ({urdf})"), f"robot.urdf ({urdf})")
    needed = REQUIRED_JOINTS + (MOBILE_JOINTS if world.task.name in MOBILE_TASKS else ())
    missing = [name for name in needed if name not in joints]
    if missing and world.task.name in MOBILE_TASKS and all(name in joints for name in REQUIRED_JOINTS):
        raise ValueError(
            f"robot.urdf: task {world.task.name} needs the robot on its mobile base "
            f"(robots/xperience_mobile.urdf), got {world.robot.urdf}"
        )
    if missing:
        raise ValueError(f"robot.urdf: {urdf} lacks the joint {missing[0]!r} (and {len(missing) - 1} more)"
                         if len(missing) > 1 else f"robot.urdf: {urdf} lacks the joint {missing[0]!r}")
    for name in REQUIRED_LINKS:
        if name not in links:
            raise ValueError(f"robot.urdf: {urdf} lacks the link {name!r}")
    for index, event in enumerate(world.events):
        if event.kind == "push" and event.link not in links:
            raise ValueError(f"events[{index}].link: the robot has no (movable) link {event.link!r}")


def load_world(path: str | Path) -> World:
    """Read and validate a world file: its schema, then the robot model it names.

    Raises
    ------
    WorldFileError
        If the file is missing, is not TOML, does not match the schema or names a robot model that
        is not one (every case a one-line message naming the file, the field and the reason).
    """
    path = Path(path)
    source = str(path)
    if len(source) > 2 * MAX_STRING:
        source = source[:MAX_STRING] + "..."
    try:
        _check_path_length(str(path), "world file")
        raw = _read_bounded(path, "world file")
    except ValueError as error:
        reason = str(error).removeprefix("world file: ")
        raise WorldFileError(f"{source}: {'no such world file' if reason == 'no such file' else reason}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise WorldFileError(f"{source}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as error:
        raise WorldFileError(f"{source}: invalid TOML: {error}") from None
    except RecursionError:
        raise WorldFileError(f"{source}: invalid TOML: nested too deeply") from None
    world = parse_world(data, source)
    try:
        _check_path_length(world.robot.urdf, "robot.urdf")
        check_robot(world, robot_urdf_path(world, path))
    except ValueError as error:
        raise WorldFileError(f"{source}: {error}") from None
    return world


def robot_urdf_path(world: World, world_path: str | Path) -> Path:
    """The robot model's path: absolute, or relative to the world file's folder, else to the shipped ``worlds/``.

    The fallback lets a world file kept anywhere use the shipped robots (``robots/...``).
    """
    beside = (Path(world_path).resolve().parent / world.robot.urdf).resolve()
    if beside.exists() or os.path.isabs(world.robot.urdf):
        return beside
    shipped = (WORLDS_DIR / world.robot.urdf).resolve()
    return shipped if shipped.exists() else beside


def shipped_worlds() -> list[tuple[Path, str]]:
    """(path, description) of every world under ``worlds/``, sorted by name; unreadable files are listed with their error."""
    listing = []
    for path in sorted(WORLDS_DIR.glob("*.toml")):
        try:
            listing.append((path, load_world(path).description))
        except WorldFileError as error:
            listing.append((path, f"INVALID: {error}"))
    return listing
