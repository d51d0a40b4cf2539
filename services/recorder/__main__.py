"""``python -m services.recorder``."""

import sys

from common.node import run_service
from services.recorder.spec import SPEC

sys.exit(run_service(SPEC))
