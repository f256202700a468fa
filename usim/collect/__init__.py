"""USIM data synthesis: parallel, resumable collection of expert episodes into a LeRobot v3.0 dataset.

``python -m usim.collect preset=usim_full out=<dir> workers=<n>``; see docs/usim_collect.md.
"""

from usim.collect.config import PRESETS, CollectConfig, ConfigError, episode_plan, parse_overrides
from usim.collect.features import dataset_features, modality_json
from usim.collect.runner import CollectResult, collect, summary
from usim.collect.source import SOURCES, EpisodeOutcome, EpisodeSource, Frame, TaskInfo, make_source

__all__ = [
    "PRESETS",
    "SOURCES",
    "CollectConfig",
    "CollectResult",
    "ConfigError",
    "EpisodeOutcome",
    "EpisodeSource",
    "Frame",
    "TaskInfo",
    "collect",
    "dataset_features",
    "episode_plan",
    "make_source",
    "modality_json",
    "parse_overrides",
    "summary",
]
