"""``python -m services.mavlink_bridge``."""

import sys

from common.node import run_service
from services.mavlink_bridge.spec import SPEC

sys.exit(run_service(SPEC))
