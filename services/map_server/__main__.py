"""``python -m services.map_server``."""

import sys

from common.node import run_service
from services.map_server.spec import SPEC

sys.exit(run_service(SPEC))
