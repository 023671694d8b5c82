"""Switching between stiff reaching and compliant yielding on the external torque (Forte et al. §3.3).

High stiffness tracks the generalised reach; when any joint's external torque estimate exceeds
``threshold_nm`` a person is pushing, and the arm turns compliant. It returns to high stiffness once
every joint has stayed below ``release_nm`` (hysteresis) for ``quiet_s`` and at least ``min_low_s``
after the switch, so a brief dip in a long push does not stiffen the arm against the person.
"""

from __future__ import annotations

from enum import Enum

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.config import ParamGroup
from skills.control.computed_torque import ControlParams


class StiffnessParams(ParamGroup):
    """Stiffness switching of the reaching arm on external torque (Forte et al. §3.3: threshold 'determined empirically').

    The threshold default sits well above the observer's no-contact reading (below 0.03 N m on this
    simulator, FACTS) and well below a person's push.
    """

    threshold_nm: float = Field(0.8, gt=0, description="External torque on any joint that turns the arm compliant, N m.")
    release_nm: float = Field(0.4, gt=0, description="Every joint below this for quiet_s ends the perturbation, N m.")
    quiet_s: float = Field(0.2, ge=0, description="How long the torque must stay below release_nm, s.")
    min_low_s: float = Field(0.3, ge=0, description="Shortest compliant spell, s.")
    low_kp: float = Field(2.0, ge=0, description="Compliant-mode stiffness gain, s^-2.")
    low_kv: float = Field(6.0, ge=0, description="Compliant-mode damping gain, s^-1.")
    limit_margin_rad: float = Field(
        0.05, ge=0, description="Compliant, a joint closer than this to one of its limits is braked and pushed back (soft joint "
        "limits, as the LWR's compliant modes have): a pushed arm that coasts on would otherwise hit the hard stop, whose "
        "reaction the observer reads as an external torque above the hard limit; 0: none, rad (ours).")
    limit_kp: float = Field(100.0, ge=0, description="Soft joint limit stiffness inside the margin, s^-2 (rad/s^2 per rad of depth).")
    limit_kv: float = Field(
        40.0, ge=0, description="Soft joint limit damping of motion towards the limit inside the margin, s^-1: a joint coasting "
        "at 1.5 rad/s stops within about 0.04 rad (ours).")


class StiffnessMode(str, Enum):
    HIGH = "high"
    LOW = "low"


class StiffnessSwitch:
    """The stiffness mode as a function of the external-torque history."""

    def __init__(self, params: StiffnessParams) -> None:
        if params.release_nm >= params.threshold_nm:
            raise ValueError(f"release_nm ({params.release_nm}) must be below threshold_nm ({params.threshold_nm})")
        self._params = params
        self.mode = StiffnessMode.HIGH
        self._since_s = 0.0
        self._quiet_since_s: float | None = None
        self.switches = 0

    def update(self, external_torque: NDArray[np.float64], now_s: float) -> StiffnessMode:
        """The mode after seeing the estimate (n,) N m at time ``now_s`` s."""
        return self.update_peak(float(np.max(np.abs(external_torque))) if len(external_torque) else 0.0, now_s)

    def update_peak(self, peak: float, now_s: float) -> StiffnessMode:
        """:meth:`update` given the largest joint's external torque magnitude ``peak``, N m (the control loop's form)."""
        p = self._params
        if self.mode is StiffnessMode.HIGH:
            if peak > p.threshold_nm:
                self.mode, self._since_s, self._quiet_since_s = StiffnessMode.LOW, now_s, None
                self.switches += 1
            return self.mode
        if peak >= p.release_nm:
            self._quiet_since_s = None
        elif self._quiet_since_s is None:
            self._quiet_since_s = now_s
        quiet_long_enough = self._quiet_since_s is not None and now_s - self._quiet_since_s >= p.quiet_s
        if quiet_long_enough and now_s - self._since_s >= p.min_low_s:
            self.mode, self._since_s = StiffnessMode.HIGH, now_s
            self.switches += 1
        return self.mode


def gains_for(mode: StiffnessMode, control: ControlParams, stiffness: StiffnessParams) -> ControlParams:
    """The computed-torque gains of a mode: the reaching gains, or the compliant ones."""
    if mode is StiffnessMode.HIGH:
        return control
    return control.model_copy(update={"kp": stiffness.low_kp, "kv": stiffness.low_kv})
