"""DAgger data (Ross, Gordon & Bagnell 2011): the expert labels the states a trained policy visits.

    python -m sim_eval.dagger policy=<checkpoint dir> data=<the expert dataset it was trained on> \
        out=<dir> tasks=[FollowBoat,TransferRed-Shallow] episodes=16 beta=0.5 workers=2

A policy trained on the expert's states alone drifts into states the expert never showed it and has no
label there (compounding error: docs/study/levers.md). Here the trained policy drives USIM in its chunk
loop while the task's expert — a phase machine that reads the true state every control step — shadows it
and writes down what it would have commanded. Before each inference the expert takes over the coming
chunk with probability ``beta`` (DAgger's mixing), so a rollout also reaches the later phases of a task
(the grasp after the approach) the policy alone might never reach. Every frame's ``action`` is the expert's
clean label (no noise injection); ``action_executed`` is what was applied.

The rollouts are an ordinary USIM collection (``usim.collect`` with this module's episode source): the same
writer, atomic segments, resume and merge, into ``out/<batch>``. ``out/dataset`` is then the expert
dataset plus every finished batch's episodes in its train split (the test split is the expert's, unchanged, so
offline APE stays comparable), ready for ``train.py data.root=<out>/dataset``.

Seeds: collection seeds under ``seed_base`` (default 1, not the expert data's 0), so every start is new and
none is an evaluation seed (``usim.seeds``: the two ranges are disjoint). Failed rollouts are kept: their
states are the point. The simulator's code is untouched, so a study's data and trials keep their keys.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from .config import ConfigError, parse_overrides

SOURCE_NAME = "dagger"
DATASET = "dataset"
ORIGIN_FIELD = "origin"  # meta/usim_episodes.jsonl: "expert" or "dagger"


@dataclass
class DaggerConfig:
    policy: str = "???"  # checkpoint folder (pretrained_model/)
    data: str = "???"  # the expert dataset the policy was trained on; aggregated with the rollouts
    out: str = "???"
    batch: str = "rollouts"  # out/<batch>: several batches (other tasks, lengths) join one aggregate
    tasks: list[str] | None = None  # default: the paper's twenty tasks
    episodes: int = 8  # rollouts per task
    beta: float = 0.5  # probability that the expert drives the coming chunk
    execute_steps: int = 8  # actions executed per inference (the study's chunk loop)
    image_size: int = 64
    seed_base: int = 1  # collection seeds of another base than the expert data's
    max_duration_s: float | None = None  # cut rollouts short (kept, flagged cut_short)
    workers: int = 1  # parallel shards, one process each
    shard: int = 0  # internal (workers > 1): the shard this process runs
    num_shards: int = 1
    aggregate: bool = True  # internal: shards leave the aggregate to the command that started them
    device: str = "cpu"
    progress: bool = True


@dataclass
class DaggerSettings:
    """What the episode source needs besides ``(image_size, noise)``, set once per process."""

    policy: str
    beta: float
    execute_steps: int
    device: str = "cpu"


def check_config(cfg: DaggerConfig) -> None:
    if not 0.0 <= cfg.beta <= 1.0:
        raise ConfigError(f"beta must be in [0, 1], got {cfg.beta}")
    if cfg.execute_steps < 1 or cfg.episodes < 1 or cfg.workers < 1:
        raise ConfigError("execute_steps, episodes and workers must be >= 1")
    if cfg.seed_base == 0:
        raise ConfigError("seed_base=0 is the expert collection's: its starts are in the dataset already")
    if not (Path(cfg.policy) / "config.json").is_file():
        raise ConfigError(f"policy={cfg.policy} is not a checkpoint folder (no config.json)")
    if not (Path(cfg.data) / "meta" / "info.json").is_file():
        raise ConfigError(f"data={cfg.data} is not a LeRobot dataset (no meta/info.json)")


class DaggerSource:
    """An ``EpisodeSource`` (usim.collect.source): the policy drives, the expert labels every frame."""

    settings: ClassVar[DaggerSettings | None] = None

    def __init__(self, image_size: int = 64, noise: bool = False):
        from usim.collect.usim_source import UsimSource

        if self.settings is None:
            raise RuntimeError("DaggerSource.settings is unset: run through sim_eval.dagger")
        self.image_size = image_size
        self._catalogue = UsimSource(image_size).catalogue
        self._policy = None

    @property
    def policy(self):
        if self._policy is None:
            from .policies import build_policy

            assert self.settings is not None
            self._policy = build_policy(self.settings.policy, device=self.settings.device)
        return self._policy

    def catalogue(self):
        return self._catalogue()

    def run_episode(self, task_id: str, seed: int, on_frame: Callable[[dict], None], max_duration_s=None):
        import usim
        from usim.collect.features import FPS

        env = usim.make(task_id, image_size=self.image_size, render_mode=None)
        try:
            return rollout(env, self.policy, seed, on_frame, self.settings, max_duration_s, FPS)
        finally:
            env.close()

    def close(self) -> None:
        pass


def rollout(env, policy, seed: int, on_frame, settings: DaggerSettings, max_duration_s, fps: float):
    """One episode: per chunk, the expert (probability ``beta``) or the policy drives; the expert labels."""
    from usim.collect.source import CUT_SHORT, EpisodeOutcome
    from usim.experts import make_expert

    from .policies import inference_seed, predict_seeded

    obs, info = env.reset(seed=seed)
    expert = make_expert(env, noise=False, seed=seed)
    expert.reset(obs, info)
    policy.reset()
    rng = np.random.default_rng([int(seed), 0xDA66])
    limit = None if max_duration_s is None else max(1, int(round(max_duration_s * fps)))
    queue: list[np.ndarray | None] = []
    inferences = n = 0
    while True:
        label, _ = expert.act(obs, info)
        if not queue:
            if rng.random() < settings.beta:
                queue = [None] * settings.execute_steps
            else:
                chunk = predict_seeded(policy, obs, inference_seed(seed, inferences))
                inferences += 1
                queue = list(np.asarray(chunk, np.float32).reshape(-1, len(label))[: settings.execute_steps])
        planned = queue.pop(0)
        executed = np.asarray(label if planned is None else planned, np.float32)
        frame = {k: v for k, v in obs.items() if k.startswith("observation.")}
        frame["action"] = np.asarray(label, np.float32)
        frame["action_executed"] = executed
        frame["observation.target_pose"] = info["target_pose"]
        frame["task"] = obs["task"]
        on_frame(frame)
        n += 1
        obs, _, terminated, truncated, info = env.step(executed)
        if terminated or truncated or (limit is not None and n >= limit):
            break
    success = bool(info.get("success", False))
    failure = None if success else (info.get("failure") or ("timeout" if truncated else CUT_SHORT))
    return EpisodeOutcome(
        success=success,
        failure=failure,
        num_frames=n,
        duration_s=n / fps,
        path_length=float(info.get("path_length", 0.0)),
        shortest_path_length=float(info.get("shortest_path_length", 0.0)),
        instruction=str(obs.get("task", "")),
    )


def register_source(settings: DaggerSettings) -> None:
    """Make ``source=dagger`` known to usim.collect in this process (its workers run in-process)."""
    from usim.collect.source import SOURCES

    DaggerSource.settings = settings
    SOURCES[SOURCE_NAME] = f"{__name__}:DaggerSource"


def collect_rollouts(cfg: DaggerConfig):
    """Run (or resume) this process's shard of the rollouts into ``out/<batch>``."""
    from usim.collect.config import parse_overrides as collect_overrides
    from usim.collect.runner import collect

    register_source(DaggerSettings(cfg.policy, cfg.beta, cfg.execute_steps, cfg.device))
    args = [
        "preset=usim_cpu",  # with tasks and episodes given, it only names the twenty tasks
        f"out={Path(cfg.out) / cfg.batch}",
        f"source={SOURCE_NAME}",
        "noise=false",
        "keep_failures=true",
        "max_attempts=1",
        "test_fraction=0.0",
        "workers=1",
        f"episodes={cfg.episodes}",
        f"image_size={cfg.image_size}",
        f"seed_base={cfg.seed_base}",
        f"shard={cfg.shard}",
        f"num_shards={cfg.num_shards}",
        f"progress={str(cfg.progress).lower()}",
        "resume=true",
    ]
    if cfg.tasks:
        args.append("tasks=[" + ",".join(cfg.tasks) + "]")
    if cfg.max_duration_s is not None:
        args.append(f"max_duration_s={cfg.max_duration_s}")
    # The identity of the rollouts is also the policy and the mixing: another checkpoint is another folder.
    marker = Path(cfg.out) / f"{cfg.batch}.dagger.json"
    policy = str(Path(cfg.policy).resolve())
    identity = {"policy": policy, "beta": cfg.beta, "execute_steps": cfg.execute_steps}
    if marker.is_file() and json.loads(marker.read_text()) != identity:
        raise ConfigError(
            f"{Path(cfg.out) / cfg.batch} holds rollouts of {json.loads(marker.read_text())}, not "
            f"{identity}: name another batch=..."
        )
    collect_cfg = collect_overrides(args)  # a bad option fails here, before the marker claims the batch
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps(identity, indent=1))
    return collect(collect_cfg, command="python -m sim_eval.dagger " + " ".join(args))


def finished_batches(out: Path) -> list[Path]:
    """The rollout batches under ``out`` whose collection has merged, in name order."""
    from usim.collect.jobs import WORK_DIR
    from usim.collect.merge import MERGED_MARKER

    return sorted(p for p in out.iterdir() if (p / WORK_DIR / MERGED_MARKER).is_file())


def aggregate(base: Path, batches: list[Path], out: Path) -> dict:
    """``out`` = the expert dataset + every rollout episode (train split), through lerobot's aggregation."""
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    roots = [base, *batches]
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    aggregate_datasets(
        repo_ids=[f"usim/part{i}" for i in range(len(roots))],
        aggr_repo_id="usim/usim",
        roots=roots,
        aggr_root=tmp,
        concatenate_videos=False,
        concatenate_data=False,
    )
    counts = [LeRobotDatasetMetadata(f"usim/part{i}", root=r).total_episodes for i, r in enumerate(roots)]
    merged = LeRobotDatasetMetadata("usim/usim", root=tmp)
    if merged.total_episodes != sum(counts):
        expected = " + ".join(map(str, counts))
        raise RuntimeError(f"aggregated {merged.total_episodes} episodes, expected {expected}")
    records, offset = [], 0
    for i, (root, n) in enumerate(zip(roots, counts)):
        lines = [json.loads(x) for x in (root / "meta" / "usim_episodes.jsonl").read_text().splitlines() if x]
        if len(lines) != n:
            raise RuntimeError(f"{root}: {len(lines)} episode records for {n} episodes")
        for row in lines:
            row["episode_index"] = int(row["episode_index"]) + offset
            if i:
                row.update({ORIGIN_FIELD: "dagger", "batch": root.name, "split": "train"})
            else:
                row.setdefault(ORIGIN_FIELD, "expert")
            records.append(row)
        offset += n
    split = json.loads((base / "meta" / "split.json").read_text())
    split["train"] = sorted([*split["train"], *range(counts[0], offset)])
    with open(tmp / "meta" / "usim_episodes.jsonl", "w") as f:
        for row in sorted(records, key=lambda r: r["episode_index"]):
            f.write(json.dumps(row) + "\n")
    (tmp / "meta" / "split.json").write_text(json.dumps(split))
    shutil.copy2(base / "meta" / "modality.json", tmp / "meta" / "modality.json")
    summary = {
        "base_episodes": counts[0],
        "dagger_episodes": offset - counts[0],
        "batches": {r.name: n for r, n in zip(batches, counts[1:])},
        "frames": int(merged.total_frames),
        "base": str(base.resolve()),
    }
    (tmp / "README.md").write_text(
        "# USIM dataset with DAgger rollouts\n\n"
        f"{counts[0]} episodes of `{base}` (its train and test splits as there) and "
        f"{summary['dagger_episodes']} rollout episodes ({summary['batches']}, train split) labelled by the "
        "expert along the policy's own states (`sim_eval/dagger.py`).\n"
    )
    (tmp / "meta" / "dagger.json").write_text(json.dumps(summary, indent=1))
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return summary


def run(cfg: DaggerConfig, log=print) -> dict | None:
    """Rollouts (every shard), then the aggregate; returns its summary (None while rollouts are missing)."""
    check_config(cfg)
    out = Path(cfg.out)
    if cfg.workers > 1:  # one process per shard: usim.collect's own workers would not see this source
        cmd = [sys.executable, "-m", "sim_eval.dagger", *_argv_of(cfg), "progress=false", "aggregate=false"]
        procs = [
            subprocess.Popen([*cmd, f"shard={i}", f"num_shards={cfg.workers}"]) for i in range(cfg.workers)
        ]
        codes = [p.wait() for p in procs]
        if any(codes):
            raise RuntimeError(f"a rollout shard failed (exit codes {codes}); rerun the command to resume")
        cfg = DaggerConfig(**{**asdict(cfg), "workers": 1, "shard": 0, "num_shards": cfg.workers})
    elif cfg.num_shards > 1:
        import torch

        torch.set_num_threads(1)  # one core per shard
    result = collect_rollouts(cfg)
    if not cfg.aggregate:
        return None
    if not result.merged:
        log(f"{result.done}/{result.planned} rollouts done; rerun the same command to go on")
        return None
    kept = result.kept
    log(
        f"rollouts: {len(kept)} episodes, {sum(r.num_frames for r in kept)} frames, "
        f"{sum(r.success for r in kept)} successes"
    )
    summary = aggregate(Path(cfg.data), finished_batches(out), out / DATASET)
    log(
        f"dataset: {out / DATASET} ({summary['base_episodes']} base + {summary['dagger_episodes']} "
        f"rollout episodes, {summary['frames']} frames)"
    )
    return summary


def _argv_of(cfg: DaggerConfig) -> list[str]:
    skip = {"workers", "shard", "num_shards", "progress", "aggregate"}
    out = []
    for k, v in asdict(cfg).items():
        if k in skip or v is None:
            continue
        if isinstance(v, list):
            v = "[" + ",".join(map(str, v)) + "]"
        elif isinstance(v, bool):
            v = str(v).lower()
        out.append(f"{k}={v}")
    return out


def main(argv: list[str] | None = None) -> int:
    from usim.collect.config import ConfigError as CollectConfigError

    try:
        cfg = parse_overrides(DaggerConfig, sys.argv[1:] if argv is None else argv)
        run(cfg, log=lambda s: print(s, file=sys.stderr, flush=True))
    except (ConfigError, CollectConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
