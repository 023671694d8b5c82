"""An object's centre on the table from points that trace its outline (issue 18: uniformly coloured objects).

A uniformly coloured object gives no point features on its surface; its stereo points are those of its
region edges (:mod:`skills.vision.regions`): the silhouette, the rim of its top and the line where it
meets the table. Seen from above, all of them lie on the object's footprint boundary in the table plane:
a cylinder's on a circle of its radius about its axis, a box's on the rectangle of its top face. Their
median is not the centre (the camera-facing part of the outline has more points), and the shift of
point features behind their median (``PushParams.surface_to_centre_m``, for texture on the near face)
puts it behind the object. The footprint's centre is found instead by fitting both shapes to the points'
(x, y): a circle (algebraic fit refined by Gauss-Newton) and the minimum-area rectangle of their convex
hull; the one whose boundary the points lie closer to gives the centre.

No simulator, tree or viewer imports: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from skills.config import ParamGroup


class FootprintParams(ParamGroup):
    """The footprint fit of an object outlined by region edge points (issue 18, ``ExploreParams.outline_footprint``)."""

    min_points: int = Field(8, ge=3, description="Fewest outline points a footprint is fitted to; fewer: no footprint.")
    min_radius_m: float = Field(0.01, gt=0, description="Smallest circle radius taken as a cylinder's, m.")
    max_radius_m: float = Field(0.08, gt=0, description="Largest circle radius taken as a cylinder's, m (the graspable objects').")
    min_arc_deg: float = Field(
        150.0, ge=0, le=360, description="A circle is taken only when the points cover at least this much of it about "
        "its centre (bearing bins of arc_bin_deg holding a point), deg (a shorter arc, or a few clusters, fit circles of "
        "any radius)."
    )
    arc_bin_deg: float = Field(15.0, gt=0, le=90, description="The bearing bins min_arc_deg counts, deg.")
    trim_mads: float = Field(
        3.0, gt=0, description="Points farther from the first fit's boundary than this many median absolute deviations "
        "(at least trim_floor_m) are dropped and the shape fitted again (stray stereo points)."
    )
    trim_floor_m: float = Field(0.004, ge=0, description="The least trimming distance, m (the stereo noise).")
    min_side_m: float = Field(
        0.02, ge=0, description="A rectangle with a side shorter than this is no footprint, m (the points trace one edge "
        "or face of the object, not its outline; the objects' sides are 5 cm or more)."
    )
    chords: bool = Field(
        True, description="Points that lie along one line (the minimum-area rectangle thinner than min_side_m but at least "
        "min_side_m long: a uniform cylinder's two silhouette edges, whose top rim and bottom line run along the stereo "
        "pair's epipolar lines and give no points) give the centre of that chord: for a cylinder its axis (the chord "
        "between the tangent points lies r^2/d, under a mm, in front of it). Off: such points give no footprint."
    )
    region_radius_m: float = Field(
        0.09, ge=0, description="A hypothesis' footprint is fitted to its points and to the points of its region's outline "
        "(the region most of its edge points outline) lying this close to its median, m (ours: a cylinder's other "
        "silhouette edge lies a diameter, up to 9 cm, away; 0: the hypothesis' points alone)."
    )
    rectangles: bool = Field(
        True, description="Fit the minimum-area rectangle (a box's top) as well as the circle; off: circles only (no "
        "circle accepted: no footprint)."
    )


@dataclass(frozen=True)
class Footprint:
    """An object's footprint on the table fitted to its outline points.

    Attributes
    ----------
    kind : str
        ``"circle"``, ``"rectangle"`` or ``"chord"`` (the points lie along one line: its middle).
    centre : ndarray, shape (2,)
        Its centre (x, y), m.
    size : ndarray, shape (2,)
        The circle's (diameter, diameter) or the rectangle's side lengths, m.
    angle_rad : float
        The rectangle's first side's direction (0 for a circle), rad.
    rms_m : float
        Root mean square distance of the (kept) points to the shape's boundary, m.
    points : int
        The points kept.
    """

    kind: str
    centre: NDArray[np.float64]
    size: NDArray[np.float64]
    angle_rad: float
    rms_m: float
    points: int


def _xy(points: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] < 2:
        raise ValueError(f"points must be (n, 2) or (n, 3), got {a.shape}")
    return a[:, :2]


def fit_circle(points: ArrayLike, iterations: int = 10) -> tuple[NDArray[np.float64], float]:
    """Least-squares circle through points (n >= 3, 2 or 3 columns; only x, y used).

    The algebraic (Kasa) fit, refined by Gauss-Newton on the geometric distances.

    Parameters
    ----------
    points : array_like, shape (n, 2) or (n, 3)
        m.
    iterations : int
        Gauss-Newton steps.

    Returns
    -------
    centre : ndarray, shape (2,)
        m.
    radius : float
        m.
    """
    xy = _xy(points)
    if len(xy) < 3:
        raise ValueError("a circle needs 3 points")
    a = np.column_stack((xy, np.ones(len(xy))))
    sol = np.linalg.lstsq(a, -(xy ** 2).sum(axis=1), rcond=None)[0]
    centre = -0.5 * sol[:2]
    radius = float(np.sqrt(max(centre @ centre - sol[2], 1e-12)))
    for _ in range(iterations):
        d = xy - centre
        rho = np.linalg.norm(d, axis=1)
        ok = rho > 1e-9
        if ok.sum() < 3:
            break
        u = d[ok] / rho[ok, None]
        jac = np.column_stack((-u, -np.ones(ok.sum())))  # d(rho - r)/d(cx, cy, r)
        step = np.linalg.lstsq(jac, -(rho[ok] - radius), rcond=None)[0]
        centre, radius = centre + step[:2], radius + float(step[2])
        if float(np.abs(step).max()) < 1e-7:
            break
    return centre, abs(radius)


def arc_coverage_deg(points: ArrayLike, centre: ArrayLike, bin_deg: float = 15.0) -> float:
    """How much of the circle about ``centre`` (2,) the points (n, 2|3) cover, deg: the bearing bins of ``bin_deg`` they
    occupy (two clusters, as a cylinder's two silhouette edges, cover a bin or two each, whatever circle passes them)."""
    d = _xy(points) - np.asarray(centre, dtype=float)[:2]
    if not len(d):
        return 0.0
    bins = np.floor(np.degrees(np.arctan2(d[:, 1], d[:, 0]) + np.pi) / bin_deg).astype(int)
    return float(len(np.unique(bins)) * bin_deg)


def _turn(o: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """The z of (a - o) x (b - o): > 0 for a left turn."""
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def convex_hull(points: ArrayLike) -> NDArray[np.float64]:
    """The convex hull (k, 2) of points (n, 2|3), counter-clockwise (Andrew's monotone chain)."""
    xy = np.unique(_xy(points), axis=0)
    if len(xy) < 3:
        return xy

    def half(seq):
        out: list[NDArray[np.float64]] = []
        for p in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(xy), half(xy[::-1])
    return np.array(lower[:-1] + upper[:-1])


def min_area_rectangle(points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The smallest rectangle holding points (n >= 1, 2|3 columns): one of its sides lies along a hull edge.

    Returns
    -------
    centre : ndarray, shape (2,)
        m.
    size : ndarray, shape (2,)
        Side lengths along ``angle`` and across it, m.
    angle : float
        Direction of the first side, rad in [0, pi/2).
    """
    hull = convex_hull(points)
    if len(hull) < 3:
        c = hull.mean(axis=0) if len(hull) else np.zeros(2)
        return c, (np.ptp(hull, axis=0) if len(hull) else np.zeros(2)), 0.0
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    best = None
    for angle in angles:
        c, s = np.cos(angle), np.sin(angle)
        local = hull @ np.array([[c, -s], [s, c]])  # coordinates along (c, s) and (-s, c)
        low, high = local.min(axis=0), local.max(axis=0)
        area = float(np.prod(high - low))
        if best is None or area < best[0]:
            mid = 0.5 * (low + high)
            best = (area, np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1]]), high - low, float(angle))
    return best[1], best[2], best[3]


def rectangle_distance(points: ArrayLike, centre: ArrayLike, size: ArrayLike, angle: float) -> NDArray[np.float64]:
    """Unsigned distances (n,) of points (n, 2|3) to the boundary of the rectangle (``min_area_rectangle``'s), m."""
    c, s = np.cos(angle), np.sin(angle)
    local = np.abs((_xy(points) - np.asarray(centre, dtype=float)) @ np.array([[c, -s], [s, c]]))
    excess = local - 0.5 * np.asarray(size, dtype=float)
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)  # > 0 outside the rectangle
    return np.where(outside > 0, outside, -excess.max(axis=1))  # inside: the distance to the nearest side


def _trimmed(distances: NDArray[np.float64], params: FootprintParams) -> NDArray[np.bool_]:
    mad = float(np.median(np.abs(distances - np.median(distances))))
    return distances <= max(params.trim_mads * 1.4826 * mad + float(np.median(distances)), params.trim_floor_m)


def _circle(xy: NDArray[np.float64], params: FootprintParams) -> Footprint | None:
    centre, radius = fit_circle(xy)
    keep = _trimmed(np.abs(np.linalg.norm(xy - centre, axis=1) - radius), params)
    if keep.sum() >= params.min_points and keep.sum() < len(xy):
        centre, radius = fit_circle(xy[keep])
    kept = xy[keep]
    if not (params.min_radius_m <= radius <= params.max_radius_m) or arc_coverage_deg(kept, centre, params.arc_bin_deg) < params.min_arc_deg:
        return None
    rms = float(np.sqrt(np.mean((np.linalg.norm(kept - centre, axis=1) - radius) ** 2)))
    return Footprint("circle", centre, np.array([2 * radius, 2 * radius]), 0.0, rms, int(len(kept)))


def _chord_centre(xy: NDArray[np.float64], centre: NDArray[np.float64], size: NDArray[np.float64], angle: float,
                  camera_xy: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """The centre (2,) of a cylinder whose two silhouette edges are points along one line: halfway between the means of
    its two halves, moved away from the camera at ``camera_xy`` (2,) by h^2 / m (h the half chord, m the camera's distance:
    the tangent points' chord lies that far in front of the axis)."""
    long = angle if size[0] >= size[1] else angle + np.pi / 2
    along = (xy - centre) @ np.array([np.cos(long), np.sin(long)])
    near, far = xy[along < 0], xy[along >= 0]
    if not (len(near) and len(far)):
        return centre
    middle = 0.5 * (near.mean(axis=0) + far.mean(axis=0))
    if camera_xy is None:
        return middle
    sight = middle - np.asarray(camera_xy, dtype=float)[:2]
    m = float(np.linalg.norm(sight))
    h = 0.5 * float(np.linalg.norm(far.mean(axis=0) - near.mean(axis=0)))
    return middle + (h * h / m) * sight / m if m > h else middle


def _rectangle(xy: NDArray[np.float64], params: FootprintParams, camera_xy: NDArray[np.float64] | None = None) -> Footprint | None:
    """The minimum-area rectangle, a ``"chord"`` when thinner than min_side_m (None when also shorter, or chords off)."""
    centre, size, angle = min_area_rectangle(xy)
    keep = _trimmed(rectangle_distance(xy, centre, size, angle), params)
    if keep.sum() >= params.min_points and keep.sum() < len(xy):
        centre, size, angle = min_area_rectangle(xy[keep])
    kept = xy[keep]
    if float(np.min(size)) < params.min_side_m:
        if not params.chords or float(np.max(size)) < params.min_side_m:
            return None
        return Footprint("chord", _chord_centre(kept, centre, size, angle, camera_xy), size, angle, float("inf"), int(len(kept)))
    rms = float(np.sqrt(np.mean(rectangle_distance(kept, centre, size, angle) ** 2)))
    return Footprint("rectangle", centre, size, angle, rms, int(len(kept)))


def outline_footprint(points: ArrayLike, params: FootprintParams = FootprintParams(),
                      camera_xy: ArrayLike | None = None) -> Footprint | None:
    """The footprint of an object whose points (n, 3) (or (n, 2): x, y on the table) trace its outline.

    A circle and (with ``params.rectangles``) the minimum-area rectangle are fitted to the points' (x, y), each refitted
    once without the points far from its boundary; the one the kept points lie closer to (root mean square distance)
    is the footprint. A circle counts only with a radius in [min_radius_m, max_radius_m] and an arc of min_arc_deg.
    Points along one line (the rectangle thinner than ``min_side_m``, longer than it) give a ``"chord"`` (with
    ``params.chords``), its middle the centre, when no circle fits.

    Parameters
    ----------
    points : array_like, shape (n, 3) or (n, 2)
        The outline points, base frame (z up), m.
    params : FootprintParams
    camera_xy : array_like, shape (2,), optional
        The camera's (x, y), m: a chord's centre lies behind the chord as seen from it (without: the chord's middle).

    Returns
    -------
    Footprint or None
        None with fewer than ``min_points`` points, or neither a circle nor a rectangle nor a chord.
    """
    xy = _xy(points)
    if len(xy) < params.min_points:
        return None
    circle = _circle(xy, params)
    rectangle = _rectangle(xy, params, None if camera_xy is None else np.asarray(camera_xy, dtype=float)[:2])
    if rectangle is not None and rectangle.kind == "rectangle" and not params.rectangles:
        rectangle = None
    shapes = [s for s in (circle, rectangle) if s is not None]
    return min(shapes, key=lambda s: s.rms_m) if shapes else None
