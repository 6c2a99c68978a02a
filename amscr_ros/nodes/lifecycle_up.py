"""Bring a managed node up from a launch file: configure, then activate, then exit.

    python -m amscr_ros.nodes.lifecycle_up coil_driver [--namespace /rig2] [--timeout-s 90]

The launch file runs this as a process and starts the sweep when it exits 0: the same
retrying bring-up as ``amscr rig`` (:meth:`amscr_ros.nodes.monitor.GraphMonitor.bring_up`),
where launch_ros' one-shot ``ChangeState`` event waits forever for an answer that DDS can
lose right after discovery, and its ``OnStateTransition`` misses a transition published
before its subscription matched. Discovery stays on loopback; the domain id is
``$ROS_DOMAIN_ID`` (0 when unset), as for the nodes it starts with.

Exit status: 0 the node is active; 1 it could not be brought up (one line on stderr);
2 bad arguments.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from amscr_ros.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_OK, AmscrError

PROG = "lifecycle_up"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("node", help="the managed node, relative to the namespace")
    parser.add_argument("--namespace", default="", help="the rig's namespace (default: root)")
    parser.add_argument(
        "--timeout-s", type=float, default=90.0, help="per transition, s (default 90)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (module docstring)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:
        return EXIT_OK if done.code == 0 else EXIT_INPUT
    if not args.timeout_s > 0.0:
        print(f"{PROG}: error: --timeout-s must be > 0, got {args.timeout_s}", file=sys.stderr)
        return EXIT_INPUT
    namespace = args.namespace.strip()
    if namespace and not namespace.startswith("/"):
        namespace = "/" + namespace
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or "0")
    except ValueError:
        print(f"{PROG}: error: ROS_DOMAIN_ID is not an integer", file=sys.stderr)
        return EXIT_INPUT

    from amscr_ros.nodes.monitor import GraphMonitor

    try:
        with GraphMonitor(domain_id=domain, namespace=namespace) as monitor:
            monitor.bring_up(args.node, timeout_s=args.timeout_s)
    except KeyboardInterrupt:
        return EXIT_FAILURE  # not brought up
    except AmscrError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr, flush=True)
        return EXIT_FAILURE
    print(f"{PROG}: {args.node} configured and active", flush=True)
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
