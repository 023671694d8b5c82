"""Tracking an object's displacement through sparse, changing stereo points (Forte et al. §3.2: a moving object).

A box gives a handful of stereo points, and which of them are matched changes as an arm moves
through the images: a sighting's centre then moves with that subset by a centimetre or two while
the object stands still. Pairing each new point with the nearest point of a fixed reference
sighting (moved by the displacement so far) and taking the median of the pairs' differences gives
the object's displacement without that bias.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


class ReferenceTracker:
    """The reference sighting and displacement that both trackers share; subclasses say how a sighting's points pair.

    The first ``window`` sightings make the reference: the median of their positions, and the
    sighting nearest that median. Each later sighting's points pair with the reference's points
    (:meth:`_pair`, shifted by the displacement so far); with at least ``min_pairs`` pairs the
    displacement is the median of the pairs' differences. With fewer the sighting gives no
    position, and ``window`` such sightings in a row make the latest the new reference (its own
    position).

    Parameters
    ----------
    window : int
        Sightings that make the reference; unpaired sightings in a row that replace it.
    min_pairs : int
        Pairs a sighting needs to give a position.
    """

    def __init__(self, window: int, min_pairs: int) -> None:
        self.window = int(window)
        self.min_pairs = int(min_pairs)
        self.reset()

    def reset(self) -> None:
        """Forget the reference: the next ``window`` sightings make a new one."""
        self._reference: tuple[NDArray[np.float64], NDArray[np.float64], Any, NDArray[np.float64]] | None = None  # (position, points, index, displacement)
        self._first: list[tuple[NDArray[np.float64], NDArray[np.float64], Any]] = []  # (position, points, extra) before the reference
        self._unpaired = 0  # sightings in a row with too few pairs

    @property
    def has_reference(self) -> bool:
        return self._reference is not None

    def _index(self, points: NDArray[np.float64], extra: Any) -> Any:
        """What :meth:`_pair` looks the reference up in, made once per reference from its ``points`` (m, 3) and ``extra``."""
        raise NotImplementedError

    def _pair(self, points: NDArray[np.float64], extra: Any, index: Any) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Pairs (new index, reference index) of ``points`` (n, 3), already shifted by the displacement so far."""
        raise NotImplementedError

    def _update(self, points: NDArray[np.float64], extra: Any, position: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, int]:
        """:meth:`DisplacementTracker.update` for a sighting with its pairing data ``extra``."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        position = np.asarray(position, float)
        if self._reference is None:
            self._first.append((position, points, extra))
            centre = np.median(np.array([p for p, _, _ in self._first]), axis=0)
            if len(self._first) < self.window:
                return centre, 0
            nearest = min(self._first, key=lambda item: float(np.linalg.norm(item[0] - centre)))
            self._reference = (nearest[0], nearest[1], self._index(nearest[1], nearest[2]), np.zeros(3))
            self._first, self._unpaired = [], 0
            return nearest[0], len(nearest[1])
        origin, reference, index, shift = self._reference
        new, ref = self._pair(points - shift, extra, index)
        if len(new) >= self.min_pairs:
            shift = np.median(points[new] - reference[ref], axis=0)
            self._reference, self._unpaired = (origin, reference, index, shift), 0
            return origin + shift, len(new)
        self._unpaired += 1
        if self._unpaired < self.window:
            return None, len(new)
        self._reference, self._unpaired = (position, points, self._index(points, extra), np.zeros(3)), 0
        return position, 0


class DisplacementTracker(ReferenceTracker):
    """An object's position as a reference position plus the displacement of its points from a reference sighting.

    A :class:`ReferenceTracker` whose new points pair with the nearest reference point (shifted by
    the displacement so far) within ``match_m``.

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
        self.match_m = float(match_m)
        super().__init__(window, min_pairs)

    def _index(self, points: NDArray[np.float64], extra: Any) -> cKDTree:
        return cKDTree(points)

    def _pair(self, points: NDArray[np.float64], extra: Any, index: cKDTree) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        distance, nearest = index.query(points, distance_upper_bound=self.match_m)
        new = np.flatnonzero(np.isfinite(distance))
        return new, nearest[new]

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
        return self._update(points, None, position)
