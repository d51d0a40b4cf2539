"""``python -m services.local_planner``."""

import sys

from services.local_planner.node import main

sys.exit(main())
