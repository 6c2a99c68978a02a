"""The bring-up of the simulated rig: the six nodes, one experiment, one bag (``amscr rig``).

:func:`run_rig` does what a launch file would, with conditions instead of sleeps:

1. checks the robot, scene and experiment (one-line errors) and the names that become
   folders (the bag name, the log folder);
2. starts coil_driver, rig_sim, tracker, predictor and recorder, each its own process
   (:class:`~amscr_ros.bringup.process.NodeGroup`), loopback, in the domain of
   :func:`~amscr_ros.bringup.domain.domain_id` (purpose ``rig``);
3. brings the managed coil driver up: ``coil_driver/change_state`` configure, then
   activate (the driver starts unconfigured at 0 A; only this bring-up and the launch
   file switch the simulated rig's coils on);
4. waits until the graph flows: coil currents, camera info, tracker tips and predicted
   postures arrive at a monitoring node in this process
   (:class:`amscr_ros.nodes.monitor.GraphMonitor`) and the recorder's services answer;
   a node that dies meanwhile ends the wait at once with its last lines;
5. starts the sweep (no start delay: the graph is up) and supervises until it exits: a
   node that dies, or a coil driver silent for ``driver_timeout_s``, aborts the run with
   one line; nodes running below their configured rate are reported as warnings;
6. stops the sweep first (if it still runs, it aborts and stops the recording), then the
   other nodes together (SIGINT: the recorder finishes its bag, the driver ramps to 0 A);
7. checks that the bag was written.

The offline comparison of the bag is the caller's (``amscr rig`` prints it).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from amscr_ros.bags import topics
from amscr_ros.bringup.domain import domain_id, ros_environment
from amscr_ros.bringup.errors import BringupError, BringupInputError
from amscr_ros.bringup.names import validate_name
from amscr_ros.bringup.process import NodeGroup, NodeSpec
from amscr_ros.bringup.wait import wait_until
from amscr_ros.config_paths import config_path

GRAPH_NODES = ("coil_driver", "rig_sim", "tracker", "predictor", "recorder")
"""The nodes started before the sweep, in this order."""
READY_TOPICS = (
    topics.COIL_CURRENTS,
    topics.CAMERA_INFO,
    topics.TRACKER_TIP,
    topics.PREDICTED_POSTURE,
)
"""The graph is up when each of these has delivered a message to the monitor."""
DRIVER = "coil_driver"
"""The managed node the bring-up configures and activates."""
READY_TIMEOUT_S = 90.0
"""How long the nodes may take to start and connect (imports, a branch table to build)."""
SUPERVISE_PERIOD_S = 0.05
RATE_WARNING_EVERY_S = 10.0
DEFAULT_LOG_ROOT = Path("log") / "rig"

Say = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class RigPlan:
    """What :func:`run_rig` runs (checked by :func:`plan_rig`)."""

    robot: str
    scene: str
    experiment: str
    experiment_name: str
    duration_s: float
    bag_dir: Path
    bag_name: str
    log_dir: Path
    namespace: str = ""
    use_sim_time: bool | None = None
    log_level: str | None = None
    driver_timeout_s: float = 0.5
    timeout_s: float = 60.0
    extra_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def bag_path(self) -> Path:
        return self.bag_dir / self.bag_name

    def spec(self, node: str) -> NodeSpec:
        """The process of ``node`` in this plan."""
        per_node: dict[str, dict[str, Any]] = {
            "coil_driver": {"scene": self.scene},
            "rig_sim": {"robot": self.robot, "scene": self.scene},
            "tracker": {},
            "predictor": {"robot": self.robot},
            "recorder": {
                "output_dir": str(self.bag_dir),
                "bag_name": self.bag_name,
                "autostart": False,
            },
            "sweep": {
                "experiment": self.experiment,
                "record": True,
                "start_delay_s": 0.0,
                "driver_timeout_s": self.driver_timeout_s,
                "require_active_driver": True,
            },
        }
        overrides = {**per_node[node], **self.extra_overrides.get(node, {})}
        return NodeSpec(
            node,
            params_file=config_path("nodes", f"{node}.yaml"),
            overrides=overrides,
            namespace=self.namespace,
            use_sim_time=self.use_sim_time,
            log_level=self.log_level,
        )


def plan_rig(
    *,
    robot: str,
    scene: str,
    experiment: str,
    bag_dir: Path,
    name: str | None = None,
    timeout_s: float | None = None,
    namespace: str = "",
    use_sim_time: bool | None = None,
    log_level: str | None = None,
    driver_timeout_s: float = 0.5,
    log_root: Path = DEFAULT_LOG_ROOT,
) -> RigPlan:
    """Check everything :func:`run_rig` needs before a process starts (one-line errors)."""
    from amscr_ros.rig.experiment import load_experiment
    from amscr_ros.rig.robot_config import load_robot
    from amscr_ros.rig.scene import load_scene

    load_robot(robot)
    load_scene(scene)
    exp = load_experiment(experiment)
    if name is not None:
        bag_name = validate_name(name, what="--name")
    else:
        stamp = time.strftime("%Y%m%d_%H%M%S")
        bag_name = validate_name(
            f"{exp.name}_{Path(robot).stem}_{stamp}",
            what=f"the bag name made of experiment {exp.name!r} and robot {Path(robot).stem!r}"
            " (give --name)",
        )
    if (bag_dir / bag_name).exists():
        raise BringupInputError(f"bag {bag_dir / bag_name} exists already; choose another --name")
    if not (driver_timeout_s >= 0.0 and driver_timeout_s < float("inf")):
        raise BringupInputError(
            f"driver timeout must be a finite number >= 0 s, got {driver_timeout_s!r}"
        )
    budget = exp.duration_s + 60.0 if timeout_s is None else float(timeout_s)
    if not budget > 0.0:
        raise BringupInputError(f"--timeout-s must be > 0 s, got {timeout_s!r}")
    plan = RigPlan(
        robot=robot,
        scene=scene,
        experiment=experiment,
        experiment_name=exp.name,
        duration_s=exp.duration_s,
        bag_dir=bag_dir,
        bag_name=bag_name,
        log_dir=log_root / bag_name,
        namespace=namespace,
        use_sim_time=use_sim_time,
        log_level=log_level,
        driver_timeout_s=driver_timeout_s,
        timeout_s=budget,
    )
    for node in (*GRAPH_NODES, "sweep"):
        plan.spec(node)  # namespace, log level: checked now
    return plan


def run_rig(plan: RigPlan, *, say: Say | None = _stderr) -> dict[str, Any]:
    """Bring the graph up, run the sweep, stop, check the bag (module docstring).

    Returns the bag path, the log folder, the domain, the wall time and the rate warnings.

    Raises
    ------
    BringupError
        A node did not start or died, the driver went silent, the sweep failed or did not
        finish within the plan's time-out, or no bag was written. The message names the
        node and points at its log.
    """
    from amscr_ros.nodes.monitor import GraphMonitor

    tell: Say = say or (lambda line: None)
    plan.bag_dir.mkdir(parents=True, exist_ok=True)
    plan.log_dir.mkdir(parents=True, exist_ok=True)
    domain = domain_id("rig")
    env = ros_environment(domain=domain)
    env.setdefault("ROS_LOG_DIR", str(Path("log") / "ros"))
    t_start = time.monotonic()
    tell(
        f"rig: {plan.robot} robot, scene {plan.scene}, experiment {plan.experiment_name} "
        f"({plan.duration_s:.0f} s), ROS_DOMAIN_ID={domain} on loopback; logs in {plan.log_dir}"
    )
    warnings: list[str] = []
    group = NodeGroup(env=env, log_dir=plan.log_dir)
    monitor = GraphMonitor(domain_id=domain, namespace=plan.namespace, watch=READY_TOPICS)
    try:
        for node in GRAPH_NODES:
            group.start(plan.spec(node))
        _activate_driver(monitor, group, tell)
        _wait_ready(monitor, group, tell)
        # from here on only the driver's currents (liveness) and the diagnostics are watched
        monitor.unwatch(*(t for t in READY_TOPICS if t != topics.COIL_CURRENTS))
        tell(f"rig: graph up after {time.monotonic() - t_start:.1f} s; starting the sweep")
        sweep = group.start(plan.spec("sweep"))
        _supervise(plan, monitor, group, tell, warnings, t_start)
        rc = sweep.wait_exit(timeout_s=30.0)
        if rc != 0:
            raise sweep.failure(f"the sweep failed (exit status {rc})")
    finally:
        group.stop(order=["sweep"])
        monitor.close()
    if not (plan.bag_path / "metadata.yaml").is_file():
        raise BringupError(
            f"no bag was written at {plan.bag_path}; see {plan.log_dir / 'recorder.log'}"
        )
    tell(f"recorded {plan.bag_path}")
    return {
        "bag": str(plan.bag_path),
        "logs": str(plan.log_dir),
        "robot": plan.robot,
        "scene": plan.scene,
        "experiment": plan.experiment_name,
        "domain_id": domain,
        "wall_time_s": time.monotonic() - t_start,
        "warnings": warnings,
    }


def _activate_driver(monitor: Any, group: NodeGroup, tell: Say) -> None:
    """Configure, then activate the managed coil driver (:meth:`GraphMonitor.bring_up`)."""
    from amscr_ros.nodes.monitor import LifecycleError

    try:
        monitor.bring_up(DRIVER, timeout_s=READY_TIMEOUT_S, abort=group.died)
    except LifecycleError as err:
        died = group.died()
        if died:  # a node's process ended meanwhile: that is the news
            raise BringupError(died) from None
        raise group[DRIVER].failure(str(err)) from None
    tell(f"rig: {DRIVER} configured and active")


def _wait_ready(monitor: Any, group: NodeGroup, tell: Say) -> None:
    def flowing() -> bool:
        return all(monitor.count(t) > 0 for t in READY_TOPICS) and monitor.service_ready(
            "recorder/start"
        )

    def missing() -> str:
        quiet = [t for t in READY_TOPICS if monitor.count(t) == 0]
        if not monitor.service_ready("recorder/start"):
            quiet.append("recorder/start (service)")
        return ", ".join(quiet) or "nothing"

    try:
        wait_until(
            flowing,
            timeout_s=READY_TIMEOUT_S,
            what="the graph (coil currents, camera, tracker, predictor, recorder)",
            poll_s=0.05,
            abort=group.died,
        )
    except BringupError as err:
        raise BringupError(f"{err}; still missing: {missing()}") from None


def _supervise(
    plan: RigPlan,
    monitor: Any,
    group: NodeGroup,
    tell: Say,
    warnings: list[str],
    t_start: float,
) -> None:
    sweep = group["sweep"]
    last_progress = -1
    said: dict[tuple[str, str], float] = {}
    budget = plan.timeout_s + (time.monotonic() - t_start)
    last_loop = time.monotonic()
    while sweep.alive():
        group.check(ignore=["sweep"])
        silent = monitor.silent_s(topics.COIL_CURRENTS)
        # a loop that comes late saw this process starved (not the driver silent): the
        # currents that arrived meanwhile may not be handled yet, so judge next time
        timely = time.monotonic() - last_loop < 0.5 * plan.driver_timeout_s
        last_loop = time.monotonic()
        if (
            timely
            and plan.driver_timeout_s > 0.0
            and silent is not None
            and silent > plan.driver_timeout_s
        ):
            # the bring-up's own view; the sweep aborts on its own view of the same topic
            raise BringupError(
                f"coil driver silent: no {plan.namespace}/{topics.COIL_CURRENTS} "
                f"for {silent:.2f} s "
                f"(limit {plan.driver_timeout_s:g} s); see {plan.log_dir / 'coil_driver.log'}"
            )
        now = time.monotonic()
        for warning in monitor.take_rate_warnings():
            key = (warning.node, warning.what)
            if now - said.get(key, -1e9) >= RATE_WARNING_EVERY_S:
                said[key] = now
                line = warning.describe()
                warnings.append(line)
                tell(f"rig: warning: {line}")
        elapsed = now - t_start
        if elapsed > budget:
            raise BringupError(
                f"the experiment did not finish within {plan.timeout_s:.0f} s; see {plan.log_dir}"
            )
        if int(elapsed) // 5 != last_progress:
            last_progress = int(elapsed) // 5
            tell(f"  {elapsed:5.0f} s")
        time.sleep(SUPERVISE_PERIOD_S)


__all__ = ["GRAPH_NODES", "READY_TOPICS", "RigPlan", "plan_rig", "run_rig"]
