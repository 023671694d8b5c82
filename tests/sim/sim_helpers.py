"""Helpers for the PyBullet adapter tests: small worlds built in code, home postures that suit the mounts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.sim.urdf_model import RECOMMENDED_HOME_LEFT, RECOMMENDED_HOME_RIGHT
from app.world import World, parse_world

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = ROOT / "worlds" / "tabletop.toml"
#: Home postures for the shipped mounts: palms down 26 cm above the table, elbows out and up.
HOME_LEFT = list(RECOMMENDED_HOME_LEFT)
HOME_RIGHT = list(RECOMMENDED_HOME_RIGHT)


def make_world(objects: list[dict[str, Any]] | None = None, **sections: Any) -> World:
    """A world with the sim tests' home postures; ``sections`` override top-level keys (robot merged)."""
    robot = {"home_left": HOME_LEFT, "home_right": HOME_RIGHT}
    robot.update(sections.pop("robot", {}))
    data: dict[str, Any] = {"description": "sim test", "robot": robot, "objects": objects or []}
    data.update(sections)
    return parse_world(data, "<sim test>")


