"""The grasp library's coaching key names the rendering its stereo queries were measured through.

A library coached through TinyRenderer is stale for a world drawn through EGL (and the other way
round, and under other EGL image flags): ``has_grasp_library(..., world)`` says no, so the run's
pre-step coaches it again. No simulation: the manifests are written by hand.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from app.coaching import grasp
from app.coaching.grasp import grasp_stale_reason, has_grasp_library, render_key, resolved_renderer, skill_names
from app.experience import DEMONSTRATIONS, MANIFEST, MODEL, ExperienceStore
from app.world import WORLDS_DIR, parse_world


def world_with(render: dict) -> object:
    doc = tomllib.loads((WORLDS_DIR / "reach_static.toml").read_text(encoding="utf-8"))
    doc.setdefault("robot", {}).setdefault("stereo", {})["render"] = render
    return parse_world(doc, "reach_static (test)")


def write_library(root: Path, render: dict | None) -> None:
    """Both sides of skill ``grasp`` with the files ``has_grasp_library`` looks for; ``render`` in the manifest (None: none)."""
    store = ExperienceStore(root)
    for name in skill_names("grasp").values():
        folder = store.folder(name)
        folder.mkdir(parents=True)
        for file in (MODEL, DEMONSTRATIONS, grasp.HAND_MPG):
            (folder / file).write_bytes(b"x")
        config = {"skill": name} if render is None else {"skill": name, "render": render}
        (folder / MANIFEST).write_text(json.dumps({"config": config}), encoding="utf-8")


@pytest.fixture
def egl_here(monkeypatch):
    monkeypatch.setattr(grasp, "egl_available", lambda: True)


def test_auto_resolves_as_the_simulation_does(monkeypatch):
    monkeypatch.setattr(grasp, "egl_available", lambda: True)
    assert (resolved_renderer("auto"), resolved_renderer("egl"), resolved_renderer("tiny")) == ("egl", "egl", "tiny")
    monkeypatch.setattr(grasp, "egl_available", lambda: False)
    assert resolved_renderer("auto") == "tiny"


def test_key_holds_the_egl_image_flags_only_under_egl():
    render = world_with({}).robot.stereo.render
    assert render_key(render, "tiny") == {"renderer": "tiny"}
    key = render_key(render, "egl")
    assert key["renderer"] == "egl" and set(key) == {"renderer", *grasp.EGL_IMAGE_FLAGS}
    assert "worker" not in key and "noise" not in key  # speed-only choices do not make a library stale


def test_library_coached_through_tinyrenderer_is_stale_under_egl(tmp_path, egl_here):
    write_library(tmp_path, {"renderer": "tiny"})
    egl = world_with({"renderer": "auto"})
    assert has_grasp_library(tmp_path, "grasp"), "without a world only the files count"
    assert not has_grasp_library(tmp_path, "grasp", egl)
    assert "renderer tiny -> egl" in grasp_stale_reason(ExperienceStore(tmp_path), "grasp", egl)
    assert has_grasp_library(tmp_path, "grasp", world_with({"renderer": "tiny"}))


def test_library_under_other_egl_image_flags_is_stale(tmp_path, egl_here):
    world = world_with({"renderer": "egl"})
    write_library(tmp_path, render_key(world.robot.stereo.render, "egl"))
    assert has_grasp_library(tmp_path, "grasp", world)
    assert has_grasp_library(tmp_path, "grasp", world_with({"renderer": "egl", "worker": False})), "a speed flag"
    other = world_with({"renderer": "egl", "egl_nearest_textures": False})
    assert "egl_nearest_textures True -> False" in grasp_stale_reason(ExperienceStore(tmp_path), "grasp", other)
    assert not has_grasp_library(tmp_path, "grasp", world_with({"renderer": "tiny"}))


def test_library_without_a_recorded_rendering_is_stale(tmp_path, egl_here):
    write_library(tmp_path, None)
    assert "without the rendering" in grasp_stale_reason(ExperienceStore(tmp_path), "grasp", world_with({}))
