"""scripts/wrench_errors.py: thruster commands as body wrenches, on real USIM rollouts (no cameras)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import wrench_errors  # noqa: E402


def test_axis_table_figures():
    expert = np.array([[1.0, 0, 0, 0, 0, 0.0], [3.0, 0, 0, 0, 0, 0.0]])
    policy = np.array([[2.0, 0, 0, 0, 0, 1.5], [5.0, 0, 0, 0, 0, -1.5]])
    table = wrench_errors.axis_table(expert, policy, yaw_quadratic_damping=1.5)
    assert table["X"] == {"expert_abs": 2.0, "error_abs": 1.5, "corr": 1.0}
    assert table["Y"]["corr"] is None  # both sides constant: no correlation to report
    # |N| = 1.5 N·m against N_r|r| = 1.5 N·m s²: a steady 1 rad/s
    assert table["N"]["error_abs"] == 1.5
    assert table["N"]["yaw_rate_deg_s"] == pytest.approx(np.degrees(1.0), abs=0.01)


def test_the_expert_matches_itself_and_random_does_not(capsys):
    """Queried at every step, sim_eval's expert policy (noise off, the trial's seed) gives the driving
    expert's own commands: zero error on every axis. Random commands miss on every axis."""
    args = ["FollowBoat", "--trials", "1", "--steps", "30", "--no-cameras"]
    assert wrench_errors.main(["expert", *args, "--every", "1"]) == 0
    assert wrench_errors.main(["random", *args, "--every", "5"]) == 0
    expert, rand = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert expert["queries"] == 30 and rand["queries"] == 6
    assert all(row["error_abs"] == 0.0 for row in expert["axes"].values())
    assert expert["axes"]["X"]["expert_abs"] > 1.0  # the expert does thrust: the check is not vacuous
    assert all(row["error_abs"] > 0.0 for row in rand["axes"].values())
    assert rand["axes"]["N"]["yaw_rate_deg_s"] > 10.0


def test_samples_measure_the_sampling_spread(tmp_path, capsys, one_torch_thread):
    """Asked several times at each state, a flow-matching policy (a tiny random U0) spreads on every axis;
    one answer reports no spread; a policy that re-plans from the true state cannot be re-asked."""
    from sim_eval.testing import tiny_u0_checkpoint

    ckpt = tmp_path / "u0"
    tiny_u0_checkpoint(ckpt)
    args = ["FollowBoat", "--trials", "1", "--steps", "20", "--every", "5"]
    assert wrench_errors.main([str(ckpt), *args, "--samples", "3"]) == 0
    assert wrench_errors.main(["random", *args, "--no-cameras"]) == 0
    sampled, single = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert sampled["samples"] == 3 and sampled["queries"] == 4
    assert all(v > 0.0 for v in sampled["spread"].values())
    assert set(sampled["mean_of_samples"]) == set(wrench_errors.AXES)
    assert "spread" not in single and "mean_of_samples" not in single
    for bad in (["expert", "--samples", "2", "--no-cameras"], ["random", "--samples", "0", "--no-cameras"]):
        with pytest.raises(SystemExit):
            wrench_errors.main([bad[0], *args, *bad[1:]])
    assert "re-plans from the true state" in capsys.readouterr().err
