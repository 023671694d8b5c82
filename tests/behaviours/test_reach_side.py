"""The reach tree's side choice as a person carries the hand across the object's centre line, tick by tick.

Scripted stand-ins (the point-mass arm, fake stereo of a textured patch, a synthetic grasp library
from :mod:`tests.behaviours.test_reach_tree`); the controller, observer, stiffness switch and the
regenerations run for real at 1 kHz between ticks. A person pushes the hand along +y (the y joint)
with a steady torque and lets go before the centre line; the compliant arm coasts on, crosses the
line and the arm stiffens while it still moves slowly (``release_speed_rad_s`` is raised for that).

The cause of the wrong side in ``bench reach``: while compliant the controller regenerates every
``regen_period_s`` (30 ms) and keeps the result pending; the arm stiffened on that pending primitive,
planned up to 30 ms before, when the hand could still be on the line's other side. The release here
is placed so that the hand crosses the line after the last regeneration of the compliant spell: the
side at the stiffening step must be the side the hand is on at that step.
"""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from behaviours import reach as reach_module
from skills.control.reach_controller import choose_side
from tests.behaviours.test_reach_tree import (
    OBJECT,
    FakeArm,
    ReachRobot,
    build,
    hand_of,
    read,
    start_reaching,
    synthetic_library,
    tick,
)
from tests.fakes import TexturedPatch

R = Status.RUNNING
#: The person's push along the y joint, N m: above the stiffness threshold, a slow carry of the compliant arm.
PUSH_NM = 1.0
#: The person lets go this far before the object's estimated centre line plus the side margin, m: the arm's
#: coast (v / low_kv) carries the hand across the line in the last regeneration period before it stiffens.
RELEASE_BEFORE_M = 0.0265


class PersonArm(FakeArm):
    """The point-mass arm with a person's hand on it: pushes along +y until the hand reaches ``release_y``; logs every control step."""

    def __init__(self) -> None:
        super().__init__()
        self.release_y: float | None = None
        self.steps: list[tuple[float, float, str, str, int]] = []  # (t, hand y, mode, side, regenerations)
        self.t = 0.0

    def step(self, dt: float) -> None:
        if self.release_y is not None:
            pushing = hand_of(self.q)[1] < self.release_y
            self.push = np.array([PUSH_NM if pushing else 0.0, 0, 0, 0, 0, 0, 0])
            if not pushing:
                self.release_y = None  # let go for good
        t, hand_y = self.t, float(hand_of(self.q)[1])  # what the controller sees this step
        super().step(dt)
        self.t += dt
        c = self.controller
        if hasattr(c, "side"):
            self.steps.append((t, hand_y, c.mode.value, c.side, len(c.log.regen_times_s)))


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("store")
    synthetic_library(folder, "fake")
    return folder


def test_a_hand_carried_past_the_centre_line_switches_at_every_tick_and_stiffens_on_its_side(store):
    robot = ReachRobot([TexturedPatch(OBJECT, seed=1)])
    robot.arm = PersonArm()
    robot.arms = {robot.arm.side: robot.arm}
    root, _, params = build(robot, store, release_speed_rad_s=0.5)
    margin = params.reach.side_margin_m
    start_reaching(root, robot)
    controller = read(reach_module.CONTROLLER)
    assert controller.side == "right" and hand_of(robot.arm.q)[1] < OBJECT[1] - margin
    line = float(read(reach_module.OBJECT)[1])  # the tree's own estimate of the centre line (the synthetic library has no hand model)
    robot.arm.release_y = line + margin - RELEASE_BEFORE_M
    last = robot.arm.steps[-1]
    stiffened = None
    for _ in range(60):
        first = len(robot.arm.steps)
        assert tick(root, robot) == R
        line = float(read(reach_module.OBJECT)[1])
        # Tick by tick: each regeneration of the compliant spell, and the stiffening step, choose the side the rule gives
        # for the hand where the controller saw it (with the margin's hysteresis); a stiff arm keeps its side.
        for row in robot.arm.steps[first:]:
            t, hand_y, mode, side, regens = row
            if mode == "low" and regens > last[4]:
                assert side == choose_side(hand_y, line, last[3], margin), (t, hand_y, line, side)
            if mode == "high" and last[2] == "low":
                stiffened = (t, hand_y, side)
                assert side == choose_side(hand_y, line, last[3], margin), (
                    f"stiffened at {t:.3f} s with the {side} primitive, hand {1e3 * (hand_y - line):+.1f} mm from the centre line")
            if mode == "high" and last[2] == "high":
                assert side == last[3]
            last = row
        assert controller.side == last[3]
        if stiffened is not None:
            break
    assert stiffened is not None, "the arm never stiffened again"
    t_stiff, hand_stiff, side_stiff = stiffened
    assert side_stiff == "left" and hand_stiff > line + margin
    # The scenario exercises the cause: the hand crossed the line after the compliant spell's last regeneration.
    last_regen = max(t for t in controller.log.regen_times_s if t < t_stiff - 1e-9)
    at_last_regen = min(robot.arm.steps, key=lambda row: abs(row[0] - last_regen))[1]
    assert at_last_regen <= line + margin < hand_stiff, (last_regen, at_last_regen, line + margin, hand_stiff)
    assert [s for _, s in controller.log.sides] == ["right", "left"]
