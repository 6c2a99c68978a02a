"""What a fit reads of a recorded run: samples, the field history, snaps, windows, blocks.

:func:`prepare_run` turns a :class:`~amscr_ros.bags.replay.Run` (the aligned arrays of a
bag, :func:`~amscr_ros.bags.replay.load_run`) into a :class:`RunData`:

- the *samples* are the run's valid tip measurements (the camera frames), from the first
  one with a recorded field on; the field at a sample is the recorded field series
  (``/field/applied``, else ``/field/request``) interpolated linearly at the sample time
  minus the fitted delay (:meth:`RunData.field_at`);
- a sample is *transient* when the recorded field changes faster than a sweep does
  (a ``set`` step ramping through the coil driver's lag: the model is quasi-static and the
  camera's instant is not the field's); transients are not fitted;
- a *measured snap* is a jump of the tip angle (absolute: unwrapped along the rod) larger
  than ``snap_threshold_deg`` between consecutive samples while the field is steady (the
  field ramping up is not a snap); the fold lies between the two samples, so its time is
  observed as their midpoint with the standard deviation of a uniform distribution over
  the gap (``gap / sqrt(12)``);
- *blocks* cut each run into pieces of about ``block_deg`` of field travel (or
  ``block_s``) for the bootstrap over sweep segments.

A bag may name its robot in its metadata (``custom_data``: ``robot`` = the name or path the
rig was given, ``robot_yaml`` = the robot file's text); :func:`bag_robot` reads it back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.bags import topics as T
from amscr_ros.errors import AmscrError
from amscr_ros.fit.errors import FitInputError
from amscr_ros.model import Robot

Array = NDArray[np.float64]

ROBOT_NAME_KEY = "robot"
"""``custom_data`` key of a bag: the robot name or file the rig was started with."""
ROBOT_YAML_KEY = "robot_yaml"
"""``custom_data`` key of a bag: the text of the robot file (YAML, config/robots schema)."""

MIN_SAMPLES = 10
"""A run needs at least this many usable samples to be fitted."""


@dataclass(frozen=True)
class DataOptions:
    """How a run is read for a fit.

    Attributes
    ----------
    snap_threshold_deg : float
        A jump of the measured tip angle larger than this between consecutive samples is
        a snap, deg (> 0).
    transient_deg_per_s : float
        A sample whose recorded field direction changed faster than this since the
        previous sample is transient, deg/s (> 0).
    transient_field_per_s : float
        Likewise for the magnitude, as a fraction of the largest recorded |H| per s (> 0).
    block_deg, block_s : float
        Bootstrap blocks: a new block after this much field-direction travel (deg) or
        time (s).
    """

    snap_threshold_deg: float = 20.0
    transient_deg_per_s: float = 180.0
    transient_field_per_s: float = 1.0
    block_deg: float = 30.0
    block_s: float = 1.5

    def __post_init__(self) -> None:
        for name in (
            "snap_threshold_deg",
            "transient_deg_per_s",
            "transient_field_per_s",
            "block_deg",
            "block_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise FitInputError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class MeasuredSnap:
    """A jump of the measured tip angle between samples ``before`` and ``after``.

    Attributes
    ----------
    before, after : int
        Sample indices (into :attr:`RunData.t_s`).
    t_s : float
        Observed time of the fold: the midpoint of the two samples, s.
    sd_s : float
        Its standard deviation, ``(t_after - t_before) / sqrt(12)``, s.
    phi_before_rad, phi_after_rad : float
        Recorded field direction at the two samples.
    tip_before_rad, tip_after_rad : float
        Measured tip angle before the jump and at the end of the swing.
    settled : int
        First sample after the swing where the tip moves as slowly as elsewhere again.
    """

    before: int
    after: int
    t_s: float
    sd_s: float
    phi_before_rad: float
    phi_after_rad: float
    tip_before_rad: float
    tip_after_rad: float
    settled: int = -1

    @property
    def sign(self) -> int:
        """+1 for a jump to a larger tip angle, -1 otherwise."""
        return 1 if self.tip_after_rad > self.tip_before_rad else -1

    @property
    def phi_rad(self) -> float:
        """Recorded field direction at the observed fold (midpoint of the two samples)."""
        return 0.5 * (self.phi_before_rad + self.phi_after_rad)


@dataclass(frozen=True, eq=False)
class RunData:
    """One run as the fit reads it (arrays read-only; times in s from the first sample).

    Attributes
    ----------
    name : str
        The bag's name (for messages).
    path : Path
    t_s : (K,) array
        Sample times.
    measured : (K,) array
        Measured tip angle, rad.
    phi_rec, mag_rec : (K,) arrays
        Recorded field at the sample times (no delay), rad and A/m.
    transient : (K,) bool array
        The field changed faster than a sweep at the sample.
    snaps : tuple of MeasuredSnap
    blocks : (K,) int array
        Bootstrap block of each sample (0, 1, ... within the run).
    field_t_s, field_phi, field_mag : arrays
        The recorded field series (all its messages), s, rad, A/m.
    field_source : str
        Topic of the field (``/field/applied`` or ``/field/request``).
    dropped_before_field : int
        Samples before the first field message (not fitted).
    recorded_prediction : (K,) array
        The bag's own predictions at the samples (NaN where none), rad.
    robot_name, robot_yaml : str
        What the bag's metadata says of its robot (empty when nothing).
    """

    name: str
    path: Path
    t_s: Array
    measured: Array
    phi_rec: Array
    mag_rec: Array
    transient: NDArray[np.bool_]
    snaps: tuple[MeasuredSnap, ...]
    blocks: NDArray[np.int64]
    field_t_s: Array
    field_phi: Array
    field_mag: Array
    field_source: str
    dropped_before_field: int = 0
    recorded_prediction: Array | None = None
    robot_name: str = ""
    robot_yaml: str = ""

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_s.size)

    def field_at(self, delay_s: float = 0.0) -> tuple[Array, Array, Array, Array]:
        """Recorded field at ``t_s - delay_s``: direction, magnitude and their rates.

        Linear interpolation of the recorded series (held at its ends); the rates are the
        slopes of the interval each time falls in (rad/s, A/m/s).

        Returns
        -------
        phi, mag, dphi_dt, dmag_dt : (K,) arrays
        """
        t = self.t_s - float(delay_s)
        ft = self.field_t_s
        phi = np.interp(t, ft, self.field_phi)
        mag = np.interp(t, ft, self.field_mag)
        if ft.size < 2:
            return phi, mag, np.zeros_like(t), np.zeros_like(t)
        k = np.clip(np.searchsorted(ft, t, side="right") - 1, 0, ft.size - 2)
        dt = ft[k + 1] - ft[k]
        inside = (t >= ft[0]) & (t <= ft[-1]) & (dt > 0)
        safe = np.where(dt > 0, dt, 1.0)
        dphi = np.where(inside, (self.field_phi[k + 1] - self.field_phi[k]) / safe, 0.0)
        dmag = np.where(inside, (self.field_mag[k + 1] - self.field_mag[k]) / safe, 0.0)
        return phi, mag, dphi, dmag


def _frozen(values: Any, dtype: Any = np.float64) -> NDArray[Any]:
    arr = np.array(values, dtype=dtype)
    arr.setflags(write=False)
    return arr


def bag_metadata(path: Path | str) -> Mapping[str, str]:
    """The ``custom_data`` of a bag's metadata (empty when it has none or is unreadable)."""
    from amscr_ros.bags.reader import open_bag

    try:
        return dict(open_bag(path, allow_partial=True).custom_data)
    except AmscrError:
        return {}


def detect_measured_snaps(
    t_s: Array,
    phi: Array,
    tip: Array,
    transient: NDArray[np.bool_],
    *,
    threshold_rad: float,
) -> tuple[MeasuredSnap, ...]:
    """Jumps of the tip angle larger than ``threshold_rad`` where the field is steady.

    Consecutive jumps of one sign are one snap (a rod that swings over several frames,
    as a viscous one does); the fold lies in the first jump's gap. After the swing the
    snap lasts until the frame-to-frame change falls back to three times the run's
    median (at least 2 deg): :attr:`MeasuredSnap.settled`.

    Parameters
    ----------
    t_s, phi, tip : (K,) arrays
        Sample times (s), recorded field direction and measured tip angle (rad).
    transient : (K,) bool array
        Samples whose field changed fast; a jump into one is not a snap.
    threshold_rad : float
    """
    # the tracker's angle is absolute (integrated along the centreline from the clamp),
    # so a jump is the plain difference: a swing of +218 deg is not one of -142 deg
    jumps = np.diff(tip)
    steady_pair = ~(transient[1:] | transient[:-1])
    over = (np.abs(jumps) > threshold_rad) & steady_pair
    calm = np.abs(jumps[steady_pair & ~over])
    settle = max(3.0 * float(np.median(calm)) if calm.size else 0.0, math.radians(2.0))
    out = []
    k = 0
    while k < jumps.size:
        if not over[k]:
            k += 1
            continue
        sign = np.sign(jumps[k])
        end = k
        while end + 1 < jumps.size and over[end + 1] and np.sign(jumps[end + 1]) == sign:
            end += 1
        b, a, last = k, k + 1, end + 1
        settled = last
        while settled + 1 < tip.size and abs(tip[settled + 1] - tip[settled]) > settle:
            settled += 1
        gap = float(t_s[a] - t_s[b])
        out.append(
            MeasuredSnap(
                b,
                a,
                0.5 * float(t_s[a] + t_s[b]),
                max(gap, 1e-4) / math.sqrt(12.0),
                float(phi[b]),
                float(phi[a]),
                float(tip[b]),
                float(tip[last]),
                settled,
            )
        )
        k = end + 1
    return tuple(out)


def block_index(t_s: Array, phi: Array, *, block_deg: float, block_s: float) -> NDArray[np.int64]:
    """(K,) block of each sample: a new block after ``block_deg`` of travel or ``block_s``."""
    out = np.zeros(t_s.size, dtype=np.int64)
    block, travel, start = 0, 0.0, float(t_s[0]) if t_s.size else 0.0
    limit = math.radians(block_deg)
    for k in range(1, t_s.size):
        travel += abs(float(phi[k] - phi[k - 1]))
        if travel >= limit or t_s[k] - start >= block_s:
            block += 1
            travel, start = 0.0, float(t_s[k])
        out[k] = block
    return out


def prepare_run(
    run: Any,
    *,
    options: DataOptions = DataOptions(),
    metadata: Mapping[str, str] | None = None,
) -> RunData:
    """A :class:`RunData` from a :class:`~amscr_ros.bags.replay.Run`.

    Parameters
    ----------
    run : Run
        The bag's aligned arrays (:func:`amscr_ros.bags.replay.load_run`).
    options : DataOptions
    metadata : mapping, optional
        The bag's ``custom_data`` (default: read from ``run.path``).

    Raises
    ------
    FitInputError
        No tip measurements, no field, or fewer than :data:`MIN_SAMPLES` usable samples.
    """
    name = Path(run.path).name
    if not run.has_measurement or run.sample_source != T.TRACKER_TIP:
        raise FitInputError(
            f"bag {run.path} has no tip measurements (no valid {T.TRACKER_TIP} messages"
            + (f"; {run.invalid_measurements} invalid ones" if run.invalid_measurements else "")
            + "): nothing to fit"
        )
    if run.field_t_ns.size == 0:
        raise FitInputError(
            f"bag {run.path} has no field messages (/field/applied or /field/request): "
            "the model needs the field history"
        )
    t0 = int(run.t_ns[0])
    t_all = (np.asarray(run.t_ns, dtype=np.int64) - t0) * 1e-9
    ft = (np.asarray(run.field_t_ns, dtype=np.int64) - t0) * 1e-9
    order = np.argsort(ft, kind="stable")
    ft = ft[order]
    fphi = np.asarray(run.field_direction_all, dtype=np.float64)[order]
    fmag = np.asarray(run.field_magnitude_all, dtype=np.float64)[order]
    finite = np.isfinite(ft) & np.isfinite(fphi) & np.isfinite(fmag)
    ft, fphi, fmag = ft[finite], fphi[finite], fmag[finite]
    if ft.size == 0:
        raise FitInputError(f"bag {run.path} has no finite field messages")
    measured = np.asarray(run.measured, dtype=np.float64)
    keep = (t_all >= ft[0]) & np.isfinite(measured)
    dropped = int(np.sum(t_all < ft[0]))
    t_s, measured = t_all[keep], measured[keep]
    if t_s.size < MIN_SAMPLES:
        raise FitInputError(
            f"bag {run.path} has {t_s.size} tip measurements while the field is recorded; "
            f"a fit needs at least {MIN_SAMPLES}"
        )
    phi = np.interp(t_s, ft, fphi)
    mag = np.interp(t_s, ft, fmag)
    big = float(np.max(np.abs(fmag))) if fmag.size else 0.0
    dt = np.diff(t_s, prepend=t_s[0] - 1.0)
    dt = np.where(dt > 0, dt, np.inf)
    rate_phi = np.abs(np.diff(phi, prepend=phi[0])) / dt
    rate_mag = np.abs(np.diff(mag, prepend=mag[0])) / dt
    transient = (rate_phi > math.radians(options.transient_deg_per_s)) | (
        rate_mag > options.transient_field_per_s * max(big, 1e-300)
    )
    snaps = detect_measured_snaps(
        t_s, phi, measured, transient, threshold_rad=math.radians(options.snap_threshold_deg)
    )
    blocks = block_index(t_s, phi, block_deg=options.block_deg, block_s=options.block_s)
    meta = dict(bag_metadata(run.path) if metadata is None else metadata)
    pred = np.asarray(run.predicted, dtype=np.float64)[keep] if run.has_prediction else None
    return RunData(
        name=name,
        path=Path(run.path),
        t_s=_frozen(t_s),
        measured=_frozen(measured),
        phi_rec=_frozen(phi),
        mag_rec=_frozen(mag),
        transient=_frozen(transient, bool),
        snaps=snaps,
        blocks=_frozen(blocks, np.int64),
        field_t_s=_frozen(ft),
        field_phi=_frozen(fphi),
        field_mag=_frozen(fmag),
        field_source=str(run.field_source or ""),
        dropped_before_field=dropped,
        recorded_prediction=None if pred is None else _frozen(pred),
        robot_name=str(meta.get(ROBOT_NAME_KEY, "")),
        robot_yaml=str(meta.get(ROBOT_YAML_KEY, "")),
    )


def load_run_data(path: Path | str, *, options: DataOptions = DataOptions()) -> RunData:
    """Read a bag (:func:`amscr_ros.bags.replay.load_run`) and :func:`prepare_run` it.

    Raises
    ------
    FitInputError
        Missing, empty or unreadable bag (the bag tools' message), or see
        :func:`prepare_run`.
    """
    from amscr_ros.bags.replay import load_run

    p = Path(path)
    if not p.exists():
        raise FitInputError(f"bag {p} not found")
    try:
        run = load_run(p, allow_partial=True)
    except AmscrError as err:
        raise FitInputError(str(err)) from err
    return prepare_run(run, options=options)


# ------------------------------------------------------------------- robot identity
def same_robot(a: Robot, b: Robot) -> str | None:
    """None if ``a`` and ``b`` can be the same physical robot, else what differs.

    A fit may change Lambda (M), psi_tip and n; the pattern's shape, the discretization
    and the geometry (E, width, thickness, free length) make the robot.
    """
    diffs = []
    if a.pattern.name != b.pattern.name:
        diffs.append(f"pattern {a.pattern.name} vs {b.pattern.name}")
    elif a.pattern.name == "custom" and a.pattern.samples_rad != b.pattern.samples_rad:
        diffs.append("custom pattern samples differ")
    if a.discretization != b.discretization:
        diffs.append(f"discretization {a.discretization} vs {b.discretization}")
    for key, unit, scale in (
        ("youngs_modulus_pa", "Pa", 1.0),
        ("width_m", "mm", 1e3),
        ("thickness_m", "mm", 1e3),
        ("free_length_m", "mm", 1e3),
    ):
        va, vb = getattr(a.params, key), getattr(b.params, key)
        if not math.isclose(va, vb, rel_tol=1e-6):
            label = key.rsplit("_", 1)[0]
            diffs.append(f"{label} {va * scale:g} vs {vb * scale:g} {unit}")
    return "; ".join(diffs) if diffs else None


def robot_of_bag(data: RunData) -> Robot | None:
    """The robot a bag's metadata names (its YAML text, else its name), or None."""
    from amscr_ros.rig.robot_config import load_robot, robot_from_dict

    if data.robot_yaml:
        import yaml

        try:
            return robot_from_dict(yaml.safe_load(data.robot_yaml), source=f"{data.name} metadata")
        except (AmscrError, yaml.YAMLError) as err:
            raise FitInputError(f"bag {data.path}: its robot metadata is invalid: {err}") from err
    if data.robot_name:
        try:
            return load_robot(data.robot_name)
        except AmscrError:
            return None
    return None


# ------------------------------------------------------------ which robot a run is of
@dataclass(frozen=True)
class RobotChoice:
    """The robot a fit starts from, and how it was chosen."""

    robot: Robot
    source: str
    notes: tuple[str, ...] = ()


def prediction_match_deg(data: RunData, robot: Robot) -> float:
    """Median |recorded prediction - ``robot``'s model| over the run, deg (NaN: none).

    The predictor publishes the configured robot's posture for the recorded field; a
    median (not an RMS) ignores the few samples where a snap is timed differently.
    """
    from amscr_ros.fit.forward import predict
    from amscr_ros.fit.parameters import initial_point

    pred = data.recorded_prediction
    if pred is None or not np.isfinite(pred).any():
        return math.nan
    model = predict(
        robot, data.t_s, data.phi_rec, data.mag_rec, initial_point(robot), jacobian=False
    ).tip
    ok = np.isfinite(pred) & ~data.transient
    if not ok.any():
        return math.nan
    return float(np.degrees(np.median(np.abs(pred[ok] - model[ok]))))


def shipped_robot_by_predictions(data: RunData) -> tuple[Robot, float] | None:
    """The shipped robot (config/robots) whose model the run's recorded predictions match.

    Returns the best match and its median difference (deg) if that is below 0.5 deg,
    else None.
    """
    from amscr_ros.rig.robot_config import known_robots, load_robot

    best: tuple[Robot, float] | None = None
    for name in known_robots():
        try:
            rob = load_robot(name)
        except AmscrError:
            continue
        diff = prediction_match_deg(data, rob)
        if math.isfinite(diff) and (best is None or diff < best[1]):
            best = (rob, diff)
    return best if best is not None and best[1] < 0.5 else None


def choose_robot(runs: Sequence[RunData], robot: Robot | None = None) -> RobotChoice:
    """The robot to fit, checked against what each run says it recorded.

    Order: ``robot`` if given; else the robot in the bags' metadata; else the shipped
    robot whose model the recorded predictions match. Every run must be of that robot
    (:func:`same_robot`): its metadata must name the same physical robot, and a run whose
    recorded predictions match another shipped robot while missing this one by far is
    refused too.

    Raises
    ------
    FitInputError
        Runs of different robots, a run of another robot than ``robot``, or no way to
        tell which robot the runs are of.
    """
    notes: list[str] = []
    named = [(r, robot_of_bag(r)) for r in runs]
    source = "given"
    if robot is None:
        found = [(r, rb) for r, rb in named if rb is not None]
        if found:
            robot = found[0][1]
            source = f"the metadata of {found[0][0].name}"
        else:
            for r in runs:
                match = shipped_robot_by_predictions(r)
                if match is not None:
                    robot = match[0]
                    source = (
                        f"the recorded predictions of {r.name} (they match the shipped "
                        f"{match[0].name!r} within {match[1]:.2g} deg)"
                    )
                    break
        if robot is None:
            raise FitInputError(
                f"cannot tell which robot {runs[0].path} recorded (no robot in its metadata, "
                "no recorded predictions matching a shipped robot): give --robot NAME|FILE"
            )
    for r, rb in named:
        if rb is not None:
            why = same_robot(robot, rb)
            if why:
                raise FitInputError(
                    f"bag {r.path} was recorded with another robot ({rb.name!r}: {why}) than "
                    f"the one fitted ({robot.name!r}); fit the bags of one robot together"
                )
            continue
        if r.recorded_prediction is not None:
            mine = prediction_match_deg(r, robot)
            other = shipped_robot_by_predictions(r)
            if (
                other is not None
                and same_robot(robot, other[0]) is not None
                and math.isfinite(mine)
                and mine > 5.0
            ):
                raise FitInputError(
                    f"bag {r.path} is of another robot: its recorded predictions match the "
                    f"shipped {other[0].name!r} ({other[1]:.2g} deg) and miss "
                    f"{robot.name!r} by {mine:.3g} deg (median); give the robot it recorded"
                )
        notes.append(
            f"bag {r.name} does not name its robot in its metadata; taken to be {robot.name!r}"
        )
    return RobotChoice(robot, source, tuple(notes))


__all__ = [
    "DataOptions",
    "RobotChoice",
    "choose_robot",
    "prediction_match_deg",
    "shipped_robot_by_predictions",
    "MIN_SAMPLES",
    "MeasuredSnap",
    "ROBOT_NAME_KEY",
    "ROBOT_YAML_KEY",
    "RunData",
    "bag_metadata",
    "block_index",
    "detect_measured_snaps",
    "load_run_data",
    "prepare_run",
    "robot_of_bag",
    "same_robot",
]
