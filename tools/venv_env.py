"""Environment defaults for every Python started from the amscr_ros venv.

tools/setup_env.sh copies this file into the venv's site-packages as
``_amscr_venv_env.py`` and loads it from ``amscr_venv_env.pth``, so it runs at interpreter
start-up, before any user code: ``.venv/bin/python``, ``.venv/bin/amscr``, the node
scripts and pytest all get it without sourcing anything.

It only fills in what is missing and never overrides a value the user set:

- ``AMENT_PREFIX_PATH`` gains the venv prefix, where the ROS wheels and the colcon
  build of amscr_msgs put their ``share/ament_index`` (ament_index_python raises when the
  variable is unset; a sourced ROS install sets it and keeps its own entries first);
- ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` so that DDS discovery stays
  on the loopback interface unless someone asks for more.

Shared libraries are not handled here: in wheel mode the ``ros-wheels-bootstrapper``
package's own .pth re-executes Python once with ``LD_LIBRARY_PATH`` set to
``<venv>/lib`` (where amscr_msgs' libraries are installed) and the wheels'
``site-packages/ros_*.libs`` folders; the os.environ changes made here are passed on to
that re-executed process. With /opt/ros/jazzy, its setup.bash sets the library path.
"""

import os
import sys


def _apply() -> None:
    entries = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in entries:
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(entries + [sys.prefix])
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


_apply()
