"""pi0.5 baseline: block attention mask, prefix isolation, KV-cache reuse, flow time convention,
state-in-prompt, checkpoint round trip, paper size."""

import numpy as np
import pytest
import torch

from baselines.pi05 import Pi05Policy, block_attention_mask, joint_forward
from baselines.pi05.processor_pi05 import discretize_state
from baselines.testing import meta_policy, tiny_policy
from u0 import load_policy
from u0.processor import to_batch
from u0.testing import synthetic_observation


@pytest.fixture(scope="module")
def tiny():
    p = tiny_policy("pi05_tiny").eval()
    # adaRMS starts closed (zero-init gates): open them so the expert's attention really matters here
    with torch.no_grad():
        for m in p.expert.modules():
            if type(m).__name__ == "AdaRMSNorm":
                m.dense.bias.normal_(0, 0.5)
                m.dense.weight.normal_(0, 0.05)
    return p


def _batch(n=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = [to_batch(synthetic_observation(i, 3 * i)) for i in range(n)]
    batch = {k: torch.cat([o[k] for o in obs]) for k in obs[0] if k != "task"}
    batch["task"] = [o["task"][0] for o in obs]
    batch["action"] = torch.rand(n, 16, 13, generator=g) * 2 - 1
    return batch


def test_forward_backward_and_predict_shapes():
    p = tiny_policy("pi05_tiny")
    assert p.control_mode == "receding" and p.chunk_size == 16 and p.n_action_steps == 1
    assert p.config.num_inference_steps == 10
    loss, logs = p(_batch(3))
    loss.backward()
    assert torch.isfinite(loss) and "loss" in logs
    assert (
        p.expert.action_in_proj.weight.grad is not None
        and p.vlm.vision_tower.embeddings.patch_embedding.weight.grad is not None
    )
    chunk = p.predict_action_chunk(synthetic_observation(0, 1), seed=0)
    assert chunk.shape == (16, 13) and chunk.dtype == np.float32


def test_block_mask_prefix_bidirectional_suffix_sees_prefix_prefix_never_sees_suffix():
    valid = torch.tensor([[True, True, True, False, True, True]])  # 4 prefix (one pad), 2 suffix
    starts = torch.tensor([False, False, False, False, True, False])
    m = block_attention_mask(valid, starts)[0]
    p, real = 4, [0, 1, 2]
    assert m[:p, p:].sum() == 0  # prefix -> suffix forbidden
    assert m[p:, p:].all()  # suffix bidirectional within itself
    assert m[p:, real].all() and not m[p:, 3].any()  # suffix sees the real prefix, never the pad
    assert m[np.ix_(real, real)].all()  # prefix bidirectional (not causal)
    assert not m[3].any() and not m[:, 3].any()


def test_prefix_outputs_do_not_change_when_the_suffix_changes(tiny):
    batch = _batch()
    prefix, mask = tiny.embed_prefix(batch)
    cond = tiny.expert.time_condition(torch.tensor([0.3, 0.8]))
    s1 = torch.randn(2, 16, tiny.expert.width)
    s2 = torch.randn(2, 16, tiny.expert.width) * 3
    with torch.no_grad():
        p1, h1 = joint_forward(tiny.vlm, tiny.expert, prefix, mask, s1, cond)
        p2, h2 = joint_forward(tiny.vlm, tiny.expert, prefix, mask, s2, cond)
        p0, _ = joint_forward(tiny.vlm, None, prefix, mask, None, None)
    torch.testing.assert_close(p1, p2)
    torch.testing.assert_close(p1, p0)  # ... and equal the prefix run alone
    assert not torch.allclose(h1, h2)


def test_cached_prefix_kv_gives_the_joint_forward_suffix(tiny):
    """Denoising over the cached prefix K/V equals the full joint pass (so caching is exact)."""
    batch = _batch(seed=3)
    prefix, mask = tiny.embed_prefix(batch)
    tau = torch.tensor([0.9, 0.2])
    cond = tiny.expert.time_condition(tau)
    x = torch.randn(2, 16, 32)  # actions padded to max_action_dim, as openpi
    with torch.no_grad():
        _, h_joint = joint_forward(tiny.vlm, tiny.expert, prefix, mask, tiny.expert.action_in_proj(x), cond)
        v_joint = tiny.expert.action_out_proj(tiny.expert.norm(h_joint, cond)[0])
        _, _, kv = joint_forward(tiny.vlm, None, prefix, mask, None, None, return_kv=True)
        v_cached = tiny.velocity(x, tau, kv, mask)
    torch.testing.assert_close(v_cached, v_joint, rtol=1e-4, atol=1e-5)


def test_euler_runs_from_noise_at_tau_1_to_data_at_tau_0(tiny, monkeypatch):
    """With the exact velocity of the straight path to A, (x - A) / tau, 10 Euler steps from pure noise
    end exactly at A; the times visited are 1.0, 0.9, ..., 0.1. (The chain runs on the 32 padded
    dimensions; the 13 real ones come out.)"""
    target = torch.linspace(-0.9, 0.9, 16 * 32).reshape(1, 16, 32)
    seen, start = [], []

    def exact(x, tau, kv, mask):
        if not seen:
            start.append(x.clone())
        seen.append(float(tau[0]))
        return (x - target) / tau[:, None, None]

    monkeypatch.setattr(tiny, "velocity", exact)
    g = torch.Generator().manual_seed(5)
    out = tiny.sample_actions(to_batch(synthetic_observation(0, 0)), generator=g)
    noise = torch.randn((1, 16, 32), generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(start[0], noise)  # tau = 1 is pure noise
    assert np.allclose(seen, np.linspace(1.0, 0.1, 10))
    torch.testing.assert_close(out, target[..., :13], rtol=0, atol=1e-5)


def test_training_uses_openpi_time_convention(tiny, monkeypatch):
    """x_tau = tau eps + (1 - tau) A and target eps - A: at tau -> 1 the input is the noise."""
    batch = _batch(seed=4)
    monkeypatch.setattr(tiny, "sample_time", lambda n, device: torch.ones(n))
    captured = {}
    real = tiny.expert.action_in_proj.forward
    monkeypatch.setattr(
        tiny.expert.action_in_proj, "forward", lambda x: (captured.setdefault("x", x), real(x))[1]
    )
    torch.manual_seed(11)
    tiny(batch)
    torch.manual_seed(11)
    noise = torch.randn(*batch["action"].shape[:-1], 32)  # over the zero-padded 32-d actions
    torch.testing.assert_close(captured["x"], noise)


def test_state_is_written_as_256_bins_into_the_prompt(tiny):
    assert discretize_state(torch.tensor([-1.0, -0.995, -0.99, 0.0, 0.999, 1.0, 5.0])).tolist() == [
        0,
        0,
        1,
        128,
        255,
        255,
        255,
    ]
    obs = synthetic_observation(2, 5)
    prompt = tiny.prompts(to_batch(obs))[0]
    assert prompt.startswith(f"Task: {obs['task']}, State: ") and prompt.endswith(";\nAction: ")
    numbers = prompt.split("State: ")[1].split(";")[0].split()
    assert len(numbers) == 29 and all(0 <= int(n) < 256 for n in numbers)
    ids, mask = tiny.vlm.tokenizer([prompt], tiny.vlm.max_text_tokens)
    assert mask.sum() < tiny.vlm.max_text_tokens  # the byte prompt is never truncated


def test_save_load_identical_actions(tmp_path):
    p = tiny_policy("pi05_tiny")
    path = p.save_pretrained(tmp_path / "ckpt")
    obs = synthetic_observation(1, 2)
    for loader in (Pi05Policy.from_pretrained, load_policy):
        back = loader(path)
        assert isinstance(back, Pi05Policy) and back.control_mode == "receding"
        assert np.array_equal(back.predict_action_chunk(obs, seed=3), p.predict_action_chunk(obs, seed=3))


def test_mismatched_expert_geometry_is_refused():
    with pytest.raises(ValueError, match="attention geometry"):
        tiny_policy("pi05_tiny", ["+policy.action_expert.gemma={num_hidden_layers: 3}"])


def test_paper_scale_on_meta_device():
    p = meta_policy("pi05")
    parts = p.parameter_breakdown()
    total = sum(x.numel() for x in p.parameters())
    print("pi05 parameters:", total, parts)
    lm, ex = p.vlm.text_config, p.expert.gemma_config
    assert (lm.hidden_size, lm.num_hidden_layers, lm.head_dim, lm.num_key_value_heads) == (2048, 18, 256, 1)
    assert (ex.hidden_size, ex.num_hidden_layers, ex.intermediate_size) == (1024, 18, 4096)
    assert p.vlm.tokens_per_image == 256
    gemma_layer = 2048 * 256 * (8 + 1 + 1) + 8 * 256 * 2048 + 3 * 2048 * 16384 + 2 * 2048
    assert parts["gemma"] == 257152 * 2048 + 18 * gemma_layer + 2048
    assert 2.4e9 < parts["gemma"] < 2.6e9 and 0.3e9 < parts["action_expert"] < 0.5e9
    assert sum(parts.values()) == total
    assert 3.2e9 < total < 3.6e9  # pi0.5 / pi0: "3.3B"


def test_pi05_hidden_state_dims_never_reach_the_prompt():
    def build(hidden):
        return tiny_policy("pi05_tiny", [f"policy.hidden_state_dims={hidden}"])

    state = torch.linspace(-0.9, 0.9, 29)[None]
    other = state.clone()
    other[0, 5:13] = 0.5
    batch = {"task": ["go"], "observation.state": state}
    hidden = build(list(range(5, 13)))
    assert hidden.prompts(batch) == hidden.prompts({**batch, "observation.state": other})
    seen = build([])
    assert seen.prompts(batch) != seen.prompts({**batch, "observation.state": other})
    with pytest.raises(ValueError, match="hidden_state_dims"):
        build([40])
