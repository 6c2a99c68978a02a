"""``amscr bench --only soak``: the coil driver at 1 kHz for minutes (issue 8 item 7).

The coil driver runs as its own process (its params file, ``rate_hz:=1000``), started by
:mod:`amscr_ros.bringup`; a measuring node in this process sends field requests at
1 kHz for ``soak_s`` seconds (default 600; ``amscr bench --only soak --soak-s 60`` for a
short run) and receives ``/coils/currents``. Request ``k`` asks for 30 kA/m at the
direction ``(k mod 4096) * 2 pi / 4096``; the currents the driver targets
(``requested_a``) give that index back (:func:`~amscr_ros.bench.nodes.decode_direction_index`),
unwrapped to the newest request sent with it (latencies stay far below the 4.1 s of one
turn). Measured:

- memory: the driver's resident set size (psutil RSS) once a second; the growth is the
  median of the last 30 s minus the median of the 30 s after the warm-up (the first
  minute, or a tenth of a short run): what a leak would show;
- loss: requests that no ``/coils/currents`` message carries (the driver publishes on
  each request, so every request should come back once), and, looser, requests that no
  currents message reflects, neither them nor a later one; the currents received and
  their rate;
- latency, per minute: request -> first ``/coils/currents`` reflecting it or a later
  request, median / p95 / p99 / max; the drift is the last minute's median minus the
  first's (after the warm-up).

Targets (issue 8): growth < 1 MB after warm-up, loss < 0.1 % at 1 kHz. Timing depends on
the machine and its load: the table carries the load average; no test asserts a number.
"""

from __future__ import annotations

import math
import os
import statistics
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from amscr_ros.bench.common import SectionResult
from amscr_ros.bench.nodes import (
    FIELD_A_PER_M,
    SETTLE_S,
    _activate_lifecycle,
    _Bench,
    _node_process,
    _ros_environment,
    _wait_connected,
    decode_direction_index,
    latency_summary,
    paced,
)
from amscr_ros.bringup import domain_id

__all__ = ["SoakResult", "section_soak", "soak", "unwrap_index"]

SOAK_S = 600.0
RATE_HZ = 1000.0
MODULUS = 4096
STEP_RAD = 2.0 * math.pi / MODULUS
RSS_PERIOD_S = 1.0
MEMORY_WINDOW_S = 30.0
GROWTH_TARGET_MB = 1.0
LOSS_TARGET = 1e-3


def unwrap_index(j: int, newest_sent: int, modulus: int = MODULUS) -> int:
    """The request index ``k <= newest_sent`` with ``k % modulus == j`` closest to it."""
    return newest_sent - ((newest_sent - j) % modulus)


def warmup_s(duration_s: float) -> float:
    """The warm-up excluded from the memory growth and the drift: 60 s, or 10 % of a short run."""
    return min(60.0, 0.1 * duration_s)


@dataclass
class SoakResult:
    """What a soak run measured (times in s, memory in MB, latencies in ms)."""

    duration_s: float
    rate_hz: float
    warmup_s: float
    sent: int
    currents: int
    unreflected: int  # requests no currents message reflects, nor a later request
    missing: int = 0  # requests no currents message carries (a later one may have)
    rss_mb: list[tuple[float, float]] = field(default_factory=list)  # (t, RSS)
    minutes: list[dict[str, float]] = field(default_factory=list)
    load: tuple[float, float] = (math.nan, math.nan)
    driver_cpu: float = math.nan  # fraction of a core over the run
    window_s: float = 60.0  # length of the latency windows (a minute; shorter in short runs)

    @property
    def request_loss(self) -> float:
        """Requests no currents message carries: the driver publishes on every request."""
        return self.missing / self.sent if self.sent else math.nan

    @property
    def currents_rate_hz(self) -> float:
        return self.currents / self.duration_s if self.duration_s > 0 else math.nan

    def rss_growth_mb(self) -> float:
        """Median RSS of the last window minus that of the window after the warm-up."""
        if not self.rss_mb:
            return math.nan
        end = self.rss_mb[-1][0]
        first = [m for t, m in self.rss_mb if self.warmup_s <= t < self.warmup_s + MEMORY_WINDOW_S]
        last = [m for t, m in self.rss_mb if t >= end - MEMORY_WINDOW_S]
        if not first or not last:
            return math.nan
        return statistics.median(last) - statistics.median(first)

    def drift_ms(self) -> float:
        """Median latency of the last window minus that of the first (after the warm-up)."""
        after = [m for m in self.minutes if m["t0_s"] >= self.warmup_s - 1e-9]
        if len(after) < 2:
            return math.nan
        return after[-1]["median_ms"] - after[0]["median_ms"]

    def as_dict(self) -> dict[str, Any]:
        return {
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "warmup_s": self.warmup_s,
            "requests_sent": self.sent,
            "currents_received": self.currents,
            "currents_rate_hz": self.currents_rate_hz,
            "requests_missing": self.missing,
            "request_loss": self.request_loss,
            "requests_unreflected": self.unreflected,
            "rss_growth_mb": self.rss_growth_mb(),
            "rss_mb": self.rss_mb,
            "latency_drift_ms": self.drift_ms(),
            "minutes": self.minutes,
            "load_average": list(self.load),
            "driver_cpu": self.driver_cpu,
        }


def _rss_mb(pid: int) -> float:
    try:
        import psutil

        return float(psutil.Process(pid).memory_info().rss) / 1e6
    except Exception:  # noqa: BLE001 - a process that ended, or no psutil: no sample
        return math.nan


def _minutes(
    send_ns: list[int],
    latencies: list[int | None],
    t0_ns: int,
    window_s: float,
    rate_hz: float = RATE_HZ,
) -> list[dict[str, float]]:
    """Latency percentiles per window of ``window_s`` (windows with half their requests)."""
    rows = []
    n_windows = max(1, math.ceil((send_ns[-1] - t0_ns) * 1e-9 / window_s)) if send_ns else 0
    for w in range(n_windows):
        lo, hi = t0_ns + int(w * window_s * 1e9), t0_ns + int((w + 1) * window_s * 1e9)
        values = [lat for t, lat in zip(send_ns, latencies, strict=True) if lo <= t < hi]
        got = [v for v in values if v is not None]
        if len(values) < 0.5 * rate_hz * window_s:
            continue  # the last requests of the run: too few for a window of their own
        a = np.asarray(got, dtype=np.float64) * 1e-6
        rows.append(
            {
                "t0_s": w * window_s,
                "requests": float(len(values)),
                "unreflected": float(len(values) - len(got)),
                "median_ms": float(np.median(a)) if a.size else math.nan,
                "p95_ms": float(np.percentile(a, 95)) if a.size else math.nan,
                "p99_ms": float(np.percentile(a, 99)) if a.size else math.nan,
                "max_ms": float(a.max()) if a.size else math.nan,
            }
        )
    return rows


def soak(duration_s: float = SOAK_S, *, rate_hz: float = RATE_HZ) -> SoakResult:
    """Run the soak (module docstring); ``duration_s`` of requests at ``rate_hz``."""
    from amscr_ros.bags import topics
    from amscr_ros.nodes.common import qos_for
    from amscr_ros.nodes.convert import field_request, message_class, stamp_from_ns
    from amscr_ros.rig import load_rig_config

    coil_currents = message_class("amscr_msgs/msg/CoilCurrents")
    field_request_type = message_class("amscr_msgs/msg/FieldRequest")

    matrix = load_rig_config(None).calibration.matrix
    n = int(round(rate_hz * duration_s))
    window_s = 60.0 if duration_s >= 120.0 else max(duration_s / 6.0, 1.0)
    receipts: list[tuple[int, int]] = []
    newest = [-1]  # index of the newest request sent (the publisher thread's)
    lock = threading.Lock()
    counted = [0]

    def on_currents(msg: Any) -> None:
        t = time.monotonic_ns()
        j = decode_direction_index(msg.requested_a, matrix, STEP_RAD, MODULUS)
        with lock:
            counted[0] += 1
            if j is not None and newest[0] >= 0:
                receipts.append((t, unwrap_index(j, newest[0])))

    load0 = os.getloadavg()[0]
    domain = domain_id("bench")
    with _ros_environment(domain) as env:
        bench = _Bench(domain, env)
        try:
            with (
                _node_process("coil_driver", env, {"rate_hz": rate_hz}) as proc,
                bench.node("bench_soak") as node,
            ):
                pub = node.create_publisher(
                    field_request_type, topics.FIELD_REQUEST, qos_for(topics.FIELD_REQUEST)
                )
                sub = node.create_subscription(
                    coil_currents, topics.COIL_CURRENTS, on_currents, qos_for(topics.COIL_CURRENTS)
                )
                _wait_connected(proc, [pub], [sub])
                _activate_lifecycle(
                    node, proc, "coil_driver"
                )  # a managed node: configure, activate
                rss: list[tuple[float, float]] = []
                stop_sampling = threading.Event()
                t_start = time.monotonic()

                def sample() -> None:
                    while not stop_sampling.wait(RSS_PERIOD_S):
                        m = _rss_mb(proc.pid)
                        if math.isfinite(m):
                            rss.append((time.monotonic() - t_start, m))

                sampler = threading.Thread(target=sample, name="rss", daemon=True)
                sampler.start()

                def send(k: int) -> None:
                    with lock:
                        newest[0] = k
                    stamp = stamp_from_ns(time.time_ns())
                    pub.publish(field_request(FIELD_A_PER_M, (k % MODULUS) * STEP_RAD, stamp))

                cpu0 = proc.cpu()
                with lock:
                    counted[0] = 0
                send_ns = paced(rate_hz, n, send)
                time.sleep(SETTLE_S)
                cpu1 = proc.cpu()
                stop_sampling.set()
                sampler.join(timeout=5.0)
                elapsed = (send_ns[-1] - send_ns[0]) * 1e-9 if len(send_ns) > 1 else 0.0
        finally:
            bench.close()
    with lock:
        got = sorted(r for r in receipts if r[0] >= send_ns[0])
        currents = counted[0]
    # receipts within the window + settle, in receipt order, monotone index
    latencies = assign_from_receipts(send_ns, got)
    carried = {j for _, j in got if 0 <= j < len(send_ns)}
    result = SoakResult(
        duration_s=elapsed,
        rate_hz=rate_hz,
        warmup_s=warmup_s(duration_s),
        sent=len(send_ns),
        currents=currents,
        unreflected=sum(x is None for x in latencies),
        missing=len(send_ns) - len(carried),
        rss_mb=rss,
        minutes=_minutes(send_ns, latencies, send_ns[0], window_s, rate_hz),
        load=(load0, os.getloadavg()[0]),
        driver_cpu=(cpu1 - cpu0) / (elapsed + SETTLE_S) if elapsed > 0 else math.nan,
        window_s=window_s,
    )
    return result


def assign_from_receipts(send_ns: list[int], receipts: list[tuple[int, int]]) -> list[int | None]:
    """:func:`~amscr_ros.bench.nodes.assign_latencies` with receipts of any order and index."""
    from amscr_ros.bench.nodes import assign_latencies

    ordered: list[tuple[int, int]] = []
    top = -1
    for t, j in sorted(receipts):
        top = max(top, j)  # a receipt reflects everything up to the newest seen so far
        ordered.append((t, top))
    return assign_latencies(send_ns, ordered)


def _fmt(x: float, unit: str = "", digits: int = 2) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}{unit}"


def section_soak(options: Any) -> SectionResult:
    """``amscr bench --only soak [--soak-s S]``: the block of docs/soak.md."""
    duration = float(options.extra.get("soak_s", SOAK_S if not options.quick else 30.0))
    r = soak(duration)
    growth = r.rss_growth_mb()
    lat_all = latency_summary([])  # placeholder for the empty case
    if r.minutes:
        lat_all = {
            "median_ms": statistics.median(m["median_ms"] for m in r.minutes),
            "p95_ms": max(m["p95_ms"] for m in r.minutes),
            "max_ms": max(m["max_ms"] for m in r.minutes),
        }
    met_mem = math.isfinite(growth) and growth < GROWTH_TARGET_MB
    met_loss = r.request_loss < LOSS_TARGET
    rss_first = r.rss_mb[0][1] if r.rss_mb else math.nan
    rss_last = r.rss_mb[-1][1] if r.rss_mb else math.nan
    lines = [
        "## Soak: the coil driver at 1 kHz",
        "",
        f"`amscr bench --only soak --soak-s {duration:g}`: requests at {r.rate_hz:g} Hz for "
        f"{r.duration_s:.0f} s (`rate_hz:=1000`; warm-up "
        f"{r.warmup_s:.0f} s excluded from the growth and the drift); load average "
        f"{r.load[0]:.2f} before, {r.load[1]:.2f} after ({os.cpu_count()} cores); driver CPU "
        f"{_fmt(100 * r.driver_cpu, ' %', 0)} of a core.",
        "",
        "| measurement | value | target | met |",
        "|---|---|---|---|",
        f"| driver memory growth after warm-up (RSS, median of the last 30 s minus the "
        f"30 s after warm-up) | {_fmt(growth, ' MB')} (RSS {_fmt(rss_first, ' MB', 1)} at "
        f"start, {_fmt(rss_last, ' MB', 1)} at the end) | < {GROWTH_TARGET_MB:g} MB | "
        f"{'yes' if met_mem else 'no'} |",
        f"| loss: requests no /coils/currents message carries (the driver publishes on "
        f"each request) | {r.missing} of {r.sent} ({_fmt(100 * r.request_loss, ' %', 3)}) | "
        f"< 0.1 % | {'yes' if met_loss else 'no'} |",
        f"| requests not reflected at all (neither they nor a later one) | {r.unreflected} "
        f"| - | n/a |",
        f"| /coils/currents received | {r.currents} ({_fmt(r.currents_rate_hz, ' Hz', 0)}) "
        f"| - | n/a |",
        f"| latency request -> currents, median of the windows / worst p95 / max | "
        f"{_fmt(lat_all['median_ms'], ' ms')} / {_fmt(lat_all['p95_ms'], ' ms')} / "
        f"{_fmt(lat_all['max_ms'], ' ms')} | - | n/a |",
        f"| latency drift (last window's median minus the first's after warm-up) | "
        f"{_fmt(r.drift_ms(), ' ms')} | - | n/a |",
        "",
        f"| window ({r.window_s:.3g} s) from | requests | unreflected | median | p95 | p99 "
        "| max |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {m['t0_s']:.0f} s | {m['requests']:.0f} | {m['unreflected']:.0f} | "
        f"{_fmt(m['median_ms'], ' ms')} | {_fmt(m['p95_ms'], ' ms')} | "
        f"{_fmt(m['p99_ms'], ' ms')} | {_fmt(m['max_ms'], ' ms')} |"
        for m in r.minutes
    ]
    overall = "met" if (met_mem and met_loss) else "not met"
    lines += ["", f"Targets (memory growth < 1 MB, loss < 0.1 % at 1 kHz): {overall}."]
    return SectionResult(lines, r.as_dict())
