"""SampledPath: a rolled-out path on a grid, then a minimum-jerk return home."""

from __future__ import annotations

import numpy as np
import pytest

from skills.motion.path import SampledPath


def _path(dt: float = 0.01, samples: int = 51, return_s: float = 0.3) -> tuple[SampledPath, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    t = np.arange(samples) * dt
    y = np.column_stack([np.sin(t), t**2, rng.normal(size=samples).cumsum() * 1e-3])
    home = np.array([0.2, -0.1, 0.05])
    return SampledPath(y, np.gradient(y, dt, axis=0), np.zeros_like(y), dt, home, return_s), y, home


def test_the_path_is_sampled_at_its_nearest_grid_point():
    path, y, _ = _path()
    assert path.push_s == pytest.approx(0.5) and path.total_s == pytest.approx(0.8)
    for k in (0, 7, 50):
        assert np.array_equal(path.sample(k * 0.01).position, y[k])
    assert np.array_equal(path.sample(0.0349).position, y[3])  # rounds to the nearest sample
    assert np.array_equal(path.sample(0.0351).position, y[4])


def test_the_return_starts_where_the_path_ends_and_comes_to_rest_at_home():
    path, y, home = _path()
    start = path.sample(path.push_s + 1e-9)
    assert start.position == pytest.approx(y[-1])
    middle = path.sample(path.push_s + 0.15)
    assert np.all(np.abs(middle.velocity) > 0), "moving halfway back"
    end = path.sample(path.total_s)
    assert end.position == pytest.approx(home) and end.velocity == pytest.approx(np.zeros(3), abs=1e-12)
    late = path.sample(path.total_s + 5.0)
    assert np.array_equal(late.position, end.position), "after the return it holds home"
