"""Task functions of tests/app/test_campaign.py (module level: spawned workers and Ray actors import them)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from threadpoolctl import threadpool_info


def square(shared: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    """``spec["x"]`` squared plus the shared offset; raises for a negative ``x``; sleeps ``shared["sleep_s"]``."""
    time.sleep(shared.get("sleep_s", 0.0))
    if spec["x"] < 0:
        raise ValueError(f"negative x {spec['x']}")
    rng = np.random.default_rng(spec["x"])
    return {"y": spec["x"] ** 2 + shared["offset"], "draw": rng.normal(size=3), "pid": os.getpid(),
            "f32": np.arange(3, dtype=np.float32) / 3}


def slow_after(shared: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    """Like :func:`square`, but a task with ``x >= shared["slow_from"]`` first sleeps ``shared["slow_s"]``."""
    if spec["x"] >= shared["slow_from"]:
        time.sleep(shared["slow_s"])
    return square(shared, spec)


def die_once(shared: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    """Like :func:`square`, but the worker SIGKILLs itself the first time it runs the task named in ``shared["kill"]``."""
    marker = Path(shared["marker"])
    if spec["x"] == shared["kill"] and not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return square(shared, spec)


def always_die(shared: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    """The worker SIGKILLs itself on the task named in ``shared["kill"]``, every time."""
    if spec["x"] == shared["kill"]:
        os.kill(os.getpid(), signal.SIGKILL)
    return square(shared, spec)


def thread_counts(shared: dict[str, Any], spec: dict[str, Any]) -> dict[str, Any]:
    """How many threads OpenCV, each BLAS pool and Mesa's llvmpipe would use inside the task."""
    return {"opencv": cv2.getNumThreads(), "blas": sorted({pool["num_threads"] for pool in threadpool_info()}),
            "llvmpipe": os.environ.get("LP_NUM_THREADS")}
