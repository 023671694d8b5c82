"""The recognition caches' keys: a vocabulary or presegmented views drawn by one rasteriser are never reused for another's images."""

from __future__ import annotations

import numpy as np
import pytest

from app.coaching import recognition_db
from app.coaching.recognition_db import (
    catalogue,
    image_config,
    learn_vocabulary,
    presegmented_config,
    scene_world,
    vocabulary_config,
    vocabulary_path,
)
from app.params import Params
from skills.learning.bag_of_features import Vocabulary
from skills.motion.generalize import save_npz_atomic


class _Drew(Exception):
    """Raised by the stand-in simulation: the cache was not reused."""


def _no_simulation(*args, **kwargs):
    raise _Drew


def _with_render(world, **render):
    stereo = world.robot.stereo
    rig = stereo.model_copy(update={"render": stereo.render.model_copy(update=render)})
    return world.model_copy(update={"robot": world.robot.model_copy(update={"stereo": rig})})


def test_the_image_key_names_the_rasteriser_that_draws_and_only_the_flags_that_change_its_pixels(monkeypatch):
    world = scene_world([], seed=0)
    monkeypatch.setattr(recognition_db, "egl_available", lambda: True)
    egl = image_config(_with_render(world, renderer="auto"))
    assert egl["renderer"] == "egl" and egl["render"]["egl_box_layout"] is True
    assert image_config(_with_render(world, renderer="auto", egl_box_layout=False)) != egl
    assert image_config(_with_render(world, renderer="auto", worker=False)) == egl  # speed only: the same pixels
    tiny = image_config(_with_render(world, renderer="tiny"))
    assert tiny["renderer"] == "tiny" and "egl_box_layout" not in tiny["render"]  # TinyRenderer ignores the egl_* flags
    assert image_config(_with_render(world, renderer="tiny", egl_box_layout=False)) == tiny
    monkeypatch.setattr(recognition_db, "egl_available", lambda: False)
    assert image_config(_with_render(world, renderer="auto")) == tiny  # auto where EGL does not draw: TinyRenderer's images


def test_a_vocabulary_and_presegmented_views_made_on_one_rasteriser_are_not_reused_on_the_other(tmp_path, monkeypatch):
    params = Params()
    monkeypatch.setattr(recognition_db, "build_simulation", _no_simulation)
    words = np.random.default_rng(0).uniform(0, 255, (params.bag_of_features.n_words, 128)).astype(np.float32)
    monkeypatch.setattr(recognition_db, "egl_available", lambda: False)
    tiny_key = vocabulary_config(params, 0)
    save_npz_atomic(vocabulary_path(tmp_path), {"format_version": 1, "kind": "vocabulary", "config": tiny_key}, words=words)
    assert np.array_equal(learn_vocabulary(tmp_path, params, 0).words, words)  # same images: the cache, no drawing
    monkeypatch.setattr(recognition_db, "egl_available", lambda: True)
    assert vocabulary_config(params, 0) != tiny_key
    with pytest.raises(_Drew):
        learn_vocabulary(tmp_path, params, 0)  # EGL's images: learned again
    objects, vocabulary = catalogue()[15:17], Vocabulary(words)
    egl_views = presegmented_config(objects, vocabulary, params, 18, 0)
    monkeypatch.setattr(recognition_db, "egl_available", lambda: False)
    assert presegmented_config(objects, vocabulary, params, 18, 0) != egl_views
    assert presegmented_config(objects, vocabulary, params, 18, 0)["images_made"] == tiny_key["images_made"]
