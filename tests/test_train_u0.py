"""train.py's loop on a synthetic USIM dataset: run folder, exact resume, NaN stop, bad input."""

import json

import numpy as np
import pytest
import torch

from u0 import load_policy, registry
from u0.policy import U0Config, U0Policy
from u0.testing import FAST_TRAIN, compose_recipe, write_synthetic_dataset
from u0.training.loop import NonFiniteLossError, train

FAST = [*FAST_TRAIN, "eval.batch_size=16"]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("u0data") / "usim"
    return write_synthetic_dataset(root, num_episodes=3, episode_length=16, image_size=32, test_episodes=(2,))


def _run(dataset, out, *overrides, recipe="u0_tiny"):
    cfg = compose_recipe(recipe, [*FAST, f"data.root={dataset}", f"output_dir={out}", *overrides])
    return train(cfg)


def _metrics(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_train_writes_run_folder_checkpoints_and_ape(dataset, tmp_path):
    run = _run(dataset, tmp_path / "run", "train.steps=4", "train.save_every=2")
    assert (run / "config.yaml").is_file()
    assert [m["step"] for m in _metrics(run)] == [1, 2, 3, 4]
    ckpts = run / "checkpoints"
    assert (ckpts / "last").read_text() == "step_000004"
    assert sorted(p.name for p in ckpts.iterdir() if p.is_dir()) == ["step_000002", "step_000004"]
    policy = load_policy(run / "pretrained_model")
    assert policy.recipe["name"] == "u0_tiny" and policy.recipe["train"]["steps"] == 4
    # the checkpoint's normaliser is fitted on the train split (episodes 0, 1) only, never the test one
    from u0.testing import make_episode

    raw = np.concatenate([make_episode(e, 16, 32).action for e in (0, 1)])
    lo, hi = raw.min(0), raw.max(0)
    np.testing.assert_allclose(policy.normalizer.action__offset.numpy(), (hi + lo) / 2, atol=1e-5)
    ape = json.loads((run / "ape.json").read_text())
    assert ape["split"] == "test" and set(ape["per_category"]) == {"transport"}  # episode 2's category
    assert ape["frames"]["transport"] == 16 and np.isfinite(ape["overall"])
    table = (run / "ape.md").read_text()
    assert "| Model | Setting | Navigation | Grasping | Transport | Tracking | Overall |" in table


def test_resume_reproduces_uninterrupted_loss_curve(dataset, tmp_path):
    full = _run(dataset, tmp_path / "full", "train.steps=6", "train.save_every=3", "eval.enabled=false")
    part = _run(
        dataset,
        tmp_path / "part",
        "train.steps=6",
        "train.save_every=3",
        "train.stop_at_step=3",
        "eval.enabled=false",
    )
    assert [m["step"] for m in _metrics(part)] == [1, 2, 3]
    assert not (part / "pretrained_model").exists()
    _run(
        dataset, tmp_path / "part", "train.steps=6", "train.save_every=3", "resume=true", "eval.enabled=false"
    )
    a, b = _metrics(full), _metrics(part)
    assert [m["step"] for m in b] == [1, 2, 3, 4, 5, 6]
    np.testing.assert_allclose([m["loss"] for m in b], [m["loss"] for m in a], rtol=1e-5)
    np.testing.assert_allclose([m["lr"] for m in b], [m["lr"] for m in a], rtol=1e-9)


def test_resume_without_checkpoint_is_an_error(dataset, tmp_path):
    with pytest.raises(FileNotFoundError, match="no complete checkpoint"):
        _run(dataset, tmp_path / "empty", "resume=true")


class _NanAtStep3(U0Policy):
    registry_name = "test_nan_at_step3"
    config_class = U0Config
    calls = 0

    def forward(self, batch):
        loss, logs = super().forward(batch)
        type(self).calls += 1
        return (loss * float("nan"), logs) if type(self).calls >= 3 else (loss, logs)


def test_nan_loss_stops_with_step_and_keeps_last_good_checkpoint(dataset, tmp_path):
    if "test_nan_at_step3" not in registry.available("policy"):
        registry.register("policy", "test_nan_at_step3")(_NanAtStep3)
    _NanAtStep3.calls = 0
    out = tmp_path / "nan"
    with pytest.raises(NonFiniteLossError, match=r"step 3.*step_000002"):
        _run(dataset, out, "policy.kind=test_nan_at_step3", "train.steps=5", "train.save_every=2")
    assert (out / "checkpoints" / "last").read_text() == "step_000002"
    assert json.loads((out / "FAILED.json").read_text())["step"] == 3
    assert load_policy(out / "checkpoints" / "step_000002" / "pretrained_model") is not None


def test_missing_feature_is_named(tmp_path):
    root = write_synthetic_dataset(
        tmp_path / "no_target", num_episodes=2, episode_length=8, drop_features=("observation.target_pose",)
    )
    with pytest.raises(KeyError, match="observation.target_pose"):
        _run(root, tmp_path / "run", "train.steps=1")


def test_unknown_recipe_lists_the_valid_ones():
    with pytest.raises(Exception) as err:
        compose_recipe("u0_huge")
    for name in ("u0_full", "u0_no_cap", "u0_tiny", "u0_tiny_no_cap"):
        assert name in str(err.value)


def test_unknown_policy_kind_lists_registered(dataset, tmp_path):
    with pytest.raises(KeyError, match="u0"):
        _run(dataset, tmp_path / "run", "policy.kind=u1", "train.steps=1")


def test_cap_error_falls_and_no_cap_has_no_cap_loss(dataset, tmp_path):
    # the synthetic CAP target is coded in the images' colours, which the recipe's colour jitter changes;
    # 60 steps: the CAP pools over the whole chat-template sequence (~200 tokens, 32 of them image tokens)
    run = _run(
        dataset,
        tmp_path / "cap",
        "train.steps=60",
        "train.lr=1e-3",
        "eval.enabled=false",
        "train.augment.enabled=false",
    )
    cap = [m["cap_loss"] for m in _metrics(run)]
    assert np.mean(cap[-5:]) < 0.7 * np.mean(cap[:5]), cap
    run = _run(dataset, tmp_path / "nocap", "train.steps=2", "eval.enabled=false", recipe="u0_tiny_no_cap")
    assert all("cap_loss" not in m for m in _metrics(run))


def test_ema_checkpoint_holds_ema_weights_and_resumes(dataset, tmp_path):
    from safetensors.torch import load_file

    out = tmp_path / "ema"
    common = ["train.steps=4", "train.save_every=2", "train.ema=0.5", "eval.enabled=false", "train.lr=1e-2"]
    _run(dataset, out, *common, "train.stop_at_step=2")
    ckpt = out / "checkpoints" / "step_000002"
    state = load_file(str(ckpt / "training_state.safetensors"))
    ema = load_file(str(ckpt / "pretrained_model" / "model.safetensors"))
    key = "action_expert.model.proj_out_2.weight"
    assert not torch.equal(state[f"model.{key}"], ema[key])  # raw and EMA weights are both kept
    _run(dataset, out, *common, "resume=true")
    assert [m["step"] for m in _metrics(out)] == [1, 2, 3, 4]
    assert load_policy(out / "pretrained_model") is not None


def test_bf16_autocast_path_runs_on_cpu(dataset, tmp_path):
    from accelerate.state import AcceleratorState

    AcceleratorState._reset_state(reset_partial_state=True)  # accelerate's state is one per process
    try:
        run = _run(
            dataset, tmp_path / "bf16", "train.steps=2", "train.mixed_precision=bf16", "eval.enabled=false"
        )
    finally:
        AcceleratorState._reset_state(reset_partial_state=True)
    assert all(np.isfinite(m["loss"]) for m in _metrics(run))


def test_recipes_compose_with_their_parts():
    full, no_cap = compose_recipe("u0_full"), compose_recipe("u0_no_cap")
    assert full.name == "u0_full" and no_cap.name == "u0_no_cap"
    assert full.train.batch_size == 256 and full.train.steps == 50000 and full.train.mixed_precision == "bf16"
    assert full.policy.head.name == "cap" and no_cap.policy.head is None
    assert no_cap.policy.backbone.name == "eagle2_5" and no_cap.train.steps == 50000
    assert compose_recipe("u0_tiny_no_cap").policy.head is None
    assert compose_recipe("u0_tiny", ["train.steps=7"]).train.steps == 7


def test_empty_test_split_skips_ape_and_names_the_split(tmp_path):
    """A collection too small for a test episode still trains; opening the empty split names it."""
    from u0.training.data import EmptySplitError, open_dataset

    root = write_synthetic_dataset(
        tmp_path / "data", num_episodes=2, episode_length=16, image_size=32, test_episodes=()
    )
    assert json.loads((root / "meta" / "split.json").read_text())["test"] == []
    run_dir = _run(root, tmp_path / "run", "train.steps=2", "train.save_every=2")
    assert (run_dir / "pretrained_model" / "model.safetensors").exists()
    assert "skipped" in (run_dir / "ape.md").read_text()
    policy = U0Policy.from_pretrained(run_dir / "pretrained_model")
    with pytest.raises(EmptySplitError, match="'test'"):
        open_dataset(root, policy, split="test")
