"""``python -m refswarm``: the same command line as ``refswarm``."""

import sys

from refswarm.missions.cli import main

sys.exit(main())
