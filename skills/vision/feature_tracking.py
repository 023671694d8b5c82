"""Tracking an object's displacement by its own texture features (the reach's moving object, Forte et al. §3.2).

:class:`skills.vision.tracking.DisplacementTracker` pairs each new stereo point with the nearest
point of a reference sighting: on the small box, whose few points lie about 1 cm apart, a point of
one texture feature pairs with another feature's point whenever the subset matched changes, and
the displacement walks off by a centimetre at a time (2 cm in x while the box slid 5 cm in y, in
``bench reach``). Here a point pairs only with the reference point of the same feature: the
mutual nearest SIFT descriptor among the reference points within ``search_m`` of it (shifted by the
displacement so far), passing Lowe's ratio test. The wider gate keeps the object through frames
where it was not seen while it moved.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

from skills.vision.tracking import ReferenceTracker


def pair_features(points: NDArray[np.float64], descriptors: NDArray[np.float32], reference: NDArray[np.float64],
                  reference_descriptors: NDArray[np.float32], search_m: float, ratio: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (new index, reference index) of the same texture feature.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        New points (already shifted by the displacement so far), m.
    descriptors : ndarray, shape (n, d)
        Their descriptors.
    reference, reference_descriptors : ndarray, shapes (m, 3) and (m, d)
        The reference points and descriptors.
    search_m : float
        Largest distance of a pair, m.
    ratio : float
        Lowe's ratio: the best descriptor distance must be below ``ratio`` times the second best (when there is one).

    Returns
    -------
    new, ref : ndarray of int, shape (k,)
        Mutual nearest neighbours in descriptor space among the pairs within ``search_m``.
    """
    empty = np.zeros(0, dtype=np.intp)
    if len(points) == 0 or len(reference) == 0:
        return empty, empty
    cost = cdist(np.asarray(descriptors, float), np.asarray(reference_descriptors, float))
    cost[cdist(points, reference) > search_m] = np.inf
    best = np.argmin(cost, axis=1)
    rows = np.arange(len(points))
    best_cost = cost[rows, best]
    second = np.partition(cost, 1, axis=1)[:, 1] if cost.shape[1] > 1 else np.full(len(points), np.inf)
    mutual = np.argmin(cost, axis=0)[best] == rows
    keep = np.isfinite(best_cost) & mutual & (~np.isfinite(second) | (best_cost < ratio * second))
    return rows[keep].astype(np.intp), best[keep].astype(np.intp)


class FeatureDisplacementTracker(ReferenceTracker):
    """An object's position as a reference position plus the displacement of its texture features from a reference sighting.

    A :class:`~skills.vision.tracking.ReferenceTracker` whose new points pair with the reference's
    points of the same feature (:func:`pair_features`).

    Parameters
    ----------
    window : int
        Sightings that make the reference; unpaired sightings in a row that replace it.
    search_m : float
        Largest distance of a pair from its reference point (shifted by the displacement so far), m.
    min_pairs : int
        Pairs a sighting needs to give a position.
    ratio : float
        Lowe's ratio test on descriptor distances.
    """

    def __init__(self, window: int, search_m: float, min_pairs: int, ratio: float) -> None:
        self.search_m = float(search_m)
        self.ratio = float(ratio)
        super().__init__(window, min_pairs)

    def _index(self, points: NDArray[np.float64], extra: NDArray[np.float32]) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
        return points, extra

    def _pair(self, points: NDArray[np.float64], extra: NDArray[np.float32],
              index: tuple[NDArray[np.float64], NDArray[np.float32]]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        return pair_features(points, extra, index[0], index[1], self.search_m, self.ratio)

    def update(self, points: NDArray[np.float64], descriptors: NDArray[np.float32],
               position: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, int]:
        """The object's position (3,) from one sighting, or None, and the number of points paired.

        Parameters
        ----------
        points : ndarray, shape (n, 3)
            The sighting's points, m.
        descriptors : ndarray, shape (n, d)
            Their descriptors.
        position : ndarray, shape (3,)
            The sighting's own position estimate, m (used while the reference is being made).

        Returns
        -------
        position : ndarray, shape (3,) or None
            As :meth:`skills.vision.tracking.DisplacementTracker.update`.
        pairs : int
            Points paired with the reference.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        return self._update(points, np.asarray(descriptors, dtype=np.float32).reshape(len(points), -1), position)
