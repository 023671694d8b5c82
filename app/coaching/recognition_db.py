"""The visual vocabulary and the object database of the recognition experiments (second paper §V-VI).

* **Catalogue**: 40 textured objects (boxes and cylinders, seeded sizes, colours and textures);
  the first 15 are the objects learned by pushing, the other 25 are learned from presegmented
  images.
* **Vocabulary**: ``n_words`` (1000) k-means words from exactly ``vocabulary_features`` (50000) SIFT
  descriptors, drawn at random from the pool of descriptors at the Harris points of
  ``vocabulary_images`` (25) rendered stereo pairs of scenes of 6-9 catalogue objects each (both
  images; with the denser Harris settings of ``_VOCABULARY_HARRIS`` one 640x480 image gives about
  1000-1400 points); a pool short of 50000 is an error, not a
  smaller vocabulary. Cached atomically in the experience store (``<store>/vocabulary/vocabulary.npz``,
  with the config that made it).
* **First-need vocabulary**: a run that snapshots histograms (``explore``) and finds no vocabulary in
  its store learns one first with :func:`ensure_vocabulary` — the same procedure, made smaller by
  :class:`FirstNeedVocabulary` (fewer scene images and descriptors, the same ``n_words``) so that
  ``make run`` does not wait minutes; deterministic (seeded) and cached at the same path with its
  config. ``xperience bench recognition`` finds that config differs from the paper's and learns the
  full vocabulary over it; a run uses whichever vocabulary the store holds.
* **Presegmented views**: each object alone on the table at ``views`` (18) yaw angles; the
  simulator's ground-truth mask of the object selects the descriptors (the paper's presegmented
  images) and the colour region. They depend on nothing the recognition study measures, so they
  are cached too (``<store>/objects/presegmented.npz``, keyed by the vocabulary and the config).
* **Database**: :class:`skills.learning.bag_of_features.ObjectDatabase` of all views, stored
  atomically as ``<store>/objects/database.npz`` (``to_arrays``).
"""

from __future__ import annotations

import colorsys
import hashlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from app.coaching.session import aim_head
from app.params import Params
from app.sim import build_simulation
from app.sim.render import egl_available
from app.world import WORLDS_DIR, parse_world, with_stereo
from skills.learning.bag_of_features import BagOfFeaturesParams, ObjectDatabase, View, Vocabulary, color_histogram
from skills.motion.generalize import load_npz, save_npz_atomic
from skills.vision.stereo import StereoMatchParams, harris_points, sift_descriptors, to_gray

N_OBJECTS = 40
N_PUSHED = 15
#: Objects drawn after the database's 40 (``obj40``...), never learned: the unknown objects of the rejection test.
N_UNKNOWN = 5
#: Harris settings of the scene images: more and denser points than a stereo match needs.
_DENSE = {"max_corners": 2500, "quality_level": 0.001, "min_distance_px": 3.0}
#: Harris settings of the vocabulary's scene images: every corner the textures have (the Harris count saturates
#: near these settings: quality 0.001 / 3 px gives 830-1090 points per left image, these 1040-1360).
_VOCABULARY_HARRIS = {"max_corners": 5000, "quality_level": 0.0001, "min_distance_px": 2.0}
#: Objects in a vocabulary scene (low inclusive, high exclusive): "several objects" each; with 5-8 the 25 pairs
#: gave 49601 descriptors, just short of the 50000.
_VOCABULARY_OBJECTS = (6, 10)
#: Time the head settles after each turn towards the table, s (the scenes are static: no recording to fill).
_LOOK_SETTLE_S = 0.3
#: The ``robot.stereo.render`` flags that change the EGL plugin's pixels (the others change only speed).
_EGL_IMAGE_FLAGS = ("egl_shadow_map", "egl_box_layout", "egl_nearest_textures", "egl_tiny_pixel_grid", "egl_tiny_shading",
                    "egl_tiny_background")
#: The ``robot.stereo.render`` settings that change either rasteriser's pixels.
_IMAGE_SETTINGS = ("robot_mesh_cell_m", "noise")


@dataclass(frozen=True)
class CatalogueObject:
    name: str
    spec: dict[str, Any]  # an [[objects]] table without position and yaw

    def placed(self, x: float, y: float, yaw_deg: float) -> dict[str, Any]:
        return {**self.spec, "name": self.name, "position": [float(x), float(y)], "yaw_deg": float(yaw_deg)}

    @property
    def footprint_m(self) -> float:
        return 2 * self.spec["radius"] if self.spec["shape"] == "cylinder" else float(max(self.spec["size"][:2]))


def catalogue(seed: int = 2026, count: int = N_OBJECTS) -> list[CatalogueObject]:
    """The objects: ``obj00``-``obj14`` are learned by pushing, ``obj15``-``obj39`` from presegmented images.

    ``count`` > 40 draws more from the same sequence (the first 40 stay the same): objects the
    database never learns.
    """
    rng = np.random.default_rng(seed)
    objects = []
    for k in range(count):
        hue = rng.uniform(0, 1)
        colour = [float(c) for c in _hsv(hue, rng.uniform(0.3, 0.8), rng.uniform(0.6, 0.95))]
        texture = {"seed": int(1000 + k), "shapes": int(rng.integers(400, 700)), "text_lines": int(rng.integers(6, 14))}
        if rng.uniform() < 0.7:
            size = [float(rng.uniform(0.06, 0.09)), float(rng.uniform(0.08, 0.13)), float(rng.uniform(0.1, 0.17))]
            spec = {"shape": "box", "size": size}
        else:
            spec = {"shape": "cylinder", "radius": float(rng.uniform(0.035, 0.05)), "height": float(rng.uniform(0.1, 0.18))}
        spec.update(color=colour, mass=float(rng.uniform(0.2, 0.35)), friction=0.4, texture=texture)
        objects.append(CatalogueObject(f"obj{k:02d}", spec))
    return objects


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(h, s, v)


def scene_world(objects: list[dict[str, Any]], seed: int, params: Params | None = None, task: str = "look") -> Any:
    """A validated world of the explore robot (640x480 stereo) with these ``[[objects]]`` tables."""
    data: dict[str, Any] = {
        "description": "recognition scene",
        "seed": int(seed),
        "task": {"name": task},
        "robot": {"urdf": str(_urdf()), "head": {"pan_deg": 0.0, "tilt_deg": 40.0}, "stereo": {"width_px": 640, "height_px": 480}},
        "objects": objects,
    }
    if params is not None:
        data["params"] = params.model_dump(mode="json")
    return parse_world(data, "<recognition scene>")


def _urdf() -> Path:
    return WORLDS_DIR / "robots" / "xperience_upper_body.urdf"


def resolved_renderer(choice: str) -> str:
    """The rasteriser ``robot.stereo.render.renderer = choice`` draws with here ('egl' or 'tiny'), as a simulation resolves it."""
    if choice == "auto":
        return "egl" if egl_available() else "tiny"
    return choice


def image_config(world: Any) -> dict[str, Any]:
    """What makes a recognition scene's images, for the caches' keys: the rasteriser that draws them (resolved,
    so an 'auto' store made where EGL draws is not reused where TinyRenderer does, nor the other way), the render
    settings that change its pixels, the image size and the pixel noise."""
    stereo = world.robot.stereo
    render = stereo.render
    renderer = resolved_renderer(render.renderer)
    flags = {name: getattr(render, name) for name in _IMAGE_SETTINGS}
    if renderer == "egl":
        flags.update({name: getattr(render, name) for name in _EGL_IMAGE_FLAGS})
    return {"renderer": renderer, "render": flags, "size_px": [stereo.width_px, stereo.height_px],
            "pixel_noise_std": stereo.pixel_noise_std}


def _look_at_table(sim: Any, world: Any) -> None:
    """Turn the head to the table centre (encoders only) and let it settle."""
    centre = np.array([world.table.position[0], world.table.position[1], world.table.height])
    aim_head(sim, centre, lambda: sim.advance(_LOOK_SETTLE_S))


def dense_descriptors(image: NDArray[np.uint8], stereo: StereoMatchParams, mask: NDArray[np.bool_] | None = None,
                      harris: dict[str, Any] = _DENSE) -> NDArray[np.float32]:
    gray = to_gray(image)
    dense = stereo.model_copy(update=harris)
    _, descriptors = sift_descriptors(gray, harris_points(gray, dense, mask), stereo.sift_size_px)
    return descriptors


def random_scene(rng: np.random.Generator, objects: list[CatalogueObject], count: int, table_xy=(0.62, 0.0)) -> list[dict[str, Any]]:
    """``count`` catalogue objects placed close together without overlapping footprints, in front of the robot."""
    chosen = rng.choice(len(objects), size=count, replace=False)
    placed: list[tuple[float, float, float]] = []
    tables = []
    for k in chosen:
        obj = objects[int(k)]
        r = obj.footprint_m * 0.72
        for _ in range(200):
            x, y = table_xy[0] + rng.uniform(-0.14, 0.14), table_xy[1] + rng.uniform(-0.3, 0.3)
            if all(math.hypot(x - px, y - py) > r + pr + 0.01 for px, py, pr in placed):
                break
        else:  # no free spot: leave the object out rather than start it inside another
            continue
        placed.append((x, y, r))
        tables.append(obj.placed(x, y, rng.uniform(-40, 40)))
    return tables


def vocabulary_config(params: Params, seed: int) -> dict[str, Any]:
    """The key of a cached vocabulary: everything it depends on, what draws its scene images included (:func:`image_config`)."""
    bof = params.bag_of_features
    return {"n_words": bof.n_words, "features": bof.vocabulary_features, "images": bof.vocabulary_images, "seed": seed,
            "catalogue": "recognition_db.catalogue(2026)", "harris": _VOCABULARY_HARRIS, "sift_size_px": params.stereo.sift_size_px,
            "sampling": "pooled", "objects_per_scene": list(_VOCABULARY_OBJECTS),
            "images_made": image_config(scene_world([], seed=seed, params=params))}


def learn_vocabulary(store_root: str | Path, params: Params, seed: int = 0,
                     progress: Callable[[str], None] | None = None) -> Vocabulary:
    """The cached vocabulary of ``store_root``, learned (and stored atomically) first if it is missing or stale."""
    bof = params.bag_of_features
    path = Path(store_root) / "vocabulary" / "vocabulary.npz"
    config = vocabulary_config(params, seed)
    if path.exists():
        meta, arrays = load_npz(path, "vocabulary")
        if meta.get("config") == config:
            return Vocabulary(arrays["words"].astype(np.float32))
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    objects = catalogue()
    chunks = []
    for k in range(bof.vocabulary_images):
        world = scene_world(random_scene(rng, objects, int(rng.integers(*_VOCABULARY_OBJECTS))), seed=seed + k, params=params)
        with build_simulation(with_stereo(world, latency_frames=0), _urdf()) as sim:  # a still shot: the scene as it is
            _look_at_table(sim, world)
            frame = sim.robot.stereo.capture()
        chunks.append(np.concatenate([dense_descriptors(frame.left, params.stereo, harris=_VOCABULARY_HARRIS),
                                      dense_descriptors(frame.right, params.stereo, harris=_VOCABULARY_HARRIS)]))
        if progress is not None:
            progress(f"vocabulary image {k + 1}/{bof.vocabulary_images}: {len(chunks[-1])} descriptors")
    pool = np.concatenate(chunks)
    if len(pool) < bof.vocabulary_features:
        raise ValueError(f"vocabulary: {bof.vocabulary_images} scene images gave {len(pool)} SIFT descriptors, "
                         f"fewer than the {bof.vocabulary_features} it is to be learned from")
    descriptors = pool[np.sort(rng.choice(len(pool), bof.vocabulary_features, replace=False))]
    vocabulary = Vocabulary.learn(descriptors, bof, seed)
    config["descriptors_used"] = int(len(descriptors))
    config["learn_wall_s"] = round(time.perf_counter() - started, 1)
    meta = {"format_version": 1, "kind": "vocabulary", "config": {k: v for k, v in config.items() if k not in ("descriptors_used", "learn_wall_s")},
            "descriptors_used": int(len(descriptors)), "descriptor_pool": int(len(pool)), "learn_wall_s": config["learn_wall_s"]}
    save_npz_atomic(path, meta, words=vocabulary.words)
    return vocabulary


class FirstNeedVocabulary(BaseModel):
    """The smaller vocabulary a run learns when its store has none (the full one is the paper's 50000
    descriptors from 25 images into 1000 words: minutes of rendering and k-means, whose k-means++
    start alone grows with the number of words times the descriptors)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    words: int = Field(200, ge=2, description="Visual words (the histograms' length).")
    images: int = Field(3, ge=1, description="Scene images (stereo pairs) the descriptors come from.")
    features: int = Field(6000, ge=2, description="SIFT descriptors drawn from their pool (each pair gives about 2000-2800).")
    kmeans_iterations: int = Field(10, ge=1, description="Mini-batch k-means passes.")
    seed: int = Field(0, ge=0, description="Seeds the scenes, the draw and k-means: the same vocabulary on every machine.")


def vocabulary_path(store_root: str | Path) -> Path:
    """Where the store keeps its vocabulary (``<store>/vocabulary/vocabulary.npz``, as the behaviours read it)."""
    return Path(store_root) / "vocabulary" / "vocabulary.npz"


def ensure_vocabulary(store_root: str | Path, params: Params, first_need: FirstNeedVocabulary | None = None,
                      progress: Callable[[str], None] | None = None) -> Path:
    """The store's vocabulary, whatever made it; learned with :class:`FirstNeedVocabulary`'s settings first when there is none."""
    path = vocabulary_path(store_root)
    if path.exists():
        return path
    q = first_need if first_need is not None else FirstNeedVocabulary()
    bof = params.bag_of_features.model_copy(update={"n_words": q.words, "vocabulary_images": q.images,
                                                    "vocabulary_features": q.features, "kmeans_iterations": q.kmeans_iterations})
    if progress is not None:
        progress(f"learning a first-need visual vocabulary ({bof.n_words} words from {q.features} SIFT descriptors of "
                 f"{q.images} scene images; `xperience bench recognition` learns the full one)")
    learn_vocabulary(store_root, params.model_copy(update={"bag_of_features": bof}), seed=q.seed, progress=progress)
    return path


def presegmented_views(obj: CatalogueObject, vocabulary: Vocabulary, params: Params, views: int = 18,
                       seed: int = 0) -> list[View]:
    """Views of ``obj`` alone on the table at ``views`` yaw angles, segmented by the simulator's ground-truth mask."""
    world = scene_world([obj.placed(0.6, 0.0, 0.0)], seed=seed, params=params)
    out = []
    with build_simulation(with_stereo(world, latency_frames=0), _urdf()) as sim:  # turned by hand, shot at once
        sim.evaluation.record_captures()
        _look_at_table(sim, world)
        body = sim.scene.objects[obj.name]
        position, _ = pb.getBasePositionAndOrientation(body, physicsClientId=sim.client)
        for k in range(views):
            quaternion = pb.getQuaternionFromEuler([0.0, 0.0, math.radians(360.0 * k / views)])
            pb.resetBasePositionAndOrientation(body, position, quaternion, physicsClientId=sim.client)
            frame = sim.robot.stereo.capture()
            mask = sim.evaluation.last_capture().mask(obj.name)
            descriptors = dense_descriptors(frame.left, params.stereo, mask)
            out.append(View(obj.name, vocabulary.histogram(descriptors), color_histogram(frame.left, mask, params.bag_of_features),
                            "presegmented"))
    return out


def presegmented_config(objects: list[CatalogueObject], vocabulary: Vocabulary, params: Params, views: int, seed: int) -> dict[str, Any]:
    """The key of cached presegmented views (:func:`cached_presegmented_views`)."""
    return {"vocabulary": hashlib.sha256(np.ascontiguousarray(vocabulary.words).tobytes()).hexdigest()[:16],
            "objects": [o.name for o in objects], "specs": hashlib.sha256(repr([o.spec for o in objects]).encode()).hexdigest()[:16],
            "views": views, "seed": seed, "harris": _DENSE, "sift_size_px": params.stereo.sift_size_px,
            "bins": [params.bag_of_features.hue_bins, params.bag_of_features.saturation_bins],
            "images_made": image_config(scene_world([], seed=seed, params=params))}


def cached_presegmented_views(objects: list[CatalogueObject], vocabulary: Vocabulary, params: Params, views: int, seed: int,
                              store_root: str | Path, progress: Callable[[str], None] | None = None) -> list[View]:
    """:func:`presegmented_views` of ``objects``, from ``<store>/objects/presegmented.npz`` when it was made the same way.

    The key is everything the views depend on: the vocabulary's words (a digest), the objects, the
    yaw count, the seed, the Harris and colour settings, and what draws the images (:func:`image_config`).
    """
    path = Path(store_root) / "objects" / "presegmented.npz"
    config = presegmented_config(objects, vocabulary, params, views, seed)
    if path.exists():
        meta, arrays = load_npz(path, "presegmented_views")
        if meta.get("config") == config:
            if progress is not None:
                progress(f"presegmented views: {len(arrays['labels'])} from the cache ({path})")
            return [View(str(label), np.asarray(b, float), np.asarray(c, float), "presegmented")
                    for label, b, c in zip(arrays["labels"], arrays["bof"], arrays["color"])]
    out: list[View] = []
    for k, obj in enumerate(objects):
        out.extend(presegmented_views(obj, vocabulary, params, views, seed))
        if progress is not None:
            progress(f"presegmented {k + 1}/{len(objects)}: {obj.name}")
    save_npz_atomic(path, {"format_version": 1, "kind": "presegmented_views", "config": config},
                    labels=np.array([v.label for v in out]), bof=np.stack([v.bof for v in out]), color=np.stack([v.color for v in out]))
    return out


def save_database(database: ObjectDatabase, store_root: str | Path, config: dict[str, Any]) -> Path:
    arrays = database.to_arrays()
    return save_npz_atomic(Path(store_root) / "objects" / "database.npz",
                           {"format_version": 1, "kind": "object_database", "config": config}, **arrays)


def load_database(store_root: str | Path, params: BagOfFeaturesParams) -> ObjectDatabase | None:
    path = Path(store_root) / "objects" / "database.npz"
    if not path.exists():
        return None
    _, arrays = load_npz(path, "object_database")
    return ObjectDatabase.from_arrays(arrays, params)
