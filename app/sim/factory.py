"""The one place that chooses which simulation a world gets."""

from __future__ import annotations

from pathlib import Path

from app.sim.mobile import MobileSimulation
from app.sim.simulation import Simulation
from app.world import World, robot_urdf_path

#: A robot model with this joint has a holonomic base and gets :class:`MobileSimulation`.
MOBILE_BASE_JOINT = 'name="base_x"'


def build_simulation(world: World, world_path: str | Path, seed: int | None = None) -> Simulation:
    """A :class:`Simulation` of ``world`` whose robot model is resolved against ``world_path``.

    A robot model with a holonomic base (joint ``base_x``) gets :class:`app.sim.mobile.MobileSimulation`.
    """
    urdf = robot_urdf_path(world, world_path)
    if MOBILE_BASE_JOINT in urdf.read_text(encoding="utf-8", errors="replace"):
        return MobileSimulation(world, urdf, seed)
    return Simulation(world, urdf, seed)
