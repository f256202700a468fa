"""Sanity of the whole protocol on the real USIM tasks and experts (slow: `make test-all`).

The expert, which steers by ground truth, must pass nearly every trial; the uniform-random policy nearly
none. A reduced protocol (first trials of every task) keeps this to minutes; the full 700 is the CLI's.
"""

import pytest

from sim_eval.config import EvalConfig, parse_overrides
from sim_eval.runner import run_eval

pytestmark = pytest.mark.slow


def _run(tmp_path, *extra):
    cfg = parse_overrides(EvalConfig, [f"out={tmp_path / 'run'}", "videos=0", "env.image_size=64", *extra])
    return run_eval(cfg, log=lambda s: None)


def test_expert_passes_at_least_90_percent(tmp_path):
    s = _run(tmp_path, "policy=expert", "tasks=all", "trials=2")
    assert s["overall"]["n"] == 40 and s["run"]["errors"] == 0
    assert s["overall"]["sr"] >= 0.9, s["by_task"]


def test_random_policy_scores_about_zero(tmp_path):
    # one trial per category; a random policy runs to each task's time limit
    tasks = "GotoChargeStation,PickBlue-Factory,TransferRed-Shallow,FollowBoat"
    s = _run(tmp_path, "policy=random", f"tasks={tasks}", "trials=1")
    assert s["overall"]["n"] == 4
    assert s["overall"]["successes"] == 0, s["by_task"]
