"""The study's results writer: every number comes from the study folder's own files.

Reads ``eval/<model>/trials.jsonl`` (closed loop), ``offline/<model>/offline.json`` (APE),
``train/<model>/metrics.jsonl`` and ``stages.json``; writes ``report/README.md`` (the paper's tables, the
paper's numbers beside ours), ``report/summary.json`` (the issue's schema), ``report/sr_per_task.png``
and ``report/budget.png``.
"""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path
from typing import Any

from study_paper import APE, ONLINE, PAPER_MODEL, ablation_counts

from sim_eval.metrics import wilson_interval
from sim_eval.plot import plot_sr
from sim_eval.protocol import CATEGORIES, build_jobs, select_tasks, usim_catalogue
from sim_eval.results import read_trials, write_atomic
from sim_eval.runner import summarise_planned
from sim_eval.tables import CATEGORY_TITLES, ONLINE_ORDER, SECOND_NAME, second_metric, sr_cell

GROUPS = ("overall", *CATEGORIES)


def newcombe_difference(s1: int, n1: int, s2: int, n2: int) -> tuple[float, float, float]:
    """p1 - p2 with Newcombe's hybrid-score 95% interval (method 10, built from the two Wilson intervals);
    sound at 0/n where the Wald interval collapses to a point."""
    if not n1 or not n2:
        return (float("nan"), -1.0, 1.0)
    p1, p2 = s1 / n1, s2 / n2
    l1, u1 = wilson_interval(s1, n1)
    l2, u2 = wilson_interval(s2, n2)
    d = p1 - p2
    return (d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2))


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text()) if path.exists() else None


def _jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def planned_jobs(study, tag: str = ""):
    """The (task, trial, seed) keys the study's eval stage plans (budget points: ``budget.trials``)."""
    trials = int(study.cfg.budget.trials) if tag else int(study.cfg.eval.trials)
    return build_jobs(select_tasks(str(study.cfg.eval.tasks), usim_catalogue()), trials)


def loop_labels(study, model: str, trials: list[dict[str, Any]]) -> list[str]:
    """The control loops the trials ran, with their option: ``ensemble (m=0.01)`` (from the trials),
    ``chunk (4 per inference)`` (the study's ``eval.execute_steps``)."""
    steps = study.cfg.eval.execute_steps.get(model)
    labels = set()
    for t in trials:
        if t["mode"] == "ensemble":
            labels.add(f"ensemble (m={float(t.get('ensemble_coeff', float('nan'))):g})")
        elif t["mode"] == "chunk" and steps:
            labels.add(f"chunk ({steps} per inference)")
        else:
            labels.add(str(t["mode"]))
    return sorted(labels)


def load_model(study, model: str, tag: str = "") -> dict[str, Any]:
    """What the study's files say about one model (or one of its budget points, ``tag='@<step>'``).
    Only the planned trials count; a group with fewer is marked INCOMPLETE in the tables."""
    trials = read_trials(study.dir / "eval" / f"{model}{tag}" / "trials.jsonl")
    summary = summarise_planned(trials, planned_jobs(study, tag)) if trials else None
    if summary:
        keys = {(j.task_id, j.trial) for j in planned_jobs(study, tag)}
        trials = [t for t in trials if (t["task_id"], int(t["trial"])) in keys]
    metrics = _jsonl(study.train_dir(model) / "metrics.jsonl")

    walls = [t["wall_s"] for t in trials if t.get("wall_s")]
    infer = [t["infer_ms_mean"] for t in trials if isinstance(t.get("infer_ms_mean"), int | float)]
    return {
        "trials": trials,
        "summary": summary,
        "offline": _read_json(study.dir / "offline" / f"{model}{tag}" / "offline.json"),
        "modes": loop_labels(study, model, trials),
        "trials_per_h": 3600 * len(walls) / sum(walls) if walls and sum(walls) > 0 else None,
        "infer_ms": sum(infer) / len(infer) if infer else None,
        "train_sps": metrics[-1].get("samples_per_s") if metrics else None,
        "train_loss": metrics[-1].get("loss") if metrics else None,
        "train_step": metrics[-1].get("step") if metrics else None,
        "train_done": study.done(f"train/{model}{tag}"),
    }


def _group_metrics(summary: dict | None, group: str) -> dict | None:
    if not summary:
        return None
    return summary["overall"] if group == "overall" else summary["by_category"].get(group)


def summary_json(study, commit: str, results: dict[str, dict]) -> dict[str, Any]:
    """``{"preset", "commit", "models": {recipe: {group: {success, n, ci95}, "ape": {"overall"}}}}``."""
    models = {}
    for model, r in results.items():
        entry: dict[str, Any] = {}
        for group in GROUPS:
            m = _group_metrics(r["summary"], group)
            s, n = (int(m["successes"]), int(m["n"])) if m else (0, 0)
            entry[group] = {"success": s, "n": n, "ci95": list(wilson_interval(s, n))}
        ape = r["offline"]["overall"]["ape"] if r["offline"] else None
        entry["ape"] = {"overall": ape}
        models[model] = entry
    return {"preset": str(study.cfg.name), "commit": commit, "models": models}


def _fmt(x: Any, spec: str = ".4f") -> str:
    return format(x, spec) if isinstance(x, int | float) and math.isfinite(x) else "--"


def online_table(results: dict[str, dict]) -> list[str]:
    head = ["Model", "source"]
    for c in ONLINE_ORDER:
        head += [f"{CATEGORY_TITLES[c]} SR↑", f"{CATEGORY_TITLES[c]} {SECOND_NAME[c]}"]
    head.append("Overall SR (succeed/total)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for model, r in results.items():
        paper = ONLINE.get(PAPER_MODEL.get(model, ""))
        if paper:
            row = [PAPER_MODEL[model], "paper"]
            for c in ONLINE_ORDER:
                row += list(paper[c])
            lines.append("| " + " | ".join([*row, paper["overall"]]) + " |")
        elif model == "u0_tiny_no_cap":
            counts = ablation_counts(with_cap=False)
            row = ["U0 w/o CAP", "paper (tab. ablation)"]
            for c in ONLINE_ORDER:
                s, n = counts[c]
                row += [f"{100 * s / n:.1f}%", "--"]
            s, n = counts["overall"]
            lines.append("| " + " | ".join([*row, f"{100 * s / n:.1f}% ({s}/{n})"]) + " |")
        summary = r["summary"]
        row = [f"**{model}**", "this study"]
        for c in ONLINE_ORDER:
            m = summary["by_category"].get(c, {}) if summary else {}
            row += [sr_cell(m), second_metric(c, m)]
        row.append(sr_cell(summary["overall"], counts=True) if summary else "--")
        lines.append("| " + " | ".join(row) + " |")
    return lines


def per_task_table(results: dict[str, dict]) -> list[str]:
    from study_paper import ABLATION

    tasks: dict[str, str] = {}
    for r in results.values():
        for tid, m in (r["summary"] or {}).get("by_task", {}).items():
            tasks.setdefault(tid, m["category"])
    out = []
    models = list(results)
    for c in CATEGORIES:
        ids = sorted(t for t, cat in tasks.items() if cat == c)
        if not ids:
            continue
        head = ["Task", "U0 (paper)", "U0 w/o CAP (paper)", *[f"{m} SR · {SECOND_NAME[c]}" for m in models]]
        out += [f"**{CATEGORY_TITLES[c]}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for tid in ids:
            paper = ABLATION.get(tid)
            row = [tid]
            for k in (1, 2):
                row.append(
                    f"{100 * paper[k][0] / paper[k][1]:.1f}% ({paper[k][0]}/{paper[k][1]})" if paper else "--"
                )
            for m in models:
                t = (results[m]["summary"] or {}).get("by_task", {}).get(tid)
                row.append(f"{sr_cell(t, counts=True, ci=False)} · {second_metric(c, t)}" if t else "--")
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    return out


def offline_table(results: dict[str, dict]) -> list[str]:
    lines = ["| Model | source | Navigation | Grasping | Transport | Tracking | Overall | test frames |"]
    lines.append("|---|---|---|---|---|---|---|---|")
    for model, r in results.items():
        paper = APE.get(PAPER_MODEL.get(model, ""))
        if paper:
            cells = [f"{paper[c]:.4f}" for c in (*ONLINE_ORDER, "overall")]
            lines.append(
                f"| {PAPER_MODEL[model]} | paper (fine-tuned) | " + " | ".join(cells) + " | 525 traj. |"
            )
        o = r["offline"]
        if o:
            cells = [_fmt((o["by_category"].get(c) or {}).get("ape")) for c in ONLINE_ORDER]
            cells.append(_fmt(o["overall"]["ape"]))
            lines.append(f"| **{model}** | this study | " + " | ".join(cells) + f" | {o['frames']} |")
        else:
            lines.append(f"| **{model}** | this study | " + " | ".join(["--"] * 5) + " | -- |")
    return lines


def cap_table(results: dict[str, dict]) -> list[str]:
    a, b = results.get("u0_tiny"), results.get("u0_tiny_no_cap")
    if not a or not b or not a["summary"] or not b["summary"]:
        return ["(needs u0_tiny and u0_tiny_no_cap evaluated)"]
    pw, pwo = ablation_counts(True), ablation_counts(False)
    lines = [
        "| Group | u0_tiny | u0_tiny_no_cap | difference [95% CI] | paper: w/ − w/o |",
        "|---|---|---|---|---|",
    ]
    for group in ("overall", *ONLINE_ORDER):
        ma, mb = _group_metrics(a["summary"], group), _group_metrics(b["summary"], group)
        if not ma or not mb:
            continue
        d, lo, hi = newcombe_difference(ma["successes"], ma["n"], mb["successes"], mb["n"])
        pd = pw[group][0] / pw[group][1] - pwo[group][0] / pwo[group][1]
        lines.append(
            f"| {group} | {ma['successes']}/{ma['n']} | {mb['successes']}/{mb['n']} | "
            f"{100 * d:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}] | {100 * pd:+.1f} pts |"
        )
    return lines


def budget_rows(study) -> list[dict[str, Any]]:
    model = study.cfg.budget.model
    rows = []
    for step in study.budget_points() if model else []:
        tag = "" if step == int(study.cfg.train.steps) else f"@{step}"
        r = load_model(study, model, tag)
        o = r["summary"]["overall"] if r["summary"] else None
        rows.append(
            {
                "step": step,
                "samples": step * int(study.cfg.train.batch_size),
                "ape": r["offline"]["overall"]["ape"] if r["offline"] else None,
                "successes": o["successes"] if o else None,
                "n": o["n"] if o else None,
                "sr": o["sr"] if o else None,
                "sr_lo": o["sr_lo"] if o else None,
                "sr_hi": o["sr_hi"] if o else None,
            }
        )
    return rows


def plot_budget(rows: list[dict[str, Any]], model: str, out: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    xs = [r["step"] for r in rows]
    ax.plot(xs, [r["ape"] if r["ape"] is not None else float("nan") for r in rows], "o-", color="C0")
    ax.set_xlabel("training steps")
    ax.set_ylabel("offline APE (test split)", color="C0")
    ax2 = ax.twinx()
    sr = [100 * r["sr"] if r["sr"] is not None else float("nan") for r in rows]
    err = [
        [100 * (r["sr"] - r["sr_lo"]) if r["sr"] is not None else 0 for r in rows],
        [100 * (r["sr_hi"] - r["sr"]) if r["sr"] is not None else 0 for r in rows],
    ]
    ax2.errorbar(xs, sr, yerr=err, fmt="s--", color="C1", capsize=3)
    ax2.set_ylabel("closed-loop SR % (Wilson 95%)", color="C1")
    ax2.set_ylim(0, 100)
    ax.set_title(f"{model}: APE and SR over its training budget")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    write_atomic(out, buf.getvalue())


def _machine() -> str:
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores visible"


def stage_table(study) -> list[str]:
    lines = [
        "| stage | time | CPU time | load (1-min avg) at start → end of each session | done |",
        "|---|---|---|---|---|",
    ]
    for stage, rec in study.records().items():
        loads = ", ".join(f"{s['load_start']:.1f}→{s['load_end']:.1f}" for s in rec["sessions"])
        cpu = f"{rec['cpu_s'] / 60:.1f} min" if "cpu_s" in rec else "--"  # not recorded before
        done = "yes" if rec["done"] else "no"
        if rec.get("adopted_from"):  # the same command's results, run for a sibling study folder
            done += f" (adopted from {rec['adopted_from']})"
        lines.append(f"| {stage} | {rec['seconds'] / 60:.1f} min | {cpu} | {loads} | {done} |")
    return lines


def write_report(study) -> Path:
    """Write ``<study>/report/`` from the study's files; returns that folder."""
    from study import git_commit

    out = study.dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit()
    cfg = study.cfg
    results = {m: load_model(study, m) for m in cfg.models}
    summary = summary_json(study, commit, results)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    evaluated = [(m, r["summary"]) for m, r in results.items() if r["summary"]]
    if evaluated:
        plot_sr(evaluated, out / "sr_per_task.png")
    rows = budget_rows(study)
    if rows:
        plot_budget(rows, cfg.budget.model, out / "budget.png")
    data_card = study.data / "README.md"
    frames = episodes = "?"
    info = _read_json(study.data / "meta" / "info.json")
    if info:
        frames, episodes = info.get("total_frames", "?"), info.get("total_episodes", "?")
    t = cfg.train
    relabelled = ""
    if study.policy_data != study.data:
        relabelled = f"; every model learns the relabelled data `{study.policy_data.name}`"
    md = [
        f"# The CPU reproduction study (preset `{cfg.name}`)",
        "",
        "U0 against OpenVLA, π0.5 and GR00T N1.5 *in kind*: the same five architectures at CPU scale "
        "(random init, no pretrained VLM weights), the same data recipe, protocol and metrics as the paper. "
        "Every number below is computed by `scripts/study_report.py` from this study's own files "
        f"(`{study.dir.name}/eval/*/trials.jsonl`, `offline/*/offline.json`); the paper's are typed in "
        "from its tables (`scripts/study_paper.py`).",
        "",
        f"- command: `{study.resume_hint()}` (`make study`)",
        f"- commit: `{commit}`; study folder `{study.dir.name}`, data `{study.data.name}` "
        f"(simulator fingerprint `{study.ident['sim']}`)",
        f"- machine: {_machine()}",
        f"- data: `{cfg.collect.preset}`, {episodes} episodes, {frames} frames, {cfg.image_size}² images; "
        f"every model: seed {cfg.seed}, {t.steps} steps × batch {t.batch_size} = "
        f"{int(t.steps) * int(t.batch_size)} samples seen",
        f"- closed loop: {cfg.eval.trials} trials per task on the evaluation seeds, each model in its paper "
        "control loop (mode=auto)",
        f"- vehicle: the `{cfg.get('control_mode', 'manual')}` control mode (`usim.robot.control_modes`)"
        + relabelled,
        "",
        "## Time per stage",
        "",
        *stage_table(study),
        "",
        "## Online evaluation (paper's Table: online comparison)",
        "",
        *online_table(results),
        "",
        "SR with its Wilson 95% interval in brackets. SPL: mean ± std of ℓ/max(p, ℓ) over successful trials "
        "(the paper's convention); ASD: mean duration of successful trials; SSR: share of trials that "
        "completed the first stage; MTD: mean ± std over trials of the mean distance to the target. "
        "The paper ran 700 trials per model (40 per task, 20 for five tasks).",
        "",
        "## Per task (paper's CAP ablation table layout)",
        "",
        *per_task_table(results),
        "## Offline APE on the test split (paper's offline table)",
        "",
        *offline_table(results),
        "",
        "## CAP ablation: u0_tiny − u0_tiny_no_cap",
        "",
        *cap_table(results),
        "",
        "Difference of success rates with Newcombe's hybrid-score 95% interval (unpaired; the two models "
        "faced the same seeds, so it is conservative).",
        "",
        f"## {cfg.budget.model} over its budget",
        "",
        "| steps | samples seen | offline APE | closed-loop SR (succeed/total) [95% CI] |",
        "|---|---|---|---|",
    ]
    for r in rows:
        sr = (
            f"{100 * r['sr']:.1f}% ({r['successes']}/{r['n']}) "
            f"[{100 * r['sr_lo']:.1f}, {100 * r['sr_hi']:.1f}]"
            if r["sr"] is not None
            else "--"
        )
        md.append(f"| {r['step']} | {r['samples']} | {_fmt(r['ape'])} | {sr} |")
    md += [
        "",
        "## Control loops and speed",
        "",
        "| model | control mode | train samples/s (last log) | final train loss | inference ms/call "
        "| eval trials/h |",
        "|---|---|---|---|---|---|",
    ]
    for m, r in results.items():
        loss = _fmt(r["train_loss"])
        if not r["train_done"] and r["train_step"] is not None:  # a run in progress has no final loss yet
            loss = f"{loss} at step {r['train_step']} (training)"
        md.append(
            f"| {m} | {', '.join(r['modes']) or '--'} | {_fmt(r['train_sps'], '.1f')} | "
            f"{loss} | {_fmt(r['infer_ms'], '.1f')} | {_fmt(r['trials_per_h'], '.0f')} |"
        )
    md += ["", "![SR per task](sr_per_task.png)", "", "![budget](budget.png)", ""]
    md += [
        "What makes u0_tiny learn: [levers.md](levers.md); training speed: [speed.md](speed.md).",
        "",
    ]
    if data_card.exists():
        md += [f"Dataset card: `{data_card}`.", ""]
    write_atomic(out / "README.md", "\n".join(md))
    return out
