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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from skills.params import AccumulationParams, RigidMotionParams
from skills.vision.rigid_motion import RigidMotion, estimate_rigid_motion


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
        """Centre (3,) of the confirmed features (else of all) and their largest distance from it, m."""
        members = self.confirmed or self.features
        points = np.array([f.position for f in members]).reshape(-1, 3)
        centre = points.mean(axis=0)
        return centre, float(np.max(np.linalg.norm(points - centre, axis=1))) if len(points) else 0.0

    def update(self, before: FeatureSet, after: FeatureSet, rng: np.random.Generator) -> PushOutcome:
        """Apply one push: ``before`` and ``after`` are the stereo features of the frames around it.

        Returns the outcome; when the object did not move (or no motion could be estimated) the
        model is left unchanged so that another hypothesis can be pushed.
        """
        matched = match_features([np.stack(f.descriptors) for f in self.features], after.descriptors, self.accumulation)
        estimators = [i for i, f in enumerate(self.features) if f.estimates_motion]
        if not estimators:  # before the first confirmation the candidates estimate the motion
            estimators = [i for i, f in enumerate(self.features) if f.state is FeatureState.CANDIDATE]
        pairs = [i for i in estimators if matched[i] >= 0]
        if len(pairs) < 3:
            return PushOutcome(False, None)
        motion = estimate_rigid_motion(
            np.array([self.features[i].position for i in pairs]), after.points_base[matched[pairs]], self.motion, rng
        )
        if motion is None or not motion.moved(self.motion):
            return PushOutcome(False, motion)

        self.pushes += 1
        tolerance = self.motion.inlier_tolerance_m
        counts = dict(confirmed=0, dropped_candidates=0, excluded=0, discarded=0, descriptors_added=0)
        claimed = set(int(j) for j in matched[matched >= 0])
        kept: list[Feature] = []
        for feature, j in zip(self.features, matched):
            predicted = motion.apply(feature.position)[0]
            follows = j >= 0 and np.linalg.norm(after.points_base[j] - predicted) < tolerance
            feature.visible = j >= 0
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
        added = self._add_candidates(before, after, motion, claimed)
        return PushOutcome(True, motion, candidates_added=added, **counts)

    def _observe(self, feature: Feature, after: FeatureSet, index: int) -> int:
        """Move a feature to where it was seen; add the new descriptor if it looks different enough."""
        feature.position = after.points_base[index].copy()
        feature.uv = after.uv[index].copy()
        descriptor = after.descriptors[index]
        if _distances(descriptor[None], np.stack(feature.descriptors)).min() > self.accumulation.new_descriptor_distance:
            feature.descriptors.append(descriptor.copy())
            return 1
        return 0

    def _add_candidates(self, before: FeatureSet, after: FeatureSet, motion: RigidMotion, claimed: set[int]) -> int:
        """New points of ``after`` that moved with the object during the push or lie inside it."""
        unclaimed = np.array([j for j in range(len(after)) if j not in claimed], dtype=np.intp)
        if len(unclaimed) == 0:
            return 0
        moved_with = np.zeros(len(after), bool)
        if len(before):
            back = match_features([after.descriptors[j][None] for j in unclaimed], before.descriptors, self.accumulation)
            for j, i in zip(unclaimed, back):
                if i >= 0:
                    predicted = motion.apply(before.points_base[i])[0]
                    moved_with[j] = np.linalg.norm(after.points_base[j] - predicted) < self.motion.inlier_tolerance_m
        centre, extent = self.centre_and_extent()
        inside = np.linalg.norm(after.points_base - centre, axis=1) <= self.accumulation.inside_radius_frac * extent
        added = 0
        for j in unclaimed:
            if moved_with[j] or inside[j]:
                self._add(after, int(j))
                added += 1
        return added
