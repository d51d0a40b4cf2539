"""``python -m services.mavlink_bridge``."""

import sys

from services.mavlink_bridge.node import main

sys.exit(main())
