"""`make demo`: the whole chain at small scale, on embedded defaults.

    usim.collect  ->  train.py recipe=u0_tiny  ->  sim_eval (closed loop, reduced protocol)  ->  tables

Every stage is one of the project's own commands, run as a subprocess exactly as a user would type it, so
the demo exercises the real entry points. Each stage resumes: collection and evaluation continue from
what they finished, training continues from its last checkpoint, and a finished stage is skipped. So an
interrupted `make demo` picks up where it stopped. Output: `outputs/demo_pipeline/` (override with
`DEMO_OUT`). Sizes are chosen to finish in well under 30 minutes on 2 CPU cores.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(os.environ.get("DEMO_OUT", ROOT / "outputs" / "demo_pipeline"))
# One task per category: the demo shows the whole loop, not a benchmark (that is `trials=paper`).
TASKS = os.environ.get("DEMO_TASKS", "GotoChargeStation,PickBlue-Shallow,TransferRed-Shallow,FollowBoat")
EPISODES = int(os.environ.get("DEMO_EPISODES", "6"))
IMAGE_SIZE = int(os.environ.get("DEMO_IMAGE_SIZE", "64"))
TRAIN_STEPS = int(os.environ.get("DEMO_TRAIN_STEPS", "600"))
TRIALS = int(os.environ.get("DEMO_TRIALS", "2"))
WORKERS = int(os.environ.get("DEMO_WORKERS", "2"))


def run(stage: str, args: list[str]) -> None:
    print(f"\n=== {stage}: {' '.join(args)}", flush=True)
    t0 = time.perf_counter()
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("WANDB_MODE", "offline")
    env.setdefault("WANDB_DIR", str(OUT / "wandb"))
    env.setdefault("HF_HUB_OFFLINE", "1")
    env.setdefault("HF_HOME", str(ROOT / ".cache" / "huggingface"))
    subprocess.run([sys.executable, *args], cwd=ROOT, env=env, check=True)
    print(f"=== {stage} done in {time.perf_counter() - t0:.0f} s", flush=True)


def collect(data: Path) -> None:
    if (data / "meta" / "split.json").exists() and (data / "README.md").exists():
        print(f"\n=== collect: {data} is complete, skipped")
        return
    args = [
        "-m",
        "usim.collect",
        "preset=usim_mini",
        f"tasks=[{TASKS}]",
        f"episodes={EPISODES}",
        f"image_size={IMAGE_SIZE}",
        f"workers={WORKERS}",
        f"out={data}",
    ]
    if data.exists():
        args.append("resume=true")
    run("collect", args)


def train(data: Path, run_dir: Path) -> Path:
    final = run_dir / "pretrained_model"
    if (final / "model.safetensors").exists():
        print(f"\n=== train: {final} exists, skipped")
        return final
    args = [
        "train.py",
        "recipe=u0_tiny",
        f"data.root={data}",
        f"output_dir={run_dir}",
        f"train.steps={TRAIN_STEPS}",
        f"train.save_every={max(TRAIN_STEPS // 4, 1)}",
        "eval.enabled=false",  # the offline APE is a later stage, through sim_eval.offline
        # Two cores: decode in the main process and keep decoded items (a small dataset is read ~2 times);
        # one intra-op thread. Measured here: 54 samples/s vs 26 with 2 DataLoader workers + 2 threads.
        "data.num_workers=0",
        "data.cache_items=true",
        "train.cpu_threads=1",
    ]
    if any((run_dir / "checkpoints").glob("step_*")):
        args.append("resume=true")
    run("train", args)
    return final


def evaluate(stage: str, policy: Path | str, results: Path, trials: int) -> None:
    run(
        stage,
        [
            "-m",
            "sim_eval",
            f"policy={policy}",
            f"tasks={TASKS}",
            f"trials={trials}",
            f"workers={WORKERS}",
            f"env.image_size={IMAGE_SIZE}",
            "videos=1",
            f"out={results}",
        ],
    )


def main() -> None:
    t0 = time.perf_counter()
    OUT.mkdir(parents=True, exist_ok=True)
    data, run_dir, results = OUT / "data", OUT / "train", OUT / "results"
    run("simulator demo", ["-m", "usim.demo"])  # station keeping + go-to-point video, speeds printed
    # One expert rollout per category, recorded (ego + wrist/stereo, instruction, time) as mp4.
    evaluate("expert videos", "expert", OUT / "expert", trials=1)
    collect(data)
    policy = train(data, run_dir)
    evaluate("evaluate u0_tiny", policy, results, trials=TRIALS)
    offline = OUT / "offline"
    if not (offline / "offline.md").exists():
        run(
            "offline APE",
            [
                "-m",
                "sim_eval.offline",
                f"policy={policy}",
                f"data.root={data}",
                "split=test",
                f"out={offline}",
            ],
        )
    print("\n=== offline APE on the test split (paper's offline table) + CAP target error")
    print((offline / "offline.md").read_text())
    print("=== closed-loop results (u0_tiny, reduced protocol)")
    table = results / "tables.md"
    print(table.read_text() if table.exists() else "(no tables.md)")
    print(f"\nall outputs under {OUT} ({time.perf_counter() - t0:.0f} s this run)")
    if shutil.which("du"):
        subprocess.run(["du", "-sh", str(OUT)], check=False)


if __name__ == "__main__":
    main()
