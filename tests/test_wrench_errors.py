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
