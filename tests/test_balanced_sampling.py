"""data.balance_by: every group of episodes (task, category) drawn equally often, reproducibly."""

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from u0.testing import FAST_TRAIN, compose_recipe, write_synthetic_dataset
from u0.training.data import (
    BalancedEpochSampler,
    DatasetError,
    balance_weights,
    frame_groups,
    open_dataset,
    split_stats,
)
from u0.training.loop import build_policy, make_sampler, train

FAST = [*FAST_TRAIN, "eval.enabled=false"]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    # episodes cycle through the four categories (u0.testing): train 0..5 hold navigation and grasping
    # twice, transport and tracking once; episode 6 is the test split
    root = tmp_path_factory.mktemp("baldata") / "usim"
    return write_synthetic_dataset(root, num_episodes=7, episode_length=12, image_size=32, test_episodes=(6,))


def test_group_masses_follow_the_power():
    groups = ["nav"] * 90 + ["grasp"] * 10
    for power, nav_mass in [(1.0, 0.5), (0.0, 0.9), (0.5, 90**0.5 / (90**0.5 + 10**0.5))]:
        w = balance_weights(groups, power)
        assert w.sum() == pytest.approx(1.0)
        assert w[:90].sum() == pytest.approx(nav_mass)
        assert np.ptp(w[:90]) == 0 and np.ptp(w[90:]) == 0  # uniform within a group
    with pytest.raises(ValueError, match=r"balance_power must be in \[0, 1\]"):
        balance_weights(groups, 1.5)
    # a group weight multiplies the balanced mass: nav 3 : grasp 1
    w = balance_weights(groups, 1.0, {"nav": 3})
    assert w[:90].sum() == pytest.approx(0.75) and np.ptp(w[:90]) == 0
    with pytest.raises(ValueError, match=r"the groups are \['grasp', 'nav'\]"):
        balance_weights(groups, 1.0, {"navigation": 2})
    with pytest.raises(ValueError, match="weight > 0"):
        balance_weights(groups, 1.0, {"nav": 0})


def test_sampler_draws_the_weights_and_depends_only_on_seed_and_epoch():
    weights = balance_weights(["a"] * 900 + ["b"] * 100, 1.0)
    s = BalancedEpochSampler(weights, seed=3)
    draws = []
    for epoch in range(20):
        s.set_epoch(epoch)
        draws.extend(list(s))
    draws = np.asarray(draws)
    assert len(draws) == 20 * 1000 and len(s) == 1000
    assert abs((draws >= 900).mean() - 0.5) < 0.02  # 10 % of the frames, half of the draws
    s.set_epoch(5)
    again = BalancedEpochSampler(weights, seed=3)
    again.set_epoch(5)
    assert list(s) == list(again)
    again.set_epoch(6)
    assert list(s) != list(again)


def test_frame_groups_read_each_frames_episode_record(dataset):
    cfg = compose_recipe("u0_tiny", [*FAST, f"data.root={dataset}"])
    records = [
        json.loads(line) for line in (dataset / "meta" / "usim_episodes.jsonl").read_text().splitlines()
    ]
    train_eps = json.loads((dataset / "meta" / "split.json").read_text())["train"]
    expected = [str(records[e]["category"]) for e in sorted(train_eps) for _ in range(12)]
    policy = build_policy(OmegaConf.to_container(cfg.policy, resolve=True), split_stats(dataset, "train"))
    ds = open_dataset(dataset, policy, split="train")
    assert frame_groups(ds, dataset, "category") == expected
    with pytest.raises(DatasetError, match="no such field.*its records have"):
        frame_groups(ds, dataset, "no_such_field")
    cfg.data.balance_by = "category"
    sampler = make_sampler(cfg, ds)
    groups = np.asarray(expected)
    assert sorted(expected.count(c) for c in set(expected)) == [12, 12, 24, 24]  # frames per category
    for cat in set(expected):  # yet each category gets a quarter of the draws
        assert sampler.weights[torch.as_tensor(groups == cat)].sum().item() == pytest.approx(
            1 / len(set(expected))
        )
    cfg.data.group_weights = {"navigation": 3}  # from the recipe: 3 of the 6 parts go to navigation
    sampler = make_sampler(cfg, ds)
    assert sampler.weights[torch.as_tensor(groups == "navigation")].sum().item() == pytest.approx(0.5)


def test_balanced_training_resumes_exactly(dataset, tmp_path):
    common = [*FAST, f"data.root={dataset}", "data.balance_by=task_id", "train.steps=4", "train.save_every=2"]
    full = train(compose_recipe("u0_tiny", [*common, f"output_dir={tmp_path / 'full'}"]))
    part_dir = tmp_path / "part"
    train(compose_recipe("u0_tiny", [*common, f"output_dir={part_dir}", "train.stop_at_step=2"]))
    train(compose_recipe("u0_tiny", [*common, f"output_dir={part_dir}", "resume=true"]))
    read = lambda d: [json.loads(x)["loss"] for x in (d / "metrics.jsonl").read_text().splitlines()]  # noqa: E731
    uniform = train(
        compose_recipe(
            "u0_tiny", [*FAST, f"data.root={dataset}", "train.steps=4", f"output_dir={tmp_path / 'u'}"]
        )
    )
    np.testing.assert_allclose(read(part_dir), read(full), rtol=1e-5)
    assert not np.allclose(read(uniform), read(full))  # the balanced draws are not the uniform ones
