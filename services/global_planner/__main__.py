"""``python -m services.global_planner``."""

import sys

from common.node import run_service
from services.global_planner.spec import SPEC

sys.exit(run_service(SPEC))
