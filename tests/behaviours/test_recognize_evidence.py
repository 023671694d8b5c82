"""The Recognize node ticked on scripted blackboards: after a push it decides with the previous pushes' queries of the
same hypothesis (``bag_of_features.evidence_pushes``), and an initial hypothesis alone."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from behaviours import explore
from behaviours.recognize import RESULTS, Recognition, RecognitionStep, Recognize
from skills.learning.bag_of_features import UNKNOWN, BagOfFeaturesParams, ObjectDatabase, View

COLOUR = np.full(4, 0.25)


def _bof(*words: int) -> np.ndarray:
    h = np.zeros(8)
    h[list(words)] = 1.0 / len(words)
    return h


class _Recorder:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def log_text(self, path: str, text: str, level: str = "INFO") -> None:
        self.lines.append(text)


def _node(evidence_pushes: int, evidence: str = "distance", **rule) -> tuple[Recognize, _Recorder]:
    params = BagOfFeaturesParams(evidence_pushes=evidence_pushes, evidence=evidence, **rule)
    recorder = _Recorder()
    session = SimpleNamespace(vocabulary=object(), recorder=recorder, regions=None)
    node = Recognize("Recognize", session, params, store="unused")
    node.database = ObjectDatabase(params, [View(n, _bof(w), COLOUR) for n, w in (("a", 0), ("a", 0), ("b", 2), ("b", 2))])
    return node, recorder


def _script(results: list[RecognitionStep], pushes: int, visible: np.ndarray) -> None:
    py_trees.blackboard.Blackboard.clear()
    writer = py_trees.blackboard.Client(name="script")
    for key in (RESULTS, explore.MODEL, explore.HISTORY, explore.BEFORE):
        writer.register_key(key, access=Access.WRITE)
    snapshot = SimpleNamespace(visible=visible, color=COLOUR, regions=None, visible_descriptors=np.zeros((5, 128)))
    writer.set(RESULTS, results)
    writer.set(explore.MODEL, SimpleNamespace(pushes=pushes, features=[]))
    writer.set(explore.HISTORY, [SimpleNamespace(moved=True, snapshot=snapshot)])
    writer.set(explore.BEFORE, None)


def _step(pushes: int, bof: np.ndarray) -> RecognitionStep:
    return RecognitionStep(pushes, Recognition(UNKNOWN, 0.0, 1.0, ()), 5, bof, COLOUR, None)


@pytest.mark.parametrize("evidence_pushes, label", [(1, UNKNOWN), (2, "a")])
def test_a_torn_query_after_push_2_is_decided_with_push_1s_clear_one_when_evidence_spans_two_pushes(evidence_pushes, label):
    node, recorder = _node(evidence_pushes)
    torn = 0.5 * (_bof(0) + _bof(2))  # as far from a's views as from b's: unknown alone
    _script([_step(0, torn), _step(1, _bof(0))], pushes=2, visible=torn)
    node.tick_once()
    assert node.status == Status.SUCCESS
    reader = py_trees.blackboard.Client(name="check")
    reader.register_key(RESULTS, access=Access.READ)
    results = reader.get(RESULTS)
    assert [r.pushes for r in results] == [0, 1, 2]
    assert results[-1].recognition.label == label and np.array_equal(results[-1].bof, torn)  # the query kept is this push's own
    assert recorder.lines[-1].startswith("after 2 pushes: " + ("unknown object" if label == UNKNOWN else "a "))


def test_the_first_push_after_a_miss_is_not_decided_with_the_missed_hypothesis_queries():
    node, _ = _node(3)
    torn = 0.5 * (_bof(0) + _bof(2))
    _script([_step(0, _bof(0)), _step(1, _bof(0)), _step(0, torn)], pushes=1, visible=torn)  # a miss: a new hypothesis at 0
    node.tick_once()
    reader = py_trees.blackboard.Client(name="check")
    reader.register_key(RESULTS, access=Access.READ)
    assert reader.get(RESULTS)[-1].recognition.label == UNKNOWN


@pytest.mark.parametrize("evidence_pushes, evidence, label, distance", [
    (2, "distance", UNKNOWN, 1 / 3),  # pushes 2 and 3 torn alike: as far from a as from b
    (0, "distance", "a", 2 / 9),  # every push: the mean of 0 (push 1 to a) and 1/3, 1/3
    (0, "histogram", "a", 0.2),  # every push accumulated: 2/3 of a's word, 1/3 of b's, then chi-squared to a
])
def test_after_push_3_every_push_of_the_hypothesis_decides_accumulated_or_by_mean_distance(evidence_pushes, evidence, label, distance):
    node, recorder = _node(evidence_pushes, evidence)
    torn = 0.5 * (_bof(0) + _bof(2))
    _script([_step(0, _bof(2)), _step(1, _bof(0)), _step(2, torn)], pushes=3, visible=torn)  # the initial query (b) stays out
    node.tick_once()
    assert node.status == Status.SUCCESS
    reader = py_trees.blackboard.Client(name="check")
    reader.register_key(RESULTS, access=Access.READ)
    results = reader.get(RESULTS)
    assert [r.pushes for r in results] == [0, 1, 2, 3]
    assert results[-1].recognition.label == label and results[-1].recognition.distance == pytest.approx(distance)
    assert recorder.lines[-1].startswith("after 3 pushes: " + ("unknown object" if label == UNKNOWN else "a "))


def test_the_first_push_is_decided_alone_with_its_own_reject_distance_and_the_second_with_the_first_against_reject_distance():
    node, recorder = _node(0, "histogram", reject_distance=0.3, reject_distance_alone=0.4, idf_weighting=False)
    near = 0.5 * (_bof(0) + _bof(1))  # chi-squared 1/3 to a's views
    reader = py_trees.blackboard.Client(name="check")
    reader.register_key(RESULTS, access=Access.READ)
    _script([_step(0, _bof(0))], pushes=1, visible=near)
    node.tick_once()
    first = reader.get(RESULTS)[-1]
    assert node.status == Status.SUCCESS and first.pushes == 1 and first.recognition.label == "a"  # alone: 1/3 <= 0.4
    assert first.recognition.distance == pytest.approx(1 / 3)
    _script(reader.get(RESULTS), pushes=2, visible=near)
    node.tick_once()
    second = reader.get(RESULTS)[-1]
    assert node.status == Status.SUCCESS and second.pushes == 2 and second.recognition.label == UNKNOWN  # together: 1/3 > 0.3
    assert recorder.lines[-1].startswith("after 2 pushes: unknown object")
