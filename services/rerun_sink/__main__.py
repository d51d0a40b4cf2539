"""``python -m services.rerun_sink``."""

import sys

from services.rerun_sink.node import main

sys.exit(main())
