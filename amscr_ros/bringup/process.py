"""Node processes: their command line, start, readiness, supervision, stop and logs.

A :class:`NodeSpec` says what to run (a node of the package, or a few lines of Python
for a test or benchmark stand-in) and with which ROS arguments (params file, ``-p``
overrides, remaps, namespace, node name, log level, sim time); :func:`node_command`
turns it into the command line, the same one ``ros2 run amscr_ros <node> --ros-args ...``
would run. A :class:`NodeProcess` runs one spec: its output goes line by line to a log
file and to memory (for messages and tests), :meth:`NodeProcess.wait_for` waits on a
condition and gives up at once when the process dies, and :meth:`NodeProcess.stop` ends
it the way ``ros2 launch`` does: SIGINT, a grace period, SIGTERM, SIGKILL, always to the
whole process group (so a wrapper such as ``ros2 run`` passes nothing on by mistake).
A :class:`NodeGroup` holds the processes of one graph, notices a node that died, and
stops them all.

ROS-free: nothing here imports rclpy.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Literal, TypeVar

import yaml

from amscr_ros.bringup.errors import BringupError, BringupInputError
from amscr_ros.bringup.wait import POLL_S, wait_until
from amscr_ros.nodes.entry import NODES  # the one list (no rclpy: entry imports none)

T = TypeVar("T")

LOG_LEVELS = ("debug", "info", "warn", "error", "fatal")
STOP_GRACE_S = 10.0
"""How long :meth:`NodeProcess.stop` waits after SIGINT before SIGTERM, s."""
TERM_GRACE_S = 3.0
"""And after SIGTERM before SIGKILL, s."""
OUTPUT_LINES = 20_000
"""Lines of output a :class:`NodeProcess` keeps in memory (the log file has them all)."""

Launcher = Literal["module", "script", "ros2"]
LAUNCHERS = ("module", "script", "ros2")


def param_text(value: Any) -> str:
    """A parameter value as the text of ``-p name:=value`` (parsed as YAML by rcl).

    Booleans ``true``/``false``; floats always with a decimal point or exponent (so a
    double parameter never arrives as an integer); lists as ``[a, b]``; a string that
    YAML would read as something else (``123``, ``true``, ``''``) is quoted.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        if math.isfinite(value) and not any(c in text for c in ".en"):
            text += ".0"
        return {"inf": ".inf", "-inf": "-.inf", "nan": ".nan"}.get(text, text)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(param_text(v) for v in value) + "]"
    if isinstance(value, Path):
        value = str(value)
    if isinstance(value, str):
        try:
            plain = yaml.safe_load(value) == value and "\n" not in value
        except yaml.YAMLError:
            plain = False
        if plain and value.strip() == value:
            return value
        return "'" + value.replace("'", "''") + "'"
    raise BringupInputError(f"cannot pass a {type(value).__name__} as a ROS parameter: {value!r}")


@dataclass(frozen=True)
class NodeSpec:
    """What to run as one node process, and with which ROS arguments.

    Attributes
    ----------
    node : str
        The node: one of :data:`NODES` (``main()`` of ``amscr_ros.nodes.<node>``), or a
        label for ``code``.
    params_file : Path or None
        ``--params-file``; None: none.
    overrides : mapping
        ``-p name:=value`` each (after the params file, so they win), in order.
    remaps : mapping
        ``-r from:=to`` each (topic and service remaps).
    namespace : str
        ``-r __ns:=<namespace>`` when not empty (absolute, ``/rig1``).
    name : str
        ``-r __node:=<name>`` when not empty (default: the node's own name).
    log_level : str or None
        ``--log-level`` (debug, info, warn, error, fatal).
    use_sim_time : bool or None
        ``-p use_sim_time:=...`` when not None.
    launcher : {"module", "script", "ros2"}
        ``module``: ``python -m amscr_ros.nodes <node>`` with this interpreter (the
        entry point of amscr_ros/nodes/entry.py, as the console scripts); ``script``:
        the console script ``<node>`` next to it (what ``ros2 run`` starts); ``ros2``:
        ``ros2 run amscr_ros <node>`` (the ROS CLI next to this interpreter or on PATH).
    code : str or None
        Python source to run instead of a node (a stand-in of a test or benchmark); it
        gets the ROS arguments in ``sys.argv``.
    argv : sequence of str or None
        A whole command line instead of a node (``ros2 launch ...``); no ROS arguments
        are added.
    label : str
        Name in messages and of the log file (default: ``name`` or ``node``).
    """

    node: str
    params_file: Path | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    remaps: Mapping[str, str] = field(default_factory=dict)
    namespace: str = ""
    name: str = ""
    log_level: str | None = None
    use_sim_time: bool | None = None
    launcher: Launcher = "module"
    code: str | None = None
    argv: tuple[str, ...] | None = None
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))
        object.__setattr__(self, "remaps", MappingProxyType(dict(self.remaps)))
        if self.argv is not None:
            object.__setattr__(self, "argv", tuple(str(a) for a in self.argv))
        if self.code is None and self.argv is None and self.node not in NODES:
            raise BringupInputError(f"unknown node {self.node!r}; the nodes: {', '.join(NODES)}")
        if self.launcher not in LAUNCHERS:
            raise BringupInputError(
                f"launcher must be one of {', '.join(LAUNCHERS)}, got {self.launcher!r}"
            )
        if self.namespace and not re.fullmatch(r"(/[A-Za-z][A-Za-z0-9_]*)+", self.namespace):
            raise BringupInputError(
                f"namespace {self.namespace!r} is not an absolute ROS namespace (e.g. /rig1)"
            )
        if self.name and not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", self.name):
            raise BringupInputError(f"node name {self.name!r} is not a ROS node name")
        if self.log_level is not None and self.log_level not in LOG_LEVELS:
            raise BringupInputError(
                f"log level {self.log_level!r} is not one of {', '.join(LOG_LEVELS)}"
            )

    @property
    def display(self) -> str:
        """The process's name in messages and log files."""
        return self.label or self.name or self.node

    def ros_arguments(self) -> list[str]:
        """The arguments after ``--ros-args``."""
        args: list[str] = []
        if self.params_file is not None:
            args += ["--params-file", str(self.params_file)]
        for key, value in self.overrides.items():
            args += ["-p", f"{key}:={param_text(value)}"]
        if self.use_sim_time is not None:
            args += ["-p", f"use_sim_time:={param_text(bool(self.use_sim_time))}"]
        for source, target in self.remaps.items():
            args += ["-r", f"{source}:={target}"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        if self.name:
            args += ["-r", f"__node:={self.name}"]
        if self.log_level is not None:
            args += ["--log-level", self.log_level]
        return args


def _tool(name: str, python: str) -> str:
    """The executable ``name`` next to ``python`` (the venv's), else on PATH."""
    beside = Path(python).parent / name
    found = str(beside) if beside.is_file() else shutil.which(name)
    if found is None:
        raise BringupError(f"{name} not found next to {python} or on PATH (run make setup)")
    return found


def node_command(spec: NodeSpec, *, python: str | None = None) -> list[str]:
    """The command line of ``spec`` (see :class:`NodeSpec`)."""
    python = python or sys.executable
    if spec.argv is not None:
        return list(spec.argv)
    if spec.code is not None:
        head = [python, "-c", spec.code]
    elif spec.launcher == "script":
        head = [_tool(spec.node, python)]
    elif spec.launcher == "ros2":
        head = [_tool("ros2", python), "run", "amscr_ros", spec.node]
    else:  # the node's entry point: signals handled before rclpy is imported
        head = [python, "-m", "amscr_ros.nodes", spec.node]
    return [*head, "--ros-args", *spec.ros_arguments()]


_SPAWN_LOCK = threading.Lock()


@contextlib.contextmanager
def _stop_signals_blocked(hold: bool) -> Iterator[None]:
    """SIGINT and SIGTERM blocked in this thread (a child started now inherits the mask)."""
    if not hold:
        yield
        return
    stop = {signal.SIGINT, signal.SIGTERM}
    with _SPAWN_LOCK:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` (Linux /proc), s; NaN if unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan


class NodeProcess:
    """One node process (see the module docstring).

    Parameters
    ----------
    spec : NodeSpec
    env : mapping
        Its environment (:func:`amscr_ros.bringup.domain.ros_environment`).
    log_path : Path, optional
        File that receives every line of its output (stdout and stderr together).
    cwd : Path, optional
        Working directory.
    """

    def __init__(
        self,
        spec: NodeSpec,
        *,
        env: Mapping[str, str],
        log_path: Path | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.spec = spec
        self.name = spec.display
        self.cmd = node_command(spec)
        self.env = dict(env)
        self.log_path = log_path
        self.cwd = cwd
        self.proc: subprocess.Popen[str] | None = None
        self.lines: deque[str] = deque(maxlen=OUTPUT_LINES)
        self._lines_lock = threading.Lock()
        self._reader: threading.Thread | None = None
        self._log: IO[str] | None = None
        self.stopped = False  # stop() was called: an exit is expected
        self.t_start = math.nan

    # -- life -------------------------------------------------------------------------
    def start(self) -> NodeProcess:
        """Start the process (its own session, so signals reach it only from here)."""
        if self.proc is not None:
            raise BringupError(f"{self.name} was started already")
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = open(self.log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop
            self._log.write("$ " + " ".join(self.cmd) + "\n")
            self._log.flush()
        self.t_start = time.monotonic()
        # a node of the package starts with SIGINT/SIGTERM blocked and unblocks them once
        # its handler exists (nodes/entry.py): a stop sent while it starts is held, not lost
        hold = self.spec.code is None and self.spec.argv is None
        with _stop_signals_blocked(hold):
            self.proc = subprocess.Popen(
                self.cmd,
                env=self.env,
                cwd=self.cwd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                errors="replace",
                bufsize=1,
                start_new_session=True,
            )
        self._reader = threading.Thread(
            target=self._read, name=f"output of {self.name}", daemon=True
        )
        self._reader.start()
        return self

    def _read(self) -> None:
        stream = self.proc.stdout if self.proc is not None else None
        if stream is None:
            return
        for line in stream:
            with self._lines_lock:
                self.lines.append(line)
            if self._log is not None:
                with contextlib.suppress(ValueError, OSError):
                    self._log.write(line)
                    self._log.flush()

    @property
    def pid(self) -> int:
        if self.proc is None:
            raise BringupError(f"{self.name} was not started")
        return self.proc.pid

    def alive(self) -> bool:
        """Started and not exited."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        """Exit status (negative: killed by that signal), or None while it runs."""
        return None if self.proc is None else self.proc.poll()

    def cpu(self) -> float:
        """CPU seconds used so far (NaN when it is not running)."""
        return cpu_seconds(self.pid) if self.alive() else math.nan

    # -- output -----------------------------------------------------------------------
    def output(self) -> str:
        """Everything it printed so far (the last :data:`OUTPUT_LINES` lines)."""
        with self._lines_lock:
            return "".join(self.lines)

    def tail(self, n: int = 3) -> str:
        """Its last ``n`` non-empty output lines, joined with `` | ``.

        Once the process has exited, the reader thread is given a moment to take the
        last lines from the pipe first (they are the ones that say why it ended).
        """
        if self.proc is not None and self.proc.poll() is not None and self._reader is not None:
            self._reader.join(timeout=2.0)
        with self._lines_lock:
            lines = [line.strip() for line in self.lines if line.strip()]
        return " | ".join(lines[-n:])

    def status(self) -> str:
        """``running``, ``exited with status N`` or ``killed by SIGNAME``."""
        rc = self.returncode
        if rc is None:
            return "running" if self.proc is not None else "not started"
        if rc < 0:
            with contextlib.suppress(ValueError):
                return f"killed by {signal.Signals(-rc).name}"
        return f"exited with status {rc}"

    def failure(self, what: str) -> BringupError:
        """A :class:`BringupError` "<node>: <what> (<status>; <last lines>; see <log>)"."""
        where = f"; see {self.log_path}" if self.log_path is not None else ""
        return BringupError(
            f"{self.name}: {what} ({self.status()}; {self.tail() or 'no output'}{where})"
        )

    # -- waiting ----------------------------------------------------------------------
    def died(self) -> str | None:
        """Why waiting on this process is pointless (it exited), or None."""
        if self.proc is not None and self.proc.poll() is not None:
            return f"{self.name} {self.status()}: {self.tail() or 'no output'}"
        return None

    def wait_for(
        self,
        condition: Callable[[], T],
        *,
        timeout_s: float,
        what: str,
        poll_s: float = POLL_S,
    ) -> T:
        """:func:`~amscr_ros.bringup.wait.wait_until`, giving up at once if the process exits."""
        return wait_until(
            condition, timeout_s=timeout_s, what=what, poll_s=poll_s, abort=self.died
        )

    def wait_for_output(self, pattern: str, *, timeout_s: float) -> re.Match[str]:
        """Wait until a line of its output matches the regular expression ``pattern``."""
        regex = re.compile(pattern)

        def seen() -> re.Match[str] | None:
            with self._lines_lock:
                lines = list(self.lines)
            for line in lines:
                match = regex.search(line)
                if match:
                    return match
            return None

        match = self.wait_for(seen, timeout_s=timeout_s, what=f"{pattern!r} from {self.name}")
        assert match is not None  # wait_for returns a truthy value
        return match

    def wait_exit(self, *, timeout_s: float) -> int:
        """Wait for the process to end by itself; its exit status.

        Raises :class:`~amscr_ros.bringup.errors.WaitTimeout` when it still runs.
        """
        proc = self.proc
        if proc is None:
            raise BringupError(f"{self.name} was not started")
        rc = wait_until(
            lambda: proc.poll() is not None,
            timeout_s=timeout_s,
            what=f"{self.name} to exit",
            poll_s=0.02,
        )
        del rc
        self._join_reader()
        return int(proc.returncode)

    # -- stopping ---------------------------------------------------------------------
    def signal(self, sig: int) -> None:
        """Send ``sig`` to its process group (nothing if it has exited)."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.pid, sig)

    def stop(self, *, grace_s: float = STOP_GRACE_S, term_s: float = TERM_GRACE_S) -> int | None:
        """SIGINT, then SIGTERM after ``grace_s``, then SIGKILL after ``term_s``; the exit status.

        Each signal is sent once (a second SIGINT would cut a node's own shutdown short).
        Safe to call twice and on a process that has exited (then it only collects it).
        """
        stop_all([self], grace_s=grace_s, term_s=term_s)
        return self.returncode

    def _join_reader(self) -> None:
        if self._reader is not None:
            self._reader.join(timeout=5.0)
        if self._log is not None and (self._reader is None or not self._reader.is_alive()):
            with contextlib.suppress(OSError):
                self._log.close()
            self._log = None

    def __enter__(self) -> NodeProcess:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        return f"NodeProcess({self.name}, {self.status()})"


def stop_all(
    processes: Sequence[NodeProcess],
    *,
    grace_s: float = STOP_GRACE_S,
    term_s: float = TERM_GRACE_S,
) -> None:
    """Stop ``processes`` together, each signal once per process.

    SIGINT to all, SIGTERM to those left after ``grace_s``, SIGKILL to those left after
    ``term_s`` more.
    """
    started = [p for p in processes if p.proc is not None]
    for p in processes:
        p.stopped = True
    for p in started:
        p.signal(signal.SIGCONT)  # a stopped (SIGSTOP) process could not handle SIGINT
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, term_s)):
        running = [p for p in started if p.alive()]
        if not running:
            break
        for p in running:
            p.signal(sig)
        deadline = time.monotonic() + wait_s
        while any(p.alive() for p in running) and time.monotonic() < deadline:
            time.sleep(0.01)
    for p in started:
        if p.alive():
            p.signal(signal.SIGKILL)
        if p.proc is not None:
            p.proc.wait()
        p._join_reader()


class NodeGroup:
    """The node processes of one graph: start, notice a death, stop them all.

    Parameters
    ----------
    env : mapping
        Environment of every process (:func:`amscr_ros.bringup.domain.ros_environment`).
    log_dir : Path, optional
        Each process logs to ``<log_dir>/<name>.log``.
    cwd : Path, optional
        Working directory of the processes.
    """

    def __init__(
        self,
        *,
        env: Mapping[str, str],
        log_dir: Path | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.env = dict(env)
        self.log_dir = log_dir
        self.cwd = cwd
        self.processes: dict[str, NodeProcess] = {}

    def start(self, spec: NodeSpec) -> NodeProcess:
        """Start one more node process."""
        name = spec.display
        if name in self.processes:
            raise BringupInputError(f"two processes named {name!r} in one graph")
        log = self.log_dir / f"{name}.log" if self.log_dir is not None else None
        proc = NodeProcess(spec, env=self.env, log_path=log, cwd=self.cwd)
        self.processes[name] = proc
        return proc.start()

    def __getitem__(self, name: str) -> NodeProcess:
        return self.processes[name]

    def dead(self, *, ignore: Iterable[str] = ()) -> list[NodeProcess]:
        """Processes that exited although nobody stopped them (but those in ``ignore``)."""
        skip = set(ignore)
        return [
            p
            for name, p in self.processes.items()
            if name not in skip and not p.stopped and p.proc is not None and not p.alive()
        ]

    def check(self, *, ignore: Iterable[str] = ()) -> None:
        """Raise :class:`BringupError` naming the first process that died unexpectedly."""
        for proc in self.dead(ignore=ignore):
            raise proc.failure("stopped unexpectedly")

    def died(self) -> str | None:
        """For :func:`wait_until`'s ``abort``: which process died, or None."""
        for proc in self.dead():
            return proc.died()
        return None

    def stop(
        self,
        order: Sequence[str] = (),
        *,
        grace_s: float = STOP_GRACE_S,
        term_s: float = TERM_GRACE_S,
    ) -> dict[str, int | None]:
        """Stop every process; their exit statuses.

        Those named in ``order`` first, one after the other, then the rest together
        (:func:`stop_all`).
        """
        codes: dict[str, int | None] = {}
        for name in order:
            if name in self.processes:
                codes[name] = self.processes[name].stop(grace_s=grace_s, term_s=term_s)
        rest = [p for name, p in self.processes.items() if name not in codes]
        stop_all(rest, grace_s=grace_s, term_s=term_s)
        codes.update({p.name: p.returncode for p in rest})
        return codes

    def __enter__(self) -> NodeGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __iter__(self) -> Iterator[NodeProcess]:
        return iter(self.processes.values())


__all__ = [
    "LAUNCHERS",
    "LOG_LEVELS",
    "NODES",
    "NodeGroup",
    "NodeProcess",
    "NodeSpec",
    "cpu_seconds",
    "node_command",
    "param_text",
    "stop_all",
]
