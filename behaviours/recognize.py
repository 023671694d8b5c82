"""Recognition by pushing (second paper §V-B): the task ``recognize``.

In a cluttered scene the object is segmented the way it is learned — the largest hypothesis,
verified and extended by pushing (the exploration tree of :mod:`behaviours.explore`) — and after
the initial hypothesis and after every push its bag-of-features histogram (the confirmed features
visible now) and colour histogram are classified against the object database by the chi-squared
3-nearest-neighbour rule with rejection of unknown objects
(:meth:`skills.learning.bag_of_features.ObjectDatabase.recognise`); after a push, together with the
queries after the previous pushes of the same hypothesis (``bag_of_features.evidence_pushes``, 0: all of them;
:func:`skills.learning.bag_of_features.evidence_window`), accumulated into one histogram or by mean distance
(``bag_of_features.evidence``; :meth:`~skills.learning.bag_of_features.ObjectDatabase.recognise_all`).

The database and the vocabulary come to ``setup()`` as ``object_database`` and ``vocabulary``, or
are read there from the experience store (``PushParams.skill_store``: ``objects/database.npz`` and
``vocabulary/vocabulary.npz``, written by :mod:`app.recognition_db`); the vocabulary through the
tree's :class:`~behaviours.explore.ExploreSession`.

Blackboard (:mod:`behaviours.keys`): ``/recognize/results`` — one :class:`RecognitionStep` per stage (0: the initial
hypothesis, then after each push that moved the object).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from behaviours import explore
from behaviours.keys import RECOGNIZE_RESULTS as RESULTS
from behaviours.params import TaskParams
from skills.learning.bag_of_features import UNKNOWN, BagOfFeaturesParams, ObjectDatabase, Recognition, color_histogram, evidence_window
from skills.motion.generalize import load_npz
from skills.vision.masks import convex_hull_mask
from skills.vision.regions import RegionParams, region_histogram
from skills.vision.segmentation import TableRegion


@dataclass(frozen=True)
class RecognitionStep:
    """One classification: after ``pushes`` pushes, of a query of ``features`` descriptors (its histograms kept)."""

    pushes: int
    recognition: Recognition
    features: int
    bof: np.ndarray | None = None
    color: np.ndarray | None = None
    regions: np.ndarray | None = None  # issue 18: the region histogram, with the region features on


def initial_histograms(model, scene: explore.Scene, vocabulary, params: TaskParams | BagOfFeaturesParams):
    """Word and colour histograms of an initial hypothesis (all its features are candidates).

    ``params`` is the bag-of-features group (the world's whole :class:`TaskParams` is accepted for the app's callers).
    """
    bag_of_features = params.bag_of_features if isinstance(params, TaskParams) else params
    descriptors = np.stack([f.descriptors[0] for f in model.features]) if model.features else np.zeros((0, 128), np.float32)
    color = None
    if scene.image is not None and model.features:
        mask = convex_hull_mask(scene.image.shape[:2], np.array([f.uv for f in model.features]))
        color = color_histogram(scene.image, mask, bag_of_features)
    return vocabulary.histogram(descriptors), color


def initial_regions(model, scene: explore.Scene, regions: RegionParams) -> np.ndarray | None:
    """Issue 18: the region histogram of an initial hypothesis' image region with the region features on, else None."""
    if not regions.enabled or scene.image is None or not model.features:
        return None
    return region_histogram(scene.image, np.array([f.uv for f in model.features]), regions)


def load_object_database(store: str | Path, bag_of_features: BagOfFeaturesParams) -> ObjectDatabase | None:
    """The object database of the experience store (``<store>/objects/database.npz``), None if not learned."""
    path = Path(store) / "objects" / "database.npz"
    if not path.exists():
        return None
    _, arrays = load_npz(path, "object_database")
    return ObjectDatabase.from_arrays(arrays, bag_of_features)


class Recognize(explore._Exploring):
    """Classify the object being pushed: after the initial hypothesis, then after every push that moved it."""

    def __init__(self, name: str, session: explore.ExploreSession, bag_of_features: BagOfFeaturesParams, store: str) -> None:
        super().__init__(name, session)
        self.bag_of_features, self.store = bag_of_features, store
        self.bb = explore._client(self, read=(explore.MODEL, explore.BEFORE, explore.HISTORY), write=(RESULTS,))
        self.database: ObjectDatabase | None = None

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.database = kwargs.get("object_database")
        if self.database is None:
            self.database = load_object_database(self.store, self.bag_of_features)

    @property
    def vocabulary(self):
        return self.session.vocabulary

    def update(self) -> Status:
        if self.database is None or self.vocabulary is None:
            self.feedback_message = "no object database or vocabulary: run `xperience bench recognition` to learn them"
            return Status.FAILURE
        results = list(explore._get(self.bb, RESULTS, []))
        model = self.bb.get(explore.MODEL)
        history = explore._get(self.bb, explore.HISTORY, [])
        if not results or model.pushes == 0:  # an initial hypothesis (the first, or the next after a miss)
            before = self.bb.get(explore.BEFORE)
            bof, color = initial_histograms(model, before, self.vocabulary, self.bag_of_features)
            regions = initial_regions(model, before, self.session.regions)
            step = RecognitionStep(0, self._recognise(bof, color, regions), len(model.features), bof, color, regions)
            results.append(step)
        elif history and history[-1].moved and history[-1].snapshot is not None:
            s = history[-1].snapshot
            # evidence over pushes: this query decided with the last ones of the same hypothesis
            window = evidence_window([r.pushes for r in results] + [model.pushes], len(results), self.bag_of_features.evidence_pushes)
            queries = [(r.bof, r.color, r.regions) for r in (results[i] for i in window[:-1])] + [(s.visible, s.color, s.regions)]
            step = RecognitionStep(model.pushes, self._recognise_all(queries), len(s.visible_descriptors), s.visible, s.color, s.regions)
            results.append(step)
        else:
            self.feedback_message = "nothing moved: no new recognition"
            return Status.SUCCESS
        self.bb.set(RESULTS, results)
        r = step.recognition
        text = (f"after {step.pushes} pushes: {r.label} (confidence {r.confidence:.2f}, distance {r.distance:.3f}, "
                f"neighbours {', '.join(r.neighbours)})" if r.label != UNKNOWN else
                f"after {step.pushes} pushes: unknown object (nearest view at {r.distance:.3f})")
        self.recorder.log_text("recognize", text)
        self.feedback_message = text
        return Status.SUCCESS

    def _recognise(self, bof, color, regions=None) -> Recognition:
        return self._recognise_all([(bof, color, regions)])

    def _recognise_all(self, queries) -> Recognition:
        """One decision on ``(bof, color, regions)`` queries (a query without a colour region gets an empty colour histogram)."""
        empty = np.zeros_like(self.database.views[0].color) if self.database.views else None
        return self.database.recognise_all([(bof, empty if color is None else color, regions) for bof, color, regions in queries])


def create_recognize_subtree(name: str, params: TaskParams, table: TableRegion) -> py_trees.behaviour.Behaviour:
    """The exploration tree with a recognition after the initial hypothesis and after every push."""
    root = explore.create_explore_subtree(name, params, table)
    look, find, loop = root.children
    store = params.push.skill_store
    first = Recognize("Recognize initial hypothesis", root.session, params.bag_of_features, store)
    root.insert_child(first, 2)
    one_push = loop.decorated
    one_push.add_child(Recognize("Recognize", root.session, params.bag_of_features, store))
    return root
