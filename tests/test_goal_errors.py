"""scripts/goal_errors.py: a real USIM trial (cameras off) replayed with the expert."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import goal_errors  # noqa: E402


def test_goal_split_parts():
    assert goal_errors.goal_split([3.0, 4.0, -1.5, 0.1, 0.2, 0.3]) == {"h": 5.0, "z": -1.5}


def test_the_expert_reaches_the_goal_and_the_split_adds_up(capsys):
    """The expert succeeds on the protocol's first GotoChargeStation trial, so its closest approach is
    within the task's success radius, and the parts of the offset make up the reported distance."""
    from usim.tasks.base import get_task

    assert goal_errors.main(["expert", "GotoChargeStation", "--trials", "1", "--no-cameras"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1 and rows[0]["success"] and rows[0]["failure"] is None
    radius = get_task("GotoChargeStation").success_radius_m
    assert rows[0]["closest_distance"] <= radius + 1e-6
    end = rows[0]["final"]
    assert rows[0]["final_distance"] == pytest.approx((end["h"] ** 2 + end["z"] ** 2) ** 0.5, abs=0.02)
    assert rows[0]["final_depth"] > 0
