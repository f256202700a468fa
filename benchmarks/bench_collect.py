"""End-to-end collection rate: simulate + render two cameras + encode (h264) + write, 1 and 2 workers.

    .venv/bin/python benchmarks/bench_collect.py [--size 128] [--episodes 2] [--seconds 10] [--source usim]

Each row runs ``usim.collect.collect`` into a fresh folder (the merge included) and reports the rate its
workers sustained (frames / collection wall time) and the whole command's rate (spawn, merge included).
The projected ``usim_full`` time is the paper's 905K frames at the sustained rate. With ``--source fake``
it measures the write path alone (no simulator), an upper bound for what the collector adds.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from usim.collect import collect, parse_overrides  # noqa: E402

PAPER_FRAMES = 905_000
TARGET_FPS = 85.0


def _tasks(source: str) -> list[str]:
    if source == "fake":
        return ["FakePickBlue-Factory", "FakeGotoCharge"]
    from usim.collect.usim_source import UsimSource

    cat = UsimSource().catalogue()
    preset = [t for t, info in cat.items() if info.in_presets]
    # one arm and one stereo task when the paper's tasks exist, else whatever is registered
    picks = []
    for robot in ("arm", "stereo"):
        pool = [t for t in (preset or list(cat)) if cat[t].robot == robot]
        picks += pool[:1]
    return picks or list(cat)[:2]


def run(source: str, workers: int, size: int, episodes: int, seconds: float, tasks: list[str]) -> dict:
    out = tempfile.mkdtemp(prefix="bench_collect_")
    try:
        args = [
            "preset=usim_mini",
            f"source={source}",
            f"out={out}/ds",
            f"workers={workers}",
            f"image_size={size}",
            f"episodes={episodes}",
            f"max_duration_s={seconds}",
            "keep_failures=true",
            "progress=false",
            f"tasks=[{','.join(tasks)}]",
        ]
        t0 = time.perf_counter()
        result = collect(parse_overrides(args))
        wall = time.perf_counter() - t0
        frames = sum(r.num_frames for r in result.kept)
        cpu_ms = 1000 * result.cpu_s_this_run / max(result.frames_this_run, 1)
        return {
            "frames": frames,
            "sustained": result.frames_per_s,
            "end_to_end": frames / wall,
            "wall": wall,
            "cpu_ms": cpu_ms,
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _import_worker_modules(source: str) -> None:
    import lerobot.datasets.aggregate  # noqa: F401
    import lerobot.datasets.lerobot_dataset  # noqa: F401

    import usim.collect.worker  # noqa: F401

    if source == "usim":
        import usim.experts  # noqa: F401


def startup_cpu_s(source: str) -> float:
    """CPU seconds a freshly spawned worker spends importing its modules (torch, lerobot, usim)."""
    import multiprocessing as mp
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = mp.get_context("spawn").Process(target=_import_worker_modules, args=(source,))
    p.start()
    p.join()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def source_only(
    source: str, size: int, episodes: int, seconds: float, tasks: list[str]
) -> tuple[float, float]:
    """Simulate + render + expert alone (frames dropped on the floor), one process -> (frames/s, CPU ms per
    frame). What the collector adds is the difference to the 1-worker row."""
    from usim.collect.source import make_source
    from usim.seeds import collection_seed

    src = make_source(source, size)
    count = [0]

    def on_frame(_frame) -> None:
        count[0] += 1

    total = cpu = 0.0
    for task in tasks:
        for i in range(episodes):
            t0, c0 = time.perf_counter(), time.process_time()
            src.run_episode(task, collection_seed(task, i), on_frame, seconds)
            total += time.perf_counter() - t0
            cpu += time.process_time() - c0
    src.close()
    return count[0] / total, 1000 * cpu / count[0]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--episodes", type=int, default=2, help="episodes per task")
    p.add_argument("--seconds", type=float, default=10.0, help="episode length cap (s)")
    p.add_argument("--source", default="usim", choices=["usim", "fake"])
    p.add_argument("--workers", default="1,2")
    p.add_argument("--repeats", type=int, default=1)
    a = p.parse_args()
    tasks = _tasks(a.source)
    _import_worker_modules(a.source)  # the in-process row must not pay the imports inside its window
    startup = startup_cpu_s(a.source)
    print(f"source={a.source} tasks={tasks} size={a.size}^2 episodes/task={a.episodes} cap={a.seconds}s")
    print(f"cpu cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    rows = []
    for w in (int(x) for x in a.workers.split(",")):
        runs = [run(a.source, w, a.size, a.episodes, a.seconds, tasks) for _ in range(a.repeats)]
        sustained = statistics.median(r["sustained"] for r in runs)
        e2e = statistics.median(r["end_to_end"] for r in runs)
        cpu_ms = statistics.median(r["cpu_ms"] for r in runs)
        if w > 1:  # spawned workers pay their imports inside the window: take them out for steady state
            cpu_ms -= 1000 * w * startup / runs[0]["frames"]
        rows.append(
            (w, runs[0]["frames"], sustained, e2e, statistics.median(r["wall"] for r in runs), cpu_ms)
        )
    base = rows[0][2]
    alone, alone_cpu = source_only(a.source, a.size, a.episodes, a.seconds, tasks)
    header = (
        "| workers | frames | sustained frames/s | end-to-end frames/s | wall s | vs 1 worker"
        " | usim_full at sustained | CPU ms/frame | 2 idle cores, projected |"
    )
    print("\n" + header)
    print("|---|---|---|---|---|---|---|---|---|")
    for w, frames, sustained, e2e, wall, cpu_ms in rows:
        hours = PAPER_FRAMES / sustained / 3600
        ratio = sustained / base
        idle = 2000 / cpu_ms
        print(
            f"| {w} | {frames} | {sustained:.1f} | {e2e:.1f} | {wall:.1f} | {ratio:.2f}x | {hours:.1f} h "
            f"| {cpu_ms:.1f} | {idle:.0f} frames/s ({PAPER_FRAMES / idle / 3600:.1f} h) |"
        )
    print(
        f"| source alone (simulate + render + expert, 1 process, nothing written) | | {alone:.1f} | | | | "
        f"| {alone_cpu:.1f} | {2000 / alone_cpu:.0f} frames/s |"
    )
    best = max(r[2] for r in rows)
    verdict = "meets" if best >= TARGET_FPS else "misses"
    print(
        f"load average now {os.getloadavg()[0]:.1f}. 'projected' = 2 cores / CPU time per frame: the rate on"
        " an otherwise idle 2-core machine if two workers overlap perfectly; spawned rows have their measured"
        f" start-up ({startup:.1f} CPU s per worker) taken out."
    )
    print(
        f"\nbest sustained {best:.1f} frames/s {verdict} the {TARGET_FPS:.0f} frames/s target (905K in 3 h)"
    )


if __name__ == "__main__":
    main()
