"""scripts/label_predictability.py's fit: a label that is a function of the target scores near 1, noise
near 0 (it is the yardstick of docs/study/levers.md's damped-mode tables)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "label_predictability.py"


def _module():
    spec = importlib.util.spec_from_file_location("label_predictability", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_function_of_the_target_is_predictable_and_noise_is_not():
    mod, rng = _module(), np.random.default_rng(0)
    target = rng.uniform(-5, 5, (3000, 6))
    train = rng.random(3000) < 0.8
    f = mod.features(target, train)
    bearing = np.arctan2(target[:, 1], target[:, 0])
    assert mod.test_r2(f, 2.0 * np.sin(bearing) + 0.1 * target[:, 2], train) > 0.95
    assert mod.test_r2(f, rng.normal(size=3000), train) < 0.05
