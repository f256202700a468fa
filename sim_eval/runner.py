"""Run the protocol: jobs -> worker processes -> durable trial log -> summary, tables, chart.

Workers are spawned (not forked: EGL contexts, torch threads and CUDA do not survive a fork). Each keeps
one env per task it is working on and one policy for its life; with ``serve=true`` a checkpoint policy
lives in one server process instead and the workers hold ``PolicyClient``s. Only the parent writes the
log, so lines never interleave.

Every planned trial is counted: a policy that raises fails its trial (``failure: "policy_error: ..."``, in
the loop). What still raises is the simulator's own error (or a worker that died): a bug, so the run stops
at once, loudly (``SimulatorError``; the trial goes to ``errors.jsonl``), and the tables it leaves say
INCOMPLETE. The summary covers exactly the (task, trial) keys this run planned.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import socket
import sys
import time
import traceback
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from .config import EvalConfig, check_eval_config, loop_options
from .loops import LoopSettings, instrument_env, run_trial
from .metrics import summarise
from .policies import build_policy, check_policy_spec, check_vehicle_mode, policy_fingerprint, policy_name
from .protocol import TrialJob, build_jobs, load_callable, load_instructions, select_tasks
from .results import (
    TRIALS,
    VIDEOS,
    FolderLock,
    TrialLog,
    dump_json,
    planned_records,
    prepare_folder,
    read_trials,
    trials_csv,
    write_atomic,
)

MAX_POOL_RESTARTS = 2
# Options that change what a trial produces; a folder's trials must all agree on them to be resumed.
IDENTITY_KEYS = (
    "policy",
    "mode",
    "execute_steps",
    "latency_ms",
    "max_steps",
    "env",
    "env_factory",
    "seed_base",
)
# Bumped when the trial semantics change (2: per-inference policy seeding, policy errors are failures), so
# a folder written by an older sim_eval is not silently resumed.
TRIAL_VERSION = 2


class SimulatorError(RuntimeError):
    """The simulator (or a worker process) failed: a bug, not a policy failure; the run stopped."""

    def __init__(self, message: str, summary: dict[str, Any]):
        super().__init__(message)
        self.summary = summary


def instructions_digest(pool: dict[str, list[str]] | None) -> str | None:
    if not pool:
        return None
    return hashlib.sha256(json.dumps(pool, sort_keys=True).encode()).hexdigest()[:16]


def run_identity(cfg: EvalConfig, instructions: dict[str, list[str]] | None = None) -> dict[str, Any]:
    ident = {k: getattr(cfg, k) for k in IDENTITY_KEYS}
    ident["policy_fingerprint"] = policy_fingerprint(cfg.policy)
    ident["instructions"] = cfg.instructions or None
    ident["instructions_sha256"] = instructions_digest(instructions)
    ident["trial_version"] = TRIAL_VERSION
    if cfg.mode == "ensemble":  # only then does it change a trial (and older folders resume unchanged)
        ident["ensemble_coeff"] = cfg.ensemble_coeff
    if cfg.policy == "expert":
        ident["expert_factory"] = cfg.expert_factory
    return ident


def run_plan(cfg: EvalConfig, jobs: list[TrialJob]) -> dict[str, Any]:
    """What this run asks for: the summary covers exactly these (task, trial) keys."""
    per_task: dict[str, int] = {}
    categories: dict[str, str] = {}
    for j in jobs:
        per_task[j.task_id] = per_task.get(j.task_id, 0) + 1
        categories[j.task_id] = j.category
    return {
        "tasks": list(per_task),
        "trials": cfg.trials,
        "per_task": per_task,
        "categories": categories,
        "planned": len(jobs),
    }


def conditions(cfg: EvalConfig) -> dict[str, Any]:
    """The held-out conditions and the control loop of the run, for summary.json and the tables' header."""
    return {
        "seed_base": cfg.seed_base,
        "instructions": cfg.instructions or None,
        "loop": loop_options(cfg.mode, cfg.execute_steps, cfg.latency_ms, cfg.ensemble_coeff),
    }


class TrialWorker:
    """Runs jobs in one process: builds the policy once, an env per task (kept while the task repeats)."""

    def __init__(self, cfg: EvalConfig, out: Path):
        self.cfg = cfg
        self.out = Path(out)
        self.policy = build_policy(cfg.policy, device=cfg.device, expert_factory=cfg.expert_factory)
        self.make_env = load_callable(cfg.env_factory)
        self.settings = LoopSettings(
            mode=cfg.mode,
            execute_steps=cfg.execute_steps,
            latency_ms=cfg.latency_ms,
            ensemble_coeff=cfg.ensemble_coeff,
            max_steps=cfg.max_steps,
        )
        self._env_task: str | None = None
        self._env: Any = None

    def env_for(self, task_id: str) -> Any:
        if task_id != self._env_task:
            self.close_env()
            self._env = self.make_env(task_id, **self.cfg.env)
            instrument_env(self._env)
            self._env_task = task_id
        return self._env

    def close_env(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env, self._env_task = None, None

    def run(self, job: TrialJob) -> dict[str, Any]:
        env = self.env_for(job.task_id)
        video = None
        if job.trial < self.cfg.videos:
            from .video import TrialVideo

            video = TrialVideo(self.out / VIDEOS / f"{job.task_id}_trial{job.trial:03d}.mp4")
        try:
            record = run_trial(env, self.policy, job, self.settings, frame_sink=video)
        except BaseException:
            if video is not None:
                video.abort()
            raise
        if video is not None:
            video.close()
            record["video"] = f"{VIDEOS}/{video.path.name}"
        return record


_WORKER: TrialWorker | None = None


def _init_worker(cfg_dict: dict[str, Any], out: str, pool_size: int = 1) -> None:
    global _WORKER
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = EvalConfig(**cfg_dict)
    if pool_size > 1 and Path(cfg.policy).is_dir():  # N workers x all-core torch would oversubscribe
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // pool_size))
    _WORKER = TrialWorker(cfg, Path(out))


def _run_job(job: TrialJob) -> dict[str, Any]:
    assert _WORKER is not None, "worker not initialised"
    try:
        return _WORKER.run(job)
    except Exception as err:  # a crashed trial must not end a 700-trial run
        return {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(), **asdict(job)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _execute(todo: list[TrialJob], cfg: EvalConfig, out: Path) -> Iterator[dict[str, Any]]:
    if cfg.workers == 1:
        _init_worker(asdict(cfg), str(out))
        try:
            for job in todo:
                yield _run_job(job)
        finally:
            assert _WORKER is not None
            _WORKER.close_env()
        return
    # ProcessPoolExecutor, not multiprocessing.Pool: a worker killed by a segfault (EGL, MuJoCo) breaks the
    # executor with an error instead of hanging the run; the unfinished jobs then go to a fresh pool.
    init_args = (asdict(cfg), str(out), cfg.workers)
    pending = list(todo)
    for _attempt in range(MAX_POOL_RESTARTS + 1):
        if not pending:
            return
        executor = ProcessPoolExecutor(
            cfg.workers, mp_context=mp.get_context("spawn"), initializer=_init_worker, initargs=init_args
        )
        futures = {executor.submit(_run_job, job): job for job in pending}
        try:
            for fut in as_completed(futures):
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    break
                pending.remove(futures[fut])
                yield record
        finally:
            executor.shutdown(wait=True, cancel_futures=True)
    for job in pending:  # still crashing after the restarts: the runner stops on the first of these
        yield {"error": f"worker process died {MAX_POOL_RESTARTS + 1} times while running it", **asdict(job)}


def _start_server(cfg: EvalConfig) -> tuple[Any, str]:
    from .server import serve_in_process

    port = cfg.port or _free_port()
    proc = mp.get_context("spawn").Process(
        target=serve_in_process, args=(cfg.policy, "127.0.0.1", port, cfg.device), daemon=True
    )
    proc.start()
    address = f"tcp://127.0.0.1:{port}"
    from .server import PolicyClient

    PolicyClient(address, timeout_s=600).close()  # waits for the model to load (first ping answers)
    return proc, address


def summarise_planned(records: list[dict[str, Any]], jobs: list[TrialJob]) -> dict[str, Any]:
    """Summary of exactly the planned trials, with ``plan`` (planned, done, complete, missing keys)."""
    chosen = planned_records(records, {j.key: j.seed for j in jobs})
    planned: dict[str, tuple[str, int]] = {}
    for j in jobs:
        planned[j.task_id] = (j.category, planned.get(j.task_id, ("", 0))[1] + 1)
    summary = summarise(chosen, planned)
    done = {(r["task_id"], int(r["trial"])) for r in chosen}
    missing = [f"{j.task_id}#{j.trial}" for j in jobs if j.key not in done]
    summary["plan"] = {
        "planned": len(jobs),
        "done": len(chosen),
        "complete": not missing,
        "missing": missing[:50],
        "policy_errors": sum(1 for r in chosen if str(r.get("failure") or "").startswith("policy_error")),
    }
    return summary


def write_reports(out: Path, name: str, jobs: list[TrialJob], cond: dict[str, Any] | None = None) -> dict:
    """Summary, CSV, tables and chart from the folder's trials of the planned (task, trial) keys."""
    from .plot import plot_sr
    from .tables import tables_markdown

    records = planned_records(read_trials(out / TRIALS), {j.key: j.seed for j in jobs})
    summary = summarise_planned(records, jobs)
    summary["conditions"] = dict(cond or {})
    if "loop" in summary["conditions"]:  # what mode=auto resolved to, from the trials themselves
        summary["conditions"]["loop"] = {
            **summary["conditions"]["loop"],
            "modes_run": sorted({str(r.get("mode")) for r in records}),
        }
    write_atomic(out / "summary.json", dump_json(summary))
    write_atomic(out / "trials.csv", trials_csv(records))
    write_atomic(out / "tables.md", tables_markdown([(name, summary)]))
    plot_sr([(name, summary)], out / "sr_per_task.png")
    return summary


def plan_jobs(cfg: EvalConfig) -> tuple[list[TrialJob], dict[str, list[str]] | None]:
    """The run's trials (and the held-out instruction pool), every input checked before any trial runs."""
    catalogue = load_callable(cfg.task_source)()
    tasks = select_tasks(cfg.tasks, catalogue)
    pool = load_instructions(cfg.instructions, tasks, catalogue) if cfg.instructions else None
    return build_jobs(tasks, cfg.trials, cfg.seed_base, pool), pool


def run_eval(cfg: EvalConfig, log=print) -> dict[str, Any]:
    """Run (or resume) an evaluation; return the summary of the trials it planned.

    Raises ``SimulatorError`` (after writing the INCOMPLETE reports) if the simulator itself failed."""
    check_eval_config(cfg)
    check_policy_spec(cfg.policy)
    check_vehicle_mode(cfg.policy, cfg.env)
    jobs, pool = plan_jobs(cfg)
    name = policy_name(cfg.policy)
    out = Path(cfg.out or f"results/{name}")
    with FolderLock(out):
        return _run_locked(cfg, out, name, jobs, pool, log)


def _run_locked(cfg: EvalConfig, out: Path, name: str, jobs: list[TrialJob], pool, log) -> dict:
    done = prepare_folder(out, run_identity(cfg, pool), cfg.overwrite, run_plan(cfg, jobs))
    n_tasks = len({j.task_id for j in jobs})
    finished = {(r["task_id"], r["trial"]) for r in done}
    todo = sorted((j for j in jobs if j.key not in finished), key=lambda j: (j.task_id, j.trial))
    log(f"sim_eval: {len(jobs)} trials over {n_tasks} tasks; {len(jobs) - len(todo)} already done in {out}")

    run_cfg, server = cfg, None
    if cfg.serve and todo and cfg.policy not in ("random", "expert") and not cfg.policy.startswith("tcp://"):
        server, address = _start_server(cfg)
        run_cfg = replace(cfg, policy=address)
    errors, new = 0, 0
    t0 = time.perf_counter()
    try:
        with TrialLog(out / TRIALS) as trial_log:
            for i, record in enumerate(_execute(todo, run_cfg, out), 1):
                if "error" in record:  # the simulator failed: stop here, loudly
                    errors += 1
                    with open(out / "errors.jsonl", "a") as fh:
                        fh.write(json.dumps(record) + "\n")
                    log(f"[{i}/{len(todo)}] {record['task_id']} #{record['trial']} ERROR {record['error']}")
                    break
                trial_log.append(record)
                new += 1
                verdict = "success" if record["success"] else f"fail ({record['failure']})"
                log(
                    f"[{i}/{len(todo)}] {record['task_id']} #{record['trial']} {verdict} "
                    f"{record['duration_s']:.1f} s sim, {record['wall_s']:.1f} s wall"
                )
    finally:
        if server is not None:
            server.terminate()
            server.join(10)
    summary = write_reports(out, name, jobs, conditions(cfg))
    summary["run"] = {
        "out": str(out),
        "new_trials": new,
        "errors": errors,
        "wall_s": time.perf_counter() - t0,
    }
    plan = summary["plan"]
    if plan["policy_errors"]:
        log(f"sim_eval: {plan['policy_errors']} trial(s) failed with policy_error (counted as failures)")
    if errors:
        raise SimulatorError(
            f"the simulator failed on a trial (see {out / 'errors.jsonl'}); the run stopped with "
            f"{plan['done']}/{plan['planned']} trials done and its tables say INCOMPLETE. This is a bug "
            "in the env, not a policy failure: fix it, then rerun the same command to resume",
            summary,
        )
    return summary


def main(argv: list[str] | None = None) -> int:
    from .config import ConfigError, parse_overrides

    try:
        cfg = parse_overrides(EvalConfig, sys.argv[1:] if argv is None else argv)
        summary = run_eval(cfg, log=lambda s: print(s, file=sys.stderr, flush=True))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SimulatorError as err:
        print(f"SIMULATOR ERROR: {err}", file=sys.stderr)
        return 3
    o, plan = summary["overall"], summary["plan"]
    state = "" if plan["complete"] else f" INCOMPLETE ({plan['done']}/{plan['planned']} planned trials)"
    sr = f"{100 * o['sr']:.1f}%" if o["n"] else "--"
    print(f"overall SR {sr} ({o['successes']}/{o['n']}){state} -> {summary['run']['out']}")
    return 0
