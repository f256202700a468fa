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
        self._cache_lists()

    def _cache_lists(self) -> None:
        self.cob_list = [float(x) for x in self.cob]
        self.dl_list, self.dq_list = self.dl.tolist(), self.dq.tolist()
        self.ma_list = self.ma.tolist()
        self.base_armature_list = self.base_armature.tolist()

    def trim(self, data: mujoco.MjData) -> np.ndarray:
        """Move the CoB horizontally over the whole robot's CoG (arm or stereo housing included), as the real
        vehicle is trimmed with foam/ballast so it rests level; the published vertical offset is kept.
        Call once with the robot in its home pose (after ``mj_forward``); returns the trimmed CoB."""
        R = data.xmat[self.bid].reshape(3, 3)
        com_body = R.T @ (data.subtree_com[self.bid] - data.xpos[self.bid])
        self.cob = np.array([com_body[0], com_body[1], self.params.hull.cob[2]])
        self._cache_lists()
        return self.cob

    def submerged_fraction(self, data: mujoco.MjData) -> float:
        R = data.xmat[self.bid]
        c = self.cob
        z_cob = data.xpos[self.bid, 2] + R[6] * c[0] + R[7] * c[1] + R[8] * c[2]
        bottom = z_cob - self.height / 2
        return float(min(max((SURFACE_Z - bottom) / self.height, 0.0), 1.0))

    def apply(self, data: mujoco.MjData, current_world) -> None:
        """Write this step's wrench into ``data.xfrc_applied`` and the added mass into ``dof_armature``.

        Uses positions/velocities of the current state (before ``mj_step`` integrates it). Written with
        Python scalars: on 3-vectors that is ~10x faster than numpy calls (this runs at >= 200 Hz)."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = data.xmat[self.bid].tolist()
        cx, cy, cz = self.cob_list
        h = self.height
        z_cob = float(data.xpos[self.bid, 2]) + r20 * cx + r21 * cy + r22 * cz
        f = min(max((SURFACE_Z - (z_cob - 0.5 * h)) / h, 0.0), 1.0)
        self.submerged = f
        d = self.dof
        vx, vy, vz, p, q, r = data.qvel[d : d + 6].tolist()
        ux, uy, uz = current_world
        vx, vy, vz = vx - ux, vy - uy, vz - uz
        # relative velocity in the body frame: Rᵀ v
        u = r00 * vx + r10 * vy + r20 * vz
        v = r01 * vx + r11 * vy + r21 * vz
        w = r02 * vx + r12 * vy + r22 * vz
        (l0, l1, l2, l3, l4, l5), (q0, q1, q2, q3, q4, q5) = self.dl_list, self.dq_list
        X = -(l0 + q0 * abs(u)) * u
        Y = -(l1 + q1 * abs(v)) * v
        Z = -(l2 + q2 * abs(w)) * w
        K = -(l3 + q3 * abs(p)) * p
        M = -(l4 + q4 * abs(q)) * q
        N = -(l5 + q5 * abs(r)) * r
        m0, m1, m2, m3, m4, m5 = self.ma_list
        ax, ay, az = m0 * u, m1 * v, m2 * w  # added-mass momentum, translational
        bx, by, bz = m3 * p, m4 * q, m5 * r  # rotational
        # −C_A(ν)ν = [a × ω ; k·(a × v) + b × ω]
        X += ay * r - az * q
        Y += az * p - ax * r
        Z += ax * q - ay * p
        k = self.munk
        K += k * (ay * w - az * v) + by * r - bz * q
        M += k * (az * u - ax * w) + bz * p - bx * r
        N += k * (ax * v - ay * u) + bx * q - by * p
        X, Y, Z, K, M, N = X * f, Y * f, Z * f, K * f, M * f, N * f
        self.last_wrench_body[:] = (X, Y, Z, K, M, N)
        B = self.buoyancy_n * f
        # world-frame wrench: R·τ, plus buoyancy (0, 0, B) at R·cob  →  torque (R·cob) × (0, 0, B)
        ox = r00 * cx + r01 * cy + r02 * cz
        oy = r10 * cx + r11 * cy + r12 * cz
        data.xfrc_applied[self.bid] = (
            r00 * X + r01 * Y + r02 * Z,
            r10 * X + r11 * Y + r12 * Z,
            r20 * X + r21 * Y + r22 * Z + B,
            r00 * K + r01 * M + r02 * N + oy * B,
            r10 * K + r11 * M + r12 * N - ox * B,
            r20 * K + r21 * M + r22 * N,
        )
        ba = self.base_armature_list
        self.model.dof_armature[d : d + 6] = (
            ba[0] + f * (r00 * r00 * m0 + r01 * r01 * m1 + r02 * r02 * m2),
            ba[1] + f * (r10 * r10 * m0 + r11 * r11 * m1 + r12 * r12 * m2),
            ba[2] + f * (r20 * r20 * m0 + r21 * r21 * m1 + r22 * r22 * m2),
            ba[3] + f * m3,
            ba[4] + f * m4,
            ba[5] + f * m5,
        )
