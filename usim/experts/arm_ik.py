"""Inverse kinematics for the Reach-Alpha-5-like arm (base yaw, shoulder and elbow pitch, wrist roll, jaws).

Two solvers:

* ``planar_two_link`` — the closed form of the shoulder/elbow pair in the arm's vertical plane (after the
  base yaw), used as the initial guess and where the arm geometry is known in closed form;
* ``MujocoArmIK`` — damped least squares on the simulator's own kinematic model (``mj_jacSite`` on a scratch
  ``MjData``), so the solution matches the arm the physics moves, whatever its joint conventions.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


def planar_two_link(
    r: float, z: float, l1: float, l2: float, elbow_up: bool = True
) -> tuple[float, float, bool]:
    """Shoulder and elbow angles reaching (r, z) in the arm plane; angles from the r axis, elbow relative.

    Returns (q_shoulder, q_elbow, reachable); an out-of-reach target is projected onto the workspace
    boundary (arm stretched toward it, or folded at the inner limit).
    """
    d = float(np.hypot(r, z))
    reachable = abs(l1 - l2) <= d <= l1 + l2
    d = float(np.clip(d, abs(l1 - l2) + 1e-9, l1 + l2 - 1e-9))
    c2 = (d * d - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q2 = float(np.arccos(np.clip(c2, -1.0, 1.0)))
    if elbow_up:
        q2 = -q2
    phi = float(np.arctan2(z, r))
    q1 = phi - float(np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)))
    return q1, q2, reachable


@dataclass
class IKResult:
    q: np.ndarray  # joint angles of the solved joints (rad), within limits
    error_m: float  # remaining position error of the tool site
    converged: bool


class MujocoArmIK:
    """Position IK of a tool site over a set of arm hinge joints, by damped least squares.

    The vehicle pose is taken as fixed (the current ``qpos``); only the listed joints move, clamped to
    their ranges. Cost: one ``mj_kinematics`` + ``mj_comPos`` + ``mj_jacSite`` per iteration on a scratch
    ``MjData``; the live simulation state is never touched.
    """

    def __init__(self, model: mujoco.MjModel, joint_names: list[str], site_name: str, damping: float = 0.02):
        self.model = model
        self.scratch = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        if self.site_id < 0:
            sites = [model.site(i).name for i in range(model.nsite)]
            raise KeyError(f"site {site_name!r} not in model; sites: {sites}")
        self.joint_ids = []
        for name in joint_names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                joints = [model.joint(i).name for i in range(model.njnt)]
                raise KeyError(f"joint {name!r} not in model; joints: {joints}")
            self.joint_ids.append(jid)
        self.qadr = np.array([model.jnt_qposadr[j] for j in self.joint_ids])
        self.dofadr = np.array([model.jnt_dofadr[j] for j in self.joint_ids])
        self.lo = np.array(
            [model.jnt_range[j][0] if model.jnt_limited[j] else -np.pi for j in self.joint_ids]
        )
        self.hi = np.array([model.jnt_range[j][1] if model.jnt_limited[j] else np.pi for j in self.joint_ids])
        self.damping = damping
        self._jacp = np.zeros((3, model.nv))

    def site_position(self, qpos: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        d = self.scratch
        d.qpos[:] = qpos
        if q is not None:
            d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self.site_id].copy()

    def solve(
        self,
        qpos: np.ndarray,
        target_world: np.ndarray,
        q0: np.ndarray | None = None,
        iters: int = 30,
        tol: float = 2e-3,
        weights: np.ndarray | None = None,
        rest: np.ndarray | None = None,
        rest_weight: float = 0.0,
    ) -> IKResult:
        """Joint angles putting the tool site at ``target_world`` with the vehicle where ``qpos`` has it.

        ``weights`` (3,) down-weights position axes (world frame) that matter less. ``rest`` with
        ``rest_weight`` (m² per rad²) pulls the solution toward a preferred posture — it keeps a redundant or
        near-singular arm from jumping between solutions from one control step to the next.
        """
        d, m = self.scratch, self.model
        d.qpos[:] = qpos
        q = np.clip(np.array(qpos[self.qadr] if q0 is None else q0, dtype=float), self.lo, self.hi)
        W = np.ones(3) if weights is None else np.asarray(weights, float)
        err = np.inf
        for _ in range(iters):
            d.qpos[self.qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e = (np.asarray(target_world) - d.site_xpos[self.site_id]) * W
            err = float(np.linalg.norm(e))
            if err < tol:
                return IKResult(q, err, True)
            mujoco.mj_jacSite(m, d, self._jacp, None, self.site_id)
            J = self._jacp[:, self.dofadr] * W[:, None]
            if rest is None or rest_weight <= 0.0:
                JJt = J @ J.T + (self.damping**2) * np.eye(3)
                dq = J.T @ np.linalg.solve(JJt, e)
            else:
                n = len(q)
                H = J.T @ J + (rest_weight + self.damping**2) * np.eye(n)
                dq = np.linalg.solve(H, J.T @ e + rest_weight * (np.asarray(rest, float) - q))
            step = float(np.max(np.abs(dq)))
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lo, self.hi)
        return IKResult(q, err, err < 5 * tol)
