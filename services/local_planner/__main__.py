"""``python -m services.local_planner``."""

import sys

from common.node import run_service
from services.local_planner.spec import SPEC

sys.exit(run_service(SPEC))
