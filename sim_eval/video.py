"""mp4 of a trial: both cameras side by side, with the instruction, simulated time and success status.

Frames are streamed to ``usim.render.VideoWriter`` (a 450 s trial is 4500 frames; holding them would take
GBs), which writes a temporary file and renames it on close; ``usim.render.compose_frame`` lays them out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

CAMERA_ORDER = (
    "observation.images.ego",
    "observation.images.wrist",
    "observation.images.left",
    "observation.images.right",
)
MIN_HEIGHT = 240  # small policy images are upscaled (nearest) so the text band stays legible


def _upscale(img: np.ndarray, height: int) -> np.ndarray:
    k = int(np.ceil(height / img.shape[0]))
    return np.repeat(np.repeat(img, k, axis=0), k, axis=1) if k > 1 else img


def compose(obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
    """One video frame: the cameras in a row above three text lines."""
    from usim.render import compose_frame

    cams = [np.asarray(obs[k]) for k in CAMERA_ORDER if k in obs]
    if not cams:
        raise KeyError(f"observation has no camera among {CAMERA_ORDER}")
    cams = [_upscale(c, MIN_HEIGHT) for c in cams]
    status = "SUCCESS" if info.get("success") else ("stage done" if info.get("stage_success") else "running")
    lines = [
        str(obs.get("task", ""))[:110],
        f"{info.get('task_id', '')}   t = {float(info.get('time_s', 0.0)):6.1f} s   {status}",
        f"failure: {info['failure']}" if info.get("failure") else "",  # always 3 lines: fixed frame size
    ]
    return compose_frame(cams, lines, font_size=14)


class TrialVideo:
    """A frame sink for ``run_trial``: ``sink(obs, info)`` per step, then ``close()`` writes the mp4."""

    def __init__(self, path: Path, fps: int = 10):
        from usim.render import VideoWriter

        self.path = Path(path)
        self._writer = VideoWriter(self.path, fps=fps)

    @property
    def frames(self) -> int:
        return self._writer.frames

    def __call__(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        self._writer.append(compose(obs, info))

    def close(self) -> None:
        self._writer.close()

    def abort(self) -> None:
        self._writer.close(discard=True)
