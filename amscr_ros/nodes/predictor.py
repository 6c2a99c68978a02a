"""Node ``predictor``: the equilibrium posture the energy model predicts for the current field.

A thin adapter around :class:`amscr_ros.model.branches.BranchPredictor`: every field
message moves the predictor's field (``update(direction, magnitude)``); it follows the
branch the robot is on (history matters: the same field gives different postures before
and after a snap), with a table lookup on the cached principal-branch table while it can
and live continuation around the folds and at other magnitudes.

Topics
------
- subscribes ``field_topic``: ``field/applied`` (amscr_msgs/FieldState, the field the
  coils produce; default) or ``field/request`` (amscr_msgs/FieldRequest), reliable. A
  message with a non-finite or negative magnitude or direction is dropped with a
  (throttled) warning and leaves the state unchanged.
- publishes ``predictor/posture`` (amscr_msgs/Posture): segment angles, tip angle, the
  centreline in m, branch index, stable (always true: the predictor follows stable
  branches), stability margin (smallest Hessian eigenvalue; only computed when
  ``publish_margin`` is true, NaN otherwise), the field it belongs to, and ``snapped``
  when the robot snapped on the way from the previous field. The header is the field
  message's (its stamp, frame ``rig``), so a posture is aligned with its field exactly.
- publishes ``predictor/marker`` (visualization_msgs/Marker): the centreline as a
  LINE_STRIP in frame ``rig``, m, 1 mm wide; green, orange on a posture that snapped.

- publishes ``diagnostics`` every second (:class:`amscr_ros.nodes.common.Diagnostics`,
  status ``predictor: prediction``): postures per second, fields handled, fields
  dropped (invalid), snaps, the updates computed by live continuation (count, total
  time, share of all updates: the rest are table lookups), the median compute time,
  where the branch table came from.

Each snap is logged at INFO (field direction, tip angle before and after). Nothing else
is logged per message; the compute time per message is summarized at shutdown.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md).
robot (read-only, "conventional"): a name in config/robots or a YAML path.
table_magnitude_a_per_m (read-only, default the robot's working field): the magnitude of
the branch table; fields at exactly this magnitude are table lookups, others continuation.
field_topic (read-only, ``field/applied``; ``field/request`` also allowed).
publish_margin (false; may change at run time): compute the stability margin (one
eigen-solve per message).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from amscr_msgs.msg import FieldRequest, FieldState, Posture
from rclpy.node import Node
from visualization_msgs.msg import Marker

from amscr_ros.bags import topics
from amscr_ros.errors import InputError
from amscr_ros.model import branches
from amscr_ros.model.errors import ModelInputError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec, config_check, replace_spec
from amscr_ros.rig.robot_config import load_robot

NODE_NAME = "predictor"
FRAME_ID = "rig"

FIELD_TOPICS: dict[str, type] = {
    topics.FIELD_APPLIED: FieldState,
    topics.FIELD_REQUEST: FieldRequest,
}
"""Topics the predictor may follow, with their message types."""

ROBOT = ParamSpec(
    "robot",
    "conventional",
    "robot: a name in config/robots or a YAML path",
    nonempty=True,
    check=config_check("robots", "robot"),
)
SPECS: tuple[ParamSpec, ...] = (
    ROBOT,
    ParamSpec(
        "table_magnitude_a_per_m",
        None,
        "field magnitude of the branch table (default: the robot's working field)",
        unit="A/m",
        low=0.0,
        low_open=True,
        high=1e6,
        kind="float",
    ),
    ParamSpec(
        "field_topic",
        topics.FIELD_APPLIED,
        f"field to follow: {topics.FIELD_APPLIED} (FieldState) "
        f"or {topics.FIELD_REQUEST} (FieldRequest)",
        choices=tuple(FIELD_TOPICS),
    ),
    ParamSpec(
        "publish_margin",
        False,
        "compute the stability margin of each posture (one eigen-solve)",
        read_only=False,
    ),
)
"""The node's parameters (``table_magnitude_a_per_m`` defaults to the robot's field)."""

MARKER_WIDTH_M = 1e-3
MARKER_RGBA = (0.1, 0.8, 0.2, 1.0)
MARKER_SNAPPED_RGBA = (1.0, 0.5, 0.0, 1.0)
_TIMING_WINDOW = 4096


class PredictorConfigError(InputError):
    """A predictor parameter is invalid; the message names it."""


class PredictorNode(Node):
    """The ``predictor`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``predictor``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        log = self.get_logger()
        self.robot = load_robot(params.initial_value(self, ROBOT, error=PredictorConfigError))
        values = params.declare_parameters(
            self,
            replace_spec(
                SPECS, "table_magnitude_a_per_m", default=self.robot.params.field_a_per_m
            ),
            error=PredictorConfigError,
        )
        magnitude, field_topic = values["table_magnitude_a_per_m"], values["field_topic"]
        self._publish_margin = values["publish_margin"]
        self.add_post_set_parameters_callback(self._on_parameters_set)

        t0 = time.perf_counter()
        cached = branches.cached_table(self.robot, magnitude)
        elapsed = time.perf_counter() - t0
        table = cached.table
        self.table = table
        self.predictor = branches.BranchPredictor(self.robot, table=table)
        folds = (
            "periodic, no folds"
            if table.periodic
            else (
                f"folds at {math.degrees(table.fold_minus_rad):.2f} / "
                f"{math.degrees(table.fold_plus_rad):.2f} deg"
            )
        )
        log.info(
            f"branch table of {self.robot.name} at {magnitude:g} A/m {cached.describe()} "
            f"in {elapsed * 1e3:.1f} ms "
            f"({table.phi_rad.size} points, {folds})"
        )

        self._lock = threading.Lock()  # the predictor is stateful: one update at a time
        self._closed = False
        self._count = 0
        self._snaps = 0
        self._rejected = 0
        self._compute_ns = np.zeros(_TIMING_WINDOW, dtype=np.int64)
        self._continuation_count = 0  # updates computed by live continuation (not the table)
        self._continuation_ns = 0
        self._marker: Marker | None = None
        self._diag = common.Diagnostics(self, name="prediction", hardware_id=self.robot.name)
        self._postures = self._diag.rate("postures", 0.0, expected=False)  # as fields come
        self._diag.value("fields", lambda: self._count)
        self._diag.value("snaps", lambda: self._snaps)
        self._diag.value("continuation updates", lambda: self._continuation_count)
        self._diag.value("continuation time (s)", lambda: self._continuation_ns * 1e-9)
        self._diag.value("continuation share", self._continuation_share)
        self._diag.value("compute median (us)", self._median_compute_us)
        self._diag.value("table", lambda: cached.describe())

        self._pub_posture = self.create_publisher(
            Posture, topics.PREDICTED_POSTURE, common.publisher_qos(topics.PREDICTED_POSTURE)
        )
        self._pub_marker = self.create_publisher(
            Marker, topics.PREDICTOR_MARKER, common.publisher_qos(topics.PREDICTOR_MARKER)
        )
        self.create_subscription(
            FIELD_TOPICS[field_topic], field_topic, self._on_field, common.INPUT_QOS
        )
        log.info(f"predicting {self.robot.describe()} from {field_topic}")

    # -- callbacks --------------------------------------------------------------------
    def _on_field(self, msg: Any) -> None:
        magnitude, direction = float(msg.magnitude_a_per_m), float(msg.direction_rad)
        with self._lock:
            if self._closed:
                return
            t0 = time.perf_counter_ns()
            try:
                pred = self.predictor.update(direction, magnitude)
            except ModelInputError as err:
                self._rejected += 1
                self._diag.dropped("fields")
                self.get_logger().warning(f"field ignored: {err}", throttle_duration_sec=1.0)
                return
            margin = self.predictor.margin() if self._publish_margin else math.nan
            took = time.perf_counter_ns() - t0
            self._compute_ns[self._count % _TIMING_WINDOW] = took
            self._count += 1
            if pred.source == "continuation":
                self._continuation_count += 1
                self._continuation_ns += took
            snapped = False
            for snap in pred.snaps:
                if snap.kind == "snap":
                    snapped = True
                    self._snaps += 1
                    self.get_logger().info(
                        f"snap at phi = {math.degrees(snap.phi_rad):.2f} deg: tip "
                        f"{math.degrees(snap.tip_before_rad):.2f} -> "
                        f"{math.degrees(snap.tip_after_rad):.2f} deg "
                        f"(branch {pred.branch})"
                    )
        stamp = msg.header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0:
            stamp = self.get_clock().now().to_msg()
        shape = self.robot.shape(pred.theta)
        posture = convert.posture(
            pred.theta,
            shape,
            stamp=stamp,
            branch=pred.branch,
            stable=pred.stable,
            margin=margin,
            magnitude_a_per_m=magnitude,
            direction_rad=direction,
            snapped=snapped,
            frame_id=FRAME_ID,
        )
        if common.publish(self, self._pub_posture, posture):
            self._postures.tick()
        # one Marker reused (publish serializes it at once; the subscription's callback
        # group is mutually exclusive, so this never runs twice at a time)
        self._marker = convert.line_strip_marker(
            shape,
            stamp=stamp,
            frame_id=FRAME_ID,
            ns=NODE_NAME,
            width_m=MARKER_WIDTH_M,
            rgba=MARKER_SNAPPED_RGBA if snapped else MARKER_RGBA,
            out=self._marker,
        )
        common.publish(self, self._pub_marker, self._marker)

    def _on_parameters_set(self, params: Sequence[Any]) -> None:
        for p in params:
            if p.name == "publish_margin":
                self._publish_margin = bool(p.value)

    # -- statistics and shutdown ------------------------------------------------------
    def compute_times_us(self) -> np.ndarray:
        """Compute time (update + margin) of the last <= 4096 field messages, us."""
        with self._lock:
            k = min(self._count, _TIMING_WINDOW)
            return self._compute_ns[:k].astype(np.float64) * 1e-3

    def _continuation_share(self) -> float:
        """Fraction of the field updates computed by live continuation (0 before the first)."""
        return self._continuation_count / self._count if self._count else 0.0

    def _median_compute_us(self) -> float:
        times = self.compute_times_us()
        return float(np.median(times)) if times.size else math.nan

    def close(self) -> None:
        """Stop handling fields and log a summary. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        times = self.compute_times_us()
        timing = (
            f", compute median {np.median(times):.0f} us, max {np.max(times):.0f} us"
            if times.size
            else ""
        )
        self.get_logger().info(
            f"predictor shut down: {self._count} fields, {self._snaps} snaps, "
            f"{self._rejected} rejected{timing}; live continuation "
            f"{self._continuation_count} updates, {self._continuation_ns * 1e-9:.3f} s"
        )


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros predictor``."""
    return common.run_node(PredictorNode, args)


__all__ = ["FIELD_TOPICS", "PredictorConfigError", "PredictorNode", "SPECS", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
