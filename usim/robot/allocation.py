"""Thrust allocation for expert controllers: body wrench → eight normalised thruster commands.

``f = pinv(TAM) · τ`` distributes the wrench (least-norm thrusts); if any thruster would exceed its limit in
its own direction (forward and reverse maxima differ), all thrusts are scaled down together so the wrench
keeps its direction; finally the inverse T200 curve turns thrusts into commands.
"""

from __future__ import annotations

import numpy as np

from usim.robot.params import RobotParams
from usim.robot.thrusters import command_to_thrust, thrust_to_command


class ThrustAllocator:
    """Wrench (6,: X Y Z in N, K M N in N·m, body frame about the CoG) ↔ thruster commands (8,)."""

    def __init__(self, params: RobotParams | None = None):
        self.params = params or RobotParams()
        self.tam = self.params.thrusters.tam()
        self.pinv = np.linalg.pinv(self.tam)
        self.t200 = self.params.t200

    def thrusts(self, wrench: np.ndarray) -> np.ndarray:
        """Thrust per thruster (N), saturation-scaled."""
        w = np.asarray(wrench, dtype=float).reshape(6)
        if not np.all(np.isfinite(w)):
            raise ValueError(f"wrench must be finite, got {w}")
        f = self.pinv @ w
        limit = np.where(f >= 0.0, self.t200.max_forward_n, self.t200.max_reverse_n)
        ratio = float(np.max(np.abs(f) / limit))
        return f / ratio if ratio > 1.0 else f

    def commands(self, wrench: np.ndarray) -> np.ndarray:
        return thrust_to_command(self.thrusts(wrench), self.t200).astype(np.float32)

    def wrench(self, commands: np.ndarray) -> np.ndarray:
        """Static wrench the thrusters produce for commands u (after spin-up)."""
        return self.tam @ command_to_thrust(np.asarray(commands, dtype=float).reshape(8), self.t200)

    def max_wrench(self) -> np.ndarray:
        """Largest wrench magnitude per axis reachable alone (N, N·m): for controller output limits."""
        out = np.zeros(6)
        for k in range(6):
            e = np.zeros(6)
            e[k] = 1e4
            out[k] = abs(self.tam[k] @ self.thrusts(e))
        return out


_DEFAULT: ThrustAllocator | None = None


def wrench_to_commands(wrench: np.ndarray) -> np.ndarray:
    """Module-level shortcut with the default robot parameters (what ``usim.experts`` picks up)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = ThrustAllocator()
    return _DEFAULT.commands(wrench)


allocate = wrench_to_commands
