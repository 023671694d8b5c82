"""Vocabulary, histograms, chi-squared distance and the kNN decision on seeded synthetic descriptors."""

from __future__ import annotations

import numpy as np
import pytest

from skills.learning.bag_of_features import (
    UNKNOWN,
    BagOfFeaturesParams,
    ObjectDatabase,
    View,
    Vocabulary,
    chi2_distance,
    color_histogram,
    accumulated,
    evidence_window,
    inverse_document_frequency,
)

PARAMS = BagOfFeaturesParams(n_words=40, kmeans_iterations=50, reject_distance=0.8)


def word_centres(rng, n=40):
    return rng.uniform(0, 255, (n, 128)).astype(np.float32)


def descriptors_of(rng, centres, words, noise=5.0):
    return (centres[words] + rng.normal(0, noise, (len(words), 128))).astype(np.float32)


def test_vocabulary_recovers_well_separated_words_and_builds_normalised_histograms():
    rng = np.random.default_rng(0)
    centres = word_centres(rng)
    training = descriptors_of(rng, centres, rng.integers(0, 40, 4000))
    vocabulary = Vocabulary.learn(training, PARAMS, seed=0)
    assert vocabulary.n_words == 40
    # Every true centre has a learned word within the noise.
    nearest = np.linalg.norm(centres[:, None] - vocabulary.words[None], axis=2).min(axis=1)
    assert np.all(nearest < 10.0)
    hist = vocabulary.histogram(descriptors_of(rng, centres, np.array([1, 1, 2, 3])))
    assert hist.sum() == pytest.approx(1.0) and np.count_nonzero(hist) == 3 and hist.max() == pytest.approx(0.5)
    assert np.all(vocabulary.histogram(np.zeros((0, 128), np.float32)) == 0)


def test_chi2_distance_properties():
    a = np.array([0.5, 0.5, 0.0])
    b = np.array([0.0, 0.0, 1.0])
    assert chi2_distance(a, a) == 0.0
    assert chi2_distance(a, b) == pytest.approx(1.0)
    assert chi2_distance(a, b) == chi2_distance(b, a)
    np.testing.assert_allclose(chi2_distance(np.stack([a, b]), a[None]), [0.0, 1.0])


def test_color_histogram_of_a_masked_region():
    image = np.zeros((20, 20, 3), np.uint8)
    image[:, :10] = (255, 0, 0)
    image[:, 10:] = (0, 0, 255)
    mask = np.zeros((20, 20), bool)
    mask[:, :10] = True
    hist = color_histogram(image, mask, PARAMS)
    assert hist.sum() == pytest.approx(1.0) and hist.max() == pytest.approx(1.0)
    assert np.argmax(hist) != np.argmax(color_histogram(image, ~mask, PARAMS))
    with pytest.raises(ValueError, match=r"mask \(h, w\)"):
        color_histogram(image, mask[:10], PARAMS)


def test_knn_recognises_views_of_known_objects_and_rejects_unknown_ones():
    rng = np.random.default_rng(1)
    centres = word_centres(rng)
    vocabulary = Vocabulary(centres)
    objects = {name: rng.choice(40, 8, replace=False) for name in ("book", "tea", "bottle")}
    colours = {"book": 3, "tea": 20, "bottle": 40}
    database = ObjectDatabase(PARAMS)

    def view(words):
        return vocabulary.histogram(descriptors_of(rng, centres, rng.choice(words, 30)))

    def colour(k):
        c = np.zeros(64)
        c[k] = 1.0
        return c

    for name, words in objects.items():
        for _ in range(5):
            database.add(View(name, view(words), colour(colours[name])))
    for name, words in objects.items():
        result = database.recognise(view(words), colour(colours[name]))
        assert result.label == name and result.confidence == 1.0 and len(result.neighbours) == 3
    stranger = database.recognise(view(rng.choice(40, 8, replace=False) + 0), colour(60))
    assert stranger.label == UNKNOWN


def test_a_query_about_as_near_two_objects_is_rejected_by_the_ratio_test():
    def onehot(*words):
        h = np.zeros(8)
        h[list(words)] = 1.0 / len(words)
        return h

    colour = np.full(4, 0.25)
    lenient = BagOfFeaturesParams(n_words=8, reject_distance=10.0, reject_ratio=1.0)
    database = ObjectDatabase(lenient)
    for label, words in (("a", (0, 1)), ("b", (2, 3))):
        for _ in range(3):
            database.add(View(label, onehot(*words), colour))
    between, near_a = onehot(0, 2), onehot(0, 1, 4)
    assert database.recognise(between, colour).label in ("a", "b")  # no ratio test: the nearest wins
    assert database.recognise(between, colour).ratio == pytest.approx(1.0)
    strict = ObjectDatabase(lenient.model_copy(update={"reject_ratio": 1.1}), database.views)
    assert strict.recognise(between, colour).label == UNKNOWN
    result = strict.recognise(near_a, colour)
    assert result.label == "a" and result.ratio > 1.1


def test_database_round_trips_through_arrays_and_rejects_mismatched_views():
    database = ObjectDatabase(PARAMS)
    database.add(View("a", np.array([1.0, 0.0]), np.array([0.5, 0.5]), "presegmented"))
    database.add(View("b", np.array([0.0, 1.0]), np.array([1.0, 0.0])))
    again = ObjectDatabase.from_arrays(database.to_arrays(), PARAMS)
    assert [v.label for v in again.views] == ["a", "b"] and again.views[0].source == "presegmented"
    np.testing.assert_array_equal(again.views[1].bof, [0.0, 1.0])
    with pytest.raises(ValueError, match="histogram sizes"):
        database.add(View("c", np.zeros(3), np.zeros(2)))
    with pytest.raises(ValueError, match=r"expected shape \(n, 128\)"):
        Vocabulary(np.zeros((4, 128), np.float32)).assign(np.zeros((2, 64)))


def test_the_evidence_window_takes_the_last_pushes_of_one_hypothesis_and_leaves_an_initial_query_alone():
    pushes = [0, 1, 2, 3, 0, 1, 2]  # a miss after push 3: the next hypothesis starts at 0
    assert evidence_window(pushes, 0, 3) == [0]
    assert evidence_window(pushes, 3, 1) == [3]
    assert evidence_window(pushes, 3, 2) == [2, 3]
    assert evidence_window(pushes, 3, 5) == [1, 2, 3]  # never the initial query
    assert evidence_window(pushes, 4, 3) == [4]
    assert evidence_window(pushes, 6, 3) == [5, 6]  # never across hypotheses
    assert evidence_window(pushes, 3, 0) == [1, 2, 3]  # 0: every push of the hypothesis
    assert evidence_window(pushes, 6, 0) == [5, 6] and evidence_window(pushes, 4, 0) == [4]


def test_queries_decided_together_average_their_distances_and_one_query_is_decided_alone():
    def view(label, words):
        bof = np.zeros(8)
        bof[list(words)] = 1.0 / len(words)
        return View(label, bof, np.full(4, 0.25))

    params = BagOfFeaturesParams(reject_distance=0.9, reject_ratio=1.2, evidence="distance", idf_weighting=False)
    database = ObjectDatabase(params, [view("a", [0, 1]), view("a", [0, 1]), view("b", [2, 3]), view("b", [2, 3])])
    colour = np.full(4, 0.25)
    torn = view("q", [1, 2])  # half of a's words, half of b's: ratio 1 -> unknown alone
    clear = view("q", [0, 1, 4])  # mostly a's
    alone = database.recognise(torn.bof, colour)
    assert alone.label == UNKNOWN
    assert database.recognise_all([(torn.bof, colour, None)]) == alone
    together = database.recognise_all([(torn.bof, colour, None), (clear.bof, colour, None)])
    assert together.label == "a"
    mean = np.mean([database.distances(torn.bof, colour), database.distances(clear.bof, colour)], axis=0)
    assert together.distance == pytest.approx(mean.min())
    with pytest.raises(ValueError, match="no query"):
        database.recognise_all([])


def _onehot(n: int, *words: int) -> np.ndarray:
    h = np.zeros(n)
    h[list(words)] = 1.0 / len(words)
    return h


def test_accumulated_queries_are_decided_on_their_normalised_mean_histograms():
    colour = np.full(4, 0.25)
    params = BagOfFeaturesParams(reject_distance=0.9, reject_ratio=1.2, idf_weighting=False)  # evidence "histogram"
    database = ObjectDatabase(params, [View(label, _onehot(8, *w), colour) for label, w in (("a", (0, 1)), ("a", (0, 1)), ("b", (2, 3)), ("b", (2, 3)))])
    queries = [(_onehot(8, 1, 2), colour, None), (_onehot(8, 0, 1, 4), colour, None), (_onehot(8, 0), np.zeros(4), None)]
    bof, col, regions = accumulated(queries)
    assert bof.sum() == pytest.approx(1.0) and col.sum() == pytest.approx(1.0) and regions is None  # an empty colour renormalised away
    np.testing.assert_allclose(bof, np.mean([q[0] for q in queries], axis=0))
    together = database.recognise_all(queries)
    assert together == database.recognise(bof, col) and together.label == "a"
    by_distance = ObjectDatabase(params.model_copy(update={"evidence": "distance"}), database.views).recognise_all(queries)
    assert by_distance.distance == pytest.approx(np.mean([database.distances(*q) for q in queries], axis=0).min())
    assert by_distance.distance != pytest.approx(together.distance)
    assert accumulated([(bof, col, _onehot(3, 0)), (bof, col, None), (bof, col, _onehot(3, 1))])[2] == pytest.approx([0.5, 0.5, 0])


def test_idf_weighting_discounts_words_every_view_shows():
    colour = np.full(4, 0.25)
    views = [View("a", _onehot(6, 0, 1), colour), View("b", _onehot(6, 0, 2), colour), View("c", _onehot(6, 0, 3), colour)]
    np.testing.assert_allclose(inverse_document_frequency(np.stack([v.bof for v in views])), [0.0] + [np.log(2)] * 3 + [np.log(4)] * 2)
    params = BagOfFeaturesParams(reject_distance=10.0, reject_ratio=1.0)
    query = _onehot(6, 0, 0, 0, 1)  # mostly the word all views share, a little of a's own
    weighted, raw = ObjectDatabase(params, views), ObjectDatabase(params.model_copy(update={"idf_weighting": False}), views)
    assert raw.word_weights() is None and weighted.word_weights()[0] == 0.0
    assert weighted.distances(query, colour)[0] == pytest.approx(0.0)  # only a's own word counts: the view itself
    assert raw.distances(query, colour)[0] > 0.05  # the shared word dilutes the raw shares
    assert weighted.recognise(query, colour).ratio > raw.recognise(query, colour).ratio
    weighted.add(View("d", _onehot(6, 0, 1, 2, 3, 4, 5), colour))  # the weights follow the views
    assert weighted.word_weights()[4] == pytest.approx(np.log(5 / 2))
    shared = ObjectDatabase(params, [View("a", _onehot(2, 0, 1), colour), View("b", _onehot(2, 0, 1), colour)])
    assert shared.word_weights() is None  # every word in every view: the raw shares


def test_a_query_decided_alone_is_rejected_beyond_its_own_distance_and_queries_decided_together_beyond_reject_distance():
    colour = np.full(4, 0.25)
    params = BagOfFeaturesParams(reject_distance=0.15, reject_distance_alone=0.3, reject_ratio=1.0, idf_weighting=False)
    database = ObjectDatabase(params, [View("a", _onehot(8, 0, 1), colour), View("b", _onehot(8, 4, 5), colour)])
    near = (_onehot(8, 0, 1, 2), colour, None)  # chi-squared 0.2 to a's view
    assert database.recognise(*near[:2]).distance == pytest.approx(0.2)
    assert database.recognise(*near[:2]).label == "a" and database.recognise_all([near]).label == "a"  # alone: 0.2 <= 0.3
    assert database.recognise_all([near, near]).label == UNKNOWN  # together: 0.2 > 0.15
    for evidence in ("histogram", "distance"):
        same = ObjectDatabase(params.model_copy(update={"evidence": evidence, "reject_distance": 0.3}), database.views)
        assert same.recognise_all([near, near]).label == "a"


def test_soft_hue_binning_spreads_each_hue_bin_to_its_circular_neighbours_and_keeps_the_sum():
    from skills.learning.bag_of_features import spread_hue
    params = BagOfFeaturesParams(hue_bins=4, saturation_bins=2, color_hue_spread=0.25)
    h = np.zeros(8)
    h[0 * 2 + 1] = 1.0  # hue bin 0, saturation bin 1
    out = spread_hue(h, params)
    expected = np.zeros((4, 2))
    expected[0, 1], expected[1, 1], expected[3, 1] = 0.5, 0.25, 0.25  # circular: bin 0's neighbours are 1 and 3
    np.testing.assert_allclose(out, expected.ravel())
    assert out.sum() == pytest.approx(1.0)
    stacked = spread_hue(np.stack([h, h]), params)  # leading axes broadcast
    np.testing.assert_allclose(stacked, np.stack([out, out]))
    # 0 (the default) and a histogram of another size (an empty colour) pass through unchanged
    np.testing.assert_array_equal(spread_hue(h, params.model_copy(update={"color_hue_spread": 0.0})), h)
    np.testing.assert_array_equal(spread_hue(np.zeros(3), params), np.zeros(3))


def test_soft_hue_binning_on_brings_a_one_bin_hue_shift_nearer_and_off_leaves_the_distances_unchanged():
    bins = 16 * 4
    bof = np.full(8, 1 / 8)
    view, shifted = np.zeros(bins), np.zeros(bins)
    view[10 * 4 + 2], shifted[11 * 4 + 2] = 1.0, 1.0  # the same saturation, hue one bin apart
    off = ObjectDatabase(BagOfFeaturesParams(idf_weighting=False))
    on = ObjectDatabase(BagOfFeaturesParams(idf_weighting=False, color_hue_spread=0.25))
    for database in (off, on):
        database.add(View("a", bof, view))
    assert off.distances(bof, shifted)[0] == pytest.approx(off.params.color_weight * chi2_distance(view, shifted))
    assert off.distances(bof, shifted)[0] == pytest.approx(3.0)  # disjoint colours: chi2 1, times color_weight 3
    assert on.distances(bof, shifted)[0] < 0.5 * off.distances(bof, shifted)[0]
    assert on.distances(bof, view)[0] == pytest.approx(0.0)  # equal histograms stay at 0
