"""Typed command-line configs: Hydra-style ``key=value`` overrides merged onto a dataclass with OmegaConf.

``OmegaConf.from_dotlist`` + a structured dataclass gives Hydra's override syntax and type checking without
Hydra's working-directory and sweep machinery (a comma in ``tasks=a,b`` is a list here, not a sweep).
Unknown keys and bad values raise a ``ConfigError`` that names the valid choices.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

CONTROL_MODES = ("chunk", "receding", "async", "ensemble")


class ConfigError(ValueError):
    """A bad command-line override; the message says what is valid."""


@dataclass
class EvalConfig:
    """``python -m sim_eval`` options (docs/sim_eval.md)."""

    policy: str = "???"  # checkpoint dir | expert | random | tcp://host:port (a sim_eval.server)
    tasks: str = "all"  # all | a category | comma-separated task ids
    trials: str = "paper"  # paper (40 per task, 20 for inspect/scan/follow) | N per task
    out: str = ""  # results folder; default results/<policy name>
    mode: str = "auto"  # auto (the policy's control_mode) | chunk | receding | async | ensemble
    execute_steps: int = 0  # chunk mode: actions executed per inference; 0 = the policy's chunk_size
    latency_ms: float = -1.0  # async mode: fixed inference latency; < 0 = measured wall-clock time
    ensemble_coeff: float = 0.01  # ensemble mode: ACT's m in w_i = exp(-m * i), i = 0 the oldest prediction
    workers: int = 1  # parallel simulator processes (spawn)
    serve: bool = False  # checkpoint policies with workers > 1: one shared policy server process
    port: int = 0  # serve=true: port of that server (0 = pick a free one)
    overwrite: bool = False  # discard an existing results folder made with another config
    seed_base: int = 0  # 0 = the protocol's trial seeds; another value = fresh held-out starts
    instructions: str = ""  # YAML file {task_id: [instruction, ...]}: held-out phrasings, one drawn per trial
    videos: int = 1  # trials per task recorded as mp4 (trial indices < videos)
    device: str = "cpu"  # passed to policy loading where the loader takes it
    max_steps: int = 0  # safety cap on control steps per trial; 0 = the task's own time limit
    env: dict[str, Any] = field(default_factory=dict)  # extra usim.make options, e.g. env.image_size=128
    env_factory: str = "usim:make"  # "module:function" building an env from (task_id, **env)
    expert_factory: str = "usim.experts:make_expert"
    task_source: str = "sim_eval.protocol:usim_catalogue"  # "module:function" -> list[TaskSpec]


@dataclass
class ServerConfig:
    """``python -m sim_eval.server`` options."""

    policy: str = "???"
    host: str = "127.0.0.1"
    port: int = 5555
    device: str = "cpu"
    max_request_mb: float = 64.0
    max_batch: int = 32  # get_action requests answered by one batched inference
    expert_factory: str = "usim.experts:make_expert"
    token: str = (
        ""  # shared secret every request must carry; required off loopback (or SIM_EVAL_SERVER_TOKEN)
    )
    allow_shutdown: bool = False  # honour a client's `shutdown` request
    max_queue: int = 64  # requests waiting per client inside ZeroMQ (then TCP back-pressure)
    max_rate: float = 1000.0  # requests/s per client; more get an error reply; 0 = unlimited
    log: str = ""  # also write the server log (errors with their tracebacks) to this file


@dataclass
class OfflineConfig:
    """``python -m sim_eval.offline`` options."""

    policy: str = "???"
    data: dict[str, Any] = field(default_factory=lambda: {"root": "???"})
    split: str = "test"
    out: str = ""
    batch_size: int = 32
    max_frames: int = 0  # 0 = every (strided) frame of the split; N = the first N of them
    frame_stride: int = 1  # evaluate every k-th frame of the split
    cap: bool = True  # also report the CAP target error when the policy has a CAP head
    device: str = "cpu"
    num_workers: int = 0
    # decoded frames from <data.root>/.frame_cache (u0/training/frame_cache.py) instead of decoding video:
    # auto = when training already built one for this dataset; true = build it if missing; false = decode
    frame_cache: str = "auto"


@dataclass
class PlotConfig:
    """``python -m sim_eval.plot results/a results/b out=...`` options (folders are positional)."""

    out: str = "sr_per_task.png"
    labels: str = ""  # comma-separated legend labels, one per folder; default: folder names


def parse_overrides[T](cls: type[T], argv: Sequence[str]) -> T:
    """Parse ``key=value`` strings onto dataclass ``cls``; raise ``ConfigError`` on anything unknown."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    dict_fields = {n for n, f in fields.items() if "dict" in str(f.type)}
    for item in argv:
        if "=" not in item:
            raise ConfigError(f"expected key=value, got {item!r}; valid keys: {', '.join(fields)}")
        key = item.split("=", 1)[0].lstrip("+")
        top = key.split(".", 1)[0]
        if top not in fields or ("." in key and top not in dict_fields):
            raise ConfigError(f"unknown option {key!r}; valid keys: {', '.join(fields)}")
    base = OmegaConf.structured(cls)
    try:
        merged = OmegaConf.merge(base, OmegaConf.from_dotlist([a.lstrip("+") for a in argv]))
        obj = OmegaConf.to_object(merged)
    except MissingMandatoryValue as err:
        raise ConfigError(f"missing required option {err.full_key}=...") from None
    except OmegaConfBaseException as err:
        raise ConfigError(str(err).split("\n")[0] + f" (valid keys: {', '.join(fields)})") from None
    for name in fields:
        value = getattr(obj, name)
        if value == "???":
            raise ConfigError(f"missing required option {name}=...")
        if isinstance(value, dict):
            missing = [k for k, v in value.items() if v == "???"]
            if missing:
                raise ConfigError(f"missing required option {name}.{missing[0]}=...")
    return obj  # type: ignore[return-value]


def check_eval_config(cfg: EvalConfig) -> None:
    """Value checks that the types alone do not catch."""
    if cfg.mode not in ("auto", *CONTROL_MODES):
        raise ConfigError(f"unknown mode {cfg.mode!r}; valid: auto, {', '.join(CONTROL_MODES)}")
    if cfg.trials != "paper":
        try:
            n = int(cfg.trials)
        except ValueError:
            raise ConfigError(f"trials must be 'paper' or a positive integer, got {cfg.trials!r}") from None
        if n <= 0:
            raise ConfigError(f"trials must be 'paper' or a positive integer, got {cfg.trials!r}")
    if cfg.workers < 1:
        raise ConfigError(f"workers must be >= 1, got {cfg.workers}")
    if cfg.seed_base < 0:
        raise ConfigError(f"seed_base must be >= 0, got {cfg.seed_base}")
    if cfg.execute_steps < 0 or cfg.max_steps < 0 or cfg.videos < 0:
        raise ConfigError("execute_steps, max_steps and videos must be >= 0")
    if not math.isfinite(cfg.ensemble_coeff):
        raise ConfigError(f"ensemble_coeff must be a finite number, got {cfg.ensemble_coeff}")
    if cfg.mode == "ensemble" and cfg.execute_steps:
        raise ConfigError(
            f"execute_steps={cfg.execute_steps} does not apply to mode=ensemble, which infers at every "
            "step and executes the weighted average of all predictions for it; drop execute_steps or use "
            "mode=chunk"
        )


def loop_options(mode: str, execute_steps: int, latency_ms: float, ensemble_coeff: float) -> dict[str, Any]:
    """The control-loop options as requested (``mode`` may be ``auto``); the header adds the modes run."""
    loop: dict[str, Any] = {"mode": mode, "execute_steps": execute_steps, "latency_ms": latency_ms}
    if mode == "ensemble":
        loop["ensemble_coeff"] = ensemble_coeff
    return loop


def to_plain(cfg: Any) -> dict[str, Any]:
    """A dataclass config as a JSON-ready dict."""
    return dataclasses.asdict(cfg)
