"""Stochastic exploration: perturbations that push the vehicle off the ideal path for a while.

Two kinds, drawn at random moments (DESIGN.md, "Labels under noise"):

* **command noise** — a temporally correlated (Ornstein-Uhlenbeck) offset added to the executed thruster
  (and, weakly, joint) commands for a second or two;
* **false target** — the expert steers toward the true goal shifted by a random offset for a few seconds,
  so the vehicle drifts off the path and then has to come back.

The injector only decides *when* and *what*; the expert evaluates its controller toward the true goal for
the label and toward the perturbed goal for the executed command. All randomness comes from one seeded
``numpy`` generator so an episode replays exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseConfig:
    rate_per_s: float = 0.12  # expected perturbation starts per second of eligible time
    min_gap_s: float = 2.5  # quiet time after a perturbation (lets the recovery show in the data)
    start_quiet_s: float = 2.0  # no perturbation in the first seconds of an episode
    p_false_target: float = 0.5  # share of perturbations that are false targets (rest: command noise)
    command_duration_s: tuple[float, float] = (0.8, 2.0)
    command_std: float = 0.35  # stationary std of the OU offset on thruster commands
    command_tau_s: float = 0.4  # OU correlation time
    joint_std: float = 0.05  # std of the joint-target offset (normalised units) during command noise
    target_duration_s: tuple[float, float] = (1.5, 3.5)
    target_offset_m: tuple[float, float] = (0.6, 1.8)  # horizontal magnitude of the false-target shift
    target_offset_z_m: float = 0.3  # vertical std of the false-target shift
    target_yaw_rad: float = 0.5  # std of the false heading offset (where the expert also holds a heading)


@dataclass
class Perturbation:
    kind: str  # "command" or "target"
    remaining_s: float
    offset: np.ndarray  # (3,) world offset for "target"; OU state (13,) for "command"
    yaw_offset: float = 0.0


class NoiseInjector:
    """Draws perturbations; ``step`` advances time and says what is active this control step."""

    def __init__(self, cfg: NoiseConfig, seed: int, enabled: bool = True, dt: float = 0.1):
        self.cfg = cfg
        self.enabled = enabled
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.active: Perturbation | None = None
        self._quiet_s = cfg.start_quiet_s
        self.count = 0

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.active = None
        self._quiet_s = self.cfg.start_quiet_s
        self.count = 0

    def step(self, eligible: bool, scale: float = 1.0) -> Perturbation | None:
        """Advance one control step. ``eligible`` False (a delicate phase) ends and suppresses perturbations;
        ``scale`` shrinks target offsets and noise in phases that need precision."""
        cfg = self.cfg
        if not self.enabled:
            return None
        if not eligible:
            if self.active is not None:
                self.active = None
                self._quiet_s = cfg.min_gap_s
            return None
        if self.active is not None:
            self.active.remaining_s -= self.dt
            if self.active.remaining_s <= 0:
                self.active = None
                self._quiet_s = cfg.min_gap_s
            elif self.active.kind == "command":
                a = np.exp(-self.dt / cfg.command_tau_s)
                sigma = np.full(13, cfg.command_std * scale)
                sigma[:5] = cfg.joint_std * scale
                self.active.offset = a * self.active.offset + np.sqrt(
                    1 - a * a
                ) * sigma * self.rng.standard_normal(13)
            return self.active
        if self._quiet_s > 0:
            self._quiet_s -= self.dt
            return None
        if self.rng.random() < 1.0 - np.exp(-cfg.rate_per_s * self.dt):
            self.active = self._draw(scale)
            self.count += 1
        return self.active

    def _draw(self, scale: float) -> Perturbation:
        cfg, rng = self.cfg, self.rng
        if rng.random() < cfg.p_false_target:
            mag = rng.uniform(*cfg.target_offset_m) * scale
            ang = rng.uniform(-np.pi, np.pi)
            off = np.array(
                [mag * np.cos(ang), mag * np.sin(ang), rng.normal(0, cfg.target_offset_z_m) * scale]
            )
            yaw = float(rng.normal(0, cfg.target_yaw_rad) * scale)
            return Perturbation("target", rng.uniform(*cfg.target_duration_s), off, yaw)
        sigma = np.full(13, cfg.command_std * scale)
        sigma[:5] = cfg.joint_std * scale
        return Perturbation("command", rng.uniform(*cfg.command_duration_s), sigma * rng.standard_normal(13))
