"""Demo: the vehicle holds station, then swims to a point in the test basin; writes an mp4 and prints figures.

    MUJOCO_GL=egl python -m usim.demo [--seed 3] [--out outputs/demo]

Uses the ``GotoPoint-TestBasin`` task (stereo robot) in a 0.13 m/s current with slow gusts. The
controller is a plain PID on position, PD on heading and attitude whose body wrench goes through the
simulator's own thrust allocation (``ThrustAllocator``), so the video shows the physics, the thrusters
and the cameras working together. Output: ``<out>/usim_demo.mp4`` (chase view + left camera + a text
band) and ``<out>/usim_demo.json`` (the printed figures).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import usim  # noqa: E402
from usim.physics.hydro import CurrentParams  # noqa: E402
from usim.render import VideoWriter, compose_frame  # noqa: E402
from usim.sim import Simulator  # noqa: E402


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass
class PDGains:
    kp_xyz: float = 25.0  # N/m
    kd_xyz: float = 45.0  # N/(m/s)
    ki_xyz: float = 6.0  # N/(m·s), integral against the current
    max_integral: float = 25.0  # N, anti-windup
    kp_yaw: float = 4.0  # N·m/rad
    kd_yaw: float = 2.5
    kp_rp: float = 6.0  # roll/pitch levelling
    kd_rp: float = 2.0
    max_force: float = 60.0  # N per axis
    max_moment: float = 6.0  # N·m per axis


class StationController:
    """PID on world position, PD on heading and levelling; body wrench → 8 commands via the allocation."""

    def __init__(self, sim: Simulator, gains: PDGains | None = None):
        self.sim = sim
        self.g = gains or PDGains()
        self.bias = np.array([0.0, 0.0, -sim.robot_params.hull.net_buoyancy_n, 0.0, 0.0, 0.0])
        self.integral = np.zeros(3)  # world frame, N

    def wrench(self, goal: np.ndarray, yaw_goal: float) -> np.ndarray:
        g, sim = self.g, self.sim
        pos, R = sim.robot_pose()
        v, w = sim.robot_velocity()
        roll, pitch, yaw = sim.robot_rpy()
        e_world = goal - pos
        e_body = R.T @ e_world
        if np.linalg.norm(e_world) < 1.5:  # integrate near the set-point only (no wind-up while cruising)
            self.integral = np.clip(
                self.integral + g.ki_xyz * e_world * sim.control_dt, -g.max_integral, g.max_integral
            )
        force = np.clip(g.kp_xyz * e_body - g.kd_xyz * v + R.T @ self.integral, -g.max_force, g.max_force)
        moment = np.array(
            [
                -g.kp_rp * roll - g.kd_rp * w[0],
                -g.kp_rp * pitch - g.kd_rp * w[1],
                g.kp_yaw * _wrap(yaw_goal - yaw) - g.kd_yaw * w[2],
            ]
        )
        moment = np.clip(moment, -g.max_moment, g.max_moment)
        return np.concatenate([force, moment]) + self.bias

    def action(self, goal: np.ndarray, yaw_goal: float) -> np.ndarray:
        a = np.zeros(13, dtype=np.float32)
        a[5:] = self.sim.allocator.commands(self.wrench(goal, yaw_goal))
        return a


def run(seed: int, out: Path, hold_s: float = 5.0, max_s: float = 40.0, fps: int = 10) -> dict:
    current = CurrentParams(mean=(0.12, -0.06, 0.0), gust_std=0.04, gust_time_s=8.0)
    env = usim.make("GotoPoint-TestBasin", image_size=160, render_size=(320, 400), current=current)
    obs, info = env.reset(seed=seed)
    sim = env.sim
    ctrl = StationController(sim)
    start = info["robot_pos"].copy()
    start_yaw = float(sim.robot_rpy()[2])
    goal, _ = env.task.target_world(sim)
    out.mkdir(parents=True, exist_ok=True)
    video = out / "usim_demo.mp4"
    speeds, hold_drift = [], 0.0
    wall0 = time.perf_counter()
    phase = "hold"
    reached_t = None
    yaw_goal = start_yaw
    with VideoWriter(video, fps=fps) as writer:
        while sim.time < max_s - 1e-9:
            if phase == "hold" and sim.time >= hold_s:
                phase = "go"
            if phase == "hold":
                a = ctrl.action(start, start_yaw)
            else:
                d = goal - sim.robot_pose()[0]
                if np.linalg.norm(d[:2]) > 0.8:  # face the goal while far; keep the last heading near it
                    yaw_goal = float(np.arctan2(d[1], d[0]))
                a = ctrl.action(goal, yaw_goal)
            obs, _, terminated, truncated, info = env.step(a)
            speed = float(np.linalg.norm(info["robot_vel"][:3]))
            speeds.append(speed)
            if phase == "hold":
                hold_drift = max(hold_drift, float(np.linalg.norm(info["robot_pos"] - start)))
            err = float(np.linalg.norm(info["robot_pos"] - goal))
            if phase == "go" and reached_t is None and info["success"]:
                reached_t = sim.time
            lines = [
                f"t={sim.time:5.1f}s  {phase:4s}  speed {speed:.2f} m/s  to goal {err:.2f} m",
                "thrusters u: " + " ".join(f"{x:+.2f}" for x in a[5:]),
            ]
            frame = compose_frame([env.render(), obs["observation.images.left"]], lines)
            writer.append(frame)
            if phase == "go" and reached_t is not None and sim.time >= reached_t + 3.0:
                break
    wall = time.perf_counter() - wall0
    final = info["robot_pos"]
    report = {
        "seed": seed,
        "hold_s": hold_s,
        "current_m_s": round(float(np.linalg.norm(current.mean)), 3),
        "start": start.round(3).tolist(),
        "goal": np.asarray(goal).round(3).tolist(),
        "final": final.round(3).tolist(),
        "final_error_m": round(float(np.linalg.norm(final - goal)), 3),
        "station_keeping_max_drift_m": round(hold_drift, 3),
        "reached_goal_at_s": None if reached_t is None else round(reached_t, 1),
        "mean_speed_m_s": round(float(np.mean(speeds)), 3),
        "max_speed_m_s": round(float(np.max(speeds)), 3),
        "sim_time_s": round(sim.time, 1),
        "wall_time_s": round(wall, 2),
        "real_time_factor_with_video": round(sim.time / wall, 2),
        "video": str(video),
    }
    env.close()
    tmp = out / "usim_demo.json.tmp"
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(out / "usim_demo.json")
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description="USIM core demo: station keeping, then go to a point")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("outputs/demo"))
    args = ap.parse_args()
    r = run(args.seed, args.out)
    print(f"start {r['start']}  goal {r['goal']}")
    drift = r["station_keeping_max_drift_m"]
    print(f"held station {r['hold_s']} s in a {r['current_m_s']} m/s current: max drift {drift} m")
    print(
        f"final {r['final']}  error {r['final_error_m']} m  (inside 0.5 m at t = {r['reached_goal_at_s']} s)"
    )
    print(f"speed mean {r['mean_speed_m_s']} m/s, max {r['max_speed_m_s']} m/s")
    rtf = r["real_time_factor_with_video"]
    print(
        f"sim {r['sim_time_s']} s in {r['wall_time_s']} s wall ({rtf}x real time, rendering video + cameras)"
    )
    print(f"video: {r['video']}")


if __name__ == "__main__":
    main()
