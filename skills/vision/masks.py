"""Image-region masks from sparse features (second paper §V-A: the colour histogram of an object's region)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def convex_hull_mask(shape: tuple[int, int], uv: NDArray[np.float64]) -> NDArray[np.bool_]:
    """The convex hull of image points as a mask.

    Parameters
    ----------
    shape : (int, int)
        Image height and width, pixels.
    uv : ndarray, shape (n, 2)
        Pixel coordinates (u column, v row); rounded to the nearest pixel.

    Returns
    -------
    ndarray, shape (height, width), bool
        True inside the hull, its border included; all False with fewer than three points.
    """
    mask = np.zeros(shape, np.uint8)
    if len(uv) >= 3:
        hull = cv2.convexHull(np.round(uv).astype(np.int32).reshape(-1, 1, 2))
        cv2.fillConvexPoly(mask, hull, 1)
    return mask.astype(bool)
