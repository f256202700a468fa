"""scripts/expert_noise_tolerance.py: the noise-free expert under added wrench noise; real USIM."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import expert_noise_tolerance as tol  # noqa: E402


def test_no_noise_is_the_expert_and_overwhelming_noise_fails(capsys):
    """Scale 0 succeeds as sim_eval's expert does on FollowBoat; a yaw moment of 30 N·m std (100× the
    policy's error) spins the vehicle and loses the boat. Only the chosen axes get noise."""
    args = ["FollowBoat", "--trials", "1", "--axes", "N", "--std", "0,0,0,0,0,30"]
    assert tol.main([*args, "--scales", "0,1"]) == 0
    quiet, loud = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert quiet["success"] == 1 and quiet["durations_s"] == [pytest.approx(30.0, abs=0.2)]
    assert loud["success"] == 0
    assert loud["std"] == [0, 0, 0, 0, 0, 30.0]


def test_std_and_axes_parsing():
    assert np.allclose(tol.parse_std(None, "all"), np.sqrt(np.pi / 2) * np.array(tol.POLICY_ERROR))
    assert np.allclose(tol.parse_std("1,2,3,4,5,6", "X,N"), [1, 0, 0, 0, 0, 6])
    for std, axes in (("1,2", "all"), ("1,2,3,4,5,-6", "all"), (None, "Q")):
        with pytest.raises(ValueError):
            tol.parse_std(std, axes)
