"""The object at a focus point when the scene's surfaces missed it, and the candidates of a search for a lost object.

Pure functions the exploration tree's recoveries use (:class:`behaviours.explore.HypothesesAtFocus`,
:class:`behaviours.explore.ReidentifyObject`); kept apart from :mod:`behaviours.explore` so that the
rules can be read and tested alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from behaviours.explore_params import ExploreParams
from behaviours.perception import in_front_of
from skills.vision.surfaces import HypothesisParams, loose_chains


def near_side_at_focus(points: NDArray[np.float64], camera: NDArray[np.float64], focus_xy: NDArray[np.float64],
                       table_z: float, explore: ExploreParams) -> NDArray[np.intp]:
    """The object at the focus: its points there and those of its near side; indices (k,) into ``points`` (n, 3), sorted.

    A large box or book named by a focus at its centre shows few points there (its top's texture is
    sparse, or seen at a grazing angle) and the rest on the faces turned to the camera. Those faces'
    points stand between the camera (3,) and the focus (``in_front_of`` a ball of ``focus_radius_m``
    about the focus on the table top at ``table_z``), within ``focus_pool_m`` of it on the table
    plane, and no higher than the highest point at the focus plus ``focus_near_side_rise_m`` (a
    taller object in front hides the focus: its points rise above). Empty when fewer than
    ``focus_near_side_min_points`` points lie within ``focus_radius_m`` of the focus (what stands in
    front then hides it), or when the rule is off.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    empty = np.zeros(0, np.intp)
    if not explore.focus_near_side or not len(p):
        return empty
    focus = np.asarray(focus_xy, dtype=float)[:2]
    across = np.linalg.norm(p[:, :2] - focus, axis=1)
    at = np.flatnonzero(across <= explore.focus_radius_m)
    if len(at) < explore.focus_near_side_min_points:
        return empty
    front = in_front_of(p, np.asarray(camera, dtype=float), np.array([focus[0], focus[1], table_z]), explore.focus_radius_m)
    top = float(p[at, 2].max())
    front = front[(across[front] <= explore.focus_pool_m) & (p[front, 2] <= top + explore.focus_near_side_rise_m)]
    return np.union1d(at, front).astype(np.intp)


def search_candidates(points: NDArray[np.float64], hypotheses: list[NDArray[np.intp]], explore: ExploreParams,
                      hypothesis_params: HypothesisParams) -> tuple[list[NDArray[np.intp]], int]:
    """What a search for the lost object compares with it: the scene's hypotheses of ``min_features``+ points, then (with
    ``search_loose_chains``) the chains of the points (n, 3) none of them took (:func:`skills.vision.surfaces.loose_chains`).

    Returns the candidates (index arrays) and how many of them are loose chains (the last ones).
    """
    kept = [h for h in hypotheses if len(h) >= explore.min_features]
    if not explore.search_loose_chains:
        return kept, 0
    chains = [c for c in loose_chains(points, hypotheses, hypothesis_params) if len(c) >= explore.min_features]
    return kept + chains, len(chains)


def occluder_of_focus(points: NDArray[np.float64], camera: NDArray[np.float64], hypotheses: list[NDArray[np.intp]],
                      focus_xy: NDArray[np.float64], table_z: float, explore: ExploreParams) -> tuple[int, int] | None:
    """The hypothesis that hides the focus point: the one (of ``min_features``+ points) with most points (n, 3) between the
    camera (3,) and the focus (``in_front_of`` a ball of ``focus_radius_m`` about it on the table top at ``table_z``),
    ``focus_occluder_min_points`` at least; its index into ``hypotheses`` and its count of such points, or None.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(p):
        return None
    focus = np.asarray(focus_xy, dtype=float)[:2]
    front = np.zeros(len(p), bool)
    front[in_front_of(p, np.asarray(camera, dtype=float), np.array([focus[0], focus[1], table_z]), explore.focus_radius_m)] = True
    counts = [int(front[h].sum()) if len(h) >= explore.min_features else 0 for h in hypotheses]
    if not counts or max(counts) < explore.focus_occluder_min_points:
        return None
    best = int(np.argmax(counts))
    return best, counts[best]
