"""One worker's output: a sequence of small LeRobot datasets ("segments"), each finalised and committed.

Written only through lerobot's own API (``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` /
``finalize``) in h264 (not lerobot's AV1 default: h264 decodes safely in forked DataLoader workers).

Two lerobot write paths, ``streaming`` picks one. Streaming (default) feeds per-camera encoder threads
directly; on fresh 128² renders it measured ~2 CPU ms/frame cheaper and faster in wall time than PNG
staging (frames written as PNGs by two image-writer threads, encoded at ``save_episode``). lerobot's
streaming encoder drops frames when its queue is full (it was made for live robots), so the queue is
unbounded here and every save checks that nothing was dropped; the merge checks video length too.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from usim.collect.features import (
    ACTION_KEY,
    CAMERA_SLOTS,
    EXECUTED_KEY,
    FPS,
    SLOT_SOURCES,
    STATE_KEY,
    TARGET_KEY,
    dataset_features,
)
from usim.collect.jobs import EpisodeRecord, commit_segment
from usim.collect.source import Frame

ROBOT_TYPE = "bluerov2_heavy"


def to_dataset_frame(frame: Frame, robot: str) -> dict:
    """Source frame -> lerobot frame: cameras into their slots (stereo: left->ego, right->wrist)."""
    out = {}
    for slot in CAMERA_SLOTS:
        out[f"observation.images.{slot}"] = frame[f"observation.images.{SLOT_SOURCES[robot][slot]}"]
    for key in (STATE_KEY, ACTION_KEY, EXECUTED_KEY, TARGET_KEY):
        out[key] = np.asarray(frame[key], dtype=np.float32)
    out["task"] = frame["task"]
    return out


def frame_is_finite(frame: dict) -> bool:
    return all(np.isfinite(frame[k]).all() for k in (STATE_KEY, ACTION_KEY, EXECUTED_KEY, TARGET_KEY))


class SegmentWriter:
    """Writes kept episodes into segment datasets of at most ``segment_episodes`` episodes each."""

    def __init__(
        self,
        segments_dir: Path,
        prefix: str,
        image_size: int,
        segment_episodes: int,
        crf: int = 30,
        codec_preset: str | None = "ultrafast",
        streaming: bool = True,
    ):
        self.segments_dir = segments_dir
        self.prefix = prefix
        self.image_size = image_size
        self.segment_episodes = segment_episodes
        self.crf = crf
        self.codec_preset = codec_preset
        self.streaming = streaming
        self._seq = 0
        self._ds = None
        self._name: str | None = None
        self._records: list[EpisodeRecord] = []
        self._saved = 0
        self._open_new_name()

    def _open_new_name(self) -> None:
        self._name = f"{self.prefix}-{self._seq:05d}"
        self._seq += 1
        self._ds = None
        self._records = []
        self._saved = 0

    @property
    def segment_name(self) -> str:
        assert self._name is not None
        return self._name

    @property
    def segment_path(self) -> Path:
        return self.segments_dir / self.segment_name

    def _dataset(self):
        if self._ds is None:
            from lerobot.configs.video import RGBEncoderConfig
            from lerobot.datasets.lerobot_dataset import LeRobotDataset

            self._ds = LeRobotDataset.create(
                repo_id=f"usim/{self.segment_name}",
                fps=FPS,
                features=dataset_features(self.image_size),
                root=self.segment_path,
                robot_type=ROBOT_TYPE,
                use_videos=True,
                rgb_encoder=RGBEncoderConfig(
                    vcodec="h264", pix_fmt="yuv420p", g=2, crf=self.crf, preset=self.codec_preset
                ),
                streaming_encoding=self.streaming,
                # lerobot's streaming encoder drops frames when its queue is full (it was made for live
                # robots). Offline we would rather wait: 0 = unbounded queue, and save_episode checks.
                encoder_queue_maxsize=0,
                encoder_threads=1,
                image_writer_threads=0 if self.streaming else 2,
                metadata_buffer_size=self.segment_episodes,
            )
        return self._ds

    def add_frame(self, frame: dict) -> None:
        self._dataset().add_frame(frame)

    def discard_episode(self) -> None:
        """Drop the frames buffered for the current episode (dropped episode)."""
        if self._ds is not None and self._ds.has_pending_frames():
            # Let queued PNG writes land first, or a late one could outlive the deletion and leak into the
            # next episode's staging folder (same episode index).
            image_writer = getattr(self._ds.writer, "image_writer", None)
            if image_writer is not None:
                image_writer.wait_until_done()
            self._ds.clear_episode_buffer()

    def save_episode(self, record: EpisodeRecord) -> None:
        ds = self._dataset()
        dropped = getattr(getattr(ds.writer, "_streaming_encoder", None), "_dropped_frames", {}) or {}
        if any(dropped.values()):
            raise RuntimeError(
                f"the video encoder dropped frames {dropped}; refusing a desynchronised episode"
            )
        record.segment = self.segment_name
        record.segment_episode_index = self._saved
        ds.save_episode(parallel_encoding=False)  # a worker is one process per core: no extra pool
        self._saved += 1
        self._records.append(record)
        if self._saved >= self.segment_episodes:
            self.commit()

    def add_dropped(self, record: EpisodeRecord) -> None:
        self._records.append(record)

    def commit(self) -> None:
        """Finalise the current segment and record its episodes as done (manifest written last)."""
        if not self._records:
            return
        if self._ds is not None:
            self._ds.finalize()
            if self._saved == 0:  # only dropped episodes went through it: no dataset to keep
                shutil.rmtree(self.segment_path, ignore_errors=True)
        commit_segment(self.segments_dir, self.segment_name, self._records, has_dataset=self._saved > 0)
        self._open_new_name()

    def abandon(self) -> None:
        """After a write error: throw the whole uncommitted segment away, so nothing half-written stays.

        The dataset is finalised (errors ignored) before the folder goes, so lerobot's ``__del__`` safety net
        cannot write its metadata back into a deleted folder later.
        """
        ds, self._ds = self._ds, None
        if ds is not None:
            try:
                ds.finalize()
            except Exception:  # noqa: BLE001 - best effort while already failing
                pass
        shutil.rmtree(self.segment_path, ignore_errors=True)
        self._open_new_name()
