"""The default Rerun blueprint sent with every recording.

Layout (left column: what the robot sees and does; right column: what the tree decides):

- a 3-D view of ``/world`` (robot model, objects, points, camera frusta),
- 2-D views of ``/camera/left`` and ``/camera/right`` (image plus 2-D features),
- a graph view of ``/bt/graph``, a state-timeline view of ``/bt/status`` (one lane per node),
- a time-series view of ``/metrics`` and a text-log view of ``/log``.
"""

from __future__ import annotations

from typing import Sequence

import rerun.blueprint as rrb

__all__ = ["default_blueprint"]


def default_blueprint(hidden_paths: Sequence[str] = ()) -> rrb.Blueprint:
    """The project's default layout.

    Parameters
    ----------
    hidden_paths : sequence of str
        Entity paths (and their subtrees) to hide in the 3-D view, e.g. the URDF importer's
        ``/world/robot/<name>/collision_geometries``.
    """
    overrides = {path: rrb.EntityBehavior(visible=False) for path in hidden_paths}
    world = rrb.Spatial3DView(name="World", origin="/world", overrides=overrides or None)
    cameras = rrb.Horizontal(
        rrb.Spatial2DView(name="Left camera", origin="/camera/left"),
        rrb.Spatial2DView(name="Right camera", origin="/camera/right"),
    )
    tree = rrb.Vertical(
        rrb.GraphView(name="Behaviour tree", origin="/bt/graph"),
        rrb.StateTimelineView(name="Node status", origin="/bt/status"),
        row_shares=[3, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(world, cameras, row_shares=[3, 2]),
            rrb.Vertical(
                tree,
                rrb.TimeSeriesView(name="Metrics", origin="/metrics"),
                rrb.TextLogView(name="Log", origin="/log"),
                row_shares=[4, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )
