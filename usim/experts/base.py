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
from usim.experts.control import PoseGains, VehicleModel, VelocityGains, velocity_wrench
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
    pose_gains: PoseGains = PoseGains()
    velocity_gains: VelocityGains = VelocityGains()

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
        self.vehicle = vehicle_model_from_sim(self.sim)
        self._allocate = make_allocator(self.sim)
        self.on_reset(obs, info)

    def act(self, obs: dict, info: dict) -> tuple[np.ndarray, np.ndarray]:
        self.plan(obs, info)
        self.perturbation = self.injector.step(self.perturbable(), self.perturbation_scale())
        label = self._finish(self.command(NO_SHIFT))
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
    def thrusters(self, v_des: np.ndarray, yaw_rate: float, R=None, v=None, w=None) -> np.ndarray:
        """The 8 thruster commands that track body velocity ``v_des`` and yaw rate ``yaw_rate``."""
        if R is None:
            _, R, v, w = self.state()
        tau = velocity_wrench(self.vehicle, self.velocity_gains, R, v, w, np.asarray(v_des, float), yaw_rate)
        return np.asarray(self._allocate(tau), dtype=np.float32)

    @staticmethod
    def _finish(a: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0).reshape(ACTION_DIM)


def vehicle_model_from_sim(sim) -> VehicleModel:
    """The vehicle numbers the controllers feed forward, from ``usim.robot.params`` when it has them."""
    try:
        from usim.robot import params  # type: ignore[attr-defined]
    except ImportError:
        return VehicleModel()
    base = VehicleModel()
    vals = {}
    for name, attr in [
        ("mass", "MASS"),
        ("inertia", "INERTIA"),
        ("added_mass", "ADDED_MASS"),
        ("linear_damping", "LINEAR_DAMPING"),
        ("quadratic_damping", "QUADRATIC_DAMPING"),
    ]:
        if hasattr(params, attr):
            vals[name] = (
                tuple(np.ravel(getattr(params, attr)).tolist())
                if name != "mass"
                else float(getattr(params, attr))
            )
    if not vals:
        return base
    return VehicleModel(**{**base.__dict__, **vals})
