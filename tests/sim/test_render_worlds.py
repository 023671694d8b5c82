"""The EGL renderer against TinyRenderer on every shipped world: each body drawn alike, bodies created after the robot
included; two live EGL simulations in one process each drawing their own scene; the scissor and shadow switches."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from app.sim import build_simulation, render
from app.sim.render import egl_available, plugin_shadow_flag, prepare_egl_draw, quiet_stdout
from app.world import WORLDS_DIR, load_world, with_stereo

pytestmark = pytest.mark.sim

SHIPPED = sorted(WORLDS_DIR.glob("*.toml"))
#: Side of a close-up image of one body, px.
VIEW_PX = 96
#: Vertical field of view of a close-up, degrees.
VIEW_FOVY_DEG = 40.0
#: Where a close-up camera looks from (unit direction from the body's centre, world frame): above, in front, to the side.
VIEW_FROM = np.array([-0.6, -0.4, 0.7]) / np.linalg.norm([-0.6, -0.4, 0.7])
#: Least half-diagonal a close-up frames, m: a visual-only body (no collision shape) has a bounding box of a point.
MIN_VIEW_RADIUS_M = 0.1
#: The light of a close-up under EGL (TinyRenderer's default for a z-up world, as the cameras use).
LIGHT = [-0.43, 0.26, 0.86]
#: Least fraction of a body's pixels in one renderer within a pixel of its pixels in the other: OpenGL samples pixel
#: centres, TinyRenderer pixel corners, so outlines differ by up to a pixel.
MIN_COVER = 0.97
#: Largest difference of a body's mean chromaticity (r, g, b over their sum) between the renderers: shading differs,
#: a texture drawn white or a wrong colour does not pass (0.094 the most measured, a box whose faces map the texture
#: turned).
MAX_CHROMA = 0.15
#: Largest difference of a body's mean colour between the renderers, grey levels per channel: EGL shades differently
#: (41.8 the most measured on the shipped worlds), a textured box drawn white instead of brown differs by ~130.
MAX_MEAN_DIFF = 70.0
#: A body's brightness spread under EGL at least this fraction of TinyRenderer's (a textured face drawn plain fails).
MIN_SPREAD_RATIO = 0.5

needs_egl = pytest.mark.skipif(not egl_available(), reason="pybullet's EGL plugin does not work here (TinyRenderer is used)")


def _sim(path: Path, renderer: str, **render_updates):
    world = load_world(path)
    render_flags = world.robot.stereo.render.model_copy(update={"renderer": renderer, **render_updates})
    return build_simulation(with_stereo(world, pixel_noise_std=0.0, render=render_flags), path)


def _closeups(sim) -> dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]]:
    """(rgb (n, n, 3), body ids (n, n)) of a close-up of every body of ``sim``'s client, each framed by its bounding box;
    keyed by the bodies that share the box (idle pushers wait at one place)."""
    client, egl = sim.client, sim.renderer == "egl"
    boxes: dict[tuple[float, ...], list[int]] = {}
    for index in range(pb.getNumBodies(physicsClientId=client)):
        body = pb.getBodyUniqueId(index, physicsClientId=client)
        parts = [pb.getAABB(body, link, physicsClientId=client) for link in range(-1, pb.getNumJoints(body, physicsClientId=client))]
        low, high = np.min([b[0] for b in parts], axis=0), np.max([b[1] for b in parts], axis=0)
        boxes.setdefault(tuple(np.round(np.concatenate([low, high]), 6)), []).append(body)
    out = {}
    for box, bodies in boxes.items():
        low, high = np.array(box[:3]), np.array(box[3:])
        centre, radius = (low + high) / 2, max(float(np.linalg.norm(high - low)) / 2, MIN_VIEW_RADIUS_M)
        eye = centre + VIEW_FROM * radius / np.tan(np.radians(VIEW_FOVY_DEG / 2))
        view = pb.computeViewMatrix(eye.tolist(), centre.tolist(), [0, 0, 1], physicsClientId=client)
        projection = pb.computeProjectionMatrixFOV(VIEW_FOVY_DEG, 1.0, radius * 0.05, radius * 10, physicsClientId=client)
        with quiet_stdout():
            for _ in range(2):  # the plugin's first image of a client comes out before its textures are set up
                if egl:
                    prepare_egl_draw(client, VIEW_PX, VIEW_PX, scissor=True, shadow_map=False)
                image = pb.getCameraImage(VIEW_PX, VIEW_PX, view, projection, shadow=0, physicsClientId=client,
                                          renderer=pb.ER_BULLET_HARDWARE_OPENGL if egl else pb.ER_TINY_RENDERER,
                                          **({"lightDirection": LIGHT} if egl else {}))
        labels = np.asarray(image[4], dtype=np.int64).reshape(VIEW_PX, VIEW_PX)
        if egl:
            labels = np.where(labels == (1 << 24) - 1, -1, labels)
        out[tuple(bodies)] = (np.asarray(image[2], dtype=np.uint8).reshape(VIEW_PX, VIEW_PX, 4)[..., :3], labels)
    return out


def _grown(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one pixel (4-neighbourhood)."""
    grown = mask.copy()
    grown[1:] |= mask[:-1]
    grown[:-1] |= mask[1:]
    grown[:, 1:] |= mask[:, :-1]
    grown[:, :-1] |= mask[:, 1:]
    return grown


def _add_late_sphere(sim) -> int:
    """A plain visual-only sphere created after the whole scene (as the coach's hand marker is), beside the table."""
    visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.05, rgbaColor=[1.0, 0.0, 1.0, 1.0], physicsClientId=sim.client)
    return pb.createMultiBody(0.0, -1, visual, [0.3, 0.9, 0.9], physicsClientId=sim.client)


def _drawn(path: Path, renderer: str):
    with _sim(path, renderer) as sim:
        assert sim.renderer == renderer
        late = _add_late_sphere(sim)
        return _closeups(sim), late


def _chroma_and_spread(rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float]:
    pixels = rgb[mask].astype(np.float64)
    return (pixels / (pixels.sum(axis=1, keepdims=True) + 1e-9)).mean(axis=0), float(pixels.mean(axis=1).std())


@needs_egl
@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_body_of_a_shipped_world_is_drawn_alike_by_egl_and_tinyrenderer(path):
    tiny, late = _drawn(path, "tiny")
    egl, late_egl = _drawn(path, "egl")
    assert late == late_egl and sorted(tiny) == sorted(egl)
    for bodies in tiny:
        (rgb_t, seg_t), (rgb_e, seg_e) = tiny[bodies], egl[bodies]
        mask_t, mask_e = np.isin(seg_t, bodies), np.isin(seg_e, bodies)
        assert mask_t.sum() > 0.05 * VIEW_PX**2, f"bodies {bodies} are not in their own close-up"
        # Within a pixel of each other (OpenGL samples pixel centres, TinyRenderer corners).
        for a, b in ((mask_t, mask_e), (mask_e, mask_t)):
            inside = (a & _grown(b)).sum() / a.sum()
            assert inside >= MIN_COVER, f"{path.stem}: bodies {bodies} cover other pixels under EGL ({inside:.3f})"
        (chroma_t, spread_t), (chroma_e, spread_e) = _chroma_and_spread(rgb_t, mask_t), _chroma_and_spread(rgb_e, mask_e)
        assert np.abs(chroma_t - chroma_e).max() <= MAX_CHROMA, f"{path.stem}: bodies {bodies} have another colour under EGL"
        assert spread_e >= MIN_SPREAD_RATIO * spread_t, f"{path.stem}: bodies {bodies} lost their texture under EGL"
        difference = np.abs(rgb_t[mask_t].mean(axis=0) - rgb_e[mask_e].mean(axis=0)).max()
        assert difference <= MAX_MEAN_DIFF, f"{path.stem}: bodies {bodies} are drawn {difference:.0f} grey levels off under EGL"


@needs_egl
def test_two_live_egl_simulations_each_draw_their_own_scene():
    first, second = SHIPPED_BY_NAME["explore"], SHIPPED_BY_NAME["reach_perturbed"]
    with _sim(first, "egl") as a:
        alone = a.robot.stereo.capture().left
        with _sim(second, "egl") as b:
            other = b.robot.stereo.capture().left
            assert np.array_equal(a.robot.stereo.capture().left, alone)  # drawn in a's own context, not b's
            late = _add_late_sphere(a)  # created while b's context was the one last made current
            assert np.array_equal(b.robot.stereo.capture().left, other)
        assert np.array_equal(a.robot.stereo.capture().left, alone)  # b's plugin unloaded: a still draws
        assert (_closeups(a)[(late,)][1] == late).sum() > 0.05 * VIEW_PX**2


@needs_egl
def test_scissor_keeps_the_images_and_the_shadow_pass_is_skipped():
    path = SHIPPED_BY_NAME["explore"]
    images = {}
    for flags in ((True, False), (False, False), (True, True)):
        with _sim(path, "egl", egl_scissor=flags[0], egl_shadow_map=flags[1]) as sim:
            images[flags] = sim.robot.stereo.capture().left.astype(np.int64)
    with _sim(path, "tiny") as sim:
        tiny = sim.robot.stereo.capture().left.astype(np.int64)
    assert plugin_shadow_flag() is not None  # the plugin library's switch was found
    assert np.array_equal(images[(True, False)], images[(False, False)])
    assert not np.array_equal(images[(True, False)], images[(True, True)])
    # TinyRenderer draws no shadow (shadow=0): without the plugin's pass, EGL's image is closer to it.
    assert np.abs(images[(True, False)] - tiny).mean() < np.abs(images[(True, True)] - tiny).mean()


def test_auto_falls_back_to_tinyrenderer_with_the_same_images(monkeypatch):
    path = SHIPPED_BY_NAME["reach_perturbed"]
    with _sim(path, "tiny") as sim:
        tiny = sim.robot.stereo.capture()
    monkeypatch.setattr(render, "egl_available", lambda: False)
    with _sim(path, "auto") as sim:
        assert sim.renderer == "tiny"
        frame = sim.robot.stereo.capture()
    assert np.array_equal(frame.left, tiny.left) and np.array_equal(frame.right, tiny.right)


SHIPPED_BY_NAME = {p.stem: p for p in SHIPPED}


#: Grey level of the blue channel of the texel-coordinate texture (:func:`_texel_code`): every shade keeps the ratio.
CODE_BLUE = 200
#: Largest median distance between the texels TinyRenderer and EGL show at the same pixel of a box, texels of the
#: 512 px texture: measured ~3 (OpenGL samples pixel centres, TinyRenderer corners: half a pixel, ~3 texels here);
#: the plugin's own box mapping puts other parts of the image there (~150).
MAX_TEXEL_OFFSET = 12.0


def _texel_code(texture, color, seed, size_px):
    """A texture whose red and green channels count the texel's column and row (halved) over a constant blue."""
    column, row = np.meshgrid(np.arange(size_px), np.arange(size_px))
    return np.stack([column // 2, row // 2, np.full_like(column, CODE_BLUE)], axis=-1).astype(np.uint8)


def _box_capture(renderer: str, **render_updates):
    """A noise-free capture of the reach world (one textured box) and its truth, its texture the texel code."""
    with _sim(SHIPPED_BY_NAME["reach_perturbed"], renderer, **render_updates) as sim:
        sim.evaluation.record_captures()
        frame = sim.robot.stereo.capture()
        return frame, sim.evaluation.last_capture()


def _decoded_texels(rgb: np.ndarray) -> np.ndarray:
    """(h, w, 2) texel column and row a texel-coded image shows (shading scales the three channels alike)."""
    pixels = rgb.astype(np.float64)
    return 2.0 * CODE_BLUE * pixels[..., :2] / np.maximum(pixels[..., 2:3], 1.0)


@needs_egl
def test_a_box_shows_the_same_texels_on_both_renderers_and_sharp(monkeypatch):
    monkeypatch.setattr("app.sim.scene.make_texture", lambda texture, color, seed: _texel_code(texture, color, seed, 512))
    tiny, tiny_truth = _box_capture("tiny")
    offsets = {}
    for layout in (True, False):
        egl, egl_truth = _box_capture("egl", egl_box_layout=layout)
        # Pixels inside the box on both (a pixel in from its outline: the renderers' pixel centres differ by half a pixel).
        inside = ~_grown(~(tiny_truth.mask("box") & egl_truth.mask("box")))
        assert inside.sum() > 200
        offsets[layout] = np.median(np.linalg.norm(_decoded_texels(tiny.left)[inside] - _decoded_texels(egl.left)[inside], axis=1))
    assert offsets[True] <= MAX_TEXEL_OFFSET < offsets[False], offsets


#: Least ratio of the box's fine detail under EGL (mean absolute Laplacian of its grey pixels) to TinyRenderer's with
#: nearest-texel sampling (measured ~1); the plugin's mipmapped filtering leaves about half.
MIN_DETAIL_RATIO = 0.8


@needs_egl
def test_nearest_texel_sampling_keeps_the_texture_detail_and_the_background_is_white():
    tiny, tiny_truth = _box_capture("tiny")

    def detail(frame, truth) -> float:
        grey = frame.left.astype(np.float64).mean(axis=2)
        inside = ~_grown(~truth.mask("box"))
        laplacian = 4 * grey[1:-1, 1:-1] - grey[:-2, 1:-1] - grey[2:, 1:-1] - grey[1:-1, :-2] - grey[1:-1, 2:]
        return float(np.abs(laplacian[inside[1:-1, 1:-1]]).mean())

    ratios = {}
    for nearest in (True, False):
        egl, egl_truth = _box_capture("egl", egl_nearest_textures=nearest)
        ratios[nearest] = detail(egl, egl_truth) / detail(tiny, tiny_truth)
        empty = egl_truth.segmentation_left == -1
        assert empty.sum() > 0 and np.all(egl.left[empty] == 255)  # TinyRenderer's white where nothing is drawn
    assert ratios[False] < MIN_DETAIL_RATIO <= ratios[True], ratios
    egl, egl_truth = _box_capture("egl", egl_tiny_background=False)
    assert not np.all(egl.left[egl_truth.segmentation_left == -1] == 255)  # the plugin's own lavender


#: Largest mean difference between the EGL and TinyRenderer images of a shipped world's view, grey levels: measured
#: 1.7 on the reach world (TinyRenderer's small view-dependent highlight is drawn as a constant); the plugin's own
#: drawing (every ``egl_*`` image flag false) differs by ~39.
MAX_IMAGE_DIFF = 4.0
#: Largest fraction of the pixels whose body differs between the renderers (one pixel grid: measured 0).
MAX_LABEL_DIFF = 0.002
#: Every switch that makes EGL draw TinyRenderer's image (each false is the plugin's own drawing).
TINY_LOOK = ("egl_box_layout", "egl_nearest_textures", "egl_tiny_background", "egl_tiny_shading", "egl_tiny_pixel_grid")


@needs_egl
@pytest.mark.parametrize("name", ["reach_perturbed", "explore"])
def test_egl_draws_tinyrenderers_image_on_its_pixel_grid(name):
    path = SHIPPED_BY_NAME[name]
    with _sim(path, "tiny") as sim:
        sim.evaluation.record_captures()
        tiny, tiny_truth = sim.robot.stereo.capture(), sim.evaluation.last_capture()
    differences = {}
    for look in (True, False):
        with _sim(path, "egl", **{flag: look for flag in TINY_LOOK}) as sim:
            sim.evaluation.record_captures()
            egl, egl_truth = sim.robot.stereo.capture(), sim.evaluation.last_capture()
            assert (egl.calibration.intrinsics == tiny.calibration.intrinsics) == look
        differences[look] = float(np.abs(egl.left.astype(np.int64) - tiny.left).mean())
        if look:
            for camera in ("left", "right"):
                a, b = (getattr(t, f"segmentation_{camera}") for t in (tiny_truth, egl_truth))
                assert (a != b).mean() <= MAX_LABEL_DIFF, camera
            object_pixels = tiny_truth.mask(load_world(path).objects[0].name)
            assert np.allclose(egl_truth.depth_left[object_pixels], tiny_truth.depth_left[object_pixels], atol=1e-3)
    assert differences[True] <= MAX_IMAGE_DIFF < differences[False], differences


def test_auto_is_the_default_and_draws_with_egl_where_it_works_else_with_tinyrenderer(monkeypatch):
    path = SHIPPED_BY_NAME["reach_static"]
    world = load_world(path)
    assert world.robot.stereo.render.renderer == "auto"
    with build_simulation(world, path) as sim:
        assert sim.renderer == ("egl" if egl_available() else "tiny")
    monkeypatch.setattr(render, "egl_available", lambda: False)
    with build_simulation(world, path) as sim:
        assert sim.renderer == "tiny"
