"""Each task's own figures for the run summary, scored against ground truth by the evaluation interface.

Only this package and the recorder see ground truth; nothing here feeds back into a decision. One
module per task (``look``, ``explore`` with ``recognize``, ``reach``, ``carry`` with ``guide``);
:func:`app.figures.blackboard.read_blackboard` is how each reads what the tree left behind.
"""

from __future__ import annotations

from typing import Any, Callable

from app.figures.carry import carry_figures, guide_figures
from app.figures.explore import explore_figures, recognize_figures
from app.figures.look import look_figures
from app.figures.reach import reach_figures
from app.figures.surface import ObjectTruth, distance_to_surface
from app.world import World

#: Each task's figures: ``(world, truth) -> figures``.
TASK_FIGURES: dict[str, Callable[[World, Any], dict[str, Any]]] = {
    "look": look_figures,
    "explore": explore_figures,
    "recognize": recognize_figures,
    "reach": reach_figures,
    "carry": carry_figures,
    "guide": guide_figures,
}

__all__ = ["TASK_FIGURES", "ObjectTruth", "distance_to_surface", "task_figures"]


def task_figures(world: World, truth: ObjectTruth) -> dict[str, Any]:
    """The figures of the world's task."""
    return TASK_FIGURES[world.task.name](world, truth)
