"""ACT's temporal ensembling (Zhao et al. 2023, Algorithm 2) as a control loop over any chunk policy.

At every control step the policy predicts a chunk; every chunk inferred in the last H steps holds a
prediction for the current step, and the robot executes their weighted average with w_i = exp(-m * i),
i = 0 for the *oldest* prediction (normalised to sum to 1). ACT uses m = 0.01, which weighs older
predictions slightly more; m = 0 is a plain mean, m < 0 favours the newest. The weighting is lerobot's
``ACTTemporalEnsembler``'s and the original ACT's (``imitate_episodes.py``, ``temporal_agg``); this keeps
the raw predictions instead of an online running mean, so chunks of varying length need no special case
and each step's average is computed exactly.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class TemporalEnsembler:
    """Feed one chunk per control step; get the action to execute at that step."""

    def __init__(self, coeff: float = 0.01):
        if not math.isfinite(coeff):
            raise ValueError(f"ensemble coefficient must be a finite number, got {coeff!r}")
        self.coeff = float(coeff)
        self.reset()

    def reset(self) -> None:
        self._step = 0
        self._chunks: deque[tuple[int, np.ndarray]] = deque()  # (step it was inferred at, (H, A) chunk)

    def weights(self, n: int) -> np.ndarray:
        """Normalised weights of ``n`` predictions, oldest first."""
        w = np.exp(-self.coeff * np.arange(n, dtype=np.float64))
        return w / w.sum()

    def update(self, chunk: np.ndarray) -> np.ndarray:
        """Add the chunk inferred at this step (row k predicts step now + k); return this step's action."""
        chunk = np.asarray(chunk)
        if chunk.ndim != 2 or chunk.shape[0] < 1:
            raise ValueError(f"a chunk must be (H >= 1, action_dim), got shape {chunk.shape}")
        t = self._step
        self._chunks.append((t, chunk))
        while self._chunks and t - self._chunks[0][0] >= len(self._chunks[0][1]):
            self._chunks.popleft()  # the oldest chunk has no prediction left for this step or later
        preds = np.stack([c[t - s] for s, c in self._chunks if t - s < len(c)]).astype(np.float64)
        self._step += 1
        return (self.weights(len(preds)) @ preds).astype(chunk.dtype)
