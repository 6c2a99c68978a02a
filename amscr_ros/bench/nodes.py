"""Node benchmarks over real DDS on loopback (``amscr bench --only nodes``).

Each node under test runs as its own process, started the way a user starts it
(``main()`` of the node module with ``--ros-args --params-file config/nodes/<node>.yaml``
and a few ``-p`` overrides), and a measuring node in this process publishes its inputs
and receives its outputs. Latencies are the receipt time in this process (taken first
thing in the subscription callback) minus the send time (just before ``publish``), both
``time.monotonic_ns`` of this process; messages are matched by their header stamp (the
nodes copy the stamp of their input) or, for the coil driver, by the request encoded in
the published currents. Nothing compares clocks across processes.

Measured (:func:`bench_nodes`):

0. the floor: a node that only copies the header of its input to an empty output
   (:data:`ECHO_NODE`, ``rclpy.spin`` like the package's nodes), FieldState -> Posture one
   at a time and 640 x 480 frames -> TipMeasurement: what rclpy and DDS cost by
   themselves, to read the other latencies against.
1. predictor latency: one FieldState on ``/field/applied`` at a time, the next only
   after the posture of the previous came back (pure latency), along the reference
   sweep 0 -> 360 -> -360 -> 0 deg at 30 kA/m; median / p95 over N = 300 (quick 100).
2. predictor throughput: fields at 1 kHz for 3 s (quick 1 s) along the same sweep;
   postures received within the window + 0.5 s.
3. coil driver: requests at 1 kHz for 3 s (quick 1 s) with ``rate_hz:=1000``; the latency
   of a request is the time to the first ``/coils/currents`` whose ``requested_a`` is this
   request's or a later one's (the driver publishes on its timer, so the timer phase is
   part of it); the currents rate says whether the timer keeps up.
4. tracker: :func:`amscr_ros.bench.tracker.bench_tracker` (``measure_tip`` alone) and the
   node end to end: rendered 640 x 480 mono8 frames at 30 fps (sensor-data QoS), frame
   -> ``/tracker/tip``.
5. recorder: frames at 30 fps plus ``/coils/currents`` and ``/field/applied`` at 200 Hz
   for 10 s (quick 3 s) into a bag under ``<cache>/bench_bags`` (zstd, and uncompressed
   when not quick); the bag's counts against what was published; the bag is deleted.

The node processes are started and stopped by :mod:`amscr_ros.bringup`. DDS stays on
the loopback interface (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a private domain
(:func:`amscr_ros.bringup.domain_id` ``("bench")``: ``$AMSCR_BENCH_ROS_DOMAIN_ID``, else
``1 + pid % 101`` moved off the shell's), so a running rig neither disturbs the numbers
nor sees the benchmark's traffic. Every wait is bounded (an exception in a wait
condition counts as "not yet"); a part that fails gives a row saying so (met "no") and
the others still run.

Timing depends on the machine and its load; the rows carry the load average, and
no test asserts a time.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from amscr_ros.bringup import (
    NodeProcess,
    NodeSpec,
    WaitTimeout,
    domain_id,
    ros_environment,
    wait_until,
)

__all__ = [
    "ECHO_NODE",
    "assign_latencies",
    "bag_root",
    "bench_nodes",
    "decode_direction_index",
    "latency_summary",
    "paced",
    "row",
]

FIELD_A_PER_M = 30_000.0
START_TIMEOUT_S = (
    20.0  # node start + discovery (Fast DDS sometimes needs one 3 s announcement period)
)
STOP_TIMEOUT_S = 10.0
SETTLE_S = 0.5  # what may still arrive after a window counts for it
REFERENCE_SWEEP_DEG = (0.0, 360.0, -360.0, 0.0)
RECORDED_TOPICS = ("camera/image_raw", "field/applied", "coils/currents")  # bags.topics names

Row = dict[str, str]


# --------------------------------------------------------------------------- pure helpers
def row(what: str, value: str, target: str = "-", met: str | bool | None = None) -> Row:
    """One result row; ``met`` True/False -> "yes"/"no", None -> "n/a"."""
    if isinstance(met, bool):
        met = "yes" if met else "no"
    return {"what": what, "value": value, "target": target, "met": met or "n/a"}


def latency_summary(samples_ns: Sequence[float]) -> dict[str, float]:
    """``n``, ``median_ms``, ``p95_ms``, ``max_ms`` of latencies in ns (NaN when empty)."""
    a = (
        np.asarray([s for s in samples_ns if s is not None and math.isfinite(s)], dtype=np.float64)
        * 1e-6
    )
    if a.size == 0:
        return {"n": 0, "median_ms": math.nan, "p95_ms": math.nan, "max_ms": math.nan}
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "max_ms": float(a.max()),
    }


def decode_direction_index(
    requested_a: Any, matrix: Any, step_rad: float, modulus: int, min_field_a_per_m: float = 1e3
) -> int | None:
    """Index k of a request at direction ``k * step_rad`` from the currents the driver targets.

    The driver's ``requested_a`` is ``K^-1 H`` (limited as a whole vector, direction kept),
    so ``K @ requested_a`` is the field, with direction ``atan2(-Hx, Hy)`` (model.md).
    None below ``min_field_a_per_m`` (no request yet, 0 A).
    """
    h = np.asarray(matrix, dtype=np.float64) @ np.asarray(requested_a, dtype=np.float64)
    if math.hypot(h[0], h[1]) < min_field_a_per_m:
        return None
    phi = math.atan2(-h[0], h[1]) % (2.0 * math.pi)
    return int(round(phi / step_rad)) % int(modulus)


def assign_latencies(
    send_ns: Sequence[int], receipts: Sequence[tuple[int, int]]
) -> list[int | None]:
    """Latency of each command: first receipt reflecting it or a later command.

    ``send_ns[i]``: send time of command i (sent in order); ``receipts``: (receipt time,
    index of the newest command the output reflects), in receipt order. Returns one
    latency (ns) per command, None for those no receipt reflects.
    """
    out: list[int | None] = [None] * len(send_ns)
    p = 0
    for t, j in receipts:
        while p < len(send_ns) and p <= j:
            out[p] = int(t - send_ns[p])
            p += 1
    return out


def paced(
    rate_hz: float, count: int, action: Callable[[int], None], stop: threading.Event | None = None
) -> list[int]:
    """Call ``action(k)`` for k < count on a fixed schedule; return each call's monotonic ns.

    The deadlines are absolute (no drift); late calls run at once.
    """
    period_ns = int(round(1e9 / rate_hz))
    t0 = time.monotonic_ns()
    times: list[int] = []
    for k in range(count):
        if stop is not None and stop.is_set():
            break
        wait = t0 + k * period_ns - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
        times.append(time.monotonic_ns())
        action(k)
    return times


def _rate(times_ns: Sequence[int]) -> float:
    if len(times_ns) < 2:
        return math.nan
    return (len(times_ns) - 1) / ((times_ns[-1] - times_ns[0]) * 1e-9)


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f} %"


def _ms(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.2f} ms"


# --------------------------------------------------------------------------- processes
@contextlib.contextmanager
def _node_process(
    name: str,
    env: dict[str, str],
    overrides: dict[str, Any] | None = None,
    script: str | None = None,
) -> Iterator[NodeProcess]:
    """A node of the package with its params file (or a stand-in ``script``), stopped after.

    Started and stopped by :mod:`amscr_ros.bringup` (SIGINT, grace, SIGTERM, SIGKILL).
    """
    from amscr_ros.config_paths import config_path

    if script is None:
        spec = NodeSpec(
            name, params_file=config_path("nodes", f"{name}.yaml"), overrides=overrides or {}
        )
    else:
        spec = NodeSpec(name, code=script, overrides=overrides or {})
    proc = NodeProcess(spec, env=env).start()
    try:
        yield proc
    finally:
        proc.stop(grace_s=STOP_TIMEOUT_S)


# --------------------------------------------------------------------------- measuring side
class _Bench:
    """This process's side: one rclpy context in the benchmark's domain, one node per part."""

    def __init__(self, domain_id: int, env: dict[str, str]) -> None:
        self.domain_id = domain_id
        self.env = env
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)

    def close(self) -> None:
        self.context.try_shutdown()

    @contextlib.contextmanager
    def node(self, name: str) -> Iterator[Node]:
        """A measuring node spun by its own executor in a background thread."""
        node = Node(name, context=self.context)
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        try:
            yield node
        finally:
            stop.set()
            thread.join(timeout=5.0)
            executor.shutdown(timeout_sec=2.0)
            node.destroy_node()


def _wait(condition: Callable[[], Any], timeout: float, poll: float = 0.005) -> bool:
    """Poll ``condition`` until truthy (True) or ``timeout`` s (False).

    An exception in the condition counts as "not yet" (a topic not discovered yet, a
    file not written yet), as :func:`amscr_ros.bringup.wait_until` has it.
    """
    try:
        wait_until(condition, timeout_s=timeout, what="condition", poll_s=poll)
    except WaitTimeout:
        return False
    return True


def _wait_connected(
    proc: NodeProcess,
    pubs: Sequence[Any] = (),
    subs: Sequence[Any] = (),
    extra: Callable[[], bool] | None = None,
) -> None:
    def ready() -> bool:
        return (
            all(p.get_subscription_count() >= 1 for p in pubs)
            and all(s.get_publisher_count() >= 1 for s in subs)
            and (extra is None or extra())
        )

    try:
        proc.wait_for(ready, timeout_s=START_TIMEOUT_S, what="connected", poll_s=0.01)
    except WaitTimeout as err:
        raise proc.failure(f"not connected after {START_TIMEOUT_S:g} s") from err


class _Stamps:
    """Unique header stamps (wall-clock ns, strictly increasing) and their send times."""

    def __init__(self) -> None:
        self._last = 0

    def next(self) -> tuple[Any, int]:
        from amscr_ros.nodes.convert import stamp_from_ns

        t = max(time.time_ns(), self._last + 1)
        self._last = t
        return stamp_from_ns(t), t


def _key(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class _Receipts:
    """Receipt times (monotonic ns) by stamp key, taken first thing in the callback."""

    def __init__(self) -> None:
        self.times: dict[int, int] = {}
        self.extra: dict[int, Any] = {}
        self.waiting: int | None = None
        self.event = threading.Event()
        self._lock = threading.Lock()

    def callback(self, keep: Callable[[Any], Any] | None = None) -> Callable[[Any], None]:
        def on_message(msg: Any) -> None:
            t = time.monotonic_ns()
            key = _key(msg.header.stamp)
            with self._lock:
                self.times.setdefault(key, t)
                if keep is not None:
                    self.extra[key] = keep(msg)
                if key == self.waiting:
                    self.event.set()

        return on_message

    def expect(self, key: int) -> None:
        with self._lock:
            self.waiting = key
            self.event.clear()

    def snapshot(self) -> dict[int, int]:
        with self._lock:
            return dict(self.times)


def _field_state(phi: float, stamp: Any) -> Any:
    from amscr_ros.nodes.convert import field_state
    from amscr_ros.rig.coils import in_plane_field

    return field_state(in_plane_field(FIELD_A_PER_M, phi), FIELD_A_PER_M, phi, stamp)


def _sweep(n: int) -> np.ndarray:
    """N field directions (rad) along the reference sweep 0 -> 360 -> -360 -> 0 deg."""
    from amscr_ros.model import sweep_path

    span = sum(
        abs(b - a) for a, b in zip(REFERENCE_SWEEP_DEG[:-1], REFERENCE_SWEEP_DEG[1:], strict=True)
    )
    phis = sweep_path(list(REFERENCE_SWEEP_DEG), span / n)[1:]
    return phis[:n] if phis.size >= n else np.resize(phis, n)


_FRAMES: dict[int, list[Any]] = {}


def _frames(count: int) -> list[Any]:
    """``count`` mono8 frames of arc-shaped robots, tips along -120 .. 120 deg and back."""
    if count not in _FRAMES:
        from amscr_ros.rig.camera import arc_shape, render_robot

        tips = np.radians(120.0 * np.sin(np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)))
        _FRAMES[count] = [render_robot(arc_shape(float(t))) for t in tips]
    return _FRAMES[count]


def _image_messages(count: int = 30) -> list[Any]:
    from amscr_ros.nodes.convert import image_mono8, stamp_from_ns

    return [image_mono8(img, stamp_from_ns(0)) for img in _frames(count)]


def _one_at_a_time(
    pub: Any, rec: _Receipts, stamps: _Stamps, phis: Iterable[float], timeout_s: float = 1.0
) -> tuple[dict[str, float], int]:
    """FieldStates one at a time, each after the reply to the previous.

    Returns (latency summary, timeouts).
    """
    sent: list[tuple[int, int]] = []
    timeouts = 0
    for phi in phis:
        stamp, key = stamps.next()
        msg = _field_state(float(phi), stamp)
        rec.expect(key)
        t = time.monotonic_ns()
        pub.publish(msg)
        timeouts += not rec.event.wait(timeout_s)
        sent.append((key, t))
    got = rec.snapshot()
    return latency_summary([got[k] - t for k, t in sent if k in got]), timeouts


def _frames_at(
    fps: float, n: int, pub: Any, rec: _Receipts, stamps: _Stamps, images: Sequence[Any]
) -> tuple[dict[str, float], list[int]]:
    """``n`` frames at ``fps``; (latency summary frame -> reply, keys of the frames sent)."""
    sent: list[tuple[int, int]] = []

    def send(k: int) -> None:
        msg = images[k % len(images)]
        stamp, key = stamps.next()
        msg.header.stamp = stamp
        sent.append((key, time.monotonic_ns()))
        pub.publish(msg)

    paced(fps, n, send)
    time.sleep(SETTLE_S)
    got = rec.snapshot()
    return latency_summary([got[k] - t for k, t in sent if k in got]), [k for k, _ in sent]


# --------------------------------------------------------------------------- 0: the floor
ECHO_NODE = """
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Image
from amscr_msgs.msg import FieldState, Posture, TipMeasurement
from amscr_ros.bags import topics
from amscr_ros.nodes.common import qos_for

rclpy.init(args=sys.argv)
node = Node("bench_echo")
posture = node.create_publisher(
    Posture, topics.PREDICTED_POSTURE, qos_for(topics.PREDICTED_POSTURE)
)
tip = node.create_publisher(TipMeasurement, topics.TRACKER_TIP, qos_for(topics.TRACKER_TIP))

def on_field(msg):
    out = Posture()
    out.header = msg.header
    posture.publish(out)

def on_image(msg):
    out = TipMeasurement()
    out.header = msg.header
    tip.publish(out)

node.create_subscription(FieldState, topics.FIELD_APPLIED, on_field, qos_for(topics.FIELD_APPLIED))
node.create_subscription(Image, topics.CAMERA_IMAGE, on_image, qos_for(topics.CAMERA_IMAGE))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""
"""A node that does nothing but copy the header of its input to an empty output: what
rclpy (``rclpy.spin``, SingleThreadedExecutor) and DDS on loopback cost by themselves."""


def _bench_floor(b: _Bench, quick: bool) -> list[Row]:
    from amscr_msgs.msg import FieldState, Posture, TipMeasurement

    from amscr_ros.bags import topics
    from amscr_ros.nodes.common import SENSOR_QOS, qos_for

    n, n_frames = (50, 30) if quick else (100, 30)
    with _node_process("echo", b.env, script=ECHO_NODE) as proc, b.node("bench_floor") as node:
        images = _image_messages()
        pub = node.create_publisher(
            FieldState, topics.FIELD_APPLIED, qos_for(topics.FIELD_APPLIED)
        )
        pub_img = node.create_publisher(type(images[0]), topics.CAMERA_IMAGE, SENSOR_QOS)
        rec, rec_img = _Receipts(), _Receipts()
        sub = node.create_subscription(
            Posture, topics.PREDICTED_POSTURE, rec.callback(), qos_for(topics.PREDICTED_POSTURE)
        )
        sub_img = node.create_subscription(
            TipMeasurement, topics.TRACKER_TIP, rec_img.callback(), qos_for(topics.TRACKER_TIP)
        )
        _wait_connected(proc, [pub, pub_img], [sub, sub_img])
        stamps = _Stamps()
        _one_at_a_time(pub, rec, stamps, [0.0] * 10)
        lat, _ = _one_at_a_time(pub, rec, stamps, np.linspace(0.0, 1.0, n))
        lat_img, _ = _frames_at(30.0, n_frames, pub_img, rec_img, stamps, images)
    return [
        row(
            "loopback floor: echo node (header copy, rclpy.spin) round trip, median",
            f"FieldState -> Posture {_ms(lat['median_ms'])} "
            f"(p95 {_ms(lat['p95_ms'])}, N = {lat['n']}); "
            f"640x480 Image -> TipMeasurement {_ms(lat_img['median_ms'])} "
            f"(p95 {_ms(lat_img['p95_ms'])}, {lat_img['n']} of {n_frames})",
        )
    ]


# --------------------------------------------------------------------------- 1 + 2: predictor
def _bench_predictor(b: _Bench, quick: bool) -> list[Row]:
    from amscr_msgs.msg import FieldState, Posture

    from amscr_ros.bags import topics
    from amscr_ros.nodes.common import qos_for

    n_lat = 100 if quick else 300
    window_s = 1.0 if quick else 3.0
    rate = 1000.0
    n_tp = int(rate * window_s)
    warm = 10
    rows: list[Row] = []
    with _node_process("predictor", b.env) as proc, b.node("bench_predictor") as node:
        pub = node.create_publisher(
            FieldState, topics.FIELD_APPLIED, qos_for(topics.FIELD_APPLIED)
        )
        rec = _Receipts()
        sub = node.create_subscription(
            Posture, topics.PREDICTED_POSTURE, rec.callback(), qos_for(topics.PREDICTED_POSTURE)
        )
        _wait_connected(proc, [pub], [sub])
        stamps = _Stamps()
        _one_at_a_time(pub, rec, stamps, [0.0] * warm)  # warm-up at the start direction
        lat, timeouts = _one_at_a_time(pub, rec, stamps, _sweep(n_lat))
        rows.append(
            row(
                f"predictor latency field -> posture, median (N = {n_lat}, sweep at 30 kA/m)",
                _ms(lat["median_ms"]),
                "<= 2 ms",
                lat["median_ms"] <= 2.0 and timeouts == 0,
            )
        )
        rows.append(
            row(
                "predictor latency, p95",
                f"{_ms(lat['p95_ms'])} (max {_ms(lat['max_ms'])}; "
                f"{timeouts} of {n_lat} timed out)",
            )
        )

        # throughput: the same sweep, finer (1 kHz x 3 s ~ the 0.5 deg reference sweep), at 1 kHz
        msgs = [
            _field_state(float(p), stamps.next()[0]) for p in _sweep(n_tp)
        ]  # built before the window
        keys = [_key(m.header.stamp) for m in msgs]
        cpu0, own0 = proc.cpu(), time.process_time()
        send = paced(rate, n_tp, lambda k: pub.publish(msgs[k]))
        time.sleep(SETTLE_S)
        cpu1, own1 = proc.cpu(), time.process_time()
        got = rec.snapshot()
        proc.stop()
    t_end = send[-1]
    window = (t_end - send[0]) * 1e-9
    received = sum(1 for k in keys if k in got and got[k] <= t_end + int(SETTLE_S * 1e9))
    frac = received / n_tp
    under_load = latency_summary([got[k] - t for k, t in zip(keys, send, strict=True) if k in got])
    out = proc.output()
    m = re.search(r"predictor shut down: (\d+) fields", out)
    handled = f"; the node handled {int(m.group(1)) - warm - n_lat} of them" if m else ""
    rows.append(
        row(
            f"predictor throughput, fields at 1 kHz for {window_s:g} s",
            f"{received / window:.0f} postures/s, {_pct(1 - frac)} lost "
            f"(sent {n_tp} at {_rate(send):.0f} Hz{handled}; "
            f"latency median {_ms(under_load['median_ms'])}, "
            f"p95 {_ms(under_load['p95_ms'])}; "
            f"CPU: node {_pct((cpu1 - cpu0) / (window + SETTLE_S))}, "
            f"measuring process {_pct((own1 - own0) / (window + SETTLE_S))}"
            " of a core)",
            ">= 99 % of 1 kHz within window + 0.5 s",
            frac >= 0.99 and _rate(send) >= 990.0,
        )
    )
    m = re.search(r"compute median (\d+) us, max (\d+) us", out)
    if m:
        rows[1]["value"] += (
            f"; node compute (update + margin) median {m.group(1)} us, max {m.group(2)} us"
        )
    return rows


# --------------------------------------------------------------------------- 3: coil driver
def _activate_lifecycle(node: Node, proc: NodeProcess, name: str) -> None:
    """Configure, then activate the managed node ``name`` (its ``change_state`` service)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    client = node.create_client(ChangeState, f"{name}/change_state")
    if not _wait(client.service_is_ready, START_TIMEOUT_S, poll=0.01):
        raise proc.failure(f"{name}/change_state did not appear")
    states = node.create_client(GetState, f"{name}/get_state")
    for transition, goal in (
        (Transition.TRANSITION_CONFIGURE, "inactive"),
        (Transition.TRANSITION_ACTIVATE, "active"),
    ):
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            request = ChangeState.Request()
            request.transition.id = transition
            future = client.call_async(request)
            if _wait(future.done, 5.0, poll=0.01):
                if not future.result().success:
                    raise proc.failure(f"{name} refused lifecycle transition {transition}")
                break
            # the answer of a call right after discovery can be lost: ask the state
            asked = states.call_async(GetState.Request())
            if _wait(asked.done, 5.0, poll=0.01) and asked.result().current_state.label == goal:
                break
            if time.monotonic() > deadline:
                raise proc.failure(f"{name}: no answer to lifecycle transition {transition}")
    node.destroy_client(client)
    node.destroy_client(states)


def _bench_coil_driver(b: _Bench, quick: bool) -> list[Row]:
    from amscr_msgs.msg import CoilCurrents, FieldRequest

    from amscr_ros.bags import topics
    from amscr_ros.nodes.common import qos_for
    from amscr_ros.nodes.convert import field_request
    from amscr_ros.rig.coils import load_rig_config

    rate = 1000.0
    window_s = 1.0 if quick else 3.0
    n = int(rate * window_s)
    warm = 100
    modulus = 4096  # request k has direction k * 2 pi / 4096: warm-up + window stay below one turn
    step = 2.0 * math.pi / modulus
    matrix = load_rig_config(None).calibration.matrix
    receipts: list[tuple[int, Any]] = []
    lock = threading.Lock()

    def on_currents(msg: Any) -> None:
        t = time.monotonic_ns()
        req = tuple(msg.requested_a)
        with lock:
            receipts.append((t, req))

    with (
        _node_process("coil_driver", b.env, {"rate_hz": rate}) as proc,
        b.node("bench_coil_driver") as node,
    ):
        pub = node.create_publisher(
            FieldRequest, topics.FIELD_REQUEST, qos_for(topics.FIELD_REQUEST)
        )
        sub = node.create_subscription(
            CoilCurrents, topics.COIL_CURRENTS, on_currents, qos_for(topics.COIL_CURRENTS)
        )
        _wait_connected(proc, [pub], [sub])
        _activate_lifecycle(node, proc, "coil_driver")  # a managed node starts unconfigured
        stamps = _Stamps()
        msgs = [
            field_request(FIELD_A_PER_M, (k + 1) * step, stamps.next()[0]) for k in range(warm + n)
        ]
        paced(rate, warm, lambda k: pub.publish(msgs[k]))
        cpu0 = proc.cpu()
        send = paced(rate, n, lambda k: pub.publish(msgs[warm + k]))
        time.sleep(SETTLE_S)
        cpu1 = proc.cpu()
        proc.stop()
    with lock:
        got = list(receipts)
    decoded = []
    for t, req in got:
        j = decode_direction_index(req, matrix, step, modulus)
        if j is not None and t >= send[0]:
            decoded.append((t, j - 1 - warm))  # index into the window's requests
    latencies = assign_latencies(send, decoded)
    lat = latency_summary([x for x in latencies if x is not None])
    unreflected = sum(x is None for x in latencies)
    in_window = sum(1 for t, _ in got if send[0] <= t <= send[-1])
    currents_rate = in_window / ((send[-1] - send[0]) * 1e-9)
    individually = len({j for _, j in decoded if 0 <= j < n}) / n
    return [
        row(
            "coil driver latency request -> /coils/currents reflecting it, median "
            "(requests at 1 kHz, rate_hz 1000)",
            _ms(lat["median_ms"]),
            "<= 1 ms at 1 kHz",
            lat["median_ms"] <= 1.0 and unreflected == 0,
        ),
        row(
            "coil driver latency, p95",
            f"{_ms(lat['p95_ms'])} (max {_ms(lat['max_ms'])}; {unreflected} of {n} "
            "requests never reflected)",
        ),
        row(
            f"coil driver keeps up (requests at {_rate(send):.0f} Hz for {window_s:g} s)",
            f"/coils/currents at {currents_rate:.0f} Hz; "
            f"{_pct(individually)} of the requests appear in some "
            "currents message (the others were superseded within one step); node CPU "
            f"{_pct((cpu1 - cpu0) / (window_s + SETTLE_S))} of a core",
            "currents >= 99 % of 1 kHz",
            currents_rate >= 990.0,
        ),
    ]


# --------------------------------------------------------------------------- 4: tracker
def _bench_tracker(b: _Bench, quick: bool) -> list[Row]:
    from amscr_msgs.msg import TipMeasurement

    from amscr_ros.bags import topics
    from amscr_ros.bench.tracker import bench_tracker
    from amscr_ros.nodes.common import SENSOR_QOS, qos_for

    fps = 30.0
    n = 60 if quick else 90
    with _node_process("tracker", b.env) as proc, b.node("bench_tracker") as node:
        images = _image_messages()  # rendered while the tracker starts
        pub = node.create_publisher(type(images[0]), topics.CAMERA_IMAGE, SENSOR_QOS)
        rec = _Receipts()
        sub = node.create_subscription(
            TipMeasurement,
            topics.TRACKER_TIP,
            rec.callback(lambda m: bool(m.valid)),
            qos_for(topics.TRACKER_TIP),
        )
        _wait_connected(proc, [pub], [sub])
        stamps = _Stamps()
        _frames_at(fps, 5, pub, rec, stamps, images)  # warm-up (first-call costs), not counted
        cpu0 = proc.cpu()
        lat, keys = _frames_at(fps, n, pub, rec, stamps, images)
        cpu1 = proc.cpu()
        valid = sum(bool(rec.extra.get(k)) for k in keys)
        proc.stop()
    node_cpu = (cpu1 - cpu0) / (n / fps + SETTLE_S)
    tb = bench_tracker(
        n_frames=50 if quick else 200
    )  # alone: nothing else of the benchmark runs now
    return [
        row(
            "tracker measure_tip per 640x480 frame, median "
            f"(bench_tracker, {tb['n_frames']} frames)",
            f"{_ms(tb['median_ms'])} "
            f"(p95 {_ms(tb['p95_ms'])}; {_pct(tb['valid_fraction'])} valid)",
            "<= 5 ms per frame",
            tb["median_ms"] <= 5.0,
        ),
        row(
            f"tracker node frame -> /tracker/tip, median (640x480 mono8 at 30 fps, {n} frames)",
            f"{_ms(lat['median_ms'])} "
            f"(p95 {_ms(lat['p95_ms'])}; {lat['n']} of {n} tips, {valid} valid; "
            f"node CPU {_pct(node_cpu)} of a core)",
            "<= 5 ms per frame",
            lat["median_ms"] <= 5.0 and lat["n"] == n,
        ),
    ]


# --------------------------------------------------------------------------- 5: recorder
def bag_root() -> Path:
    """Where the recorder's benchmark bags go (each in its own ``run_*`` folder, deleted after)."""
    from amscr_ros.model.branches import cache_dir

    return cache_dir() / "bench_bags"


def _bench_recorder(b: _Bench, quick: bool, compression: str) -> list[Row]:
    from amscr_msgs.msg import CoilCurrents, FieldState
    from rclpy.serialization import serialize_message

    from amscr_ros.bags import open_bag, topics
    from amscr_ros.nodes.common import SENSOR_QOS, qos_for
    from amscr_ros.nodes.convert import field_state

    duration_s = 3.0 if quick else 10.0
    fps, small_hz = 30.0, 200.0
    n_frames, n_small = int(fps * duration_s), int(small_hz * duration_s)
    root = bag_root()
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="run_", dir=root))
    name = f"bench_{compression}"
    label = f"recorder ({compression})"
    try:
        overrides = {
            "output_dir": str(tmp),
            "bag_name": name,
            "compression": compression,
            "autostart": True,
            "topics": list(RECORDED_TOPICS),
        }
        images = _image_messages(30)
        currents = CoilCurrents()
        currents.requested_a = currents.commanded_a = currents.measured_a = [12.0, 0.0, 0.0]
        field = field_state(
            np.array([0.0, FIELD_A_PER_M, 0.0]), FIELD_A_PER_M, 0.0, images[0].header.stamp
        )
        sizes = {
            topics.CAMERA_IMAGE: len(serialize_message(images[0])),
            topics.COIL_CURRENTS: len(serialize_message(currents)),
            topics.FIELD_APPLIED: len(serialize_message(field)),
        }
        with (
            _node_process("recorder", b.env, overrides) as proc,
            b.node(f"bench_recorder_{compression}") as node,
        ):
            pub_img = node.create_publisher(type(images[0]), topics.CAMERA_IMAGE, SENSOR_QOS)
            pub_cur = node.create_publisher(
                CoilCurrents, topics.COIL_CURRENTS, qos_for(topics.COIL_CURRENTS)
            )
            pub_fld = node.create_publisher(
                FieldState, topics.FIELD_APPLIED, qos_for(topics.FIELD_APPLIED)
            )
            _wait_connected(
                proc,
                [pub_img, pub_cur, pub_fld],
                extra=lambda: (tmp / name / f"{name}.mcap").exists(),
            )
            stamps = _Stamps()
            lock = threading.Lock()  # one stamp source for both threads

            def frame(k: int) -> None:
                msg = images[k % len(images)]
                with lock:
                    msg.header.stamp = stamps.next()[0]
                pub_img.publish(msg)

            def small(k: int) -> None:
                with lock:
                    stamp = stamps.next()[0]
                currents.header.stamp = field.header.stamp = stamp
                pub_cur.publish(currents)
                pub_fld.publish(field)

            counts: dict[str, int] = {}
            stop = threading.Event()

            def small_loop() -> None:
                counts["small"] = len(paced(small_hz, n_small, small, stop))

            thread = threading.Thread(target=small_loop, daemon=True)
            cpu0 = proc.cpu()
            t0 = time.monotonic()
            thread.start()
            try:
                counts["frames"] = len(paced(fps, n_frames, frame))
            finally:
                thread.join(timeout=duration_s + 5.0)
                stop.set()
            elapsed = time.monotonic() - t0
            time.sleep(SETTLE_S)
            cpu1 = proc.cpu()
            status = proc.stop()
        if status != 0:
            raise proc.failure(f"stopped with status {status}")
        bag_dir = tmp / name
        bag = open_bag(bag_dir)
        recorded = {t: bag.count(t) for t in RECORDED_TOPICS}
        bag.close()
        disk = sum(p.stat().st_size for p in bag_dir.rglob("*") if p.is_file())
        published = {
            topics.CAMERA_IMAGE: counts.get("frames", 0),
            topics.COIL_CURRENTS: counts.get("small", 0),
            topics.FIELD_APPLIED: counts.get("small", 0),
        }
        drops = {t: published[t] - recorded[t] for t in RECORDED_TOPICS}
        in_bytes = sum(published[t] * sizes[t] for t in RECORDED_TOPICS)
        return [
            row(
                f"{label}: frames published / recorded ({duration_s:g} s at 30 fps, + 2 x 200 Hz)",
                f"{published[topics.CAMERA_IMAGE]} / {recorded[topics.CAMERA_IMAGE]}",
            ),
            row(
                f"{label}: drops",
                f"{drops[topics.CAMERA_IMAGE]} frames, {drops[topics.COIL_CURRENTS]} of "
                f"{published[topics.COIL_CURRENTS]} currents, {drops[topics.FIELD_APPLIED]} of "
                f"{published[topics.FIELD_APPLIED]} fields",
                "0",
                all(d == 0 for d in drops.values()),
            ),
            row(
                f"{label}: throughput",
                f"{in_bytes / elapsed / 1e6:.1f} MB/s in, {disk / elapsed / 1e6:.2f} MB/s to disk "
                f"(bag {disk / 1e6:.1f} MB); "
                f"node CPU {_pct((cpu1 - cpu0) / (elapsed + SETTLE_S))} of a core",
            ),
        ]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        with contextlib.suppress(OSError):
            root.rmdir()  # only if empty


# --------------------------------------------------------------------------- entry point
@contextlib.contextmanager
def _ros_environment(domain_id: int) -> Iterator[dict[str, str]]:
    """Loopback discovery in the benchmark's domain: this process's and its nodes' environment.

    The node processes get :func:`amscr_ros.bringup.ros_environment`; this process (its
    rclpy context is made with the domain id) gets loopback discovery for the time.
    """
    from amscr_ros.config_paths import repo_root

    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    root = repo_root()
    log_dir = None
    if "ROS_LOG_DIR" not in os.environ and root is not None:
        log_dir = root / "log" / "ros"
    try:
        yield ros_environment(domain=domain_id, log_dir=log_dir)
    finally:
        if saved is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved


def bench_nodes(*, quick: bool = False) -> list[dict[str, str]]:
    """Run the node benchmarks (module docstring); rows of what / value / target / met.

    About 60 s (quick: about 25 s), most of it the bounded measuring windows; each node
    is started and stopped (SIGINT) around its part.
    """
    domain = domain_id("bench")
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    t0 = time.monotonic()
    rows: list[Row] = []
    parts: list[tuple[str, Callable[[_Bench, bool], list[Row]]]] = [
        ("loopback floor", _bench_floor),
        ("predictor", _bench_predictor),
        ("coil driver", _bench_coil_driver),
        ("tracker", _bench_tracker),
        ("recorder (zstd)", lambda b, q: _bench_recorder(b, q, "zstd")),
    ]
    if not quick:
        parts.append(("recorder (none)", lambda b, q: _bench_recorder(b, q, "none")))
    with _ros_environment(domain) as env:
        bench = _Bench(domain, env)
        try:
            for name, part in parts:
                try:
                    rows += part(bench, quick)
                except Exception as err:  # noqa: BLE001 - one broken part must not hide the others
                    rows.append(
                        row(f"{name}: failed", f"{type(err).__name__}: {err}"[:300], "runs", False)
                    )
        finally:
            bench.close()
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    rows.insert(
        0,
        row(
            "load average (1 min)",
            f"{load0:.2f} before, {load1:.2f} after ({os.cpu_count()} cores; "
            f"ROS domain {domain}, loopback; {time.monotonic() - t0:.0f} s)",
        ),
    )
    return rows


def section_nodes(options: Any) -> Any:
    """``amscr bench --only nodes``: the rows of :func:`bench_nodes` as a Markdown block."""
    from amscr_ros.bench.common import SectionResult

    rows = bench_nodes(quick=options.quick)
    lines = [
        "## Node round trips on loopback (ROS 2)",
        "",
        "Each node runs as its own process with its config file; a measuring node in "
        "the bench process sends the inputs and times the outputs "
        "(loopback DDS, a private domain).",
        "",
        "| measurement | value | target | met |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r['what']} | {r['value']} | {r['target']} | {r['met']} |" for r in rows]
    return SectionResult(lines, rows)
