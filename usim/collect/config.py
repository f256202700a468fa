"""Collection options (one typed dataclass), the presets, and Hydra-style ``key=value`` parsing.

Presets give per-category episode quotas rather than task lists, so they resolve against whatever
catalogue the episode source offers (the twenty USIM tasks, or the fake source's twenty).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from usim.collect.source import TaskInfo

CATEGORIES = ("grasping", "navigation", "transport", "tracking")


@dataclass
class CollectConfig:
    preset: str | None = None  # required: usim_full | usim_mini | usim_cpu | usim_smoke
    out: str | None = None
    workers: int = 1
    tasks: list[str] | None = None  # subset of the preset's tasks (default: all of them)
    episodes: int | None = None  # episodes per task, overriding the preset's quotas
    image_size: int = 128
    seed_base: int = 0
    max_duration_s: float | None = None  # cut episodes short (smoke runs): kept, flagged cut_short
    shard: int = 0
    num_shards: int = 1
    resume: bool = False  # continue an existing collection whose options differ (e.g. more episodes)
    overwrite: bool = False  # delete whatever the output folder holds and start again
    keep_failures: bool = False  # write failed episodes too (flagged), instead of dropping them
    max_attempts: int = 3  # a dropped episode is retried with a fresh seed up to this many times
    segment_episodes: int = 8  # episodes per committed segment (the unit of loss on a kill)
    source: str = "usim"  # usim | fake
    noise: bool = True  # the expert's noise injection
    crf: int = 30  # h264 quality
    streaming: bool = True  # lerobot's streaming encoder (False: PNG staging, then encode; see writer.py)
    codec_preset: str = "ultrafast"  # libx264 preset: least CPU per frame; ~1.5x veryfast's file size
    keep_shards: bool = False  # keep the per-worker segment datasets after the merge
    test_fraction: float = 0.23
    progress: bool = True
    merge: bool = True  # merge when every job (all shards) is done


@dataclass(frozen=True)
class Preset:
    description: str
    per_task: dict[str, int]  # category -> episodes for each task of that category
    per_category: dict[str, int] = field(default_factory=dict)  # category -> total, split over its tasks
    first_task_only: bool = False  # one task per category (smoke)
    overrides: dict = field(default_factory=dict)


PRESETS: dict[str, Preset] = {
    "usim_full": Preset(
        "the paper's distribution: 2275 episodes",
        per_task={"grasping": 130, "transport": 130, "tracking": 65},
        per_category={"navigation": 520},
    ),
    "usim_mini": Preset(
        "the same shape at about 5% (120 episodes)",
        per_task={"grasping": 7, "transport": 7, "tracking": 3},
        per_category={"navigation": 26},
    ),
    "usim_cpu": Preset(
        "the paper's shape at 50% for a 2-core study (1138 episodes, ~375K frames at 64 px)",
        per_task={"grasping": 65, "transport": 65, "tracking": 33},
        per_category={"navigation": 260},
    ),
    "usim_smoke": Preset(
        "one short episode of one task per category, for tests",
        per_task={"grasping": 1, "navigation": 1, "transport": 1, "tracking": 1},
        first_task_only=True,
        overrides={"max_duration_s": 3.0, "keep_failures": True},
    ),
}


class ConfigError(ValueError):
    """Bad command-line input; the message says what is valid."""


def parse_overrides(argv: list[str]) -> CollectConfig:
    """``key=value`` arguments -> config: defaults, then the preset's overrides, then the command line."""
    for arg in argv:
        if "=" not in arg:
            raise ConfigError(
                f"arguments are key=value, got {arg!r}; keys: {sorted(asdict(CollectConfig()))}"
            )
    try:
        cli = OmegaConf.from_dotlist(list(argv))
        preset_name = cli.get("preset", None)
        if preset_name is None:
            raise ConfigError(f"preset=<name> is required; valid: {sorted(PRESETS)}")
        if preset_name not in PRESETS:
            raise ConfigError(f"unknown preset {preset_name!r}; valid: {sorted(PRESETS)}")
        schema = OmegaConf.structured(CollectConfig)
        merged = OmegaConf.merge(schema, PRESETS[preset_name].overrides, cli)
        cfg: CollectConfig = OmegaConf.to_object(merged)  # type: ignore[assignment]
    except OmegaConfBaseException as err:
        # OmegaConf's message spans lines (full_key, object_type): keep its first, which names the problem
        first = str(err).strip().splitlines()[0]
        raise ConfigError(f"{first}; valid keys: {', '.join(sorted(asdict(CollectConfig())))}") from None
    _validate(cfg)
    return cfg


def _validate(cfg: CollectConfig) -> None:
    from usim.collect.source import SOURCES

    if cfg.source not in SOURCES:
        raise ConfigError(f"unknown source {cfg.source!r}; valid: {', '.join(sorted(SOURCES))}")
    if cfg.workers < 1:
        raise ConfigError(f"workers must be >= 1, got {cfg.workers}")
    if not 0 <= cfg.shard < cfg.num_shards:
        raise ConfigError(f"need 0 <= shard < num_shards, got shard={cfg.shard} num_shards={cfg.num_shards}")
    if cfg.image_size < 16:
        raise ConfigError(f"image_size must be >= 16, got {cfg.image_size}")
    if cfg.episodes is not None and cfg.episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {cfg.episodes}")
    if cfg.max_attempts < 1 or cfg.segment_episodes < 1:
        raise ConfigError("max_attempts and segment_episodes must be >= 1")
    if not 0.0 <= cfg.test_fraction < 1.0:
        raise ConfigError(f"test_fraction must be in [0, 1), got {cfg.test_fraction}")


def _split_evenly(total: int, n: int) -> list[int]:
    return [total // n + (1 if i < total % n else 0) for i in range(n)]


def episode_plan(cfg: CollectConfig, catalogue: dict[str, TaskInfo]) -> dict[str, int]:
    """task id -> number of episodes to collect, in catalogue order."""
    preset = PRESETS[cfg.preset]
    plan: dict[str, int] = {}
    for category in CATEGORIES:
        tasks = [t.task_id for t in catalogue.values() if t.category == category and t.in_presets]
        if not tasks:
            continue
        if preset.first_task_only:
            tasks = tasks[:1]
        if category in preset.per_category:
            counts = _split_evenly(preset.per_category[category], len(tasks))
        else:
            counts = [preset.per_task.get(category, 0)] * len(tasks)
        plan.update({t: c for t, c in zip(tasks, counts) if c > 0})
    if cfg.tasks is not None:
        unknown = [t for t in cfg.tasks if t not in catalogue]
        if unknown:
            raise ConfigError(f"unknown task(s) {unknown}; valid: {list(catalogue)}")
        # An explicit task list may name tasks outside a smoke preset's one-per-category pick.
        plan = {t: plan.get(t, _quota_for(preset, catalogue[t], catalogue)) for t in cfg.tasks}
    if cfg.episodes is not None:
        plan = {t: cfg.episodes for t in plan}
    return plan


def _quota_for(preset: Preset, task: TaskInfo, catalogue: dict[str, TaskInfo]) -> int:
    if task.category in preset.per_category:
        n = sum(1 for t in catalogue.values() if t.category == task.category and t.in_presets) or 1
        return max(1, preset.per_category[task.category] // n)
    return preset.per_task.get(task.category, 1)
