"""GR00T N1.5's data recipe as functions (what its ``GR00TTransform`` does to a frame), used by the tests
and the docs to state the layout; the policy applies the same steps through U0's shared encoder.

state (29) --min-max--> [-1, 1] --zero-pad--> 64 (+ mask); action (13) --min-max--> [-1, 1] --pad--> 32.
"""

from __future__ import annotations

import torch

from u0.sensors.normalizer import Normalizer
from u0.sensors.state_transform import pad_to

STATE_KEY, ACTION_KEY = "observation.state", "action"


def groot_state(normalizer: Normalizer, state: torch.Tensor, max_state_dim: int = 64):
    """Raw state -> (padded normalised state (..., 64), validity mask)."""
    return pad_to(normalizer.normalize(STATE_KEY, state.float()), max_state_dim)


def groot_action(normalizer: Normalizer, action: torch.Tensor, max_action_dim: int = 32):
    """Action chunk -> (padded normalised chunk (..., 32), validity mask)."""
    return pad_to(normalizer.normalize(ACTION_KEY, action.float()), max_action_dim)
