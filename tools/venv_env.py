"""Environment defaults for every Python started from the amscr_ros venv.

tools/setup_env.sh copies this file into the venv's site-packages as
``_amscr_venv_env.py`` and loads it from ``00_amscr_venv_env.pth`` (the first .pth
file site.py reads), so it runs at interpreter
start-up, before any user code: ``.venv/bin/python``, ``.venv/bin/amscr``, the node
scripts and pytest all get it without sourcing anything.

It only fills in what is missing and never overrides a value the user set:

- ``AMENT_PREFIX_PATH`` gains the venv prefix, where the ROS wheels and the colcon
  build of amscr_msgs put their ``share/ament_index`` (ament_index_python raises when the
  variable is unset; a sourced ROS install sets it and keeps its own entries first);
- ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` so that DDS discovery stays
  on the loopback interface unless someone asks for more;
- in a node process (its console script or ``python -m amscr_ros.nodes...``), SIGINT and
  SIGTERM are blocked until the node installs its handler, so a Ctrl-C during start-up
  is neither lost nor a traceback (:func:`_hold_stop_signals`).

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


_NODES = ("coil_driver", "rig_sim", "camera", "tracker", "predictor", "recorder", "sweep")


def _is_node_program(argv: list[str]) -> bool:
    """A node of amscr_ros: its console script, or ``-m amscr_ros.nodes[.NAME]``."""
    if len(argv) < 2:
        return False
    if argv[1] == "-m":
        module = argv[2] if len(argv) > 2 else ""
        return module == "amscr_ros.nodes" or module in {f"amscr_ros.nodes.{n}" for n in _NODES}
    return os.path.basename(argv[1]) in _NODES


def _hold_stop_signals() -> None:
    """Hold SIGINT and SIGTERM back in a node process until its handler exists.

    A node handles both from its first line of Python (amscr_ros/nodes/entry.py), but the
    interpreter starts before that, and in wheel mode the ros-wheels-bootstrapper's .pth
    re-executes it once: a Ctrl-C in that window was lost in the exec or died as a
    traceback in site.py. Blocked, the signal stays pending (also across the exec) and is
    delivered the moment the node installs its handler, which unblocks them; the node then
    stops cleanly. Any other program is left alone (unblocked here, should it have
    inherited the mask).
    """
    import signal

    stop = {signal.SIGINT, signal.SIGTERM}
    if _is_node_program(list(getattr(sys, "orig_argv", sys.argv))):
        signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    else:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stop)


_apply()
_hold_stop_signals()
