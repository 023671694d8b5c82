"""Fixtures of the app tests: one local Ray for every test that runs a campaign on the Ray backend."""

from __future__ import annotations

import math
from typing import Any

import pytest

#: CPUs of the tests' local Ray: the CI machine's two cores.
RAY_CPUS = 2
#: Figure keys that measure time (wall or CPU): the only ones allowed to differ between backends.
TIMING_MARKERS = ("wall", "cpu", "_us", "_hz", "realtime_factor", "campaign", "_ms_median_timing")


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray with two CPUs, started once (``run_campaign`` uses it and leaves it running)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=RAY_CPUS, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def without_timings(value: Any) -> Any:
    """``value`` (nested figures) without the keys that measure time; NaN as "nan" (so that equal figures compare equal)."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if not any(m in k for m in TIMING_MARKERS)}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value
