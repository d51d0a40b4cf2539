"""``python -m services.keypoint_manager``."""

import sys

from services.keypoint_manager.node import main

sys.exit(main())
