"""Body wrench -> eight normalised thruster commands, for the experts.

The simulator's own allocation (``usim.robot.allocation``) is the one authority: it knows the thruster
geometry and the T200 curve it simulates, so an expert's wrench is exactly what the vehicle produces.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from usim.robot.allocation import wrench_to_commands

Allocator = Callable[[np.ndarray], np.ndarray]


def make_allocator(sim: object | None = None) -> Allocator:
    """wrench (6,) -> commands (8,) float32 in [-1, 1], through the simulator's ``ThrustAllocator``."""
    return lambda w: np.asarray(wrench_to_commands(np.asarray(w, dtype=float)), dtype=np.float32)
