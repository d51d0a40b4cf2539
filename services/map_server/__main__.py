"""``python -m services.map_server``."""

import sys

from services.map_server.node import main

sys.exit(main())
