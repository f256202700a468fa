"""``policy=lerobot:<folder>``: lerobot policies through sim_eval's loader, loops and metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("lerobot")

from lerobot_env_usim import FeatureMismatchError  # noqa: E402
from lerobot_env_usim.testing import tiny_act_folder  # noqa: E402
from sim_eval.config import ConfigError  # noqa: E402
from sim_eval.policies import build_policy, policy_name  # noqa: E402


@pytest.fixture(scope="module")
def act_folder(tmp_path_factory):
    return tiny_act_folder(
        tmp_path_factory.mktemp("act") / "run" / "checkpoints" / "last" / "pretrained_model"
    )


def test_loads_through_lerobots_factory_and_acts_like_lerobot(act_folder):
    import torch
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    import usim

    policy = build_policy(f"lerobot:{act_folder}")
    assert policy.control_mode == "receding" and policy.lerobot_type == "act"
    assert policy_name(f"lerobot:{act_folder}") == "lerobot_act_run"
    env = usim.make("GotoChargeStation", image_size=32, render_mode=None)
    obs, _ = env.reset(seed=5)
    env.close()
    policy.reset()
    ours = [policy.predict_action_chunk(obs) for _ in range(2)]
    assert ours[0].shape == (1, 13) and np.isfinite(ours[0]).all()
    # the same policy driven by hand the lerobot way: left -> ego, right -> wrist, CHW float in [0, 1]
    ref = ACTPolicy.from_pretrained(str(act_folder)).eval()
    pre, post = make_pre_post_processors(ref.config, pretrained_path=str(act_folder))
    batch = {
        "observation.images.ego": torch.from_numpy(obs["observation.images.left"]).permute(2, 0, 1)[None]
        / 255.0,
        "observation.images.wrist": torch.from_numpy(obs["observation.images.right"]).permute(2, 0, 1)[None]
        / 255.0,
        "observation.state": torch.from_numpy(obs["observation.state"])[None],
        "task": [obs["task"]],
    }
    ref.reset()
    for k in range(2):
        with torch.inference_mode():
            expected = post(ref.select_action(pre(dict(batch)))).numpy()
        np.testing.assert_allclose(ours[k], expected, atol=1e-5)


def test_mismatched_policies_are_named(tmp_path, act_folder):
    with pytest.raises(FeatureMismatchError, match=r"observation.state.*\(14,\)"):
        build_policy(f"lerobot:{tiny_act_folder(tmp_path / 'state14', state_dim=14)}")
    with pytest.raises(FeatureMismatchError, match="observation.images.top"):
        build_policy(f"lerobot:{tiny_act_folder(tmp_path / 'top', cameras=('top',))}")
    policy = build_policy(f"lerobot:{act_folder}")
    obs = {
        "observation.images.left": np.zeros((48, 48, 3), np.uint8),
        "observation.images.right": np.zeros((48, 48, 3), np.uint8),
        "observation.state": np.zeros(29, np.float32),
        "task": "x",
    }
    with pytest.raises(FeatureMismatchError, match="image_size=32"):
        policy.predict_action_chunk(obs)
    with pytest.raises(ConfigError, match="pretrained_model"):
        build_policy(f"lerobot:{tmp_path / 'nothing'}")


def test_sim_eval_scores_a_lerobot_policy(tmp_path, act_folder):
    from sim_eval.runner import main

    out = tmp_path / "res"
    args = [f"policy=lerobot:{act_folder}", "tasks=GotoChargeStation", "trials=2", "max_steps=6"]
    assert main([*args, "env.image_size=32", "videos=0", f"out={out}"]) == 0
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["steps"] == 6 and r["inferences"] == 6 for r in rows)
    assert all(r["failure"] == "max_steps" and not r["success"] for r in rows)


def test_offline_ape_of_a_lerobot_policy_matches_a_hand_computation(tmp_path):
    """sim_eval.offline on ``lerobot:<folder>``: u0's APE over the ACT chunks that lerobot's own
    processors and ``predict_action_chunk`` give for each test frame, labels normalised with the train
    episodes' min-max taken from the raw episodes."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    from sim_eval.offline import main as offline_main
    from u0.testing import make_episode, write_synthetic_dataset

    root = write_synthetic_dataset(tmp_path / "ds", 4, episode_length=12, image_size=16, test_episodes=(2, 3))
    folder = tiny_act_folder(tmp_path / "act" / "pretrained_model", image_size=16)
    assert offline_main([f"policy=lerobot:{folder}", f"data.root={root}", f"out={tmp_path / 'o'}"]) == 0
    res = json.loads((tmp_path / "o" / "offline.json").read_text())

    ref = ACTPolicy.from_pretrained(str(folder)).eval()
    pre, post = make_pre_post_processors(ref.config, pretrained_path=str(folder))
    frames = LeRobotDataset("usim/ds", root=root, episodes=[2, 3])
    train = np.concatenate([make_episode(e, 12, 16).action for e in (0, 1)])
    lo, hi = train.min(0), train.max(0)
    centre, scale = (hi + lo) / 2, np.where((hi - lo) / 2 < 1e-6, 1, (hi - lo) / 2)
    chunk, per_cat, first_cat = 4, {}, {}
    for i in range(len(frames)):
        f = frames[i]
        batch = {
            k: f[k][None] for k in ("observation.images.ego", "observation.images.wrist", "observation.state")
        }
        with torch.inference_mode():
            pred = post(ref.predict_action_chunk(pre({**batch, "task": [f["task"]]})))[0].numpy()
        ep = make_episode(int(f["episode_index"]), 12, 16)
        t = int(f["frame_index"])
        label = ep.action[t : t + chunk]  # steps past the episode's end are padding: not scored
        err = (((pred[: len(label)] - centre) / scale - (label - centre) / scale) ** 2).mean(-1)
        per_cat.setdefault(ep.category, []).append(err.mean())
        first_cat.setdefault(ep.category, []).append(err[0])
    for cat, vals in per_cat.items():
        assert res["by_category"][cat]["ape"] == pytest.approx(np.mean(vals), rel=1e-4)
        assert res["by_category"][cat]["ape_first_action"] == pytest.approx(np.mean(first_cat[cat]), rel=1e-4)
    assert res["horizon"] == chunk and res["frames"] == 24 and not res["has_cap"]
