"""Inverse kinematics of the arm on the companion's Pinocchio model: joint angles that put the
tool centre at a position in the body frame (FRD, m), optionally with a tool pitch.

Damped least squares on the tool point's Jacobian, joint limits enforced by clamping every
iterate, from several seeds (the mission's previous pose first, so consecutive poses move
little). A solution is accepted only if the tool is within ``tol_m`` (default 0.1 mm) of the
target and the pitch within ``tol_rad``; otherwise :class:`IKError` says how close the best
attempt came and why (out of reach, joint limits) - the mission checker refuses the step.

The OpenMANIPULATOR-X has 4 joints: yaw (1) and three pitch joints (2-4). Position alone leaves
one degree of freedom, which the solver resolves towards the seed; ``pitch_rad`` (the angle of
the tool x axis below the body's x-y plane; FRD z is down, so positive points the tool down)
fixes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from companion.model.arm import VehicleModel

TOOL_X_M = 0.126  # ROBOTIS URDF: tool centre 0.126 m along link 4's x from joint 4


class IKError(ValueError):
    pass


@dataclass(frozen=True)
class IKSolution:
    q_rad: np.ndarray  # (n,)
    position_error_m: float
    pitch_error_rad: float
    iterations: int


def tool_pose(model: VehicleModel, q_rad: np.ndarray, tool_x_m: float = TOOL_X_M) -> tuple[np.ndarray, float]:
    """(tool centre position FRD m, tool pitch rad): pitch = angle of the tool x axis below the
    body x-y plane (FRD z is down, so positive pitch points the tool down)."""
    data = model.arm_data
    pin.forwardKinematics(model.arm_model, data, np.asarray(q_rad, dtype=float))
    M = data.oMi[model.arm_joint_ids[-1]]
    x = M.rotation[:, 0]
    return M.translation + tool_x_m * x, math.asin(max(-1.0, min(1.0, float(x[2]))))


def _jacobian(model: VehicleModel, q: np.ndarray, tool_x_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    m, data = model.arm_model, model.arm_data
    jid = model.arm_joint_ids[-1]
    pin.computeJointJacobians(m, data, q)  # also runs the forward kinematics
    M = data.oMi[jid]
    J = pin.getJointJacobian(m, data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)  # (6, n) [lin; ang]
    x = M.rotation[:, 0]
    r = tool_x_m * x
    Jp = J[:3] + np.cross(J[3:].T, r).T  # v_tool = v_joint + w x r, column by column
    # d(pitch)/dq = d(asin x_z)/dq, with dx/dt = w x x
    dxz = np.cross(J[3:].T, x)[:, 2]
    c = math.sqrt(max(1e-12, 1.0 - float(x[2]) ** 2))
    return M.translation + r, np.vstack((Jp, dxz[None, :] / c)), math.asin(max(-1.0, min(1.0, float(x[2]))))


def solve_ik(model: VehicleModel, target_frd_m, pitch_rad: float | None = None, seed_q_rad=None,
             tol_m: float = 1e-4, tol_rad: float = 1e-3, tool_x_m: float = TOOL_X_M,
             max_iter: int = 200) -> IKSolution:
    arm = model.vehicle.arm
    lo, hi = np.asarray(arm.q_min_rad, dtype=float), np.asarray(arm.q_max_rad, dtype=float)
    target = np.asarray(target_frd_m, dtype=float)
    if target.shape != (3,) or not np.isfinite(target).all():
        raise IKError(f"IK target must be 3 finite numbers (m, body FRD), got {target_frd_m!r}")
    n = model.n_joints
    seeds = []
    if seed_q_rad is not None:
        seeds.append(np.clip(np.asarray(seed_q_rad, dtype=float), lo, hi))
    rng = np.random.default_rng(0)
    seeds += [np.clip(np.array([math.atan2(target[1], target[0]), 0.0, -math.pi / 2, 0.0])[:n], lo, hi)]
    seeds += [rng.uniform(lo, hi) for _ in range(12)]
    best = None
    lam = 1e-3
    for q0 in seeds:
        q = q0.copy()
        for it in range(max_iter):
            p, J, pitch = _jacobian(model, q, tool_x_m)
            e = target - p
            rows = 3
            if pitch_rad is not None:
                e = np.append(e, pitch_rad - pitch)
                rows = 4
            Jr = J[:rows]
            err_p = float(np.linalg.norm(e[:3]))
            err_a = abs(float(e[3])) if rows == 4 else 0.0
            if best is None or err_p + 0.1 * err_a < best[1] + 0.1 * best[2]:
                best = (q.copy(), err_p, err_a, it)
            if err_p <= tol_m and err_a <= tol_rad:
                return IKSolution(q, err_p, err_a, it)
            dq = Jr.T @ np.linalg.solve(Jr @ Jr.T + lam * np.eye(rows), e)
            step = float(np.linalg.norm(dq))
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, lo, hi)
            if step < 1e-10:
                break
    q, err_p, err_a, _ = best
    reach = float(np.linalg.norm(target - tool_pose(model, np.zeros(n), tool_x_m)[0]))
    why = "out of reach or blocked by the joint limits"
    raise IKError(f"IK cannot reach {target.round(4).tolist()} m (body FRD)"
                  + (f" with tool pitch {pitch_rad:.3f} rad" if pitch_rad is not None else "")
                  + f": best {err_p * 1e3:.1f} mm / {err_a:.3f} rad off at q = {np.round(q, 3).tolist()} "
                  f"({why}; the target is {reach:.3f} m from the tool at q = 0)")
