"""Rig commands of ``amscr``: the bring-up of the simulated rig and the demo.

``amscr rig``     starts the six nodes on loopback (one process each, as a launch file
                  would), runs the experiment, records the bag under bags/, stops the
                  graph and prints the offline comparison (the work is
                  :mod:`amscr_ros.bringup.rig`'s);
``amscr demo``    the README's main job: ``rig`` for the conventional and the optimal
                  linear-pattern robot, one after the other.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from amscr_ros.cli.bags import replay_bag
from amscr_ros.cli.common import AddCommand, Handler


def rig(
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
    namespace: str = "",
    log_level: str | None = None,
    driver_timeout_s: float = 0.5,
) -> dict[str, Any]:
    """Run one experiment on the simulated rig and compare the bag (see the module docstring)."""
    from amscr_ros.bringup.rig import plan_rig, run_rig

    plan = plan_rig(
        robot=robot,
        scene=scene,
        experiment=experiment,
        bag_dir=bag_dir,
        name=name,
        timeout_s=timeout_s,
        namespace=namespace,
        log_level=log_level,
        driver_timeout_s=driver_timeout_s,
    )
    result = run_rig(plan, say=None if not echo else _say)
    if replay:
        result["replay"] = replay_bag(
            Path(result["bag"]), out=out, robot_name=robot, recompute=False, echo=echo
        )
    return result


def _say(line: str) -> None:
    import sys

    print(line, file=sys.stderr, flush=True)


def cmd_rig(args: argparse.Namespace) -> dict[str, Any]:
    return rig(
        robot=args.robot,
        scene=args.scene,
        experiment=args.experiment,
        bag_dir=Path(args.bag_dir),
        name=args.name,
        echo=not args.json,
        timeout_s=args.timeout_s,
        replay=not args.no_replay,
        out=Path(args.out) if args.out else None,
        namespace=args.namespace,
        log_level=args.log_level,
        driver_timeout_s=args.driver_timeout_s,
    )


def cmd_demo(args: argparse.Namespace) -> dict[str, Any]:
    runs = {}
    for robot in args.robots:
        if not args.json:
            print(f"\n=== {robot} robot ===", flush=True)
        runs[robot] = rig(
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
    from amscr_ros.bringup.process import LOG_LEVELS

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
    p.add_argument("--name", help="bag name, a plain name (default: experiment_robot_timestamp)")
    p.add_argument("--out", help="folder of the comparison plot (default: out/replay/BAGNAME)")
    p.add_argument(
        "--timeout-s", type=float, help="give up after this long (default: plan + 60 s)"
    )
    p.add_argument("--no-replay", action="store_true", help="record only")
    p.add_argument(
        "--namespace",
        default="",
        help="ROS namespace of the whole rig, e.g. /rig1 (default: none)",
    )
    p.add_argument("--log-level", choices=LOG_LEVELS, help="log level of every node")
    p.add_argument(
        "--driver-timeout-s",
        type=float,
        default=0.5,
        help="abort when the coil driver publishes nothing for this long, s (0: do not watch)",
    )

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
