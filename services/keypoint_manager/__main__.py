"""``python -m services.keypoint_manager``."""

import sys

from common.node import run_service
from services.keypoint_manager.spec import SPEC

sys.exit(run_service(SPEC))
