"""Scripted events of a world file (``[[events]]``): a person's hand pushing the arm, objects slid over the table.

Each event is a callable run by :meth:`app.sim.simulation.Simulation.step` before every physics step
with the simulated time. The pusher is a real rigid sphere held on its scripted path by a fixed
constraint of bounded force (the person's strength), so the arm is moved only through contact, and
the contact force between the sphere and the robot is read from PyBullet's contact points every
step: that is the force on the person's hand (ISO/TS 15066 bounds it at 140 N quasi-static for hands).
Everything here is ground truth: it reaches the summary and the recording, never a behaviour.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
import rerun as rr
from numpy.typing import NDArray

#: Where idle pushers wait, far from everything, m.
PARK_POSITION = (0.0, 6.0, 3.0)
PUSHER_MASS_KG = 0.5
PUSHER_RGBA = (0.95, 0.75, 0.6, 1.0)


def _minimum_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


@dataclass
class PushLog:
    """What one push did: contact onset, peak force, the sphere's path."""

    onset_s: float | None = None
    last_contact_s: float | None = None
    max_force_n: float = 0.0
    path: list[NDArray[np.float64]] = field(default_factory=list)
    link_at_last_contact: NDArray[np.float64] | None = None
    objects_at_last_contact: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    #: (t, link position, {object: position}) every 10 ms from the first contact until AFTER_S after the push.
    trace: list[tuple[float, NDArray[np.float64], dict[str, NDArray[np.float64]]]] = field(default_factory=list)


#: How long after its end a push keeps tracing the pushed link (the arm coasts on after the hand lets go), s.
AFTER_S = 2.0


class Pusher:
    """A :class:`app.world.PushEvent` on the simulator."""

    kind = "push"

    def __init__(self, sim, event) -> None:
        self.sim = sim
        self.event = event
        client = sim.client
        self.client = client
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=event.radius_m, physicsClientId=client)
        visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=event.radius_m, rgbaColor=list(PUSHER_RGBA), physicsClientId=client)
        self.body = pb.createMultiBody(baseMass=PUSHER_MASS_KG, baseCollisionShapeIndex=shape, baseVisualShapeIndex=visual,
                                       basePosition=list(PARK_POSITION), physicsClientId=client)
        pb.changeDynamics(self.body, -1, linearDamping=0.0, angularDamping=0.0, lateralFriction=0.5,
                          contactStiffness=event.stiffness_n_m, contactDamping=event.damping_ns_m, physicsClientId=client)
        self.constraint = pb.createConstraint(self.body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(PARK_POSITION),
                                              physicsClientId=client)
        pb.changeConstraint(self.constraint, list(PARK_POSITION), maxForce=event.max_force_n, physicsClientId=client)
        self._start: NDArray[np.float64] | None = None
        self._robot = sim.scene.robot
        self.log = PushLog()
        self.position = np.array(PARK_POSITION, dtype=float)
        self.contact_force_n = 0.0

    @property
    def end_s(self) -> float:
        return self.event.start_s + self.event.duration_s + self.event.retreat_s

    def _target(self, t: float) -> NDArray[np.float64] | None:
        e = self.event
        if t < e.start_s or t > self.end_s or self._start is None:
            return None
        displacement = np.asarray(e.displacement_m, dtype=float)
        if t <= e.start_s + e.duration_s:
            return self._start + displacement * _minimum_jerk((t - e.start_s) / e.duration_s)
        norm = float(np.linalg.norm(displacement))
        back = -displacement / norm if norm > 0 else np.zeros(3)
        return self._start + displacement + back * e.retreat_m * _minimum_jerk((t - e.start_s - e.duration_s) / e.retreat_s)

    def __call__(self, t: float) -> None:
        e = self.event
        if self._start is None and t >= e.start_s:
            link = self._robot.link_index[e.link]
            if link == -1:
                anchor = np.asarray(pb.getBasePositionAndOrientation(self._robot.body, physicsClientId=self.client)[0])
            else:
                anchor = np.asarray(pb.getLinkState(self._robot.body, link, computeForwardKinematics=True,
                                                    physicsClientId=self.client)[4])
            self._start = anchor + np.asarray(e.offset_m, dtype=float)
            pb.resetBasePositionAndOrientation(self.body, self._start.tolist(), [0, 0, 0, 1], physicsClientId=self.client)
            pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        if self.log.onset_s is not None and t <= self.end_s + AFTER_S and round(t * 1000) % 10 == 0:
            self.log.trace.append((t, self._link_position(), self._object_positions()))
        target = self._target(t)
        if target is None:
            if self._start is not None and t > self.end_s and self.position[1] != PARK_POSITION[1]:
                pb.resetBasePositionAndOrientation(self.body, list(PARK_POSITION), [0, 0, 0, 1], physicsClientId=self.client)
                pb.changeConstraint(self.constraint, list(PARK_POSITION), maxForce=e.max_force_n, physicsClientId=self.client)
                self.position = np.array(PARK_POSITION, dtype=float)
            self.contact_force_n = 0.0
            return
        pb.changeConstraint(self.constraint, target.tolist(), maxForce=e.max_force_n, physicsClientId=self.client)
        self.position = np.asarray(pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0])
        self.log.path.append(self.position.copy())
        # Contact force of the last physics step (the points PyBullet solved for): the force on the person.
        contacts = pb.getContactPoints(bodyA=self.body, bodyB=self._robot.body, physicsClientId=self.client)
        force = float(sum(c[9] for c in contacts))
        self.contact_force_n = force
        if force > 0:
            if self.log.onset_s is None:
                self.log.onset_s = t
            self.log.last_contact_s = t
            self.log.max_force_n = max(self.log.max_force_n, force)
            self.log.link_at_last_contact = self._link_position()
            self.log.objects_at_last_contact = self._object_positions()

    def _link_position(self) -> NDArray[np.float64]:
        link = self._robot.link_index[self.event.link]
        if link == -1:
            return np.asarray(pb.getBasePositionAndOrientation(self._robot.body, physicsClientId=self.client)[0])
        return np.asarray(pb.getLinkState(self._robot.body, link, computeForwardKinematics=True, physicsClientId=self.client)[4])

    def _object_positions(self) -> dict[str, NDArray[np.float64]]:
        return {name: np.asarray(pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[0])
                for name, body in self.sim.scene.objects.items()}

    def log_telemetry(self, recorder) -> None:
        if self.position[1] == PARK_POSITION[1]:
            recorder.stream.log("/world/perturbation/pusher", rr.Clear(recursive=False))
        else:
            recorder.stream.log("/world/perturbation/pusher",
                                rr.Points3D([self.position], radii=[self.event.radius_m], colors=[0xF2BF99FF]))
        recorder.log_scalar("perturbation/contact_force_N", self.contact_force_n)


class ObjectMover:
    """A :class:`app.world.MoveObjectEvent`: the object slides kinematically (minimum-jerk) over its window."""

    kind = "move_object"

    def __init__(self, sim, event) -> None:
        self.sim = sim
        self.event = event
        self.client = sim.client
        self.body = sim.scene.objects[event.object]
        self._start: tuple[NDArray[np.float64], tuple[float, ...]] | None = None
        self.done = False

    def __call__(self, t: float) -> None:
        e = self.event
        if self.done or t < e.start_s:
            return
        if self._start is None:
            position, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
            self._start = (np.asarray(position, dtype=float), orientation)
        start, orientation = self._start
        s = (t - e.start_s) / e.duration_s
        delta = np.array([e.displacement_m[0], e.displacement_m[1], 0.0])
        position = start + delta * _minimum_jerk(s)
        pb.resetBasePositionAndOrientation(self.body, position.tolist(), orientation, physicsClientId=self.client)
        if s >= 1.0:
            pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
            self.done = True
        else:
            speed = delta * 30 * s**2 * (1 - s) ** 2 / e.duration_s
            pb.resetBaseVelocity(self.body, speed.tolist(), [0, 0, 0], physicsClientId=self.client)

    def log_telemetry(self, recorder) -> None:
        pass


class StepTimer:
    """Time between consecutive physics steps (controllers, events and ``stepSimulation``), for the real-time factor.

    ``gaps_us`` is the stepping thread's CPU time per step (what the step costs, whatever else the
    machine runs; the thread's clock, since the pixel noise of the next images is drawn on another
    thread of the process meanwhile), ``wall_gaps_us`` the wall time. The median over a run ignores the gaps in which a tick
    perceives (one in ``control_hz / tick_hz``).
    """

    kind = "timer"

    def __init__(self) -> None:
        self._last: tuple[float, float] | None = None
        self.gaps_us: list[float] = []
        self.wall_gaps_us: list[float] = []

    def __call__(self, t: float) -> None:
        now = (time.thread_time(), time.perf_counter())
        if self._last is not None:
            self.gaps_us.append(1e6 * (now[0] - self._last[0]))
            self.wall_gaps_us.append(1e6 * (now[1] - self._last[1]))
        self._last = now

    def log_telemetry(self, recorder) -> None:
        pass


def build_events(sim, events) -> list:
    """The callables of a world's ``[[events]]`` on ``sim``, in file order, after a :class:`StepTimer`."""
    built: list = [StepTimer()]
    for event in events:
        built.append(Pusher(sim, event) if event.kind == "push" else ObjectMover(sim, event))
    return built


def perturbation_figures(events) -> dict:
    """Ground-truth figures of the pushes: first contact, last contact, peak contact force."""
    pushes = [e for e in events if e.kind == "push"]
    onsets = [p.log.onset_s for p in pushes if p.log.onset_s is not None]
    timers = [e for e in events if e.kind == "timer" and e.gaps_us]
    step_us = float(np.median(timers[0].gaps_us)) if timers else None
    wall_us = float(np.median(timers[0].wall_gaps_us)) if timers else None
    return {
        "physics_step_us_median": None if step_us is None else round(step_us, 2),
        "physics_step_wall_us_median": None if wall_us is None else round(wall_us, 2),
        "pushes": len(pushes),
        "push_onsets_s": [round(v, 4) for v in onsets],
        "push_ends_s": [round(p.log.last_contact_s, 4) for p in pushes if p.log.last_contact_s is not None],
        "max_contact_force_N": round(max((p.log.max_force_n for p in pushes), default=0.0), 3),
        "object_motions": sum(1 for e in events if e.kind == "move_object"),
    }


__all__ = ["Pusher", "ObjectMover", "build_events", "perturbation_figures", "PARK_POSITION"]
