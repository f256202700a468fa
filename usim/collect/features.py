"""The dataset's feature schema: one place that names every column and every vector element.

The state and action layouts are the authors' (REFERENCE §2), so GR00T-format tooling and our own
normalisers can slice by name instead of by magic index.
"""

from __future__ import annotations

FPS = 10

# (field, start, end, element names) — the 29-d state of the authors' layout.
_XYZ = ("x", "y", "z")
STATE_FIELDS: tuple[tuple[str, int, int, tuple[str, ...]], ...] = (
    ("joint_pos", 0, 5, ("arm_1", "arm_2", "arm_3", "arm_4", "gripper")),
    ("pwm", 5, 13, tuple(f"thruster_{i}" for i in range(1, 9))),
    ("joint_v", 13, 18, ("arm_1", "arm_2", "arm_3", "arm_4", "gripper")),
    ("dvl_v", 18, 21, _XYZ),
    ("imu_av", 21, 24, _XYZ),
    ("imu_la", 24, 27, _XYZ),
    ("pressure", 27, 28, ("value",)),
    ("dvl_h", 28, 29, ("altitude",)),
)
ACTION_FIELDS: tuple[tuple[str, int, int, tuple[str, ...]], ...] = (
    ("joint_pos", 0, 5, ("arm_1", "arm_2", "arm_3", "arm_4", "gripper")),
    ("pwm", 5, 13, tuple(f"thruster_{i}" for i in range(1, 9))),
)
TARGET_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")

STATE_DIM = 29
ACTION_DIM = 13
TARGET_DIM = 6

# Camera slots: one dataset holds both robot kinds. Stereo robots store left in `ego`, right in `wrist`.
CAMERA_SLOTS = ("ego", "wrist")
SLOT_SOURCES = {"arm": {"ego": "ego", "wrist": "wrist"}, "stereo": {"ego": "left", "wrist": "right"}}

IMAGE_KEYS = tuple(f"observation.images.{slot}" for slot in CAMERA_SLOTS)
STATE_KEY = "observation.state"
ACTION_KEY = "action"
EXECUTED_KEY = "action_executed"
TARGET_KEY = "observation.target_pose"


def _names(fields: tuple[tuple[str, int, int, tuple[str, ...]], ...]) -> list[str]:
    names = [f"{field}.{element}" for field, _, _, elements in fields for element in elements]
    assert len(names) == fields[-1][2], "field table is inconsistent"
    return names


STATE_NAMES = _names(STATE_FIELDS)
ACTION_NAMES = _names(ACTION_FIELDS)


def dataset_features(image_size: int) -> dict[str, dict]:
    """LeRobot feature dict for ``LeRobotDataset.create`` (square images of ``image_size``)."""
    video = {"dtype": "video", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}
    features: dict[str, dict] = {key: dict(video) for key in IMAGE_KEYS}
    features[STATE_KEY] = {"dtype": "float32", "shape": (STATE_DIM,), "names": list(STATE_NAMES)}
    features[ACTION_KEY] = {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)}
    features[EXECUTED_KEY] = {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)}
    features[TARGET_KEY] = {"dtype": "float32", "shape": (TARGET_DIM,), "names": list(TARGET_NAMES)}
    return features


def modality_json(image_size: int) -> dict:
    """GR00T-style ``meta/modality.json``: named state/action slices, video keys, annotation.

    GR00T's loader reads ``state``/``action``/``video``/``annotation``; the ``usim`` block carries what
    GR00T has no slot for (camera-slot meaning per robot kind, the CAP target column).
    """
    return {
        "state": {name: {"start": s, "end": e} for name, s, e, _ in STATE_FIELDS},
        "action": {name: {"start": s, "end": e} for name, s, e, _ in ACTION_FIELDS},
        "video": {slot: {"original_key": f"observation.images.{slot}"} for slot in CAMERA_SLOTS},
        "annotation": {"human.task_description": {"original_key": "task_index"}},
        "usim": {
            "camera_slots": SLOT_SOURCES,
            "image_size": image_size,
            "target_pose": {"original_key": TARGET_KEY, "names": list(TARGET_NAMES), "frame": "robot body"},
            "action_executed": {"original_key": EXECUTED_KEY},
            "fps": FPS,
        },
    }
