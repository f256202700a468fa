"""usim.collect on the real simulator and expert (short episodes of the core's GotoPoint-TestBasin task)."""

from __future__ import annotations

import json

import numpy as np
import pytest

usim = pytest.importorskip("usim")
experts = pytest.importorskip("usim.experts")
if not hasattr(experts, "make_expert"):
    pytest.skip("usim.experts.make_expert is not available yet", allow_module_level=True)

from usim.collect import collect, parse_overrides  # noqa: E402

TASK = "GotoPoint-TestBasin"


def test_real_episode_is_recorded_and_replays_from_its_seed(tmp_path):
    import pandas as pd

    out = tmp_path / "ds"
    args = ["preset=usim_mini", f"tasks=[{TASK}]", "episodes=2", "max_duration_s=2.0", "image_size=48"]
    result = collect(parse_overrides([*args, f"out={out}", "progress=false"]))
    assert result.merged and len(result.kept) == 2
    rows = [json.loads(line) for line in (out / "meta" / "usim_episodes.jsonl").read_text().splitlines()]
    # the second episode ran in the env the first one used: replay it in a fresh env (reset determinism)
    row = rows[1]
    assert row["task_id"] == TASK and row["robot"] == "stereo" and row["num_frames"] == 20
    assert row["failure"] in (None, "cut_short") and row["shortest_path_length"] > 0

    data = pd.read_parquet(next((out / "data").rglob("*.parquet")))
    data = data[data["episode_index"] == 1]
    states = np.stack(data["observation.state"].to_numpy())
    executed = np.stack(data["action_executed"].to_numpy())
    targets = np.stack(data["observation.target_pose"].to_numpy())
    assert states.shape == (20, 29) and executed.shape == (20, 13) and np.abs(executed).max() <= 1.0

    # Frame t = observation at t + the command applied from t: replaying action_executed from the seed
    # in a fresh env reproduces the recorded states and CAP targets.
    env = usim.make(TASK, image_size=48, render_mode=None, cameras=False)
    obs, info = env.reset(seed=row["seed"])
    for t in range(20):
        np.testing.assert_allclose(obs["observation.state"], states[t], atol=1e-4, err_msg=f"state at {t}")
        np.testing.assert_allclose(info["target_pose"], targets[t], atol=1e-4, err_msg=f"target at {t}")
        obs, _, _, _, info = env.step(executed[t])
    env.close()


def test_presets_resolve_against_the_registered_paper_tasks():
    from usim.collect import episode_plan
    from usim.collect.usim_source import UsimSource

    catalogue = UsimSource().catalogue()
    if sum(t.in_presets for t in catalogue.values()) < 20:
        pytest.skip("the twenty paper tasks are not all registered yet")
    plan = episode_plan(parse_overrides(["preset=usim_full"]), catalogue)
    assert sum(plan.values()) == 2275 and len(plan) == 20 and TASK not in plan
    per_cat: dict[str, int] = {}
    for task, n in plan.items():
        per_cat[catalogue[task].category] = per_cat.get(catalogue[task].category, 0) + n
    assert per_cat == {"grasping": 1560, "navigation": 520, "transport": 130, "tracking": 65}


@pytest.mark.slow  # builds four scenes in two spawned workers: ~1.5 min on the shared machine
def test_smoke_preset_with_two_workers_on_the_real_tasks(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "smoke"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    cmd = [
        sys.executable,
        "-m",
        "usim.collect",
        "preset=usim_smoke",
        f"out={out}",
        "workers=2",
        "progress=false",
    ]
    done = subprocess.run(
        cmd, env=env, cwd=Path(__file__).resolve().parents[1], capture_output=True, timeout=600
    )
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    rows = [json.loads(line) for line in (out / "meta" / "usim_episodes.jsonl").read_text().splitlines()]
    assert sorted(r["category"] for r in rows) == ["grasping", "navigation", "tracking", "transport"]
    assert all(1 <= r["num_frames"] <= 30 for r in rows)  # capped at 3 s (an episode may end sooner)
    assert "| Grasping |" in (out / "README.md").read_text()
