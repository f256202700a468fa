"""``python -m sim_eval policy=<dir|expert|random|tcp://...> tasks=all trials=paper out=results/<name>``."""

import sys

from .runner import main

sys.exit(main())
