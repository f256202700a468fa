"""``UsimEnv``: the gymnasium environment over a ``Simulator`` and a registered task.

Observation (DESIGN.md "One observation format"): ``observation.images.<camera>`` uint8 H×W×3 for the
robot's two cameras, ``observation.state`` float32 (29,), ``task`` the episode's instruction. Ground truth
goes to ``info`` only. Action: ``Box(-1, 1, (13,))`` — 5 joint targets (linear over each joint's range;
ignored on the stereo robot) then 8 thruster commands (PWM = 1500 + 400·u; with ``control_mode="damped"`` a
pilot's commands, to which the flight controller adds velocity damping: ``usim.robot.control_modes``).
Out-of-range values are clipped;
a wrong shape or a non-finite value raises ``ValueError``.
"""

from __future__ import annotations

import string
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from usim.physics.hydro import CurrentParams
from usim.robot.control_modes import CONTROL_MODES, DampedControl
from usim.robot.frames import quat_to_mat
from usim.sensors.layout import ACTION_DIM, ACTION_FIELDS, STATE_DIM
from usim.sim import SimConfig, Simulator, relative_pose
from usim.tasks.base import Task, TaskStatus, get_task

_CHARSET = string.printable
RESET_OPTIONS = ("instruction",)  # reset(options=...) keys: the instruction to use instead of a drawn one


def _size(image_size) -> tuple[int, int]:
    if isinstance(image_size, int):
        return (image_size, image_size)
    h, w = image_size
    return (int(h), int(w))


class UsimEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task_id: str | Task,
        image_size: int | tuple[int, int] = 128,
        cameras: bool = True,
        render_mode: str | None = "rgb_array",
        render_size: tuple[int, int] = (360, 480),
        max_duration_s: float | None = None,
        physics_hz: float = 200.0,
        hydro_every: int = 1,
        underwater_optics: bool = True,
        build_seed: int = 0,
        current: CurrentParams | None = None,
        control_mode: str = "manual",
    ):
        if control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown control_mode {control_mode!r}; valid: {', '.join(CONTROL_MODES)}")
        task = task_id if isinstance(task_id, Task) else get_task(task_id)()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.task_id = task.id or type(task).__name__
        self.render_mode = render_mode
        self.render_size = render_size
        self.use_cameras = cameras
        self.control_mode = control_mode
        self._damped = DampedControl() if control_mode == "damped" else None
        self._last_state: np.ndarray | None = None
        self.max_duration_s = float(max_duration_s or task.max_duration_s)
        cfg = SimConfig(
            physics_hz=physics_hz,
            image_size=_size(image_size),
            hydro_every=hydro_every,
            underwater_optics=underwater_optics,
            build_seed=build_seed,
            current=current,
        )
        self.sim = Simulator(task.scene, task=task, robot=task.robot, config=cfg)
        self.control_dt = self.sim.control_dt
        h, w = cfg.image_size
        obs = {f"observation.images.{c}": spaces.Box(0, 255, (h, w, 3), np.uint8) for c in self.sim.cameras}
        if not cameras:
            obs = {}
        obs["observation.state"] = spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
        obs["task"] = spaces.Text(max_length=512, min_length=1, charset=_CHARSET)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._seed: int | None = None
        self._path_length = 0.0
        self._shortest = 0.0
        self._last_pos = np.zeros(3)
        self._status = TaskStatus()
        self._instruction = task.instructions[0]

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
        ):
            raise ValueError(f"reset seed must be a non-negative int or None, got {seed!r}")
        if options is not None:
            if not isinstance(options, dict):
                raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:
                raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
            if "instruction" in options and not (
                isinstance(options["instruction"], str) and options["instruction"].strip()
            ):
                raise ValueError(
                    f"reset option instruction must be a non-empty str, got {options['instruction']!r}"
                )
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**32))
        self._seed = int(seed)
        ss = np.random.SeedSequence(self._seed)
        sim_ss, instr_ss = ss.spawn(2)
        self.sim.reset(sim_ss)
        self._instruction = self.task.draw_instruction(np.random.default_rng(instr_ss))
        if options and "instruction" in options:
            self._instruction = self.task.format_instruction(str(options["instruction"]))
        self._path_length = 0.0
        self._last_pos = self.sim.robot_pose()[0]
        self._shortest = float(self.task.shortest_path_length(self.sim))
        self._status = self.task.evaluate(self.sim)
        return self._observation(), self._info()

    def step(self, action):
        a = Simulator.validate_action(action)
        if self._damped is not None:  # the flight controller reads the state the policy was given
            a = a.copy()
            a[ACTION_FIELDS["pwm"]] = self._damped.apply(a[ACTION_FIELDS["pwm"]], self._last_state)
        self.sim.step(a)
        pos = self.sim.robot_pose()[0]
        self._path_length += float(np.linalg.norm(pos - self._last_pos))
        self._last_pos = pos
        if self.sim.failure is not None:
            status = TaskStatus(failure=self.sim.failure)
        else:
            status = self.task.evaluate(self.sim)
        self._status = status
        terminated = bool(status.success or status.failure is not None)
        truncated = bool(not terminated and self.sim.time >= self.max_duration_s - 1e-9)
        if truncated:
            self._status = TaskStatus(status.success, status.stage_success, None)
        reward = float(self.task.reward(self.sim, status))
        info = self._info()
        if truncated:
            info["timeout"] = True
        return self._observation(), reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        return self.sim.render("chase", size=self.render_size)

    def close(self):
        self.sim.close()

    # ------------------------------------------------------------------ helpers
    def target_pose(self) -> np.ndarray:
        """CAP label: the task target in the robot frame, [x, y, z, roll, pitch, yaw] float32 (6,)."""
        t_g, R_g = self.task.target_world(self.sim)
        t_r, R_r = self.sim.robot_pose()
        return relative_pose(R_r, t_r, R_g, t_g)

    def _observation(self) -> dict[str, Any]:
        obs: dict[str, Any] = {}
        if self.use_cameras:
            for name, img in self.sim.render_cameras().items():
                obs[f"observation.images.{name}"] = img
        obs["observation.state"] = self._last_state = self.sim.state_vector()
        obs["task"] = self._instruction
        return obs

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        pos, R = sim.robot_pose()
        v, w = sim.robot_velocity()
        st = self._status
        return {
            "time_s": sim.time,
            "robot_pos": pos,
            "robot_quat": sim.robot_quat(),
            "robot_vel": np.concatenate([v, w]),
            "target_pose": self.target_pose(),
            "success": bool(st.success),
            "stage_success": bool(st.stage_success),
            "failure": st.failure,
            "distance_to_target": float(self.task.distance_to_target(sim)),
            "path_length": self._path_length,
            "shortest_path_length": self._shortest,
            "task_id": self.task_id,
            "category": self.task.category,
            "scene": self.task.scene,
            "seed": self._seed,
            "instruction": self._instruction,
            "dvl_valid": bool(sim.sensors.readings.get("dvl_valid", False)),
            "imu_quat": np.asarray(sim.sensors.readings["imu_quat"], dtype=np.float64),
        }


def make(task_id: str, **options) -> UsimEnv:
    """``usim.make("PickBlue-Factory", image_size=128)``; options are ``UsimEnv``'s keyword arguments."""
    return UsimEnv(task_id, **options)


def register_gym_envs() -> list[str]:
    """Register ``usim/<TaskId>-v0`` for every task in the registry (idempotent); returns the ids."""
    from usim.tasks.base import list_tasks

    ids = []
    for tid in list_tasks():
        gid = f"usim/{tid}-v0"
        if gid not in gym.registry:
            gym.register(
                id=gid, entry_point="usim.env:UsimEnv", kwargs={"task_id": tid}, disable_env_checker=False
            )
        ids.append(gid)
    return ids


__all__ = ["UsimEnv", "make", "quat_to_mat", "register_gym_envs"]
