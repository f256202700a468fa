"""Environment API: observation/info contract, gymnasium registration, bad input, determinism, CAP label."""

import gymnasium as gym
import numpy as np
import pytest

import usim
from usim.robot.frames import rpy_to_mat
from usim.sim import relative_pose
from usim.tasks.base import Task, TaskStatus, get_task, register_task

INFO_KEYS = {
    "time_s",
    "robot_pos",
    "robot_quat",
    "robot_vel",
    "target_pose",
    "success",
    "stage_success",
    "failure",
    "distance_to_target",
    "path_length",
    "shortest_path_length",
    "task_id",
    "category",
    "scene",
    "seed",
}


@pytest.fixture(scope="module")
def env():
    e = usim.make("GotoPoint-TestBasin", image_size=64)
    yield e
    e.close()


def test_observation_and_info_contract(env):
    obs, info = env.reset(seed=7)
    assert set(obs) == {"observation.images.left", "observation.images.right", "observation.state", "task"}
    assert (
        obs["observation.images.left"].shape == (64, 64, 3)
        and obs["observation.images.left"].dtype == np.uint8
    )
    assert obs["observation.state"].shape == (29,) and obs["observation.state"].dtype == np.float32
    assert obs["task"] in get_task("GotoPoint-TestBasin").instructions
    assert env.observation_space.contains(obs)
    assert INFO_KEYS <= set(info)
    assert info["target_pose"].shape == (6,) and info["target_pose"].dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward)
    assert info["time_s"] == pytest.approx(0.1) and not terminated and not truncated
    assert obs["observation.images.left"].std() > 1.0  # a real picture, not a blank


def test_gymnasium_ids_cover_the_registry():
    ids = usim.register_gym_envs()
    assert ids == [f"usim/{t}-v0" for t in usim.list_tasks()]
    e = gym.make("usim/GotoPoint-TestBasin-v0", cameras=False)
    obs, _ = e.reset(seed=1)
    assert set(obs) == {"observation.state", "task"}
    e.close()


def test_bad_input_is_rejected_or_clipped(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(12))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(13, np.nan))
    a = np.zeros(13)
    a[5:] = 3.0  # clipped to 1
    obs, *_ = env.step(a)
    assert np.allclose(obs["observation.state"][5:13], 1.0)
    with pytest.raises(KeyError, match="GotoPoint-TestBasin"):
        usim.make("NoSuchTask")


def test_same_seed_same_episode():
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, size=(5, 13)).astype(np.float32)
    runs = []
    for _ in range(2):
        e = usim.make("GotoPoint-TestBasin", image_size=32)
        obs, info = e.reset(seed=42)
        out = [obs["observation.state"], obs["observation.images.left"], info["target_pose"]]
        for a in acts:
            obs, _, _, _, info = e.step(a)
        out += [obs["observation.state"], obs["observation.images.right"], info["robot_pos"], obs["task"]]
        runs.append(out)
        e.close()
    for x, y in zip(*runs):
        assert np.array_equal(x, y)


def test_cap_label_is_the_target_in_the_robot_frame():
    R_r = rpy_to_mat(0.0, 0.0, np.pi / 2)  # facing +y
    label = relative_pose(
        R_r, np.array([1.0, 2.0, -3.0]), rpy_to_mat(0.1, 0.0, np.pi / 2 + 0.3), np.array([1.0, 5.0, -2.0])
    )
    print(f"CAP label {label.round(4)}")
    assert np.allclose(label, [3.0, 0.0, 1.0, 0.1, 0.0, 0.3], atol=1e-5)


def test_simulator_relative_pose_of_a_body(env):
    env.reset(seed=4)
    sim = env.sim
    sim.set_robot_pose([1.0, 2.0, -3.0], yaw=np.pi / 2)
    sim.set_body_pose("goal_marker", [1.0, 5.0, -2.0])
    assert np.allclose(
        sim.body_in_robot_frame("goal_marker"), [3.0, 0.0, 1.0, 0.0, 0.0, -np.pi / 2], atol=1e-6
    )
    assert np.allclose(env.target_pose(), sim.body_in_robot_frame("goal_marker"), atol=1e-6)


def test_timeout_truncates_and_success_terminates():
    e = usim.make("GotoPoint-TestBasin", cameras=False, max_duration_s=0.3)
    e.reset(seed=0)
    flags = [e.step(np.zeros(13))[2:4] for _ in range(3)]
    assert flags[-1] == (False, True) and flags[0] == (False, False)
    e.reset(seed=0)
    goal, _ = e.task.target_world(e.sim)
    e.sim.set_robot_pose(goal)
    _, _, terminated, _, info = e.step(np.zeros(13))
    assert terminated and info["success"]
    e.close()


def test_task_registry_errors():
    with pytest.raises(KeyError, match="registered tasks"):
        get_task("Nope")

    with pytest.raises(ValueError, match="category"):

        @register_task("Bad-Task")
        class Bad(Task):
            category, scene, instructions, max_duration_s = "dancing", "test_basin", ("x",), 10.0

            def reset(self, sim, rng): ...
            def target_world(self, sim): ...
            def evaluate(self, sim):
                return TaskStatus()


def test_before_step_hook_runs_before_each_steps_physics(monkeypatch):
    """``Task.before_step`` runs once per control step at the step's start time, ahead of the physics and of
    ``evaluate``; reset does not call it (the task's reset places things for t = 0)."""
    e = usim.make("GotoPoint-TestBasin", cameras=False)
    events = []
    evaluate = e.task.evaluate
    monkeypatch.setattr(e.task, "before_step", lambda sim: events.append(("before", round(sim.time, 6))))
    monkeypatch.setattr(
        e.task, "evaluate", lambda sim: events.append(("evaluate", round(sim.time, 6))) or evaluate(sim)
    )
    e.reset(seed=1)
    for _ in range(3):
        e.step(np.zeros(13, np.float32))
    e.sim.step(np.zeros(13))  # a bare simulator step (expert loops, benchmarks) runs the hook too
    assert events == [
        ("evaluate", 0.0),
        *[ev for k in range(3) for ev in (("before", k / 10), ("evaluate", (k + 1) / 10))],
        ("before", 0.3),
    ]
    e.close()


def test_blow_up_ends_the_episode_with_a_reason(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working directory
    e = usim.make("GotoPoint-TestBasin", cameras=False)
    e.reset(seed=0)
    e.sim.data.qvel[:6] = 1e6
    obs, _, terminated, truncated, info = e.step(np.zeros(13))
    print(f"info['failure'] = {info['failure']!r}")
    assert terminated and not truncated and "blow-up" in info["failure"]
    assert np.all(np.isfinite(obs["observation.state"])) and np.all(np.isfinite(info["robot_pos"]))
    e.close()


def test_gymnasium_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    e = usim.make("GotoPoint-TestBasin", image_size=32)
    check_env(e)
    e.close()


@pytest.mark.parametrize("task_id", usim.list_tasks())
def test_every_registered_task_runs_in_the_env(task_id):
    e = usim.make(task_id, cameras=False)
    obs, info = e.reset(seed=5)
    assert e.observation_space.contains(obs) and INFO_KEYS <= set(info)
    for _ in range(3):
        obs, reward, terminated, truncated, info = e.step(np.zeros(13, np.float32))
    assert np.all(np.isfinite(obs["observation.state"])) and np.isfinite(reward)
    assert info["failure"] is None and info["category"] in ("grasping", "navigation", "transport", "tracking")
    assert np.all(np.isfinite(info["target_pose"]))
    e.close()


def test_reset_on_a_reused_env_equals_a_fresh_env():
    """No sensor state (IMU acceleration, filters) leaks from one episode into the next one's first frame."""
    env = usim.make("PickBlue-Factory", image_size=32)
    env.reset(seed=3)
    for _ in range(20):
        env.step(env.action_space.sample())
    reused, _ = env.reset(seed=3)
    fresh, _ = usim.make("PickBlue-Factory", image_size=32).reset(seed=3)
    np.testing.assert_array_equal(reused["observation.state"], fresh["observation.state"])
    # at rest the accelerometer reads gravity (+z up), not free fall
    assert 9.0 < fresh["observation.state"][26] < 10.6
