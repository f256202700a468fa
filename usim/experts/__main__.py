"""``python -m usim.experts tasks=all seeds=20 out=<dir>`` (+ ``workers= noise= render= seed_base=``).

Runs every chosen task's expert with noise on ``seeds`` collection seeds and writes/prints the report table.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from usim.experts.report import run_report

DEFAULTS = {
    "tasks": "all",
    "seeds": "20",
    "out": "outputs/expert_report",
    "workers": "2",
    "noise": "true",
    "render": "false",
    "seed_base": "0",
}


def _bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes", "on"):
        return True
    if s.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected a boolean, got {s!r}")


def parse_args(argv: list[str]) -> dict[str, str]:
    args = dict(DEFAULTS)
    for a in argv:
        key, sep, value = a.partition("=")
        if not sep or key not in DEFAULTS:
            raise SystemExit(f"bad argument {a!r}; expected key=value with key in {sorted(DEFAULTS)}")
        args[key] = value
    return args


def resolve_tasks(spec: str) -> list[str]:
    from usim.experts import task_ids

    if spec == "all":
        return task_ids()
    valid = task_ids(include_dev=True)
    chosen = [t for t in spec.split(",") if t]
    bad = [t for t in chosen if t not in valid]
    if bad:
        raise SystemExit(f"unknown task(s) {bad}; valid: {valid} or 'all'")
    return chosen


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    a = parse_args(argv)
    run_report(
        tasks=resolve_tasks(a["tasks"]),
        seeds=int(a["seeds"]),
        out=Path(a["out"]),
        workers=int(a["workers"]),
        seed_base=int(a["seed_base"]),
        noise=_bool(a["noise"]),
        render=_bool(a["render"]),
        command="python -m usim.experts " + " ".join(shlex.quote(x) for x in argv),
    )


if __name__ == "__main__":
    main()
