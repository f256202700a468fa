"""pi0.5's processor: the normalised state written into the prompt as 256-bin integers."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from baselines.common import UniformBins


def discretize_state(state: torch.Tensor, n_bins: int = 256) -> torch.Tensor:
    """Normalised state in [-1, 1] (B, S) -> integer bins (B, S) in [0, n_bins) (openpi's np.digitize)."""
    return UniformBins(n_bins, -1.0, 1.0).index(state)


def clean_task(task: str) -> str:
    return task.strip().replace("_", " ").replace("\n", " ")


def build_prompts(tasks: Sequence[str], state_bins: torch.Tensor, template: str) -> list[str]:
    """``Task: <instruction>, State: 12 200 ...;\\nAction: `` for each row."""
    rows = state_bins.tolist()
    return [template.format(task=clean_task(t), state=" ".join(map(str, r))) for t, r in zip(tasks, rows)]
