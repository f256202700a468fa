"""Closed-loop control in simulated time: ``chunk``, ``receding`` and ``async`` (REFERENCE §1, control loops).

* ``chunk``    — infer, execute ``execute_steps`` actions (default: the whole chunk, 16 × 0.1 s = 1.6 s)
  open loop, infer again (GR00T N1.5 / U0).
* ``receding`` — infer at every 0.1 s step, execute the first action (pi0.5).
* ``async``    — infer as fast as the policy can; while an inference is in flight the robot keeps applying
  the previous action (OpenVLA). Observations exist only at control steps, so an inference starts at the
  first step at which the policy is free, and its action is applied from the first step at or after
  start + latency; latency is the inference's measured time unless ``latency_ms`` fixes it (for a served
  policy, the server's inference time alone: waiting behind other workers is ``queue_ms_mean``).
  Latency 0 makes ``async`` identical to ``receding``. The simulator never waits for the policy. Until
the first result lands the robot holds still (``initial_action``).
* ``ensemble`` — ACT's temporal ensembling: infer at every step and execute the weighted average of every
  recent chunk's prediction for this step (``sim_eval.ensemble``, coefficient ``ensemble_coeff``).

``chunk``, ``receding`` and ``ensemble`` pause simulated time during inference, as the paper's synchronous
loops do.

Every trial ends with a record. A policy (or policy-client) exception, a wrong action shape or a non-finite
action fails the trial with the reason in ``failure`` (``policy_error: ...``); only the env's own
exceptions propagate (a simulator bug stops the run). The policy's sampling noise is seeded per
inference from (trial seed, inference index), so a trial does not depend on the process it ran in.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import CONTROL_MODES
from .ensemble import TemporalEnsembler
from .metrics import mean_target_distance, path_efficiency, spl_term
from .policies import ACTION_DIM, BuiltinPolicy, inference_seed, predict_seeded
from .protocol import TrialJob

DT = 0.1  # control period, s (10 Hz)


@dataclass
class LoopSettings:
    mode: str = "auto"
    execute_steps: int = 0  # chunk mode; 0 = policy.n_action_steps if it has one, else policy.chunk_size
    latency_ms: float = -1.0  # async mode; < 0 = measured
    ensemble_coeff: float = 0.01  # ensemble mode: w_i = exp(-m * i), i = 0 the oldest prediction
    max_steps: int = 0  # 0 = until the env terminates or truncates
    dt: float = DT


@dataclass
class Timers:
    """Accumulated wall time per section; ``sim`` is env.reset/step, ``infer`` the policy's calls."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def section(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds


def resolve_mode(policy: Any, requested: str) -> str:
    mode = getattr(policy, "control_mode", "chunk") if requested == "auto" else requested
    if mode not in CONTROL_MODES:
        raise ValueError(f"control mode {mode!r} is not one of {', '.join(CONTROL_MODES)}")
    return mode


def initial_action(env: Any, obs: dict) -> np.ndarray:
    """What the robot applies before the first async inference lands: hold still.

    Thrusters off and, on USIM, the arm's joint targets at the joints' observed positions (state[0:5]), so
    the arm does not swing to mid-range while the first inference is in flight. An env may provide its own
    ``hold_action()``.
    """
    base = env.unwrapped
    hold = getattr(base, "hold_action", None)
    if callable(hold):
        return np.asarray(hold(), np.float32)
    action = np.zeros(ACTION_DIM, np.float32)
    to_action = getattr(getattr(base, "sim", None), "joint_targets_to_action", None)
    if callable(to_action) and "observation.state" in obs:
        action[:5] = to_action(np.asarray(obs["observation.state"], np.float64)[:5])
    return action


def instrument_env(env: Any) -> None:
    """Time the camera rendering inside ``env.step`` (USIM renders in ``sim.render_cameras``).

    Wraps that one method on this env's simulator instance and keeps the total in
    ``env.unwrapped.timing["render"]``, so the loop can split ``sim`` into physics and rendering.
    """
    base = env.unwrapped
    sim = getattr(base, "sim", None)
    render = getattr(sim, "render_cameras", None)
    if render is None or getattr(render, "_sim_eval_timed", False):
        return
    timing = base.__dict__.setdefault("timing", {})
    timing.setdefault("render", 0.0)

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return render(*args, **kwargs)
        finally:
            timing["render"] += time.perf_counter() - t0

    timed._sim_eval_timed = True  # type: ignore[attr-defined]
    sim.render_cameras = timed


def _env_timing(env: Any) -> dict[str, float]:
    """The env's own cumulative section timers (e.g. physics/render), if it keeps any."""
    timing = getattr(env.unwrapped, "timing", None)
    return dict(timing) if isinstance(timing, dict) else {}


class PolicyError(RuntimeError):
    """The policy (or its client) raised or returned something unusable: the trial fails, the run goes on."""


@contextmanager
def _policy_call():
    try:
        yield
    except PolicyError:
        raise
    except Exception as err:
        raise PolicyError(f"{type(err).__name__}: {err}"[:500]) from err


class _Inference:
    """Calls the policy the way its kind allows: ground truth for the expert, observations for the rest.

    Learned policies get ``seed = inference_seed(trial seed, call index)`` (``predict_seeded``)."""

    def __init__(self, policy: Any, timers: Timers, trial_seed: int):
        self.policy = policy
        self.ground_truth = bool(getattr(policy, "needs_ground_truth", False))
        self.builtin = isinstance(policy, BuiltinPolicy)  # seeded per trial in begin_trial
        self.timers = timers
        self.trial_seed = int(trial_seed)
        self.count = 0
        self.wall: list[float] = []
        self.own: list[float] = []  # inference time alone (a PolicyClient: the server's, without queueing)
        self.queue: list[float] = []  # the rest of the wall time of remote calls

    def __call__(self, obs: dict, info: dict) -> np.ndarray:
        t0 = time.perf_counter()
        with _policy_call():
            if self.ground_truth:
                chunk = np.asarray(self.policy.act(obs, info), np.float32)[None]
            elif self.builtin:
                chunk = np.asarray(self.policy.predict_action_chunk(obs), np.float32)
            else:
                seed = inference_seed(self.trial_seed, self.count)
                chunk = np.asarray(predict_seeded(self.policy, obs, seed), np.float32)
        wall = time.perf_counter() - t0
        self.timers.add("infer", wall)
        self.count += 1
        self.wall.append(wall)
        own = getattr(self.policy, "last_infer_s", None)
        if isinstance(own, float):
            self.own.append(min(own, wall))
            self.queue.append(max(0.0, wall - own))
        else:
            self.own.append(wall)
        if chunk.ndim == 1:
            chunk = chunk[None]
        if chunk.ndim != 2 or chunk.shape[1] != ACTION_DIM or chunk.shape[0] < 1:
            raise PolicyError(f"policy returned actions of shape {chunk.shape}; expected (H, {ACTION_DIM})")
        return chunk


def run_trial(
    env: Any,
    policy: Any,
    job: TrialJob,
    settings: LoopSettings,
    frame_sink: Callable[[dict, dict], None] | None = None,
) -> dict[str, Any]:
    """Run one trial to termination; return its JSON-ready record (metrics inputs and timers included)."""
    timers = Timers()
    mode = resolve_mode(policy, settings.mode)
    wall0 = time.perf_counter()
    env_t0 = _env_timing(env)
    options = {"instruction": job.instruction} if job.instruction is not None else None
    with timers.section("sim"):
        obs, info = env.reset(seed=job.seed, options=options)
    instruction = obs.get("task", "")
    infer = _Inference(policy, timers, job.seed)
    n_exec = settings.execute_steps or int(
        getattr(policy, "n_action_steps", getattr(policy, "chunk_size", 16))
    )
    fixed_latency = settings.latency_ms / 1000.0 if settings.latency_ms >= 0 else None

    queue: list[np.ndarray] = []
    ensembler = TemporalEnsembler(settings.ensemble_coeff) if mode == "ensemble" else None
    current = initial_action(env, obs)
    pending: tuple[int, np.ndarray] | None = None  # async: (first step it applies at, action)
    latencies: list[float] = []
    distances: list[float] = [float(info.get("distance_to_target", float("nan")))]
    stage = bool(info.get("stage_success", False))
    failure = None
    policy_error: str | None = None
    terminated = truncated = False
    steps = 0
    if frame_sink is not None:
        with timers.section("video"):
            frame_sink(obs, info)
    try:
        with _policy_call():
            policy.reset()
            if isinstance(policy, BuiltinPolicy):
                policy.begin_trial(env, obs, info, job.seed)
    except PolicyError as err:
        failure, policy_error = f"policy_error: {err}", traceback.format_exc()

    while failure is None:
        try:
            if mode == "chunk":
                if not queue:
                    queue = list(infer(obs, info)[:n_exec])
                action = queue.pop(0)
            elif mode == "receding":
                action = infer(obs, info)[0]
            elif ensembler is not None:
                action = ensembler.update(infer(obs, info))
            else:  # async
                if pending is not None and steps >= pending[0]:
                    current, pending = pending[1], None
                if pending is None:
                    chunk = infer(obs, info)
                    latency = fixed_latency if fixed_latency is not None else infer.own[-1]
                    latencies.append(latency)
                    delay = max(0, math.ceil(latency / settings.dt - 1e-9))
                    if delay == 0:
                        current = chunk[0]
                    else:
                        pending = (steps + delay, chunk[0])
                action = current
        except PolicyError as err:
            failure, policy_error = f"policy_error: {err}", traceback.format_exc()
            break
        if not np.all(np.isfinite(action)):
            failure = "policy_nonfinite_action"
            break
        with timers.section("sim"):
            obs, _reward, terminated, truncated, info = env.step(action)
        steps += 1
        distances.append(float(info.get("distance_to_target", float("nan"))))
        stage = stage or bool(info.get("stage_success", False))
        if frame_sink is not None:
            with timers.section("video"):
                frame_sink(obs, info)
        if terminated or truncated:
            failure = info.get("failure")
            break
        if settings.max_steps and steps >= settings.max_steps:
            failure = "max_steps"
            break

    policy_failed = failure == "policy_nonfinite_action" or policy_error is not None
    success = bool(info.get("success", False)) and not policy_failed
    shortest = float(info.get("shortest_path_length", float("nan")))
    travelled = float(info.get("path_length", float("nan")))
    env_t1 = _env_timing(env)
    record: dict[str, Any] = {
        "task_id": job.task_id,
        "category": job.category,
        "trial": job.trial,
        "seed": job.seed,
        "instruction": instruction,
        "mode": mode,
        "success": success,
        "stage_success": stage,
        "failure": None if success else (failure or ("truncated" if truncated else "terminated")),
        "duration_s": float(info.get("time_s", steps * settings.dt)),
        "steps": steps,
        "path_length": travelled,
        "shortest_path_length": shortest,
        "path_efficiency": path_efficiency(shortest, travelled),
        "spl": spl_term(success, shortest, travelled),
        "mean_target_distance": mean_target_distance(distances),
        "final_target_distance": distances[-1],
        "inferences": infer.count,
        "infer_ms_mean": 1000 * float(np.mean(infer.wall)) if infer.wall else float("nan"),
        "latency_ms_mean": 1000 * float(np.mean(latencies)) if latencies else 0.0,
        "queue_ms_mean": 1000 * float(np.mean(infer.queue)) if infer.queue else 0.0,
        "wall_s": time.perf_counter() - wall0,
        "timing_s": dict(timers.seconds),
    }
    if ensembler is not None:
        record["ensemble_coeff"] = ensembler.coeff
    if job.instruction is not None:
        record["instruction_override"] = True
    if policy_error is not None:
        record["policy_traceback"] = policy_error
    for k, v in env_t1.items():
        record["timing_s"][f"env_{k}"] = v - env_t0.get(k, 0.0)
    return record
