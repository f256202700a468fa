"""T200 thruster model: normalised command u ∈ [−1, 1] ↔ PWM, static thrust curve and its inverse.

The spin-up lag is not computed here: each thruster is a MuJoCo site actuator with first-order filter
dynamics (``dyntype=filterexact``, time constant ``T200Params.time_constant_s``), so the lag is integrated
exactly inside ``mj_step`` at no Python cost. This module maps commands to the filter's input (thrust, N).
"""

from __future__ import annotations

import numpy as np

from usim.robot.params import T200Params

_DEFAULT_T200 = T200Params()


def command_to_pwm(u: np.ndarray, p: T200Params = _DEFAULT_T200) -> np.ndarray:
    """PWM pulse width (µs) of normalised commands, as ArduSub maps them."""
    return p.pwm_neutral_us + p.pwm_range_us * np.clip(np.asarray(u, dtype=float), -1.0, 1.0)


def pwm_to_command(pwm: np.ndarray, p: T200Params = _DEFAULT_T200) -> np.ndarray:
    return np.clip((np.asarray(pwm, dtype=float) - p.pwm_neutral_us) / p.pwm_range_us, -1.0, 1.0)


def command_to_thrust(u: np.ndarray, p: T200Params = _DEFAULT_T200) -> np.ndarray:
    """Static thrust (N, signed) of commands u: deadband, asymmetric forward/reverse maxima, blend curve."""
    u = np.clip(np.asarray(u, dtype=float), -1.0, 1.0)
    db = p.deadband_u
    s = np.clip((np.abs(u) - db) / (1.0 - db), 0.0, 1.0)
    shape = p.linear_share * s + (1.0 - p.linear_share) * s * s
    fmax = np.where(u >= 0.0, p.max_forward_n, p.max_reverse_n)
    return np.sign(u) * fmax * shape


def thrust_to_command(f: np.ndarray, p: T200Params = _DEFAULT_T200) -> np.ndarray:
    """Inverse of ``command_to_thrust``: the smallest-magnitude command giving thrust f (clipped to range)."""
    f = np.asarray(f, dtype=float)
    fmax = np.where(f >= 0.0, p.max_forward_n, p.max_reverse_n)
    y = np.clip(np.abs(f) / fmax, 0.0, 1.0)
    a = p.linear_share
    if a >= 1.0:
        s = y
    else:  # solve (1 − a) s² + a s − y = 0 for s ≥ 0
        s = (-a + np.sqrt(a * a + 4.0 * (1.0 - a) * y)) / (2.0 * (1.0 - a))
    db = p.deadband_u
    u = np.sign(f) * (db + (1.0 - db) * s)
    return np.where(y <= 0.0, 0.0, u)
