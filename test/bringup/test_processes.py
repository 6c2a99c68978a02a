"""amscr_ros.bringup: the domain rule, command lines, names, and node processes (stand-ins).

The processes here are a few lines of Python (no ROS), so that what a node does on
SIGINT, SIGTERM or by itself is under the test's control.
"""

from __future__ import annotations

import ast
import os
import signal
import textwrap
from pathlib import Path

import pytest

from amscr_ros.bringup import (
    BringupError,
    BringupInputError,
    NodeGroup,
    NodeProcess,
    NodeSpec,
    WaitTimeout,
    domain_id,
    node_command,
    param_text,
    ros_environment,
    validate_name,
    wait_until,
)
from amscr_ros.cli import main

REPO = Path(__file__).resolve().parents[2]


# -- the domain rule ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("purpose", "environ", "pid", "expected"),
    [
        ("rig", {}, 0, 1),
        ("rig", {}, 205, 1 + 205 % 101),
        ("rig", {"ROS_DOMAIN_ID": "42"}, 0, 42),  # shared: the shell's domain
        ("test", {"ROS_DOMAIN_ID": "42"}, 0, 1),  # private: not the shell's ...
        ("test", {"ROS_DOMAIN_ID": "1"}, 0, 2),  # ... even when the pid gives it
        ("bench", {"ROS_DOMAIN_ID": "101"}, 100, 1),
        ("test", {"AMSCR_TEST_ROS_DOMAIN_ID": "33", "ROS_DOMAIN_ID": "33"}, 0, 33),
        ("bench", {"AMSCR_BENCH_ROS_DOMAIN_ID": "7"}, 0, 7),
        ("rig", {"AMSCR_TEST_ROS_DOMAIN_ID": "33"}, 0, 1),  # not the rig's variable
    ],
)
def test_domain_id_rule(purpose: str, environ: dict[str, str], pid: int, expected: int) -> None:
    assert domain_id(purpose, environ=environ, pid=pid) == expected


@pytest.mark.parametrize(
    ("purpose", "environ", "match"),
    [
        ("rig", {"ROS_DOMAIN_ID": "300"}, "ROS_DOMAIN_ID='300' is not a ROS domain id"),
        ("test", {"AMSCR_TEST_ROS_DOMAIN_ID": "x"}, "AMSCR_TEST_ROS_DOMAIN_ID='x'"),
        ("lab", {}, "unknown domain purpose 'lab'"),
    ],
)
def test_domain_id_refuses_bad_values(purpose: str, environ: dict[str, str], match: str) -> None:
    with pytest.raises(BringupInputError, match=match):
        domain_id(purpose, environ=environ)


def test_the_session_runs_in_the_test_domain() -> None:
    chosen = os.environ.get("AMSCR_TEST_ROS_DOMAIN_ID")
    if not chosen:
        pytest.skip("AMSCR_TEST_ROS_DOMAIN_ID is not set")
    assert os.environ["ROS_DOMAIN_ID"] == chosen.strip()


def test_ros_environment_is_loopback_whatever_the_base(tmp_path: Path) -> None:
    env = ros_environment(
        domain=12, log_dir=tmp_path, base={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "X": "1"}
    )
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "12" and env["ROS_LOG_DIR"] == str(tmp_path)
    assert env["X"] == "1" and env["PYTHONUNBUFFERED"] == "1"


# -- command lines -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("value", "text"),
    [
        (True, "true"),
        (False, "false"),
        (200, "200"),
        (200.0, "200.0"),
        (1e-5, "1e-05"),
        (float("inf"), ".inf"),
        ("conventional", "conventional"),
        ("/field/request", "/field/request"),
        ("123", "'123'"),  # a string that YAML would read as a number
        ("true", "'true'"),
        ("", "''"),
        ("a: b", "'a: b'"),
        ("it's", "it's"),
        ("'quoted'", "'''quoted'''"),
        (["/a", "/b"], "[/a, /b]"),
        (Path("bags/x"), "bags/x"),
    ],
)
def test_param_text(value: object, text: str) -> None:
    assert param_text(value) == text


def test_param_text_refuses_other_types() -> None:
    with pytest.raises(BringupInputError, match="cannot pass a dict"):
        param_text({"a": 1})


def test_node_command_has_every_ros_argument(tmp_path: Path) -> None:
    spec = NodeSpec(
        "sweep",
        params_file=tmp_path / "sweep.yaml",
        overrides={"experiment": "short_sweep", "rate_hz": 50.0, "record": False},
        remaps={"field/request": "field/request_test"},
        namespace="/rig1",
        name="sweep2",
        log_level="warn",
        use_sim_time=True,
    )
    cmd = node_command(spec, python="/venv/bin/python")
    assert cmd[:4] == ["/venv/bin/python", "-m", "amscr_ros.nodes", "sweep"]
    assert cmd[4:] == [
        "--ros-args",
        "--params-file",
        str(tmp_path / "sweep.yaml"),
        "-p",
        "experiment:=short_sweep",
        "-p",
        "rate_hz:=50.0",
        "-p",
        "record:=false",
        "-p",
        "use_sim_time:=true",
        "-r",
        "field/request:=field/request_test",
        "-r",
        "__ns:=/rig1",
        "-r",
        "__node:=sweep2",
        "--log-level",
        "warn",
    ]
    assert spec.display == "sweep2"


def test_node_command_of_the_console_script() -> None:
    cmd = node_command(NodeSpec("recorder", launcher="script"))
    assert Path(cmd[0]).name == "recorder" and cmd[1:] == ["--ros-args"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"node": "nope"}, "unknown node 'nope'"),
        ({"node": "sweep", "namespace": "rig1"}, "not an absolute ROS namespace"),
        ({"node": "sweep", "namespace": "/rig 1"}, "not an absolute ROS namespace"),
        ({"node": "sweep", "name": "a/b"}, "not a ROS node name"),
        ({"node": "sweep", "log_level": "loud"}, "log level 'loud'"),
    ],
)
def test_node_spec_refuses_bad_arguments(kwargs: dict[str, str], match: str) -> None:
    with pytest.raises(BringupInputError, match=match):
        NodeSpec(**kwargs)  # type: ignore[arg-type]


# -- names that become paths -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["run", "short_sweep_conventional_20250101_120000", "a.b-c+1"])
def test_plain_names_pass(name: str) -> None:
    assert validate_name(name, what="--name") == name


@pytest.mark.parametrize(
    "name",
    [
        "",
        "..",
        ".",
        "../../escape",
        "a/b",
        "/abs",
        ".hidden",
        "-x",
        "a\\b",
        "a\nb",
        "x" * 200,
        "a b",
    ],
)
def test_names_that_could_leave_their_folder_are_refused(name: str) -> None:
    with pytest.raises(BringupInputError, match="--name"):
        validate_name(name, what="--name")


def test_rig_name_cannot_escape(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["rig", "--name", "../../escape", "--bag-dir", "bags"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amscr: error: --name '../../escape' is not a plain name"), err
    assert "\n" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["work"]  # nothing written


# -- waits ----------------------------------------------------------------------------------
def test_wait_until_treats_an_exception_as_not_yet() -> None:
    calls = []

    def condition() -> int | None:
        calls.append(1)
        if len(calls) < 3:
            raise OSError("not there yet")
        return 42

    assert wait_until(condition, timeout_s=30.0, poll_s=0.001) == 42


def test_wait_until_reports_the_last_exception_on_time_out() -> None:
    def condition() -> bool:
        raise EOFError("a half-written file")

    with pytest.raises(WaitTimeout, match="waiting for the bag.*EOFError: a half-written file"):
        wait_until(condition, timeout_s=0.05, what="the bag", poll_s=0.01)


def test_wait_until_gives_up_when_told() -> None:
    with pytest.raises(BringupError, match="gave up waiting for x: it died"):
        wait_until(lambda: False, timeout_s=60.0, what="x", abort=lambda: "it died")


# -- processes ----------------------------------------------------------------------------------
def standin(code: str, label: str = "standin") -> NodeSpec:
    return NodeSpec(label, code=textwrap.dedent(code), label=label)


POLITE = """\
import signal, sys, time
def bye(signum, frame):
    print("bye on", signal.Signals(signum).name, flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, bye)
print("ready", sys.argv[1:], flush=True)
while True:
    time.sleep(0.01)
"""
DEAF_TO_SIGINT = """\
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
print("ready", flush=True)
while True:
    time.sleep(0.01)
"""
DEAF = """\
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("ready", flush=True)
while True:
    time.sleep(0.01)
"""


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return ros_environment(domain=int(os.environ["ROS_DOMAIN_ID"]), log_dir=tmp_path / "ros")


def test_a_process_starts_logs_and_stops_on_sigint(env: dict[str, str], tmp_path: Path) -> None:
    log = tmp_path / "logs" / "polite.log"
    with NodeProcess(standin(POLITE, "polite"), env=env, log_path=log) as proc:
        match = proc.wait_for_output(r"ready \[(.*)\]", timeout_s=60.0)
        assert "'--ros-args'" in match.group(1)
        assert proc.alive() and proc.status() == "running"
        assert proc.stop() == 0
    assert "bye on SIGINT" in proc.output()
    text = log.read_text()
    assert text.startswith("$ ") and "ready" in text and "bye on SIGINT" in text


def test_stop_escalates_to_sigterm_then_sigkill(env: dict[str, str]) -> None:
    term = NodeProcess(standin(DEAF_TO_SIGINT), env=env).start()
    kill = NodeProcess(standin(DEAF), env=env).start()
    for proc in (term, kill):
        proc.wait_for_output("ready", timeout_s=60.0)
    assert term.stop(grace_s=0.2) == -signal.SIGTERM
    assert kill.stop(grace_s=0.2, term_s=0.2) == -signal.SIGKILL
    assert term.status() == "killed by SIGTERM" and kill.status() == "killed by SIGKILL"
    assert kill.stop() == -signal.SIGKILL  # twice is fine


def test_waiting_on_a_process_that_dies_gives_up_at_once(env: dict[str, str]) -> None:
    proc = NodeProcess(standin("print('cannot start: no camera'); raise SystemExit(3)"), env=env)
    proc.start()
    with pytest.raises(BringupError, match="exited with status 3: cannot start: no camera"):
        proc.wait_for(lambda: False, timeout_s=600.0, what="frames")
    assert proc.wait_exit(timeout_s=30.0) == 3
    assert "exited with status 3" in str(proc.failure("did not start"))


def test_stop_reaches_the_whole_process_group(env: dict[str, str], tmp_path: Path) -> None:
    """A wrapper (as ``ros2 run``) that passes no signal on: its child stops too."""
    pid_file = tmp_path / "child.pid"
    wrapper = f"""\
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", {POLITE!r}])
open({str(pid_file)!r}, "w").write(str(child.pid))
child.wait()
"""
    proc = NodeProcess(standin(wrapper, "wrapper"), env=env).start()
    child_pid = int(proc.wait_for(lambda: pid_file.read_text(), timeout_s=60.0, what="child"))
    proc.wait_for_output("ready", timeout_s=60.0)
    proc.stop(grace_s=10.0)
    assert "bye on SIGINT" in proc.output()
    with pytest.raises(ProcessLookupError):
        os.kill(child_pid, 0)


def test_a_group_notices_a_death_and_stops_the_rest(env: dict[str, str], tmp_path: Path) -> None:
    with NodeGroup(env=env, log_dir=tmp_path / "logs") as group:
        keeps = group.start(standin(POLITE, "keeps"))
        group.start(
            standin("import time; time.sleep(0.2); print('oops'); raise SystemExit(1)", "dies")
        )
        assert group.died() is None or "dies" in (group.died() or "")
        with pytest.raises(BringupError, match="gave up waiting for .*dies exited with status 1"):
            wait_until(lambda: False, timeout_s=600.0, what="the graph", abort=group.died)
        assert [p.name for p in group.dead()] == ["dies"]
        with pytest.raises(
            BringupError, match=r"dies: stopped unexpectedly \(exited with status 1"
        ):
            group.check()
        group.check(ignore=["dies"])
        with pytest.raises(BringupInputError, match="two processes named 'keeps'"):
            group.start(standin(POLITE, "keeps"))
        keeps.wait_for_output("ready", timeout_s=60.0)
    assert not keeps.alive() and keeps.returncode == 0
    assert (tmp_path / "logs" / "dies.log").read_text().rstrip().endswith("oops")


def test_the_node_list_matches_setup_py() -> None:
    from amscr_ros.bringup import NODES

    line = next(x for x in (REPO / "setup.py").read_text().splitlines() if x.startswith("NODES"))
    assert ast.literal_eval(line.split("=", 1)[1].strip()) == NODES
