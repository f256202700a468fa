"""``python -m sim_eval policy=<dir|expert|random|tcp://...> tasks=all trials=paper out=results/<name>``."""

import sys

from .runner import main  # the package __init__ has set MUJOCO_GL=egl

sys.exit(main())
