"""Scripted field-sweep experiments (config/experiments/*.yaml).

An experiment is a list of steps, repeated ``repeats`` times. Each step changes the
requested field and then holds it::

    name: reference_sweep
    description: Reference study sweep at 30 kA/m, phi 0 -> +360 -> -360 -> 0 deg.
    repeats: 1
    steps:
      - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 1.0}
      - {name: sweep up, ramp: {direction_deg: 360}, rate_deg_per_s: 30}
      - {name: sweep down, ramp: {direction_deg: -360}, rate_deg_per_s: 30}
      - {name: back to zero, ramp: {direction_deg: 0}, duration_s: 12}
      - {name: field off, set: {magnitude_a_per_m: 0}}

* ``set``: jump to the given magnitude and/or direction (the coil driver's ramp
  smooths it on the rig);
* ``ramp``: change linearly to the given values, at ``rate_deg_per_s`` (direction) or
  over ``duration_s``; a magnitude-only ramp needs ``duration_s``;
* ``dwell_s`` (any step, default 0): hold afterwards.

Directions are unwrapped degrees (720 means two turns, never folded back). The plan
is turned into a timeline (:meth:`Experiment.timeline`) for the sweep node and into
quasi-static waypoints (:meth:`Experiment.waypoints`) for the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from amscr_ros.config_paths import read_config_yaml
from amscr_ros.rig.errors import ExperimentError

Array = NDArray[np.float64]

MAX_MAGNITUDE_A_PER_M = 1e6
_STEP_KEYS = {"name", "set", "ramp", "dwell_s", "rate_deg_per_s", "duration_s"}
_FIELD_KEYS = {"magnitude_a_per_m", "direction_deg"}


@dataclass(frozen=True)
class Step:
    """One step: the field it moves to, how (jump or ramp), and how long it holds."""

    name: str
    kind: str  # "set" or "ramp"
    magnitude_a_per_m: float | None
    direction_deg: float | None
    duration_s: float | None
    rate_deg_per_s: float | None
    dwell_s: float


@dataclass(frozen=True)
class Segment:
    """A piece of the timeline: from one field to another over ``duration_s``, then hold."""

    phase: str
    step_index: int
    repeat_index: int
    t0_s: float
    duration_s: float
    dwell_s: float
    start: tuple[float, float]  # (magnitude A/m, direction rad)
    end: tuple[float, float]

    @property
    def t_end_s(self) -> float:
        return self.t0_s + self.duration_s + self.dwell_s


@dataclass(frozen=True)
class Experiment:
    """A validated experiment plan (see module docstring)."""

    name: str
    description: str
    repeats: int
    steps: tuple[Step, ...]
    source: str = ""

    def segments(self) -> list[Segment]:
        """The plan as timed segments, starting from no field at 0 deg."""
        mag, dirn = 0.0, 0.0
        t = 0.0
        out: list[Segment] = []
        for rep in range(self.repeats):
            for k, st in enumerate(self.steps):
                new_mag = mag if st.magnitude_a_per_m is None else st.magnitude_a_per_m
                new_dir = dirn if st.direction_deg is None else np.radians(st.direction_deg)
                if st.kind == "set":
                    dur = 0.0
                elif st.duration_s is not None:
                    dur = st.duration_s
                else:
                    dur = abs(np.degrees(new_dir - dirn)) / float(st.rate_deg_per_s)  # type: ignore[arg-type]
                out.append(
                    Segment(
                        st.name, k, rep, t, dur, st.dwell_s, (mag, dirn), (new_mag, float(new_dir))
                    )
                )
                t += dur + st.dwell_s
                mag, dirn = new_mag, float(new_dir)
        return out

    @property
    def duration_s(self) -> float:
        """Total length of the plan (s)."""
        segs = self.segments()
        return segs[-1].t_end_s if segs else 0.0

    def field_at(self, t_s: float) -> tuple[float, float, Segment]:
        """Requested (magnitude A/m, direction rad) at time ``t_s`` and its segment."""
        segs = self.segments()
        for seg in segs:
            if t_s < seg.t_end_s or seg is segs[-1]:
                if seg.duration_s > 0 and t_s < seg.t0_s + seg.duration_s:
                    f = max(0.0, (t_s - seg.t0_s) / seg.duration_s)
                    return (
                        seg.start[0] + f * (seg.end[0] - seg.start[0]),
                        seg.start[1] + f * (seg.end[1] - seg.start[1]),
                        seg,
                    )
                return seg.end[0], seg.end[1], seg
        raise ExperimentError(f"experiment {self.name!r} has no steps")  # pragma: no cover

    def timeline(self, rate_hz: float) -> tuple[Array, Array, Array, NDArray[np.int64]]:
        """Requested field sampled at ``rate_hz``.

        Returns t (s), magnitude (A/m), direction (rad) and segment index.
        """
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ExperimentError(f"timeline rate must be > 0 Hz, got {rate_hz!r}")
        segs = self.segments()
        t = np.arange(0.0, self.duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
        mags, dirs, idx = np.empty_like(t), np.empty_like(t), np.empty(t.size, dtype=np.int64)
        ends = np.array([s.t_end_s for s in segs])
        for i, ti in enumerate(t):
            k = min(int(np.searchsorted(ends, ti, side="right")), len(segs) - 1)
            seg = segs[k]
            if seg.duration_s > 0 and ti < seg.t0_s + seg.duration_s:
                f = max(0.0, (ti - seg.t0_s) / seg.duration_s)
            else:
                f = 1.0
            mags[i] = seg.start[0] + f * (seg.end[0] - seg.start[0])
            dirs[i] = seg.start[1] + f * (seg.end[1] - seg.start[1])
            idx[i] = k
        return t, mags, dirs, idx

    def waypoints(self, step_deg: float = 0.5) -> tuple[Array, Array]:
        """Quasi-static waypoints: (direction rad, magnitude A/m), direction steps <= step_deg.

        Starts at the first field of the plan (the model ramps the magnitude up there);
        magnitude changes are kept as their own waypoints.
        """
        if not np.isfinite(step_deg) or step_deg <= 0:
            raise ExperimentError(f"waypoint step must be > 0 deg, got {step_deg!r}")
        phis: list[float] = []
        mags: list[float] = []
        for seg in self.segments():
            (m0, d0), (m1, d1) = seg.start, seg.end
            if not phis:
                phis.append(d1 if m0 == 0.0 else d0)
                mags.append(m1 if m0 == 0.0 else m0)
                if m0 == 0.0:
                    continue
            k = max(1, int(np.ceil(abs(np.degrees(d1 - d0)) / step_deg - 1e-9)))
            for f in np.linspace(0, 1, k + 1)[1:]:
                phis.append(d0 + f * (d1 - d0))
                mags.append(m0 + f * (m1 - m0))
        return np.asarray(phis), np.asarray(mags)


def _num(
    where: str, key: str, value: object, *, low: float | None = None, high: float | None = None
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ExperimentError(f"{where}: {key} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ExperimentError(f"{where}: {key} must be finite, got {value!r}")
    if (low is not None and v < low) or (high is not None and v > high):
        raise ExperimentError(f"{where}: {key} must be in [{low:g}, {high:g}], got {v:g}")
    return v


def parse_experiment(data: object, *, source: str = "<experiment>") -> Experiment:
    """Validate a parsed YAML mapping into an :class:`Experiment`."""
    if not isinstance(data, dict):
        raise ExperimentError(f"{source}: an experiment must be a mapping with 'name' and 'steps'")
    unknown = set(data) - {"name", "description", "repeats", "steps"}
    if unknown:
        raise ExperimentError(
            f"{source}: unknown key(s) {sorted(unknown)}; known: description, name, repeats, steps"
        )
    name = str(data.get("name", Path(source).stem))
    repeats = data.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or not 1 <= repeats <= 10_000:
        raise ExperimentError(
            f"{source}: repeats must be a whole number in [1, 10000], got {repeats!r}"
        )
    raw_steps = data.get("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise ExperimentError(f"{source}: steps must be a non-empty list")
    steps = []
    for k, raw in enumerate(raw_steps):
        where = f"{source}: step {k + 1}"
        if not isinstance(raw, dict):
            raise ExperimentError(f"{where}: must be a mapping")
        bad = set(raw) - _STEP_KEYS
        if bad:
            raise ExperimentError(
                f"{where}: unknown key(s) {sorted(bad)}; known: {', '.join(sorted(_STEP_KEYS))}"
            )
        kinds = [x for x in ("set", "ramp") if x in raw]
        if len(kinds) > 1:
            raise ExperimentError(f"{where}: give either 'set' or 'ramp', not both")
        kind = kinds[0] if kinds else "set"
        target = raw.get(kind, {}) or {}
        if not isinstance(target, dict):
            raise ExperimentError(
                f"{where}: {kind} must be a mapping of {', '.join(sorted(_FIELD_KEYS))}"
            )
        bad = set(target) - _FIELD_KEYS
        if bad:
            raise ExperimentError(
                f"{where}: unknown field key(s) {sorted(bad)}; "
                f"known: {', '.join(sorted(_FIELD_KEYS))}"
            )
        mag = target.get("magnitude_a_per_m")
        dirn = target.get("direction_deg")
        mag_v = (
            None
            if mag is None
            else _num(where, "magnitude_a_per_m", mag, low=0.0, high=MAX_MAGNITUDE_A_PER_M)
        )
        dir_v = None if dirn is None else _num(where, "direction_deg", dirn, low=-1e6, high=1e6)
        dwell = _num(where, "dwell_s", raw.get("dwell_s", 0.0), low=0.0, high=1e6)
        rate = raw.get("rate_deg_per_s")
        dur = raw.get("duration_s")
        rate_v = None if rate is None else _num(where, "rate_deg_per_s", rate, low=1e-6, high=1e6)
        dur_v = None if dur is None else _num(where, "duration_s", dur, low=0.0, high=1e6)
        if kind == "ramp":
            if rate_v is None and dur_v is None:
                raise ExperimentError(f"{where}: a ramp needs rate_deg_per_s or duration_s")
            if rate_v is not None and dur_v is not None:
                raise ExperimentError(f"{where}: give rate_deg_per_s or duration_s, not both")
            if dur_v is None and dir_v is None:
                raise ExperimentError(f"{where}: a magnitude-only ramp needs duration_s")
        steps.append(
            Step(str(raw.get("name", f"step {k + 1}")), kind, mag_v, dir_v, dur_v, rate_v, dwell)
        )
    return Experiment(name, str(data.get("description", "")), int(repeats), tuple(steps), source)


def load_experiment(name_or_path: str | Path) -> Experiment:
    """Load ``config/experiments/<name>.yaml`` or a YAML file path."""
    path, data = read_config_yaml(
        "experiments", name_or_path, what="experiment", error=ExperimentError
    )
    return parse_experiment(data, source=str(path))
