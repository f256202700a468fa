"""GR00T N1.5 baseline: U0's parts without CAP, GR00T's data recipe (raw state, min-max, padding)."""

import numpy as np
import pytest
import torch

from baselines.groot_n15 import GrootN15Policy
from baselines.groot_n15.processor_groot import groot_action, groot_state
from baselines.testing import meta_policy, tiny_policy, unit_stats
from u0 import load_policy
from u0.processor import to_batch
from u0.testing import compose_recipe, synthetic_observation

STATS = unit_stats()
STATS["observation.state"] = {"min": np.linspace(-3, 0, 29), "max": np.linspace(1, 5, 29)}


@pytest.fixture(scope="module")
def tiny():
    return tiny_policy("groot_n15_tiny", stats=STATS)


def test_forward_backward_and_predict_shapes(tiny):
    assert tiny.control_mode == "chunk" and tiny.chunk_size == 16 and tiny.n_action_steps == 16
    assert tiny.cap is None and "observation.target_pose" not in tiny.dataset_features()
    obs = [to_batch(synthetic_observation(i, i)) for i in range(2)]
    batch = {k: torch.cat([o[k] for o in obs]) for k in obs[0] if k != "task"}
    batch["task"] = [o["task"][0] for o in obs]
    batch["action"] = torch.rand(2, 16, 13) * 2 - 1
    loss, logs = tiny(batch)
    loss.backward()
    assert torch.isfinite(loss) and "cap_loss" not in logs
    tiny.zero_grad()
    assert tiny.predict_action_chunk(synthetic_observation(0, 0), seed=0).shape == (16, 13)


def test_state_is_raw_min_max_padded_to_64():
    """The state token is the state MLP of the min-max normalised raw state, zero-padded 29 -> 64 (the
    recipe's hidden_state_dims off, so every dim shows)."""
    tiny = tiny_policy("groot_n15_tiny", ["policy.hidden_state_dims=[]"], stats=STATS)
    state = torch.tensor(synthetic_observation(1, 4)["observation.state"])[None]
    padded, mask = groot_state(tiny.normalizer, state)
    lo, hi = STATS["observation.state"]["min"], STATS["observation.state"]["max"]
    expected = 2 * (state.numpy() - lo) / (hi - lo) - 1
    assert padded.shape == (1, 64) and mask[0, :29].all() and not mask[0, 29:].any()
    assert np.allclose(padded[0, :29].numpy(), expected[0], atol=1e-5) and (padded[0, 29:] == 0).all()
    action, amask = groot_action(tiny.normalizer, torch.zeros(1, 16, 13))
    assert action.shape == (1, 16, 32) and amask[..., :13].all() and not amask[..., 13:].any()
    batch = to_batch(synthetic_observation(1, 4))
    with torch.no_grad():
        _, _, token, ids = tiny.encode(batch)
        ref = tiny.state_encoder(padded[:, None], ids)
    torch.testing.assert_close(token, ref)


def test_same_parameter_layout_as_u0_tiny_no_cap(tiny):
    """Names and shapes of the state dict are identical: both pad the state to 64 before the state MLP
    (U0's sin/cos 58 -> 64, GR00T's raw 29 -> 64), so padding changes no shape either."""
    u0 = tiny_policy("u0_tiny_no_cap", stats=STATS)
    ours = {k: tuple(v.shape) for k, v in tiny.state_dict().items()}
    theirs = {k: tuple(v.shape) for k, v in u0.state_dict().items()}
    assert ours == theirs
    # ... and the same training budget and optimiser (the recipe derives from u0_tiny_no_cap)
    a, b = compose_recipe("groot_n15_tiny").train, compose_recipe("u0_tiny_no_cap").train
    assert a == b and list(a.betas) == [0.95, 0.999] and a.weight_decay == 1e-5 and a.warmup_ratio == 0.05


def test_cap_head_and_sincos_are_refused():
    with pytest.raises(ValueError, match="no CAP head"):
        tiny_policy("groot_n15_tiny", ["policy.head={name: cap}"])
    with pytest.raises(ValueError, match="raw state"):
        tiny_policy("groot_n15_tiny", ["policy.state_transform=sincos"])


def test_save_load_identical_actions(tmp_path, tiny):
    path = tiny.save_pretrained(tmp_path / "ckpt")
    obs = synthetic_observation(2, 3)
    for loader in (GrootN15Policy.from_pretrained, load_policy):
        back = loader(path)
        assert isinstance(back, GrootN15Policy)
        assert np.array_equal(back.predict_action_chunk(obs, seed=4), tiny.predict_action_chunk(obs, seed=4))


def test_paper_scale_on_meta_device_equals_u0_without_cap():
    p = meta_policy("groot_n15")
    total = sum(x.numel() for x in p.parameters())
    u0 = meta_policy("u0_no_cap")
    print("groot_n15 parameters:", total)
    assert {k: v.shape for k, v in p.state_dict().items()} == {k: v.shape for k, v in u0.state_dict().items()}
    assert p.backbone.hidden_size == 2048 and len(p.action_expert.model.transformer_blocks) == 16
    assert 2.3e9 <= total <= 3.5e9  # REFERENCE §3: a faithful rebuild lands near 2.3-2.7B
    cfg = compose_recipe("groot_n15").train
    assert (cfg.batch_size, cfg.lr, cfg.weight_decay, list(cfg.betas), cfg.warmup_ratio) == (
        32,
        1e-4,
        1e-5,
        [0.95, 0.999],
        0.05,
    )
