"""How a node process starts and stops: arguments, signals and exit codes.

The console scripts of the nodes (``coil_driver``, ``ros2 run amscr_ros coil_driver``)
and ``python -m amscr_ros.nodes NAME`` start here. This module imports no rclpy and no
node module at import time, so SIGINT and SIGTERM are handled from the program's first
line on, not only once rclpy (a second of imports) is loaded:

- while the node starts in pure Python (imports, argument checks) a signal raises
  ``KeyboardInterrupt`` at once, which ends the process quietly with status 0;
- from ``rclpy.init`` on (:func:`amscr_ros.nodes.common.run_node`) a signal only records
  the request, never raises inside rclpy's C++ (where a ``KeyboardInterrupt`` could be
  lost or become another error): the start stops after the step it is in (init, the
  node's constructor), a spin within :data:`SPIN_POLL_S`, then the node's ``close()`` runs
  with the ROS context still valid (the coil driver ramps to 0 A and publishes the zero
  state, the recorder finishes its bag, nothing logs "Failed to publish log message to
  rosout"), then the node is destroyed and the context shut down;
- rclpy's own signal handlers are not installed (they would shut the context down
  before ``close()`` could publish anything).

Exit codes (every node): :data:`EXIT_OK` 0 (finished, or stopped by SIGINT/SIGTERM),
:data:`EXIT_FAILURE` 1 (a runtime failure), :data:`EXIT_INPUT` 2 (bad input: an
argument, a parameter, a params file or a configuration file; one line on stderr
naming it).

Arguments (:func:`check_arguments`, before ``rclpy.init``): everything but ROS arguments
is refused (``coil_driver --bogus``); malformed ROS arguments and params files give one
line (a YAML syntax error with file, line and column) instead of rcl's messages.
"""

from __future__ import annotations

import importlib
import re
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from amscr_ros.config_paths import load_yaml
from amscr_ros.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_OK, InputError

__all__ = [
    "EXIT_FAILURE",
    "EXIT_INPUT",
    "EXIT_OK",
    "NODES",
    "STOP",
    "ArgumentError",
    "StopSignals",
    "check_arguments",
    "main",
    "params_files",
    "run_by_name",
]

NODES: tuple[str, ...] = (
    "coil_driver",
    "rig_sim",
    "camera",
    "tracker",
    "predictor",
    "recorder",
    "sweep",
)
"""The node executables (console scripts, ``python -m amscr_ros.nodes NAME``)."""

SPIN_POLL_S = 0.1
"""Longest time a spinning node takes to notice a stop request, s (the executor's wait)."""
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class ArgumentError(InputError):
    """A command-line argument of a node is invalid; the message names it."""


class StopSignals:
    """SIGINT and SIGTERM as a request to stop: raised at first, recorded after.

    Until :meth:`finish` (imports and argument checks, pure Python) a signal raises
    ``KeyboardInterrupt`` (nothing to finish yet). After it (``rclpy.init`` on, the
    spin, the process ending) it is only recorded in :attr:`requested`: the start and
    the spin loop poll it, so rclpy's C++, a callback or ``close()`` is never
    interrupted halfway.
    """

    def __init__(self) -> None:
        self.requested: int | None = None
        self.count = 0
        self._raising = True
        self._installed = False

    @property
    def installed(self) -> bool:
        return self._installed

    def install(self) -> StopSignals:
        """Handle SIGINT and SIGTERM from now on (idempotent; main thread only)."""
        if not self._installed:
            for sig in STOP_SIGNALS:
                signal.signal(sig, self._handler)
            self._installed = True
        # a launcher may have blocked them until a handler exists (pending ones arrive now)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.requested = signum
        self.count += 1
        if self._raising:
            raise KeyboardInterrupt

    def finish(self) -> None:
        """From now on only record signals."""
        self._raising = False


STOP = StopSignals()
"""The process's stop request (installed by the entry points and by ``run_node``)."""


# ------------------------------------------------------------------------- arguments
_RCL_WHERE = re.compile(r",? at /\S+:\d+")


def _rcl_message(err: BaseException) -> str:
    """An rcl error as one line, without the C source locations."""
    text = _RCL_WHERE.sub("", " ".join(str(err).split()))
    return text.replace("Failed to parse ROS arguments: ", "")


def params_files(args: Sequence[str]) -> list[Path]:
    """The ``--params-file FILE`` arguments inside ``--ros-args ... [--]`` sections."""
    files: list[Path] = []
    in_ros = False
    it = iter(args)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file":
            path = next(it, None)
            if path is None:
                raise ArgumentError("--params-file needs a file name")
            files.append(Path(path))
    return files


def _check_params_file(path: Path) -> None:
    data = load_yaml(path, what="params", error=ArgumentError)
    if not isinstance(data, dict):
        raise ArgumentError(
            f"{path}: a params file maps node names to {{ros__parameters: {{...}}}}, "
            f"got {type(data).__name__}"
        )
    for node, section in data.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ArgumentError(f"{path}: section {node!r} must have a ros__parameters mapping")


def check_arguments(args: Sequence[str] | None = None) -> list[str]:
    """Check a node's command line before ``rclpy.init``; return it as a list.

    Parameters
    ----------
    args : sequence of str, optional
        The command line as ``sys.argv`` has it (program name first); default
        ``sys.argv``.

    Raises
    ------
    ArgumentError
        One line: a non-ROS argument (``--bogus``), a malformed ROS argument
        (``-p rate_hz``, ``--ros-args --bogus``), or a params file that is missing, not
        YAML (file, line, column) or not shaped like one.
    """
    from rclpy.utilities import remove_ros_args

    argv = [str(a) for a in (sys.argv if args is None else args)]
    for path in params_files(argv):
        _check_params_file(path)
    try:
        rest = remove_ros_args(argv)
    except Exception as err:  # rclpy's RCLInvalidROSArgsError, UnknownROSArgsError
        name = type(err).__name__
        if name == "UnknownROSArgsError":
            raise ArgumentError(
                f"unknown ROS argument {str(err).strip('[]')}; known: -p NAME:=VALUE, "
                "--params-file FILE, -r FROM:=TO, --log-level LEVEL, ..."
            ) from err
        raise ArgumentError(f"invalid ROS arguments: {_rcl_message(err)}") from err
    extra = rest[1:] if rest and rest[0] == argv[0] else rest  # argv[0]: the program
    if extra:
        raise ArgumentError(
            f"unknown argument {extra[0]!r}; a node takes ROS arguments only, after "
            "--ros-args (-p NAME:=VALUE, --params-file FILE, -r FROM:=TO)"
        )
    return argv


# --------------------------------------------------------------------- entry points
def run_by_name(name: str, args: Sequence[str] | None = None) -> int:
    """Run the node ``name`` (one of :data:`NODES`); its exit status.

    Signals are handled before the node module (and rclpy) is imported.
    """
    try:
        STOP.install()  # a signal held back so far (tools/venv_env.py) arrives here
        if name not in NODES:
            print(
                f"amscr_ros.nodes: error: unknown node {name!r}; known: {', '.join(NODES)}",
                file=sys.stderr,
            )
            return EXIT_INPUT
        module: Any = importlib.import_module(f"amscr_ros.nodes.{name}")
    except KeyboardInterrupt:
        STOP.finish()
        return EXIT_OK
    return int(module.main(args))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m amscr_ros.nodes NAME [--ros-args ...]``."""
    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2 or argv[1].startswith("-"):
        print(
            f"usage: python -m amscr_ros.nodes NAME [--ros-args ...]; NAME: {', '.join(NODES)}",
            file=sys.stderr,
        )
        return EXIT_INPUT
    return run_by_name(argv[1], [argv[1], *argv[2:]])


def _console_script(name: str) -> Callable[[], int]:
    def run() -> int:
        return run_by_name(name)

    run.__name__ = run.__qualname__ = name
    run.__doc__ = f"Console script ``{name}`` (``ros2 run amscr_ros {name}``)."
    return run


coil_driver = _console_script("coil_driver")
rig_sim = _console_script("rig_sim")
camera = _console_script("camera")
tracker = _console_script("tracker")
predictor = _console_script("predictor")
recorder = _console_script("recorder")
sweep = _console_script("sweep")
