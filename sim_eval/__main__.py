"""``python -m sim_eval policy=<dir|expert|random|tcp://...> tasks=all trials=paper out=results/<name>``."""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before anything imports mujoco

from .runner import main  # noqa: E402

sys.exit(main())
