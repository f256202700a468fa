"""ACT temporal ensembling: its arithmetic (by hand, and against lerobot's ACTTemporalEnsembler), the
loop that uses it (toy and real USIM), and how a run records and rejects its options."""

import json

import numpy as np
import pytest

from sim_eval.config import ConfigError, EvalConfig, parse_overrides
from sim_eval.ensemble import TemporalEnsembler
from sim_eval.loops import LoopSettings, run_trial
from sim_eval.protocol import TrialJob
from sim_eval.runner import run_eval
from sim_eval.testing import DT, ToyEnv, ToyPolicy

TOY = ["task_source=sim_eval.testing:toy_catalogue", "env_factory=sim_eval.testing:make_toy_env"]


def _quiet(_msg):
    pass


def test_weights_and_averages_computed_by_hand():
    # chunks of 3 one-dimensional actions, inferred at steps 0..3; m = 0.5, w = 1, e^-0.5, e^-1 oldest first
    ens = TemporalEnsembler(0.5)
    chunks = [[1, 2, 3], [10, 20, 30], [100, 200, 300], [1000, 2000, 3000]]
    got = [float(ens.update(np.array(c, np.float64)[:, None])[0]) for c in chunks]
    # step 1: (2 + 10 e^-0.5) / (1 + e^-0.5); step 2: (3 + 20 e^-0.5 + 100 e^-1) / (1 + e^-0.5 + e^-1);
    # step 3: the step-0 chunk has run out, so (30 + 200 e^-0.5 + 1000 e^-1) / (same): ten times step 2
    assert got == pytest.approx([1.0, 5.020325, 26.295731, 262.957312], abs=1e-5)
    np.testing.assert_allclose(TemporalEnsembler(0.0).weights(4), [0.25] * 4)
    w = TemporalEnsembler(0.01).weights(3)  # ACT's m: the oldest prediction weighs most
    np.testing.assert_allclose(w * (1 + np.exp(-0.01) + np.exp(-0.02)), [1, np.exp(-0.01), np.exp(-0.02)])
    ens.reset()
    assert float(ens.update(np.array([[7.0], [8.0]]))[0]) == 7.0  # a reset forgets every chunk


@pytest.mark.parametrize("coeff", [0.01, 0.0, 0.3, -0.2])
def test_matches_lerobot_act_temporal_ensembler(coeff):
    import torch
    from lerobot.policies.act.modeling_act import ACTTemporalEnsembler

    rng = np.random.default_rng(0)
    chunks = rng.normal(size=(40, 16, 13))
    ref = ACTTemporalEnsembler(coeff, chunk_size=16)
    ours = TemporalEnsembler(coeff)
    for c in chunks:
        expected = ref.update(torch.from_numpy(c)[None]).numpy()[0]
        np.testing.assert_allclose(ours.update(c), expected, rtol=1e-5, atol=1e-6)


def test_bad_chunks_and_coefficients_are_refused():
    with pytest.raises(ValueError, match="finite"):
        TemporalEnsembler(float("nan"))
    with pytest.raises(ValueError, match=r"\(H >= 1, action_dim\)"):
        TemporalEnsembler().update(np.zeros(13))


class _Marked:
    """A ToyPolicy whose chunk never reaches the target; action[0] = the observation's time / 100."""

    control_mode, chunk_size = "chunk", 16

    def __init__(self):
        self.inner = ToyPolicy(chunk_size=16)

    def reset(self):
        self.inner.reset()

    def predict_action_chunk(self, obs):
        chunk = self.inner.predict_action_chunk(obs)
        chunk[:, 5:8] = 0.0
        return chunk


def test_loop_infers_every_step_and_applies_the_weighted_average():
    env, policy = ToyEnv(max_duration_s=3.0), _Marked()
    m = 0.2
    rec = run_trial(
        env, policy, TrialJob("ToyGoto-A", "navigation", 0, 5), LoopSettings("ensemble", ensemble_coeff=m)
    )
    assert rec["mode"] == "ensemble" and rec["ensemble_coeff"] == m
    assert rec["steps"] == rec["inferences"] == 30
    assert [round(t / DT) for t in policy.inner.calls] == list(range(30))
    for k, applied in enumerate(env.applied):
        # every row of the chunk inferred at step s carries s * DT / 100: at step k the chunks of steps
        # max(0, k - 15) .. k are averaged with weights exp(-m i), i = 0 the oldest
        s = np.arange(max(0, k - 15), k + 1)
        w = np.exp(-m * np.arange(len(s)))
        assert applied[0] == pytest.approx(float(w @ (s * DT / 100) / w.sum()), abs=1e-6)


def test_runner_records_the_mode_and_refuses_bad_options(tmp_path):
    def cfg(*extra):
        return parse_overrides(EvalConfig, [*TOY, "videos=0", "policy=random", "tasks=ToyGoto-A", *extra])

    s = run_eval(cfg("trials=2", "mode=ensemble", "ensemble_coeff=0.05", f"out={tmp_path / 'e'}"), log=_quiet)
    run = json.loads((tmp_path / "e" / "run.json").read_text())
    assert run["mode"] == "ensemble" and run["ensemble_coeff"] == 0.05
    assert s["conditions"]["loop"] == {
        "mode": "ensemble",
        "execute_steps": 0,
        "latency_ms": -1.0,
        "ensemble_coeff": 0.05,
        "modes_run": ["ensemble"],
    }
    assert "loop ensemble (m=0.05)" in (tmp_path / "e" / "tables.md").read_text()
    # the coefficient is part of the run: another value in the same folder is refused
    with pytest.raises(ConfigError, match="ensemble_coeff: 0.05 -> 0.01"):
        run_eval(cfg("trials=2", "mode=ensemble", f"out={tmp_path / 'e'}"), log=_quiet)
    # other modes do not record it (folders written before ensembling existed resume unchanged)
    run_eval(cfg("trials=1", "execute_steps=4", "mode=chunk", f"out={tmp_path / 'c'}"), log=_quiet)
    assert "ensemble_coeff" not in json.loads((tmp_path / "c" / "run.json").read_text())
    assert "loop chunk (4 actions per inference)" in (tmp_path / "c" / "tables.md").read_text()
    with pytest.raises(ConfigError, match="valid: auto, chunk, receding, async, ensemble"):
        run_eval(cfg("mode=ensembel", f"out={tmp_path / 'x'}"), log=_quiet)
    with pytest.raises(ConfigError, match="does not apply to mode=ensemble"):
        run_eval(cfg("mode=ensemble", "execute_steps=4", f"out={tmp_path / 'x'}"), log=_quiet)
    with pytest.raises(ConfigError, match="ensemble_coeff must be a finite number"):
        run_eval(cfg("mode=ensemble", "ensemble_coeff=inf", f"out={tmp_path / 'x'}"), log=_quiet)
    assert not (tmp_path / "x").exists()  # refused before any folder is made


class _StateMLP:
    """A tiny stochastic policy on the state alone (USIM's cameras are off): a fixed random 2-layer MLP
    plus seeded noise, through the policy interface (``predict_action_chunk(obs, seed=)``)."""

    control_mode, chunk_size = "chunk", 8

    def __init__(self):
        rng = np.random.default_rng(0)
        self.w1, self.w2 = rng.normal(0, 0.3, (29, 32)), rng.normal(0, 0.3, (32, 8 * 13))
        self.chunks: list[np.ndarray] = []

    def reset(self):
        self.chunks = []

    def predict_action_chunk(self, obs, seed=None):
        h = np.tanh(np.asarray(obs["observation.state"], np.float64) @ self.w1)
        noise = np.random.default_rng(seed).normal(0, 0.1, 8 * 13)
        chunk = np.tanh(h @ self.w2 + noise).reshape(8, 13).astype(np.float32)
        self.chunks.append(chunk)
        return chunk


class _Recording:
    """Passes everything to the USIM env, keeping the actions ``step`` received."""

    def __init__(self, env):
        self.env, self.unwrapped, self.applied = env, env.unwrapped, []

    def reset(self, **kw):
        self.applied = []
        return self.env.reset(**kw)

    def step(self, action):
        self.applied.append(np.array(action))
        return self.env.step(action)


def test_real_usim_trial_in_ensemble_mode_is_seeded_and_averages_the_chunks():
    import usim

    env = _Recording(usim.make("GotoChargeStation", cameras=False))
    policy, job = _StateMLP(), TrialJob("GotoChargeStation", "navigation", 0, 77)
    settings = LoopSettings("ensemble", max_steps=30)
    try:
        first = run_trial(env, policy, job, settings)
        chunks, applied = list(policy.chunks), np.stack(env.applied)
        again = run_trial(env, policy, job, settings)
        np.testing.assert_array_equal(np.stack(env.applied), applied)  # same trial seed, same trial
        other = run_trial(env, policy, TrialJob("GotoChargeStation", "navigation", 1, 78), settings)
    finally:
        env.env.close()
    assert first["failure"] == "max_steps" and first["steps"] == first["inferences"] == 30
    assert first["mode"] == "ensemble" and again["path_length"] == first["path_length"]
    assert other["path_length"] != first["path_length"]  # another seed draws other noise
    w = np.exp(-0.01 * np.arange(8))
    for k in range(30):  # recomputed from the raw chunks: the last min(k + 1, 8) predictions for step k
        preds = np.stack([chunks[s][k - s] for s in range(max(0, k - 7), k + 1)])
        n = len(preds)
        np.testing.assert_allclose(applied[k], w[:n] @ preds / w[:n].sum(), rtol=1e-5, atol=1e-6)
