"""``python -m services.global_planner``."""

import sys

from services.global_planner.node import main

sys.exit(main())
