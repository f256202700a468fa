"""Tokenizers that need no download: a deterministic byte tokenizer for tiny models, and a thin wrapper
around a tokenizer stored in a local checkpoint folder (paper scale)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch


class ByteTokenizer:
    """UTF-8 bytes shifted past three specials (pad 0, bos 1, eos 2): vocab 259, no files, fully stable.

    A learned vocabulary buys nothing for a random-init tiny LM, and a byte tokenizer can never meet an
    unknown word in a new instruction.
    """

    pad_id, bos_id, eos_id, offset = 0, 1, 2, 3
    vocab_size = 256 + 3

    def encode(self, text: str) -> list[int]:
        return [self.bos_id] + [b + self.offset for b in text.encode("utf-8")] + [self.eos_id]

    def __call__(self, texts: Sequence[str], max_length: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Right-padded ids (B, L) and a bool mask (B, L); L = longest text, capped at ``max_length``."""
        encoded = [self.encode(t)[:max_length] for t in texts]
        length = max(1, max(len(e) for e in encoded))
        ids = torch.full((len(texts), length), self.pad_id, dtype=torch.long)
        mask = torch.zeros((len(texts), length), dtype=torch.bool)
        for i, e in enumerate(encoded):
            ids[i, : len(e)] = torch.tensor(e, dtype=torch.long)
            mask[i, : len(e)] = True
        return ids, mask


class LocalHFTokenizer:
    """A Hugging Face tokenizer read from a local folder only (``local_files_only``: never the hub)."""

    def __init__(self, folder: str | os.PathLike):
        from transformers import AutoTokenizer

        if not os.path.isdir(folder):
            raise FileNotFoundError(f"tokenizer folder {folder!s} does not exist")
        self._tok = AutoTokenizer.from_pretrained(str(folder), local_files_only=True)
        self.pad_id = self._tok.pad_token_id if self._tok.pad_token_id is not None else 0
        self.vocab_size = len(self._tok)

    def __call__(self, texts: Sequence[str], max_length: int) -> tuple[torch.Tensor, torch.Tensor]:
        out = self._tok(
            list(texts), padding="longest", truncation=True, max_length=max_length, return_tensors="pt"
        )
        return out["input_ids"], out["attention_mask"].bool()


def make_tokenizer(spec: str | None):
    """``None``/``"byte"`` -> :class:`ByteTokenizer`; a folder path -> :class:`LocalHFTokenizer`."""
    if spec in (None, "", "byte"):
        return ByteTokenizer()
    return LocalHFTokenizer(spec)
