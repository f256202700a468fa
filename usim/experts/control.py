"""Control building blocks shared by every expert: PID, LOS guidance, a body-frame velocity controller.

The experts read ground truth (pose, body velocity) from the simulator, so the controllers are written
against that: errors are computed in the body frame (x forward, y left, z up) and the output is a body
wrench ``[X, Y, Z, K, M, N]`` that the thrust allocation turns into the eight thruster commands.

Controllers that the DART labelling evaluates twice per step (once toward the true goal for the label,
once toward a perturbed goal for the executed command) must not change state on the second call; hence
``PID.__call__`` takes ``update`` and the velocity controller is stateless.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def yaw_of(R: np.ndarray) -> float:
    """Heading (rotation about world z) of a body rotation matrix."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def roll_pitch_of(R: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (ZYX intrinsic) of a body rotation matrix."""
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(R[2, 1], R[2, 2]))
    return roll, pitch


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def saturate_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Scale ``v`` down so its norm is at most ``limit`` (direction kept)."""
    n = float(np.linalg.norm(v))
    return v if n <= limit or n == 0.0 else v * (limit / n)


@dataclass
class PID:
    """Scalar PID with output limits and conditional-integration anti-windup.

    The integrator only accumulates while the output is not saturated in the direction of the error,
    and is clamped to ``i_limit``, so a long saturated transient (a 10 m depth change) cannot wind it up.
    The derivative acts on the measurement rate when one is given (no derivative kick on set-point jumps).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    out_limit: float = np.inf
    i_limit: float = np.inf
    integral: float = 0.0
    _prev_error: float | None = field(default=None, repr=False)

    def reset(self) -> None:
        self.integral = 0.0
        self._prev_error = None

    def __call__(self, error: float, dt: float, rate: float | None = None, update: bool = True) -> float:
        if rate is None:
            rate = 0.0 if self._prev_error is None else -(error - self._prev_error) / dt
        unsat = self.kp * error + self.ki * self.integral - self.kd * rate
        out = float(np.clip(unsat, -self.out_limit, self.out_limit))
        if update:
            saturated_same_sign = out != unsat and np.sign(unsat) == np.sign(error)
            if not saturated_same_sign:
                self.integral = float(np.clip(self.integral + error * dt, -self.i_limit, self.i_limit))
            self._prev_error = error
        return out


@dataclass(frozen=True)
class LOSGuidance:
    """Line-of-sight guidance along a polyline: aim at a look-ahead point on the current segment.

    ``step`` returns the look-ahead point the vehicle steers at; the waypoint index advances when the
    vehicle is inside ``acceptance_radius`` of the segment's end or has passed it along the track.
    """

    lookahead: float = 2.0
    acceptance_radius: float = 0.8

    def step(
        self, pos: np.ndarray, waypoints: np.ndarray, index: int, advance: bool = True
    ) -> tuple[int, np.ndarray, float]:
        """Return (new index, look-ahead point (3,), cross-track error) for the path ``waypoints`` (N, 3).

        ``advance=False`` keeps ``index`` (when someone else — the task — decides that a waypoint counts)."""
        n = len(waypoints)
        index = min(max(index, 0), n - 1)
        while advance and index < n - 1:
            a, b = (waypoints[index - 1] if index > 0 else pos), waypoints[index]
            seg = b - a
            seg_len = float(np.linalg.norm(seg[:2]))
            along = float(np.dot(pos[:2] - a[:2], seg[:2]) / seg_len) if seg_len > 1e-6 else seg_len
            if np.linalg.norm((b - pos)[:2]) < self.acceptance_radius or along >= seg_len:
                index += 1
            else:
                break
        b = waypoints[index]
        a = waypoints[index - 1] if index > 0 else None
        if a is None or np.linalg.norm((b - a)[:2]) < 1e-6:
            return index, b.copy(), 0.0
        seg = b - a
        seg_len = float(np.linalg.norm(seg[:2]))
        t_hat = seg / max(float(np.linalg.norm(seg)), 1e-9)
        along = float(np.dot(pos - a, t_hat))
        closest = a + t_hat * along
        cross = float(np.linalg.norm((pos - closest)[:2]))
        ahead = min(along + self.lookahead, float(np.linalg.norm(seg)))
        if np.linalg.norm((b - pos)[:2]) < self.lookahead or ahead >= seg_len:
            return index, b.copy(), cross
        return index, a + t_hat * ahead, cross


@dataclass(frozen=True)
class VehicleModel:
    """The few rigid-body and hydrodynamic numbers the velocity controller needs for feed-forward.

    Defaults are the BlueROV2 Heavy set of REFERENCE §6; ``base.vehicle_model_from_sim`` reads the
    simulator's own.
    """

    mass: float = 13.5
    inertia: tuple[float, float, float] = (0.26, 0.23, 0.37)
    added_mass: tuple[float, ...] = (6.36, 7.12, 18.68, 0.189, 0.135, 0.222)
    linear_damping: tuple[float, ...] = (13.7, 0.0, 33.0, 0.0, 0.8, 0.0)
    quadratic_damping: tuple[float, ...] = (141.0, 217.0, 190.0, 1.19, 0.47, 1.5)
    net_buoyancy_n: float = 0.0  # buoyancy minus weight (N), positive = floats up
    cob_minus_cog: tuple[float, float, float] = (0.0, 0.0, 0.01)

    @property
    def inertia6(self) -> np.ndarray:
        rigid = np.array([self.mass] * 3 + list(self.inertia))
        return rigid + np.asarray(self.added_mass)


@dataclass(frozen=True)
class VelocityGains:
    """Gains of the body-frame velocity loop (1/s) and the roll/pitch levelling PD (N·m/rad, N·m·s/rad).

    Levelling needs real stiffness: the arm hangs forward of the CoG, and the restoring moment of a CoB only
    1 cm above the CoG is weak, so a rate-only loop would let the vehicle sit pitched by tens of degrees.
    """

    k_lin: tuple[float, float, float] = (2.0, 2.0, 2.0)
    k_yaw: float = 3.0
    k_att_p: float = 10.0
    k_att_d: float = 2.5


def velocity_wrench(
    model: VehicleModel,
    gains: VelocityGains,
    R: np.ndarray,
    v_body: np.ndarray,
    w_body: np.ndarray,
    v_des: np.ndarray,
    yaw_rate_des: float,
    level: bool = True,
) -> np.ndarray:
    """Body wrench that drives the body velocity to ``v_des`` and the yaw rate to ``yaw_rate_des``.

    Translation and yaw: wrench = M·K·(ν_des − ν) + D(ν_des)·ν_des — damping feed-forward makes the cruise
    speed right without waiting for an integrator; net buoyancy is cancelled. Roll and pitch: PD to level.
    """
    M = model.inertia6
    tau = np.zeros(6)
    damping = np.asarray(model.linear_damping) + np.asarray(model.quadratic_damping) * np.abs(
        np.concatenate([v_des, [0.0, 0.0, yaw_rate_des]])
    )
    tau[:3] = M[:3] * np.asarray(gains.k_lin) * (v_des - v_body) + damping[:3] * v_des
    tau[5] = M[5] * gains.k_yaw * (yaw_rate_des - w_body[2]) + damping[5] * yaw_rate_des
    if level:
        roll, pitch = roll_pitch_of(R)
        tau[3] = -gains.k_att_p * roll - gains.k_att_d * w_body[0]
        tau[4] = -gains.k_att_p * pitch - gains.k_att_d * w_body[1]
    f_world = np.array([0.0, 0.0, model.net_buoyancy_n])
    tau[:3] -= R.T @ f_world
    return tau
