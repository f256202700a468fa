"""Tokenizers that need no download: deterministic byte and word tokenizers for tiny models, and a thin
wrapper around a tokenizer stored in a local checkpoint folder (paper scale)."""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Sequence

import torch


class ByteTokenizer:
    """UTF-8 bytes shifted past three specials (pad 0, bos 1, eos 2): vocab 259, no files, fully stable.

    A learned vocabulary buys nothing for a random-init tiny LM, and a byte tokenizer can never meet an
    unknown word in a new instruction.
    """

    pad_id, bos_id, eos_id, offset = 0, 1, 2, 3
    vocab_size = 256 + 3

    def piece_ids(self, text: str) -> list[int]:
        """The text's ids without bos/eos (what a prompt template splices in)."""
        return [b + self.offset for b in text.encode("utf-8")]

    def encode(self, text: str) -> list[int]:
        return [self.bos_id] + self.piece_ids(text) + [self.eos_id]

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


class WordTokenizer(ByteTokenizer):
    """One id per word (``tokenizer: words``): ASCII letter runs, lower-cased, hashed into ``buckets`` ids
    past the byte ids; every other non-space character keeps its :class:`ByteTokenizer` id; spaces go.

    Why: a tiny policy's cost grows with its prompt. GR00T's prompt (chat template + two cameras + a USIM
    instruction) is ~190 byte ids and ~70 word ids, and the LM, the DiT's VL self-attention and
    cross-attention and the CAP head all run over it. Like the byte tokenizer it needs no files and meets
    no unknown word; a fixed hash (keyed blake2b, not Python's salted ``hash``) keeps ids stable across
    runs. Two words can share a bucket (they then share an embedding): the key is the first of
    ``u0-words-<n>`` under which the 146 words of USIM's instructions and held-out phrasings all get their
    own bucket, which tests/test_instruction_fit.py checks.
    """

    buckets = 4096
    vocab_size = ByteTokenizer.vocab_size + buckets
    key = b"u0-words-3"
    _pieces = re.compile(r"[A-Za-z]+|[^\sA-Za-z]")

    @classmethod
    def word_id(cls, word: str) -> int:
        digest = hashlib.blake2b(word.lower().encode("ascii"), digest_size=8, key=cls.key).digest()
        return ByteTokenizer.vocab_size + int.from_bytes(digest, "little") % cls.buckets

    def piece_ids(self, text: str) -> list[int]:
        ids: list[int] = []
        for piece in self._pieces.findall(text):
            if piece.isascii() and piece.isalpha():
                ids.append(self.word_id(piece))
            else:
                ids += [b + self.offset for b in piece.encode("utf-8")]
        return ids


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
    """``None``/``"byte"`` -> :class:`ByteTokenizer`; ``"words"`` -> :class:`WordTokenizer`; a folder path
    -> :class:`LocalHFTokenizer`."""
    if spec in (None, "", "byte"):
        return ByteTokenizer()
    if spec == "words":
        return WordTokenizer()
    return LocalHFTokenizer(spec)
