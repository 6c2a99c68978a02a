"""Replay a recorded experiment against predictions (rig.md, "Offline comparison").

:func:`load_run` reads a bag (no ROS) into aligned numpy arrays, :func:`compare` builds
the five-posture table in the layout of the calibration table of model.md plus RMS and
maximum errors over the sweep and the snaps, :func:`format_table` prints it and
:func:`plot_hysteresis` draws tip angle against field direction.

Alignment
---------
Times are the header stamps of the messages (the time the data belong to: a tip
measurement carries the stamp of its camera frame), or the bag's log times with
``clock="log"``; a zero stamp falls back to the log time. The *sample times* are the
times of the valid tracker measurements (``/tracker/tip`` with ``valid`` set); when the
bag has none, those of the true posture, then of the predicted posture, then of the field.
Every other series is sampled at these times by zero-order hold: the latest value at or
before each sample time (:func:`zoh`; NaN before a series' first message). So a
prediction or a field published slightly after a frame is not used for that frame.

The field comes from ``/field/applied`` (what the coils produced), or from
``/field/request`` when the bag has no applied field.

The five postures (model.md leaves 2 and 4 open; our choice)
------------------------------------------------------------
All rows of the table are read at the same five samples:

- theta_1 / theta_5: the samples where the *reference* tip angle is most negative / most
  positive over the run. The reference is the measurement; the true posture if nothing
  was measured; the prediction if neither exists;
- theta_3: the start of the sweep (model.md: phi = 0), i.e. the first sample at which the
  field magnitude has reached ``full_field_fraction`` (default 99 %) of its maximum, so
  the ramp-up of the coils is skipped;
- theta_2 / theta_4: the first visit of phi = -90 deg / +90 deg after the start, i.e. the
  first sample at or after theta_3 with phi <= -90 deg / phi >= +90 deg (a sweep sampled
  on a grid that skips the exact value takes the first sample beyond it). NaN when the
  sweep never gets there.

Errors are row differences in deg, per posture and over the sweep (RMS and maximum of
the absolute difference over every sample where both series are finite).

A snap is a jump of more than ``snap_threshold_deg`` (default 20 deg) between consecutive
valid measurements.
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
    t_ns: NDArray[Any], phi: FloatArray, tip: FloatArray, *, threshold_rad: float
) -> tuple[Snap, ...]:
    """Jumps of ``tip`` larger than ``threshold_rad`` between consecutive finite samples.

    Parameters
    ----------
    t_ns, phi, tip : arrays, shape (m,)
        Sample times (ns), field direction (rad), tip angle (rad; NaN samples are skipped).
    threshold_rad : float
        > 0.
    """
    if not (threshold_rad > 0 and math.isfinite(threshold_rad)):
        raise BagInputError(f"snap threshold must be finite and > 0, got {threshold_rad!r}")
    tip = np.asarray(tip, dtype=np.float64)
    valid = np.flatnonzero(np.isfinite(tip))
    if valid.size < 2:
        return ()
    jumps = np.diff(tip[valid])
    snaps = []
    for k in np.flatnonzero(np.abs(jumps) > threshold_rad):
        before, after = int(valid[k]), int(valid[k + 1])
        snaps.append(
            Snap(
                after,
                int(t_ns[after]),
                float(phi[before]),
                float(phi[after]),
                float(tip[before]),
                float(tip[after]),
            )
        )
    return tuple(snaps)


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
    recorded series with their own times. Angles in rad, field in A/m, times in ns. All
    arrays are read-only.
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


def load_run(
    path: Path | str, *, clock: Literal["header", "log"] = "header", allow_partial: bool = False
) -> Run:
    """Read a bag into a :class:`Run` (see the module docstring for the alignment).

    Parameters
    ----------
    path : path
        Bag folder or ``.mcap`` file.
    clock : {"header", "log"}
        Time of each message: its header stamp (default) or its log time in the bag.
    allow_partial : bool
        Passed to :func:`amscr_ros.bags.reader.open_bag`.

    Raises
    ------
    BagReadError
        Unreadable bag, or a bag with none of the series (no tip, posture or field topic).
    BagInputError
        Unknown ``clock``.
    """
    from amscr_ros.bags.reader import open_bag
    from amscr_ros.bags.types import stamp_ns

    if clock not in ("header", "log"):
        raise BagInputError(f"clock must be 'header' or 'log', got {clock!r}")
    bag = open_bag(path, allow_partial=allow_partial)
    field_topic = (
        T.FIELD_APPLIED
        if bag.count(T.FIELD_APPLIED)
        else T.FIELD_REQUEST
        if bag.count(T.FIELD_REQUEST)
        else None
    )
    wanted = [T.TRACKER_TIP, T.PREDICTED_POSTURE, T.TRUE_POSTURE, T.EXPERIMENT_EVENTS]
    if field_topic:
        wanted.append(field_topic)
    series: dict[str, list[tuple[int, float, float]]] = {name: [] for name in wanted}
    events = []
    invalid = 0
    for topic, log_ns, msg in bag.messages(wanted):
        t = stamp_ns(msg) if clock == "header" else log_ns
        if t == 0:
            t = log_ns
        if topic == T.TRACKER_TIP:
            if not msg.valid:
                invalid += 1
                continue
            series[topic].append((t, float(msg.tip_angle_rad), 0.0))
        elif topic in (T.PREDICTED_POSTURE, T.TRUE_POSTURE):
            series[topic].append((t, float(msg.tip_angle_rad), 0.0))
        elif topic == field_topic:
            series[topic].append((t, float(msg.magnitude_a_per_m), float(msg.direction_rad)))
        elif topic == T.EXPERIMENT_EVENTS:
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

    def arrays(topic: str | None) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        rows = sorted(series.get(topic, []), key=lambda r: r[0]) if topic else []
        data = np.array(rows, dtype=np.float64).reshape(-1, 3)
        times = np.array([r[0] for r in rows], dtype=np.int64)
        return times, data[:, 1], data[:, 2]

    meas_t, meas, _ = arrays(T.TRACKER_TIP)
    pred_t, pred, _ = arrays(T.PREDICTED_POSTURE)
    true_t, true, _ = arrays(T.TRUE_POSTURE)
    field_t, field_mag, field_dir = arrays(field_topic)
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
    )


# --------------------------------------------------------------------------- comparing


@dataclass(frozen=True)
class ErrorStats:
    """Error of one pair of series over the sweep, deg."""

    rms_deg: float
    max_deg: float
    n: int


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
        bag has the true posture), measurement (tracker). NaN where unknown.
    errors_deg : Mapping[str, ndarray (5,)]
        Per-posture differences of :data:`PAIRS` whose rows are present.
    sweep : Mapping[str, ErrorStats]
        RMS and maximum absolute error over the sweep, per pair, leaving out the samples
        within ``transition_window_s`` of a snap (``transition_samples`` of them).
    sweep_all : Mapping[str, ErrorStats]
        The same over every sample.
    snaps : tuple of Snap
        Snaps in the measured series (of the reference series when nothing was measured).
    predicted : ndarray (m,)
        The prediction compared (recorded or recomputed), rad, at the sample times.
    prediction_source : {"recorded", "recomputed", "none"}
    extreme_reference : {"measurement", "truth", "prediction"}
        Series whose extremes define theta_1 and theta_5.
    snap_threshold_deg : float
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


def compare(
    run: Run,
    *,
    predict: Predictor | None = None,
    predict_on: Literal["field", "samples"] = "field",
    snap_threshold_deg: float = 20.0,
    full_field_fraction: float = 0.99,
    transition_window_s: float = 0.1,
) -> Comparison:
    """Compare predictions with measurements (and the truth) of a run.

    Parameters
    ----------
    run : Run
    predict : callable, optional
        ``predict(magnitude_a_per_m, direction_rad) -> tip_rad``: arrays of shape (k,) in
        time order in, predicted tip angles (rad, shape (k,)) out; the model follows the
        field history, so it is given the whole recorded field. Without it the recorded
        predictions (``/predictor/posture``) are used.
    predict_on : {"field", "samples"}
        Give ``predict`` every recorded field message (default; its output is then
        sampled at the sample times by zero-order hold) or only the field at the samples.
    snap_threshold_deg : float
        A jump larger than this between consecutive measurements is a snap, deg (> 0).
    full_field_fraction : float
        In (0, 1]: the sweep starts (theta_3) at the first sample whose field magnitude
        reaches this fraction of the maximum and where every series present has a value.
    transition_window_s : float
        Samples this close (s) to a snap of any compared series are left out of the RMS
        and maximum over the sweep (``sweep``; ``sweep_all`` keeps every sample): during
        a snap the series change branch a frame or a control period apart, and a
        pointwise difference of ~200 deg there measures timing, not the model.

    Raises
    ------
    BagInputError
        Bad option, or ``predict`` returned the wrong shape.
    """
    if predict_on not in ("field", "samples"):
        raise BagInputError(f"predict_on must be 'field' or 'samples', got {predict_on!r}")
    if not 0.0 < full_field_fraction <= 1.0:
        raise BagInputError(f"full_field_fraction must be in (0, 1], got {full_field_fraction!r}")
    threshold = math.radians(float(snap_threshold_deg))
    notes = []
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
    # the first series with a value is the reference; the measurement if none has one
    candidates = (
        ("measurement", ROW_MEASUREMENT),
        ("truth", ROW_TRUTH),
        ("prediction", ROW_PREDICTION),
    )
    reference, row = next(
        ((name, r) for name, r in candidates if np.isfinite(series[r]).any()),
        ("measurement", ROW_MEASUREMENT),
    )
    ref = series[row]
    phi = np.array(run.field_direction)

    index = [-1] * 5
    if np.isfinite(ref).any():
        index[0] = int(np.nanargmin(ref))
        index[4] = int(np.nanargmax(ref))
    magnitude = np.array(run.field_magnitude)
    if np.isfinite(magnitude).any():
        full = magnitude >= full_field_fraction * np.nanmax(magnitude)
        # the first full-field sample where every series present has a value (a topic
        # whose first message arrives a frame later would otherwise leave theta_3 empty)
        for values in series.values():
            if np.isfinite(values).any():
                full_and = full & np.isfinite(values)
                if full_and.any():
                    full = full_and
        start = int(np.argmax(full))
    else:
        start = 0
        notes.append("no field recorded: theta_3 is the first sample, theta_2/4 unknown")
    if run.n:
        index[2] = start
        for column, target in ((1, -math.pi / 2), (3, math.pi / 2)):
            reached = (phi[start:] <= target) if target < 0 else (phi[start:] >= target)
            if reached.any():
                index[column] = start + int(np.argmax(reached))
    idx = np.array(index)
    have = idx >= 0

    def at(values: FloatArray) -> FloatArray:
        out = np.full(5, np.nan)
        out[have] = np.degrees(values[idx[have]])
        return out

    rows = [ROW_PREDICTION] + ([ROW_TRUTH] if run.has_truth else []) + [ROW_MEASUREMENT]
    table = {name: _frozen(at(series[name])) for name in rows}
    if not (transition_window_s >= 0 and math.isfinite(transition_window_s)):
        raise BagInputError(
            f"transition_window_s must be finite and >= 0, got {transition_window_s!r}"
        )
    t_all = np.asarray(run.t_ns, dtype=np.int64)
    steady = np.ones(t_all.size, dtype=bool)
    window_ns = int(transition_window_s * 1e9)
    for values in series.values():
        if np.isfinite(values).sum() >= 2:
            for sn in detect_snaps(run.t_ns, phi, values, threshold_rad=threshold):
                steady &= np.abs(t_all - sn.t_ns) > window_ns
    errors = {}
    sweep = {}
    sweep_all = {}
    for name, a, b in PAIRS:
        if a in table and b in table:
            errors[name] = _frozen(table[a] - table[b])
            sweep[name] = _rms_max(series[a][steady], series[b][steady])
            sweep_all[name] = _rms_max(series[a], series[b])
    t_post = np.full(5, -1, dtype=np.int64)
    t_post[have] = np.asarray(run.t_ns)[idx[have]]
    phi_post = np.full(5, np.nan)
    phi_post[have] = np.degrees(phi[idx[have]])
    snaps = detect_snaps(run.t_ns, phi, ref, threshold_rad=threshold)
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
    )


# --------------------------------------------------------------------------- output


def _cells(values: FloatArray, width: int) -> str:
    return "".join(
        f"{'n/a':>{width}}" if not np.isfinite(v) else f"{v:>{width}.1f}" for v in values
    )


def format_table(comparison: Comparison) -> str:
    """The comparison as a fixed-width text table (deg, one decimal; ``n/a`` = unknown)."""
    label = 32
    width = 10
    c = comparison
    lines = [
        f"{'tip angle (deg)':<{label}}" + "".join(f"{p:>{width}}" for p in c.postures),
        f"{'field direction phi (deg)':<{label}}" + _cells(c.posture_phi_deg, width),
        "-" * (label + width * len(c.postures)),
    ]
    for name, values in c.table_deg.items():
        lines.append(f"{name:<{label}}" + _cells(values, width))
    if c.errors_deg:
        lines.append("-" * (label + width * len(c.postures)))
        for name, values in c.errors_deg.items():
            lines.append(f"{'error ' + name:<{label}}" + _cells(values, width))
    lines.append("")
    lines.append(
        f"over the sweep ({c.n_samples} samples; prediction {c.prediction_source}; "
        f"extremes from the {c.extreme_reference}; {c.transition_samples} samples within "
        f"{c.transition_window_s:g} s of a snap left out, all samples in brackets):"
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
    measured = np.degrees(np.asarray(run.measured))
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
    if np.isfinite(predicted).any():
        ax.plot(
            phi,
            predicted,
            "-",
            color="k",
            lw=1.0,
            label=f"prediction ({comparison.prediction_source})",
            zorder=3,
        )
    true = np.degrees(np.asarray(run.true))
    if np.isfinite(true).any():
        ax.plot(phi, true, "--", color="tab:green", lw=1.0, label="simulated truth", zorder=3)
    # arrows along the reference curve show the sweep direction
    ref = {"measurement": measured, "truth": true, "prediction": predicted}[
        comparison.extreme_reference
    ]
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
