"""``python -m beaconswarm.launcher``: the ``swarm`` command line."""

import sys

from beaconswarm.launcher.cli import main

sys.exit(main())
