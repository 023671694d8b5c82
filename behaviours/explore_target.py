"""Target choice and push-path plausibility of the exploration (issue 13): which hypothesis to learn, where a push can take it.

Rules, all pure functions of what the tree already knows (no ports):

- :func:`choose_target`: without a focus point the largest hypothesis an arm pushes *directly* is
  taken ahead of a larger one that only a recovery (a sweep or a pull) could bring into reach: a
  bring-back is a guess that may not work (bench explore, default seed, world 31: the largest
  hypothesis, a neighbour at (0.79, 0.29) m, was taken for the sweep that might bring it back, two
  sweeps did not, while the book in front of it was in reach). With a focus point the order is the
  focus' (the object asked about first): a neighbour in reach is no answer to the question.
- :func:`on_push_path`: a push moves the object along its direction, from where it stood to about
  the skill's predicted end; a hypothesis found by colour after a push is the object only if it lies
  within ``ExploreParams.push_path_radius_m`` of that path (world 20: a push from (0.55, -0.02) m
  predicted to end near (0.57, 0.09) m was "followed" by colour to a neighbour at (0.76, 0.31) m).
- :func:`motion_on_path`: the same for a motion the push's verification estimated: a motion that takes the
  object's centre behind where it stood (against the push) or off the path is not the push's (recognition
  test scene 25: a can pushed towards the target point "moved" 23 cm back to a look-alike neighbour,
  whose features the model then followed out of reach); :func:`on_push_path` with ``back_m`` likewise
  leaves out a neighbour beside the start (test scene 43: a still cylinder 15 cm from the start,
  behind it along the push, was taken for the box the push had moved, the only hypothesis "moved").
- :func:`jammed_arm`: a push that moved nothing of an object pushed again names the arm whose direction is blocked
  (world 31: a book pushed into a neighbour three times by the arm on its side); the other arm pushes it next.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def choose_target(direct: list[bool], recoverable: list[bool], keep_order: bool) -> int | None:
    """The index of the hypothesis to learn (hypotheses in the order they are offered: largest, or nearest the focus, first).

    Parameters
    ----------
    direct : list of bool, length n
        Whether an arm's push skill reaches each hypothesis as it stands.
    recoverable : list of bool, length n
        Whether a recovery skill could bring each one into reach (a directly pushable one counts too).
    keep_order : bool
        True (a focus point names the object): the first hypothesis that can be handled at all. False: the
        first directly pushable one, else the first a recovery could bring back.

    Returns
    -------
    int or None
        None when no hypothesis can be pushed or brought back.
    """
    handled = [d or r for d, r in zip(direct, recoverable)]
    if keep_order or not any(direct):
        return handled.index(True) if any(handled) else None
    return direct.index(True)


def direct_first(items: list, direct: list[bool], keep_order: bool) -> list:
    """``items`` with those an arm pushes directly (``direct``, same length) ahead of the rest, each part in its order
    (:func:`choose_target`'s rule for the next hypothesis after a missed push); unchanged with ``keep_order`` (a focus)."""
    if keep_order:
        return list(items)
    return [i for i, d in zip(items, direct) if d] + [i for i, d in zip(items, direct) if not d]


def distance_to_path(point_xy: NDArray[np.float64], start_xy: NDArray[np.float64], end_xy: NDArray[np.float64]) -> float:
    """Distance (m) from ``point_xy`` (2,) to the segment from ``start_xy`` (2,) to ``end_xy`` (2,) on the table plane."""
    p, a, b = (np.asarray(v, dtype=float)[:2] for v in (point_xy, start_xy, end_xy))
    d = b - a
    t = 0.0 if float(d @ d) == 0.0 else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def along_path(point_xy: NDArray[np.float64], start_xy: NDArray[np.float64], end_xy: NDArray[np.float64]) -> float:
    """How far (m) ``point_xy`` (2,) lies ahead of ``start_xy`` (2,) in the direction of ``end_xy`` (2,) on the table plane
    (negative: behind the start, against the push); 0 when start and end coincide (no direction)."""
    p, a, b = (np.asarray(v, dtype=float)[:2] for v in (point_xy, start_xy, end_xy))
    d = b - a
    norm = float(np.linalg.norm(d))
    return 0.0 if norm == 0.0 else float((p - a) @ d / norm)


def on_push_path(points_xy: NDArray[np.float64], start_xy: NDArray[np.float64], end_xy: NDArray[np.float64] | None,
                 radius_m: float, back_m: float | None = None) -> bool:
    """Whether a hypothesis whose points are ``points_xy`` (k, 2) lies where a push from ``start_xy`` (2,) to about ``end_xy``
    (2,) can have taken the object: its nearest point within ``radius_m`` of the path and, with ``back_m``, its median no
    more than ``back_m`` behind the start along the push (:func:`along_path`: a push never moves the object backwards;
    a neighbour beside the start lies within ``radius_m`` of the path). No predicted end (a skill that predicts none):
    anywhere.

    The nearest point, not the median, for the distance: a large object's features lie on its camera-facing faces, up
    to half its size from its centre, which the path follows.
    """
    if end_xy is None or not len(points_xy):
        return end_xy is None
    xy = np.asarray(points_xy, dtype=float)[:, :2]
    if back_m is not None and along_path(np.median(xy, axis=0), start_xy, end_xy) < -back_m:
        return False
    return min(distance_to_path(p, start_xy, end_xy) for p in xy) <= radius_m


def motion_on_path(start_xy: NDArray[np.float64], moved_xy: NDArray[np.float64], end_xy: NDArray[np.float64] | None,
                   radius_m: float, back_m: float) -> bool:
    """Whether a verified motion that takes the object's centre from ``start_xy`` (2,) to ``moved_xy`` (2,) can be a push's
    towards about ``end_xy`` (2,): the moved centre within ``radius_m`` of the path and no more than ``back_m`` behind the
    start along it. No predicted end: any motion (issue 13: a motion matched on a look-alike neighbour 23 cm behind
    and beside the pushed can was taken as the push's, and the model followed the neighbour out of reach)."""
    return on_push_path(np.asarray(moved_xy, dtype=float)[None, :2], start_xy, end_xy, radius_m, back_m)  # one point: its own median


def jammed_arm(kinds: list[str], moved: list[bool], replaced: list[bool], arms: list[str]) -> str | None:
    """The arm whose last push of the object moved nothing though the object was pushed again, or None.

    Parameters
    ----------
    kinds, moved, replaced, arms : lists of the same length n, oldest first
        Per record of the loop: its kind (``"push"`` or ``"bring back"``), whether the object moved, whether the record
        replaced the object (another hypothesis taken after the miss, or the object found fallen), and the arm
        (``"left"``/``"right"``).

    Returns
    -------
    str or None
        The last record's arm when it is a push that moved nothing and kept the object (a jam: the next push goes the
        other way); None otherwise (nothing pushed yet, the object moved or was replaced, a bring-back).
    """
    if not kinds or kinds[-1] != "push" or moved[-1] or replaced[-1]:
        return None
    return arms[-1]
