"""Per-task SR bar chart (the paper's task-breakdown figure), one bar per results folder per task.

    python -m sim_eval.plot results/u0 results/gr00t out=sr.png [labels=U0,GR00T]

Also writes the combined Markdown tables next to the PNG (``<out stem>.md``).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .config import ConfigError, PlotConfig, loop_options, parse_overrides
from .protocol import CATEGORIES
from .results import write_atomic


def load_summary(folder: Path) -> dict[str, Any]:
    """A results folder's summary, recomputed from trials.jsonl so partial runs plot too (and show as
    INCOMPLETE). With run.json's plan, exactly its (task, trial) keys count; an older folder without
    one counts every trial in the log."""
    from .metrics import summarise
    from .results import PLAN, RUN, TRIALS, read_trials

    folder = Path(folder)
    if not (folder / TRIALS).exists():
        raise ConfigError(f"{folder} is not a sim_eval results folder (no {TRIALS})")
    records = read_trials(folder / TRIALS)
    run = json.loads((folder / RUN).read_text()) if (folder / RUN).exists() else {}
    plan = run.get(PLAN)
    if not plan:
        return summarise(records)
    per_task, cats = plan["per_task"], plan.get("categories", {})
    seen: set[tuple[str, int]] = set()
    chosen = []
    for r in records:
        key = (r["task_id"], int(r["trial"]))
        if r["task_id"] in per_task and key[1] < per_task[r["task_id"]] and key not in seen:
            seen.add(key)
            chosen.append(r)
            cats.setdefault(r["task_id"], r["category"])
    planned = {t: (cats.get(t, "unknown"), n) for t, n in per_task.items()}
    summary = summarise(chosen, planned)
    summary["plan"] = {
        "planned": plan["planned"],
        "done": len(chosen),
        "complete": len(chosen) >= plan["planned"],
    }
    loop = loop_options(
        run.get("mode", "auto"),
        run.get("execute_steps", 0),
        run.get("latency_ms", -1.0),
        run.get("ensemble_coeff", 0.01),
    )
    summary["conditions"] = {
        "seed_base": run.get("seed_base", 0),
        "instructions": run.get("instructions"),
        "loop": {**loop, "modes_run": sorted({str(r.get("mode")) for r in chosen})},
    }
    return summary


def plot_sr(runs: Sequence[tuple[str, Mapping[str, Any]]], out: Path) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks: dict[str, str] = {}
    for _, s in runs:
        for tid, m in s["by_task"].items():
            tasks.setdefault(tid, m["category"])
    order = sorted(tasks, key=lambda t: (CATEGORIES.index(tasks[t]) if tasks[t] in CATEGORIES else 99, t))
    x = np.arange(len(order))
    width = 0.8 / max(1, len(runs))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(order) * max(1, len(runs)) ** 0.5 + 2), 4.2))
    for i, (name, s) in enumerate(runs):
        sr, lo, hi = [], [], []
        for tid in order:
            m = s["by_task"].get(tid)
            sr.append(100 * m["sr"] if m else 0.0)
            lo.append(max(0.0, 100 * (m["sr"] - m["sr_lo"])) if m else 0.0)
            hi.append(max(0.0, 100 * (m["sr_hi"] - m["sr"])) if m else 0.0)
        ax.bar(x + (i - (len(runs) - 1) / 2) * width, sr, width, yerr=[lo, hi], capsize=2, label=name)
    ax.set_xticks(x, order, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.set_title("Per-task success rate (Wilson 95% interval)")
    if len(runs) > 1:
        ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    write_atomic(Path(out), buf.getvalue())


def main(argv: Sequence[str] | None = None) -> int:
    from .tables import tables_markdown

    argv = list(sys.argv[1:] if argv is None else argv)
    folders = [a for a in argv if "=" not in a]
    cfg = parse_overrides(PlotConfig, [a for a in argv if "=" in a])
    if not folders:
        raise ConfigError("usage: python -m sim_eval.plot RESULTS_DIR [RESULTS_DIR ...] out=chart.png")
    labels = [s for s in cfg.labels.split(",") if s] or [Path(f).resolve().name for f in folders]
    if len(labels) != len(folders):
        raise ConfigError(f"{len(labels)} labels for {len(folders)} folders")
    runs = [(label, load_summary(Path(f))) for label, f in zip(labels, folders)]
    out = Path(cfg.out)
    plot_sr(runs, out)
    write_atomic(out.with_suffix(".md"), tables_markdown(runs))
    print(json.dumps({"png": str(out), "tables": str(out.with_suffix(".md"))}))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
