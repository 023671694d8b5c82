"""The coach's hand marker under both rasterisers: its colour test finds every marker pixel and nothing else, beside
the tabletop world's red textured object that EGL lights brightly (the old test let ~300 of its pixels through)."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from app.coaching.reach import MARKER_RGBA, marker_mask
from app.sim import build_simulation
from app.sim.render import egl_available
from app.world import WORLDS_DIR, load_world, with_stereo

pytestmark = pytest.mark.sim

TABLETOP = WORLDS_DIR / "tabletop.toml"
#: Where the marker is shown, m (base frame): over the table, in front of the objects, the red one in view.
SPOTS = ([0.45, -0.1, 0.85], [0.55, 0.1, 0.8], [0.5, 0.0, 0.9])
#: The coach's marker radius (params.coach.marker_radius_m), m.
RADIUS_M = 0.012
_NO_EGL = pytest.mark.skipif(not egl_available(), reason="no EGL here")
#: The rasterisers, and EGL's own drawing (every egl_* image flag false: the old path, which lit the red object brightly).
RENDERERS = ["tiny", pytest.param("egl", marks=_NO_EGL), pytest.param("egl_old", marks=_NO_EGL)]
OLD_EGL_LOOK = {flag: False for flag in ("egl_box_layout", "egl_nearest_textures", "egl_tiny_background", "egl_tiny_shading",
                                         "egl_tiny_pixel_grid")}


@pytest.mark.parametrize("renderer", RENDERERS)
def test_the_marker_colour_test_finds_the_marker_and_nothing_else(renderer):
    world = load_world(TABLETOP)
    look = OLD_EGL_LOOK if renderer == "egl_old" else {}
    render = world.robot.stereo.render.model_copy(update={"renderer": renderer.removesuffix("_old"), **look})
    with build_simulation(with_stereo(world, latency_frames=0, render=render), TABLETOP) as sim:
        visual = pb.createVisualShape(pb.GEOM_SPHERE, radius=RADIUS_M, rgbaColor=list(MARKER_RGBA), physicsClientId=sim.client)
        marker = pb.createMultiBody(0.0, -1, visual, SPOTS[0], physicsClientId=sim.client)
        stereo = sim.robot.stereo
        stereo.keep_truth = True
        reddish = 0
        for spot in SPOTS:
            pb.resetBasePositionAndOrientation(marker, spot, [0, 0, 0, 1], physicsClientId=sim.client)
            frame = stereo.capture()
            for image, labels in ((frame.left, stereo.last_truth.segmentation_left), (frame.right, stereo.last_truth.segmentation_right)):
                on_marker = labels == marker
                assert on_marker.sum() > 20
                found = marker_mask(image)
                assert np.array_equal(found & on_marker, on_marker)  # lit, shaded and noisy sides all pass
                assert not np.any(found & ~on_marker)
                pixels = image[~on_marker].astype(int)
                reddish += int(np.sum((pixels[:, 0] > 90) & (pixels[:, 2] > 90) & (pixels[:, 1] < 0.45 * pixels[:, 2])))
        if renderer == "egl_old":
            assert reddish > 100  # the scene does hold the pixels the old test took for the marker
