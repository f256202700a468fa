"""Body wrench -> eight normalised thruster commands.

The simulator's own allocation (``usim.robot``) is the authority: it knows the thruster geometry and the
T200 curve it simulates. ``make_allocator`` uses it when present; the local fallback (REFERENCE §6 TAM,
pinv, common scale-down on saturation, an inverse quadratic T200 curve) keeps the experts usable and
testable on their own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

HEAVY_TAM = np.array(
    [
        [0.707, 0.707, -0.707, -0.707, 0, 0, 0, 0],
        [-0.707, 0.707, -0.707, 0.707, 0, 0, 0, 0],
        [0, 0, 0, 0, -1, 1, 1, -1],
        [0.06, -0.06, 0.06, -0.06, -0.218, -0.218, 0.218, 0.218],
        [0.06, 0.06, -0.06, -0.06, 0.12, -0.12, 0.12, -0.12],
        [-0.1888, 0.1888, 0.1888, -0.1888, 0, 0, 0, 0],
    ],
    dtype=float,
)
KGF = 9.80665
T200_MAX_FWD_N = 5.09 * KGF
T200_MAX_REV_N = 4.08 * KGF
T200_DEADBAND_U = 0.05

Allocator = Callable[[np.ndarray], np.ndarray]


def thrust_to_command(f: np.ndarray) -> np.ndarray:
    """Inverse of the quadratic T200 model: thrust (N) -> command u in [-1, 1]."""
    f = np.asarray(f, dtype=float)
    fmax = np.where(f >= 0, T200_MAX_FWD_N, T200_MAX_REV_N)
    mag = np.sqrt(np.clip(np.abs(f) / fmax, 0.0, 1.0))
    u = np.sign(f) * (T200_DEADBAND_U + (1 - T200_DEADBAND_U) * mag)
    return np.where(np.abs(f) < 1e-6, 0.0, u)


def fallback_allocate(wrench: np.ndarray, tam: np.ndarray = HEAVY_TAM) -> np.ndarray:
    """pinv(TAM)·τ, all thrusters scaled down together if one saturates, then the inverse T200 curve."""
    f = np.linalg.pinv(tam) @ np.asarray(wrench, dtype=float)
    limit = np.where(f >= 0, T200_MAX_FWD_N, T200_MAX_REV_N)
    ratio = float(np.max(np.abs(f) / limit))
    if ratio > 1.0:
        f = f / ratio
    return thrust_to_command(f).astype(np.float32)


def make_allocator(sim: object | None = None) -> Allocator:
    """The simulator's wrench -> commands function if ``usim.robot`` provides one, else the fallback."""
    try:
        from usim.robot import allocation as robot_allocation  # type: ignore[attr-defined]
    except ImportError:
        return fallback_allocate
    fn = getattr(robot_allocation, "wrench_to_commands", None) or getattr(robot_allocation, "allocate", None)
    if fn is None:
        return fallback_allocate
    return lambda w: np.asarray(fn(np.asarray(w, dtype=float)), dtype=np.float32)
