"""sim_eval: closed-loop evaluation of policies in USIM, metrics, a policy server, and offline APE.

Entry points: ``python -m sim_eval`` (online protocol), ``python -m sim_eval.server`` (shared policy
process), ``python -m sim_eval.offline`` (APE on a dataset split), ``python -m sim_eval.plot`` (charts and
tables over several result folders). See docs/sim_eval.md.
"""

import os

# Evaluation is headless: EGL unless the caller chose a backend, set before anything imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

from .config import EvalConfig, OfflineConfig, ServerConfig
from .loops import LoopSettings, run_trial
from .metrics import aggregate, summarise, wilson_interval
from .policies import ExpertPolicy, RandomPolicy, build_policy
from .protocol import TaskSpec, TrialJob, build_jobs, paper_trials, select_tasks
from .runner import run_eval

__all__ = [
    "EvalConfig",
    "ExpertPolicy",
    "LoopSettings",
    "OfflineConfig",
    "RandomPolicy",
    "ServerConfig",
    "TaskSpec",
    "TrialJob",
    "aggregate",
    "build_jobs",
    "build_policy",
    "paper_trials",
    "run_eval",
    "run_trial",
    "select_tasks",
    "summarise",
    "wilson_interval",
]
