"""scripts/tally_trials.py: the independent tally of trials.jsonl that the study's probe tables quote."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from sim_eval.metrics import wilson_interval

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import tally_trials  # noqa: E402


def _trial(task, trial, success, category="navigation", failure=None):
    return {
        "task_id": task,
        "trial": trial,
        "success": success,
        "category": category,
        "spl": 0.5 * success,
        "stage_success": success,
        "failure": failure,
        "final_target_distance": 1.0 + 10 * (not success),
    }


def _write(path: Path, rows) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    (path / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


@pytest.mark.parametrize("k,n", [(0, 8), (1, 8), (3, 48), (3, 160), (8, 8), (15, 48)])
def test_wilson_agrees_with_sim_eval(k, n):
    """Two implementations written apart: the tally's must give sim_eval's interval."""
    assert tally_trials.wilson(k, n) == pytest.approx(wilson_interval(k, n), abs=1e-6)


def test_tally_counts_every_record_across_folders(tmp_path, capsys):
    a = _write(
        tmp_path / "nav",
        [_trial("GotoChargeStation", 0, True), _trial("GotoChargeStation", 1, False, failure="truncated")],
    )
    b = _write(tmp_path / "rest", [_trial("FollowBoat", 0, False, "tracking", "target lost")])
    assert tally_trials.main([str(a), str(b / "trials.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "| GotoChargeStation | 1/2 = 50.0 %" in out and "1 truncated" in out
    assert "| **tracking** | 0/1 = 0.0 %" in out and "| **overall** | 1/3 = 33.3 %" in out


def test_tally_refuses_short_or_doubled_runs(tmp_path):
    a = _write(tmp_path / "nav", [_trial("GotoChargeStation", 0, True)])
    with pytest.raises(SystemExit, match="fewer than the 2 planned"):
        tally_trials.main(["--expect", "2", str(a)])
    with pytest.raises(SystemExit, match="recorded twice"):
        tally_trials.main([str(a), str(a)])
