"""Markdown tables in the layout of the paper's online table and its per-task (ablation) table.

Each SR carries its Wilson 95% interval. The SPL column follows the paper's convention, which its own
numbers reveal (navigation 0.71 is the success-weighted mean of the per-task SPLs, and a task with SR 40%
shows SPL 0.76): mean ± std of ℓ / max(p, ℓ) over *successful* trials. Anderson's SPL (failures count 0)
is in the per-task table as SPL(A) and in summary.json as ``spl``. MTD is likewise over successful trials
(the paper's OpenVLA tracking row, "4.02 ± 0.00 m" at 1/20 success, is a single trial's value); the mean
over every trial is the per-task table's MTD(all) column.

A group with fewer trials than the run planned is marked INCOMPLETE in its cell, and the header of the
tables says so, with the run's plan, held-out conditions (seed base, instruction file) and control loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .protocol import CATEGORIES

CATEGORY_TITLES = {
    "navigation": "Navigation",
    "grasping": "Grasping",
    "transport": "Transporting",
    "tracking": "Tracking",
}
ONLINE_ORDER = ("navigation", "grasping", "transport", "tracking")


def _ok(x: Any) -> bool:
    return x is not None and isinstance(x, int | float) and math.isfinite(x)


def pct(x: Any) -> str:
    return f"{100 * x:.1f}%" if _ok(x) else "--"


def incomplete(m: Mapping[str, Any] | None) -> bool:
    return bool(m) and int(m.get("planned", m.get("n", 0))) > int(m.get("n", 0))


def sr_cell(m: Mapping[str, Any], counts: bool = False, ci: bool = True) -> str:
    if not m:
        return "--"
    mark = f" INCOMPLETE {m['n']}/{m['planned']}" if incomplete(m) else ""
    if not m.get("n"):
        return "--" + mark
    s = pct(m["sr"])
    if counts:
        s += f" ({m['successes']}/{m['n']})"
    if ci:
        s += f" [{100 * m['sr_lo']:.1f}, {100 * m['sr_hi']:.1f}]"
    return s + mark


def pm(mean: Any, std: Any, digits: int = 2, unit: str = "") -> str:
    if not _ok(mean):
        return "--"
    return f"{mean:.{digits}f} ± {std:.{digits}f}{unit}" if _ok(std) else f"{mean:.{digits}f}{unit}"


def second_metric(category: str, m: Mapping[str, Any]) -> str:
    """The paper's second column for a category: SPL, ASD, SSR or MTD."""
    if not m or not m.get("n"):
        return "--"
    if category == "navigation":
        return pm(m["spl_success"], m["spl_success_std"])
    if category == "grasping":
        return f"{m['asd']:.1f} s" if _ok(m["asd"]) else "--"
    if category == "transport":
        return pct(m["ssr"])
    return pm(m["mtd"], m["mtd_std"], unit=" m")


SECOND_NAME = {"navigation": "SPL↑", "grasping": "ASD↓", "transport": "SSR↑", "tracking": "MTD↓"}


def online_table(runs: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """One row per run (name, summary) in the paper's online-table layout."""
    head = ["Model"]
    for c in ONLINE_ORDER:
        head += [f"{CATEGORY_TITLES[c]} SR↑", f"{CATEGORY_TITLES[c]} {SECOND_NAME[c]}"]
    head.append("Overall SR (succeed/total)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, summary in runs:
        row = [name]
        for c in ONLINE_ORDER:
            m = summary["by_category"].get(c, {})
            row += [sr_cell(m), second_metric(c, m)]
        row.append(sr_cell(summary["overall"], counts=True))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def per_task_table(runs: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """Per-task SR (succeed/total) with the category's second metric, one column pair per run."""
    tasks: dict[str, str] = {}
    for _, summary in runs:
        for tid, m in summary["by_task"].items():
            tasks.setdefault(tid, m["category"])
    out = []
    for c in CATEGORIES:
        ids = sorted(t for t, cat in tasks.items() if cat == c)
        if not ids:
            continue
        head = ["Task"]
        for name, _ in runs:
            head += [f"{name} SR↑", f"{name} {SECOND_NAME[c]}"]
            if c == "navigation":
                head.append(f"{name} SPL(A)↑")
            if c == "tracking":
                head.append(f"{name} MTD(all)↓")
        head.append("Trials n/N")
        out += [f"**{CATEGORY_TITLES[c]}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for tid in ids:
            row = [tid]
            ns = []
            for _, summary in runs:
                m = summary["by_task"].get(tid, {})
                row += [sr_cell(m, counts=True), second_metric(c, m)]
                if c == "navigation":
                    row.append(pm(m.get("spl"), m.get("spl_std"), 3) if m else "--")
                if c == "tracking":
                    row.append(pm(m.get("mtd_all"), m.get("mtd_all_std"), unit=" m") if m else "--")
                ns.append(f"{m.get('n', 0)}/{m.get('planned', m.get('n', 0))}" if m else "--")
            row.append(", ".join(ns))
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    overall = [f"| {name} | {sr_cell(s['overall'], counts=True)} |" for name, s in runs]
    out += ["**Overall Success Rate (succeed/total)**", "", "| Model | SR |", "|---|---|", *overall, ""]
    return "\n".join(out)


def run_header(name: str, summary: Mapping[str, Any]) -> str:
    """One line per run: its plan (planned/done, INCOMPLETE when trials are missing), its conditions."""
    plan = summary.get("plan") or {}
    cond = summary.get("conditions") or {}
    n, planned = summary["overall"].get("n", 0), plan.get("planned", summary["overall"].get("planned", 0))
    base = cond.get("seed_base", 0) or 0
    seeds = "protocol trial seeds (seed_base=0)" if base == 0 else f"held-out starts seed_base={base}"
    instr = (
        f"instructions={cond['instructions']}" if cond.get("instructions") else "the tasks' own instructions"
    )
    state = f"**INCOMPLETE: {n} of {planned} planned trials**" if planned > n else f"{n}/{planned} trials"
    loop = f"; {loop_label(cond['loop'])}" if cond.get("loop") else ""
    return f"- **{name}**: {state}; {seeds}; {instr}{loop}"


def loop_label(loop: Mapping[str, Any]) -> str:
    """The control loop in words: ``loop ensemble (m=0.01)``, ``loop chunk (4 actions per inference)``."""
    requested = str(loop.get("mode", "auto"))
    modes = list(loop.get("modes_run") or ([] if requested == "auto" else [requested]))
    details = ["mode=auto"] if requested == "auto" else []
    if "chunk" in modes:
        n = int(loop.get("execute_steps") or 0)
        details.append(f"{n} actions per inference" if n else "the policy's own actions per inference")
    if "async" in modes:
        ms = float(loop.get("latency_ms", -1.0))
        details.append(f"fixed latency {ms:g} ms" if ms >= 0 else "measured latency")
    if "ensemble" in modes:
        details.append(f"m={float(loop.get('ensemble_coeff', 0.01)):g}")
    name = ", ".join(modes) if modes else requested
    return f"loop {name}" + (f" ({', '.join(details)})" if details else "")


def tables_markdown(runs: Sequence[tuple[str, Mapping[str, Any]]], note: str = "") -> str:
    incomplete_runs = [name for name, s in runs if incomplete(s["overall"])]
    title = "# Online evaluation" + (" — INCOMPLETE" if incomplete_runs else "")
    parts = [title, "", *(run_header(name, s) for name, s in runs), ""]
    if incomplete_runs:
        parts += [
            f"Trials are missing for {', '.join(incomplete_runs)}: these numbers are not the full protocol. "
            "Rerun the same command to finish it.",
            "",
        ]
    if note:
        parts += [note, ""]
    parts += [
        "## By category (paper's online table)",
        "",
        online_table(runs),
        "SR with Wilson 95% interval in brackets. SPL: mean ± std of ℓ/max(p, ℓ) over successful trials "
        "(the paper's convention); ASD: mean duration of successful trials; SSR: share of trials that "
        "completed the first stage; MTD: mean ± std over successful trials of the mean distance to the "
        "target (the per-task table's MTD(all) is over every trial).",
        "",
        "## By task (paper's per-task table)",
        "",
        per_task_table(runs),
    ]
    return "\n".join(parts)
