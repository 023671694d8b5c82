"""An object learned by pushing: features verified by the object's motion and accumulated over pushes.

The rules of the second attached paper (§IV, §V-A):

* The initial hypothesis' features are *candidates*. After a push the object's rigid motion is
  estimated from the features that may estimate it; candidates that moved with it become
  *confirmed*, the others are dropped.
* Only confirmed features estimate the motion (before the first confirmation: the candidates).
* New interest points become candidates when they moved in unison with the object during the last
  push, or lie inside it (near its centre compared with its extent); the next push verifies them.
* A confirmed feature that fails to follow the motion ``exclude_after_fails`` times no longer
  estimates it; after ``discard_after_fails_in_row`` failures in a row it is discarded.
* A confirmed feature seen again gets a new descriptor when its appearance differs enough from all
  the descriptors it has.

Matching across a push (ours; the paper only says SIFT): the stereo descriptors are *upright*
(keypoint angle 0), so a push that turns the object about the vertical by 20 degrees or more — most
pushes do — turns its texture in the image and leaves almost no descriptor matchable. The caller
therefore also hands in the after-frame's descriptors computed again at other in-plane keypoint
angles (:func:`describe_rotated`, ``AccumulationParams.rotation_search_deg``); each angle's matches
go through RANSAC and the angle whose motion the most pairs agree with wins (the upright one on a
tie). When no angle's ratio-tested matches show the object moving, each feature is paired with its
nearest descriptor without ratio test or cross-check and RANSAC must find ``loose_min_inliers``
pairs agreeing on a motion. Under the winning motion, features the ratio test left unmatched (the simulator's textures
repeat on every face of a box) are matched *guided*: the most similar descriptor among the after
points within the inlier tolerance of the feature's predicted position.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, Sequence

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.vision.rigid_motion import RigidMotion, RigidMotionParams, estimate_rigid_motion


class AccumulationParams(ParamGroup):
    """Accumulating an object's features over pushes (second paper, §V-A)."""

    inside_radius_frac: float = Field(
        0.8, gt=0, description="A new point lies inside the object within this fraction of the object's extent from its centre."
    )
    exclude_after_fails: int = Field(
        2, ge=1, description="Confirmed features that failed to follow the motion this often stop estimating it."
    )
    discard_after_fails_in_row: int = Field(
        4, ge=1, description="Confirmed features that failed this many times in a row are discarded."
    )
    new_descriptor_distance: float = Field(
        250.0, gt=0, description="A descriptor farther than this (SIFT L2) from all a feature has is added to it."
    )
    match_ratio: float = Field(0.8, gt=0, le=1, description="Lowe's ratio for matching features across a push.")
    match_max_distance: float = Field(350.0, gt=0, description="Largest SIFT L2 distance of a match across a push.")
    rotation_search_deg: tuple[float, ...] = Field(
        (-40.0, -30.0, -20.0, -10.0, 10.0, 20.0, 30.0, 40.0),
        description="In-plane keypoint angles at which the features after a push are described again, besides the upright "
        "descriptor, deg: the stereo SIFT descriptors are upright, and a push that turns the object by 20 degrees or more "
        "(most do) leaves almost none of them matchable; the angle whose matches agree on the most inliers wins (ours).",
    )
    loose_min_inliers: int = Field(
        8, ge=3, description="When no ratio-tested match set shows the object moving, nearest-descriptor pairs (no ratio test) "
        "must agree on a motion this many times: twice the strict minimum, as a third or more of such pairs are wrong (ours).",
    )
    prior_agreement_m: float = Field(
        0.01, gt=0, description="A push's motion from the descriptors that moves the features farther than this on average "
        "from where a motion found without them (an untextured object's regions, aligned to a few mm) puts them is the "
        "descriptors' mistake: the inlier tolerance, m (ours).",
    )


class FeatureState(str, Enum):
    CANDIDATE = "candidate"
    CONFIRMED = "confirmed"
    EXCLUDED = "excluded"  # confirmed, but no longer trusted to estimate the motion


@dataclass
class Feature:
    """One interest point of the object.

    Attributes
    ----------
    position : ndarray, shape (3,)
        Last known position in the base frame, m (moved with the object when not seen).
    uv : ndarray, shape (2,)
        Last image position in the left image, px.
    descriptors : list of ndarray, shape (128,)
    """

    id: int
    position: NDArray[np.float64]
    uv: NDArray[np.float64]
    descriptors: list[NDArray[np.float32]]
    state: FeatureState = FeatureState.CANDIDATE
    fails: int = 0
    fails_in_row: int = 0
    visible: bool = True
    observed: bool = True  # seen in the last scene where the object's motion puts it: uv is where it is now

    @property
    def estimates_motion(self) -> bool:
        return self.state is FeatureState.CONFIRMED


@dataclass(frozen=True)
class FeatureSet:
    """Stereo features of one frame: positions (n, 3) m, left-image points (n, 2) px, SIFT descriptors (n, 128)."""

    points_base: NDArray[np.float64]
    uv: NDArray[np.float64]
    descriptors: NDArray[np.float32]

    def __post_init__(self) -> None:
        n = len(self.points_base)
        if self.points_base.shape != (n, 3) or self.uv.shape != (n, 2) or self.descriptors.shape != (n, 128):
            raise ValueError(
                "FeatureSet: expected points_base (n, 3), uv (n, 2), descriptors (n, 128), got "
                f"{self.points_base.shape}, {self.uv.shape}, {self.descriptors.shape}"
            )

    def __len__(self) -> int:
        return len(self.points_base)


@dataclass(frozen=True)
class PushOutcome:
    """What one push taught: whether the object moved, how, and how the feature set changed."""

    moved: bool
    motion: RigidMotion | None
    confirmed: int = 0
    candidates_added: int = 0
    dropped_candidates: int = 0
    excluded: int = 0
    discarded: int = 0
    descriptors_added: int = 0
    angle_deg: float = 0.0  # the keypoint angle whose matches gave the motion
    matched: int = 0  # motion-estimating features matched at that angle
    guided: int = 0  # features matched guided by the motion
    implausible: int = 0  # motions that moved the object but no push makes (``ObjectModel.update``'s ``plausible``), passed over


def _distances(descriptors: NDArray[np.float32], others: NDArray[np.float32]) -> NDArray[np.float64]:
    """Euclidean distances (a, b) between two descriptor sets."""
    a = descriptors.astype(np.float64)
    b = others.astype(np.float64)
    return np.sqrt(np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0))


def match_features(
    descriptor_lists: list[NDArray[np.float32]], target: NDArray[np.float32], params: AccumulationParams
) -> NDArray[np.intp]:
    """For each feature (a stack (k, 128) of its descriptors) the index of its match in ``target`` (m, 128), or -1.

    A feature's distance to a target descriptor is the smallest over its own descriptors; a match
    passes Lowe's ratio test, lies within ``match_max_distance`` and is the target's best in return.
    """
    matches = np.full(len(descriptor_lists), -1, np.intp)
    if not descriptor_lists or len(target) == 0:
        return matches
    distance = np.stack([_distances(stack, target).min(axis=0) for stack in descriptor_lists])
    order = np.argsort(distance, axis=1)
    rows = np.arange(len(descriptor_lists))
    best = order[:, 0]
    best_distance = distance[rows, best]
    second = distance[rows, order[:, 1]] if distance.shape[1] > 1 else np.full(len(rows), np.inf)
    mutual = np.argmin(distance, axis=0)[best] == rows
    ok = mutual & (best_distance <= params.match_max_distance) & (best_distance < params.match_ratio * second)
    matches[ok] = best[ok]
    return matches


def describe_rotated(
    gray: NDArray[np.uint8], uv: NDArray[np.float64], fallback: NDArray[np.float32], angles_deg: Sequence[float], size_px: float
) -> list[tuple[float, NDArray[np.float32]]]:
    """SIFT descriptors (n, 128) at the points ``uv`` (n, 2) with the keypoint turned by each of ``angles_deg``.

    Angles are OpenCV keypoint angles, deg (the sign follows OpenCV's convention, the search is symmetric); points OpenCV drops (too
    close to the border) keep their ``fallback`` descriptor (the upright one), so row i is always point i.
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    if len(uv) == 0 or not len(angles_deg):
        return []
    sift = cv2.SIFT_create()
    out = []
    for angle in angles_deg:
        keypoints = [cv2.KeyPoint(float(u), float(v), float(size_px), float(angle % 360.0), 0.0, 0, i) for i, (u, v) in enumerate(uv)]
        kept, descriptors = sift.compute(gray, keypoints)
        rotated = np.array(fallback, dtype=np.float32, copy=True)
        if descriptors is not None:
            rotated[[k.class_id for k in kept]] = descriptors
        out.append((float(angle), rotated))
    return out


@dataclass
class ObjectModel:
    """The features of one object being learned, and the rules that verify and accumulate them."""

    accumulation: AccumulationParams
    motion: RigidMotionParams
    features: list[Feature] = field(default_factory=list)
    pushes: int = 0
    _next_id: int = 0

    @classmethod
    def from_hypothesis(
        cls, features: FeatureSet, accumulation: AccumulationParams, motion: RigidMotionParams
    ) -> "ObjectModel":
        """A model whose candidates are an initial hypothesis' features."""
        model = cls(accumulation, motion)
        for i in range(len(features)):
            model._add(features, i)
        return model

    def _add(self, features: FeatureSet, index: int) -> None:
        self.features.append(
            Feature(self._next_id, features.points_base[index].copy(), features.uv[index].copy(), [features.descriptors[index].copy()])
        )
        self._next_id += 1

    def of_state(self, *states: FeatureState) -> list[Feature]:
        return [f for f in self.features if f.state in states]

    @property
    def confirmed(self) -> list[Feature]:
        """Confirmed features, including those excluded from motion estimation."""
        return self.of_state(FeatureState.CONFIRMED, FeatureState.EXCLUDED)

    def centre_and_extent(self) -> tuple[NDArray[np.float64], float]:
        """Centre (3,) of the confirmed features (else of all; NaN without features) and their largest distance from it, m."""
        members = self.confirmed or self.features
        points = np.array([f.position for f in members]).reshape(-1, 3)
        if not len(points):  # every feature dropped (a push verified by its regions alone): no centre, nothing lies inside
            return np.full(3, np.nan), 0.0
        centre = points.mean(axis=0)
        return centre, float(np.max(np.linalg.norm(points - centre, axis=1)))

    def update(
        self,
        before: FeatureSet,
        after: FeatureSet,
        rng: np.random.Generator,
        rotated: Sequence[tuple[float, NDArray[np.float32]]] = (),
        prior: RigidMotion | None = None,
        members: NDArray[np.intp] | None = None,
        plausible: Callable[[RigidMotion], bool] | None = None,
    ) -> PushOutcome:
        """Apply one push: ``before`` and ``after`` are the stereo features of the frames around it.

        ``rotated``: the after features described again at other keypoint angles, (angle in deg,
        descriptors (n, 128)) pairs from :func:`describe_rotated`; the upright ``after.descriptors``
        are always tried. ``prior``: a motion found without descriptors (an object without texture: its
        region centroids, :func:`skills.vision.reidentify.centroid_motion`), taken when the descriptors
        verify none; the features then follow it by the guided match alone. ``members``: the indices
        of ``after`` that are the object by its regions (the hypothesis the prior came from); when the
        prior is taken, a feature follows when one of them lies within the inlier tolerance of where
        the prior puts it, whatever its descriptor (uniform edges' descriptors all look alike), and
        the members no feature claimed become candidates: the model keeps its confirmed features
        instead of being seeded anew (issue 18). ``plausible``: whether a motion that moved the object can be the push's
        (the caller knows the push's direction); a descriptor motion it rejects is passed over for the next best (a
        look-alike neighbour's features agree on a motion no push makes; ``PushOutcome.implausible`` counts them). Returns
        the outcome; when the object did not move (or no motion could be
        estimated) the model is left unchanged so that another hypothesis can be pushed.
        """
        stacks = [np.stack(f.descriptors) for f in self.features]
        estimators = [i for i, f in enumerate(self.features) if f.estimates_motion]
        if not estimators:  # before the first confirmation the candidates estimate the motion
            estimators = [i for i, f in enumerate(self.features) if f.state is FeatureState.CANDIDATE]
        old = np.array([f.position for f in self.features]).reshape(-1, 3)
        best = None  # (inliers, angle, descriptors, matched, motion, pairs)
        rejected = [0]  # moved motions ``plausible`` turned down

        def acceptable(motion: RigidMotion | None) -> bool:
            if motion is None or plausible is None or not motion.moved(self.motion) or plausible(motion):
                return motion is not None
            rejected[0] += 1
            return False

        options = sorted([(0.0, after.descriptors)] + [(float(a), d) for a, d in rotated], key=lambda o: abs(o[0]))
        for angle, descriptors in options:
            matched = match_features(stacks, descriptors, self.accumulation)
            pairs = [i for i in estimators if matched[i] >= 0]
            if len(pairs) < 3:
                continue
            motion = estimate_rigid_motion(old[pairs], after.points_base[matched[pairs]], self.motion, rng)
            if acceptable(motion) and (best is None or int(motion.inliers.sum()) > best[0]):
                best = (int(motion.inliers.sum()), angle, descriptors, matched, motion, len(pairs))
        if best is None or not best[4].moved(self.motion):  # the ratio test may have left too few pairs: loosely again
            loose = self._loose_motion(stacks, estimators, old, after, options, rng, acceptable)
            if loose is not None and (best is None or loose[0] > best[0]):
                best = loose
        by_regions = None  # the after points that are the object by its regions, when the prior gives the motion
        if prior is not None and prior.moved(self.motion) and (best is None or not best[4].moved(self.motion)
                                                              or self._disagree(best[4], prior, old)):
            best = (0, 0.0, after.descriptors, np.full(len(self.features), -1, np.intp), prior, 0)
            by_regions = None if members is None else np.asarray(members, dtype=np.intp).reshape(-1)
        if best is None:
            return PushOutcome(False, None, implausible=rejected[0])
        _, angle, descriptors, matched, motion, n_pairs = best
        if not motion.moved(self.motion):
            return PushOutcome(False, motion, angle_deg=angle, matched=n_pairs, implausible=rejected[0])

        self.pushes += 1
        tolerance = self.motion.inlier_tolerance_m
        counts = dict(confirmed=0, dropped_candidates=0, excluded=0, discarded=0, descriptors_added=0)
        claimed = set(int(j) for j in matched[matched >= 0])
        predictions = motion.apply(old)
        guided = 0
        kept: list[Feature] = []
        for feature, stack, j, predicted in zip(self.features, stacks, matched, predictions):
            follows = j >= 0 and np.linalg.norm(after.points_base[j] - predicted) < tolerance
            if not follows:  # guided by the motion: the most similar descriptor (or the object's nearest point) where it should be now
                g = (self._guided_match(stack, predicted, after, descriptors, claimed) if by_regions is None
                     else self._region_match(predicted, after, by_regions, claimed))
                if g >= 0:
                    j, follows = g, True
                    claimed.add(g)
                    guided += 1
            feature.visible = j >= 0
            feature.observed = follows  # seen elsewhere (j >= 0, not following): visible, but its uv is still the old one
            if feature.state is FeatureState.CANDIDATE:
                if follows:
                    feature.state = FeatureState.CONFIRMED
                    counts["confirmed"] += 1
                    counts["descriptors_added"] += self._observe(feature, after, j)
                    kept.append(feature)
                else:
                    counts["dropped_candidates"] += 1
                continue
            if follows:
                feature.fails_in_row = 0
                counts["descriptors_added"] += self._observe(feature, after, j)
            else:
                feature.position = predicted  # unseen or mismatched: it moved with the object
                if j >= 0:  # seen somewhere the object's motion does not explain
                    feature.fails += 1
                    feature.fails_in_row += 1
                    if feature.state is FeatureState.CONFIRMED and feature.fails >= self.accumulation.exclude_after_fails:
                        feature.state = FeatureState.EXCLUDED
                        counts["excluded"] += 1
                    if feature.fails_in_row >= self.accumulation.discard_after_fails_in_row:
                        counts["discarded"] += 1
                        continue
            kept.append(feature)
        self.features = kept
        added = self._add_candidates(before, after, descriptors, motion, claimed, by_regions)
        return PushOutcome(True, motion, candidates_added=added, angle_deg=angle, matched=n_pairs, guided=guided,
                           implausible=rejected[0], **counts)

    def _loose_motion(self, stacks, estimators, old, after: FeatureSet, options, rng: np.random.Generator,
                      acceptable: Callable[[RigidMotion | None], bool] = lambda motion: motion is not None):
        """A motion from each feature's nearest after descriptor (no ratio test, no cross-check), if it moved the object.

        Every estimating feature pairs with its nearest descriptor within ``match_max_distance``; a
        motion counts only with ``loose_min_inliers`` agreeing pairs, and only its inlier pairs stay
        matched. Returns (inliers, angle, descriptors, matched, motion, pairs) or None.
        """
        best = None
        for angle, descriptors in options:
            if not estimators or len(descriptors) == 0:
                break
            distance = np.stack([_distances(stacks[i], descriptors).min(axis=0) for i in estimators])
            nearest = np.argmin(distance, axis=1)
            close = distance[np.arange(len(estimators)), nearest] <= self.accumulation.match_max_distance
            pairs = np.asarray(estimators, dtype=np.intp)[close]
            if len(pairs) < self.accumulation.loose_min_inliers:
                continue
            motion = estimate_rigid_motion(old[pairs], after.points_base[nearest[close]], self.motion, rng)
            if motion is None or int(motion.inliers.sum()) < self.accumulation.loose_min_inliers or not motion.moved(self.motion):
                continue
            if not acceptable(motion):  # a motion no push makes (``update``'s ``plausible``)
                continue
            if best is None or int(motion.inliers.sum()) > best[0]:
                matched = np.full(len(stacks), -1, np.intp)
                matched[pairs[motion.inliers]] = nearest[close][motion.inliers]
                best = (int(motion.inliers.sum()), angle, descriptors, matched, motion, len(pairs))
        return best

    def _disagree(self, motion: RigidMotion, prior: RigidMotion, old: NDArray[np.float64]) -> bool:
        """Whether the descriptors' motion takes the features (n, 3) elsewhere than ``prior``, by ``prior_agreement_m`` on average.

        Descriptors of uniform edges all look alike: a motion they agree on can be any (ours).
        """
        return float(np.mean(np.linalg.norm(motion.apply(old) - prior.apply(old), axis=1))) > self.accumulation.prior_agreement_m

    def _guided_match(self, stack: NDArray[np.float32], predicted: NDArray[np.float64], after: FeatureSet,
                      descriptors: NDArray[np.float32], claimed: set[int]) -> int:
        """The unclaimed after point within the inlier tolerance of ``predicted`` whose descriptor is nearest, or -1."""
        near = np.flatnonzero(np.linalg.norm(after.points_base - predicted, axis=1) < self.motion.inlier_tolerance_m)
        near = np.array([j for j in near if int(j) not in claimed], dtype=np.intp)
        if len(near) == 0:
            return -1
        distance = _distances(stack, descriptors[near]).min(axis=0)
        k = int(np.argmin(distance))
        return int(near[k]) if distance[k] <= self.accumulation.match_max_distance else -1

    def _region_match(self, predicted: NDArray[np.float64], after: FeatureSet, members: NDArray[np.intp], claimed: set[int]) -> int:
        """The unclaimed point of ``members`` (indices of ``after``, the object by its regions) nearest ``predicted`` (3,)
        within the inlier tolerance, or -1: the regions verified the motion, the descriptors of uniform edges cannot."""
        free = np.array([j for j in members if int(j) not in claimed], dtype=np.intp)
        if len(free) == 0:
            return -1
        distance = np.linalg.norm(after.points_base[free] - predicted, axis=1)
        k = int(np.argmin(distance))
        return int(free[k]) if distance[k] < self.motion.inlier_tolerance_m else -1

    def _observe(self, feature: Feature, after: FeatureSet, index: int) -> int:
        """Move a feature to where it was seen; add the new descriptor if it looks different enough."""
        feature.position = after.points_base[index].copy()
        feature.uv = after.uv[index].copy()
        descriptor = after.descriptors[index]
        if _distances(descriptor[None], np.stack(feature.descriptors)).min() > self.accumulation.new_descriptor_distance:
            feature.descriptors.append(descriptor.copy())
            return 1
        return 0

    def _add_candidates(self, before: FeatureSet, after: FeatureSet, descriptors: NDArray[np.float32], motion: RigidMotion,
                        claimed: set[int], members: NDArray[np.intp] | None = None) -> int:
        """New points of ``after`` that moved with the object during the push, lie inside it, or are among ``members``.

        ``descriptors``: the after points' descriptors at the keypoint angle that matched the push;
        ``members``: indices of ``after`` that are the object by its regions (a push verified by them).
        """
        unclaimed = np.array([j for j in range(len(after)) if j not in claimed], dtype=np.intp)
        if len(unclaimed) == 0:
            return 0
        moved_with = np.zeros(len(after), bool)
        if len(before):
            back = match_features([descriptors[j][None] for j in unclaimed], before.descriptors, self.accumulation)
            for j, i in zip(unclaimed, back):
                if i >= 0:
                    predicted = motion.apply(before.points_base[i])[0]
                    moved_with[j] = np.linalg.norm(after.points_base[j] - predicted) < self.motion.inlier_tolerance_m
        centre, extent = self.centre_and_extent()
        inside = np.linalg.norm(after.points_base - centre, axis=1) <= self.accumulation.inside_radius_frac * extent
        if members is not None:
            inside[members] = True
        added = 0
        for j in unclaimed:
            if moved_with[j] or inside[j]:
                self._add(after, int(j))
                added += 1
        return added
