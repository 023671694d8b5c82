"""Minimum-jerk point-to-point motion (Flash & Hogan 1985): zero velocity and acceleration at both ends."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skills.check import check_finite


def profile(s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The normalised minimum-jerk profile at phase ``s`` in [0, 1] and its derivative d/ds.

    ``10 s^3 - 15 s^4 + 6 s^5`` rises from 0 to 1 with zero velocity and acceleration at both ends.
    Scalar or array ``s``; cheap enough for the control loop.
    """
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def profile_acceleration(s: ArrayLike) -> NDArray[np.float64]:
    """d^2/ds^2 of :func:`profile`: ``60 s - 180 s^2 + 120 s^3`` (scalar or array ``s``)."""
    return 60 * s - 180 * s**2 + 120 * s**3


def minimum_jerk(
    start: ArrayLike, goal: ArrayLike, times: ArrayLike, duration: float | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Positions, velocities and accelerations of the minimum-jerk path from ``start`` to ``goal``.

    ``y(t) = y0 + (g - y0) (10 s^3 - 15 s^4 + 6 s^5)`` with ``s = t / duration`` clipped to [0, 1].

    Parameters
    ----------
    start, goal : array_like, shape (d,)
        End points (any unit).
    times : array_like, shape (T,)
        Sample times, s.
    duration : float, optional
        Movement time, s (default ``times[-1]``).

    Returns
    -------
    y, yd, ydd : ndarray, shape (T, d)
        Position, velocity (per s) and acceleration (per s^2).

    Raises
    ------
    ValueError
        If ``start`` and ``goal`` differ in shape, a value is not finite, or the duration is not positive.
    """
    y0 = np.atleast_1d(np.asarray(start, dtype=float))
    g = np.atleast_1d(np.asarray(goal, dtype=float))
    t = np.asarray(times, dtype=float).reshape(-1)
    if y0.ndim != 1 or y0.shape != g.shape:
        raise ValueError(f"start and goal: expected equal shapes (d,), got {y0.shape} and {g.shape}")
    check_finite(y0, "start")
    check_finite(g, "goal")
    check_finite(t, "times")
    T = float(t[-1]) if duration is None else float(duration)
    if not T > 0:
        raise ValueError(f"duration: expected > 0 s, got {T}")
    s = np.clip(t / T, 0.0, 1.0)[:, None]
    inside = ((t >= 0) & (t <= T))[:, None]
    delta = (g - y0)[None, :]
    shape, rate = profile(s)
    y = y0 + delta * shape
    yd = np.where(inside, delta * rate / T, 0.0)
    ydd = np.where(inside, delta * profile_acceleration(s) / T**2, 0.0)
    return y, yd, ydd


def sample_times(duration: float, rate_hz: float) -> NDArray[np.float64]:
    """Times (T,) from 0 to ``duration`` inclusive at ``rate_hz`` (``T = round(duration * rate) + 1``)."""
    if not (duration > 0 and rate_hz > 0):
        raise ValueError(f"duration and rate_hz: expected > 0, got {duration} and {rate_hz}")
    n = int(round(duration * rate_hz))
    return np.arange(n + 1) / float(rate_hz)
