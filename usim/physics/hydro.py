"""Fossen hydrodynamics for the vehicle, applied each physics step through ``data.xfrc_applied``.

MuJoCo's own fluid model has no buoyancy and no added-mass acceleration term, so this module does it:

* **added mass** — as *armature* on the free joint's six DoFs: the rotational DoFs are body-frame, so
  K M N go in directly; the translational DoFs are world-frame, so their diagonal is ``diag(R·M_A·Rᵀ)``
  (off-diagonal terms ≤ (Y−X)/2 = 0.38 kg at 45° yaw are neglected). Armature enters MuJoCo's mass matrix,
  so the term is integrated implicitly — an explicit ``−M_A·a`` force is unstable when M_A,z > m.
  The added-mass Coriolis/centripetal forces ``−C_A(ν_r)ν_r`` are applied as forces (the Munk moment part
  scaled by ``HullParams.munk_moment_scale``, default 0: see there why).
* **damping** — ``−(D_l + D_q·|ν_r|)·ν_r`` in the body frame on the velocity relative to the water.
* **buoyancy** — ``ρ·g·V`` upward at the centre of buoyancy, so the CoB–CoG offset gives the restoring moment;
  the CoB is trimmed horizontally over the complete robot's CoG (``trim``) so the vehicle rests level.
* **surface** — all three scale with the submerged fraction of the hull height below z = 0.
* **current** — a mean world velocity plus slow Ornstein–Uhlenbeck gusts (``WaterCurrent``).

Arm links and scene objects get no hydrodynamics here (objects carry their own buoyancy via ``gravcomp``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from usim.robot.params import GRAVITY, WATER_DENSITY, RobotParams

SURFACE_Z = 0.0


@dataclass(frozen=True)
class CurrentParams:
    """Water current in the world frame: ``mean`` (m/s) plus gusts of std ``gust_std`` (m/s per axis,
    the vertical one scaled by ``vertical_share``) correlated over ``gust_time_s``."""

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std: float = 0.0
    gust_time_s: float = 20.0
    vertical_share: float = 0.2


class WaterCurrent:
    """Mean + Ornstein–Uhlenbeck gusts; advanced once per control step (the gusts are slow)."""

    def __init__(self, params: CurrentParams = CurrentParams()):
        self.params = params
        self.gust = np.zeros(3)
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        p = self.params
        self.gust = self._scale() * p.gust_std * rng.standard_normal(3) if p.gust_std > 0 else np.zeros(3)

    def _scale(self) -> np.ndarray:
        return np.array([1.0, 1.0, self.params.vertical_share])

    def step(self, dt: float) -> None:
        p = self.params
        if p.gust_std <= 0:
            return
        a = np.exp(-dt / p.gust_time_s)
        self.gust = a * self.gust + np.sqrt(
            1 - a * a
        ) * p.gust_std * self._scale() * self._rng.standard_normal(3)

    def velocity(self) -> np.ndarray:
        return np.asarray(self.params.mean, dtype=float) + self.gust


class Hydrodynamics:
    """Per-step hydrodynamic wrench on the vehicle body (see module docstring)."""

    def __init__(
        self, model: mujoco.MjModel, params: RobotParams, body: str = "rov", joint: str = "rov_free"
    ):
        self.model = model
        h = params.hull
        self.params = params
        self.bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        self.dof = int(model.jnt_dofadr[jid])
        self.qadr = int(model.jnt_qposadr[jid])
        self.robot_mass = float(model.body_subtreemass[self.bid])
        self.buoyancy_n = self.robot_mass * GRAVITY + h.net_buoyancy_n
        self.volume = self.buoyancy_n / (WATER_DENSITY * GRAVITY)
        self.cob = np.asarray(h.cob, dtype=float)
        self.height = float(h.size[2])
        self.ma = np.asarray(h.added_mass, dtype=float)
        self.dl = np.asarray(h.linear_damping, dtype=float)
        self.dq = np.asarray(h.quadratic_damping, dtype=float)
        self.munk = float(h.munk_moment_scale)
        self.base_armature = model.dof_armature[self.dof : self.dof + 6].copy()
        self.submerged = 1.0
        self.last_wrench_body = np.zeros(6)

    def trim(self, data: mujoco.MjData) -> np.ndarray:
        """Move the CoB horizontally over the whole robot's CoG (arm or stereo housing included), as the real
        vehicle is trimmed with foam/ballast so it rests level; the published vertical offset is kept.
        Call once with the robot in its home pose (after ``mj_forward``); returns the trimmed CoB."""
        R = data.xmat[self.bid].reshape(3, 3)
        com_body = R.T @ (data.subtree_com[self.bid] - data.xpos[self.bid])
        self.cob = np.array([com_body[0], com_body[1], self.params.hull.cob[2]])
        return self.cob

    def submerged_fraction(self, data: mujoco.MjData) -> float:
        R = data.xmat[self.bid].reshape(3, 3)
        z_cob = data.xpos[self.bid, 2] + R[2] @ self.cob
        bottom = z_cob - self.height / 2
        return float(min(max((SURFACE_Z - bottom) / self.height, 0.0), 1.0))

    def apply(self, data: mujoco.MjData, current_world: np.ndarray) -> None:
        """Write this step's wrench into ``data.xfrc_applied`` and the added mass into ``dof_armature``.

        Uses positions/velocities of the current state (before ``mj_step`` integrates it)."""
        R = data.xmat[self.bid].reshape(3, 3)
        f = self.submerged_fraction(data)
        self.submerged = f
        qv = data.qvel
        d = self.dof
        v_r = R.T @ (qv[d : d + 3] - current_world)
        w = qv[d + 3 : d + 6]
        nu = np.concatenate([v_r, w])
        tau = -(self.dl + self.dq * np.abs(nu)) * nu
        a = self.ma[:3] * v_r
        b = self.ma[3:] * w
        tau[:3] += np.cross(a, w)
        tau[3:] += self.munk * np.cross(a, v_r) + np.cross(b, w)
        tau *= f
        self.last_wrench_body = tau
        fb = np.array([0.0, 0.0, self.buoyancy_n * f])
        arm = R @ self.cob
        xf = data.xfrc_applied[self.bid]
        xf[:3] = R @ tau[:3] + fb
        xf[3:] = R @ tau[3:] + np.cross(arm, fb)
        arm_t = (R * R) @ self.ma[:3]
        self.model.dof_armature[d : d + 3] = self.base_armature[:3] + f * arm_t
        self.model.dof_armature[d + 3 : d + 6] = self.base_armature[3:] + f * self.ma[3:]
