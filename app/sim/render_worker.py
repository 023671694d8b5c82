"""Perception beside control: a render process that draws the stereo pair while physics and control go on.

With ``robot.stereo.render.worker`` on and ``latency_frames >= 1``, :class:`app.sim.robot.SimStereo` hands
the scene's poses at each exposure (:class:`app.sim.robot.BodyPose`: base poses and joint states) to a
:class:`RenderWorker`: a child process with its own pybullet DIRECT client holding a mirror of the
scene's visual bodies (the same world, seed and rasteriser, built by :func:`app.sim.scene.build_scene`).
The child draws both cameras of that exposure on the machine's other core while the parent steps
physics and control through the camera period; the capture that hands the frame over (one period
later) collects the images.

Determinism: an exposure's images depend only on its poses, never on which process drew them or
when, so a run's outcome does not depend on the wall clock. Which exposures are drawn ahead
(:meth:`RenderWorker.prefetch`) depends on the simulated capture pattern and on whether the child is
idle, and only changes speed: a capture whose frame was not drawn ahead asks for it and waits, in
simulated time nothing happens meanwhile. The parent's pixel noise is added after the hand-over, from
the run's own random stream.

At ``latency_frames = 0`` (a capture shows the scene as it is at the call) and for the recording's viewer images,
the two cameras are drawn side by side instead (:meth:`RenderWorker.start_camera`): the child draws the right camera
from the poses of the moment while the parent draws the left, so a capture costs one camera's drawing in wall time,
with the same images.

With ``render.worker_reuse`` a closed simulation leaves its child (its scene dropped) for the next simulation of the
process, which builds its own scene in a fresh client there: a study's worker starts one interpreter, not one per
episode, and nobody waits for a child to exit. With ``render.worker_prestart`` the interpreter is started when the
simulation is built if none is left over (its scene still waits for the first drawing).

Bodies created after the scene (a pusher sphere, a coach's marker) are mirrored when they are
single-link bodies of primitive shapes (their colour; a texture is not mirrored) (:func:`mirror_shapes`); an exposure that holds any
other new body is drawn in the parent (:meth:`RenderWorker.can_draw` False), so what the cameras see
never depends on the worker.
"""

from __future__ import annotations

import atexit
import multiprocessing.connection
import socket
import subprocess
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from app.sim.kinematics import UrdfKinematics
from app.sim.render import forget_renderer, load_egl_plugin, quiet_stdout
from app.sim.robot import BodyPose, BodyState, SimClock, SimStereo
from app.sim.scene import build_scene
from app.world import World

#: How often a waiting parent looks whether the child is still alive, s (liveness only: no outcome depends on it).
ALIVE_POLL_S = 0.5
#: How long a stopped child may take to exit before it is killed, s.
STOP_GRACE_S = 5.0
#: Render processes kept between simulations of this process (``render.worker_reuse``): at most one waits for its next
#: scene at a time (a process runs its simulations one after the other; a second one at once starts its own child).
SPARE_WORKERS = 1
#: The idle children (process, connection) a closed :class:`RenderWorker` left for the next one, oldest first.
_SPARE: list[tuple[subprocess.Popen, multiprocessing.connection.Connection]] = []
#: pybullet's primitive visual geometries a mirrored late body may have.
_PRIMITIVES = {pb.GEOM_SPHERE, pb.GEOM_BOX, pb.GEOM_CYLINDER, pb.GEOM_CAPSULE}


class RenderWorkerError(RuntimeError):
    """The render worker died or failed (the message is one line)."""


@dataclass(frozen=True)
class MirrorShape:
    """One visual shape of a late body: geometry kind, dimensions (pybullet's ``getVisualShapeData`` fields), frame, colour."""

    kind: int
    dimensions: tuple[float, ...]
    position: tuple[float, ...]  # (3,) m, in the body's base frame
    orientation: tuple[float, ...]  # (4,) quaternion x, y, z, w
    rgba: tuple[float, ...]


#: The cameras a drawing may ask for.
CAMERAS = ("left", "right")


@dataclass(frozen=True)
class Exposure:
    """What the child needs to draw one exposure: its index and every body's pose then; which cameras, at what size
    (width, height) px (None: the rig's)."""

    index: int
    poses: tuple[BodyPose, ...]
    cameras: tuple[str, ...] = CAMERAS
    size_px: tuple[int, int] | None = None


@dataclass(frozen=True)
class Drawn:
    """The child's answer: the cameras' RGB images (h, w, 3) uint8 (None for a camera not asked for) and their poses
    (4, 4) in the base frame."""

    index: int
    left: NDArray[np.uint8] | None
    right: NDArray[np.uint8] | None
    left2base: NDArray[np.float64]
    right2base: NDArray[np.float64]


def mirror_shapes(client: int, body: int) -> tuple[MirrorShape, ...] | None:
    """The visual shapes of a late ``body`` of ``client`` as the child can rebuild them; None where it cannot
    (a body with links or a mesh): such a body's exposures are drawn in the parent. A texture given to a late
    primitive is not mirrored (pybullet does not report it reliably; no late body of the app has one)."""
    if pb.getNumJoints(body, physicsClientId=client) != 0:
        return None
    shapes = []
    # Texture ids are not asked for: pybullet reports none for TinyRenderer's textured bodies and garbage under EGL.
    for data in pb.getVisualShapeData(body, physicsClientId=client):
        kind, dimensions, _, position, orientation, rgba = data[2], data[3], data[4], data[5], data[6], data[7]
        if kind not in _PRIMITIVES:
            return None
        shapes.append(MirrorShape(int(kind), tuple(map(float, dimensions)), tuple(position), tuple(orientation), tuple(rgba)))
    return tuple(shapes)


def _create_mirror(shapes: tuple[MirrorShape, ...], client: int) -> int:
    """A massless, collision-free body of ``shapes`` in ``client``; its id."""
    visuals = []
    for s in shapes:
        size: dict[str, Any]
        if s.kind == pb.GEOM_SPHERE:
            size = {"radius": s.dimensions[0]}
        elif s.kind == pb.GEOM_BOX:
            size = {"halfExtents": [d / 2.0 for d in s.dimensions[:3]]}
        else:  # cylinder, capsule: (length, radius)
            size = {"length": s.dimensions[0], "radius": s.dimensions[1]}
        visuals.append(pb.createVisualShape(s.kind, rgbaColor=list(s.rgba), visualFramePosition=list(s.position),
                                            visualFrameOrientation=list(s.orientation), physicsClientId=client, **size))
    visual = visuals[0] if len(visuals) == 1 else -1
    return pb.createMultiBody(0.0, -1, visual, [0, 0, 0], physicsClientId=client)


class _Mirror:
    """The child's side: a client with the world's scene, posed per exposure and drawn by a :class:`SimStereo`."""

    def __init__(self, world: World, urdf_path: Path, seed: int, renderer: str) -> None:
        self.client = pb.connect(pb.DIRECT)
        # The parent's client got this rasteriser after its probe: the plugin is loaded without another.
        if renderer == "egl" and not load_egl_plugin(self.client):
            raise RenderWorkerError("the render worker could not load the EGL plugin the simulation draws with")
        self.scene = build_scene(world, urdf_path, self.client, seed, renderer)
        self.state = BodyState(self.client, self.scene.robot)
        rig = world.robot.stereo
        self.stereo = SimStereo(self.state, UrdfKinematics(urdf_path), rig, SimClock(world.params.control.control_hz),
                                np.random.default_rng(0), renderer)  # its noise stream is never drawn: the parent adds noise
        self._joints: dict[int, list[int]] = {}
        self._late: dict[int, int] = {}  # parent's body id -> the mirror's
        self._posed: dict[int, BodyPose] = {}  # the mirror's body id -> the pose it stands in (only changes are set)

    def _movable(self, body: int) -> list[int]:
        if body not in self._joints:
            n = pb.getNumJoints(body, physicsClientId=self.client)
            self._joints[body] = [j for j in range(n) if pb.getJointInfo(body, j, physicsClientId=self.client)[2] != pb.JOINT_FIXED]
        return self._joints[body]

    def add(self, body: int, shapes: tuple[MirrorShape, ...]) -> None:
        self._late[body] = _create_mirror(shapes, self.client)

    def remove(self, body: int) -> None:
        mirrored = self._late.pop(body)
        self._posed.pop(mirrored, None)
        pb.removeBody(mirrored, physicsClientId=self.client)

    def draw(self, exposure: Exposure) -> Drawn:
        c = self.client
        for pose in exposure.poses:
            body = self._late.get(pose.body, pose.body)
            was = self._posed.get(body)
            if was is None or (was.position, was.orientation) != (pose.position, pose.orientation):
                pb.resetBasePositionAndOrientation(body, pose.position, pose.orientation, physicsClientId=c)
            for k, (joint, (position, _)) in enumerate(zip(self._movable(body), pose.joints)):
                if was is None or was.joints[k][0] != position:  # only positions are drawn: velocities are not set
                    pb.resetJointState(body, joint, position, physicsClientId=c)
            self._posed[body] = pose
        self.state.invalidate()
        left2base, right2base = self.stereo.camera_poses()
        left, right = (self.stereo.image(pose, exposure.size_px) if camera in exposure.cameras else None
                       for camera, pose in zip(CAMERAS, (left2base, right2base)))
        return Drawn(exposure.index, left, right, left2base, right2base)

    def close(self) -> None:
        with quiet_stdout():
            pb.disconnect(physicsClientId=self.client)
        forget_renderer(self.client)


def _serve(conn: multiprocessing.connection.Connection) -> None:
    """The child's loop: build the mirror from a setup message ``(world JSON, URDF path, seed, rasteriser)``, then
    answer ``("add" | "remove" | "draw", payload)`` messages until ``("stop", None)``, which drops the mirror and waits
    for the next setup (the parent keeps this process for its next simulation: ``render.worker_reuse``), or
    ``("exit", None)`` or the parent's end closing, which end the process."""
    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message[0] == "exit":
            return
        try:
            world_json, urdf_path, seed, renderer = message
            mirror = _Mirror(World.model_validate_json(world_json), Path(urdf_path), seed, renderer)
        except Exception as exc:  # reported to the parent as one line
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
            return
        conn.send(("ready", len(mirror.scene.body_names())))
        try:
            while True:
                try:
                    kind, payload = conn.recv()
                except EOFError:
                    return
                if kind == "exit":
                    return
                if kind == "stop":
                    break
                if kind == "add":
                    mirror.add(*payload)
                elif kind == "remove":
                    mirror.remove(payload)
                elif kind == "draw":
                    conn.send(("drawn", mirror.draw(payload)))
        except Exception as exc:
            conn.send(("error", f"{type(exc).__name__}: {exc} ({traceback.extract_tb(exc.__traceback__)[-1].name})"))
            return
        finally:
            mirror.close()


#: The child's program: this module imported by name (so what it sends unpickles as this module's classes), then served.
_CHILD = ("import sys, multiprocessing.connection as mc; from app.sim.render_worker import _serve; "
          "_serve(mc.Connection(int(sys.argv[1])))")


class RenderWorker:
    """The parent's handle on the render process (see the module docstring).

    Parameters
    ----------
    world : World
        The simulation's world (the child builds the same scene from it).
    urdf_path : Path
        The robot model the simulation loaded.
    seed : int
        The simulation's seed (the object textures the world leaves open derive from it).
    renderer : {'egl', 'tiny'}
        The rasteriser the simulation's client got.
    scene_bodies : set of int
        The body ids of the parent's scene (the child's scene has the same ids: built alike in a fresh client).
    prestart : bool
        With ``reuse``, start an interpreter now when none is left over (it loads its modules while the simulation
        is built and takes this scene at the first drawing, as a left-over one would); False starts it at the first
        drawing (the old path). No scene is built and :attr:`pid` stays None until a drawing.
    reuse : bool
        Take a render process an earlier simulation of this process left (its interpreter and modules loaded: it only
        builds this scene, in a fresh client) and leave it for the next one on :meth:`close`; False starts a fresh
        process and ends it on close (the old path). The images are the same either way.
    """

    def __init__(self, world: World, urdf_path: Path, seed: int, renderer: str, scene_bodies: set[int],
                 reuse: bool = False, prestart: bool = False) -> None:
        self._reuse = reuse
        if reuse and prestart and not any(process.poll() is None for process, _ in _SPARE):
            _SPARE.append(_spawn())  # its interpreter starts beside the simulation's build; the scene waits for a drawing
        self._scene_bodies = frozenset(scene_bodies)
        self._late: set[int] = set()  # late bodies the child mirrors
        self._unsupported: set[int] = set()  # late bodies it cannot
        self._sent: list[int] = []  # exposure indices asked for, oldest first (answers come in this order)
        self._done: dict[int, Drawn] = {}
        self._ready = False
        self._next_ticket = -1  # one-camera drawings (:meth:`start_camera`) are numbered -1, -2, ...: never an exposure's index
        #: Exposures the child drew (ahead or on demand), and those of them a capture handed over.
        self.drawn_count = 0
        self.used_count = 0
        self._setup = (world.model_dump_json(), str(urdf_path), int(seed), renderer)
        # Started at the first drawing asked of it (:meth:`ready`): a simulation that never draws starts no process.
        self._process: subprocess.Popen | None = None
        self._conn: multiprocessing.connection.Connection | None = None

    def _start(self) -> None:
        if self._process is not None:
            return
        while self._reuse and _SPARE:
            process, conn = _SPARE.pop(0)
            if process.poll() is None:
                self._process, self._conn = process, conn
                self._send(self._setup)
                return
            conn.close()
        self._process, self._conn = _spawn()
        self._send(self._setup)

    def ready(self, wait: bool = False) -> bool:
        """Whether the child has built its scene and draws (starting it on the first call); ``wait``: until it has.

        Until then every drawing is made in the simulation's process: the same images, so which process drew a frame
        never changes a run (it depends on the wall clock)."""
        self._start()
        if not self._ready and (wait or self._conn.poll(0) or self._process.poll() is not None):
            self._wait_ready()  # raises if the child died
        return self._ready

    # --- the parent's protocol -----------------------------------------------------------------
    def _receive(self) -> tuple[str, Any]:
        """The child's next message; waits (polling liveness) and raises :class:`RenderWorkerError` if it died."""
        while not self._conn.poll(ALIVE_POLL_S):
            if self._process.poll() is not None:
                raise RenderWorkerError(f"the render worker died (exit code {self._process.poll()}); "
                                        "robot.stereo.render.worker = false draws in the simulation's process")
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            raise RenderWorkerError(f"the render worker died (exit code {self._process.poll()}); "
                                    "robot.stereo.render.worker = false draws in the simulation's process") from None
        if kind == "error":
            raise RenderWorkerError(f"the render worker failed: {payload}")
        return kind, payload

    def _wait_ready(self) -> None:
        if self._ready:
            return
        kind, bodies = self._receive()
        if kind != "ready":
            raise RenderWorkerError(f"the render worker said {kind!r} before it was ready")
        if bodies != len(self._scene_bodies):
            raise RenderWorkerError(f"the render worker's scene has {bodies} bodies, the simulation's {len(self._scene_bodies)}")
        self._ready = True

    def _send(self, message: tuple[str, Any]) -> None:
        try:
            self._conn.send(message)
        except (BrokenPipeError, OSError):
            raise RenderWorkerError(f"the render worker died (exit code {self._process.poll()})") from None

    def _collect(self, block_for: int | None = None) -> None:
        """Take the answers that arrived (without waiting), or wait until exposure ``block_for``'s has."""
        while self._sent and (block_for in self._sent or self._conn.poll(0)):
            kind, drawn = self._receive()
            if kind != "drawn" or drawn.index != self._sent[0]:
                raise RenderWorkerError(f"the render worker answered {kind!r} out of turn")
            self._sent.pop(0)
            self._done[drawn.index] = drawn
            self.drawn_count += drawn.index >= 0  # exposures only, not one-camera drawings

    def can_draw(self, client: int, poses: tuple[BodyPose, ...]) -> bool:
        """Whether the child can draw a scene with ``poses`` (every late body mirrored; mirrors them on the way)."""
        if not self.ready():
            return False
        bodies = {pose.body for pose in poses}
        for body in sorted(bodies - self._scene_bodies - self._late - self._unsupported):
            shapes = mirror_shapes(client, body)
            if shapes is None:
                self._unsupported.add(body)
            else:
                self._wait_ready()
                self._send(("add", (body, shapes)))
                self._late.add(body)
        for body in sorted(self._late - bodies):  # removed since
            self._send(("remove", body))
            self._late.discard(body)
        return not (bodies & self._unsupported) and self._scene_bodies <= bodies

    @property
    def idle(self) -> bool:
        """No exposure is being drawn (answers that arrived are taken first)."""
        if self._ready:
            self._collect()
        return not self._sent

    def request(self, index: int, poses: tuple[BodyPose, ...]) -> None:
        """Have the child draw exposure ``index`` from ``poses`` (call :meth:`can_draw` first); returns at once."""
        if index in self._done or index in self._sent:
            return
        self._wait_ready()
        self._send(("draw", Exposure(index, poses)))
        self._sent.append(index)

    def start_camera(self, poses: tuple[BodyPose, ...], camera: str, size_px: tuple[int, int] | None = None) -> int:
        """Have the child draw one camera (``"left"`` or ``"right"``) of the scene at ``poses`` at ``size_px`` (width, height;
        None: the rig's) while the caller draws the other (call :meth:`can_draw` first); returns at once with a ticket for
        :meth:`finish_camera`. The child draws what this process would: the same image."""
        if camera not in CAMERAS:
            raise ValueError(f"camera: expected one of {CAMERAS}, got {camera!r}")
        self._wait_ready()
        ticket, self._next_ticket = self._next_ticket, self._next_ticket - 1
        self._send(("draw", Exposure(ticket, poses, (camera,), size_px)))
        self._sent.append(ticket)
        return ticket

    def finish_camera(self, ticket: int) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
        """The image (h, w, 3) uint8 and camera pose (4, 4) of :meth:`start_camera`'s ``ticket`` (waits for it)."""
        self._collect(block_for=ticket)
        drawn = self._done.pop(ticket)
        return (drawn.left, drawn.left2base) if drawn.left is not None else (drawn.right, drawn.right2base)

    def drawn(self, index: int, poses: tuple[BodyPose, ...]) -> Drawn:
        """Exposure ``index``'s images: drawn ahead, or asked for now and waited for; older answers are dropped."""
        self.request(index, poses)
        self._collect(block_for=index)
        for old in [k for k in self._done if 0 <= k < index]:
            del self._done[old]
        self.used_count += 1
        return self._done[index]

    def close(self) -> None:
        """Stop the child (it exits when asked or when its end of the socket closes; one still building its scene is
        killed at once). With ``reuse`` a child that drew is left for the next simulation instead (its pending drawings
        collected first, its scene dropped); the process is not waited for."""
        if self._process is None:
            return
        if self._reuse and self._ready and self._process.poll() is None:
            try:
                self._collect(block_for=self._sent[-1] if self._sent else None)
                self._send(("stop", None))
            except RenderWorkerError:
                pass
            else:
                _SPARE.append((self._process, self._conn))
                while len(_SPARE) > SPARE_WORKERS:
                    _end(*_SPARE.pop(0))
                self._process = self._conn = None
                return
        if not self._ready and self._process.poll() is None:
            self._process.kill()
        if self._process.poll() is None:
            try:
                self._conn.send(("exit", None))
            except (BrokenPipeError, OSError):
                pass
            try:
                self._process.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._conn.close()

    @property
    def pid(self) -> int | None:
        """The child's process id (None before it started and after a reusable child was left for the next one)."""
        return None if self._process is None else self._process.pid


def _spawn() -> tuple[subprocess.Popen, multiprocessing.connection.Connection]:
    """A fresh child interpreter (not a fork: no pybullet or GL state is inherited; not multiprocessing's spawn, which
    would re-run the caller's main script) talking over a socket pair; its stdout stays free for the EGL plugin's
    chatter. It waits for a setup message."""
    ours, theirs = socket.socketpair()
    try:
        process = subprocess.Popen([sys.executable, "-c", _CHILD, str(theirs.fileno())], pass_fds=(theirs.fileno(),),
                                   stdin=subprocess.DEVNULL)
    finally:
        theirs.close()
    return process, multiprocessing.connection.Connection(ours.detach())


def _end(process: subprocess.Popen, conn: multiprocessing.connection.Connection) -> None:
    """Tell an idle child to exit, without waiting for it (it also exits when the socket closes)."""
    try:
        conn.send(("exit", None))
    except (BrokenPipeError, OSError):
        pass
    conn.close()


@atexit.register
def _end_spares() -> None:
    while _SPARE:
        _end(*_SPARE.pop(0))
