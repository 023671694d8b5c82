"""The exploration task's tunables (seed §2.3, second paper §IV-V).

Kept apart from :mod:`behaviours.explore` so that :mod:`behaviours.params` can gather them while
the exploration tree's factory takes the assembled :class:`behaviours.params.TaskParams`.
"""

from __future__ import annotations

from pydantic import Field

from skills.config import ParamGroup


class ExploreParams(ParamGroup):
    """The exploration task: learn an unknown object by pushing it again and again (seed §2.3, second paper §IV-V)."""

    pushes: int = Field(5, ge=1, description="Successful pushes (the object moved) after which the object is learned.")
    max_misses: int = Field(
        3, ge=1, description="Pushes in a row that move no hypothesis before the task fails (each tries another hypothesis)."
    )
    min_features: int = Field(10, ge=3, description="Features a hypothesis or the learned object needs to go on.")
    regaze_attempts: int = Field(1, ge=0, description="Times a lost object is looked for again before the task fails.")
    capture_frames: int = Field(1, ge=1, description="Stereo frames captured before and after each push.")
    seed: int = Field(0, ge=0, description="Seeds the RANSAC of hypotheses and motion estimation.")
    table_margin_m: float = Field(
        0.03, ge=0, description="An object whose centre comes this close to the table's edge is about to fall off, m."
    )
    focus_xy_m: tuple[float, float] | None = Field(
        None, description="A point on the table (x, y), m, that names the object to push: only hypotheses whose centre lies "
        "within focus_radius_m of it are pushed (largest first). None: the largest hypothesis of the scene (the paper's rule)."
    )
    focus_radius_m: float = Field(0.08, gt=0, description="How near focus_xy_m a hypothesis' centre must lie to be pushed, m.")
    same_hypothesis_m: float = Field(
        0.03, gt=0, description="A hypothesis whose centre lies within this of one already tried, or of a feature of the object "
        "being learned, is the same object and is not tried again, m."
    )
