"""Closed-loop gaze: a proportional pan/tilt correction from the target's angular offset."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from skills.config import ParamGroup


class GazeParams(ParamGroup):
    """Closed-loop gaze: turn the head until the target's image centroid is on the optical axis."""

    tolerance_deg: float = Field(
        2.0, gt=0, description="Angle between target direction and optical axis that counts as centred."
    )
    gain: float = Field(
        0.7, gt=0, le=1, description="Fraction of the measured angular error corrected per tick."
    )
    max_step_deg: float = Field(8.0, gt=0, description="Largest head command change per tick, degrees.")
    settle_ticks: int = Field(3, ge=1, description="Consecutive centred ticks needed to succeed.")
    lost_ticks: int = Field(10, ge=1, description="Consecutive ticks without the target before failing.")
    timeout_s: float = Field(8.0, gt=0, description="Longest a gaze may take, s of simulated time.")
    track_radius_m: float = Field(
        0.02, gt=0, description="A sighting with a point this close to one of the target's last points is the target, m."
    )



def gaze_step(
    pan_rad: float,
    tilt_rad: float,
    horizontal_deg: float,
    vertical_deg: float,
    params: GazeParams,
    limits: tuple[tuple[float, float], tuple[float, float]],
) -> tuple[float, float]:
    """Next (pan, tilt) command, rad, that turns the optical axis towards the target.

    Parameters
    ----------
    pan_rad, tilt_rad : float
        Current head joint angles (pan positive to the left, tilt positive downwards), rad.
    horizontal_deg, vertical_deg : float
        Target direction relative to the optical axis: positive to the image's right and downwards.
    params : GazeParams
        ``gain`` (fraction of the error corrected per tick) and ``max_step_deg``.
    limits : ((pan_min, pan_max), (tilt_min, tilt_max))
        Joint limits, rad.

    Returns
    -------
    (pan, tilt) : tuple of float
        The command, clipped to the step size and the limits. A target to the right turns the head
        right (pan decreases); a target below tilts it further down.
    """
    max_step = np.radians(params.max_step_deg)
    d_pan = float(np.clip(-params.gain * np.radians(horizontal_deg), -max_step, max_step))
    d_tilt = float(np.clip(params.gain * np.radians(vertical_deg), -max_step, max_step))
    (pan_min, pan_max), (tilt_min, tilt_max) = limits
    return float(np.clip(pan_rad + d_pan, pan_min, pan_max)), float(np.clip(tilt_rad + d_tilt, tilt_min, tilt_max))
