"""``python -m services.world_sim``."""

import sys

from common.node import run_service
from services.world_sim.spec import SPEC

sys.exit(run_service(SPEC))
