"""Whether pybullet's EGL renderer plugin works here, probed in a child interpreter (no heavy imports: see below).

The plugin calls ``exit()`` when EGL cannot initialise, so the probe runs in a fresh interpreter: it
draws a red box and checks that the image's centre comes out red. That child costs ~0.2 s of CPU and
~0.8 s of wall time on the 2-core machine (importing numpy and pybullet, llvmpipe's set-up), which
used to be spent inside ``build_simulation``, on the run's clock. The console entry
(:mod:`app.launch`) calls :func:`start_probe` before the command imports its ~3 s of modules, so
the child runs on the other core meanwhile and :func:`egl_available` only collects its answer.

This module imports nothing but the standard library, so that starting the probe costs no import time.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import subprocess
import sys

#: Seconds the EGL probe may take before the plugin counts as missing (a broken driver can hang).
EGL_PROBE_TIMEOUT_S = 60.0
#: Side of the probe's test image, px.
EGL_PROBE_SIZE_PX = 16

_EGL_PROBE = f"""
import sys, numpy as np, pybullet as pb
c = pb.connect(pb.DIRECT)
if pb.loadPlugin(sys.argv[1], "_eglRendererPlugin", physicsClientId=c) < 0:
    sys.exit(3)
v = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.5], rgbaColor=[1, 0, 0, 1], physicsClientId=c)
pb.createMultiBody(0, -1, v, [0, 0, 0], physicsClientId=c)
n = {EGL_PROBE_SIZE_PX}
view = pb.computeViewMatrix([3, 0, 0], [0, 0, 0], [0, 0, 1], physicsClientId=c)
projection = pb.computeProjectionMatrixFOV(40, 1, 0.1, 10, physicsClientId=c)
rgba = pb.getCameraImage(n, n, view, projection, renderer=pb.ER_BULLET_HARDWARE_OPENGL, physicsClientId=c)[2]
centre = np.asarray(rgba, dtype=np.uint8).reshape(n, n, 4)[n // 2, n // 2, :3]
sys.exit(0 if centre[0] > 128 and centre[1] < 64 and centre[2] < 64 else 4)
"""

#: The probe started ahead by :func:`start_probe` (at most one per process) and the pid of the process that started it
#: (a forked child cannot wait for its parent's child: it probes again).
_started: tuple[subprocess.Popen, int] | None = None


def egl_plugin_path() -> str | None:
    """The file of pybullet's ``eglRenderer`` plugin, None when this pybullet build has none."""
    spec = importlib.util.find_spec("eglRenderer")
    return None if spec is None or spec.origin is None else spec.origin


def start_probe() -> None:
    """Start the probe in the background (once per process; nothing when the plugin is missing or the answer is known)."""
    global _started
    if (_started is not None and _started[1] == os.getpid()) or egl_available.cache_info().currsize:
        return
    path = egl_plugin_path()
    if path is None:
        return
    try:
        _started = (subprocess.Popen([sys.executable, "-c", _EGL_PROBE, path], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), os.getpid())
    except OSError:
        _started = None


@functools.cache
def egl_available() -> bool:
    """Whether the EGL plugin loads and draws here: probed once per process (the answer of :func:`start_probe`'s child
    if one was started, else a child started now)."""
    start_probe()
    if _started is None or _started[1] != os.getpid():
        return False
    probe = _started[0]
    try:
        return probe.wait(timeout=EGL_PROBE_TIMEOUT_S) == 0
    except subprocess.TimeoutExpired:
        probe.kill()
        probe.wait()
        return False
