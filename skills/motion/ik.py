"""Damped-least-squares inverse kinematics of a hand position, batched, along whole paths.

For a 7-DOF arm and a 3-D position target the solution is redundant (four null-space DOF). Along a
path each sample starts from the previous sample's solution, takes one null-space step towards the
rest posture ``q_rest`` (``(I - J^+ J) k d (q_rest - q)``, ``d`` the hand's travel since the last
sample), then Newton steps
``dq = J^T (J J^T + lambda^2 I)^-1 e`` until the position error is below the tolerance. The result
is a smooth, deterministic function of the path ("consistent" IK): nearby targets get nearby
joint solutions, which is what the GP of MPG interpolates.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from skills.check import check_array, check_finite, check_vector
from skills.config import ParamGroup
from skills.motion.kinematics import SerialChain


class IKParams(ParamGroup):
    """Damped-least-squares inverse kinematics of a hand position (3 of the arm's 7 DOF)."""

    damping: float = Field(1e-3, ge=0, description="Damping lambda of (J J^T + lambda^2 I), m.")
    tolerance_m: float = Field(1e-11, gt=0, description="Position error at which the iteration stops, m.")
    max_iterations: int = Field(50, ge=1, description="Iterations per target point.")
    posture_gain_per_m: float = Field(
        2.0, ge=0, description="Null-space pull towards the rest posture per metre of hand travel along a path, 1/m "
        "(per distance, not per sample, so the solution does not depend on the sampling)."
    )


def dls_step(jac: NDArray[np.float64], error: NDArray[np.float64], damping: float) -> NDArray[np.float64]:
    """Batched ``J^T (J J^T + lambda^2 I)^-1 e``: jac (B, 3, n), error (B, 3) -> (B, n)."""
    a = jac @ jac.transpose(0, 2, 1) + damping**2 * np.eye(3)
    return np.einsum("bji,bj->bi", jac, np.linalg.solve(a, error[..., None])[..., 0])


def solve_positions(
    chain: SerialChain,
    targets: ArrayLike,
    q_init: ArrayLike,
    params: IKParams | None = None,
    q_rest: ArrayLike | None = None,
    travel: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint vectors (B, n) putting the tool point at ``targets`` (B, 3), m, starting from ``q_init`` (B, n).

    ``travel`` (B,), m, is how far the hand moved since the previous solution: the null-space pull
    towards ``q_rest`` is ``posture_gain_per_m * travel`` of the difference. Returns the solutions
    and their remaining position errors (B,), m.
    """
    params = params if params is not None else IKParams()
    p = np.asarray(targets, dtype=float).reshape(-1, 3)
    q = np.array(np.broadcast_to(np.asarray(q_init, dtype=float), (len(p), chain.n_joints)))
    check_finite(p, "targets")
    check_finite(q, "q_init")
    travel = np.zeros(len(p)) if travel is None else np.broadcast_to(np.asarray(travel, dtype=float), (len(p),))
    if q_rest is not None and params.posture_gain_per_m > 0 and np.any(travel > 0):
        pose, jac = chain.jacobian(q)
        jp = jac[:, :3]
        pinv = jp.transpose(0, 2, 1) @ np.linalg.inv(jp @ jp.transpose(0, 2, 1) + params.damping**2 * np.eye(3))
        null = np.eye(chain.n_joints) - pinv @ jp
        gain = params.posture_gain_per_m * travel[:, None]
        q = q + np.einsum("bij,bj->bi", null, gain * (np.asarray(q_rest, dtype=float) - q))
    error = np.full(len(p), np.inf)
    for _ in range(params.max_iterations):
        pose, jac = chain.jacobian(q)
        residual = p - pose[:, :3, 3]
        error = np.linalg.norm(residual, axis=1)
        if error.max() < params.tolerance_m:
            break
        q = q + dls_step(jac[:, :3], residual, params.damping)
    else:
        error = np.linalg.norm(p - chain.position(q), axis=1)
    return q, error


def solve_paths(
    chain: SerialChain,
    paths: ArrayLike,
    q_start: ArrayLike,
    params: IKParams | None = None,
    q_rest: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], float]:
    """Joint trajectories (B, T, n) following Cartesian paths (B, T, 3) sample by sample.

    All paths start from ``q_start`` (n,) (its tool point should be the paths' first sample);
    ``q_rest`` (default ``q_start``) is the posture the null space is pulled towards. Returns the
    trajectories and the largest position error over all samples, m.
    """
    params = params if params is not None else IKParams()
    xyz = np.asarray(paths, dtype=float)
    if xyz.ndim == 2:
        xyz = xyz[None]
    xyz = check_array(xyz, ("B", "T", 3), "paths")
    start = check_vector(q_start, chain.n_joints, "q_start")
    rest = start if q_rest is None else np.asarray(q_rest, dtype=float)
    batch, samples, _ = xyz.shape
    out = np.empty((batch, samples, chain.n_joints))
    q = np.broadcast_to(start, (batch, chain.n_joints)).copy()
    worst = 0.0
    for j in range(samples):
        travel = np.linalg.norm(xyz[:, j] - xyz[:, j - 1], axis=1) if j > 0 else np.zeros(batch)
        q, error = solve_positions(chain, xyz[:, j], q, params, rest, travel)
        out[:, j] = q
        worst = max(worst, float(error.max()))
    return out, worst
