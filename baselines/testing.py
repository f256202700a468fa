"""Helpers for the baselines' tests and benchmark: stats that fit every normaliser, tiny policies by
recipe, paper-scale policies on the meta device, a train-by-recipe call on a dataset."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from u0 import registry
from u0.policy_base import config_from_dict

DIMS = {"observation.state": 29, "action": 13, "observation.target_pose": 6}


def unit_stats() -> dict:
    """Stats for features in [-1, 1] (min/max at +-1, quantiles at +-0.98)."""
    return {
        k: {"min": -np.ones(d), "max": np.ones(d), "q01": np.full(d, -0.98), "q99": np.full(d, 0.98)}
        for k, d in DIMS.items()
    }


def tiny_policy(recipe: str, overrides: Sequence[str] = (), seed: int = 0, stats: dict | None = None):
    """A fresh policy from ``recipes/recipe/<recipe>.yaml`` (random init, seeded)."""
    from u0.testing import policy_config

    cfg = policy_config(recipe, list(overrides))
    kind = cfg.pop("kind")
    torch.manual_seed(seed)
    return registry.get("policy", kind).from_dataset_stats(cfg, stats or unit_stats())


def meta_policy(recipe: str, overrides: Sequence[str] = ()):
    """The recipe's policy built on the meta device (no memory, no weights read): for sizes."""
    from u0.sensors.normalizer import Normalizer
    from u0.testing import policy_config

    cfg = policy_config(recipe, list(overrides))
    cls = registry.get("policy", cfg.pop("kind"))
    conf = config_from_dict(cls.config_class, cfg)
    with torch.device("meta"):
        return cls(conf, Normalizer(conf.normalization, {k: DIMS[k] for k in conf.normalization}))


def train_recipe(recipe: str, data_root: str | Path, output_dir: str | Path, overrides: Sequence[str] = ()):
    """What ``python train.py recipe=<recipe> data.root=... output_dir=... <overrides>`` runs."""
    from u0.testing import compose_recipe
    from u0.training.loop import train

    cfg = compose_recipe(
        recipe,
        [
            f"data.root={data_root}",
            f"output_dir={output_dir}",
            "logger=none",
            "train.progress=false",
            *overrides,
        ],
    )
    return train(cfg)
