"""VideoWriter (atomic mp4) and compose_frame."""

import imageio.v3 as iio
import numpy as np
import pytest

from usim.render import VideoWriter, compose_frame


def _frames(n, h=48, w=70):
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return [np.roll(base, 3 * i, axis=1) for i in range(n)]


def test_video_writer_produces_readable_mp4_and_no_temp(tmp_path):
    path = tmp_path / "sub" / "episode.mp4"
    with VideoWriter(path, fps=10) as vw:
        for f in _frames(12, h=47, w=71):  # odd sizes are padded to even for yuv420p
            vw.append(f)
    assert path.is_file()
    assert [p.name for p in path.parent.iterdir()] == ["episode.mp4"]
    frames = iio.imread(path, plugin="pyav")
    assert frames.shape == (12, 48, 72, 3)
    meta = iio.immeta(path, plugin="pyav")
    assert meta["codec"] in ("h264", "mpeg4")
    assert meta["fps"] == pytest.approx(10)


def test_video_writer_discards_on_error(tmp_path):
    path = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="boom"):
        with VideoWriter(path) as vw:
            vw.append(_frames(1)[0])
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_video_writer_rejects_bad_frames(tmp_path):
    with VideoWriter(tmp_path / "v.mp4") as vw:
        vw.append(_frames(1)[0])
        with pytest.raises(ValueError, match="differs"):
            vw.append(np.zeros((10, 10, 3), np.uint8))
        with pytest.raises(ValueError, match="uint8"):
            vw.append(np.zeros((48, 70, 3), np.float32))
    with pytest.raises(ValueError, match="mp4"):
        VideoWriter(tmp_path / "v.avi")


def test_compose_frame_side_by_side_with_text():
    a = np.full((64, 64, 3), 200, np.uint8)
    b = np.full((32, 48, 3), 50, np.uint8)  # scaled to the tallest height
    frame = compose_frame([a, b], ["pick up the blue cube", "t = 3.2 s  success: False"])
    assert frame.dtype == np.uint8 and frame.shape[1] == 64 + 2 + 96
    assert frame.shape[0] > 64
    np.testing.assert_array_equal(frame[:64, :64], a)
    assert (frame[:64, 66:] == 50).all()
    band = frame[64:]
    assert band.max() > 200  # white text was drawn
    plain = compose_frame([a], [])
    np.testing.assert_array_equal(plain, a)
    with pytest.raises(ValueError):
        compose_frame([], ["x"])
