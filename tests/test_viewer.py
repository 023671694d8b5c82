"""The real-browser check: a short recording opened in the Rerun web viewer in headless Chromium
(software GL) renders its blueprint. Skipped where no Chromium (or websocket-client) is installed."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from tests.viewer_check import BrowserCheck, find_chromium, screenshot_recording

pytestmark = [
    pytest.mark.viewer,
    pytest.mark.sim,
    pytest.mark.skipif(find_chromium() is None, reason="no chromium installed (apt-get install chromium)"),
    pytest.mark.skipif(importlib.util.find_spec("websocket") is None, reason="websocket-client missing (pip install -e '.[viewer]')"),
]


def test_a_look_recording_renders_in_headless_chromium(tmp_path):
    from PIL import Image

    from app.run import run_world
    from app.telemetry.readback import rerun_cli
    from app.world import WORLDS_DIR

    recording = run_world(WORLDS_DIR / "tabletop.toml", tmp_path / "look.rrd", max_sim_s=1.0).recording
    png = tmp_path / "look.png"
    seconds = screenshot_recording(recording, png, find_chromium(), rerun_cli(), BrowserCheck(timeout_s=900.0))
    pixels = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    assert seconds >= 0 and pixels.shape[:2] == (BrowserCheck.height, BrowserCheck.width)
    # not one flat colour: the layout's panels, the table and the robot are drawn
    assert pixels.std() > BrowserCheck.min_std and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 200
