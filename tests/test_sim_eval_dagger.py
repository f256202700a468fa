"""sim_eval.dagger on the real simulator: a tiny U0 drives, the expert labels, the aggregate trains.

The labels and the applied commands are checked against the outside: the recorded executed commands are
replayed from the seed in a fresh env, and a separately built expert must give the recorded label at every
replayed state; with ``beta=1`` the rollout must be usim.collect's own noise-free expert episode.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

usim = pytest.importorskip("usim")

from sim_eval.config import ConfigError  # noqa: E402
from sim_eval.dagger import DaggerConfig, run  # noqa: E402
from sim_eval.testing import tiny_u0_checkpoint  # noqa: E402
from usim.collect import collect, parse_overrides  # noqa: E402
from usim.experts import make_expert  # noqa: E402

TASK = "GotoPoint-TestBasin"
SIZE = 32
SECONDS = 1.5


def _frames(root, episode: int) -> pd.DataFrame:
    data = pd.concat(pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet")))
    return data[data["episode_index"] == episode].sort_values("frame_index")


def _stack(frames: pd.DataFrame, key: str) -> np.ndarray:
    return np.stack(frames[key].to_numpy())


def _records(root) -> list[dict]:
    return [json.loads(x) for x in (root / "meta" / "usim_episodes.jsonl").read_text().splitlines() if x]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dagger")
    base = tmp / "expert"
    args = [f"tasks=[{TASK}]", "episodes=2", f"max_duration_s={SECONDS}", f"image_size={SIZE}"]
    args += ["test_fraction=0.5", f"out={base}", "progress=false"]
    collect(parse_overrides(["preset=usim_mini", *args]))
    ckpt = tmp / "ckpt"
    tiny_u0_checkpoint(ckpt)
    common = dict(
        policy=str(ckpt), data=str(base), out=str(tmp / "dagger"), tasks=[TASK], image_size=SIZE,
        max_duration_s=SECONDS, progress=False, execute_steps=4,
    )  # fmt: skip
    run(DaggerConfig(**common, batch="policy", beta=0.0, episodes=2, workers=2))  # one process a shard
    summary = run(DaggerConfig(**common, batch="expert", beta=1.0, episodes=1, seed_base=2))
    return {"tmp": tmp, "base": base, "out": tmp / "dagger", "summary": summary, "common": common}


def test_aggregate_keeps_the_expert_split_and_adds_rollouts_to_train(made):
    ds, base = made["out"] / "dataset", made["base"]
    assert made["summary"]["base_episodes"] == 2
    assert made["summary"]["batches"] == {"expert": 1, "policy": 2}
    split, base_split = (json.loads((r / "meta" / "split.json").read_text()) for r in (ds, base))
    assert split["test"] == base_split["test"] and len(split["test"]) == 1
    assert split["train"] == sorted([*base_split["train"], 2, 3, 4])
    rows = _records(ds)
    assert [r["episode_index"] for r in rows] == [0, 1, 2, 3, 4]
    assert [r["origin"] for r in rows] == ["expert", "expert", "dagger", "dagger", "dagger"]
    assert [r["batch"] for r in rows[2:]] == ["expert", "policy", "policy"]
    # the expert's episodes are the base dataset's, frame for frame
    for ep in (0, 1):
        np.testing.assert_array_equal(
            _stack(_frames(ds, ep), "observation.state"), _stack(_frames(base, ep), "observation.state")
        )
    # and train.py's reader opens it: every train frame, the rollouts included
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    opened = LeRobotDataset("usim/usim", root=ds)
    assert opened.num_episodes == 5 and opened.num_frames == 5 * int(SECONDS * 10)


def test_policy_rollout_labels_are_the_experts_along_the_applied_commands(made):
    ds = made["out"] / "dataset"
    for row in _records(ds)[3:]:  # batch "policy", beta = 0: the tiny policy drove every step
        frames = _frames(ds, row["episode_index"])
        states, labels = _stack(frames, "observation.state"), _stack(frames, "action")
        executed = _stack(frames, "action_executed")
        assert np.abs(labels - executed).max() > 1e-3, "the policy's commands, not the expert's, were applied"
        env = usim.make(TASK, image_size=SIZE, render_mode=None, cameras=False)
        obs, info = env.reset(seed=row["seed"])
        expert = make_expert(env, noise=False, seed=row["seed"])
        expert.reset(obs, info)
        for t in range(len(frames)):
            np.testing.assert_allclose(obs["observation.state"], states[t], atol=1e-4, err_msg=f"state {t}")
            label, _ = expert.act(obs, info)
            np.testing.assert_allclose(label, labels[t], atol=1e-5, err_msg=f"label {t}")
            obs, _, _, _, info = env.step(executed[t])
        env.close()


def test_beta_one_is_the_noise_free_expert_collection(made):
    ds, tmp = made["out"] / "dataset", made["tmp"]
    row = _records(ds)[2]
    ref = tmp / "noise_free"
    args = [f"tasks=[{TASK}]", "episodes=1", f"max_duration_s={SECONDS}", f"image_size={SIZE}", "seed_base=2"]
    collect(parse_overrides(["preset=usim_mini", *args, "noise=false", f"out={ref}", "progress=false"]))
    assert _records(ref)[0]["seed"] == row["seed"]
    mine, theirs = _frames(ds, row["episode_index"]), _frames(ref, 0)
    for key in ("observation.state", "action", "action_executed"):
        np.testing.assert_allclose(_stack(mine, key), _stack(theirs, key), atol=1e-6, err_msg=key)


def test_rerun_resumes_and_another_policy_needs_another_batch(made, tmp_path):
    again = run(DaggerConfig(**made["common"], batch="policy", beta=0.0, episodes=2))
    assert again["dagger_episodes"] == 3  # nothing re-collected, the same aggregate
    other = tmp_path / "other"
    tiny_u0_checkpoint(other)
    with pytest.raises(ConfigError, match="another batch"):
        run(DaggerConfig(**{**made["common"], "policy": str(other)}, batch="policy", beta=0.0, episodes=2))


@pytest.mark.parametrize(
    ("change", "message"),
    [({"beta": 1.5}, "beta"), ({"seed_base": 0}, "seed_base=0"), ({"policy": "/nonexistent"}, "checkpoint")],
)
def test_bad_input_is_refused_before_anything_runs(made, change, message):
    with pytest.raises(ConfigError, match=message):
        run(DaggerConfig(**{**made["common"], **change}, batch="bad"))
    assert not (made["out"] / "bad").exists()
