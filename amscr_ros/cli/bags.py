"""Bag commands of ``amscr`` (no ROS needed).

``amscr replay BAG``   compare a recorded run with the model: the table, the errors, a plot;
``amscr salvage BAG``  copy what is intact of a damaged or unfinished bag into a valid one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.cli.common import AddCommand, CliError, Handler


def replay_bag(
    bag: Path,
    *,
    out: Path | None,
    robot_name: str | None,
    recompute: bool,
    echo: bool,
    allow_partial: bool = True,
    namespace: str | None = None,
) -> dict[str, Any]:
    """Replay a bag against predictions; print the table; write it and the hysteresis PNG.

    ``recompute``: the predictions of ``robot_name`` (a name under config/robots or a
    robot file; default the conventional robot) from the recorded field, instead of the
    recorded ones.
    """
    from amscr_ros.bags import replay
    from amscr_ros.rig.robot_config import load_robot

    run = replay.load_run(bag, allow_partial=allow_partial, namespace=namespace)
    if run.partial and echo:
        print(
            f"amscr: warning: {run.warning or 'the bag is damaged'}; replaying what could be read",
            file=sys.stderr,
        )
    if recompute:
        robot = load_robot(robot_name or "conventional")
        comp = replay.compare_with_robot(run, robot)
    else:
        comp = replay.compare(run)
    for report in comp.stale.values():
        if echo and report.samples:
            print(f"amscr: warning: stale {report.describe()}", file=sys.stderr)
    table = replay.format_table(comp)
    folder = out or Path("out") / "replay" / Path(bag).name
    folder.mkdir(parents=True, exist_ok=True)
    png = replay.plot_hysteresis(
        run,
        comp,
        folder / "replay_hysteresis.png",
        title=f"{Path(bag).name}" + (f" vs {comp.robot or robot_name}" if robot_name else ""),
    )
    table_file = folder / "replay_table.txt"
    table_file.write_text(table + "\n", encoding="utf-8")
    if echo:
        print(table)
        print(f"  wrote {png} and {table_file}")

    def snap_dict(s: Any) -> dict[str, float]:
        return {
            "phi_before_deg": float(np.degrees(s.phi_before_rad)),
            "phi_after_deg": float(np.degrees(s.phi_after_rad)),
            "tip_before_deg": float(np.degrees(s.tip_before_rad)),
            "tip_after_deg": float(np.degrees(s.tip_after_rad)),
        }

    return {
        "bag": str(bag),
        "partial": bool(run.partial),
        "warning": run.warning,
        "lost_messages": run.lost_messages,
        "samples": comp.n_samples,
        "prediction_source": comp.prediction_source,
        "robot": comp.robot,
        "postures": list(comp.postures),
        "posture_phi_deg": np.asarray(comp.posture_phi_deg).tolist(),
        "table_deg": {k: np.asarray(v).tolist() for k, v in comp.table_deg.items()},
        "table_stale": {k: list(v) for k, v in comp.table_stale.items()},
        "errors_deg": {k: np.asarray(v).tolist() for k, v in comp.errors_deg.items()},
        "sweep": {
            k: {"rms_deg": v.rms_deg, "max_deg": v.max_deg, "n": v.n}
            for k, v in comp.sweep.items()
        },
        "sweep_all": {
            k: {"rms_deg": v.rms_deg, "max_deg": v.max_deg, "n": v.n}
            for k, v in comp.sweep_all.items()
        },
        "transition_samples": comp.transition_samples,
        "stale": {row: report.as_dict() for row, report in comp.stale.items()},
        "snaps": [snap_dict(s) for s in comp.snaps],
        "jumps_not_snaps": [snap_dict(s) for s in comp.jumps],
        "notes": list(comp.notes),
        "plot": str(png),
        "table_file": str(table_file),
        "table": table,
    }


def cmd_replay(args: argparse.Namespace) -> dict[str, Any]:
    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f"bag {bag} not found")
    return replay_bag(
        bag,
        out=Path(args.out) if args.out else None,
        robot_name=args.robot,
        recompute=args.recompute or args.robot is not None,
        echo=not args.json,
        namespace=args.namespace,
    )


def cmd_salvage(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.bags import salvage_bag

    bag = Path(args.bag)
    if not bag.exists():
        raise CliError(f"bag {bag} not found")
    name = bag.stem if bag.is_file() else bag.name
    target = Path(args.out) if args.out else bag.parent / f"{name}_salvaged"
    if target.exists():
        raise CliError(f"--out {target} exists already; give a new folder (never overwritten)")
    compression = None if args.compression == "none" else args.compression
    result = salvage_bag(bag, target, compression=compression)
    if not args.json:
        print(result.describe())
        for topic, n in result.per_topic.items():
            print(f"  {topic:<24} {n:>8}")
    return result.as_dict()


def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``replay`` and ``salvage``; return their handlers."""
    p = add("replay", "compare a recorded bag with the model (no ROS needed)", robot=False)
    p.add_argument("bag", help="bag folder (rosbag2 layout) or .mcap file")
    p.add_argument("--out", help="folder of the plot (default: out/replay/BAGNAME)")
    p.add_argument(
        "--robot",
        metavar="NAME|FILE",
        help="compare with this robot's model (config/robots/NAME.yaml or a robot file, e.g. "
        "one written by amscr fit): predictions recomputed from the recorded field",
    )
    p.add_argument(
        "--recompute",
        action="store_true",
        help="recompute predictions from the recorded field (default robot: conventional)",
    )
    p.add_argument("--namespace", help="the rig to read when the bag holds several (e.g. /rig1)")

    p = add(
        "salvage",
        "copy what is intact of a damaged or unfinished bag into a new, valid bag",
        robot=False,
    )
    p.add_argument("bag", help="bag folder (rosbag2 layout) or .mcap file")
    p.add_argument("--out", help="the new bag folder (default: BAG_salvaged beside it)")
    p.add_argument(
        "--compression",
        choices=("none", "zstd"),
        default="none",
        help="chunk compression of the new bag (default none)",
    )
    return {"replay": cmd_replay, "salvage": cmd_salvage}
