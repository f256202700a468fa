"""The expert report: table maths, CLI arguments, resume; the 20-seed report itself is marked slow."""

import json

import pytest

from usim.experts.__main__ import main, parse_args, resolve_tasks
from usim.experts.report import (
    EpisodeResult,
    format_table,
    load_results,
    run_report,
    summarise,
    wilson_interval,
)


def _r(task, i, ok, dur=10.0, cat="navigation"):
    return EpisodeResult(task, i, i, cat, ok, dur, 5.0, int(dur * 10), 1, 3, None if ok else "timeout", 0.1)


def test_wilson_and_summary():
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and 0.8 < lo < 0.85
    rows = summarise(
        [_r("A", 0, True, 10), _r("A", 1, False, 99), _r("B", 0, True, 20, "tracking")], ["A", "B"]
    )
    a = rows[0]
    assert a["successes"] == 1 and a["episodes"] == 2 and a["duration_mean_s"] == 10.0  # successes only
    assert [r["task"] for r in rows] == ["A", "B", "[navigation]", "[tracking]", "[all]"]
    table = format_table(rows)
    assert "| A | navigation | 1/2 (50%)" in table and "timeout" in table


def test_cli_rejects_bad_arguments():
    with pytest.raises(SystemExit, match="expected key=value"):
        parse_args(["tasks"])
    with pytest.raises(SystemExit, match="key in"):
        parse_args(["color=red"])
    with pytest.raises(SystemExit, match="valid"):
        resolve_tasks("NoSuchTask")
    assert len(resolve_tasks("all")) == 20


def test_report_writes_table_and_resumes(tmp_path, capsys):
    main(["tasks=GotoWaterTower", "seeds=2", f"out={tmp_path}", "workers=1"])
    assert len(load_results(tmp_path / "episodes.jsonl")) == 2
    md = (tmp_path / "report.md").read_text()
    assert "GotoWaterTower" in md and "python -m usim.experts tasks=GotoWaterTower" in md
    rows = json.loads((tmp_path / "report.json").read_text())
    assert rows[0]["episodes"] == 2
    capsys.readouterr()
    run_report(["GotoWaterTower"], 2, tmp_path, workers=1)
    assert "running" not in capsys.readouterr().out  # nothing left to run
    log = tmp_path / "episodes.jsonl"
    first = log.read_text().splitlines()[0]
    log.write_text(first + "\n" + '{"task": "GotoWaterTower", "ind')  # cut mid-line by an interruption
    run_report(["GotoWaterTower"], 2, tmp_path, workers=1)
    assert "running 1 episodes" in capsys.readouterr().out
    assert sorted(r.index for r in load_results(log)) == [0, 1]


@pytest.mark.slow
def test_twenty_seed_report_every_expert_at_least_90_percent(tmp_path):
    rows = run_report(resolve_tasks("all"), 20, tmp_path, workers=2)
    per_task = [r for r in rows if not r["task"].startswith("[")]
    assert len(per_task) == 20
    low = {r["task"]: r["sr"] for r in per_task if r["sr"] < 0.9}
    assert not low, f"experts below 90% success: {low}"
