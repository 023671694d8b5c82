"""Joint references sampled on a fixed grid: a rolled-out primitive followed by a minimum-jerk return.

A push (seed §2.3) is a generalised DMP rolled out once at the control period, then the arm comes
back to where it started. The computed-torque controller samples the reference every control
step, so both parts are precomputed on the same time grid and sampling is an index look-up.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from skills.control.computed_torque import JointSetpoint
from skills.motion.minimum_jerk import minimum_jerk


class SampledPath:
    """A joint reference: a rolled-out path (sampled every ``dt``), then a minimum-jerk return to ``home``.

    Parameters
    ----------
    y, yd, ydd : ndarray, shape (T, n)
        Positions (rad), velocities (rad/s) and accelerations (rad/s^2) of the rolled-out path,
        sample ``k`` at time ``k * dt``.
    dt : float
        Sampling period of the path and of the return, s.
    home : ndarray, shape (n,)
        Where the return ends, rad.
    return_s : float
        Duration of the return, s.

    Attributes
    ----------
    push_s : float
        When the path ends and the return starts, s (``(T - 1) * dt``).
    total_s : float
        When the return ends, s.
    """

    def __init__(self, y: NDArray[np.float64], yd: NDArray[np.float64], ydd: NDArray[np.float64], dt: float,
                 home: NDArray[np.float64], return_s: float) -> None:
        self.y, self.yd, self.ydd, self.dt = y, yd, ydd, dt
        self.home, self.return_s = home, return_s
        self.push_s = (len(y) - 1) * dt
        self.total_s = self.push_s + return_s
        # the return sampled once on the same grid (a per-step minimum-jerk call cost a sixth of a learning run)
        self._back = minimum_jerk(y[-1], home, np.arange(int(np.ceil(return_s / dt)) + 1) * dt, return_s)

    def sample(self, t: float) -> JointSetpoint:
        """The setpoint at ``t`` s since the start: the nearest grid sample; the last one after the end."""
        if t <= self.push_s:
            k = min(int(round(t / self.dt)), len(self.y) - 1)
            return JointSetpoint(self.y[k], self.yd[k], self.ydd[k])
        y, yd, ydd = self._back
        k = min(int(round((t - self.push_s) / self.dt)), len(y) - 1)
        return JointSetpoint(y[k], yd[k], ydd[k])
