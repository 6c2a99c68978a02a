"""Rig commands of ``amscr``: the bring-up of the simulated rig and the demo.

``amscr rig``     starts the six nodes on loopback (one process each, as a launch file
                  would), runs the experiment, records the bag under bags/, stops the
                  graph and prints the offline comparison;
``amscr demo``    the README's main job: ``rig`` for the conventional and the optimal
                  linear-pattern robot, one after the other.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from amscr_ros.cli.bags import replay_bag
from amscr_ros.cli.common import AddCommand, Handler
from amscr_ros.errors import AmscrError

NODES = ("coil_driver", "rig_sim", "tracker", "predictor", "recorder", "sweep")

MAX_DOMAIN_ID = 101


class BringupError(AmscrError):
    """The bring-up could not run (a node failed to start, the sweep never finished)."""


def _repo_config() -> Path:
    from amscr_ros.config_paths import config_dir

    return config_dir()


def _domain_id() -> int:
    chosen = os.environ.get("ROS_DOMAIN_ID")
    if chosen:
        return int(chosen)
    return 1 + os.getpid() % MAX_DOMAIN_ID


def _node_command(node: str, params: dict[str, Any], params_file: Path) -> list[str]:
    code = f"import sys; from amscr_ros.nodes.{node} import main; sys.exit(main())"
    cmd = [sys.executable, "-c", code, "--ros-args", "--params-file", str(params_file)]
    for key, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        cmd += ["-p", f"{key}:={value}"]
    return cmd


def run_rig(
    *,
    robot: str,
    scene: str,
    experiment: str,
    bag_dir: Path,
    name: str | None,
    echo: bool,
    timeout_s: float | None = None,
    replay: bool = True,
    out: Path | None = None,
) -> dict[str, Any]:
    """Start the graph, run the experiment, record, stop, and compare (see module docstring)."""
    from amscr_ros.rig.experiment import load_experiment
    from amscr_ros.rig.robot_config import load_robot
    from amscr_ros.rig.scene import load_scene

    load_robot(robot)  # fail early, with the usual one-line errors
    load_scene(scene)
    exp = load_experiment(experiment)
    stamp = time.strftime("%Y%m%d_%H%M%S")
    bag_name = name or f"{exp.name}_{Path(robot).stem}_{stamp}"
    bag_dir.mkdir(parents=True, exist_ok=True)
    bag_path = bag_dir / bag_name
    if bag_path.exists():
        raise BringupError(f"bag {bag_path} exists already; choose another --name")
    logs = Path("log") / "rig" / bag_name
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(_domain_id())
    env.setdefault("ROS_LOG_DIR", str(Path("log") / "ros"))
    cfg = _repo_config() / "nodes"
    common = {"robot": robot, "scene": scene}
    per_node: dict[str, dict[str, Any]] = {
        "coil_driver": {"scene": scene},
        "rig_sim": common,
        "tracker": {},
        "predictor": {"robot": robot},
        "recorder": {"output_dir": str(bag_dir), "bag_name": bag_name, "autostart": False},
        "sweep": {"experiment": experiment, "record": True, "start_delay_s": 3.0},
    }
    procs: dict[str, subprocess.Popen[bytes]] = {}
    files = []
    t_start = time.monotonic()
    budget = timeout_s if timeout_s is not None else exp.duration_s + 60.0
    if echo:
        print(
            f"rig: {robot} robot, scene {scene}, experiment {exp.name} ({exp.duration_s:.0f} s), "
            f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} on loopback; logs in {logs}",
            file=sys.stderr,
            flush=True,
        )
    try:
        for node in NODES:
            log = open(logs / f"{node}.log", "wb")  # noqa: SIM115 (closed in finally)
            files.append(log)
            procs[node] = subprocess.Popen(
                _node_command(node, per_node[node], cfg / f"{node}.yaml"),
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        sweep = procs["sweep"]
        last = -1
        while sweep.poll() is None:
            for node, proc in procs.items():
                if node != "sweep" and proc.poll() is not None:
                    raise BringupError(
                        f"node {node} stopped with status {proc.returncode} "
                        f"during the experiment; see {logs / (node + '.log')}"
                    )
            elapsed = time.monotonic() - t_start
            if elapsed > budget:
                raise BringupError(
                    f"the experiment did not finish within {budget:.0f} s; see {logs}"
                )
            if echo and int(elapsed) // 5 != last:
                last = int(elapsed) // 5
                print(
                    f"  {elapsed:5.0f} s / ~{exp.duration_s + 5:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
            time.sleep(0.2)
        if sweep.returncode != 0:
            raise BringupError(
                f"sweep exited with status {sweep.returncode}; see {logs / 'sweep.log'}"
            )
    finally:
        _stop_all(procs)
        for f in files:
            f.close()
    if not (bag_path / "metadata.yaml").is_file():
        raise BringupError(f"no bag was written at {bag_path}; see {logs / 'recorder.log'}")
    result: dict[str, Any] = {
        "bag": str(bag_path),
        "logs": str(logs),
        "robot": robot,
        "scene": scene,
        "experiment": exp.name,
        "wall_time_s": time.monotonic() - t_start,
    }
    if echo:
        print(f"recorded {bag_path}")
    if replay:
        result["replay"] = replay_bag(
            bag_path, out=out, robot_name=robot, recompute=False, echo=echo
        )
    return result


def _stop_all(procs: dict[str, subprocess.Popen[bytes]]) -> None:
    """SIGINT every node (the recorder finalizes its bag), then wait, then kill."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 15.0
    for proc in procs.values():
        remaining = max(0.1, deadline - time.monotonic())
        try:
            proc.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def cmd_rig(args: argparse.Namespace) -> dict[str, Any]:
    return run_rig(
        robot=args.robot,
        scene=args.scene,
        experiment=args.experiment,
        bag_dir=Path(args.bag_dir),
        name=args.name,
        echo=not args.json,
        timeout_s=args.timeout_s,
        replay=not args.no_replay,
        out=Path(args.out) if args.out else None,
    )


def cmd_demo(args: argparse.Namespace) -> dict[str, Any]:
    runs = {}
    for robot in args.robots:
        if not args.json:
            print(f"\n=== {robot} robot ===", flush=True)
        runs[robot] = run_rig(
            robot=robot,
            scene=args.scene,
            experiment=args.experiment,
            bag_dir=Path(args.bag_dir),
            name=None,
            echo=not args.json,
        )
    return {"runs": runs}


def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``rig`` and ``demo``; return their handlers."""
    p = add(
        "rig",
        "run an experiment on the simulated rig (all nodes, loopback), record it, compare",
        robot=False,
    )
    p.add_argument("--robot", default="conventional", help="config/robots/NAME.yaml or a path")
    p.add_argument("--scene", default="ideal", help="config/scenes/NAME.yaml or a path")
    p.add_argument(
        "--experiment", default="reference_sweep", help="config/experiments/NAME.yaml or a path"
    )
    p.add_argument("--bag-dir", default="bags", help="folder of the recorded bags")
    p.add_argument("--name", help="bag name (default: experiment_robot_timestamp)")
    p.add_argument("--out", help="folder of the comparison plot (default: out/replay/BAGNAME)")
    p.add_argument(
        "--timeout-s", type=float, help="give up after this long (default: plan + 60 s)"
    )
    p.add_argument("--no-replay", action="store_true", help="record only")

    p = add(
        "demo",
        "the main job: the reference sweep on the simulated rig for both robots",
        robot=False,
    )
    p.add_argument("--robots", nargs="+", default=["conventional", "linear_optimal"])
    p.add_argument("--scene", default="ideal")
    p.add_argument("--experiment", default="reference_sweep")
    p.add_argument("--bag-dir", default="bags")
    return {"rig": cmd_rig, "demo": cmd_demo}
