"""``python -m zennav`` is the ``zennav`` command."""

import sys

from zennav.cli import main

sys.exit(main())
