"""``python -m usim.collect preset=<usim_full|usim_mini|usim_smoke> out=<dir> workers=<n> [key=value]``."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from usim.collect.runner import main  # noqa: E402

raise SystemExit(main())
