"""Tracking an object's displacement through sparse, changing stereo points (Forte et al. §3.2: a moving object).

A box gives a handful of stereo points, and which of them are matched changes as an arm moves
through the images: a sighting's centre then moves with that subset by a centimetre or two while
the object stands still. Pairing each new point with the nearest point of a fixed reference
sighting (moved by the displacement so far) and taking the median of the pairs' differences gives
the object's displacement without that bias.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


class DisplacementTracker:
    """An object's position as a reference position plus the displacement of its points from a reference sighting.

    The first ``window`` sightings make the reference: the median of their positions, and the
    points of the sighting nearest that median. Each later sighting's points are paired with the
    nearest reference point (shifted by the displacement so far) within ``match_m``; with at least
    ``min_pairs`` pairs the displacement is the median of the pairs' differences. With fewer the
    sighting gives no position, and ``window`` such sightings in a row make the latest the new
    reference (its own position).

    Parameters
    ----------
    window : int
        Sightings that make the reference; unpaired sightings in a row that replace it.
    match_m : float
        Largest distance of a pair, m.
    min_pairs : int
        Pairs a sighting needs to give a position.
    """

    def __init__(self, window: int, match_m: float, min_pairs: int) -> None:
        self.window = int(window)
        self.match_m = float(match_m)
        self.min_pairs = int(min_pairs)
        self.reset()

    def reset(self) -> None:
        """Forget the reference: the next ``window`` sightings make a new one."""
        self._reference: tuple[NDArray[np.float64], cKDTree, NDArray[np.float64]] | None = None  # (position, points, displacement)
        self._first: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []  # (position, points) before the reference
        self._unpaired = 0  # sightings in a row with too few pairs

    @property
    def has_reference(self) -> bool:
        return self._reference is not None

    def update(self, points: NDArray[np.float64], position: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, int]:
        """The object's position (3,) from one sighting, or None, and the number of points paired.

        Parameters
        ----------
        points : ndarray, shape (n, 3)
            The sighting's points, m.
        position : ndarray, shape (3,)
            The sighting's own position estimate, m (used while the reference is being made).

        Returns
        -------
        position : ndarray, shape (3,) or None
            While the reference is being made, the median of the sightings' positions so far;
            then the reference position plus the displacement; None for a sighting with too few
            pairs (until ``window`` of them in a row make it the new reference).
        pairs : int
            Points paired with the reference (the reference's own point count when it is made,
            0 while it is being made or replaced).
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if self._reference is None:
            self._first.append((np.asarray(position, float), points))
            if len(self._first) < self.window:
                return np.median(np.array([p for p, _ in self._first]), axis=0), 0
            centre = np.median(np.array([p for p, _ in self._first]), axis=0)
            nearest = min(self._first, key=lambda item: float(np.linalg.norm(item[0] - centre)))
            self._reference = (nearest[0], cKDTree(nearest[1]), np.zeros(3))
            self._first, self._unpaired = [], 0
            return nearest[0], len(nearest[1])
        origin, tree, shift = self._reference
        distance, index = tree.query(points - shift, distance_upper_bound=self.match_m)
        paired = np.isfinite(distance)
        if int(paired.sum()) >= self.min_pairs:
            shift = np.median(points[paired] - tree.data[index[paired]], axis=0)
            self._reference, self._unpaired = (origin, tree, shift), 0
            return origin + shift, int(paired.sum())
        self._unpaired += 1
        if self._unpaired < self.window:
            return None, int(paired.sum())
        self._reference, self._unpaired = (np.asarray(position, float), cKDTree(points), np.zeros(3)), 0
        return np.asarray(position, float), 0
