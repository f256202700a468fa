"""Every planned trial counted, the summary covers exactly the planned keys, and trials reproduce."""

import json

import numpy as np
import pytest

from sim_eval.config import EvalConfig, parse_overrides
from sim_eval.loops import LoopSettings, run_trial
from sim_eval.policies import inference_seed
from sim_eval.protocol import TrialJob
from sim_eval.results import read_trials
from sim_eval.runner import run_eval
from sim_eval.testing import ToyEnv, ToyPolicy

TOY = ["task_source=sim_eval.testing:toy_catalogue", "env_factory=sim_eval.testing:make_toy_env"]


def _cfg(tmp_path, *extra, out="run"):
    return parse_overrides(EvalConfig, [*TOY, f"out={tmp_path / out}", "videos=0", *extra])


def _quiet(_msg):
    pass


class WrongShape(ToyPolicy):
    def predict_action_chunk(self, obs):
        return np.zeros((16, 7), np.float32)


def test_a_policy_that_always_raises_scores_zero_over_every_planned_trial(tmp_path, monkeypatch):
    import sim_eval.runner as runner

    monkeypatch.setattr(runner, "build_policy", lambda spec, **kw: WrongShape())
    s = run_eval(_cfg(tmp_path, "policy=random", "trials=5", "tasks=ToyGoto-A"), log=_quiet)
    assert (s["overall"]["n"], s["overall"]["planned"], s["overall"]["successes"]) == (5, 5, 0)
    assert s["overall"]["sr"] == 0.0 and s["plan"]["complete"] and s["plan"]["policy_errors"] == 5
    recs = read_trials(tmp_path / "run" / "trials.jsonl")
    assert all(
        r["failure"].startswith("policy_error: policy returned actions of shape (16, 7)") for r in recs
    )
    assert not (tmp_path / "run" / "errors.jsonl").exists()
    assert "| ToyGoto-A | 0.0% (0/5)" in (tmp_path / "run" / "tables.md").read_text()


def test_policy_exceptions_fail_only_their_trials(tmp_path):
    class Flaky(ToyPolicy):
        def __init__(self):
            super().__init__()
            self.n = 0

        def predict_action_chunk(self, obs):
            self.n += 1
            if self.n == 3:
                raise TimeoutError("policy server did not answer 'get_action'")
            return super().predict_action_chunk(obs)

    rec = run_trial(
        ToyEnv(), Flaky(), TrialJob("ToyGoto-A", "navigation", 0, 7), LoopSettings(mode="receding")
    )
    assert not rec["success"] and rec["steps"] == 2
    assert rec["failure"] == "policy_error: TimeoutError: policy server did not answer 'get_action'"
    assert "TimeoutError" in rec["policy_traceback"]


def test_env_errors_still_propagate():
    class Broken(ToyEnv):
        def step(self, action):
            raise RuntimeError("mujoco exploded")

    with pytest.raises(RuntimeError, match="mujoco exploded"):
        run_trial(Broken(), ToyPolicy(), TrialJob("ToyGoto-A", "navigation", 0, 7), LoopSettings())


def test_summary_covers_exactly_the_planned_keys(tmp_path):
    run_eval(_cfg(tmp_path, "policy=random", "trials=3", "tasks=ToyGoto-A,FollowBoat"), log=_quiet)
    s = run_eval(_cfg(tmp_path, "policy=random", "trials=2", "tasks=FollowBoat"), log=_quiet)
    assert len(read_trials(tmp_path / "run" / "trials.jsonl")) == 6  # the log keeps everything
    assert s["overall"]["n"] == 2 and list(s["by_task"]) == ["FollowBoat"] and s["run"]["new_trials"] == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["by_task"]["FollowBoat"]["n"] == 2 and "ToyGoto-A" not in summary["by_task"]
    plan = json.loads((tmp_path / "run" / "run.json").read_text())["plan"]
    assert plan["tasks"] == ["FollowBoat"] and plan["trials"] == "2" and plan["planned"] == 2
    csv_rows = (tmp_path / "run" / "trials.csv").read_text().strip().splitlines()
    assert len(csv_rows) == 3


def test_tables_mark_missing_trials_incomplete(tmp_path):
    from sim_eval.protocol import build_jobs, select_tasks
    from sim_eval.runner import summarise_planned
    from sim_eval.tables import tables_markdown
    from sim_eval.testing import toy_catalogue

    jobs = build_jobs(select_tasks("ToyGoto-A,FollowBoat", toy_catalogue()), "4")
    env = ToyEnv("ToyGoto-A")
    records = [run_trial(env, ToyPolicy(), j, LoopSettings()) for j in jobs if j.task_id == "ToyGoto-A"]
    s = summarise_planned(records[:3], jobs)
    assert s["overall"]["planned"] == 8 and s["overall"]["n"] == 3 and not s["overall"]["complete"]
    assert s["by_task"]["FollowBoat"]["n"] == 0 and s["plan"]["missing"][0] == "ToyGoto-A#3"
    md = tables_markdown([("toy", s)])
    assert md.startswith("# Online evaluation — INCOMPLETE")
    assert "INCOMPLETE: 3 of 8 planned trials" in md
    assert "| ToyGoto-A | 100.0% (3/3) [43.9, 100.0] INCOMPLETE 3/4 |" in md
    assert "INCOMPLETE 0/4" in md  # FollowBoat: planned, nothing done
    full = summarise_planned(records, [j for j in jobs if j.task_id == "ToyGoto-A"])
    assert "INCOMPLETE" not in tables_markdown([("toy", full)])


def test_inference_seeds_depend_only_on_trial_seed_and_index():
    assert inference_seed(5, 0) == inference_seed(5, 0)
    seeds = {inference_seed(s, k) for s in (5, 6) for k in range(50)}
    assert len(seeds) == 100 and all(0 <= x < 2**63 for x in seeds)


def _strip(rec):
    return {
        k: v
        for k, v in rec.items()
        if k not in ("wall_s", "timing_s", "infer_ms_mean", "latency_ms_mean", "queue_ms_mean")
    }


def test_u0_trials_reproduce_in_any_order(tmp_path):
    """A stochastic (flow-matching) policy gives identical trials whatever ran before in the process."""
    from sim_eval.policies import build_policy
    from sim_eval.testing import tiny_u0_checkpoint

    tiny_u0_checkpoint(tmp_path / "ck")
    policy = build_policy(str(tmp_path / "ck"))
    env = ToyEnv("ToyPick-A")
    obs, _ = env.reset(seed=1)
    a, b = policy.predict_action_chunk(obs), policy.predict_action_chunk(obs)
    assert not np.allclose(a, b)  # the noise is real: without a seed two calls differ
    jobs = [TrialJob("ToyPick-A", "grasping", i, 1000 + i) for i in range(2)]
    settings = LoopSettings(max_steps=20)  # two inferences per trial
    forward = [run_trial(env, policy, j, settings) for j in jobs]
    backward = [run_trial(env, policy, j, settings) for j in reversed(jobs)][::-1]
    assert [_strip(r) for r in forward] == [_strip(r) for r in backward]
    assert len({r["path_length"] for r in forward}) == 2  # different seeds, different trials


@pytest.mark.slow
def test_u0_trials_identical_with_one_or_two_workers_and_after_resume(tmp_path):
    from sim_eval.testing import tiny_u0_checkpoint

    tiny_u0_checkpoint(tmp_path / "ck")
    common = [f"policy={tmp_path / 'ck'}", "tasks=ToyGoto-A,ToyPick-A", "max_steps=40"]
    run_eval(_cfg(tmp_path, *common, "trials=2", out="w1"), log=_quiet)
    run_eval(_cfg(tmp_path, *common, "trials=2", "workers=2", out="w2"), log=_quiet)
    run_eval(_cfg(tmp_path, *common, "trials=1", out="resumed"), log=_quiet)
    run_eval(_cfg(tmp_path, *common, "trials=2", out="resumed"), log=_quiet)

    def trials(name):
        recs = read_trials(tmp_path / name / "trials.jsonl")
        return sorted((_strip(r) for r in recs), key=lambda r: (r["task_id"], r["trial"]))

    assert trials("w1") == trials("w2") == trials("resumed")
    assert len(trials("w1")) == 4


def test_server_get_action_honours_the_seed(tmp_path):
    import threading

    from sim_eval.policies import build_policy
    from sim_eval.server import PolicyClient, PolicyServer
    from sim_eval.testing import tiny_u0_checkpoint

    tiny_u0_checkpoint(tmp_path / "ck")
    policy = build_policy(str(tmp_path / "ck"))
    srv = PolicyServer(policy, "127.0.0.1", 0, max_request_mb=8.0)
    thread = threading.Thread(target=srv.serve, kwargs={"max_requests": 50}, daemon=True)
    thread.start()
    client = PolicyClient(srv.address, timeout_s=120)
    try:
        obs, _ = ToyEnv("ToyPick-A").reset(seed=2)
        local = policy.predict_action_chunk(obs, seed=123)
        np.testing.assert_array_equal(client.predict_action_chunk(obs, seed=123), local)
        np.testing.assert_array_equal(client.predict_action_chunk(obs, seed=123), local)
        assert not np.allclose(client.predict_action_chunk(obs, seed=124), local)
        job = TrialJob("ToyPick-A", "grasping", 0, 77)
        remote = run_trial(ToyEnv("ToyPick-A"), client, job, LoopSettings(max_steps=20))
        here = run_trial(ToyEnv("ToyPick-A"), policy, job, LoopSettings(max_steps=20))
        assert _strip(remote) == _strip(here)
        with pytest.raises(RuntimeError, match="seed"):
            client.call("get_action", {**obs, "seed": -1})
    finally:
        client.close()
        srv.stop()
        thread.join(5)


def test_seed_base_draws_other_starts_still_disjoint_from_collection(tmp_path):
    from sim_eval.protocol import build_jobs, select_tasks
    from sim_eval.testing import toy_catalogue
    from usim.seeds import collection_seed, eval_seed

    tasks = select_tasks("ToyGoto-A,FollowBoat", toy_catalogue())
    base0, base7 = build_jobs(tasks, "3"), build_jobs(tasks, "3", seed_base=7)
    assert [j.seed for j in base0] == [eval_seed(j.task_id, j.trial) for j in base0]  # protocol unchanged
    assert not {j.seed for j in base0} & {j.seed for j in base7}
    assert all(2**31 <= j.seed < 2**32 for j in base7)  # the evaluation half
    assert all(collection_seed("FollowBoat", i, b) < 2**31 for i in range(50) for b in (0, 7))
    s = run_eval(_cfg(tmp_path, "policy=random", "trials=2", "tasks=ToyGoto-A", "seed_base=7"), log=_quiet)
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["seed_base"] == 7 and s["conditions"]["seed_base"] == 7
    assert {r["seed"] for r in read_trials(tmp_path / "run" / "trials.jsonl")} == {
        eval_seed("ToyGoto-A", i, 7) for i in range(2)
    }
    assert "held-out starts seed_base=7" in (tmp_path / "run" / "tables.md").read_text()
    with pytest.raises(Exception, match="seed_base"):  # another seed range is another run
        run_eval(_cfg(tmp_path, "policy=random", "trials=2", "tasks=ToyGoto-A"), log=_quiet)


def test_instructions_file_gives_each_trial_a_seeded_held_out_phrasing(tmp_path):
    pool = ["head for the goal", "go to the target point", "reach it"]
    path = tmp_path / "heldout.yaml"
    path.write_text("ToyGoto-A:\n" + "".join(f"  - {p}\n" for p in pool) + "FollowBoat: [follow it]\n")
    cfg = _cfg(tmp_path, "policy=random", "trials=6", "tasks=ToyGoto-A,FollowBoat", f"instructions={path}")
    run_eval(cfg, log=_quiet)
    recs = read_trials(tmp_path / "run" / "trials.jsonl")
    goto = [r["instruction"] for r in sorted(recs, key=lambda r: r["trial"]) if r["task_id"] == "ToyGoto-A"]
    assert set(goto) <= set(pool) and len(set(goto)) > 1  # drawn per trial from the file, not the env's
    assert {r["instruction"] for r in recs if r["task_id"] == "FollowBoat"} == {"follow it"}
    assert all(r["instruction_override"] for r in recs)
    again = run_eval(
        _cfg(
            tmp_path,
            "policy=random",
            "trials=6",
            "tasks=ToyGoto-A,FollowBoat",
            f"instructions={path}",
            out="run2",
        ),
        log=_quiet,
    )
    assert again["run"]["new_trials"] == 12
    recs2 = read_trials(tmp_path / "run2" / "trials.jsonl")
    key = lambda r: (r["task_id"], r["trial"])  # noqa: E731
    assert [r["instruction"] for r in sorted(recs, key=key)] == [
        r["instruction"] for r in sorted(recs2, key=key)
    ]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["instructions"] == str(path) and len(run["instructions_sha256"]) == 16
    assert f"instructions={path}" in (tmp_path / "run" / "tables.md").read_text()
    path.write_text("ToyGoto-A: [something else]\nFollowBoat: [follow it]\n")  # same name, new content
    with pytest.raises(Exception, match="instructions_sha256"):
        run_eval(cfg, log=_quiet)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("NoSuchTask: [x]\nToyGoto-A: [y]\n", "unknown task.*NoSuchTask.*valid: ToyGoto-A"),
        ("ToyGoto-A: []\n", "ToyGoto-A needs a non-empty list"),
        ("ToyGoto-A: [ok, 3]\n", "non-string"),
        ("FollowBoat: [x]\n", "no instructions for task.*ToyGoto-A"),
        ("- just a list\n", "must map task ids"),
        ("ToyGoto-A: [unclosed\n", "not valid YAML"),
    ],
)
def test_bad_instruction_files_fail_before_any_trial(tmp_path, content, message):
    from sim_eval.config import ConfigError

    path = tmp_path / "bad.yaml"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        run_eval(
            _cfg(tmp_path, "policy=random", "trials=1", "tasks=ToyGoto-A", f"instructions={path}"), log=_quiet
        )
    assert not (tmp_path / "run").exists()  # nothing was written
    with pytest.raises(ConfigError, match="not found"):
        run_eval(
            _cfg(tmp_path, "policy=random", "tasks=ToyGoto-A", f"instructions={tmp_path / 'no.yaml'}"),
            log=_quiet,
        )


def test_instructions_for_a_task_with_slots_must_state_them(tmp_path):
    """ScanShip draws its loop direction per episode: a held-out phrasing that omits it is refused."""
    from sim_eval.config import ConfigError
    from sim_eval.protocol import load_instructions, select_tasks, usim_catalogue

    cat = usim_catalogue()
    tasks = select_tasks("ScanShip-Ancient,GotoWaterTower", cat)
    path = tmp_path / "i.yaml"
    path.write_text("ScanShip-Ancient: [Scan the ship.]\nGotoWaterTower: ['Go to the tower at {depth} m.']\n")
    with pytest.raises(ConfigError, match=r"does not state \{direction\}"):
        load_instructions(path, tasks, cat)
    path.write_text("ScanShip-Ancient: ['Scan it {direction} {speed}']\nGotoWaterTower: ['at {depth} m']\n")
    with pytest.raises(ConfigError, match="bad placeholder 'speed'"):
        load_instructions(path, tasks, cat)
    path.write_text("ScanShip-Ancient: ['Loop {direction} round it']\nGotoWaterTower: ['at {depth} m']\n")
    assert load_instructions(path, tasks, cat)["ScanShip-Ancient"] == ["Loop {direction} round it"]


def test_shipped_held_out_phrasings_cover_the_protocol_and_are_unseen():
    from pathlib import Path

    import sim_eval
    from sim_eval.protocol import load_instructions, select_tasks, usim_catalogue
    from usim.tasks import get_task

    path = Path(sim_eval.__file__).parent / "instructions" / "heldout.yaml"
    cat = usim_catalogue()
    pool = load_instructions(path, select_tasks("all", cat), cat)  # every paper task, slots stated
    assert len(pool) == 20
    for tid, phrasings in pool.items():
        seen = {s.lower().strip() for s in get_task(tid).instructions}
        assert len(phrasings) >= 3 and not {p.lower() for p in phrasings} & seen, tid


def test_inference_mode_in_the_loop_changes_no_action(tmp_path):
    """sim_eval calls policies under torch.inference_mode (a speed-up); the chunks are bit-identical to
    the same seeded calls with autograd's bookkeeping on."""
    import torch

    from sim_eval.policies import build_policy
    from sim_eval.testing import tiny_u0_checkpoint

    tiny_u0_checkpoint(tmp_path / "ck")

    class Both:
        control_mode, chunk_size = "receding", 16

        def __init__(self, inner):
            self.inner, self.pairs = inner, []

        def reset(self):
            self.inner.reset()

        def predict_action_chunk(self, obs, seed=None):
            fast = self.inner.predict_action_chunk(obs, seed=seed)
            self.pairs.append((torch.is_inference_mode_enabled(), fast))
            with torch.inference_mode(False):
                self.pairs.append(
                    (torch.is_inference_mode_enabled(), self.inner.predict_action_chunk(obs, seed=seed))
                )
            return fast

    policy = Both(build_policy(str(tmp_path / "ck")))
    run_trial(ToyEnv("ToyPick-A"), policy, TrialJob("ToyPick-A", "grasping", 0, 9), LoopSettings(max_steps=4))
    assert [mode for mode, _ in policy.pairs] == [True, False] * 4
    for (_, fast), (_, plain) in zip(policy.pairs[::2], policy.pairs[1::2]):
        np.testing.assert_array_equal(fast, plain)
