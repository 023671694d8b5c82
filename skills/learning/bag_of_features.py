"""Bag-of-features object recognition (second attached paper, §V): visual words, histograms, chi-squared kNN.

* A *vocabulary* of ``n_words`` visual words is learned by k-means over many SIFT descriptors.
* An object view is a normalised histogram of its descriptors' nearest words, plus a normalised
  hue-saturation histogram of its image region (the paper's second cue).
* Two views differ by ``d = chi2(bof_a, bof_b) + color_weight * chi2(color_a, color_b)`` with
  ``chi2(a, b) = 1/2 sum (a - b)^2 / (a + b)`` (0 for equal histograms, 1 for disjoint ones). The
  combination is a weighted sum because both distances share the same [0, 1] scale. Colour weighs
  more (``color_weight`` 3): a segment of 10-50 features fills few of the 1000 words, so even two
  views of one object stay 0.4-1 apart in words, while the region's colour histogram is dense and
  stable; the words still separate objects of similar colour.
* Issue 18, objects without texture: a view may also hold a *region histogram* (the hue and
  elongation of the uniform regions of its image region, :func:`skills.vision.regions.region_histogram`),
  which adds ``region_weight * chi2(regions_a, regions_b)`` when both views hold one and
  ``region_weight * region_absent_distance`` when only one does (a uniform object against a textured
  one); two views without (every textured view, and every view with the region features off) are
  compared exactly as before, so the textured objects' figures do not change.
* A query is labelled by its ``k`` nearest stored views (majority, ties to the nearest); it is
  rejected as unknown when even the nearest view is farther than ``reject_distance_alone`` (a query decided
  alone) or ``reject_distance`` (queries of several pushes decided together), or when the
  nearest view of any other object is less than ``reject_ratio`` times as far as the winner's
  nearest view (Lowe's ratio test over objects rather than descriptors: ours).
* Evidence over pushes (``evidence_pushes``, ``evidence``): the queries after several pushes of one object are
  decided together (:meth:`ObjectDatabase.recognise_all`). By default their histograms are accumulated (the mean of
  the word, colour and region histograms of every push of the hypothesis so far), as the seed accumulates an
  object's features over pushes, and the rule decides on that one histogram; ``evidence = "distance"`` decides on
  the queries' mean distance to every view instead (session 8's rule).
* Word weighting (ours, ``idf_weighting``): each word's share is multiplied by its inverse document frequency over
  the database's views, ``log((1 + n_views) / (1 + views holding the word))``, and the histogram normalised
  again, so that words every object shows (table edges, common corners) count less than distinctive ones.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field
from sklearn.cluster import MiniBatchKMeans

from skills.check import check_descriptors
from skills.config import ParamGroup


class BagOfFeaturesParams(ParamGroup):
    """Bag-of-features recognition (second paper, §V-B and §VI): vocabulary, histograms, kNN."""

    n_words: int = Field(1000, ge=2, description="Visual words in the vocabulary (the paper's 1000).")
    vocabulary_features: int = Field(50000, ge=2, description="SIFT descriptors the vocabulary is learned from (the paper's 50000).")
    vocabulary_images: int = Field(25, ge=1, description="Scene images those descriptors come from (the paper's 25).")
    kmeans_iterations: int = Field(100, ge=1, description="Mini-batch k-means passes when learning the vocabulary.")
    k_neighbours: int = Field(3, ge=1, description="Neighbours of the k-nearest-neighbour decision (the paper's 3).")
    hue_bins: int = Field(16, ge=1, description="Hue bins of the colour histogram.")
    saturation_bins: int = Field(4, ge=1, description="Saturation bins of the colour histogram.")
    color_observed_only: bool = Field(
        False, description="Issue 13 (test scenes 17 and 33): the colour region after a push (a learned view's and a query's) "
        "spans only the confirmed features seen where the push's motion puts them. A confirmed feature matched somewhere "
        "the motion does not explain counts as visible but keeps its image position from before the push, where the object "
        "no longer is: the convex hull reaches back over the table (learning obj11: 31-56 % of the region table after "
        "pushes 2-8; the learned views of 10 of the 15 pushed objects hold 27-46 % table colour, median), so that a query "
        "whose region stays on the object matches none of its object's views. Off (session 9's region): measured by a full "
        "study (session 11) it cleans the learned views (0.00-0.07 table colour) and fixes scenes 17 and 33, but scenes 3 "
        "and 16, right only through table colour, turn unknown (test 93.3 % after 5 pushes either way), and the "
        "reject_distance the validation scenes choose with it on (1.59) rejects only 90 % of the test's unknown objects.")
    color_hue_spread: float = Field(
        0.0, ge=0, le=0.5, description="Issue 13 (soft hue binning, ours): before the colour chi-squared distance every "
        "hue-saturation histogram (a view's and a query's) gives this share of each hue bin to each of its two neighbouring "
        "hue bins (circular, the same saturation bin), so that a hue shifted by a bin stays close; 0: the plain histograms. "
        "Off, measured (session 12, the saved validation queries after 5 pushes, 15+10 scenes, the same 12 of 13 known "
        "right at every spread): the farthest right known object and the nearest unknown one lie, with color_observed_only "
        "on, at 1.390 / 1.623 (spread 0), 1.299 / 1.495 (0.1), 1.291 / 1.438 (0.15), 1.279 / 1.360 (0.25): the unknown "
        "objects come nearer faster and the gap shrinks; off at 1.507 / 1.569, 1.394 / 1.407, 1.302 / 1.356, "
        "1.206 / 1.285 (no better than 0 until 0.25). With it on and 0.1 the default reject_distance rejects 70 % of the "
        "validation's unknown objects (100 % at 0). The hue mismatch it was meant for is not "
        "shading: test scene 43's box was turned 41 degrees by a first push its verification missed, and its queries "
        "show faces 62-102 degrees from the learning yaw (words chi-squared 0.96 from every own view).")
    color_weight: float = Field(
        3.0, ge=0, description="Weight of the colour chi-squared distance against the word one (the paper gives none; "
        "chosen with the two rejection values on validation scenes disjoint from the benchmark's)."
    )
    region_weight: float = Field(
        1.0, ge=0, description="Weight of the region histograms' chi-squared distance (issue 18) when both views hold one "
        "(ours: the words of uniform edges say little, the colour alone confuses objects of one hue).")
    region_absent_distance: float = Field(
        1.0, ge=0, le=1, description="The region term's distance when only one of two views holds a region histogram "
        "(1: as disjoint histograms; a uniform object is not a textured one). A query holding one against a view holding "
        "none: region_absent_view_distance.")
    region_absent_view_distance: float = Field(
        0.0, ge=0, le=1, description="Issue 18: the region term's distance when the QUERY holds a region histogram and "
        "the view does not (region_absent_distance the other way round). A region histogram exists only when a detected "
        "uniform region lies mostly inside the hull of the view's features, so a uniform object's views and queries "
        "hold one by chance of their features' spread: of the store's 70 learned uniform views 6 do, of its 49 uniform "
        "queries 6 (0 of the textured ones). With 1 a query holding one (a region re-seeded hypothesis' snapshot, and "
        "every later query accumulated with it) lay 1 farther from each of its own object's views lacking one than "
        "their words and colour say (saved queries: 1.57-1.71 from their own object, over reject_distance 1.55): "
        "bench recognition --uniform-only's rejections at push 5. 0: such a query is compared by its words and colour "
        "(and by region where the view holds one too); the textured queries hold none, so their figures are unchanged.")
    reject_distance: float = Field(
        1.55, gt=0, description="Queries decided together (evidence over pushes) farther than this (combined distance) from "
        "every stored view are an unknown object (one query alone: reject_distance_alone). "
        "1.55 with accumulated histograms over all pushes and idf weighting: the middle of the gap, on bench recognition's "
        "validation scenes after 5 pushes (`--validation`, seeds and unknown objects the test scenes never show), between "
        "the farthest correctly recognised known object (1.509) and the nearest unknown one (1.569) (session 9); 1.75 with "
        "session 8's rule (evidence 'distance' over 2 pushes, no idf), 1.6 before."
    )
    reject_distance_alone: float = Field(
        1.75, gt=0, description="reject_distance for a query decided alone (an initial hypothesis, the first push; every "
        "query with evidence_pushes 1): one query's sparse word histogram lies farther from every view than several "
        "accumulated ones. 1.75, session 8's reject_distance chosen on the validation scenes, where the queries after "
        "0 and 1 pushes were decided alone as now: with it their validation figures are session 8's (77.8 / 75.0 % "
        "known right, 84.6 / 90.0 % unknown rejected) instead of 75.6 / 68.2 % and 100 / 100 % with 1.55.")
    reject_ratio: float = Field(
        1.04, ge=1, description="A query is also unknown when another object's nearest view is less than this many times "
        "as far as the winner's nearest view (an unknown object lies about as far from several known ones); 1 turns it off. "
        "Chosen on the validation scenes with reject_distance in session 8; with session 9's rule 1.0-1.04 give the same "
        "validation figures, so it stays."
    )
    evidence_pushes: int = Field(
        0, ge=0, description="Queries after pushes combined into one decision: the query after push j is decided with the "
        "queries after the last evidence_pushes pushes of the same hypothesis (j-n+1 .. j, from push 1 on; the initial "
        "hypothesis' query stands alone); 0: every push of the hypothesis so far. One push's confirmed features may show "
        "one face, the next another. 1 decides on each query alone (the paper's rule); 0 chosen on the validation scenes "
        "(after 5 pushes 97.6 % of known queries right against 92.9 % with session 8's 2, unknown rejected 100 %, "
        "with evidence 'histogram' and idf).")
    evidence: Literal["histogram", "distance"] = Field(
        "histogram", description="How the queries of evidence_pushes combine: 'histogram' accumulates them (the mean of "
        "their L1-normalised word, colour and region histograms, normalised again; the seed accumulates an object's "
        "features over pushes), 'distance' averages their distances to every stored view (session 8's rule). "
        "'histogram' chosen on the validation scenes: of 1344 variants swept (distances, weights, aggregation), those "
        "with accumulated histograms over all pushes reached the best figure after 5 pushes most often.")
    idf_weighting: bool = Field(
        True, description="Weigh each visual word by its inverse document frequency over the database's views "
        "(log((1 + n_views) / (1 + views holding it))) before the chi-squared distance; off: raw word shares "
        "(session 8). On: the validation scenes' unknown objects lie farther from the known ones (nearest unknown at "
        "1.569 against the farthest right known 1.509 after 5 pushes; 1.536 against 1.497 off) and more known "
        "queries are right after 1-2 pushes.")

UNKNOWN = "unknown"


def evidence_window(pushes: list[int], index: int, evidence_pushes: int) -> list[int]:
    """Which queries decide query ``index`` together (``BagOfFeaturesParams.evidence_pushes``), oldest first.

    Parameters
    ----------
    pushes : list of int, (n_queries,)
        The push count of each query of a run, in order: 0 for an initial hypothesis (a new object
        after a miss starts again at 0), j after the j-th verified push.
    index : int
        The query to decide.
    evidence_pushes : int
        Queries after pushes to combine (>= 1; 0: all of the hypothesis).

    Returns
    -------
    list of int
        ``[index]`` for an initial hypothesis' query; else the indices of the last ``evidence_pushes``
        queries after pushes of the same hypothesis, ending at ``index``.
    """
    if pushes[index] == 0:
        return [index]
    window = [index]
    for j in range(index - 1, -1, -1):
        if pushes[j] == 0 or len(window) == evidence_pushes:  # 0 never matches: every push of the hypothesis
            break
        window.insert(0, j)
    return window


@dataclass(frozen=True)
class Vocabulary:
    """Visual words: k-means centres (n_words, 128) of SIFT descriptors."""

    words: NDArray[np.float32]

    @classmethod
    def learn(cls, descriptors: NDArray, params: BagOfFeaturesParams, seed: int) -> "Vocabulary":
        """k-means (mini-batch, seeded) of ``descriptors`` (n, 128) into ``params.n_words`` words."""
        descriptors = check_descriptors(descriptors)
        if len(descriptors) < params.n_words:
            raise ValueError(f"descriptors: need at least n_words = {params.n_words} of them, got {len(descriptors)}")
        kmeans = MiniBatchKMeans(
            n_clusters=params.n_words, random_state=seed, batch_size=4096, n_init=1, max_iter=params.kmeans_iterations
        )
        kmeans.fit(descriptors)
        return cls(kmeans.cluster_centers_.astype(np.float32))

    @property
    def n_words(self) -> int:
        return len(self.words)

    def assign(self, descriptors: NDArray) -> NDArray[np.intp]:
        """Index (n,) of each descriptor's nearest word."""
        descriptors = check_descriptors(descriptors)
        if len(descriptors) == 0:
            return np.zeros(0, np.intp)
        d2 = (self.words.astype(np.float64) ** 2).sum(1)[None, :] - 2.0 * descriptors.astype(np.float64) @ self.words.T.astype(np.float64)
        return np.argmin(d2, axis=1)

    def histogram(self, descriptors: NDArray) -> NDArray[np.float64]:
        """L1-normalised word histogram (n_words,); all zeros for no descriptors."""
        counts = np.bincount(self.assign(descriptors), minlength=self.n_words).astype(float)
        total = counts.sum()
        return counts / total if total > 0 else counts


def color_histogram(rgb: NDArray[np.uint8], mask: NDArray[np.bool_], params: BagOfFeaturesParams) -> NDArray[np.float64]:
    """L1-normalised hue-saturation histogram (hue_bins * saturation_bins,) of the masked pixels."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or mask.shape != rgb.shape[:2]:
        raise ValueError(f"rgb (h, w, 3) and mask (h, w) expected, got {rgb.shape} and {mask.shape}")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist(
        [hsv], [0, 1], mask.astype(np.uint8), [params.hue_bins, params.saturation_bins], [0, 180, 0, 256]
    ).ravel().astype(float)
    total = hist.sum()
    return hist / total if total > 0 else hist


def spread_hue(color: NDArray[np.float64], params: BagOfFeaturesParams) -> NDArray[np.float64]:
    """Soft hue binning (``color_hue_spread`` s): colour histograms (..., hue_bins * saturation_bins) with each hue bin's
    mass kept at 1 - 2 s and s given to each neighbouring hue bin (circular, same saturation bin); the sum is kept.

    The unchanged histograms for s = 0, or when their size is not hue_bins * saturation_bins (an empty colour)."""
    color = np.asarray(color, dtype=float)
    s = params.color_hue_spread
    n = params.hue_bins * params.saturation_bins
    if s == 0 or color.shape[-1] != n or params.hue_bins < 3:
        return color
    h = color.reshape(*color.shape[:-1], params.hue_bins, params.saturation_bins)
    out = (1.0 - 2.0 * s) * h + s * (np.roll(h, 1, axis=-2) + np.roll(h, -1, axis=-2))
    return out.reshape(color.shape)


def chi2_distance(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Chi-squared distance between histograms, broadcasting over leading axes: ``1/2 sum (a-b)^2/(a+b)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    total = a + b
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(total > 0, (a - b) ** 2 / total, 0.0)
    return 0.5 * terms.sum(axis=-1)


def l1_normalised(h: NDArray[np.float64]) -> NDArray[np.float64]:
    """``h`` (..., bins) divided by its sum over the last axis; rows summing to 0 stay 0."""
    h = np.asarray(h, dtype=float)
    total = h.sum(axis=-1, keepdims=True)
    return np.divide(h, total, out=np.zeros_like(h), where=total > 0)


def inverse_document_frequency(bofs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Word weights (n_words,) from view histograms (n_views, n_words): ``log((1 + n_views) / (1 + views holding the word))``.

    0 for a word every view holds (it tells no object from another), the most for words no view holds; smoothed
    (the 1s) so that a word in all but one view of a small database still counts."""
    held = (np.asarray(bofs) > 0).sum(axis=0)
    return np.log((1.0 + len(bofs)) / (1.0 + held))


def accumulated(queries: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """One query from several of one object (``evidence = "histogram"``): the normalised mean of their word (n_words,),
    colour (bins,) and region histograms (the queries holding one; None if none does)."""
    regions = [q[2] for q in queries if q[2] is not None]
    return (l1_normalised(np.mean([q[0] for q in queries], axis=0)), l1_normalised(np.mean([q[1] for q in queries], axis=0)),
            l1_normalised(np.mean(regions, axis=0)) if regions else None)


@dataclass(frozen=True)
class View:
    """One stored view of an object: word histogram (n_words,), colour histogram (bins,), region histogram (region bins,) or None."""

    label: str
    bof: NDArray[np.float64]
    color: NDArray[np.float64]
    source: str = "pushing"  # or "presegmented"
    regions: NDArray[np.float64] | None = None  # issue 18: only views of uniform objects, with the region features on


@dataclass(frozen=True)
class Recognition:
    """A decision: the label (or ``UNKNOWN``), the share of the k votes it got, the nearest distance, and
    ``ratio``: the nearest other object's distance over the voted object's nearest distance."""

    label: str
    confidence: float
    distance: float
    neighbours: tuple[str, ...]
    ratio: float = float("inf")


@dataclass
class ObjectDatabase:
    """Stored views of known objects and the kNN decision over them."""

    params: BagOfFeaturesParams
    views: list[View] = field(default_factory=list)
    # the views' stacked (idf-weighted) histograms, made again when the views change
    _stacked: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def add(self, view: View) -> None:
        if self.views and (view.bof.shape != self.views[0].bof.shape or view.color.shape != self.views[0].color.shape):
            raise ValueError(
                f"view {view.label!r}: histogram sizes {view.bof.shape}, {view.color.shape} differ from the database's "
                f"{self.views[0].bof.shape}, {self.views[0].color.shape}"
            )
        sizes = {v.regions.shape for v in self.views if v.regions is not None}
        if view.regions is not None and sizes and view.regions.shape not in sizes:
            raise ValueError(f"view {view.label!r}: region histogram size {view.regions.shape} differs from the database's {sizes.pop()}")
        self.views.append(view)

    @property
    def labels(self) -> list[str]:
        return sorted({view.label for view in self.views})

    def distances(self, bof: NDArray[np.float64], color: NDArray[np.float64],
                  regions: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Combined distance (n_views,) from a query to every stored view; ``regions``: the query's region histogram or None.

        With ``idf_weighting`` the word histograms (the views' and the query's) are weighted by :meth:`word_weights`
        and normalised again first."""
        bofs, colors, weights = self._arrays()
        if weights is not None:
            bof = l1_normalised(bof * weights)
        distance = chi2_distance(bofs, bof[None]) + self.params.color_weight * chi2_distance(colors, spread_hue(color, self.params)[None])
        return distance + self.params.region_weight * self.region_distances(regions)

    def word_weights(self) -> NDArray[np.float64] | None:
        """The words' idf weights (n_words,) over the stored views (:func:`inverse_document_frequency`); None with idf off
        or when every weight is 0 (every word in nearly every view: the raw shares are compared)."""
        return self._arrays()[2]

    def _arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
        key = (len(self.views), id(self.views[-1]) if self.views else None, self.params.idf_weighting, self.params.color_hue_spread)
        if self._stacked is None or self._stacked[0] != key:
            bofs = np.stack([v.bof for v in self.views])
            weights = inverse_document_frequency(bofs) if self.params.idf_weighting else None
            if weights is not None and not weights.any():  # every word in (nearly) every view: idf says nothing, raw shares
                weights = None
            colors = spread_hue(np.stack([v.color for v in self.views]), self.params)
            self._stacked = (key, l1_normalised(bofs * weights) if weights is not None else bofs, colors, weights)
        return self._stacked[1:]

    def region_distances(self, regions: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """The region term (n_views,) before its weight: chi-squared where both hold a histogram, 0 where neither does,
        ``region_absent_distance`` where only the view holds one, ``region_absent_view_distance`` where only the query does."""
        held = np.array([view.regions is not None for view in self.views])
        if regions is None:
            out = np.where(held, self.params.region_absent_distance, 0.0)
        else:
            out = np.where(held, 0.0, self.params.region_absent_view_distance)
        if regions is not None and held.any():  # only the views holding one need the chi-squared (most views of a textured study hold none)
            both = np.flatnonzero(held)
            out[both] = chi2_distance(np.stack([self.views[i].regions for i in both]), regions[None])
        return out

    def recognise(self, bof: NDArray[np.float64], color: NDArray[np.float64],
                  regions: NDArray[np.float64] | None = None) -> Recognition:
        """k-nearest-neighbour decision with rejection of unknown objects; ``regions``: the query's region histogram or None."""
        if not self.views:
            return Recognition(UNKNOWN, 0.0, float("inf"), ())
        return self.decide(self.distances(bof, color, regions))

    def recognise_all(self, queries: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]]) -> Recognition:
        """One decision on several queries of one object (``(bof, color, regions)`` each): the rule of :meth:`recognise`
        on their accumulated histograms (:func:`accumulated`, ``evidence = "histogram"``) or on their mean distance
        (n_views,) to every stored view (``"distance"``); one query gives :meth:`recognise`'s decision."""
        if not queries:
            raise ValueError("recognise_all: no query")
        if not self.views:
            return Recognition(UNKNOWN, 0.0, float("inf"), ())
        if len(queries) == 1:
            return self.decide(self.distances(*queries[0]))
        if self.params.evidence == "histogram":
            return self.decide(self.distances(*accumulated(queries)), alone=False)
        return self.decide(np.mean([self.distances(*q) for q in queries], axis=0), alone=False)

    def decide(self, distance: NDArray[np.float64], alone: bool = True) -> Recognition:
        """The k-nearest-neighbour decision with rejection on a query's distance (n_views,) to every stored view.

        ``alone``: one query's distance (rejected beyond ``reject_distance_alone``), else several queries decided
        together (beyond ``reject_distance``)."""
        order = np.argsort(distance, kind="stable")[: self.params.k_neighbours]
        neighbours = tuple(self.views[i].label for i in order)
        nearest = float(distance[order[0]])
        votes = Counter(neighbours)
        best = max(votes.values())
        label = next(n for n in neighbours if votes[n] == best)  # ties go to the nearest
        mine = np.array([v.label == label for v in self.views])
        own, other = float(distance[mine].min()), float(distance[~mine].min()) if not mine.all() else float("inf")
        ratio = other / own if own > 0 else float("inf")
        limit = self.params.reject_distance_alone if alone else self.params.reject_distance
        if nearest > limit or ratio < self.params.reject_ratio:
            return Recognition(UNKNOWN, 0.0, nearest, neighbours, ratio)
        return Recognition(label, best / len(neighbours), nearest, neighbours, ratio)

    def to_arrays(self) -> dict[str, NDArray]:
        """Plain arrays for storage (the app writes them atomically); views without a region histogram have a row of NaN."""
        arrays = {
            "labels": np.array([v.label for v in self.views]),
            "sources": np.array([v.source for v in self.views]),
            "bof": np.stack([v.bof for v in self.views]) if self.views else np.zeros((0, 0)),
            "color": np.stack([v.color for v in self.views]) if self.views else np.zeros((0, 0)),
        }
        sizes = [v.regions.shape[0] for v in self.views if v.regions is not None]
        if sizes:  # only a database with uniform objects' views stores the region term (older files lack it)
            arrays["regions"] = np.stack([v.regions if v.regions is not None else np.full(sizes[0], np.nan) for v in self.views])
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray], params: BagOfFeaturesParams) -> "ObjectDatabase":
        database = cls(params)
        regions = arrays["regions"] if "regions" in arrays else [None] * len(arrays["labels"])
        for label, source, bof, color, region in zip(arrays["labels"], arrays["sources"], arrays["bof"], arrays["color"], regions):
            region = None if region is None or np.isnan(region).any() else np.asarray(region, float)
            database.add(View(str(label), np.asarray(bof, float), np.asarray(color, float), str(source), region))
        return database
