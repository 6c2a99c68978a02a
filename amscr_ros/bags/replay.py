"""Replay a recorded experiment against predictions (rig.md, "Offline comparison").

:func:`load_run` reads a bag (no ROS) into aligned numpy arrays, :func:`compare` builds
the five-posture table in the layout of the calibration table of model.md plus RMS and
maximum errors over the sweep and the snaps, :func:`format_table` prints it and
:func:`plot_hysteresis` draws tip angle against field direction.
:func:`compare_with_robot` compares a run with the model of a given robot (predictions
recomputed from the recorded field), the library side of ``amscr replay --robot FILE``.

Alignment
---------
Times are the header stamps of the messages (the time the data belong to: a tip
measurement carries the stamp of its camera frame), or the bag's log times with
``clock="log"``; a zero stamp falls back to the log time. The *sample times* are the
times of the valid tracker measurements (``tracker/tip`` with ``valid`` set); when the
bag has none, those of the true posture, then of the predicted posture, then of the field.
Every other series is sampled at these times by zero-order hold: the latest value at or
before each sample time (:func:`zoh`; NaN before a series' first message). So a
prediction or a field published slightly after a frame is not used for that frame.

The field comes from ``field/applied`` (what the coils produced), or from
``field/request`` when the bag has no applied field. Topics are found under their names
in :mod:`amscr_ros.bags.topics`, with or without a namespace (``/rig1/tracker/tip``;
``namespace=`` chooses when a bag holds several rigs).

Stale series
------------
A zero-order hold keeps the last value of a series that stopped (a predictor or tracker
that died): that value is not a prediction of anything. A series is *stale* at a sample
when its latest message is older than ``max(stale_after_s, stale_periods x its median
message interval)``. Stale samples are left out of every error and of the choice of the
postures; a posture cell whose series is stale at that sample is marked ``stale``; the
table, the JSON (``stale``) and the plot (greyed, dotted) say which series was stale,
where and for how long. The series that gives the sample times (the tracker) cannot be
held, but it can stop: its gaps (no valid measurement for longer than its limit, also at
the end of the run while the field goes on) are reported the same way.

The five postures (model.md leaves 2 and 4 open; our choice)
------------------------------------------------------------
Each posture is read at one sample where every series present has a value (the
reference a fresh one; a cell whose series is stale there says ``stale``), and where the
series *agree on the field* as well as they can: the predicted and the true
posture messages carry the field they answer; where they differ from the field at the
sample by more than ``field_tolerance_deg``, a sample nearby (see below) where they are
closest is taken instead (the table prints how far apart they still are; a note says
when it is more than ``field_tolerance_deg``). So a prediction of a field that has just
turned is not compared with a camera frame of the robot before it turned.

- theta_1 / theta_5: the samples where the *reference* tip angle is most negative / most
  positive over the run (or one within :data:`EXTREME_DEG` of it and
  :data:`POSTURE_WINDOW_S` around it where the series agree better). The reference is the
  measurement;
  the true posture if nothing was measured; the prediction if neither exists;
- theta_3: the start of the sweep (model.md: phi = 0): the last sample of the initial
  dwell, i.e. of the samples at the start direction (within :data:`DWELL_TOLERANCE_DEG`)
  from the one where the field magnitude has reached ``full_field_fraction`` (default
  99 %) of its maximum until the direction starts to change: the ramp-up of the coils is
  skipped, the robot has settled and the field has not turned yet (the first sample after
  it when the dwell has none with every series);
- theta_2 / theta_4: the first visit of phi = -90 deg / +90 deg after the start, i.e. the
  first sample at or after theta_3 with phi <= -90 deg / phi >= +90 deg (a sweep sampled
  on a grid that skips the exact value takes the first sample beyond it), or one up to
  :data:`POSTURE_WINDOW_S` and :data:`POSTURE_PHI_DEG` later where the series agree
  better. NaN when the sweep never gets there.

Errors are row differences in deg, per posture and over the sweep (RMS and maximum of
the absolute difference over every sample where both series are finite and fresh).

A snap is a jump of more than ``snap_threshold_deg`` (default 20 deg) between consecutive
valid samples of a series while the field magnitude holds (within 2 % of its maximum over
``snap_settle_s`` before the jump: the ramp-up of |H| moves the tip fast but is no snap),
and larger than ``snap_max_slope`` (default 3) times the change of phi between the two
samples: more than the continuous response could travel over that change (a slow tracker
samples a fast sweep every 10 deg or so, and its steps must not count as snaps). The other
jumps are reported in the notes, not as snaps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from amscr_ros.bags import topics as T
from amscr_ros.bags.errors import BagInputError, BagReadError

POSTURES: tuple[str, ...] = ("theta_1", "theta_2", "theta_3", "theta_4", "theta_5")
ROW_PREDICTION = "model prediction"
ROW_TRUTH = "simulated truth"
ROW_MEASUREMENT = "measurement (tracker)"
PAIRS: tuple[tuple[str, str, str], ...] = (
    ("prediction - measurement", ROW_PREDICTION, ROW_MEASUREMENT),
    ("prediction - truth", ROW_PREDICTION, ROW_TRUTH),
    ("measurement - truth", ROW_MEASUREMENT, ROW_TRUTH),
)
"""(name, row a, row b) of the error ``a - b`` reported for each pair of rows."""

DWELL_TOLERANCE_DEG = 0.1
"""The field direction of the initial dwell stays within this of its first value, deg."""
EXTREME_DEG = 0.5
"""theta_1 / theta_5 may be read at a sample this close to the extreme (and in time), deg."""
POSTURE_WINDOW_S = 0.25
"""How far in time a posture may move to where the series agree better, s."""
POSTURE_PHI_DEG = 2.0
"""How far in field direction theta_2 / theta_4 may move to where they agree better, deg."""

EVENT_KINDS: Mapping[int, str] = MappingProxyType({0: "start", 1: "phase", 2: "end", 3: "abort"})

FloatArray = NDArray[np.float64]


def _frozen(array: Any, dtype: Any = np.float64) -> NDArray[Any]:
    out = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------- kernels


def zoh(src_t: NDArray[Any], src_values: NDArray[Any], t: NDArray[Any]) -> FloatArray:
    """Zero-order hold: the latest ``src_values`` at or before each time of ``t``.

    Parameters
    ----------
    src_t : array, shape (k,)
        Times of the source samples (any unit, the same as ``t``); need not be sorted
        (a stable sort is applied, so of equal times the later message wins).
    src_values : array, shape (k,)
    t : array, shape (m,)

    Returns
    -------
    ndarray, shape (m,), float64
        NaN where ``t`` is before the first source time (or the source is empty).
    """
    src_t = np.asarray(src_t)
    values = np.asarray(src_values, dtype=np.float64)
    t = np.asarray(t)
    out = np.full(t.shape, np.nan)
    if src_t.size == 0:
        return out
    order = np.argsort(src_t, kind="stable")
    src_t, values = src_t[order], values[order]
    index = np.searchsorted(src_t, t, side="right") - 1
    ok = index >= 0
    out[ok] = values[index[ok]]
    return out


@dataclass(frozen=True)
class Snap:
    """A jump of the tip angle between two consecutive samples.

    Attributes
    ----------
    index : int
        Sample index (into :attr:`Run.t_ns`) of the first sample after the jump.
    t_ns : int
        Its time, ns.
    phi_before_rad, phi_after_rad : float
        Field direction at the samples before and after the jump, rad.
    tip_before_rad, tip_after_rad : float
        Tip angle before and after, rad.
    """

    index: int
    t_ns: int
    phi_before_rad: float
    phi_after_rad: float
    tip_before_rad: float
    tip_after_rad: float

    @property
    def jump_rad(self) -> float:
        """``tip_after - tip_before``, rad."""
        return self.tip_after_rad - self.tip_before_rad


def detect_snaps(
    t_ns: NDArray[Any],
    phi: FloatArray,
    tip: FloatArray,
    *,
    threshold_rad: float,
    magnitude: FloatArray | None = None,
    magnitude_tolerance: float = 0.02,
    max_slope: float | None = None,
    settle_ns: int = 0,
) -> tuple[Snap, ...]:
    """Jumps of ``tip`` larger than ``threshold_rad`` between consecutive finite samples.

    Parameters
    ----------
    t_ns, phi, tip : arrays, shape (m,)
        Sample times (ns), field direction (rad), tip angle (rad; NaN samples are skipped).
    threshold_rad : float
        > 0.
    magnitude : array, shape (m,), optional
        Field magnitude at the samples (A/m). A jump counts only when the magnitude stays
        within ``magnitude_tolerance`` of its maximum over the samples from ``settle_ns``
        before the jump to the sample after it (the ramp-up of |H| is no snap).
    max_slope : float, optional
        A jump counts only when it is larger than this times the change of phi between
        the two samples (rad of tip per rad of phi).
    """
    if not (threshold_rad > 0 and math.isfinite(threshold_rad)):
        raise BagInputError(f"snap threshold must be finite and > 0, got {threshold_rad!r}")
    snaps, _ = _jumps(
        t_ns,
        phi,
        tip,
        threshold_rad=threshold_rad,
        magnitude=magnitude,
        magnitude_tolerance=magnitude_tolerance,
        max_slope=max_slope,
        settle_ns=settle_ns,
    )
    return snaps


def _jumps(
    t_ns: NDArray[Any],
    phi: FloatArray,
    tip: FloatArray,
    *,
    threshold_rad: float,
    magnitude: FloatArray | None,
    magnitude_tolerance: float,
    max_slope: float | None,
    settle_ns: int,
) -> tuple[tuple[Snap, ...], tuple[Snap, ...]]:
    """(snaps, jumps that are not snaps: across a gap, or while |H| changes)."""
    t_ns = np.asarray(t_ns)
    tip = np.asarray(tip, dtype=np.float64)
    valid = np.flatnonzero(np.isfinite(tip))
    if valid.size < 2:
        return (), ()
    jumps = np.diff(tip[valid])
    snaps: list[Snap] = []
    others: list[Snap] = []
    mag = None if magnitude is None else np.asarray(magnitude, dtype=np.float64)
    scale = float(np.nanmax(mag)) if mag is not None and np.isfinite(mag).any() else 0.0
    for k in np.flatnonzero(np.abs(jumps) > threshold_rad):
        before, after = int(valid[k]), int(valid[k + 1])
        snap = Snap(
            after,
            int(t_ns[after]),
            float(phi[before]),
            float(phi[after]),
            float(tip[before]),
            float(tip[after]),
        )
        steady = True
        if mag is not None and scale > 0:
            window = (t_ns >= t_ns[before] - settle_ns) & (t_ns <= t_ns[after])
            seen = mag[window]
            seen = seen[np.isfinite(seen)]
            steady = bool(seen.size) and float(np.ptp(seen)) <= magnitude_tolerance * scale
        dphi = abs(float(phi[after]) - float(phi[before]))
        if max_slope is not None and not abs(float(jumps[k])) > max_slope * dphi:
            steady = False  # the continuous response could travel that far
        (snaps if steady else others).append(snap)
    return tuple(snaps), tuple(others)


def source_age_ns(src_t: NDArray[Any], t: NDArray[Any]) -> NDArray[np.int64]:
    """Age of the value a zero-order hold gives at each time of ``t``, ns.

    ``t`` minus the time of the latest source sample at or before it; -1 where there is
    none yet.
    """
    src = np.sort(np.asarray(src_t, dtype=np.int64))
    t = np.asarray(t, dtype=np.int64)
    age = np.full(t.shape, -1, dtype=np.int64)
    if src.size == 0:
        return age
    index = np.searchsorted(src, t, side="right") - 1
    ok = index >= 0
    age[ok] = t[ok] - src[index[ok]]
    return age


def stale_limit_ns(src_t: NDArray[Any], *, stale_after_s: float, stale_periods: float) -> int:
    """The age past which a held value of a series is stale, ns.

    ``max(stale_after_s, stale_periods x the median interval of its messages)``.
    """
    src = np.sort(np.asarray(src_t, dtype=np.int64))
    period = float(np.median(np.diff(src))) if src.size > 1 else 0.0
    return int(max(stale_after_s * 1e9, stale_periods * period))


def _stretches(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


# --------------------------------------------------------------------------- loading


@dataclass(frozen=True)
class Event:
    """An ``/experiment/events`` message."""

    t_ns: int
    kind: int
    kind_name: str
    experiment: str
    phase: str
    step_index: int
    repeat_index: int
    target_magnitude_a_per_m: float
    target_direction_rad: float
    detail: str


@dataclass(frozen=True)
class Run:
    """A recorded experiment aligned on the sample times (see the module docstring).

    Arrays of shape (m,) are sampled at :attr:`t_ns`; the ``*_all`` arrays are the full
    recorded series with their own times (``measured_*``: the valid measurements;
    ``*_field_*_all``: the field each posture message says it answers, empty when
    unknown). Angles in rad, field in A/m, times in ns. All arrays are read-only.
    ``lost_messages``: messages known lost in damaged parts of the bag; ``topics``: the
    bag topic read for each series (``tracker/tip`` -> ``/rig1/tracker/tip``).
    """

    path: Path
    t_ns: NDArray[np.int64]
    sample_source: str
    field_source: str | None
    field_magnitude: FloatArray
    field_direction: FloatArray
    measured: FloatArray
    predicted: FloatArray
    true: FloatArray
    field_t_ns: NDArray[np.int64]
    field_magnitude_all: FloatArray
    field_direction_all: FloatArray
    predicted_t_ns: NDArray[np.int64]
    predicted_all: FloatArray
    true_t_ns: NDArray[np.int64]
    true_all: FloatArray
    events: tuple[Event, ...] = ()
    invalid_measurements: int = 0
    clock: str = "header"
    partial: bool = False
    warning: str = ""
    measured_t_ns: NDArray[np.int64] = field(default_factory=lambda: _frozen((), np.int64))
    measured_all: FloatArray = field(default_factory=lambda: _frozen(()))
    predicted_field_magnitude_all: FloatArray = field(default_factory=lambda: _frozen(()))
    predicted_field_direction_all: FloatArray = field(default_factory=lambda: _frozen(()))
    true_field_magnitude_all: FloatArray = field(default_factory=lambda: _frozen(()))
    true_field_direction_all: FloatArray = field(default_factory=lambda: _frozen(()))
    lost_messages: int = 0
    topics: Mapping[str, str] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_ns.size)

    @property
    def t_s(self) -> FloatArray:
        """Sample times in s since the first sample."""
        if self.t_ns.size == 0:
            return np.zeros(0)
        return (self.t_ns - self.t_ns[0]) / 1e9

    @property
    def has_measurement(self) -> bool:
        return bool(np.isfinite(self.measured).any())

    @property
    def has_truth(self) -> bool:
        return bool(np.isfinite(self.true).any())

    @property
    def has_prediction(self) -> bool:
        return bool(np.isfinite(self.predicted).any())


def _resolve_topic(bag: Any, name: str, namespace: str | None) -> str | None:
    """The bag topic of a graph topic name: with the namespace, or the one ending in it."""
    base = name.lstrip("/")
    if namespace is not None:
        full = "/" + "/".join(part for part in (namespace.strip("/"), base) if part)
        return full if full in bag.topics else None
    if "/" + base in bag.topics:
        return "/" + base
    found = sorted(t for t in bag.topics if t.endswith("/" + base))
    if len(found) > 1:
        raise BagInputError(
            f"bag {bag.path} has {base} in several namespaces ({', '.join(found)}); "
            "choose one with namespace="
        )
    return found[0] if found else None


def load_run(
    path: Path | str,
    *,
    clock: Literal["header", "log"] = "header",
    allow_partial: bool = False,
    namespace: str | None = None,
) -> Run:
    """Read a bag into a :class:`Run` (see the module docstring for the alignment).

    Parameters
    ----------
    path : path
        Bag folder or ``.mcap`` file.
    clock : {"header", "log"}
        Time of each message: its header stamp (default) or its log time in the bag.
    allow_partial : bool
        Passed to :func:`amscr_ros.bags.open_bag`: use what is intact of a damaged bag
        (:attr:`Run.warning` and :attr:`Run.lost_messages` say what was lost).
    namespace : str, optional
        The namespace of the rig to read (``/rig1``) when the bag holds several; default:
        the topics without namespace, else the only namespace that has them.

    Raises
    ------
    BagReadError
        Unreadable bag, or a bag with none of the series (no tip, posture or field topic).
    BagInputError
        Unknown ``clock``; the topics are in several namespaces and none was chosen.
    """
    from amscr_ros.bags.builders import stamp_ns
    from amscr_ros.bags.reader import open_bag

    if clock not in ("header", "log"):
        raise BagInputError(f"clock must be 'header' or 'log', got {clock!r}")
    bag = open_bag(path, allow_partial=allow_partial)
    names = {
        key: _resolve_topic(bag, key, namespace)
        for key in (
            T.FIELD_APPLIED,
            T.FIELD_REQUEST,
            T.TRACKER_TIP,
            T.PREDICTED_POSTURE,
            T.TRUE_POSTURE,
            T.EXPERIMENT_EVENTS,
        )
    }
    applied, requested = names[T.FIELD_APPLIED], names[T.FIELD_REQUEST]
    field_topic = (
        applied
        if applied and bag.count(applied)
        else requested
        if requested and bag.count(requested)
        else None
    )
    roles: dict[str, str] = {}
    for key, role in (
        (T.TRACKER_TIP, "tip"),
        (T.PREDICTED_POSTURE, "predicted"),
        (T.TRUE_POSTURE, "true"),
        (T.EXPERIMENT_EVENTS, "events"),
    ):
        topic = names[key]
        if topic:
            roles[topic] = role
    if field_topic:
        roles[field_topic] = "field"
    rows: dict[str, list[tuple[int, float, float, float]]] = {
        role: [] for role in ("tip", "predicted", "true", "field")
    }
    events = []
    invalid = 0
    for topic, log_ns, msg in bag.messages(list(roles)):
        t = stamp_ns(msg) if clock == "header" else log_ns
        if t == 0:
            t = log_ns
        role = roles[topic]
        if role == "tip":
            if not msg.valid:
                invalid += 1
                continue
            rows[role].append((t, float(msg.tip_angle_rad), math.nan, math.nan))
        elif role in ("predicted", "true"):
            rows[role].append(
                (
                    t,
                    float(msg.tip_angle_rad),
                    float(msg.field_magnitude_a_per_m),
                    float(msg.field_direction_rad),
                )
            )
        elif role == "field":
            rows[role].append((t, float(msg.magnitude_a_per_m), float(msg.direction_rad), 0.0))
        else:
            events.append(
                Event(
                    t,
                    int(msg.kind),
                    EVENT_KINDS.get(int(msg.kind), "unknown"),
                    msg.experiment,
                    msg.phase,
                    int(msg.step_index),
                    int(msg.repeat_index),
                    float(msg.target_magnitude_a_per_m),
                    float(msg.target_direction_rad),
                    msg.detail,
                )
            )

    def arrays(role: str) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
        ordered = sorted(rows[role], key=lambda r: r[0])
        data = np.array(ordered, dtype=np.float64).reshape(-1, 4)
        times = np.array([r[0] for r in ordered], dtype=np.int64)
        return times, data[:, 1], data[:, 2], data[:, 3]

    meas_t, meas, _, _ = arrays("tip")
    pred_t, pred, pred_mag, pred_dir = arrays("predicted")
    true_t, true, true_mag, true_dir = arrays("true")
    field_t, field_mag, field_dir, _ = arrays("field")
    for source, times in (
        (T.TRACKER_TIP, meas_t),
        (T.TRUE_POSTURE, true_t),
        (T.PREDICTED_POSTURE, pred_t),
        (field_topic, field_t),
    ):
        if times.size:
            sample_source, sample_t = source, times
            break
    else:
        raise BagReadError(
            f"bag {bag.path} has no tip measurement, posture or field "
            f"messages to compare (topics: {', '.join(bag.topics) or 'none'})"
        )
    return Run(
        path=Path(path),
        t_ns=_frozen(sample_t, np.int64),
        sample_source=str(sample_source),
        field_source=field_topic,
        field_magnitude=_frozen(zoh(field_t, field_mag, sample_t)),
        field_direction=_frozen(zoh(field_t, field_dir, sample_t)),
        measured=_frozen(zoh(meas_t, meas, sample_t) if sample_source != T.TRACKER_TIP else meas),
        predicted=_frozen(zoh(pred_t, pred, sample_t)),
        true=_frozen(zoh(true_t, true, sample_t)),
        field_t_ns=_frozen(field_t, np.int64),
        field_magnitude_all=_frozen(field_mag),
        field_direction_all=_frozen(field_dir),
        predicted_t_ns=_frozen(pred_t, np.int64),
        predicted_all=_frozen(pred),
        true_t_ns=_frozen(true_t, np.int64),
        true_all=_frozen(true),
        events=tuple(sorted(events, key=lambda e: e.t_ns)),
        invalid_measurements=invalid,
        clock=clock,
        partial=bag.partial,
        warning=bag.warning,
        measured_t_ns=_frozen(meas_t, np.int64),
        measured_all=_frozen(meas),
        predicted_field_magnitude_all=_frozen(pred_mag),
        predicted_field_direction_all=_frozen(pred_dir),
        true_field_magnitude_all=_frozen(true_mag),
        true_field_direction_all=_frozen(true_dir),
        lost_messages=bag.damage.messages_lost,
        topics=MappingProxyType({key: value for key, value in names.items() if value}),
    )


# --------------------------------------------------------------------------- comparing


@dataclass(frozen=True)
class ErrorStats:
    """Error of one pair of series over the sweep, deg."""

    rms_deg: float
    max_deg: float
    n: int


@dataclass(frozen=True)
class Stretch:
    """A stretch of the run: times in s since the first sample, field directions in deg."""

    start_s: float
    end_s: float
    phi_start_deg: float
    phi_end_deg: float
    samples: int
    held_from_s: float = math.nan  # the time of the message held over the stretch

    def as_dict(self) -> dict[str, Any]:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "phi_start_deg": self.phi_start_deg,
            "phi_end_deg": self.phi_end_deg,
            "samples": self.samples,
            "held_from_s": self.held_from_s,
        }


@dataclass(frozen=True)
class StaleReport:
    """Where one row of the table had no fresh value (see the module docstring).

    Attributes
    ----------
    row : str
        The table row (``model prediction``, ...).
    topic : str
        The topic it comes from (the field topic for a recomputed prediction).
    samples : int
        Samples at which it was stale (left out of the errors); 0 for the sample source.
    fraction : float
        ``samples`` over all samples.
    limit_s : float
        The age past which a held value counts as stale, s.
    stretches : tuple of Stretch
        The stale stretches (for the sample source: its gaps, ``samples`` = 0).
    last_message_s : float
        Time of its last message, s since the first sample (NaN if none).
    """

    row: str
    topic: str
    samples: int
    fraction: float
    limit_s: float
    stretches: tuple[Stretch, ...]
    last_message_s: float

    def describe(self) -> str:
        """One line for the table's notes."""
        first = self.stretches[0]
        where = (
            f"from t = {first.start_s:.1f} s to {first.end_s:.1f} s "
            f"(phi {first.phi_start_deg:.1f} -> {first.phi_end_deg:.1f} deg)"
        )
        more = (
            f" and {len(self.stretches) - 1} more stretch(es)" if len(self.stretches) > 1 else ""
        )
        if self.samples:
            return (
                f"{self.row}: {self.samples} samples ({100 * self.fraction:.0f} %) stale, {where}"
                f"{more}: it holds the {self.topic} of t = {first.held_from_s:.1f} s (none "
                f"newer than {self.limit_s:.2g} s); left out of the errors"
            )
        return (
            f"{self.row}: no valid {self.topic} for more than {self.limit_s:.2g} s {where}{more}"
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "topic": self.topic,
            "samples": self.samples,
            "fraction": self.fraction,
            "limit_s": self.limit_s,
            "last_message_s": self.last_message_s,
            "stretches": [s.as_dict() for s in self.stretches],
        }


@dataclass(frozen=True)
class Comparison:
    """The result of :func:`compare`. Table values and errors in deg; series in rad.

    Attributes
    ----------
    postures : tuple of str
        ``theta_1`` .. ``theta_5``.
    posture_index : tuple of int
        Sample index of each posture (-1 when the sweep never reaches it).
    posture_t_ns : ndarray (5,), int64
        Sample time of each posture (-1 when missing).
    posture_phi_deg : ndarray (5,)
        Field direction at each posture, deg.
    table_deg : Mapping[str, ndarray (5,)]
        Rows in the order of model.md: model prediction, simulated truth (only when the
        bag has the true posture), measurement (tracker). NaN where unknown or stale.
    errors_deg : Mapping[str, ndarray (5,)]
        Per-posture differences of :data:`PAIRS` whose rows are present.
    sweep : Mapping[str, ErrorStats]
        RMS and maximum absolute error over the sweep, per pair, over the samples where
        both series are fresh, leaving out those within ``transition_window_s`` of a snap
        (``transition_samples`` of them).
    sweep_all : Mapping[str, ErrorStats]
        The same over every sample where both are fresh.
    snaps : tuple of Snap
        Snaps in the measured series (of the reference series when nothing was measured).
    predicted : ndarray (m,)
        The prediction compared (recorded or recomputed), rad, at the sample times.
    prediction_source : {"recorded", "recomputed", "none"}
    extreme_reference : {"measurement", "truth", "prediction"}
        Series whose extremes define theta_1 and theta_5.
    snap_threshold_deg : float
    stale : Mapping[str, StaleReport]
        The rows that were stale somewhere (or, for the sample source, had gaps).
    stale_mask : Mapping[str, ndarray (m,) of bool]
        Per row, the samples where it is stale.
    table_stale : Mapping[str, tuple of bool]
        Per row, the posture cells left empty because the row was stale there.
    jumps : tuple of Snap
        Jumps of the reference above the threshold that are not snaps (across a gap in
        the samples, or while |H| changes).
    robot : str
        The robot of a recomputed prediction (:func:`compare_with_robot`), else "".
    posture_field_spread_deg : ndarray (5,)
        At each posture, how far apart the series are on the field (deg; see the module
        docstring).
    """

    postures: tuple[str, ...]
    posture_index: tuple[int, ...]
    posture_t_ns: NDArray[np.int64]
    posture_phi_deg: FloatArray
    table_deg: Mapping[str, FloatArray]
    errors_deg: Mapping[str, FloatArray]
    sweep: Mapping[str, ErrorStats]
    snaps: tuple[Snap, ...]
    predicted: FloatArray
    prediction_source: str
    extreme_reference: str
    snap_threshold_deg: float
    n_samples: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)
    sweep_all: Mapping[str, ErrorStats] = field(default_factory=dict)
    transition_samples: int = 0
    transition_window_s: float = 0.0
    stale: Mapping[str, StaleReport] = field(default_factory=dict)
    stale_mask: Mapping[str, NDArray[np.bool_]] = field(default_factory=dict)
    table_stale: Mapping[str, tuple[bool, ...]] = field(default_factory=dict)
    jumps: tuple[Snap, ...] = ()
    robot: str = ""
    posture_field_spread_deg: FloatArray = field(
        default_factory=lambda: _frozen(np.full(5, np.nan))
    )


Predictor = Callable[[FloatArray, FloatArray], Any]


def _recompute(run: Run, predict: Predictor, predict_on: str) -> FloatArray:
    if predict_on == "field":
        if run.field_t_ns.size == 0:
            raise BagInputError("predict given but the bag has no field messages to predict from")
        magnitude, direction = run.field_magnitude_all, run.field_direction_all
    else:
        magnitude, direction = run.field_magnitude, run.field_direction
    finite = np.isfinite(magnitude) & np.isfinite(direction)
    start = int(np.argmax(finite)) if finite.any() else magnitude.size
    if not finite[start:].all():
        raise BagInputError("the recorded field has gaps (NaN) after its first sample")
    values = np.full(magnitude.shape, np.nan)
    if start < magnitude.size:
        out = np.asarray(
            predict(np.array(magnitude[start:]), np.array(direction[start:])), dtype=np.float64
        )
        if out.shape != (magnitude.size - start,):
            raise BagInputError(
                f"predict returned shape {out.shape}, expected "
                f"({magnitude.size - start},): one tip angle per field sample"
            )
        values[start:] = out
    if predict_on == "field":
        return zoh(run.field_t_ns, values, run.t_ns)
    return values


def _rms_max(a: FloatArray, b: FloatArray) -> ErrorStats:
    diff = np.degrees(a - b)
    diff = diff[np.isfinite(diff)]
    if diff.size == 0:
        return ErrorStats(math.nan, math.nan, 0)
    return ErrorStats(
        float(np.sqrt(np.mean(diff**2))), float(np.max(np.abs(diff))), int(diff.size)
    )


def _check_option(name: str, value: float, *, low: float, low_open: bool = False) -> float:
    number = float(value)
    ok = math.isfinite(number) and (number > low if low_open else number >= low)
    if not ok:
        bound = f"> {low:g}" if low_open else f">= {low:g}"
        raise BagInputError(f"{name} must be finite and {bound}, got {value!r}")
    return number


def _stale_rows(
    run: Run,
    rows: Mapping[str, FloatArray],
    prediction_source: str,
    *,
    after_s: float,
    periods: float,
) -> tuple[dict[str, NDArray[np.bool_]], dict[str, StaleReport]]:
    """Per row, the stale samples; and the report of each row stale somewhere."""
    t = np.asarray(run.t_ns, dtype=np.int64)
    t0 = int(t[0]) if t.size else 0
    phi = np.degrees(np.asarray(run.field_direction))
    field_name = run.field_source or ""
    sources: dict[str, tuple[str, NDArray[np.int64]]] = {
        ROW_TRUTH: (T.TRUE_POSTURE, run.true_t_ns),
        ROW_MEASUREMENT: (T.TRACKER_TIP, run.measured_t_ns),
        ROW_PREDICTION: (
            (T.PREDICTED_POSTURE, run.predicted_t_ns)
            if prediction_source == "recorded"
            else (field_name, run.field_t_ns)  # recomputed: as fresh as the field
        ),
    }
    masks: dict[str, NDArray[np.bool_]] = {}
    reports: dict[str, StaleReport] = {}
    for row, values in rows.items():
        topic, src = sources[row]
        topic = run.topics.get(topic, topic) if topic else topic
        mask = np.zeros(t.size, dtype=bool)
        src = np.asarray(src, dtype=np.int64)
        if row == ROW_MEASUREMENT and run.sample_source == T.TRACKER_TIP:
            src = t  # the samples are the measurements: never held, but maybe gappy
        if src.size == 0 or not np.isfinite(values).any():
            masks[row] = mask
            continue
        limit = stale_limit_ns(src, stale_after_s=after_s, stale_periods=periods)
        stretches: list[Stretch] = []
        if src is t:
            # gaps between measurements, and after the last one while the field goes on
            ends = [int(x) for x in t]
            if run.field_t_ns.size:
                ends.append(int(np.max(run.field_t_ns)))
            ends_arr = np.array(sorted(set(ends)), dtype=np.int64)
            for a, b in zip(ends_arr[:-1], ends_arr[1:], strict=True):
                if b - a > limit and a >= int(t[0]) and a <= int(t[-1]):
                    k = int(np.searchsorted(t, a, side="right")) - 1
                    stretches.append(
                        Stretch((a - t0) * 1e-9, (b - t0) * 1e-9, float(phi[k]), float(phi[k]), 0)
                    )
        else:
            age = source_age_ns(src, t)
            mask = age > limit
            for first, last in _stretches(mask):
                stretches.append(
                    Stretch(
                        (int(t[first]) - t0) * 1e-9,
                        (int(t[last]) - t0) * 1e-9,
                        float(phi[first]),
                        float(phi[last]),
                        last - first + 1,
                        (int(t[first]) - int(age[first]) - t0) * 1e-9,
                    )
                )
        masks[row] = mask
        if stretches:
            reports[row] = StaleReport(
                row,
                topic or "messages",
                int(mask.sum()),
                float(mask.sum() / max(t.size, 1)),
                limit * 1e-9,
                tuple(stretches),
                (int(np.max(src)) - t0) * 1e-9,
            )
    return masks, reports


def _disagreement(
    run: Run,
    rows: Mapping[str, FloatArray],
    prediction_source: str,
    fresh: Mapping[str, NDArray[np.bool_]],
) -> FloatArray:
    """Per sample, how far apart the series are on the field, rad.

    The largest difference between the field at the sample and the field that a posture
    message of a row says it answers (the predicted and the true posture carry it); inf
    where a magnitude differs by more than 2 % of the largest; 0 where no fresh row
    carries one (a stale row is not compared: its cells say ``stale`` anyway).
    """
    t = np.asarray(run.t_ns)
    phi = np.asarray(run.field_direction)
    mag = np.asarray(run.field_magnitude)
    scale = float(np.nanmax(mag)) if np.isfinite(mag).any() else 0.0
    spread = np.zeros(t.size)
    carried = [
        (ROW_TRUTH, run.true_t_ns, run.true_field_magnitude_all, run.true_field_direction_all)
    ]
    if prediction_source == "recorded":
        carried.append(
            (
                ROW_PREDICTION,
                run.predicted_t_ns,
                run.predicted_field_magnitude_all,
                run.predicted_field_direction_all,
            )
        )
    for row, src_t, src_mag, src_dir in carried:
        if row not in rows or not len(src_t) or np.asarray(src_dir).size != np.asarray(src_t).size:
            continue
        their_dir, their_mag = zoh(src_t, src_dir, t), zoh(src_t, src_mag, t)
        dphi = np.abs(np.angle(np.exp(1j * (their_dir - phi))))
        dphi = np.where(np.abs(their_mag - mag) > 0.02 * scale, np.inf, dphi)
        known = np.isfinite(their_dir - phi) & np.asarray(fresh[row])
        spread = np.fmax(spread, np.where(known, dphi, 0.0))
    return spread


def _least_spread(
    first: int, candidates: NDArray[np.intp], spread: FloatArray, tol_rad: float
) -> int:
    """``first`` if the series agree there; else the candidate where they are closest."""
    if spread[first] <= tol_rad or candidates.size == 0:
        return first
    return int(candidates[int(np.argmin(spread[candidates]))])


def _postures(
    run: Run,
    ref: FloatArray,
    complete: NDArray[np.bool_],
    spread: FloatArray,
    full_field_fraction: float,
    tol_rad: float,
    notes: list[str],
) -> list[int]:
    """Sample index of each posture (see the module docstring); -1 where there is none.

    ``complete``: the samples where every row present is finite and fresh; ``spread``: the
    field disagreement of the series at each sample (:func:`_disagreement`).
    """
    index = [-1] * 5
    n = run.n
    if n == 0:
        return index
    t = np.asarray(run.t_ns, dtype=np.int64)
    phi = np.asarray(run.field_direction)
    near_ns = int(POSTURE_WINDOW_S * 1e9)
    good = complete & np.isfinite(ref)
    if not good.any():
        good = np.isfinite(ref)
        if good.any():
            notes.append("no sample where every series is fresh: postures over all samples")
    if good.any():
        candidates = np.flatnonzero(good)
        for column, pick in ((0, np.argmin), (4, np.argmax)):
            at = int(candidates[pick(ref[candidates])])
            close = candidates[
                (np.abs(ref[candidates] - ref[at]) <= math.radians(EXTREME_DEG))
                & (np.abs(t[candidates] - t[at]) <= near_ns)  # the same visit of the extreme
            ]
            index[column] = _least_spread(at, close, spread, tol_rad)
    magnitude = np.asarray(run.field_magnitude)
    if np.isfinite(magnitude).any():
        full = np.flatnonzero(magnitude >= full_field_fraction * np.nanmax(magnitude))
        first_full = int(full[0]) if full.size else 0
        still = math.radians(DWELL_TOLERANCE_DEG)
        dwell_end = first_full
        while dwell_end + 1 < n and abs(phi[dwell_end + 1] - phi[first_full]) <= still:
            dwell_end += 1
        in_dwell = first_full + np.flatnonzero(good[first_full : dwell_end + 1])
        if in_dwell.size:
            start = int(in_dwell[-1])  # the robot has settled; the field has not turned yet
        else:
            later = first_full + np.flatnonzero(good[first_full:])
            start = int(later[0]) if later.size else first_full
            notes.append(
                f"theta_3 at phi = {math.degrees(phi[start]):.1f} deg: no sample of the initial "
                "dwell at full field has every series fresh"
            )
    else:
        start = 0
        notes.append("no field recorded: theta_3 is the first sample, theta_2/4 unknown")
    index[2] = start
    for column, target in ((1, -math.pi / 2), (3, math.pi / 2)):
        reached = (phi <= target) if target < 0 else (phi >= target)
        after = np.flatnonzero(reached & good & (np.arange(n) >= start))
        if after.size:
            first = int(after[0])
            close = after[
                (t[after] - t[first] <= near_ns)
                & (np.abs(phi[after] - phi[first]) <= math.radians(POSTURE_PHI_DEG))
            ]
            # the first visit, or a moment later where the series agree better
            index[column] = _least_spread(first, close, spread, tol_rad)
    return index


def compare(
    run: Run,
    *,
    predict: Predictor | None = None,
    predict_on: Literal["field", "samples"] = "field",
    snap_threshold_deg: float = 20.0,
    full_field_fraction: float = 0.99,
    transition_window_s: float = 0.1,
    stale_after_s: float = 1.0,
    stale_periods: float = 10.0,
    field_tolerance_deg: float = 1.0,
    snap_settle_s: float = 0.25,
    snap_max_slope: float = 3.0,
    robot: str = "",
) -> Comparison:
    """Compare predictions with measurements (and the truth) of a run.

    Parameters
    ----------
    run : Run
    predict : callable, optional
        ``predict(magnitude_a_per_m, direction_rad) -> tip_rad``: arrays of shape (k,) in
        time order in, predicted tip angles (rad, shape (k,)) out; the model follows the
        field history, so it is given the whole recorded field. Without it the recorded
        predictions (``predictor/posture``) are used.
    predict_on : {"field", "samples"}
        Give ``predict`` every recorded field message (default; its output is then
        sampled at the sample times by zero-order hold) or only the field at the samples.
    snap_threshold_deg : float
        A jump larger than this between consecutive measurements is a snap, deg (> 0).
    full_field_fraction : float
        In (0, 1]: the sweep starts (theta_3) where the field magnitude reaches this
        fraction of its maximum.
    transition_window_s : float
        Samples this close (s) to a snap of any compared series are left out of the RMS
        and maximum over the sweep (``sweep``; ``sweep_all`` keeps them): during a snap
        the series change branch a frame or a control period apart, and a pointwise
        difference of ~200 deg there measures timing, not the model.
    stale_after_s, stale_periods : float
        A series is stale at a sample when its last message is older than
        ``max(stale_after_s, stale_periods x its median message interval)`` (s; > 0).
    field_tolerance_deg : float
        The series agree on the field when the field of each posture message is within
        this of the field at the sample (and within 2 % in magnitude), deg (> 0).
    snap_settle_s, snap_max_slope : float
        A jump is a snap only while |H| held for ``snap_settle_s`` before it, and when it
        is larger than ``snap_max_slope`` times the change of phi over it.
    robot : str
        The name of the robot ``predict`` models (shown with the prediction).

    Raises
    ------
    BagInputError
        Bad option, or ``predict`` returned the wrong shape.
    """
    if predict_on not in ("field", "samples"):
        raise BagInputError(f"predict_on must be 'field' or 'samples', got {predict_on!r}")
    if not 0.0 < full_field_fraction <= 1.0:
        raise BagInputError(f"full_field_fraction must be in (0, 1], got {full_field_fraction!r}")
    threshold = math.radians(
        _check_option("snap_threshold_deg", snap_threshold_deg, low=0, low_open=True)
    )
    window_ns = int(_check_option("transition_window_s", transition_window_s, low=0) * 1e9)
    after_s = _check_option("stale_after_s", stale_after_s, low=0, low_open=True)
    periods = _check_option("stale_periods", stale_periods, low=0, low_open=True)
    _check_option("field_tolerance_deg", field_tolerance_deg, low=0, low_open=True)
    settle_ns = int(_check_option("snap_settle_s", snap_settle_s, low=0) * 1e9)
    max_slope = _check_option("snap_max_slope", snap_max_slope, low=0)
    notes: list[str] = []
    if predict is not None:
        predicted, source = _recompute(run, predict, predict_on), "recomputed"
    else:
        predicted = np.array(run.predicted)
        source = "recorded" if run.has_prediction else "none"
    series = {
        ROW_PREDICTION: predicted,
        ROW_TRUTH: np.array(run.true),
        ROW_MEASUREMENT: np.array(run.measured),
    }
    rows = [ROW_PREDICTION] + ([ROW_TRUTH] if run.has_truth else []) + [ROW_MEASUREMENT]
    present = {row: series[row] for row in rows}
    stale_mask, stale = _stale_rows(run, present, source, after_s=after_s, periods=periods)
    fresh = {row: ~stale_mask[row] for row in rows}
    # the first series with a value is the reference; the measurement if none has one
    candidates = (
        ("measurement", ROW_MEASUREMENT),
        ("truth", ROW_TRUTH),
        ("prediction", ROW_PREDICTION),
    )
    reference, ref_row = next(
        ((name, r) for name, r in candidates if np.isfinite(series[r]).any()),
        ("measurement", ROW_MEASUREMENT),
    )
    ref = np.where(fresh.get(ref_row, True), series[ref_row], np.nan)
    phi = np.array(run.field_direction)
    # a posture needs a value of every row and a fresh reference; a row that is stale
    # there gets a "stale" cell (a dead predictor must not move the measured extremes)
    complete = np.asarray(fresh.get(ref_row, np.ones(run.n, dtype=bool))).copy()
    for values in present.values():
        if np.isfinite(values).any():
            complete &= np.isfinite(values)
    spread = _disagreement(run, present, source, fresh)
    tol = math.radians(field_tolerance_deg)
    index = _postures(run, ref, complete, spread, full_field_fraction, tol, notes)
    idx = np.array(index)
    have = idx >= 0
    spread_post = np.full(5, np.nan)
    spread_post[have] = np.degrees(spread[idx[have]])
    for name, k, value in zip(POSTURES, index, spread_post, strict=True):
        if k >= 0 and not value <= field_tolerance_deg:
            shown = "a different |H|" if math.isinf(value) else f"{value:.1f} deg apart"
            notes.append(
                f"{name}: the series are {shown} on the field at this sample (one lags the "
                "field; no sample nearby agrees better)"
            )

    def at(values: FloatArray) -> FloatArray:
        out = np.full(5, np.nan)
        out[have] = np.degrees(values[idx[have]])
        return out

    table: dict[str, FloatArray] = {}
    table_stale: dict[str, tuple[bool, ...]] = {}
    for row in rows:
        cells = at(np.where(fresh[row], series[row], np.nan))
        flags = tuple(bool(k >= 0 and stale_mask[row][k]) for k in index)
        table[row], table_stale[row] = _frozen(cells), flags
    magnitude = np.asarray(run.field_magnitude)
    t_all = np.asarray(run.t_ns, dtype=np.int64)
    steady = np.ones(t_all.size, dtype=bool)
    jump_options = {
        "threshold_rad": threshold,
        "magnitude": magnitude,
        "magnitude_tolerance": 0.02,
        "max_slope": max_slope,
        "settle_ns": settle_ns,
    }
    for row in rows:
        values = np.where(fresh[row], series[row], np.nan)
        if np.isfinite(values).sum() >= 2:
            found, _ = _jumps(t_all, phi, values, **jump_options)  # type: ignore[arg-type]
            for sn in found:
                steady &= np.abs(t_all - sn.t_ns) > window_ns
    errors, sweep, sweep_all = {}, {}, {}
    for name, a, b in PAIRS:
        if a in table and b in table:
            errors[name] = _frozen(table[a] - table[b])
            both = fresh[a] & fresh[b]
            sweep[name] = _rms_max(series[a][both & steady], series[b][both & steady])
            sweep_all[name] = _rms_max(series[a][both], series[b][both])
    t_post = np.full(5, -1, dtype=np.int64)
    t_post[have] = t_all[idx[have]]
    phi_post = np.full(5, np.nan)
    phi_post[have] = np.degrees(phi[idx[have]])
    snaps, jumps = _jumps(t_all, phi, ref, **jump_options)  # type: ignore[arg-type]
    for jump in jumps:
        notes.append(
            f"a jump of {math.degrees(jump.jump_rad):.1f} deg at phi "
            f"{math.degrees(jump.phi_before_rad):.1f} -> {math.degrees(jump.phi_after_rad):.1f} "
            "deg is not counted as a snap (while |H| changes, or no larger than the continuous "
            "response could travel over that change of phi)"
        )
    notes.extend(report.describe() for report in stale.values())
    if run.lost_messages:
        notes.append(f"{run.lost_messages} messages were lost in damaged parts of the bag")
    return Comparison(
        postures=POSTURES,
        posture_index=tuple(index),
        posture_t_ns=_frozen(t_post, np.int64),
        posture_phi_deg=_frozen(phi_post),
        table_deg=MappingProxyType(table),
        errors_deg=MappingProxyType(errors),
        sweep=MappingProxyType(sweep),
        snaps=snaps,
        predicted=_frozen(predicted),
        prediction_source=source,
        extreme_reference=reference,
        snap_threshold_deg=float(snap_threshold_deg),
        n_samples=run.n,
        notes=tuple(notes),
        sweep_all=MappingProxyType(sweep_all),
        transition_samples=int(np.sum(~steady)),
        transition_window_s=float(transition_window_s),
        stale=MappingProxyType(stale),
        stale_mask=MappingProxyType({row: _frozen(m, bool) for row, m in stale_mask.items()}),
        table_stale=MappingProxyType(table_stale),
        jumps=jumps,
        robot=robot,
        posture_field_spread_deg=_frozen(spread_post),
    )


def robot_predictor(robot: Any) -> Predictor:
    """``predict(magnitudes, directions) -> tips`` of a robot (A/m, rad in; rad out).

    The model's answer to a field history: the branch predictor on the robot's cached
    branch table.

    Parameters
    ----------
    robot : amscr_ros.model.Robot
    """
    from amscr_ros.model.branches import BranchPredictor, load_or_build_table

    def predict(mags: FloatArray, dirs: FloatArray) -> FloatArray:
        pred = BranchPredictor(robot, table=load_or_build_table(robot))
        return np.array(
            [pred.update(float(d), float(m)).tip_rad for m, d in zip(mags, dirs, strict=True)]
        )

    return predict


def compare_with_robot(run: Run, robot: Any, **options: Any) -> Comparison:
    """:func:`compare` with the predictions of ``robot`` recomputed from the recorded field.

    The model follows the recorded field history (so it takes the branch the run took);
    ``options`` are those of :func:`compare` (but ``predict``).

    Parameters
    ----------
    run : Run
    robot : amscr_ros.model.Robot
        E.g. from :func:`amscr_ros.rig.robot_config.load_robot` of a fitted robot file.
    """
    if "predict" in options:
        raise BagInputError("compare_with_robot makes the predictions; do not pass predict")
    name = str(getattr(robot, "name", "") or "")
    return compare(run, predict=robot_predictor(robot), robot=name, **options)


# --------------------------------------------------------------------------- output


def _cells(values: FloatArray, width: int, stale: tuple[bool, ...] = ()) -> str:
    flags = stale or (False,) * len(values)
    return "".join(
        f"{'stale':>{width}}"
        if flag
        else f"{'n/a':>{width}}"
        if not np.isfinite(v)
        else f"{v:>{width}.1f}"
        for v, flag in zip(values, flags, strict=True)
    )


def format_table(comparison: Comparison) -> str:
    """The comparison as a fixed-width text table.

    Deg, one decimal; ``n/a`` = unknown, ``stale`` = the series had no fresh value there.
    """
    label = 32
    width = 10
    c = comparison
    lines = [
        f"{'tip angle (deg)':<{label}}" + "".join(f"{p:>{width}}" for p in c.postures),
        f"{'field direction phi (deg)':<{label}}" + _cells(c.posture_phi_deg, width),
        f"{'  series apart on phi (deg)':<{label}}" + _cells(c.posture_field_spread_deg, width),
        "-" * (label + width * len(c.postures)),
    ]
    for name, values in c.table_deg.items():
        shown = f"{name} ({c.robot})" if name == ROW_PREDICTION and c.robot else name
        lines.append(f"{shown:<{label}}" + _cells(values, width, c.table_stale.get(name, ())))
    if c.errors_deg:
        lines.append("-" * (label + width * len(c.postures)))
        for name, values in c.errors_deg.items():
            lines.append(f"{'error ' + name:<{label}}" + _cells(values, width))
    lines.append("")
    stale_rows = [r for r, rep in c.stale.items() if rep.samples]
    stale_text = (
        f"; stale samples of {', '.join(stale_rows)} left out (see the notes)"
        if stale_rows
        else ""
    )
    lines.append(
        f"over the sweep ({c.n_samples} samples; prediction {c.prediction_source}; "
        f"extremes from the {c.extreme_reference}; {c.transition_samples} samples within "
        f"{c.transition_window_s:g} s of a snap left out, all samples in brackets"
        f"{stale_text}):"
    )
    for name, stats in c.sweep.items():
        rms = "n/a" if not math.isfinite(stats.rms_deg) else f"{stats.rms_deg:.1f}"
        peak = "n/a" if not math.isfinite(stats.max_deg) else f"{stats.max_deg:.1f}"
        full = c.sweep_all.get(name)
        extra = (
            ""
            if full is None or not math.isfinite(full.rms_deg)
            else (f"   [RMS {full.rms_deg:.1f}, max {full.max_deg:.1f}]")
        )
        lines.append(f"  {name:<28} RMS {rms:>6} deg   max {peak:>6} deg   (n = {stats.n}){extra}")
    lines.append(f"snaps (jumps > {c.snap_threshold_deg:.1f} deg): {len(c.snaps)}")
    for snap in c.snaps:
        lines.append(
            f"  phi {math.degrees(snap.phi_before_rad):7.1f} -> "
            f"{math.degrees(snap.phi_after_rad):7.1f} deg: tip "
            f"{math.degrees(snap.tip_before_rad):7.1f} -> "
            f"{math.degrees(snap.tip_after_rad):7.1f} deg"
        )
    lines.extend(f"note: {note}" for note in c.notes)
    return "\n".join(lines)


def plot_hysteresis(
    run: Run, comparison: Comparison, out_png: Path | str, *, title: str | None = None
) -> Path:
    """Plot tip angle against field direction (deg): the hysteresis loop with its snaps.

    Measured points are coloured by sweep direction (phi increasing / decreasing), the
    prediction is a line and the truth a dashed line; each snap is an arrow from the tip
    angle before to the one after. Uses matplotlib's Agg canvas (no display, no pyplot
    state).

    Returns
    -------
    Path
        ``out_png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_png)
    phi = np.degrees(np.asarray(run.field_direction))
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    dphi = np.diff(phi, prepend=phi[:1]) if phi.size else phi
    if phi.size > 1:
        dphi[0] = dphi[1]
    stale = comparison.stale_mask
    measured = np.degrees(np.asarray(run.measured))
    measured = np.where(stale.get(ROW_MEASUREMENT, np.zeros(phi.size, bool)), np.nan, measured)
    for mask, colour, label in (
        (dphi > 0, "tab:blue", "measured, phi increasing"),
        (dphi < 0, "tab:red", "measured, phi decreasing"),
        (dphi == 0, "0.5", "measured, phi fixed"),
    ):
        mask = mask & np.isfinite(measured)
        if mask.any():
            ax.scatter(
                phi[mask],
                measured[mask],
                s=7,
                color=colour,
                alpha=0.6,
                lw=0,
                label=label,
                zorder=2,
            )
    predicted = np.degrees(np.asarray(comparison.predicted))
    true = np.degrees(np.asarray(run.true))
    model = f"prediction ({comparison.prediction_source}"
    model += f", {comparison.robot})" if comparison.robot else ")"
    for values, row, style, colour, label in (
        (predicted, ROW_PREDICTION, "-", "k", model),
        (true, ROW_TRUTH, "--", "tab:green", "simulated truth"),
    ):
        if not np.isfinite(values).any():
            continue
        held = np.asarray(stale.get(row, np.zeros(phi.size, bool)))
        ax.plot(
            phi, np.where(held, np.nan, values), style, color=colour, lw=1.0, label=label, zorder=3
        )
        if held.any():
            report = comparison.stale.get(row)
            limit = f" > {report.limit_s:.2g} s" if report else ""
            ax.plot(
                phi,
                np.where(held, values, np.nan),
                ":",
                color="0.6",
                lw=1.0,
                label=f"{label.split(' (')[0]}: stale, held{limit} (left out)",
                zorder=2,
            )
    ref_row = {"measurement": ROW_MEASUREMENT, "truth": ROW_TRUTH, "prediction": ROW_PREDICTION}[
        comparison.extreme_reference
    ]
    if comparison.stale:
        ax.text(
            0.01,
            0.01,
            "stale: " + "; ".join(sorted(comparison.stale)),
            transform=ax.transAxes,
            fontsize=8,
            color="tab:red",
            va="bottom",
        )
    # arrows along the reference curve show the sweep direction
    ref = {"measurement": measured, "truth": true, "prediction": predicted}[
        comparison.extreme_reference
    ]
    ref = np.where(stale.get(ref_row, np.zeros(phi.size, bool)), np.nan, ref)
    finite = np.flatnonzero(np.isfinite(ref) & np.isfinite(phi))
    step = max(4, finite.size // 14)
    for pos in range(step, finite.size, step):
        span = finite[pos - 3 : pos + 1]
        if np.all(np.abs(np.diff(ref[span])) < comparison.snap_threshold_deg):
            j, k = span[0], span[-1]
            ax.annotate(
                "",
                xy=(phi[k], ref[k]),
                xytext=(phi[j], ref[j]),
                arrowprops={"arrowstyle": "->", "color": "0.3", "lw": 1.0},
            )
    for n, snap in enumerate(comparison.snaps):
        x0, x1 = math.degrees(snap.phi_before_rad), math.degrees(snap.phi_after_rad)
        y0, y1 = math.degrees(snap.tip_before_rad), math.degrees(snap.tip_after_rad)
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops={"arrowstyle": "-|>", "color": "tab:orange", "lw": 1.5},
        )
        ax.plot(
            [x0],
            [y0],
            "o",
            mfc="none",
            mec="tab:orange",
            ms=8,
            label="snap" if n == 0 else None,
            zorder=4,
        )
    for k, name in zip(comparison.posture_index, comparison.postures, strict=True):
        if k >= 0 and np.isfinite(ref[k]):
            ax.annotate(
                name.replace("theta_", "θ"),
                (phi[k], ref[k]),
                textcoords="offset points",
                xytext=(4, 6),
                fontsize=8,
            )
    ax.set_xlabel("field direction φ (deg)")
    ax.set_ylabel("tip angle θ_tip (deg)")
    ax.set_title(title or f"hysteresis: {run.path.name}")
    ax.grid(True, alpha=0.3)
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    fig.savefig(out, dpi=110)
    return out
