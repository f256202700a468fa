"""mp4 of a trial: both cameras side by side, with the instruction, simulated time and success status.

Frames are streamed to the encoder (a 450 s trial is 4500 frames; holding them would take GBs), into a
temporary file renamed on close. Uses ``usim.render``'s ``compose_frame`` / ``VideoWriter`` when that module
provides them, else PIL + imageio.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

CAMERA_ORDER = (
    "observation.images.ego",
    "observation.images.wrist",
    "observation.images.left",
    "observation.images.right",
)
MIN_HEIGHT = 240
BANNER = 44


def _upscale(img: np.ndarray, height: int) -> np.ndarray:
    k = max(1, int(np.ceil(height / img.shape[0])))
    return np.repeat(np.repeat(img, k, axis=0), k, axis=1) if k > 1 else img


def compose(obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
    """One video frame: cameras in a row above a text banner; sides padded to multiples of 16 for h264."""
    from PIL import Image, ImageDraw

    cams = [np.asarray(obs[k]) for k in CAMERA_ORDER if k in obs]
    if not cams:
        raise KeyError(f"observation has no camera among {CAMERA_ORDER}")
    h = max(MIN_HEIGHT, max(c.shape[0] for c in cams))
    cams = [_upscale(c, h)[:h] for c in cams]
    row = np.concatenate([np.pad(c, ((0, h - c.shape[0]), (0, 0), (0, 0))) for c in cams], axis=1)
    width = row.shape[1]
    banner = Image.new("RGB", (width, BANNER), (16, 16, 16))
    draw = ImageDraw.Draw(banner)
    status = "SUCCESS" if info.get("success") else ("stage done" if info.get("stage_success") else "")
    draw.text((4, 2), str(obs.get("task", ""))[:120], fill=(255, 255, 255))
    colour = (80, 255, 80) if info.get("success") else (255, 220, 80)
    draw.text((4, 22), f"t = {float(info.get('time_s', 0.0)):6.1f} s   {status}", fill=colour)
    frame = np.concatenate([row, np.asarray(banner)], axis=0)
    ph, pw = (-frame.shape[0]) % 16, (-frame.shape[1]) % 16
    return np.pad(frame, ((0, ph), (0, pw), (0, 0)))


class TrialVideo:
    """A frame sink for ``run_trial``: ``sink(obs, info)`` per step, then ``close()`` writes the mp4."""

    def __init__(self, path: Path, fps: int = 10):
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.tmp{os.getpid()}.mp4")
        self._writer = imageio.get_writer(self._tmp, fps=fps, codec="libx264", quality=6, macro_block_size=1)
        self.frames = 0

    def __call__(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        self._writer.append_data(compose(obs, info))
        self.frames += 1

    def close(self) -> None:
        self._writer.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self._writer.close()
        finally:
            Path(self._tmp).unlink(missing_ok=True)
