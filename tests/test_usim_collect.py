"""usim.collect end to end on the deterministic fake episode source (no simulator needed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usim.collect import ConfigError, collect, episode_plan, parse_overrides
from usim.collect.fake_source import FakeSource
from usim.collect.features import ACTION_NAMES, STATE_NAMES
from usim.collect.jobs import WORK_DIR, Job, all_jobs, load_records, shard_jobs
from usim.collect.writer import to_dataset_frame

ROOT = Path(__file__).resolve().parents[1]
# Two tasks per run keep tests fast: one arm task, one stereo (slot-mapped) task.
SMALL = [
    "preset=usim_mini",
    "source=fake",
    "image_size=32",
    "progress=false",
    "tasks=[FakePickBlue-Factory,FakeGotoCharge]",
]


def _run(out: Path, *extra: str):
    cfg = parse_overrides([*SMALL, f"out={out}", *extra])
    return collect(cfg)


def _episodes(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "meta" / "usim_episodes.jsonl").read_text().splitlines()]


def test_presets_have_the_papers_distribution():
    catalogue = FakeSource().catalogue()
    full = episode_plan(parse_overrides(["preset=usim_full", "source=fake"]), catalogue)
    by_cat: dict[str, int] = {}
    for task, n in full.items():
        by_cat[catalogue[task].category] = by_cat.get(catalogue[task].category, 0) + n
    assert by_cat == {"grasping": 1560, "navigation": 520, "transport": 130, "tracking": 65}
    assert sum(full.values()) == 2275
    assert all(full[t] == 130 for t in full if catalogue[t].category == "grasping")
    mini = episode_plan(parse_overrides(["preset=usim_mini", "source=fake"]), catalogue)
    assert 0.04 < sum(mini.values()) / 2275 < 0.06 and set(mini) == set(full)
    cpu = episode_plan(parse_overrides(["preset=usim_cpu", "source=fake"]), catalogue)
    cpu_cat: dict[str, int] = {}
    for task, n in cpu.items():
        cpu_cat[catalogue[task].category] = cpu_cat.get(catalogue[task].category, 0) + n
    # the paper's category shares (68.6 / 22.9 / 5.7 / 2.9 %) within a percentage point, all twenty tasks
    assert set(cpu) == set(full) and sum(cpu.values()) == 1138
    for cat, n in cpu_cat.items():
        assert abs(n / sum(cpu.values()) - by_cat[cat] / 2275) < 0.01, cat
    smoke_cfg = parse_overrides(["preset=usim_smoke", "source=fake"])
    smoke = episode_plan(smoke_cfg, catalogue)
    assert len(smoke) == 4 and smoke_cfg.max_duration_s is not None


def test_bad_input_lists_valid_choices():
    with pytest.raises(ConfigError, match="usim_full"):
        parse_overrides(["preset=nope"])
    with pytest.raises(ConfigError, match="valid keys"):
        parse_overrides(["preset=usim_mini", "no_such_option=1"])
    with pytest.raises(ConfigError, match="required"):
        parse_overrides(["out=x"])
    with pytest.raises(ConfigError, match="FakePickBlue-Factory"):
        episode_plan(
            parse_overrides(["preset=usim_mini", "source=fake", "tasks=[NoSuchTask]"]),
            FakeSource().catalogue(),
        )
    with pytest.raises(ConfigError, match="shard"):
        parse_overrides(["preset=usim_mini", "shard=2", "num_shards=2"])


def test_shards_partition_the_jobs_and_seeds_never_collide():
    jobs = all_jobs({"A": 50, "B": 7})
    shards = [shard_jobs(jobs, i, 3) for i in range(3)]
    assert sorted(j for s in shards for j in s) == sorted(jobs)
    assert not set(shards[0]) & set(shards[1])
    seeds = [j.seed(a, 0) for j in jobs for a in range(3)]
    assert len(set(seeds)) == len(seeds)
    assert Job("A", 3).seed(0, 0) == Job("A", 3).seed(0, 0) != Job("A", 3).seed(0, 1)


def test_stereo_cameras_go_to_the_ego_and_wrist_slots():
    left, right = np.zeros((4, 4, 3), np.uint8), np.ones((4, 4, 3), np.uint8)
    z = np.zeros(29, np.float32)
    frame = {
        "observation.images.left": left,
        "observation.images.right": right,
        "observation.state": z,
        "action": z[:13],
        "action_executed": z[:13],
        "observation.target_pose": z[:6],
        "task": "t",
    }
    out = to_dataset_frame(frame, "stereo")
    assert out["observation.images.ego"] is left and out["observation.images.wrist"] is right


def test_collect_writes_a_complete_dataset(tmp_path):
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = tmp_path / "ds"
    result = _run(out, "episodes=3", "max_duration_s=2.0", "test_fraction=0.34", "segment_episodes=2")
    assert result.merged and len(result.kept) == 6
    # merged by copy: one file per segment and camera (lerobot's default re-appends every segment to one
    # growing file, quadratic in the segments); the loader pass below decodes every frame across them
    for key in ("observation.images.ego", "observation.images.wrist"):
        assert len(list((out / "videos" / key).rglob("*.mp4"))) == 3, key

    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["fps"] == 10 and info["total_episodes"] == 6
    feats = info["features"]
    assert feats["observation.state"]["names"] == STATE_NAMES and len(STATE_NAMES) == 29
    assert feats["action"]["names"] == ACTION_NAMES == feats["action_executed"]["names"]
    assert feats["observation.target_pose"]["shape"] == [6]
    assert feats["observation.images.ego"]["info"]["video.codec"] == "h264"

    modality = json.loads((out / "meta" / "modality.json").read_text())
    assert modality["state"]["pwm"] == {"start": 5, "end": 13}
    assert modality["action"]["joint_pos"] == {"start": 0, "end": 5}
    assert modality["video"]["ego"]["original_key"] == "observation.images.ego"
    assert modality["usim"]["camera_slots"]["stereo"] == {"ego": "left", "wrist": "right"}

    rows = _episodes(out)
    assert [r["episode_index"] for r in rows] == list(range(6))
    assert {(r["task_id"], r["index"]) for r in rows} == {(t, i) for t in SMALL_TASKS for i in range(3)}
    split = json.loads((out / "meta" / "split.json").read_text())
    assert sorted(split["train"] + split["test"]) == list(range(6))
    for task in SMALL_TASKS:  # 1 of 3 per task in test, as test_fraction asks
        assert sum(rows[i]["task_id"] == task for i in split["test"]) == 1
    card = (out / "README.md").read_text()
    assert "| Category | Total frames | Episodes | Average duration |" in card and "| Grasping |" in card

    ds = LeRobotDataset("usim/usim", root=out, delta_timestamps={"action": [k / 10 for k in range(16)]})
    assert ds.num_frames == sum(r["num_frames"] for r in rows)
    item = ds[0]
    assert item["action"].shape == (16, 13) and item["observation.images.ego"].shape == (3, 32, 32)
    assert item["task"] == rows[0]["instruction"]
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2, shuffle=False)
    pads = torch.cat([b["action_is_pad"] for b in loader])
    ends = np.cumsum([r["num_frames"] for r in rows]) - 1
    assert pads.shape == (ds.num_frames, 16)
    assert pads[ends].all(dim=0)[1:].all() and not pads[ends][:, 0].any()  # the last frame pads 1..15
    assert not pads[0].any()


SMALL_TASKS = ("FakePickBlue-Factory", "FakeGotoCharge")


def test_output_folder_guards(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "something.txt").write_text("x")
    with pytest.raises(ConfigError, match="overwrite=true"):
        _run(foreign, "episodes=1", "max_duration_s=0.5")

    out = tmp_path / "ds"
    _run(out, "episodes=1", "max_duration_s=0.5")
    again = _run(out, "episodes=1", "max_duration_s=0.5")  # same command: a no-op
    assert again.merged and again.frames_per_s == 0.0
    with pytest.raises(ConfigError, match="resume=true"):
        _run(out, "episodes=1", "max_duration_s=0.5", "seed_base=7")
    with pytest.raises(ConfigError, match="image_size"):
        _run(out, "episodes=1", "max_duration_s=0.5", "image_size=48", "resume=true")
    fresh = _run(out, "episodes=1", "max_duration_s=0.5", "seed_base=7", "overwrite=true")
    assert fresh.merged and len(_episodes(out)) == 2 and _episodes(out)[0]["seed"] != _run_seed0()


def _run_seed0() -> int:
    return Job(SMALL_TASKS[0], 0).seed(0, 0)


def test_resume_after_a_hard_kill_loses_and_duplicates_nothing(tmp_path):
    out = tmp_path / "ds"
    args = [*SMALL, f"out={out}", "episodes=3", "max_duration_s=1.0", "segment_episodes=2"]
    env = {**os.environ, "USIM_FAKE_CRASH_AT": "4"}  # dies mid-episode 4: segment 1 committed, 2 not
    killed = subprocess.run(
        [sys.executable, "-m", "usim.collect", *args], env=env, cwd=ROOT, capture_output=True, timeout=120
    )
    assert killed.returncode == 137
    assert len(load_records(out / WORK_DIR)) == 2
    assert not (out / "meta").exists()
    result = collect(parse_overrides(args))
    assert result.merged
    rows = _episodes(out)
    assert sorted((r["task_id"], r["index"]) for r in rows) == sorted(
        (t, i) for t in SMALL_TASKS for i in range(3)
    )
    # the resumed dataset equals an uninterrupted one, episode by episode
    ref = tmp_path / "ref"
    collect(parse_overrides([*SMALL, f"out={ref}", "episodes=3", "max_duration_s=1.0"]))
    assert _state_by_job(out) == _state_by_job(ref)


def _state_by_job(out: Path) -> dict:
    import pandas as pd

    rows = {r["episode_index"]: (r["task_id"], r["index"]) for r in _episodes(out)}
    data = pd.concat(pd.read_parquet(p) for p in sorted((out / "data").rglob("*.parquet")))
    return {
        rows[e]: np.round(np.stack(g["observation.state"].to_numpy()), 5).tobytes()
        for e, g in data.groupby("episode_index")
    }


@pytest.mark.parametrize("streaming", [False, True])
def test_failed_episodes_are_dropped_retried_and_counted(tmp_path, monkeypatch, streaming):
    monkeypatch.setenv("USIM_FAKE_FAIL_SEEDS_MOD", "2")  # about half of all seeds fail
    out = tmp_path / "ds"
    # 0.5 s caps keep the runs short; a dropped episode's staged frames must not leak into the next one
    result = _run(out, "episodes=4", "max_duration_s=0.5", "max_attempts=3", f"streaming={streaming}")
    dropped = [r for r in result.records if not r.kept]
    assert dropped and all(r.failure == "expert_failed" for r in dropped)
    rows = _episodes(out)
    assert rows and all(r["failure"] in (None, "cut_short") for r in rows)  # cut by max_duration_s: kept
    assert all(r["seed"] % 2 == 1 for r in rows)
    assert any(r["attempt"] > 0 for r in rows)  # a dropped attempt was retried with a fresh seed
    assert "expert_failed" in (out / "README.md").read_text()

    kept = tmp_path / "kept"
    result = _run(kept, "episodes=4", "max_duration_s=0.5", "keep_failures=true")
    rows = _episodes(kept)
    assert len(rows) == 8 and all(r["attempt"] == 0 for r in rows)
    assert {r["failure"] for r in rows if r["seed"] % 2 == 0} == {"expert_failed"}


def test_write_error_leaves_nothing_half_written(tmp_path, monkeypatch):
    from usim.collect import writer
    from usim.collect.worker import WriteError

    calls = {"n": 0}
    real_save = writer.SegmentWriter.save_episode

    def failing_save(self, record):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        real_save(self, record)

    monkeypatch.setattr(writer.SegmentWriter, "save_episode", failing_save)
    out = tmp_path / "ds"
    with pytest.raises(WriteError, match="No space left on device"):
        _run(out, "episodes=2", "max_duration_s=0.5", "segment_episodes=2")
    segments = out / WORK_DIR / "shard-000-of-001" / "segments"
    dirs = [p for p in segments.iterdir() if p.is_dir()]
    assert all((segments / f"{d.name}.json").exists() for d in dirs)  # only committed segments remain
    monkeypatch.setattr(writer.SegmentWriter, "save_episode", real_save)
    result = _run(out, "episodes=2", "max_duration_s=0.5", "segment_episodes=2")
    assert result.merged and len(_episodes(out)) == 4


@pytest.mark.slow  # spawned workers import torch + lerobot afresh: ~25 s on the shared 2-core machine
def test_two_spawned_workers_and_two_shards_merge_into_one_dataset(tmp_path):
    out = tmp_path / "ds"
    base = ["episodes=3", "max_duration_s=0.5", "segment_episodes=2", "num_shards=2"]
    first = _run(out, *base, "shard=0", "workers=2")
    assert not first.merged and first.done == 3  # shard 0 holds 3 of the 6 jobs; merge waits for shard 1
    second = _run(out, *base, "shard=1")
    assert second.merged
    rows = _episodes(out)
    assert sorted((r["task_id"], r["index"]) for r in rows) == sorted(
        (t, i) for t in SMALL_TASKS for i in range(3)
    )
    assert len({r["seed"] for r in rows}) == 6


def test_command_line_errors_are_clear(tmp_path, capsys):
    from usim.collect.runner import main

    assert main(["preset=usim_huge", f"out={tmp_path}/x"]) == 2
    assert "valid: ['usim_cpu', 'usim_full', 'usim_mini', 'usim_smoke']" in capsys.readouterr().err
    assert main([*SMALL, f"out={tmp_path}/x", "tasks=[Nope]"]) == 2
    assert "unknown task(s) ['Nope']" in capsys.readouterr().err and not (tmp_path / "x").exists()
    assert main(["--help"]) == 0 and "usim_smoke" in capsys.readouterr().out


def test_an_interrupted_merge_is_redone_from_the_intact_segments(tmp_path, monkeypatch):
    import lerobot.datasets.aggregate as aggregate

    from usim.collect.worker import WriteError

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    out = tmp_path / "ds"
    with monkeypatch.context() as m:
        m.setattr(aggregate, "aggregate_datasets", full_disk)
        with pytest.raises(WriteError, match="segments are intact"):
            _run(out, "episodes=2", "max_duration_s=0.5")
    assert not (out / "meta").exists() and len(load_records(out / WORK_DIR)) == 4
    result = _run(out, "episodes=2", "max_duration_s=0.5")  # nothing re-collected, only merged
    assert result.merged and result.frames_this_run == 0 and len(_episodes(out)) == 4


def test_resume_true_extends_a_collection_kept_in_segments(tmp_path):
    out = tmp_path / "ds"
    _run(out, "episodes=1", "max_duration_s=0.5", "keep_shards=true")
    first = {(r["task_id"], r["index"]): r["seed"] for r in _episodes(out)}
    with pytest.raises(ConfigError, match="resume=true"):
        _run(out, "episodes=2", "max_duration_s=0.5", "keep_shards=true")
    result = _run(out, "episodes=2", "max_duration_s=0.5", "keep_shards=true", "resume=true")
    assert result.merged and result.frames_this_run == 2 * 5  # only the two new episodes were collected
    rows = {(r["task_id"], r["index"]): r["seed"] for r in _episodes(out)}
    assert len(rows) == 4 and all(rows[k] == v for k, v in first.items())
    with pytest.raises(ConfigError, match="not remove"):
        _run(out, "episodes=1", "max_duration_s=0.5", "resume=true")
