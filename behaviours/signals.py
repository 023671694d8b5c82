"""Named sensing signals: the one provider that turns what a tree (or a coach) measures into a query.

A skill's MPG is indexed by a query chosen among named candidate signals
(:mod:`skills.motion.select`); the names are stored with the skill. Neither the trees nor the
coaches hand-write a query per skill: they fill a :class:`SignalSources` with what they measured
and :func:`measure` maps the skill's signal names to values, in the skill's order.

The catalogue (:data:`SIGNALS`): by vision, the object's position (``object_x``, ``object_y``,
``object_z``: the estimate the task tracks), its yaw (``object_yaw``: principal axis of its stereo
points in the table plane, folded into [-pi/2, pi/2) since a box looks the same turned by pi), its
size (``object_height``: a high percentile of its points above the table; ``object_width``: the
spread of its points along that axis between two percentiles), the neighbours (``neighbour_distance``:
planar distance to the nearest other object, capped at a horizon; ``neighbour_count``: others within
it) and the table height (``table_height``); by proprioception the hand's position at the start of
the motion (``hand_start_x``, ``hand_start_y``, ``hand_start_z``); and two signals that are
irrelevant by construction, kept so that the selection can be seen to drop them: a uniform random
draw made once per motion (``random_draw``) and the session clock at the start of the motion
(``session_clock``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.motion.select import CandidateSignals


class SignalParams(ParamGroup):
    """How the named query signals are measured, and the resolution below which one counts as constant."""

    position_resolution_m: float = Field(5e-4, gt=0, description="Resolution of the position, size and distance signals, m.")
    angle_resolution_rad: float = Field(0.01, gt=0, description="Resolution of object_yaw, rad.")
    clock_resolution_s: float = Field(0.01, gt=0, description="Resolution of session_clock, s.")
    draw_resolution: float = Field(1e-3, gt=0, description="Resolution of random_draw (unitless).")
    count_resolution: float = Field(0.5, gt=0, description="Resolution of neighbour_count (below one object: a change of count always shows).")
    height_percentile: float = Field(
        95.0, gt=50, le=100, description="object_height is this percentile of the object's stereo points above the table (robust to a "
        "stray point), %.")
    width_percentiles: tuple[float, float] = Field((5.0, 95.0), description="object_width is the spread between these percentiles "
                                                  "of the points along their principal axis, %.")
    neighbour_horizon_m: float = Field(0.4, gt=0, description="neighbour_distance is capped at, and neighbour_count counts within, this "
                                       "planar distance, m.")
    draw_seed: int = Field(0, ge=0, description="Seeds the random_draw of a tree's motions (a run stays deterministic).")
    same_object_m: float = Field(0.03, gt=0, description="A sighting within this planar distance of the object estimate is the object "
                                 "itself, not a neighbour, m.")


@dataclass
class SignalSources:
    """What was measured for one motion; None where it was not (a signal that needs it is then unavailable).

    Attributes
    ----------
    object_position : ndarray (3,) or None
        The object's estimate, base frame, m.
    object_points : ndarray (n, 3) or None
        The object's stereo points, base frame, m.
    others : list of ndarray (3,)
        Positions of the other objects seen, base frame, m.
    hand_start : ndarray (3,) or None
        The hand's position when the motion started, base frame, m.
    table_height_m : float or None
    clock_s : float or None
        The session clock when the motion started, s.
    draw : float or None
        A uniform random draw made once for the motion.
    """

    object_position: NDArray[np.float64] | None = None
    object_points: NDArray[np.float64] | None = None
    others: list[NDArray[np.float64]] = field(default_factory=list)
    hand_start: NDArray[np.float64] | None = None
    table_height_m: float | None = None
    clock_s: float | None = None
    draw: float | None = None


@dataclass(frozen=True)
class SignalSpec:
    """One named signal: unit, what it is, which source it needs, how it is measured, its resolution."""

    unit: str
    description: str
    needs: str
    value: Callable[[SignalSources, SignalParams], float]
    resolution: Callable[[SignalParams], float]


def _principal_axis(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vector (2,) of the largest spread of the points' (n, 3) planar coordinates."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    if len(xy) < 2:
        return np.array([1.0, 0.0])
    _, vectors = np.linalg.eigh(xy.T @ xy)
    return vectors[:, -1]


def _yaw(s: SignalSources, p: SignalParams) -> float:
    axis = _principal_axis(s.object_points)
    angle = math.atan2(axis[1], axis[0])
    return (angle + math.pi / 2) % math.pi - math.pi / 2  # a box turned by pi looks the same


def _height(s: SignalSources, p: SignalParams) -> float:
    return float(np.percentile(s.object_points[:, 2], p.height_percentile) - s.table_height_m)


def _width(s: SignalSources, p: SignalParams) -> float:
    along = s.object_points[:, :2] @ _principal_axis(s.object_points)
    lo, hi = np.percentile(along, p.width_percentiles)
    return float(hi - lo)


def _neighbour_distances(s: SignalSources, p: SignalParams) -> NDArray[np.float64]:
    if not s.others:
        return np.zeros(0)
    d = np.linalg.norm(np.asarray(s.others, dtype=float)[:, :2] - s.object_position[:2], axis=1)
    return d[d > p.same_object_m]


def _neighbour_distance(s: SignalSources, p: SignalParams) -> float:
    d = _neighbour_distances(s, p)
    return float(min(d.min(), p.neighbour_horizon_m)) if len(d) else p.neighbour_horizon_m


def _neighbour_count(s: SignalSources, p: SignalParams) -> float:
    return float(np.sum(_neighbour_distances(s, p) <= p.neighbour_horizon_m))


def _POS(p: SignalParams) -> float:
    return p.position_resolution_m


def _object_axis(i: int) -> Callable[[SignalSources, SignalParams], float]:
    return lambda s, p: float(s.object_position[i])


def _hand_axis(i: int) -> Callable[[SignalSources, SignalParams], float]:
    return lambda s, p: float(s.hand_start[i])


#: Every signal a tree or coach can measure, by name (see the module docstring).
SIGNALS: dict[str, SignalSpec] = {
    **{f"object_{a}": SignalSpec("m", f"object position {a}, base frame (vision)", "object_position", _object_axis(i), _POS)
       for i, a in enumerate("xyz")},
    "object_yaw": SignalSpec("rad", "principal axis of the object's points in the table plane (vision)", "object_points", _yaw,
                             lambda p: p.angle_resolution_rad),
    "object_height": SignalSpec("m", "top of the object's points above the table (vision)", "object_points+table_height_m", _height, _POS),
    "object_width": SignalSpec("m", "spread of the object's points along their principal axis (vision)", "object_points", _width, _POS),
    **{f"hand_start_{a}": SignalSpec("m", f"hand position {a} at the motion's start (proprioception)", "hand_start", _hand_axis(i), _POS)
       for i, a in enumerate("xyz")},
    "neighbour_distance": SignalSpec("m", "planar distance to the nearest other object, capped at the horizon (vision)",
                                     "object_position", _neighbour_distance, _POS),
    "neighbour_count": SignalSpec("1", "other objects within the horizon (vision)", "object_position", _neighbour_count,
                                  lambda p: p.count_resolution),
    "table_height": SignalSpec("m", "height of the table top (vision: the table region)", "table_height_m",
                               lambda s, p: float(s.table_height_m), _POS),
    "random_draw": SignalSpec("1", "a uniform random draw per motion (irrelevant by construction)", "draw", lambda s, p: float(s.draw),
                              lambda p: p.draw_resolution),
    "session_clock": SignalSpec("s", "the session clock at the motion's start (irrelevant by construction)", "clock_s",
                                lambda s, p: float(s.clock_s), lambda p: p.clock_resolution_s),
}

#: The seed's hand choice for object-indexed skills (grasp): the object's position as stereo measures it.
OBJECT_POSITION_QUERY = ("object_x", "object_y", "object_z")


def _has(sources: SignalSources, needs: str) -> bool:
    return all(getattr(sources, n) is not None and (n != "object_points" or len(getattr(sources, n)) > 0) for n in needs.split("+"))


def available(sources: SignalSources) -> tuple[str, ...]:
    """Names of the catalogue's signals that ``sources`` can give, in catalogue order."""
    return tuple(n for n, spec in SIGNALS.items() if _has(sources, spec.needs))


def measure(names: Sequence[str], sources: SignalSources, params: SignalParams | None = None) -> NDArray[np.float64]:
    """The query (k,) of signals ``names`` (in that order) from ``sources``.

    Raises
    ------
    ValueError
        A name not in the catalogue, or a signal whose source was not measured.
    """
    params = params if params is not None else SignalParams()
    values = np.empty(len(names))
    for i, name in enumerate(names):
        spec = SIGNALS.get(name)
        if spec is None:
            raise ValueError(f"signal: unknown {name!r}; expected one of {', '.join(SIGNALS)}")
        if not _has(sources, spec.needs):
            raise ValueError(f"signal {name!r}: needs {spec.needs}, which was not measured")
        values[i] = spec.value(sources, params)
    return values


def candidate_signals(rows: Sequence[SignalSources], params: SignalParams | None = None,
                      names: Sequence[str] | None = None) -> CandidateSignals:
    """The candidate vectors (M, d) of M motions: ``names`` (default: every signal all rows can give), with units and resolutions."""
    params = params if params is not None else SignalParams()
    if not rows:
        raise ValueError("rows: expected at least one motion's sources")
    if names is None:
        common = set(available(rows[0])).intersection(*(available(r) for r in rows[1:]))
        names = [n for n in SIGNALS if n in common]
    values = np.array([measure(names, r, params) for r in rows]).reshape(len(rows), len(names))
    return CandidateSignals(tuple(names), tuple(SIGNALS[n].unit for n in names), values,
                            np.array([SIGNALS[n].resolution(params) for n in names]))
