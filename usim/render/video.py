"""Video utilities shared by collection, inspection and evaluation: an atomic mp4 writer and a frame
composer (cameras side by side + a text band)."""

from __future__ import annotations

import functools
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont


@functools.lru_cache(maxsize=1)
def best_codec() -> str:
    """libx264 when the bundled ffmpeg has it (smaller, plays everywhere), else mpeg4."""
    try:
        import imageio_ffmpeg

        out = subprocess.run(
            [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-encoders"],
            capture_output=True,
            text=True,
            timeout=30,
        ).stdout
    except Exception:
        return "mpeg4"
    return "libx264" if " libx264 " in out else "mpeg4"


def _even(frame: np.ndarray) -> np.ndarray:
    """yuv420p needs even width and height: pad one black row/column where odd."""
    h, w = frame.shape[:2]
    ph, pw = h % 2, w % 2
    if ph or pw:
        frame = np.pad(frame, ((0, ph), (0, pw), (0, 0)))
    return frame


class VideoWriter:
    """mp4 writer that never leaves a half-written file: frames go to a temp file renamed on close.

    If the `with` block raises, the temp file is deleted and `path` is left untouched.
    """

    def __init__(self, path: str | os.PathLike, fps: float = 10, codec: str | None = None) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"VideoWriter writes .mp4 files, got {self.path}")
        self.fps = float(fps)
        self.codec = codec or best_codec()
        self.frames = 0
        self._size: tuple[int, int] | None = None
        self._writer = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".partial.mp4", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)

    def append(self, frame: np.ndarray) -> None:
        """Add one H x W x 3 uint8 frame (all frames must share one size)."""
        if self._tmp is None:
            raise RuntimeError("VideoWriter is closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frames must be H x W x 3 uint8, got {frame.shape} {frame.dtype}")
        frame = _even(frame)
        if self._size is None:
            import imageio.v2 as imageio

            self._size = frame.shape[:2]
            self._writer = imageio.get_writer(
                self._tmp,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec=self.codec,
                pixelformat="yuv420p",
                macro_block_size=1,
                ffmpeg_log_level="error",
            )
        elif frame.shape[:2] != self._size:
            raise ValueError(f"frame size {frame.shape[:2]} differs from the first frame's {self._size}")
        self._writer.append_data(frame)
        self.frames += 1

    def close(self, discard: bool = False) -> None:
        """Finish the file and move it into place (or delete it when discard or no frame was written)."""
        if self._tmp is None:
            return
        try:
            if self._writer is not None:
                self._writer.close()
            if discard or self.frames == 0:
                self._tmp.unlink(missing_ok=True)
            else:
                os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
            self._writer = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(discard=exc_type is not None)


@functools.lru_cache(maxsize=4)
def _font(size: int):
    try:  # Pillow >= 10.1 ships a scalable default font (no download)
        return ImageFont.load_default(size=size)
    except TypeError:
        return ImageFont.load_default()


def compose_frame(
    images: list[np.ndarray],
    text_lines: list[str] | tuple[str, ...] = (),
    font_size: int = 11,
    gap: int = 2,
) -> np.ndarray:
    """Cameras side by side (each scaled to the tallest one's height) above a band of text lines.

    Returns uint8 H x W x 3. The text goes in its own band, so it never hides what the policy sees.
    """
    if not images:
        raise ValueError("compose_frame needs at least one image")
    arrays = []
    for im in images:
        im = np.asarray(im)
        if im.ndim == 2:
            im = np.repeat(im[..., None], 3, axis=2)
        if im.ndim != 3 or im.shape[2] != 3:
            raise ValueError(f"images must be H x W x 3 (or H x W), got {im.shape}")
        if im.dtype != np.uint8:
            im = (np.clip(im, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)
        arrays.append(im)
    h = max(a.shape[0] for a in arrays)
    scaled = []
    for a in arrays:
        if a.shape[0] != h:
            w = round(a.shape[1] * h / a.shape[0])
            a = np.asarray(Image.fromarray(a).resize((w, h), Image.NEAREST))
        scaled.append(a)
    width = sum(a.shape[1] for a in scaled) + gap * (len(scaled) - 1)
    font = _font(font_size)
    line_h = font_size + 3
    band = line_h * len(text_lines) + (4 if text_lines else 0)
    canvas = np.zeros((h + band, width, 3), dtype=np.uint8)
    x = 0
    for a in scaled:
        canvas[:h, x : x + a.shape[1]] = a
        x += a.shape[1] + gap
    if text_lines:
        img = Image.fromarray(canvas)
        draw = ImageDraw.Draw(img)
        for i, line in enumerate(text_lines):
            draw.text((3, h + 2 + i * line_h), str(line), fill=(255, 255, 255), font=font)
        canvas = np.asarray(img).copy()
    return canvas
