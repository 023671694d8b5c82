"""Inverse kinematics of a hand position through a forward-kinematics callable alone (no chain model).

For a port that answers ``hand_pose_at(q)`` but exposes no serial chain: damped least squares
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with the position Jacobian ``J`` (3, n) by forward
differences of the callable. Used once per event (a via point after a push), never in the 1 kHz loop.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from skills.check import check_finite
from skills.config import ParamGroup
from skills.motion.ik import dls_step

#: ``fk(q) -> pose`` (4, 4) of the hand for joint positions q (n,).
ForwardKinematics = Callable[[NDArray[np.float64]], NDArray[np.float64]]


class PointIKParams(ParamGroup):
    """Damped least squares on a finite-difference Jacobian (a few iterations for a few centimetres)."""

    damping: float = Field(1e-3, ge=0, description="Damping lambda of (J J^T + lambda^2 I), m.")
    step_rad: float = Field(1e-6, gt=0, description="Forward-difference step of each joint for the Jacobian, rad.")
    tolerance_m: float = Field(1e-4, gt=0, description="Position error at which the iteration stops, m.")
    max_iterations: int = Field(20, ge=1, description="Most iterations.")


def solve_point(fk: ForwardKinematics, target: NDArray[np.float64], q_init: NDArray[np.float64],
                params: PointIKParams | None = None,
                limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None) -> tuple[NDArray[np.float64], float]:
    """Joints (n,) putting the hand at ``target`` (3,) m, starting from ``q_init`` (n,); and the remaining error, m.

    ``limits`` (lower (n,), upper (n,)) rad: each iterate is clipped into them (projected steps), so a target the arm
    reaches only past a limit leaves a remaining error instead of a posture the joints cannot take.
    """
    params = params if params is not None else PointIKParams()
    q = np.array(q_init, dtype=float)
    low, high = (None, None) if limits is None else (np.asarray(limits[0], dtype=float), np.asarray(limits[1], dtype=float))
    if low is not None:
        q = np.clip(q, low, high)
    target = np.asarray(target, dtype=float).reshape(3)
    check_finite(q, "q_init")
    check_finite(target, "target")
    eye = np.eye(len(q))
    error = np.inf
    for _ in range(params.max_iterations):
        here = fk(q)[:3, 3]
        residual = target - here
        error = float(np.linalg.norm(residual))
        if error < params.tolerance_m:
            break
        jac = np.stack([(fk(q + params.step_rad * e)[:3, 3] - here) / params.step_rad for e in eye], axis=1)  # (3, n)
        q = q + dls_step(jac[None], residual[None], params.damping)[0]
        if low is not None:
            q = np.clip(q, low, high)
    else:
        error = float(np.linalg.norm(target - fk(q)[:3, 3]))
    return q, error


__all__ = ["PointIKParams", "solve_point", "ForwardKinematics"]
