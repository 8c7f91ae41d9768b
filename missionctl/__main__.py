"""``python -m missionctl``: the same as the ``missionctl`` console script."""

import sys

from missionctl.cli import main

sys.exit(main())
