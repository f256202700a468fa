"""Feature normalisers fitted from a LeRobot dataset's ``meta/stats.json`` and saved with the checkpoint.

Every mode is an affine map ``(x - offset) / scale`` (plus a clip for quantiles), so one pair of buffers
per feature describes it and the same code normalises labels and un-normalises predictions.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

NORM_MODES = ("identity", "min_max", "mean_std", "q01_q99")
_EPS = 1e-6


def _affine(mode: str, stats: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    def get(name):
        if name not in stats:
            raise KeyError(f"normalisation {mode!r} needs stat {name!r}; the dataset has {sorted(stats)}")
        return np.asarray(stats[name], dtype=np.float64)

    if mode == "min_max":  # -> [-1, 1], the authors' choice for action and target
        lo, hi = get("min"), get("max")
        offset, scale = (hi + lo) / 2, (hi - lo) / 2
    elif mode == "q01_q99":
        lo, hi = get("q01"), get("q99")
        offset, scale = (hi + lo) / 2, (hi - lo) / 2
    elif mode == "mean_std":
        offset, scale = get("mean"), get("std")
    else:
        raise KeyError(f"unknown normalisation mode {mode!r}; valid: {', '.join(NORM_MODES)}")
    scale = np.where(scale < _EPS, 1.0, scale)  # a constant dimension maps to 0, not to inf
    return offset, scale


def _buffer_name(key: str, what: str) -> str:
    return key.replace(".", "__") + "__" + what


class Normalizer(nn.Module):
    """``normalize(key, x)`` / ``unnormalize(key, x)`` for the features named in ``modes``.

    Buffers are non-persistent: they live in ``normalizer.safetensors``, not in ``model.safetensors``, so
    a checkpoint's stats can be read (or swapped) without the model.
    """

    def __init__(self, modes: Mapping[str, str], dims: Mapping[str, int]):
        super().__init__()
        for key, mode in modes.items():
            if mode not in NORM_MODES:
                raise KeyError(
                    f"unknown normalisation mode {mode!r} for {key}; valid: {', '.join(NORM_MODES)}"
                )
        self.modes = dict(modes)
        self.dims = {k: int(dims[k]) for k in modes}
        for key in self.modes:
            self.register_buffer(_buffer_name(key, "offset"), torch.zeros(self.dims[key]), persistent=False)
            self.register_buffer(_buffer_name(key, "scale"), torch.ones(self.dims[key]), persistent=False)

    @classmethod
    def from_stats(cls, modes: Mapping[str, str], stats: Mapping[str, Mapping[str, np.ndarray]]):
        missing = [k for k, m in modes.items() if m != "identity" and k not in stats]
        if missing:
            raise KeyError(f"dataset stats lack {missing}; stats exist for {sorted(stats)}")
        dims = {}
        for key in modes:
            ref = stats.get(key, {}).get("min") if key in stats else None
            dims[key] = int(np.asarray(ref).shape[-1]) if ref is not None else 1
        norm = cls(modes, dims)
        for key, mode in modes.items():
            if mode == "identity":
                continue
            offset, scale = _affine(mode, stats[key])
            getattr(norm, _buffer_name(key, "offset")).copy_(torch.as_tensor(offset, dtype=torch.float32))
            getattr(norm, _buffer_name(key, "scale")).copy_(torch.as_tensor(scale, dtype=torch.float32))
        return norm

    def _params(self, key: str, x: torch.Tensor):
        if key not in self.modes:
            raise KeyError(f"no normaliser for {key!r}; configured: {sorted(self.modes)}")
        offset = getattr(self, _buffer_name(key, "offset")).to(x.device, x.dtype)
        scale = getattr(self, _buffer_name(key, "scale")).to(x.device, x.dtype)
        return offset, scale

    def normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        if self.modes.get(key) == "identity":
            return x
        offset, scale = self._params(key, x)
        y = (x - offset) / scale
        return y.clamp(-1.0, 1.0) if self.modes[key] == "q01_q99" else y

    def unnormalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        if self.modes.get(key) == "identity":
            return x
        offset, scale = self._params(key, x)
        return x * scale + offset

    # --- persistence ------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        from safetensors.torch import save_file

        tensors = {
            f"{k}.{w}": getattr(self, _buffer_name(k, w)).detach().cpu().contiguous()
            for k in self.modes
            for w in ("offset", "scale")
        }
        meta = {"modes": json.dumps(self.modes), "dims": json.dumps(self.dims)}
        save_file(tensors, str(path), metadata=meta)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Normalizer:
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata()
            norm = cls(json.loads(meta["modes"]), json.loads(meta["dims"]))
            for key in norm.modes:
                for w in ("offset", "scale"):
                    getattr(norm, _buffer_name(key, w)).copy_(f.get_tensor(f"{key}.{w}"))
        return norm
