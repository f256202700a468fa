"""The twelve grasping tasks: Pick{Blue, BlueX, Pipe0, Pipe1, Red, RedX}-{Factory, Shallow}.

Every grasping world holds all six objects: the target and one to three distractors lie on the work
surface (a factory table or the flat centre of the seabed), the rest wait in a locker below the floor, so
the instruction — not the scene — says which object to take. The vehicle starts away from the work area —
3.5–7 m (factory) or 3–10 m (seabed) from the target (factory: within 90 % of the visibility, so the table
is clearly visible), 1.0–2.0 m above the surface — facing it, with the line of sight to the target clear
(ray cast): at that range a 2.6 cm object is sub-pixel at 128², so what leads the approach is the work
area (the table, the seabed patch and what lies around it). In ``search_share`` of the episodes the
vehicle starts turned away (the target out of the ego view): the expert turns in place until it comes
into view.

Success (the paper's rule): the jaws grip the target (both pads in contact) while it is relocated — lifted
5 cm above where it lay or carried 15 cm away — continuously for 3 s. The CAP target is the object's pose.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import mujoco
import numpy as np

from usim.objects import OBJECTS, add_object, object_def
from usim.tasks._common import HoldTimer, UsimTask, heading_to, relocated, touch_reach, yaw_quat
from usim.tasks.base import TaskStatus, register_task

if TYPE_CHECKING:
    from usim.sim import Simulator

# The locker sits this far under the scene's nominal floor: below every terrain, out of every camera's
# sight and out of the robot's reach. Its depth no longer touches rendering: the Simulator sets the cameras'
# clip planes in metres after compile (``usim.scenes.base.set_clip_planes``), whatever the model's extent.
LOCKER_DEPTH = 20.0
HOLD_S = 3.0
LIFT_M = 0.05
SHIFT_M = 0.15

DESCRIPTIONS = {
    "blue": "blue block",
    "red": "red cylinder",
    "blueX": "blue cross",
    "redX": "red cross",
    "pipe0": "grey pipe",
    "pipe1": "orange pipe",
}
PLACES = {"factory": "on the work table", "seabed": "on the seabed"}


def grasp_instructions(obj: str, scene: str) -> tuple[str, ...]:
    """Canonical instruction first, then paraphrases."""
    desc, place = DESCRIPTIONS[obj], PLACES[scene]
    return (
        f"Pick up the {desc}.",
        f"Grasp the {desc} {place} and lift it.",
        f"Find the {desc} and pick it up with the gripper.",
        f"Use the arm to grab the {desc} and hold it.",
        f"Take the {desc} {place}.",
    )


def locker_z(scene_name: str) -> float:
    from usim.scenes import get_scene

    return float(get_scene(scene_name).floor_z) - LOCKER_DEPTH


def add_object_locker(spec: mujoco.MjSpec, z: float) -> None:
    """A shelf below the floor where the episode's unused objects rest."""
    body = spec.worldbody.add_body(name="object_locker", pos=[0.0, 0.0, z])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[3.0, 1.0, 0.05], rgba=[0.2, 0.2, 0.2, 1])


def park_objects(sim: Simulator, names: list[str], z: float) -> None:
    for k, name in enumerate(names):
        obj = object_def(name)
        sim.set_body_pose(
            obj.body_name, [-2.5 + 0.6 * k, 0.0, z + 0.05 + obj.half_height + 0.005], yaw_quat(0.0)
        )


class GraspTask(UsimTask):
    """Pick up ``object_name`` in ``scene`` (see the module docstring)."""

    category = "grasping"
    robot = "arm"
    max_duration_s = 240.0
    success_radius_m = 0.0  # a grip, not a radius
    object_name: ClassVar[str] = ""
    max_distractors: ClassVar[int] = 3
    start_distance: ClassVar[tuple[float, float]] = (3.0, 7.0)  # horizontal, start → object
    start_height: ClassVar[tuple[float, float]] = (1.0, 2.0)
    start_visibility_share: ClassVar[float] = 0.9  # of the water's visibility: the work area stays clear
    search_share: ClassVar[float] = 0.5  # episodes that start turned away from the work area

    def __init__(self) -> None:
        super().__init__()
        self.timer = HoldTimer(HOLD_S)
        self.rest_pos = np.zeros(3)
        self.distractors: list[str] = []
        self.surface_name = ""

    @property
    def object_body(self) -> str:
        return object_def(self.object_name).body_name

    def build(self, spec: mujoco.MjSpec, rng: np.random.Generator) -> None:
        z = locker_z(self.scene)
        add_object_locker(spec, z)
        for k, name in enumerate(OBJECTS):
            add_object(spec, name, pos=(-2.5 + 0.6 * k, 0.0, z + 0.2))

    # -- episode --------------------------------------------------------------------------------------
    def place_objects(self, sim: Simulator, rng: np.random.Generator) -> np.ndarray:
        """Target + distractors on one work surface, the rest parked; returns the target's rest position."""
        scene = sim.scene
        surface = scene.surfaces[int(rng.integers(len(scene.surfaces)))]
        self.surface_name = surface.name
        others = [n for n in OBJECTS if n != self.object_name]
        n_distract = int(rng.integers(1, self.max_distractors + 1))
        self.distractors = [others[i] for i in rng.choice(len(others), size=n_distract, replace=False)]
        placed: list[tuple[np.ndarray, float]] = []
        rest = np.zeros(3)
        for name in [self.object_name, *self.distractors]:
            obj = object_def(name)
            spot = None
            for _ in range(100):
                p = scene.sample_on_surface(
                    sim.model, sim.data, rng, surface, margin=obj.footprint_radius + 0.04
                )
                if all(np.hypot(*(p - q)[:2]) >= obj.footprint_radius + r + 0.08 for q, r in placed):
                    spot = p
                    break
            if spot is None:  # a crowded surface: drop this distractor rather than overlap
                self.distractors.remove(name)
                continue
            placed.append((spot, obj.footprint_radius))
            pos = spot + np.array([0.0, 0.0, obj.half_height + 0.003])
            sim.set_body_pose(obj.body_name, pos, yaw_quat(rng.uniform(-np.pi, np.pi)))
            if name == self.object_name:
                rest = pos
        unused = [n for n in OBJECTS if n != self.object_name and n not in self.distractors]
        park_objects(sim, unused, locker_z(self.scene))
        return rest

    def start_sampler(self, sim: Simulator, anchor: np.ndarray):
        """(rng) -> (pos, yaw): a start near ``anchor`` in the scene bounds, facing it."""
        (x0, x1), (y0, y1) = sim.scene.bounds
        lo, hi = self.start_distance
        d_max = max(lo + 0.5, min(hi, self.start_visibility_share * self.visibility_m(sim)))

        def sample(rng):
            for _ in range(50):
                d = rng.uniform(lo, d_max)
                b = rng.uniform(-np.pi, np.pi)
                pos = anchor + np.array([d * np.cos(b), d * np.sin(b), rng.uniform(*self.start_height)])
                if x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1:
                    break
            yaw = heading_to(pos, anchor) + rng.uniform(-0.3, 0.3)
            return pos, yaw

        return sample

    def reset_episode(self, sim: Simulator, rng: np.random.Generator) -> None:
        self.place_start(sim, rng)
        self.turn_away(sim, rng, self.search_share, self.rest_pos)

    def place_start(self, sim: Simulator, rng: np.random.Generator) -> None:
        """Objects, then the robot facing the target with a clear line of sight to it."""
        self.timer = HoldTimer(HOLD_S)
        self.rest_pos = self.place_objects(sim, rng)
        self.place_robot(
            sim,
            rng,
            self.start_sampler(sim, self.rest_pos),
            lambda _p: self.rest_pos.copy(),
            ignore_body=self.object_body,
        )

    # -- rule -----------------------------------------------------------------------------------------
    def holding(self, sim: Simulator) -> bool:
        """Gripped by both jaws and away from where it lay."""
        pos = sim.body_pose(self.object_body)[0]
        return bool(sim.grasped(self.object_body) and relocated(pos, self.rest_pos, LIFT_M, SHIFT_M))

    def target_world(self, sim: Simulator) -> tuple[np.ndarray, np.ndarray]:
        return sim.body_pose(self.object_body)

    def judge(self, sim: Simulator) -> TaskStatus:
        holding = self.holding(sim)
        success = self.timer.update(sim.time, holding)
        return TaskStatus(success=success, stage_success=holding, failure=out_of_area(sim))

    def compute_shortest_path(self, sim: Simulator) -> float:
        """ℓ: the straight line from the start until the robot can first touch the object (``touch_reach``
        from its rest position; the jaws must touch it to grasp) — no grasp is possible on a shorter path."""
        return max(
            0.0,
            float(np.linalg.norm(self.start_pos - self.rest_pos)) - touch_reach(sim.model, self.object_body),
        )

    def metrics(self, sim: Simulator) -> dict[str, float]:
        out = super().metrics(sim)
        out.update(hold_s=self.timer.held_s, longest_hold_s=self.timer.longest_s)
        return out


def out_of_area(sim: Simulator, margin: float = 6.0) -> str | None:
    """Failure when the vehicle has left the scene's area by more than ``margin`` m (it is lost)."""
    pos = sim.robot_pose()[0]
    (x0, x1), (y0, y1) = sim.scene.bounds
    if pos[0] < x0 - margin or pos[0] > x1 + margin or pos[1] < y0 - margin or pos[1] > y1 + margin:
        return "left the work area"
    return None


_SCENE_SUFFIX = {"Factory": "factory", "Shallow": "seabed"}
# Factory: capped further by the coastal water's visibility (6–8 m); the seabed's clear water allows 10 m.
_START_DISTANCE = {"factory": (3.5, 7.0), "seabed": (3.0, 10.0)}
_OBJECT_ID = {
    "blue": "Blue",
    "blueX": "BlueX",
    "pipe0": "Pipe0",
    "pipe1": "Pipe1",
    "red": "Red",
    "redX": "RedX",
}


def _define(obj: str, suffix: str) -> type[GraspTask]:
    scene = _SCENE_SUFFIX[suffix]
    task_id = f"Pick{_OBJECT_ID[obj]}-{suffix}"
    cls = type(
        f"Pick{_OBJECT_ID[obj]}{suffix}",
        (GraspTask,),
        {
            "__doc__": f"{task_id}: pick up the {DESCRIPTIONS[obj]} {PLACES[scene]} ({scene} scene).",
            "__module__": __name__,
            "scene": scene,
            "object_name": obj,
            "start_distance": _START_DISTANCE[scene],
            "instructions": grasp_instructions(obj, scene),
        },
    )
    return register_task(task_id)(cls)


GRASP_TASKS: dict[str, type[GraspTask]] = {}
for _suffix in _SCENE_SUFFIX:
    for _obj in _OBJECT_ID:
        _cls = _define(_obj, _suffix)
        GRASP_TASKS[_cls.id] = _cls
        globals()[_cls.__name__] = _cls
