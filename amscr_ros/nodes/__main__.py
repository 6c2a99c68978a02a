"""``python -m amscr_ros.nodes NAME [--ros-args ...]``: run one node (see :mod:`.entry`).

Signals are handled from the start, before the node module and rclpy are imported.
"""

from __future__ import annotations

import sys

from amscr_ros.nodes.entry import main

if __name__ == "__main__":
    sys.exit(main())
