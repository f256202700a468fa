"""The ``damped`` control mode: its flight controller, the relabelling of recorded commands, and the
relabelled expert driving the damped vehicle in real USIM trials."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import usim
from usim.experts import make_expert
from usim.robot.control_modes import DampedControl, expert_feedback_gains

ROOT = Path(__file__).resolve().parents[1]


def test_gains_are_the_experts_velocity_loop():
    from usim.experts.control import VehicleModel, VelocityGains

    m, g = VehicleModel().inertia6, VelocityGains()
    gains = expert_feedback_gains()
    assert gains[0] == pytest.approx(m[0] * g.k_lin[0]) and gains[5] == pytest.approx(m[5] * g.k_yaw)
    assert gains[3] == gains[4] == g.k_att_d


def test_pilot_commands_round_trip_through_the_controller():
    control, rng = DampedControl(), np.random.default_rng(0)
    for _ in range(50):
        u = control.allocator.commands(rng.normal(0, [20, 20, 20, 1, 1, 1]))
        state = np.zeros(29)
        state[18:24] = rng.normal(0, [0.3, 0.3, 0.2, 0.1, 0.1, 0.3])
        pilot = control.pilot(u, state)
        np.testing.assert_allclose(control.apply(pilot, state), u, atol=1e-5)
        if np.abs(state[18:24]).max() > 0.05:
            assert not np.allclose(pilot, u, atol=1e-3)  # the damping is really taken out


def test_unknown_control_mode_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown control_mode 'stabilize'; valid: manual, damped"):
        usim.make("GotoChargeStation", cameras=False, control_mode="stabilize")


def _expert_trial(task: str, mode: str, seed: int = 3) -> dict:
    env = usim.make(task, cameras=False, control_mode=mode)
    obs, info = env.reset(seed=seed)
    expert, control = make_expert(env, noise=False, seed=seed), DampedControl()
    expert.reset(obs, info)
    done, steps = False, 0
    while not done:
        _, executed = expert.act(obs, info)
        action = np.array(executed, np.float32)
        if mode == "damped":
            action[5:13] = control.pilot(action[5:13], obs["observation.state"])
        obs, _, terminated, truncated, info = env.step(action)
        done, steps = terminated or truncated, steps + 1
    return {"success": info["success"], "steps": steps, "pos": info["robot_pos"]}


@pytest.mark.parametrize("task", ["FollowBoat", "InspectPipe-Sea"])
def test_relabelled_expert_drives_the_damped_vehicle_as_the_expert_drives_the_manual_one(task):
    manual, damped = _expert_trial(task, "manual"), _expert_trial(task, "damped")
    assert manual["success"] and damped["success"]
    assert damped["steps"] == manual["steps"]
    np.testing.assert_allclose(damped["pos"], manual["pos"], atol=0.05)
    # the expert's own commands, not relabelled, are damped twice: the damped vehicle is another vehicle
    paths = {}
    for mode in ("manual", "damped"):
        env = usim.make(task, cameras=False, control_mode=mode)
        obs, info = env.reset(seed=3)
        expert = make_expert(env, noise=False, seed=3)
        expert.reset(obs, info)
        for _ in range(40):
            obs, *_, info = env.step(np.array(expert.act(obs, info)[1], np.float32))
        paths[mode] = info["path_length"]
    assert paths["damped"] < paths["manual"] - 0.05


def test_pilot_labels_rewrites_actions_and_their_stats(tmp_path):
    from u0.testing import write_synthetic_dataset
    from u0.training.data import split_stats

    src = write_synthetic_dataset(tmp_path / "src", num_episodes=3, episode_length=8, image_size=16)
    dst = tmp_path / "dst"
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "HF_HUB_OFFLINE": "1"}
    subprocess.run(
        [sys.executable, "scripts/pilot_labels.py", str(src), str(dst)], cwd=ROOT, env=env, check=True
    )
    control = DampedControl()
    before = pq.read_table(next((src / "data").rglob("*.parquet"))).to_pydict()
    after = pq.read_table(next((dst / "data").rglob("*.parquet"))).to_pydict()
    for i in (0, 5, 17):
        want = np.asarray(before["action"][i], np.float32)
        want[5:13] = control.pilot(want[5:13], np.asarray(before["observation.state"][i]))
        np.testing.assert_allclose(after["action"][i], want, atol=1e-6)
        assert after["observation.state"][i] == before["observation.state"][i]
    actions = np.asarray(after["action"], np.float32)
    episodes = np.asarray(after["episode_index"])
    train = split_stats(dst, "train")  # the per-episode stats were recomputed from the new actions
    in_train = np.isin(episodes, json.loads((dst / "meta" / "split.json").read_text())["train"])
    np.testing.assert_allclose(train["action"]["max"], actions[in_train].max(0), atol=1e-6)
    whole = json.loads((dst / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(whole["action"]["min"], actions.min(0), atol=1e-6)
    assert (dst / "videos").is_symlink()
    assert json.loads((dst / "meta" / "control_mode.json").read_text())["control_mode"] == "damped"
    done = subprocess.run([sys.executable, "scripts/pilot_labels.py", str(src), str(dst)], cwd=ROOT, env=env)
    assert done.returncode != 0  # never over an existing dataset
    _check_evaluation_refuses_the_other_mode(tmp_path, src, dst)


def _check_evaluation_refuses_the_other_mode(tmp_path: Path, manual: Path, damped: Path) -> None:
    """A real tiny checkpoint trained (by its recipe's record) on relabelled data is refused by
    ``sim_eval`` in the manual vehicle, before any trial or results folder, and the other way round."""
    import torch

    from sim_eval.config import ConfigError, EvalConfig
    from sim_eval.runner import run_eval
    from u0 import U0Policy
    from u0.testing import policy_config
    from u0.training.data import dataset_stats

    cfg = policy_config("u0_tiny", ())
    cfg.pop("kind")
    torch.manual_seed(0)
    policy = U0Policy.from_dataset_stats(cfg, dataset_stats(damped))
    for data, asked, want in ((damped, {}, "damped"), (manual, {"control_mode": "damped"}, "manual")):
        ckpt = policy.save_pretrained(tmp_path / f"ckpt-{want}", recipe={"data": {"root": str(data)}})
        out = tmp_path / f"eval-{want}"
        run = EvalConfig(policy=str(ckpt), tasks="GotoChargeStation", trials="1", out=str(out), env=asked)
        with pytest.raises(ConfigError, match=f"learned the thruster commands of the '{want}' control mode"):
            run_eval(run, log=lambda s: None)
        assert not out.exists()
