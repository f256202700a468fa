"""The demo runs end to end (short): an mp4 and a JSON report appear; the controller heads for the goal."""

import json

import numpy as np

from usim.demo import run


def test_demo_writes_video_and_report(tmp_path):
    r = run(seed=3, out=tmp_path, hold_s=0.5, max_s=3.0)
    assert (tmp_path / "usim_demo.mp4").stat().st_size > 1000
    saved = json.loads((tmp_path / "usim_demo.json").read_text())
    assert saved == r and not list(tmp_path.glob("*.tmp"))
    start, goal, final = (np.array(r[k]) for k in ("start", "goal", "final"))
    before, after = np.linalg.norm(goal - start), np.linalg.norm(goal - final)
    print(f"3 s demo: distance to goal {before:.2f} -> {after:.2f} m")
    assert after < before - 0.2
