"""usim.inspect draws a contact sheet and an mp4 of a recorded episode."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
from PIL import Image

from usim import inspect as usim_inspect
from usim.collect import collect, parse_overrides


def test_inspect_writes_contact_sheet_and_video(tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["preset=usim_mini", "source=fake", "image_size=32", "progress=false", f"out={out}"]
    collect(parse_overrides([*args, "tasks=[FakeGotoCharge]", "episodes=2", "max_duration_s=1.5"]))
    png = tmp_path / "sheet" / "ep1.png"
    assert usim_inspect.main([str(out), "episode=1", f"out={png}", "columns=4"]) == 0
    sheet = np.asarray(Image.open(png))
    assert sheet.shape[0] > 300 and sheet.shape[1] > 300 and sheet.std() > 10
    reader = imageio.get_reader(png.with_suffix(".mp4"))
    frames = [f for f in reader]
    assert len(frames) == 15 and frames[0].shape[1] >= 64  # two 32-px slots side by side

    assert usim_inspect.main([str(out), "episode=9", f"out={png}"]) == 2
    assert "episode must be in [0, 2)" in capsys.readouterr().err
    assert usim_inspect.main([str(tmp_path), f"out={png}"]) == 2
    assert "not a LeRobot dataset" in capsys.readouterr().err
