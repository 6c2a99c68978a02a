"""``python -m amscr_ros.cli``: the same as the ``amscr`` console script."""

import sys

from amscr_ros.cli import main

sys.exit(main())
