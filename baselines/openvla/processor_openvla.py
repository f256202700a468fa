"""OpenVLA's processor: the prompt, the action tokenizer, and the token layout of one training example.

Sequence: ``[image patches of every camera | instruction prompt (left-padded) | 13 action tokens]``;
positions count real tokens only, so a padded row in a batch is computed exactly as it is alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from baselines.common import UniformBins, left_align_padding


class ActionTokenizer:
    """Normalised actions in [-1, 1] <-> ids ``vocab_end - n_bins .. vocab_end - 1`` (bin ``b`` -> first id
    + ``b``). Decoding maps an id to its bin centre, so the round trip error is <= half a bin width."""

    def __init__(self, vocab_end: int, n_bins: int = 256):
        if vocab_end < n_bins:
            raise ValueError(f"vocabulary end {vocab_end} leaves no room for {n_bins} action ids")
        self.bins = UniformBins(n_bins, -1.0, 1.0)
        self.vocab_end = int(vocab_end)
        self.first_id = self.vocab_end - n_bins

    @property
    def n_bins(self) -> int:
        return self.bins.n

    def encode(self, actions: torch.Tensor) -> torch.Tensor:
        return self.bins.index(actions) + self.first_id

    def decode(self, ids: torch.Tensor) -> torch.Tensor:
        return self.bins.center(ids - self.first_id)


def build_prompts(tasks: Sequence[str], template: str) -> list[str]:
    return [template.format(task=t.strip().lower().rstrip(".")) for t in tasks]


def tokenize_prompts(tokenizer, prompts: Sequence[str], max_length: int) -> tuple[torch.Tensor, torch.Tensor]:
    ids, mask = tokenizer(list(prompts), max_length)
    return left_align_padding(ids, mask.bool())
