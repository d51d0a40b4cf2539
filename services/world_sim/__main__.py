"""``python -m services.world_sim``."""

import sys

from services.world_sim.node import main

sys.exit(main())
