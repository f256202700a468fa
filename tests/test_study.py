"""The study driver (scripts/study.py): bad input names the stage; the micro study runs end to end and
every cell of its tables is recomputed here from the run's raw files (trials.jsonl, offline.json)."""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import study  # noqa: E402
import study_paper  # noqa: E402
from study_report import newcombe_difference  # noqa: E402

TASKS = {"GotoChargeStation", "FollowBoat"}  # the micro presets' two tasks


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


def test_the_physics_engines_version_is_part_of_the_data_identity(tmp_path, monkeypatch):
    """MuJoCo 4.1.0 and 4.2.0 replay the same grasping seed along different contact paths
    (docs/study/levers.md, thirteenth sitting): data and trials of two engines must not share a folder."""
    cfg = study.load_study("micro", [])
    a = study.Study(cfg, tmp_path, [], log=lambda s: None)
    assert a.ident["sim"].endswith(f"+mujoco-{study.engine_version()}")
    monkeypatch.setattr(study, "engine_version", lambda: "0.0.1")
    b = study.Study(cfg, tmp_path, [], log=lambda s: None)
    assert b.ident["sim"].endswith("+mujoco-0.0.1")
    assert a.data != b.data and a.dir != b.dir and a.train_dir("u0_tiny") != b.train_dir("u0_tiny")


def test_a_legacy_sim_key_finds_study_folders_made_before_the_engine_joined_it(tmp_path):
    def folder(*args):
        return study.Study(study.load_study("micro", list(args)), tmp_path, [], log=lambda s: None)

    new, old = folder(), folder("run.legacy_sim_key=true")
    assert old.ident["sim"] == study.sim_fingerprint(engine=False) and "+mujoco-" not in old.ident["sim"]
    assert new.ident["sim"].startswith(old.ident["sim"] + "+mujoco-")
    assert old.dir != new.dir and old.data != new.data
    assert old.dir == folder("run.legacy_sim_key=true", "run.workers=2").dir  # a run option still


def _finish_stage(s, stage: str, args: list[str], out: Path, marker: str) -> None:
    """What a finished offline/eval stage leaves: its results folder and its record."""
    out.mkdir(parents=True)
    (out / marker).write_text(json.dumps({"stage": stage, "folder": s.dir.name}))
    s._record(stage, 60.0, (1.0, 1.0), True, study.command_text(args), cpu=50.0)


def test_an_unchanged_stage_is_adopted_from_a_sibling_study(tmp_path, monkeypatch):
    """An evaluation lever on one model re-runs that model's stages; the others' identical commands were
    already run for the sibling study on the same simulator and data, so their results are copied."""

    def folder(*args):
        return study.Study(study.load_study("micro", list(args)), tmp_path, [], log=lambda s: None)

    a, b = folder(), folder("eval.execute_steps={u0_tiny: 4}")
    assert a.dir != b.dir and a.data == b.data
    for model in ("u0_tiny", "u0_tiny_no_cap"):
        pol = a.policy_dir(model)
        pol.mkdir(parents=True)
        (pol / "model.safetensors").write_bytes(b"")
        (a.data / "meta").mkdir(parents=True, exist_ok=True)
        (a.data / "meta" / "split.json").write_text("{}")
    done = {"offline": "offline.json", "eval": "summary.json"}
    monkeypatch.setattr(
        a,
        "run",
        lambda stage, args, done_=True: _finish_stage(
            a, stage, args, a.dir / stage, done[stage.split("/")[0]]
        ),
    )
    for model in ("u0_tiny", "u0_tiny_no_cap"):
        a.offline(model)
        a.evaluate(model)
    ran: list[str] = []
    monkeypatch.setattr(b, "run", lambda stage, args, done=True: ran.append(stage))
    for model in ("u0_tiny", "u0_tiny_no_cap"):
        b.offline(model)
        b.evaluate(model)
    assert ran == ["eval/u0_tiny"]  # the one stage whose command differs (execute_steps=4)
    recs = b.records()
    for stage in ("offline/u0_tiny", "offline/u0_tiny_no_cap", "eval/u0_tiny_no_cap"):
        assert recs[stage]["adopted_from"] == a.dir.name and recs[stage]["done"]
        assert recs[stage]["seconds"] == 60.0  # what it cost where it ran
        marker = done[stage.split("/")[0]]
        assert json.loads((b.dir / stage / marker).read_text())["folder"] == a.dir.name
    assert "eval/u0_tiny" not in recs
    from study_report import stage_table

    assert any(f"adopted from {a.dir.name}" in line for line in stage_table(b))
    # another simulator (or data) is never a source; a stage started here resumes here
    c = study.Study(study.load_study("micro", ["run.legacy_sim_key=true"]), tmp_path, [], log=lambda s: None)
    assert not c.adopt("eval/u0_tiny_no_cap", [], c.dir / "eval" / "u0_tiny_no_cap", "summary.json")
    d = folder("eval.execute_steps={u0_tiny_no_cap: 4}")
    (d.dir / "eval" / "u0_tiny").mkdir(parents=True)  # an interrupted local run
    monkeypatch.setattr(d, "run", lambda stage, args, done=True: ran.append(stage))
    d.evaluate("u0_tiny")
    assert ran[-1] == "eval/u0_tiny" and "eval/u0_tiny" not in d.records()


def test_eval_mode_per_model_is_a_lever_with_its_own_identity(tmp_path, monkeypatch):
    def folder(*args):
        return study.Study(study.load_study("micro", list(args)), tmp_path, [], log=lambda s: None)

    own = "eval.execute_steps.u0_tiny=0"  # the cpu preset's 8 per inference is chunk mode's
    a, e = folder(), folder("eval.mode={u0_tiny: ensemble}", own)
    assert e.dir != a.dir and e.train_dir("u0_tiny") == a.train_dir("u0_tiny")
    assert folder("eval.ensemble_coeff=0.05").dir == a.dir  # unused without an ensembled model
    assert folder("eval.mode={u0_tiny: ensemble}", own, "eval.ensemble_coeff=0.05").dir != e.dir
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
    assert loop_labels(four, "u0_tiny_no_cap", trials[1:]) == ["chunk (8 per inference)"]  # the preset's
    assert loop_labels(folder("eval.execute_steps.u0_tiny_no_cap=0"), "u0_tiny_no_cap", trials[1:]) == [
        "chunk"
    ]
    bad = [
        (["eval.mode={u0_tiny: ensembel}"], r"eval.mode.u0_tiny='ensembel' is unknown; valid: auto, chunk, "),
        (["eval.mode={nope: chunk}"], r"eval.mode names \['nope'\], not a study model; valid: .*u0_tiny"),
        (["eval.mode={u0_tiny: ensemble}", "eval.execute_steps={u0_tiny: 4}"], "chunk mode only"),
        (
            ["eval.mode={u0_tiny: receding}"],
            r"chunk mode only.*eval.execute_steps.u0_tiny=0 is the policy's own",
        ),
        (["eval.ensemble_coeff=.inf"], "finite number"),
    ]
    for args, match in bad:
        with pytest.raises(study.StudyError, match=match):
            study.load_study("micro", args)


def test_lerobot_rows_are_validated_like_recipes(tmp_path):
    def load(*args):
        return study.run_study(["preset=micro", f"out={tmp_path}", "stages=", *args], log=lambda s: None)

    with pytest.raises(
        study.StudyError, match=r"unknown recipe\(s\) \['lerobot_actt'\].*lerobot rows \['lerobot_act'\]"
    ):
        load("models=[u0_tiny,lerobot_actt]")
    with pytest.raises(study.StudyError, match=r"budget.model='lerobot_act' is a lerobot row"):
        load("models=[u0_tiny,lerobot_act]", "budget.model=lerobot_act")
    with pytest.raises(study.StudyError, match=r"execute_steps names lerobot row\(s\) \['lerobot_act'\]"):
        load("models=[u0_tiny,lerobot_act]", "eval.execute_steps={lerobot_act: 4}")
    with pytest.raises(study.StudyError, match=r"train.per_model.lerobot_act takes lerobot-train options"):
        load("models=[u0_tiny,lerobot_act]", "train.per_model={lerobot_act: [train.lr=1]}")
    with pytest.raises(study.StudyError, match="lists a model twice"):
        load("models=[u0_tiny,u0_tiny]")
    assert study.load_study("cpu", []).models[-1] == "lerobot_act"  # a further row, after the paper's


def test_lerobot_train_command_same_data_budget_seed_and_resume(tmp_path):
    """lerobot-train gets the study's train split, steps, batch size and seed; with a checkpoint it
    resumes (``--resume`` + that checkpoint's config) instead of starting over."""
    cfg = study.load_study(
        "micro", ["models=[u0_tiny,lerobot_act]", "train.per_model={lerobot_act: [--policy.n_heads=4]}"]
    )
    from u0.testing import write_synthetic_dataset
    from u0.training.data import dataset_stats, split_stats

    s = study.Study(cfg, tmp_path, [], log=lambda m: None)
    write_synthetic_dataset(s.data, num_episodes=4, episode_length=6, image_size=16, test_episodes=(1,))
    args = s._lerobot_train_args("lerobot_act")
    opts = dict(a.split("=", 1) for a in args[2:])
    assert args[:2] == ["-m", "lerobot.scripts.lerobot_train"]
    assert opts["--dataset.episodes"] == "[0,2,3]"  # the train split (meta/split.json)
    # lerobot-train reads the same files, but its normaliser's stats.json is the train split's alone
    view = Path(opts["--dataset.root"])
    assert view != s.data and (view / "data").resolve() == (s.data / "data").resolve()
    train, full = split_stats(s.data, "train"), dataset_stats(s.data)
    seen = json.loads((view / "meta" / "stats.json").read_text())
    for key in ("action", "observation.state"):
        assert seen[key]["max"] == pytest.approx(np.asarray(train[key]["max"]).tolist())
    assert seen["observation.state"]["max"] != pytest.approx(
        np.asarray(full["observation.state"]["max"]).tolist()
    )
    assert (opts["--steps"], opts["--batch_size"], opts["--seed"]) == ("20", "4", "0")
    assert opts["--policy.type"] == "act" and opts["--policy.n_heads"] == "4"
    assert opts["--output_dir"] == str(s.lerobot_run("lerobot_act"))
    assert s.policy_dir("lerobot_act") == s.lerobot_run("lerobot_act") / "checkpoints/000020/pretrained_model"
    assert s.policy_spec("lerobot_act", s.policy_dir("lerobot_act")).startswith("lerobot:")
    # a run folder with no checkpoint (killed early) is cleared: lerobot-train refuses an existing one
    (s.lerobot_run("lerobot_act") / "logs").mkdir(parents=True)
    s._lerobot_train_args("lerobot_act")
    assert not s.lerobot_run("lerobot_act").exists()
    last = s.lerobot_run("lerobot_act") / "checkpoints" / "last" / "pretrained_model"
    last.mkdir(parents=True)
    (last / "train_config.json").write_text("{}")
    assert s._lerobot_train_args("lerobot_act")[2:] == [
        "--resume=true",
        f"--config_path={last / 'train_config.json'}",
        "--num_workers=0",  # how to run, not what: a resumed run takes the preset's, not its first one's
    ]
    # its own options are part of the trained model's key; train.py overrides are not
    other = study.Study(
        study.load_study("micro", ["models=[u0_tiny,lerobot_act]", "train.overrides=[train.ema=0.99]"]),
        tmp_path,
        [],
        log=lambda m: None,
    )
    assert other.train_dir("lerobot_act") != s.train_dir("lerobot_act")  # per_model differs
    plain = study.Study(
        study.load_study("micro", ["models=[u0_tiny,lerobot_act]"]), tmp_path, [], log=lambda m: None
    )
    assert other.train_dir("lerobot_act") == plain.train_dir("lerobot_act")
    assert other.train_dir("u0_tiny") != plain.train_dir("u0_tiny")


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


def _pm(values: list[float], unit: str = "") -> str:
    """mean ± population std, as the paper's tables print it ("--" for no value)."""
    if not values:
        return "--"
    mean = sum(values) / len(values)
    std = math.sqrt(sum((x - mean) ** 2 for x in values) / len(values))
    return f"{mean:.2f} ± {std:.2f}{unit}"


def _sr(trials: list[dict], counts: bool = False, ci: bool = True) -> str:
    if not trials:
        return "--"
    s, n = sum(bool(t["success"]) for t in trials), len(trials)
    lo, hi = _wilson(s, n)
    return (
        f"{100 * s / n:.1f}%"
        + (f" ({s}/{n})" if counts else "")
        + (f" [{100 * lo:.1f}, {100 * hi:.1f}]" if ci else "")
    )


def _second(category: str, trials: list[dict]) -> str:
    """The paper's second column per category, from the trial records alone."""
    if not trials:
        return "--"
    won = [t for t in trials if t["success"]]
    if category == "navigation":
        return _pm([t["path_efficiency"] for t in won])
    if category == "grasping":
        return f"{sum(t['duration_s'] for t in won) / len(won):.1f} s" if won else "--"
    if category == "transport":
        return f"{100 * sum(bool(t['stage_success'] or t['success']) for t in trials) / len(trials):.1f}%"
    return _pm([t["mean_target_distance"] for t in won], " m")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.split("|")[1:-1]]


def _section(readme: str, title: str) -> list[str]:
    """The lines of one ``## title`` section of the report."""
    start = readme.index(f"## {title}")
    end = readme.find("\n## ", start + 1)
    return readme[start : end if end > 0 else None].splitlines()


def _trials(run: Path, name: str) -> list[dict]:
    return [json.loads(x) for x in (run / "eval" / name / "trials.jsonl").read_text().splitlines()]


def check_every_cell(run: Path, docs: Path, preset: str, models: list[str], steps: int, batch: int) -> None:
    """Recompute every cell of the study's tables and summary.json from the run's raw files."""
    summary = json.loads((docs / "summary.json").read_text())
    readme = (docs / "README.md").read_text()
    assert (docs / "sr_per_task.png").stat().st_size > 1000 and (docs / "budget.png").stat().st_size > 1000
    assert summary["preset"] == preset and list(summary["models"]) == models
    online = {_cells(r)[0]: _cells(r) for r in _section(readme, "Online evaluation") if r.startswith("| **")}
    offline = {_cells(r)[0]: _cells(r) for r in _section(readme, "Offline APE") if r.startswith("| **")}
    speed = {_cells(r)[0]: _cells(r) for r in _section(readme, "Control loops") if r.startswith("| ")}
    per_task = [r for r in _section(readme, "Per task") if r.startswith("| ") and not r.startswith("| Task")]
    per_task = {_cells(r)[0]: _cells(r) for r in per_task if not r.startswith("|---")}
    assert set(per_task) == TASKS
    order = ("navigation", "grasping", "transport", "tracking")
    for k, model in enumerate(models):
        trials = _trials(run, model)
        assert {t["task_id"] for t in trials} == TASKS and len(trials) == len(TASKS)
        entry = summary["models"][model]
        for group in ("overall", *order):
            mine = [t for t in trials if group == "overall" or t["category"] == group]
            s = sum(bool(t["success"]) for t in mine)
            assert entry[group]["success"] == s and entry[group]["n"] == len(mine)
            want = list(_wilson(s, len(mine))) if mine else [0.0, 1.0]
            assert entry[group]["ci95"] == pytest.approx(want)

        # online-table row: SR [CI] and the second metric per category, overall (s/n) [CI]
        cells = online[f"**{model}**"]
        assert cells[1] == "this study"
        for j, cat in enumerate(order):
            mine = [t for t in trials if t["category"] == cat]
            assert cells[2 + 2 * j] == _sr(mine) and cells[3 + 2 * j] == _second(cat, mine), (model, cat)
        assert cells[10] == _sr(trials, counts=True)

        # per-task table: "SR (s/n) · second metric" per model, after the two paper columns
        for t in trials:
            assert (
                per_task[t["task_id"]][3 + k]
                == f"{_sr([t], counts=True, ci=False)} · {_second(t['category'], [t])}"
            )

        # offline table: category APEs, overall, test frames; summary.json's APE
        raw = run / "offline" / model / "offline.json"
        o = json.loads(raw.read_text())
        assert entry["ape"]["overall"] == pytest.approx(o["overall"]["ape"])
        for col, cat in enumerate(order, start=2):
            want = o["by_category"].get(cat)
            assert offline[f"**{model}**"][col] == (f"{want['ape']:.4f}" if want else "--")
        assert offline[f"**{model}**"][6:] == [f"{o['overall']['ape']:.4f}", str(o["frames"])]

        # control loop and speed: modes, inference ms, trials/h from the trials; loss from metrics.jsonl
        row = speed[model]
        executed = json.loads((run / "eval" / model / "run.json").read_text())["execute_steps"]
        per = f" ({executed} per inference)" if executed else ""  # what sim_eval ran, from its run.json
        assert row[1] == ", ".join(
            sorted({t["mode"] + (per if t["mode"] == "chunk" else "") for t in trials})
        )
        assert row[4] == f"{sum(t['infer_ms_mean'] for t in trials) / len(trials):.1f}"
        assert row[5] == f"{3600 * len(trials) / sum(t['wall_s'] for t in trials):.0f}"
        (trained,) = (run.parent / "train").glob(f"{model}-*")  # the one run of this model
        log = trained / "metrics.jsonl"
        if log.exists():  # train.py's log; lerobot-train keeps its own
            last = json.loads(log.read_text().splitlines()[-1])
            assert row[2:4] == [f"{last['samples_per_s']:.1f}", f"{last['loss']:.4f}"]
        else:
            assert row[2:4] == ["--", "--"]

    # the CAP ablation rows recomputed from both logs
    if not {"u0_tiny", "u0_tiny_no_cap"} <= set(models):
        assert "(needs u0_tiny and u0_tiny_no_cap evaluated)" in readme
    else:
        _check_cap(run, readme)
    _check_budget(run, readme, steps, batch)


def _check_cap(run: Path, readme: str) -> None:
    order = ("navigation", "grasping", "transport", "tracking")
    cap = _section(readme, "CAP ablation")
    a, b = _trials(run, "u0_tiny"), _trials(run, "u0_tiny_no_cap")
    for group in ("overall", *order):
        ma = [t for t in a if group == "overall" or t["category"] == group]
        mb = [t for t in b if group == "overall" or t["category"] == group]
        rows = [r for r in cap if r.startswith(f"| {group} |")]
        if not ma:
            assert not rows
            continue
        (sa, na), (sb, nb) = (
            (sum(t["success"] for t in ma), len(ma)),
            (sum(t["success"] for t in mb), len(mb)),
        )
        d, lo, hi = newcombe_difference(sa, na, sb, nb)
        want = f"| {group} | {sa}/{na} | {sb}/{nb} | {100 * d:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}] |"
        assert len(rows) == 1 and rows[0].startswith(want)


def _check_budget(run: Path, readme: str, steps: list[int], batch: int) -> None:
    """The budget table: one row per point, APE and SR from that point's own files."""
    budget = re.findall(r"^\| (\d+) \| (\d+) \| ([0-9.]+) \| (.*) \|$", readme, flags=re.M)
    assert [int(r[0]) for r in budget] == steps
    for step, samples, ape, sr in budget:
        tag = "" if int(step) == steps[-1] else f"@{step}"
        want = json.loads((run / "offline" / f"u0_tiny{tag}" / "offline.json").read_text())["overall"]["ape"]
        assert ape == f"{want:.4f}" and int(samples) == int(step) * batch
        assert sr == _sr(_trials(run, f"u0_tiny{tag}"), counts=True)


def test_micro_study_end_to_end_every_cell_from_the_run_files(tmp_path):
    """The fast end-to-end test (``make test``): collect -> train -> APE -> closed loop -> report."""
    args = ["preset=micro", f"out={tmp_path}", f"docs={tmp_path / 'docs'}"]
    run = study.run_study(args, log=lambda s: None)
    models = list(study.load_study("micro", []).models)
    assert models == ["u0_tiny", "u0_tiny_no_cap"]
    check_every_cell(run, tmp_path / "docs", "micro", models, steps=[20], batch=4)
    assert {t["mode"] for m in models for t in _trials(run, m)} == {"chunk"}  # U0's paper control loop
    stages = json.loads((run / "stages.json").read_text())
    assert all(rec["done"] and rec["cpu_s"] > 0 for rec in stages.values())

    # a second run skips every finished stage (no new session recorded)
    assert study.run_study(args, log=lambda s: None) == run
    after = json.loads((run / "stages.json").read_text())
    assert {k: len(v["sessions"]) for k, v in after.items()} == {
        k: len(v["sessions"]) for k, v in stages.items()
    }

    # a folder's report from its own study.json (today's presets may have moved on since it ran)
    first = (tmp_path / "docs" / "README.md").read_text()
    assert study.run_study([f"study={run}", f"docs={tmp_path / 'again'}"], log=lambda s: None) == run
    again = (tmp_path / "again" / "README.md").read_text()
    assert f"`python scripts/study.py stages=report study={run} " in again

    def but_the_command(text: str) -> list[str]:
        return [line for line in text.splitlines() if not line.startswith("- command:")]

    assert but_the_command(again) == but_the_command(first)
    with pytest.raises(study.StudyError, match="study=<folder> writes that folder's report only"):
        study.run_study([f"study={run}", "train.steps=3"], log=lambda s: None)
    with pytest.raises(study.StudyError, match="holds no study"):
        study.run_study([f"study={tmp_path / 'docs'}"], log=lambda s: None)

    # a training not yet finished has no final loss: the report says which step its last log is from
    recs = json.loads((run / "stages.json").read_text())
    recs["train/u0_tiny_no_cap"]["done"] = False
    (run / "stages.json").write_text(json.dumps(recs))
    study.run_study([*args, "stages=report"], log=lambda s: None)
    speed = _section((tmp_path / "docs" / "README.md").read_text(), "Control loops")
    row = next(_cells(r) for r in speed if r.startswith("| u0_tiny_no_cap |"))
    assert row[3].endswith(" at step 20 (training)")
    assert "training" not in next(_cells(r) for r in speed if r.startswith("| u0_tiny |"))[3]

    # a failing stage names itself, its log and the command that resumes
    bad = [*args, "models=[u0_tiny]", "train.steps=21", "train.overrides=[train.lr=fast]"]
    with pytest.raises(study.StudyError, match=r"stage train/u0_tiny failed \(exit \d+\); its log: .*resume"):
        study.run_study(bad, log=lambda s: None)


@pytest.mark.slow
def test_micro_all_study_every_model_and_a_budget_point(tmp_path):
    """Every study model of the cpu preset at micro scale, with u0_tiny's mid-budget snapshot."""
    models = list(study.load_study("micro_all", []).models)
    assert models == list(study.load_study("cpu", []).models)  # the slow test follows the study's list
    args = ["preset=micro_all", f"out={tmp_path}", f"docs={tmp_path / 'docs'}"]
    run = study.run_study(args, log=lambda s: None)
    check_every_cell(run, tmp_path / "docs", "micro_all", models, steps=[10, 20], batch=4)
    snaps = list(tmp_path.glob("train/u0_tiny-*/budget/step_000010/pretrained_model/model.safetensors"))
    assert len(snaps) == 1

    # a failing budget-point stage names itself too
    bad = [*args[:3], "models=[u0_tiny]", "train.steps=21", "train.overrides=[train.lr=fast]"]
    with pytest.raises(study.StudyError, match=r"stage train/u0_tiny@10 failed \(exit \d+\); its log"):
        study.run_study(bad, log=lambda s: None)


def test_the_budget_curve_runs_right_after_its_model(tmp_path, monkeypatch):
    """A study spread over sittings gets the budget curve with its model, not after the last row."""
    calls = []
    for name in ("collect", "train", "offline", "evaluate", "budget"):
        monkeypatch.setattr(study.Study, name, lambda self, *a, _n=name: calls.append((_n, *a)))
    models = "models=[u0_tiny_no_cap,u0_tiny,pi05_tiny]"
    args = [f"out={tmp_path}", "stages=collect,train,offline,eval", models]
    study.run_study(args, log=lambda s: None)
    assert calls.index(("budget",)) == calls.index(("evaluate", "u0_tiny")) + 1
    assert calls.count(("budget",)) == 1
    calls.clear()
    study.run_study([*args[:1], "stages=collect,train,eval", *args[2:]], log=lambda s: None)
    assert ("budget",) not in calls  # the curve needs both its offline and closed-loop stages


def test_a_code_edit_during_a_run_keeps_the_models_folder_for_that_run(tmp_path, monkeypatch):
    """Taken once per driver run: an edit while a model trains must not send its offline and eval stages
    to a folder with no checkpoint (the next run keys it by the new code and retrains)."""
    cfg = study.load_study("micro", [])
    s = study.Study(cfg, tmp_path, [], log=lambda m: None)
    first = s.train_dir("u0_tiny")
    monkeypatch.setattr(study, "model_fingerprint", lambda model: "edited")
    assert s.train_dir("u0_tiny") == first
    assert study.Study(cfg, tmp_path, [], log=lambda m: None).train_dir("u0_tiny") != first


def test_a_changed_recipe_or_parent_recipe_trains_a_new_model(tmp_path, monkeypatch):
    recipes = tmp_path / "recipes" / "recipe"
    shutil.copytree(study.RECIPES, recipes)
    shutil.copy(study.RECIPES.parent / "config.yaml", recipes.parent / "config.yaml")
    monkeypatch.setattr(study, "RECIPES", recipes)
    before = {m: study.model_fingerprint(m) for m in ("u0_tiny", "groot_n15_tiny", "pi05_tiny")}
    with open(recipes / "u0_tiny.yaml", "a") as f:
        f.write("\n# a comment changes no weight\n")
    assert {m: study.model_fingerprint(m) for m in before} == before
    text = (recipes / "u0_tiny.yaml").read_text()
    assert "  lr: 3.0e-4\n" in text
    (recipes / "u0_tiny.yaml").write_text(text.replace("  lr: 3.0e-4\n", "  lr: 2.0e-4\n", 1))
    after = {m: study.model_fingerprint(m) for m in before}
    assert after["u0_tiny"] != before["u0_tiny"]
    assert after["groot_n15_tiny"] != before["groot_n15_tiny"]  # inherits u0_tiny via u0_tiny_no_cap
    assert after["pi05_tiny"] == before["pi05_tiny"]
    cfg = study.load_study("micro", [])
    folder = study.Study(cfg, tmp_path / "out", [], log=lambda s: None).train_dir("u0_tiny")
    monkeypatch.setattr(study, "RECIPES", study.ROOT / "recipes" / "recipe")
    assert study.Study(cfg, tmp_path / "out", [], log=lambda s: None).train_dir("u0_tiny") != folder


@pytest.mark.slow
def test_micro_study_with_lerobot_act(tmp_path):
    """lerobot's ACT as a study row: lerobot-train on the study's split/budget/seed, its offline APE and
    closed loop through sim_eval (policy=lerobot:...), in every table and summary.json."""
    pytest.importorskip("lerobot")
    args = ["preset=micro", f"out={tmp_path}", f"docs={tmp_path / 'docs'}", "models=[u0_tiny,lerobot_act]"]
    run = study.run_study(args, log=lambda s: None)
    check_every_cell(run, tmp_path / "docs", "micro", ["u0_tiny", "lerobot_act"], steps=[20], batch=4)
    trained = next(tmp_path.glob("train/lerobot_act-*/lerobot/checkpoints/000020/pretrained_model"))
    kept = sorted(p.name for p in trained.parents[1].iterdir())
    assert kept == ["000015", "000020", "last"]  # older checkpoints pruned, like train.py's keep_last=2
    cfg = json.loads((trained / "train_config.json").read_text())
    split = json.loads(next(tmp_path.glob("data-*[0-9a-f]/meta/split.json")).read_text())
    assert (cfg["steps"], cfg["batch_size"], cfg["seed"]) == (20, 4, 0)
    assert cfg["dataset"]["episodes"] == split["train"] and cfg["policy"]["type"] == "act"
    assert {t["mode"] for t in _trials(run, "lerobot_act")} == {"receding"}  # lerobot's own action queue
    # its normaliser was fitted on the train split's stats, like every train.py model's
    from safetensors.torch import load_file

    from u0.training.data import split_stats

    data = next(p for p in tmp_path.glob("data-*") if p.is_dir() and not p.name.endswith("-lerobot"))
    train = split_stats(data, "train")
    saved = load_file(next(trained.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")))
    for key in ("action", "observation.state"):
        np.testing.assert_allclose(saved[f"{key}.mean"].numpy(), np.asarray(train[key]["mean"]), rtol=1e-5)
    stages = json.loads((run / "stages.json").read_text())
    assert stages["train/lerobot_act"]["done"] and stages["offline/lerobot_act"]["done"]
    offline = json.loads((run / "offline" / "lerobot_act" / "offline.json").read_text())
    assert offline["horizon"] == 16 and offline["policy"].startswith("lerobot:")  # its 16-step chunk
    assert study.run_study(args, log=lambda s: None) == run  # finished: nothing reruns
    after = json.loads((run / "stages.json").read_text())
    assert {k: len(v["sessions"]) for k, v in after.items()} == {
        k: len(v["sessions"]) for k, v in stages.items()
    }

    # interrupted after its step-15 checkpoint: the next run resumes there (lerobot's --resume restores
    # the data order, optimiser and scheduler) and trains the 5 missing steps. Not bit-identical to the
    # uninterrupted run (measured: it differs), so the check is that it resumed and trained on.
    import torch

    at15 = load_file(trained.parents[1] / "000015" / "pretrained_model" / "model.safetensors")
    checkpoints = trained.parents[1]
    shutil.rmtree(checkpoints / "000020")
    (checkpoints / "last").unlink()
    (checkpoints / "last").symlink_to("000015")
    study.run_study([*args, "stages=train"], log=lambda s: None)
    log = (run / "logs" / "train_lerobot_act.log").read_text()
    assert "--resume=true" in log.split("\n$ ")[-1] and "Resuming data order" in log
    assert "Resuming data order at epoch 1, sample 20" in log  # 15 steps x 4 samples over 40 frames
    again = load_file(trained / "model.safetensors")
    assert json.loads((trained / "train_config.json").read_text())["steps"] == 20
    assert not all(torch.equal(at15[k], again[k]) for k in at15)


def test_cpu_preset_weights_name_real_tasks():
    """The default preset's task weights compose into train.py's config (Hydra once refused them: the default
    was ``{}``) and name the preset's tasks, so a typo fails here, not after the collection (make_sampler
    would refuse it only then)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from usim.collect.config import episode_plan, parse_overrides
    from usim.collect.usim_source import UsimSource

    cfg = study.load_study("cpu", [])
    catalogue = UsimSource().catalogue()  # the registered tasks (no simulator is built)
    plan = episode_plan(parse_overrides([f"preset={cfg.collect.preset}"]), catalogue)
    parsed = OverridesParser.create().parse_overrides(list(cfg.train.overrides))
    values = {o.key_or_group: o.value() for o in parsed}
    assert values["data.balance_by"] == "task_id"
    weights = values["data.group_weights"]
    assert set(weights) <= set(plan), set(weights) - set(plan)  # every weighted task is collected
    navigation = {t for t in plan if catalogue[t].category == "navigation"}
    # the documented recipe (recipes/study/cpu.yaml): every navigation task the same weight, above every
    # other task's; a task left out keeps the default weight 1 (the grasping tasks)
    assert len(navigation) == 6 and len({weights.get(t) for t in navigation}) == 1
    nav_weight = weights[next(iter(navigation))]
    assert all(w > 0 for w in weights.values())
    assert all(w < nav_weight for t, w in weights.items() if t not in navigation)
    assert not any(catalogue[t].category == "grasping" for t in weights)
    with initialize_config_dir(config_dir=str(ROOT / "recipes"), version_base=None):
        train_cfg = compose("config", overrides=["recipe=u0_tiny", *cfg.train.overrides])
    assert dict(train_cfg.data.group_weights) == weights and train_cfg.data.balance_by == "task_id"


def test_killed_driver_stops_its_command_and_keeps_the_sessions_time(tmp_path):
    """`kill` on the driver mid-stage: the stage's command is stopped too (no orphan keeps training) and the
    interrupted session's time is in stages.json, so the stage's total stays whole after a resume."""
    import os
    import signal
    import subprocess
    import time

    pid_file = tmp_path / "child.pid"
    child = f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(120)"
    driver = (
        f"import sys; sys.path.insert(0, {str(ROOT / 'scripts')!r}); import study; study.exit_on_sigterm(); "
        f"s = study.Study(study.load_study('micro', []), __import__('pathlib').Path({str(tmp_path)!r}), [], "
        f"log=lambda m: None); print(s.dir, flush=True); s.run('train/u0_tiny', ['-c', {child!r}])"
    )
    proc = subprocess.Popen([sys.executable, "-c", driver], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    study_dir = Path(proc.stdout.readline().strip())
    deadline = time.time() + 60
    while not pid_file.exists() or not pid_file.read_text():
        assert time.time() < deadline, "the stage's command never started"
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    child_pid = int(pid_file.read_text())
    time.sleep(0.2)
    with pytest.raises(ProcessLookupError):
        os.kill(child_pid, 0)
    rec = json.loads((study_dir / "stages.json").read_text())["train/u0_tiny"]
    assert rec["done"] is False and rec["finished"] is None
    (session,) = rec["sessions"]
    assert (
        session["interrupted"] is True
        and session["seconds"] >= 0.5
        and rec["seconds"] == pytest.approx(session["seconds"], abs=0.1)
    )
    assert "interrupted after" in (study_dir / "logs" / "train_u0_tiny.log").read_text()


def test_damped_control_mode_relabels_once_and_every_stage_uses_it(tmp_path, monkeypatch):
    """``control_mode=damped``: the collection is the manual studies' own, relabelled once into its own
    folder; training, the offline APE and lerobot-train read the relabelled copy and the closed loop
    drives the damped vehicle. The default preset's identity does not name the key."""
    from u0.testing import write_synthetic_dataset

    def folder(*args):
        return study.Study(study.load_study("micro", list(args)), tmp_path, [], log=lambda s: None)

    manual, damped = folder(), folder("control_mode=damped")
    assert "control_mode" not in study.identity(manual.cfg, "sim")["study"]
    assert damped.dir != manual.dir and damped.data == manual.data
    assert manual.policy_data == manual.data
    assert damped.policy_data.name.startswith(damped.data.name + "-damped-")
    assert damped.train_dir("u0_tiny") != manual.train_dir("u0_tiny")
    with pytest.raises(study.StudyError, match="control_mode='dampd' is unknown; valid: manual, damped"):
        study.load_study("micro", ["control_mode=dampd"])

    write_synthetic_dataset(damped.data, num_episodes=3, episode_length=6, image_size=16, test_episodes=(1,))
    with pytest.raises(study.StudyError, match=r"stage train/u0_tiny: dataset .*-damped-.* is missing"):
        damped._require_data("train/u0_tiny")
    (damped.data / "README.md").write_text("data card")  # what a finished usim.collect leaves last
    damped.collect()  # the data is complete: only the relabelling runs, for real
    assert damped.records()["collect/damped"]["done"]
    assert (damped.policy_data / study.PILOT_LABELS_MARKER).exists()
    src = pq.read_table(next((damped.data / "data").rglob("*.parquet")))
    dst = pq.read_table(next((damped.policy_data / "data").rglob("*.parquet")))
    assert src["observation.state"].to_pylist() == dst["observation.state"].to_pylist()
    assert src["action"].to_pylist() != dst["action"].to_pylist()  # the thruster commands relabelled
    ran: list[str] = []
    monkeypatch.setattr(damped, "run", lambda stage, args, done=True: ran.append(stage))
    damped.collect()
    assert ran == []  # relabelled once

    calls: dict[str, list[str]] = {}
    monkeypatch.setattr(damped, "run", lambda stage, args, done=True: calls.setdefault(stage, args))
    assert f"data.root={damped.policy_data}" in damped._train_args("u0_tiny", None)
    pol = damped.policy_dir("u0_tiny")
    pol.mkdir(parents=True)
    (pol / "model.safetensors").write_bytes(b"")
    damped.offline("u0_tiny")
    damped.evaluate("u0_tiny")
    assert f"data.root={damped.policy_data}" in calls["offline/u0_tiny"]
    assert "env.control_mode=damped" in calls["eval/u0_tiny"]
    monkeypatch.setattr(manual, "run", lambda stage, args, done=True: calls.setdefault("manual", args))
    mpol = manual.policy_dir("u0_tiny")
    mpol.mkdir(parents=True)
    (mpol / "model.safetensors").write_bytes(b"")
    manual.evaluate("u0_tiny")
    assert not any(a.startswith("env.control_mode") for a in calls["manual"])
    view = damped.lerobot_data()
    assert (view / "data").resolve() == (damped.policy_data / "data").resolve()
