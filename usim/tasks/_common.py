"""Shared machinery of the twenty USIM tasks: success-rule trackers, metrics, start placement.

The success rules are small state machines fed one sample per control step, kept free of MuJoCo so they
can be tested on constructed cases:

* ``HoldTimer`` — grasping: the object is gripped *and* relocated (lifted or carried away from where it
  lay) continuously for ``hold_s`` (3 s, the paper's rule); a drop resets the clock.
* ``WaypointProgress`` — navigation: waypoints reached in order (each within its acceptance radius); the
  episode succeeds when the last one is reached within the task's success radius.
* ``TrackTimer`` — tracking: cumulative time with the target in view and within the safety distance;
  losing it for ``lost_timeout_s`` in a row ends the episode as a failure.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from usim.tasks.base import Task, TaskStatus

if TYPE_CHECKING:
    from usim.sim import Simulator

EPS = 1e-9
# The camera that must see the target at the start, by robot kind (the ego view / the left of the pair).
START_CAMERA = {"arm": "ego", "stereo": "left"}
# Contrast a target must keep at the start distance (5 %: clearly visible, not just detectable).
START_CONTRAST = 0.05


# ---------------------------------------------------------------------------------------------- rules
@dataclass
class HoldTimer:
    """Continuous-hold clock: ``update(t, holding)`` → True once ``holding`` has lasted ``hold_s``."""

    hold_s: float = 3.0
    since: float | None = None
    held_s: float = 0.0  # the current hold so far
    longest_s: float = 0.0

    def update(self, t: float, holding: bool) -> bool:
        if not holding:
            self.since = None
            self.held_s = 0.0
            return False
        if self.since is None:
            self.since = t
        self.held_s = t - self.since
        self.longest_s = max(self.longest_s, self.held_s)
        return self.held_s >= self.hold_s - EPS


def relocated(obj_pos, rest_pos, lift_m: float = 0.05, shift_m: float = 0.15) -> bool:
    """Whether an object left its resting place: lifted ``lift_m`` above it or moved ``shift_m`` across."""
    d = np.asarray(obj_pos, float) - np.asarray(rest_pos, float)
    return bool(d[2] >= lift_m or np.hypot(d[0], d[1]) >= shift_m)


@dataclass
class WaypointProgress:
    """Ordered waypoints: the next one counts as reached inside ``accept_radius`` (the last one: inside
    ``final_radius``); ``update(pos)`` → True once all are reached."""

    waypoints: np.ndarray
    accept_radius: float
    final_radius: float
    index: int = 0

    def __post_init__(self) -> None:
        self.waypoints = np.atleast_2d(np.asarray(self.waypoints, float))
        if self.waypoints.shape[0] < 1 or self.waypoints.shape[1] != 3:
            raise ValueError(f"waypoints must be (N >= 1, 3), got {self.waypoints.shape}")

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    @property
    def current(self) -> np.ndarray:
        """The waypoint being approached (the last one once all are reached)."""
        return self.waypoints[min(self.index, len(self.waypoints) - 1)]

    def radius(self, i: int) -> float:
        return self.final_radius if i == len(self.waypoints) - 1 else self.accept_radius

    def update(self, pos: np.ndarray) -> bool:
        pos = np.asarray(pos, float)
        while (
            not self.done
            and np.linalg.norm(pos - self.waypoints[self.index]) <= self.radius(self.index) + EPS
        ):
            self.index += 1
        return self.done


@dataclass
class TrackTimer:
    """Cumulative tracking time: adds the step's duration while the target is in view and within
    ``safety_distance``; returns (success, failure) — failure after ``lost_timeout_s`` without it."""

    required_s: float
    safety_distance: float
    lost_timeout_s: float
    tracked_s: float = 0.0
    last_t: float | None = None
    last_ok_t: float | None = None
    distances: list[float] = field(default_factory=list)

    def update(self, t: float, in_view: bool, distance: float) -> tuple[bool, str | None]:
        ok = bool(in_view) and distance <= self.safety_distance
        if self.last_t is None:
            self.last_t = t
            self.last_ok_t = t  # the episode starts with the target found
        dt = max(t - self.last_t, 0.0)
        if ok:
            self.tracked_s += dt
            self.last_ok_t = t
        self.last_t = t
        self.distances.append(float(distance))
        if self.tracked_s >= self.required_s - EPS:
            return True, None
        if t - self.last_ok_t > self.lost_timeout_s + EPS:
            return False, f"target lost for more than {self.lost_timeout_s:.0f} s"
        return False, None

    @property
    def mean_distance(self) -> float:
        return float(np.mean(self.distances)) if self.distances else float("nan")


# ---------------------------------------------------------------------------------------------- geometry
def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def heading_to(src: np.ndarray, dst: np.ndarray) -> float:
    d = np.asarray(dst, float) - np.asarray(src, float)
    return float(np.arctan2(d[1], d[0]))


def polyline_length(points: np.ndarray) -> float:
    points = np.atleast_2d(np.asarray(points, float))
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def path_through_balls(
    start, waypoints, radii, max_iterations: int = 20000, rel_tol: float = 1e-7
) -> tuple[np.ndarray, float, float]:
    """The shortest path from ``start`` that enters each ball (centre c_i, radius r_i) in order.

    Returns (contact points x_i (N, 3), their path length U, a certified lower bound B) with
    B <= the length of *every* path from ``start`` that enters the balls in order <= U, and U − B below
    ``rel_tol`` · max(1, U) at convergence (a few hundred iterations on the tasks' layouts).

    The problem — minimise Σ_i |x_i − x_{i−1}| (x_0 = start) subject to |x_i − c_i| <= r_i — is convex;
    it is solved with the Chambolle–Pock primal–dual method (projections onto the balls and onto unit
    balls only). Its dual variables u_i (|u_i| <= 1) give the bound by weak duality: for any feasible path,
        Σ|x_i − x_{i−1}| >= Σ u_i·(x_i − x_{i−1}) = −u_1·x_0 + Σ_i x_i·w_i
                         >= −u_1·x_0 + Σ_i (c_i·w_i − r_i |w_i|)
    with w_i = u_i − u_{i+1} (u_{N+1} = 0). Any path visiting the balls in order — a robot's path through
    positions sampled where success is judged — is at least B long, so S·ℓ/max(p, ℓ) with ℓ = B is a
    true SPL term. Overlapping balls and a start inside the first ball are fine (segments of length 0).
    """
    s = np.asarray(start, float)
    c = np.atleast_2d(np.asarray(waypoints, float))
    r = np.broadcast_to(np.asarray(radii, float), (len(c),)).astype(float)
    if s.shape != (3,) or c.shape[1] != 3:
        raise ValueError(f"start must be (3,) and waypoints (N, 3), got {s.shape} and {c.shape}")
    if np.any(r < 0):
        raise ValueError(f"radii must be >= 0, got {r}")

    def to_balls(x):
        off = x - c
        n = np.linalg.norm(off, axis=1, keepdims=True)
        return np.where(n <= r[:, None], x, c + off * (r[:, None] / np.maximum(n, 1e-300)))

    def k_transpose(u):  # adjoint of the segment operator x -> (x_i − x_{i−1})
        return u - np.vstack([u[1:], np.zeros((1, 3))])

    def lower_bound(u):
        w = k_transpose(u)
        return float(-u[0] @ s + np.sum(np.einsum("ij,ij->i", c, w) - r * np.linalg.norm(w, axis=1)))

    scale = 3.0  # metres per unit of the dual: balances the two step sizes (tau·sigma·|K|² < 1, |K| <= 2)
    tau, sigma = 0.49 * scale, 0.49 / scale
    x = to_balls(c.copy())
    x_bar, u = x.copy(), np.zeros_like(c)
    best_x, upper = x.copy(), polyline_length(np.vstack([s, x]))
    lower = max(0.0, lower_bound(u))
    for k in range(max_iterations):
        u = u + sigma * np.diff(np.vstack([s, x_bar]), axis=0)
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1.0)
        x_new = to_balls(x - tau * k_transpose(u))
        x_bar, x = 2.0 * x_new - x, x_new
        if k % 10 == 0:
            lower = max(lower, lower_bound(u))
            length = polyline_length(np.vstack([s, x]))
            if length < upper:
                best_x, upper = x.copy(), length
            if upper - lower <= rel_tol * max(1.0, upper):
                break
    return best_x, upper, min(lower, upper)


def shortest_path_through_balls(start, waypoints, radii) -> float:
    """ℓ of SPL for waypoint tasks: the certified lower bound of ``path_through_balls`` — never longer than
    any path from ``start`` that enters each waypoint's ball in order, and equal to the shortest one up to
    1e-7 relative."""
    return path_through_balls(start, waypoints, radii)[2]


# ---------------------------------------------------------------------------------------------- base
class UsimTask(Task):
    """What the twenty tasks share on top of ``Task``: metrics, a ``waypoints`` view, start placement.

    Subclasses implement ``reset_episode`` (placement), ``target_world`` and ``judge`` (the rule, called by
    ``evaluate`` after the metrics are updated). ``success`` latches: once met it stays met.
    """

    accept_radius_m: float = 1.0  # intermediate waypoints
    start_tries: int = 60

    def __init__(self) -> None:
        super().__init__()
        self._success = False
        self._stage = False
        self._path = 0.0
        self._last_pos: np.ndarray | None = None
        self._shortest = 0.0
        self._distances: list[float] = []
        self.start_visible = True
        self.start_in_view = True  # the target in the start camera's view before any search turn
        self.start_pos = np.zeros(3)
        self.start_yaw = 0.0

    # -- episode --------------------------------------------------------------------------------------
    def reset(self, sim: Simulator, rng: np.random.Generator) -> None:
        # Mix the task id in, so two tasks of one scene draw different episodes from the same seed.
        rng = np.random.default_rng([task_salt(self.id), *rng.integers(0, 2**32, size=2, dtype=np.uint64)])
        self._success = False
        self._stage = False
        self._path = 0.0
        self._distances = []
        self.start_visible = True
        self.start_in_view = True
        mujoco.mj_forward(sim.model, sim.data)  # the scene moved static bodies: refresh their poses
        self.reset_episode(sim, rng)
        mujoco.mj_forward(sim.model, sim.data)
        self._last_pos = sim.robot_pose()[0]
        self.start_pos = self._last_pos.copy()
        self._shortest = float(self.compute_shortest_path(sim))

    def reset_episode(self, sim: Simulator, rng: np.random.Generator) -> None:  # pragma: no cover
        raise NotImplementedError

    def evaluate(self, sim: Simulator) -> TaskStatus:
        pos = sim.robot_pose()[0]
        if self._last_pos is not None:
            self._path += float(np.linalg.norm(pos - self._last_pos))
        self._last_pos = pos
        status = self.judge(sim)
        self._success = self._success or status.success
        self._stage = self._stage or status.stage_success
        self._distances.append(self.distance_to_target(sim))
        failure = None if self._success else status.failure
        return TaskStatus(success=self._success, stage_success=self._stage, failure=failure)

    def judge(self, sim: Simulator) -> TaskStatus:  # pragma: no cover
        raise NotImplementedError

    # -- what experts and metrics read ----------------------------------------------------------------
    def waypoints(self, sim: Simulator) -> np.ndarray:
        """The goal points the episode visits in order, (N, 3) world frame (one point for goto tasks)."""
        return np.atleast_2d(self.target_world(sim)[0])

    def shortest_path_length(self, sim: Simulator) -> float:
        """ℓ of SPL for this episode, fixed at reset (see ``compute_shortest_path``)."""
        return self._shortest

    def compute_shortest_path(self, sim: Simulator) -> float:
        """Default: straight line from the start to the target minus the success radius."""
        return max(0.0, self.distance_to_target(sim) - self.success_radius_m)

    def metrics(self, sim: Simulator) -> dict[str, float]:
        """Per-episode numbers for sim_eval: path travelled, ℓ, distance now, mean distance so far."""
        return {
            "path_length": self._path,
            "shortest_path_length": self._shortest,
            "distance_to_target": self.distance_to_target(sim),
            "mean_distance_to_target": float(np.mean(self._distances)) if self._distances else float("nan"),
            "start_visible": float(self.start_visible),
            "start_in_view": float(self.start_in_view),
        }

    @property
    def path_length(self) -> float:
        return self._path

    # -- start placement ------------------------------------------------------------------------------
    @property
    def start_camera(self) -> str:
        return START_CAMERA[self.robot]

    def visibility_m(self, sim: Simulator) -> float:
        """How far a target stays clearly visible in this episode's water (inf without optics)."""
        water = getattr(sim, "water", None)
        if water is None or not hasattr(water, "visibility_m"):
            return float("inf")
        return float(water.visibility_m(START_CONTRAST))

    def place_robot(
        self, sim: Simulator, rng: np.random.Generator, sample, look_at, ignore_body=None
    ) -> None:
        """Put the robot at the first ``sample(rng) -> (pos, yaw)`` that is collision-free and sees
        ``look_at(pos) -> point`` from the start camera; after ``start_tries`` misses, the last
        collision-free candidate is kept and ``start_visible`` is False (reported in ``metrics``)."""
        fallback = None
        for _ in range(self.start_tries):
            pos, yaw = sample(rng)
            sim.set_robot_pose(pos, yaw)
            if robot_in_collision(sim):
                continue
            fallback = (pos, yaw)
            if sim.in_view(look_at(pos), self.start_camera, ignore_body=ignore_body):
                self.start_pos, self.start_yaw = np.asarray(pos, float), float(yaw)
                return
        if fallback is None:
            fallback = sample(rng)
        self.start_visible = False
        sim.set_robot_pose(*fallback)
        self.start_pos, self.start_yaw = np.asarray(fallback[0], float), float(fallback[1])

    def turn_away(self, sim: Simulator, rng: np.random.Generator, p: float, point) -> None:
        """With probability ``p``, turn the placed robot in place (0.9–π rad either way) so that ``point``
        is out of the start camera's field of view: the episode opens with a search — turn until the
        landmark comes into view, what the expert does and a camera policy can imitate. The start stays
        one that sees ``point`` once facing it (``start_visible``); ``start_in_view`` says whether it is in
        view at the very start. A turned pose in collision is not used. Draws from ``rng`` either way."""
        turn, offset = rng.random() < p, rng.uniform(0.9, np.pi) * rng.choice([-1.0, 1.0])
        if not turn or not self.start_visible:
            return
        yaw = float(np.angle(np.exp(1j * (self.start_yaw + offset))))  # wrapped to (-pi, pi]
        sim.set_robot_pose(self.start_pos, yaw)  # (recomputes kinematics and contacts)
        seen = sim.in_view(np.asarray(point, float), self.start_camera, occlusion=False)
        if robot_in_collision(sim) or seen:
            sim.set_robot_pose(self.start_pos, self.start_yaw)
            return
        self.start_yaw = yaw
        self.start_in_view = False


def _body_reach(model: mujoco.MjModel, body: int, root: int) -> float:
    """Upper bound of the distance from ``root``'s origin to ``body``'s origin over every joint value:
    the chain's offsets (+ twice a hinge/ball anchor's offset, + a slide's longest travel)."""
    total = 0.0
    while body != root:
        total += float(np.linalg.norm(model.body_pos[body]))
        for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
            total += 2.0 * float(np.linalg.norm(model.jnt_pos[j]))
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                total += float(np.max(np.abs(model.jnt_range[j])))
        body = int(model.body_parentid[body])
        if body == 0:
            raise ValueError("body is not below the given root")
    return total


def _geoms_reach(model: mujoco.MjModel, root: int) -> float:
    """Upper bound of the distance from ``root``'s origin to any point of any geom of its subtree."""
    best = 0.0
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if not _below(model, b, root):
            continue
        reach = _body_reach(model, b, root) + float(np.linalg.norm(model.geom_pos[g])) + model.geom_rbound[g]
        best = max(best, float(reach))
    return best


def _below(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return False


def touch_reach(model: mujoco.MjModel, object_body: str, robot_body: str = "rov") -> float:
    """How far the robot's reference point can be from an object's origin while any robot geom touches
    any of the object's geoms (a bound over every arm pose: geometry, not the expert's habits)."""
    rov = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot_body)
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, object_body)
    if rov < 0 or obj < 0:
        raise KeyError(f"no body {robot_body!r} or {object_body!r} in the model")
    return _geoms_reach(model, rov) + _geoms_reach(model, obj)


def task_salt(task_id: str) -> int:
    """A stable 32-bit number from a task id (hashlib, not ``hash()``: identical across processes)."""
    return int.from_bytes(hashlib.sha256(str(task_id).encode()).digest()[:4], "little")


def robot_in_collision(sim: Simulator) -> bool:
    """Whether any robot geom touches a non-robot geom right now (needs an up-to-date ``mj_forward``)."""
    m, d = sim.model, sim.data
    if d.ncon == 0:
        return False
    rov = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rov")
    geoms = d.contact.geom[: d.ncon]
    robot = m.body_rootid[m.geom_bodyid[geoms]] == rov
    return bool(np.any(robot[:, 0] != robot[:, 1]))
