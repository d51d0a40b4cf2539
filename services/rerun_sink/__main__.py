"""``python -m services.rerun_sink``."""

import sys

from common.node import run_service
from services.rerun_sink.spec import SPEC

sys.exit(run_service(SPEC))
