"""Expert base class: the DART labelling loop shared by every task's expert.

Each control step the expert

1. updates its plan (phase machine, waypoint index, integrators) from the *true* state, once;
2. draws / advances a perturbation (``NoiseInjector``);
3. computes ``label`` = its command toward the true goal, and ``executed`` = the command toward the
   perturbed goal (false target) or the label plus command noise.

``label == executed`` exactly whenever no perturbation is active, because the command functions are pure
given the plan state (step 1 is the only place state changes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usim.experts.allocation import make_allocator
from usim.experts.control import (
    VehicleModel,
    VelocityGains,
    roll_pitch_of,
    saturate_norm,
    velocity_wrench,
    wrap_angle,
    yaw_of,
)
from usim.experts.noise import NoiseConfig, NoiseInjector, Perturbation

ACTION_DIM = 13
N_JOINTS = 5


@dataclass(frozen=True)
class GoalShift:
    """A false-target perturbation as the command function sees it (world offset + heading offset)."""

    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0


NO_SHIFT = GoalShift()


class Expert:
    """Base of every expert. Subclasses implement ``plan`` and ``command``; see the module docstring."""

    noise_config: NoiseConfig = NoiseConfig()
    velocity_gains: VelocityGains = VelocityGains()
    integral_gain: float = 20.0  # N per (m/s · s) of world velocity error
    bias_limit_n: float = 25.0
    integrate_below_speed: float = 0.3  # m/s: the integral only runs while the set-point is this slow
    att_integral_gain: float = 8.0  # N·m per (rad · s) of roll/pitch
    att_bias_limit: float = 8.0  # N·m: the arm's moment with a held object stays below this

    def __init__(self, env, noise: bool = True, seed: int = 0, noise_config: NoiseConfig | None = None):
        self.env = env
        self.noise_enabled = noise
        self.seed = int(seed)
        cfg = noise_config or self.noise_config
        self.injector = NoiseInjector(cfg, seed=self.seed, enabled=noise, dt=self.dt)
        self.perturbation: Perturbation | None = None
        self.steps = 0
        self.vehicle = VehicleModel()
        self._allocate = None
        self._state = None
        self._labelling = False
        self._pending = None
        self._bias = np.zeros(3)
        self._att_bias = np.zeros(2)

    # -- ground truth access -------------------------------------------------------------------------------
    @property
    def unwrapped(self):
        return getattr(self.env, "unwrapped", self.env)

    @property
    def sim(self):
        return self.unwrapped.sim

    @property
    def task(self):
        return self.unwrapped.task

    @property
    def dt(self) -> float:
        return float(getattr(self.unwrapped, "control_dt", 0.1))

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3), body linear velocity (3,), body angular velocity (3,))."""
        pos, R = self.sim.robot_pose()
        v, w = self.sim.robot_velocity()
        return np.asarray(pos, float), np.asarray(R, float), np.asarray(v, float), np.asarray(w, float)

    # -- the loop ----------------------------------------------------------------------------------------
    def reset(self, obs: dict, info: dict) -> None:
        self.injector.reset(self.seed)
        self.perturbation = None
        self.steps = 0
        self._bias = np.zeros(3)
        self._att_bias = np.zeros(2)
        self._pending = None
        self._state = self.state()
        self.vehicle = vehicle_model_from_sim(self.sim)
        self._allocate = make_allocator(self.sim)
        self.on_reset(obs, info)

    def act(self, obs: dict, info: dict) -> tuple[np.ndarray, np.ndarray]:
        self._state = self.state()
        self.plan(obs, info)
        self.perturbation = self.injector.step(self.perturbable(), self.perturbation_scale())
        self._labelling = True
        try:
            label = self._finish(self.command(NO_SHIFT))
        finally:
            self._labelling = False
        self._integrate()
        p = self.perturbation
        if p is None:
            executed = label.copy()
        elif p.kind == "target":
            executed = self._finish(self.command(GoalShift(p.offset.copy(), p.yaw_offset)))
        else:
            executed = self._finish(label + p.offset.astype(np.float32))
        self.steps += 1
        return label, executed

    @property
    def perturbation_active(self) -> bool:
        return self.perturbation is not None

    # -- to implement ------------------------------------------------------------------------------------
    def on_reset(self, obs: dict, info: dict) -> None:
        """Task-specific initialisation (read the task's waypoints/targets)."""

    def plan(self, obs: dict, info: dict) -> None:
        """Advance the plan from the true state (the only place where expert state may change)."""

    def command(self, shift: GoalShift) -> np.ndarray:
        """The 13-d command toward the goal displaced by ``shift``; must not change state."""
        raise NotImplementedError

    def perturbable(self) -> bool:
        """Whether perturbations may happen now (False in delicate phases such as closing the jaws)."""
        return True

    def perturbation_scale(self) -> float:
        return 1.0

    # -- helpers -----------------------------------------------------------------------------------------
    def thrusters(self, v_des: np.ndarray, yaw_rate: float) -> np.ndarray:
        """The 8 thruster commands that track body velocity ``v_des`` and yaw rate ``yaw_rate``.

        A world-frame integral of the velocity error (updated from the label's set-point only) adds the
        force that currents and residual buoyancy need, so station keeping holds at zero error.
        """
        _, R, v, w = self._state
        v_des = np.asarray(v_des, float)
        if self._labelling:
            self._pending = (R @ v_des, R @ v)
        tau = velocity_wrench(self.vehicle, self.velocity_gains, R, v, w, v_des, yaw_rate)
        tau[:3] += R.T @ self._bias
        tau[3:5] += self._att_bias
        return np.asarray(self._allocate(tau), dtype=np.float32)

    def goto_setpoints(
        self,
        goal: np.ndarray,
        goal_yaw: float | None = None,
        shift: GoalShift = NO_SHIFT,
        cruise: float = 0.8,
        face_goal_beyond: float = 1.5,
        k_pos: float = 0.6,
        vz_max: float = 0.4,
        yaw_rate_max: float = 0.6,
        v_ff: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """Body velocity + yaw-rate set-points toward ``goal`` (world), displaced by ``shift``.

        Far from the goal the vehicle faces where it goes (what the forward camera sees leads it there) and
        only moves forward once roughly facing it; within ``face_goal_beyond`` it holds ``goal_yaw`` (or its
        heading) and station-keeps on all axes. ``v_ff`` (world m/s) is added for moving goals.
        """
        pos, R, _, _ = self._state
        g = np.asarray(goal, float) + shift.offset
        d = g - pos
        dh = float(np.linalg.norm(d[:2]))
        yaw = yaw_of(R)
        v_w = np.zeros(3)
        v_w[:2] = saturate_norm(k_pos * d[:2], cruise)
        v_w[2] = float(np.clip(k_pos * 1.5 * d[2], -vz_max, vz_max))
        if dh > face_goal_beyond:
            want = float(np.arctan2(d[1], d[0]))
            err = float(wrap_angle(want - yaw))
            v_w[:2] *= max(0.0, np.cos(err)) ** 2  # turn first, then go
        else:
            want = yaw if goal_yaw is None else goal_yaw
        if goal_yaw is not None or dh > face_goal_beyond:
            want = want + shift.yaw
        if v_ff is not None:  # a moving goal: feed its velocity forward
            v_w = v_w + np.asarray(v_ff, float)
        r = float(np.clip(1.2 * wrap_angle(want - yaw), -yaw_rate_max, yaw_rate_max))
        return R.T @ v_w, r

    def _integrate(self) -> None:
        if self._pending is None:
            return
        v_des_w, v_w = self._pending
        self._pending = None
        roll, pitch = roll_pitch_of(self._state[1])
        self._att_bias = np.clip(
            self._att_bias - self.att_integral_gain * np.array([roll, pitch]) * self.dt,
            -self.att_bias_limit,
            self.att_bias_limit,
        )
        if np.linalg.norm(v_des_w) < self.integrate_below_speed:
            # Station keeping and slow motion only: integrating transients (accelerating to cruise) winds up.
            self._bias = np.clip(
                self._bias + self.integral_gain * (v_des_w - v_w) * self.dt,
                -self.bias_limit_n,
                self.bias_limit_n,
            )

    @staticmethod
    def _finish(a: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0).reshape(ACTION_DIM)


def vehicle_model_from_sim(sim) -> VehicleModel:
    """The vehicle numbers the controllers feed forward, from the simulator's ``RobotParams`` when present."""
    try:
        from usim.robot.params import HullParams
    except ImportError:
        return VehicleModel()
    params = getattr(sim, "params", None) or getattr(sim, "robot_params", None)
    hull = getattr(params, "hull", None) or HullParams()
    return VehicleModel(
        mass=float(hull.mass),
        inertia=tuple(hull.inertia),
        added_mass=tuple(hull.added_mass),
        linear_damping=tuple(hull.linear_damping),
        quadratic_damping=tuple(hull.quadratic_damping),
        net_buoyancy_n=float(hull.net_buoyancy_n),
        cob_minus_cog=tuple(hull.cob),
    )
