"""Test-wide environment: headless rendering, offline hubs, caches inside the project's ignored folders."""

import os
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HOME", str(_ROOT / ".cache" / "huggingface"))
os.environ.setdefault("USIM_CACHE", str(_ROOT / ".cache" / "usim"))  # the compiled hydrodynamics callback
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_DIR", str(_ROOT / ".cache" / "wandb"))
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")


@pytest.fixture
def one_torch_thread():
    """Two shared cores: one intra-op thread avoids oversubscription stalls in in-process training."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
