"""Turning ``policy=`` into something the loop can drive: random, expert, a server, or a checkpoint folder.

Learned policies are used only through the policy interface (DESIGN.md) and see only observations. The
two built-ins are special cases the loop knows about (``BuiltinPolicy``): the random policy takes the
trial's seed, and the expert, which steers by ground truth, gets the env and ``info`` — nothing else does.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError
from .protocol import load_callable

ACTION_DIM = 13
_SEED_MASK = 2**63 - 1


def inference_seed(trial_seed: int, index: int) -> int:
    """Seed of the ``index``-th inference of the trial with ``trial_seed``: a trial's noise depends on
    nothing else (not the worker, the order of trials, or what ran before in the process)."""
    state = np.random.SeedSequence([int(trial_seed), int(index), 0x1F3]).generate_state(2, np.uint64)
    return int(state[0]) & _SEED_MASK


def takes_seed(policy: Any) -> bool:
    """Whether ``policy.predict_action_chunk`` accepts ``seed=`` (u0's BasePolicy and PolicyClient do)."""
    try:
        params = inspect.signature(policy.predict_action_chunk).parameters
    except (TypeError, ValueError):
        return False
    return "seed" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def seed_global_rngs(seed: int) -> None:
    """For a policy without ``seed=``: fix the global RNGs it may draw from (torch if loaded, numpy)."""
    import random
    import sys

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def no_autograd():
    """``torch.inference_mode()`` if torch is loaded, else nothing: an evaluation only ever infers, and
    inference mode skips autograd's version counting and view tracking (same numbers, less overhead;
    docs/study/speed.md). Used around policy calls in sim_eval's processes only, never in training."""
    import sys
    from contextlib import nullcontext

    torch = sys.modules.get("torch")
    return torch.inference_mode() if torch is not None else nullcontext()


def predict_seeded(policy: Any, obs: dict, seed: int | None) -> np.ndarray:
    """``policy.predict_action_chunk(obs)`` with its sampling noise fixed by ``seed`` (None: unseeded)."""
    with no_autograd():
        if seed is None:
            return policy.predict_action_chunk(obs)
        if takes_seed(policy):
            return policy.predict_action_chunk(obs, seed=seed)
        seed_global_rngs(seed)
        return policy.predict_action_chunk(obs)


class BuiltinPolicy:
    """Base of sim_eval's own policies: the loop calls ``begin_trial`` with the env and the trial seed."""

    control_mode = "receding"
    chunk_size = 1
    needs_ground_truth = False

    def reset(self) -> None:
        pass

    def begin_trial(self, env: Any, obs: dict, info: dict, seed: int) -> None:
        pass


class RandomPolicy(BuiltinPolicy):
    """Uniform in the action box ``[-1, 1]^13``, seeded per trial so runs reproduce."""

    def __init__(self, chunk_size: int = 16):
        self.chunk_size = chunk_size
        self._rng = np.random.default_rng(0)

    def begin_trial(self, env, obs, info, seed) -> None:
        self._rng = np.random.default_rng([seed, 0x5EED])

    def predict_action_chunk(self, obs) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, (self.chunk_size, ACTION_DIM)).astype(np.float32)

    def select_action(self, obs) -> np.ndarray:
        return self.predict_action_chunk(obs)[0]


class ExpertPolicy(BuiltinPolicy):
    """The task's ground-truth expert (``usim.experts.make_expert``), noise off, re-planned every step."""

    needs_ground_truth = True

    def __init__(self, factory: str = "usim.experts:make_expert", noise: bool = False):
        self._factory = load_callable(factory)
        self.noise = noise
        self._expert = None

    def begin_trial(self, env, obs, info, seed) -> None:
        self._expert = self._factory(env, noise=self.noise, seed=seed)
        self._expert.reset(obs, info)

    def act(self, obs, info) -> np.ndarray:
        if self._expert is None:
            raise RuntimeError("ExpertPolicy.act before begin_trial: the loop must bind the env first")
        _label, executed = self._expert.act(obs, info)
        return np.asarray(executed, np.float32)

    def predict_action_chunk(self, obs) -> np.ndarray:
        raise TypeError("the expert needs ground truth: the loop calls act(obs, info), not this")


def _check_safetensors(path: Path) -> None:
    """The file's header parses and its tensors end exactly at the end of the file (a cheap truncation
    check: the format is an 8-byte header length, a JSON header, then the data offsets it names)."""
    size = path.stat().st_size
    try:
        with path.open("rb") as fh:
            n = int.from_bytes(fh.read(8), "little")
            if size < 8 or n <= 0 or 8 + n > size:
                raise ValueError("header length beyond the file")
            header = json.loads(fh.read(n))
        end = max((int(v["data_offsets"][1]) for k, v in header.items() if k != "__metadata__"), default=0)
    except (ValueError, KeyError, TypeError, IndexError) as err:
        raise ConfigError(f"checkpoint file {path} is corrupt (not safetensors: {err})") from None
    if 8 + n + end != size:
        raise ConfigError(
            f"checkpoint file {path} is truncated or corrupt: {size} bytes, its header needs {8 + n + end}"
        )


def check_checkpoint(path: str | Path) -> None:
    """Fail fast, in one line, on a folder that cannot be a loadable checkpoint (before any trial runs)."""
    folder = Path(path)
    config = folder / "config.json"
    if not config.is_file():
        raise ConfigError(f"{folder} is not a policy checkpoint (no config.json)")
    try:
        meta = json.loads(config.read_text())
        family = meta["policy"]
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{config} is not a checkpoint config ({type(err).__name__}: {err})") from None
    try:
        from u0 import registry
    except ImportError:
        registry = None
    if registry is not None:
        try:  # get(), not available(): a built-in family must not pay for importing every plug-in
            registry.get("policy", str(family))
        except KeyError:
            known = registry.available("policy")
            raise ConfigError(
                f"{folder} holds a {family!r} checkpoint; registered policy families: {', '.join(known)}"
            ) from None
    weights = sorted(folder.glob("*.safetensors"))
    if not weights:
        raise ConfigError(f"{folder} has no *.safetensors weights")
    for f in weights:
        _check_safetensors(f)


def _load_checkpoint(path: str, device: str) -> Any:
    check_checkpoint(path)
    try:
        from u0 import load_policy
    except ImportError as err:
        raise ConfigError(
            f"policy={path!r} is a checkpoint folder but u0.load_policy is unavailable: {err}"
        ) from err
    params = inspect.signature(load_policy).parameters
    try:
        if "device" in params:
            return load_policy(path, device=device)
        return load_policy(path)
    except (RuntimeError, KeyError, ValueError, OSError) as err:
        first = " ".join(str(err).split())[:300]
        raise ConfigError(f"cannot open checkpoint {path}: {type(err).__name__}: {first}") from None


def build_policy(spec: str, *, device: str = "cpu", expert_factory: str = "usim.experts:make_expert") -> Any:
    """``random`` | ``expert`` | ``tcp://host:port`` | checkpoint folder -> a policy object."""
    if spec == "random":
        return RandomPolicy()
    if spec == "expert":
        return ExpertPolicy(expert_factory)
    if spec.startswith("tcp://"):
        from .server import PolicyClient

        return PolicyClient(spec)
    if spec.startswith("lerobot:"):
        from .lerobot_policy import load_lerobot_policy

        return load_lerobot_policy(spec, device=device)
    if Path(spec).is_dir():
        return _load_checkpoint(spec, device)
    raise _unknown_policy(spec)


def _unknown_policy(spec: str) -> ConfigError:
    return ConfigError(
        f"unknown policy {spec!r}: give a checkpoint folder (with config.json), expert, random, "
        "lerobot:<pretrained_model folder>, or tcp://host:port of a running `python -m sim_eval.server`"
    )


def check_policy_spec(spec: str) -> None:
    """``policy=`` checked before a results folder is touched: a known word, an address, or a checkpoint."""
    if spec in ("random", "expert") or spec.startswith(("tcp://", "lerobot:")):
        return  # a server checks itself on connect; a lerobot folder is lerobot's format
    if not Path(spec).is_dir():
        raise _unknown_policy(spec)
    check_checkpoint(spec)


def check_vehicle_mode(spec: str, env: dict) -> None:
    """A checkpoint trained on data relabelled for a control mode (``scripts/pilot_labels.py`` leaves
    ``meta/control_mode.json``) drives the vehicle in that mode, and a manual one in manual: the other
    way round its thruster commands mean something else and every trial fails quietly. Checked where
    the checkpoint names its training data and that data is on this machine."""
    if spec in ("random", "expert") or spec.startswith(("tcp://", "lerobot:")):
        return
    try:
        saved = json.loads((Path(spec) / "config.json").read_text())
        root = Path(saved["recipe"]["data"]["root"])
    except (OSError, ValueError, KeyError, TypeError):
        return
    if not (root / "meta" / "info.json").is_file():
        return  # trained elsewhere: nothing to compare with
    marker = root / "meta" / "control_mode.json"
    trained = json.loads(marker.read_text())["control_mode"] if marker.is_file() else "manual"
    asked = str(env.get("control_mode", "manual"))
    if asked != trained:
        raise ConfigError(
            f"policy {spec} learned the thruster commands of the {trained!r} control mode (its data "
            f"{root}), but the evaluation drives the vehicle in {asked!r}; pass env.control_mode={trained}"
        )


def policy_name(spec: str) -> str:
    """A short name for folder names and table rows."""
    if spec in ("random", "expert"):
        return spec
    if spec.startswith("tcp://"):
        return "server_" + spec[len("tcp://") :].replace(":", "_").replace("/", "_")
    if spec.startswith("lerobot:"):
        from .lerobot_policy import lerobot_policy_name

        return lerobot_policy_name(spec)
    path = Path(spec).resolve()
    # A training run's final folder is always called pretrained_model: name it by its recipe instead.
    try:
        saved = json.loads((path / "config.json").read_text())
        recipe_name = (saved.get("recipe") or {}).get("name")
    except (OSError, ValueError, AttributeError):
        recipe_name = None
    return str(recipe_name) if recipe_name else path.name


def policy_fingerprint(spec: str) -> str:
    """Identifies the policy for resume checks: the spec, plus a digest of a checkpoint folder's files.

    Weight files are sampled (size, first and last MiB) rather than hashed whole: fast on multi-GB files and
    still changes whenever a checkpoint is retrained.
    """
    h = hashlib.sha256(spec.encode())
    path = Path(spec.removeprefix("lerobot:"))
    if spec not in ("random", "expert") and path.is_dir():
        h = hashlib.sha256(b"checkpoint")
        for f in sorted(path.glob("*")):
            if not f.is_file():
                continue
            h.update(f.name.encode())
            size = f.stat().st_size
            h.update(str(size).encode())
            with f.open("rb") as fh:
                h.update(fh.read(1 << 20))
                if size > 2 << 20:
                    fh.seek(-(1 << 20), 2)
                    h.update(fh.read())
    return h.hexdigest()[:16]
