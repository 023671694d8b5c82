"""Rerun blueprints: one layout per task, sent with every recording.

Every blueprint has the same skeleton, so a user who has read one reads them all:

- left column: the 3-D ``World`` view (table, robot, objects, points, features, camera frusta with
  their images inside), above the task's second row (the two camera images, or the force and base
  plots of a mobile task);
- right column: tabs of the behaviour-tree graph (status as colour, with its legend), the per-node
  status lanes in tree order, the blackboard's changes and the log, above tabs of time series split
  by unit (only the groups the task records) and, for the tasks that learn objects, the three
  histograms as bar charts.

:func:`task_blueprint` builds it for a task name (``look``, ``explore``, ``recognize``, ``reach``,
``carry``, ``guide``, ``coaching``); :data:`METRIC_GROUPS` says which ``/metrics/...`` paths go
into which time-series view, and :data:`TASK_METRICS` which groups a task shows.
"""

from __future__ import annotations

from typing import Sequence

import rerun.blueprint as rrb
from pydantic import BaseModel, ConfigDict, Field

__all__ = ["BlueprintParams", "METRIC_GROUPS", "TASK_METRICS", "TASKS", "default_blueprint", "task_blueprint", "view_names"]


class BlueprintParams(BaseModel):
    """Where the 3-D view's eye starts (base frame, m): in front of the table, above it, to the robot's right,
    so the object stands between the eye and the robot and the arms do not hide it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    eye_offset_m: tuple[float, float, float] = Field(
        (0.75, -0.95, 0.75), description="Eye position relative to the look target (x forward, y left, z up), m.")
    look_target_m: tuple[float, float, float] = Field(
        (0.62, 0.0, 0.72), description="Point the eye looks at: the table-top centre by default, m.")


#: Time-series views by unit: (view name, entity paths it shows). Paths are those the behaviours and
#: the runner log under ``/metrics``.
METRIC_GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "joints": ("Joints (rad)", ("/metrics/joints/**",)),
    "gaze": ("Gaze error (deg)", ("/metrics/gaze/**",)),
    "torque": ("External torque (N m) and stiffness (0 high / 1 low)",
               ("/metrics/reach/external_torque_Nm", "/metrics/reach/stiffness_low")),
    "forces": ("Forces (N)", ("/metrics/forces/**", "/metrics/reach/hold_load_N", "/metrics/perturbation/**",
                              "/metrics/carry/wrench/**", "/metrics/carry/measured_force_n", "/metrics/guide/hand_force_n")),
    "base": ("Base motion (m/s, rad/s, rad)", ("/metrics/carry/command/**", "/metrics/carry/predicted_speed_m_s",
                                                "/metrics/carry/leading", "/metrics/guide/base_speed_m_s", "/metrics/guide/waist_rad")),
    "learning": ("Learning (counts)", ("/metrics/explore/**", "/metrics/reach/regenerations", "/metrics/reach/side_left")),
    "coach": ("Coaching error (mm)", ("/metrics/coach/**",)),
    "timing": ("Timing (ms)", ("/metrics/timing/**",)),
}

#: The metric groups each task's blueprint shows in its tabs, in tab order (the mobile tasks show
#: ``forces`` and ``base`` below the 3-D view instead of camera images).
TASK_METRICS: dict[str, tuple[str, ...]] = {
    "look": ("gaze", "joints", "timing"),
    "explore": ("learning", "forces", "gaze", "joints", "timing"),
    "recognize": ("learning", "forces", "gaze", "joints", "timing"),
    "reach": ("torque", "forces", "learning", "gaze", "joints", "timing"),
    "carry": ("joints", "timing"),
    "guide": ("joints", "timing"),
    "coaching": ("coach", "joints"),
}
TASKS = tuple(TASK_METRICS)

#: Tasks whose object learning snapshots histograms (``/histograms/...``).
_HISTOGRAM_TASKS = frozenset({"explore", "recognize"})
#: Tasks that move on a mobile base (no table, no stereo images worth a panel of their own).
_MOBILE_TASKS = frozenset({"carry", "guide"})


def _eye(params: BlueprintParams) -> rrb.EyeControls3D:
    target = params.look_target_m
    position = tuple(t + o for t, o in zip(target, params.eye_offset_m))
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=position, look_target=target, eye_up=(0.0, 0.0, 1.0))


def _series(group: str) -> rrb.TimeSeriesView:
    name, paths = METRIC_GROUPS[group]
    return rrb.TimeSeriesView(name=name, origin="/metrics", contents=list(paths))


def _metrics(task: str) -> rrb.Tabs:
    return rrb.Tabs(*(_series(group) for group in TASK_METRICS[task]), name="Metrics")


def _tree_tabs() -> rrb.Tabs:
    """The tree graph, the status lanes, the blackboard and the log as tabs of the right column's
    top: each gets the whole height (16-27 nodes at a readable size, one lane per node)."""
    return rrb.Tabs(
        rrb.GraphView(name="Behaviour tree", origin="/bt", contents=["/bt/graph/**", "/bt/legend/**"]),
        rrb.StateTimelineView(name="Node status (tree order)", origin="/bt/status"),
        rrb.TextLogView(name="Blackboard changes", origin="/bt/blackboard"),
        rrb.TextLogView(name="Log", origin="/log"),
        name="Tree",
    )


def _histograms() -> rrb.Horizontal:
    return rrb.Horizontal(
        rrb.BarChartView(name="Accumulated words", origin="/histograms/accumulated"),
        rrb.BarChartView(name="Visible words", origin="/histograms/snapshot"),
        rrb.BarChartView(name="Colour bins", origin="/histograms/color"),
        name="Histograms",
    )


def task_blueprint(task: str, *, hidden_paths: Sequence[str] = (), params: BlueprintParams | None = None) -> rrb.Blueprint:
    """The blueprint of ``task`` (one of :data:`TASKS`; an unknown name gets the ``look`` layout).

    Parameters
    ----------
    task : str
        The task name of the world file, or ``"coaching"`` for a coaching recording.
    hidden_paths : sequence of str
        Entity paths (and their subtrees) hidden in the 3-D view.
    params : BlueprintParams, optional
        Where the 3-D view's eye starts (default: in front of the default table).
    """
    task = task if task in TASK_METRICS else "look"
    params = params if params is not None else BlueprintParams()
    overrides = {path: rrb.EntityBehavior(visible=False) for path in hidden_paths}
    world = rrb.Spatial3DView(name="World", origin="/world", overrides=overrides or None, eye_controls=_eye(params))
    if task in _MOBILE_TASKS:  # no stereo images: the wrench and base plots take the cameras' row
        below: rrb.Container = rrb.Horizontal(*(_series(group) for group in ("forces", "base")))
    else:
        below = rrb.Horizontal(
            rrb.Spatial2DView(name="Left camera", origin="/world/camera/left"),
            rrb.Spatial2DView(name="Right camera", origin="/world/camera/right"),
        )
    right_bottom: rrb.Container = _metrics(task)
    if task in _HISTOGRAM_TASKS:
        right_bottom = rrb.Tabs(_histograms(), *_metrics(task).contents, name="Histograms and metrics")
    # coaching runs no tree: its log takes the tree's place
    right_top = rrb.TextLogView(name="Log", origin="/log") if task == "coaching" else _tree_tabs()
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(world, below, row_shares=[3, 2]),
            rrb.Vertical(right_top, right_bottom, row_shares=[5, 3]),
            column_shares=[3, 2],
        ),
        # the views get the window: the side panels start collapsed, the time panel shows its play bar
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )


def default_blueprint(hidden_paths: Sequence[str] = ()) -> rrb.Blueprint:
    """The ``look`` layout: what a recording of an unnamed task gets."""
    return task_blueprint("look", hidden_paths=hidden_paths)


def view_names(task: str) -> list[str]:
    """Names of the views of ``task``'s blueprint, in layout order (for tests and the README)."""
    names: list[str] = []

    def walk(part: object) -> None:
        contents = getattr(part, "contents", None)
        if isinstance(part, rrb.View) or contents is None:
            names.append(str(getattr(part, "name", "")))
            return
        for child in contents:
            walk(child)

    for part in task_blueprint(task).root_container.contents:  # type: ignore[union-attr]
        walk(part)
    return names
