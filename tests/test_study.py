"""The study driver (scripts/study.py): bad input names the stage; the micro study runs end to end and
every cell of its tables is recomputed here from the run's raw files (trials.jsonl, offline.json)."""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import study  # noqa: E402
import study_paper  # noqa: E402
from study_report import newcombe_difference  # noqa: E402

MODELS = ["u0_tiny", "u0_tiny_no_cap"]


def _wilson(s: int, n: int) -> tuple[float, float]:
    """Wilson score interval, written out independently of sim_eval.metrics."""
    z = 1.959963984540054
    p = s / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (0.0 if s == 0 else c - h, 1.0 if s == n else c + h)


def test_unknown_recipe_and_preset_name_the_stage_and_valid_choices(tmp_path):
    with pytest.raises(study.StudyError, match=r"stage config: unknown recipe\(s\) \['nope'\].*u0_tiny"):
        study.run_study(["preset=micro", f"out={tmp_path}", "models=[u0_tiny,nope]"], log=lambda s: None)
    with pytest.raises(study.StudyError, match=r"unknown study preset 'huge'.*'cpu'.*'micro'"):
        study.run_study(["preset=huge", f"out={tmp_path}"], log=lambda s: None)
    with pytest.raises(study.StudyError, match="stage config"):
        study.run_study(["preset=micro", f"out={tmp_path}", "train.no_such_key=1"], log=lambda s: None)
    with pytest.raises(study.StudyError, match=r"unknown stage\(s\) \['trian'\]"):
        study.run_study(["preset=micro", f"out={tmp_path}", "stages=trian"], log=lambda s: None)


def test_missing_dataset_names_the_stage_and_how_to_resume(tmp_path):
    with pytest.raises(study.StudyError) as err:
        study.run_study(["preset=micro", f"out={tmp_path}", "stages=train"], log=lambda s: None)
    msg = str(err.value)
    assert "stage train/u0_tiny" in msg and "missing" in msg and "python scripts/study.py" in msg


def test_identity_separates_configs_but_not_run_options(tmp_path):
    def folder(*args):
        cfg = study.load_study("micro", list(args))
        return study.Study(cfg, tmp_path, [], log=lambda s: None)

    a, b, c = folder(), folder("train.steps=21"), folder("run.workers=2")
    assert a.dir != b.dir and a.data == b.data  # training differs, the data is shared
    assert a.dir == c.dir  # how many workers is not what the study is
    assert folder("image_size=48").data != a.data
    d = folder("eval.execute_steps={u0_tiny: 4}")  # an evaluation lever: new study, same trained models
    assert d.dir != a.dir and d.train_dir("u0_tiny") == a.train_dir("u0_tiny")
    assert b.train_dir("u0_tiny") != a.train_dir("u0_tiny")


def test_eval_mode_per_model_is_a_lever_with_its_own_identity(tmp_path, monkeypatch):
    def folder(*args):
        return study.Study(study.load_study("micro", list(args)), tmp_path, [], log=lambda s: None)

    a, e = folder(), folder("eval.mode={u0_tiny: ensemble}")
    assert e.dir != a.dir and e.train_dir("u0_tiny") == a.train_dir("u0_tiny")
    assert folder("eval.ensemble_coeff=0.05").dir == a.dir  # unused without an ensembled model
    assert folder("eval.mode={u0_tiny: ensemble}", "eval.ensemble_coeff=0.05").dir != e.dir
    assert "mode" not in study.identity(a.cfg, "sim")["study"]["eval"]  # default presets hash as before
    # the stage passes the loop to sim_eval
    for pol in (e.policy_dir("u0_tiny"), e.policy_dir("u0_tiny_no_cap")):
        pol.mkdir(parents=True)
        (pol / "model.safetensors").write_bytes(b"")
    calls: dict[str, list[str]] = {}
    monkeypatch.setattr(e, "run", lambda stage, args, done=True: calls.setdefault(stage, args))
    e.evaluate("u0_tiny")
    e.evaluate("u0_tiny_no_cap")
    assert "mode=ensemble" in calls["eval/u0_tiny"] and "ensemble_coeff=0.01" in calls["eval/u0_tiny"]
    assert not any(x.startswith(("mode=", "ensemble_coeff=")) for x in calls["eval/u0_tiny_no_cap"])
    from study_report import loop_labels

    trials = [{"mode": "ensemble", "ensemble_coeff": 0.01}, {"mode": "chunk"}]
    assert loop_labels(e, "u0_tiny", trials) == ["chunk", "ensemble (m=0.01)"]
    four = folder("eval.execute_steps={u0_tiny: 4}")
    assert loop_labels(four, "u0_tiny", trials[1:]) == ["chunk (4 per inference)"]
    assert loop_labels(four, "u0_tiny_no_cap", trials[1:]) == ["chunk"]
    bad = [
        (["eval.mode={u0_tiny: ensembel}"], r"eval.mode.u0_tiny='ensembel' is unknown; valid: auto, chunk, "),
        (["eval.mode={nope: chunk}"], r"eval.mode names \['nope'\], not in models"),
        (["eval.mode={u0_tiny: ensemble}", "eval.execute_steps={u0_tiny: 4}"], "chunk mode only"),
        (["eval.ensemble_coeff=.inf"], "finite number"),
    ]
    for args, match in bad:
        with pytest.raises(study.StudyError, match=match):
            study.load_study("micro", args)


def test_paper_tables_are_self_consistent():
    # the ablation's per-task counts sum to the paper's overall 302/700 and 249/700, and to the online
    # table's category SRs (navigation 87.5 %, grasping 30.0 %)
    w, wo = study_paper.ablation_counts(True), study_paper.ablation_counts(False)
    assert w["overall"] == (302, 700) and wo["overall"] == (249, 700)
    assert round(100 * w["navigation"][0] / w["navigation"][1], 1) == 87.5
    assert round(100 * w["grasping"][0] / w["grasping"][1], 1) == 30.0
    assert set(study_paper.ABLATION) == set(__import__("sim_eval.protocol").protocol.PAPER_TASKS)


def test_newcombe_interval_matches_the_published_example():
    # Newcombe (1998), Table II, example (a): 56/70 vs 48/80 -> 0.2000, [0.0524, 0.3339] (method 10)
    d, lo, hi = newcombe_difference(56, 70, 48, 80)
    assert (round(d, 4), round(lo, 4), round(hi, 4)) == (0.2, 0.0524, 0.3339)


@pytest.mark.slow
def test_micro_study_end_to_end_every_cell_from_the_run_files(tmp_path):
    args = ["preset=micro", f"out={tmp_path}", f"docs={tmp_path / 'docs'}", f"models=[{','.join(MODELS)}]"]
    run = study.run_study(args, log=lambda s: None)
    docs = tmp_path / "docs"
    summary = json.loads((docs / "summary.json").read_text())
    readme = (docs / "README.md").read_text()
    assert (docs / "sr_per_task.png").stat().st_size > 1000 and (docs / "budget.png").stat().st_size > 1000
    assert summary["preset"] == "micro" and set(summary["models"]) == set(MODELS)

    rows: dict[str, str] = {}  # the first table with bold model rows is the online table
    for line in readme.splitlines():
        if line.startswith("| **"):
            rows.setdefault(line.split("|")[1].strip(), line)
    for model in MODELS:
        trials = [json.loads(x) for x in (run / "eval" / model / "trials.jsonl").read_text().splitlines()]
        assert {t["task_id"] for t in trials} == {"GotoChargeStation", "FollowBoat"} and len(trials) == 2
        assert {t["mode"] for t in trials} == {"chunk"}
        entry = summary["models"][model]
        for group in ("overall", "navigation", "grasping", "transport", "tracking"):
            mine = [t for t in trials if group == "overall" or t["category"] == group]
            s = sum(bool(t["success"]) for t in mine)
            assert entry[group]["success"] == s and entry[group]["n"] == len(mine)
            if mine:
                assert entry[group]["ci95"] == pytest.approx(list(_wilson(s, len(mine))))
            else:
                assert entry[group]["ci95"] == [0.0, 1.0]
        offline = json.loads((run / "offline" / model / "offline.json").read_text())
        assert entry["ape"]["overall"] == pytest.approx(offline["overall"]["ape"])

        # the online-table row: SR [CI] per category, MTD for tracking, overall (s/n) [CI]
        cells = [c.strip() for c in rows[f"**{model}**"].split("|")[1:-1]]
        assert cells[1] == "this study"
        nav = [t for t in trials if t["category"] == "navigation"]
        s = sum(t["success"] for t in nav)
        lo, hi = _wilson(s, len(nav))
        assert cells[2] == f"{100 * s / len(nav):.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"
        assert cells[4] == cells[5] == cells[6] == cells[7] == "--"  # no grasping/transport trial ran
        # MTD: the paper's, over successful tracking trials ("--" when none succeeded)
        track = [t["mean_target_distance"] for t in trials if t["category"] == "tracking" and t["success"]]
        if track:
            mean = sum(track) / len(track)
            std = math.sqrt(sum((x - mean) ** 2 for x in track) / len(track))
            assert cells[9] == f"{mean:.2f} ± {std:.2f} m"
        else:
            assert cells[9] == "--"
        s = sum(t["success"] for t in trials)
        lo, hi = _wilson(s, len(trials))
        assert (
            cells[10] == f"{100 * s / len(trials):.1f}% ({s}/{len(trials)}) [{100 * lo:.1f}, {100 * hi:.1f}]"
        )
        # offline-table row: category APEs and overall, and the frame count
        ape_row = [r for r in readme.splitlines() if r.startswith(f"| **{model}** | this study | ")][-1]
        ape_cells = [c.strip() for c in ape_row.split("|")[1:-1]]
        for col, cat in zip((2, 3, 4, 5), ("navigation", "grasping", "transport", "tracking")):
            want = offline["by_category"].get(cat)
            assert ape_cells[col] == (f"{want['ape']:.4f}" if want else "--")
        assert ape_cells[6] == f"{offline['overall']['ape']:.4f}" and ape_cells[7] == str(offline["frames"])

    # the CAP ablation row recomputed from both logs
    def counts(model):
        trials = [json.loads(x) for x in (run / "eval" / model / "trials.jsonl").read_text().splitlines()]
        return sum(t["success"] for t in trials), len(trials)

    (sa, na), (sb, nb) = counts("u0_tiny"), counts("u0_tiny_no_cap")
    d, lo, hi = newcombe_difference(sa, na, sb, nb)
    assert (
        f"| overall | {sa}/{na} | {sb}/{nb} | {100 * d:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]" in readme
    )

    # the budget table: one row per point, APE from that point's own offline.json
    budget = re.findall(r"^\| (\d+) \| (\d+) \| ([0-9.]+) \|", readme, flags=re.M)
    assert [int(b[0]) for b in budget] == [10, 20]
    for step, samples, ape in budget:
        tag = "" if step == "20" else f"@{step}"
        want = json.loads((run / "offline" / f"u0_tiny{tag}" / "offline.json").read_text())["overall"]["ape"]
        assert ape == f"{want:.4f}" and int(samples) == int(step) * 4
    snaps = list(tmp_path.glob("train/u0_tiny-*/budget/step_000010/pretrained_model/model.safetensors"))
    assert len(snaps) == 1

    # a second run skips every finished stage (no new session recorded)
    before = json.loads((run / "stages.json").read_text())
    assert study.run_study(args, log=lambda s: None) == run
    after = json.loads((run / "stages.json").read_text())
    assert {k: len(v["sessions"]) for k, v in after.items()} == {
        k: len(v["sessions"]) for k, v in before.items()
    }

    # a failing stage names itself, its log and the command that resumes
    bad = [*args[:3], "models=[u0_tiny]", "train.steps=21", "train.overrides=[train.lr=fast]"]
    with pytest.raises(
        study.StudyError, match=r"stage train/u0_tiny@10 failed \(exit \d+\); its log: .*resume"
    ):
        study.run_study(bad, log=lambda s: None)


def test_a_changed_recipe_or_parent_recipe_trains_a_new_model(tmp_path, monkeypatch):
    recipes = tmp_path / "recipes" / "recipe"
    shutil.copytree(study.RECIPES, recipes)
    shutil.copy(study.RECIPES.parent / "config.yaml", recipes.parent / "config.yaml")
    monkeypatch.setattr(study, "RECIPES", recipes)
    before = {m: study.model_fingerprint(m) for m in ("u0_tiny", "groot_n15_tiny", "pi05_tiny")}
    with open(recipes / "u0_tiny.yaml", "a") as f:
        f.write("\n# an edit\n")
    after = {m: study.model_fingerprint(m) for m in before}
    assert after["u0_tiny"] != before["u0_tiny"]
    assert after["groot_n15_tiny"] != before["groot_n15_tiny"]  # inherits u0_tiny via u0_tiny_no_cap
    assert after["pi05_tiny"] == before["pi05_tiny"]
    cfg = study.load_study("micro", [])
    folder = study.Study(cfg, tmp_path / "out", [], log=lambda s: None).train_dir("u0_tiny")
    monkeypatch.setattr(study, "RECIPES", study.ROOT / "recipes" / "recipe")
    assert study.Study(cfg, tmp_path / "out", [], log=lambda s: None).train_dir("u0_tiny") != folder
