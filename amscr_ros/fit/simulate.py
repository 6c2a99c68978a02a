"""A simulated rig run in simulated time, without ROS: the nodes' core pieces in one loop.

The ROS graph of ``amscr rig`` runs in real time (a 50 s sweep takes 50 s, and 20 seeds
take a quarter of an hour). Tests and benchmarks of the fit need many runs with known
errors in seconds, so :func:`simulate_run` drives the same core objects the nodes wrap,
on a simulated clock, in the graph's order::

    experiment plan (rig.experiment, the sweep node's field_at + segment ends, 100 Hz)
      -> rig.driver.CoilDriver over the simulated backend with the scene's coil effects
         (200 Hz; /field/applied = K_model @ measured currents, as coil_driver publishes)
      -> rig.plant.RobotPlant with the scene's robot effects, fed K_true @ measured
         currents (100 Hz, as rig_sim)
      -> rig.camera.render_robot + the scene's camera effects (30 fps)
      -> vision.measure_tip (as the tracker node, with the previous tip)
      -> a bags.replay.Run (and, with ``bag``, a rosbag2 bag through bags.BagWriter)

Timers tick on a common nanosecond grid; at equal times the data flows downstream (sweep,
driver, plant, camera), and each node sees the latest message of the one before, with
no transport delay. What the nodes add on top (DDS latency, executor jitter) is not
simulated.

Known errors to fit come from the scene (``calibration_mismatch``: gains and the
rotation of the coil frame; ``psi_spread`` etc.), from the true robot differing from the
configured one (Lambda, psi_tip), and from :attr:`SimOptions.camera_roll_rad`: the camera
rolled against the rig frame, which the tracker does not know (the rod is drawn rotated
about the clamp exit, so every measured angle is the true one plus the roll).
:func:`truth_of` gives the values a perfect fit would find.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.fit.errors import FitInputError
from amscr_ros.fit.parameters import FitPoint
from amscr_ros.model import Robot

Array = NDArray[np.float64]

T0_NS = 1_000_000_000
"""Simulated time of the start, ns (a zero stamp means "unknown" to the bag tools)."""

MEASUREMENTS = ("tracker", "truth")
"""``tracker``: render every frame and measure it; ``truth``: the true tip angle plus
Gaussian noise (fast; no camera effects)."""


@dataclass(frozen=True)
class SimOptions:
    """Rates, timing and the measurement of a simulated run.

    Attributes
    ----------
    fps, plant_rate_hz, driver_rate_hz, sweep_rate_hz : float
        Camera, plant, coil driver and sweep rates, Hz (the nodes' defaults).
    start_delay_s, stop_delay_s : float
        Enabled coils at zero field before the plan starts, and the final field held
        after it, s.
    camera_roll_rad : float
        Camera rolled against the rig frame (measured = true + roll), rad.
    measurement : str
        One of :data:`MEASUREMENTS`.
    noise_deg : float
        Noise of the ``truth`` measurement, deg.
    seed : int
        Seed of that noise (the scene's effects use the scene's seed).
    frames_in_bag : bool
        Write the camera frames into the bag (large).
    """

    fps: float = 30.0
    plant_rate_hz: float = 100.0
    driver_rate_hz: float = 200.0
    sweep_rate_hz: float = 100.0
    start_delay_s: float = 0.3
    stop_delay_s: float = 0.3
    camera_roll_rad: float = 0.0
    measurement: str = "tracker"
    noise_deg: float = 0.0
    seed: int = 0
    frames_in_bag: bool = False

    def __post_init__(self) -> None:
        for name in ("fps", "plant_rate_hz", "driver_rate_hz", "sweep_rate_hz"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.1 <= v <= 10_000):
                raise FitInputError(f"{name} must be in [0.1, 10000] Hz, got {v!r}")
        for name in ("start_delay_s", "stop_delay_s", "noise_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1e4):
                raise FitInputError(f"{name} must be in [0, 1e4], got {v!r}")
        if not (math.isfinite(self.camera_roll_rad) and abs(self.camera_roll_rad) <= math.pi / 4):
            raise FitInputError(
                f"camera_roll_rad must be within +-pi/4, got {self.camera_roll_rad!r}"
            )
        if self.measurement not in MEASUREMENTS:
            raise FitInputError(
                f"measurement must be one of {', '.join(MEASUREMENTS)}, got {self.measurement!r}"
            )


@dataclass
class _Series:
    """What one simulated run recorded, per topic (times in ns)."""

    request: list[tuple[int, float, float]] = field(default_factory=list)
    applied: list[tuple[int, float, float, Array]] = field(default_factory=list)
    currents: list[tuple[int, Any]] = field(default_factory=list)
    true: list[tuple[int, Any]] = field(default_factory=list)
    tips: list[tuple[int, bool, float, str, float, float, float]] = field(default_factory=list)
    events: list[tuple[int, int, str, int, int, float, float, str]] = field(default_factory=list)
    frames: list[tuple[int, NDArray[np.uint8]]] = field(default_factory=list)


def _ticks(period_ns: int, end_ns: int) -> range:
    return range(0, end_ns + 1, period_ns)


def _rotate(shape: Array, angle: float) -> Array:
    """Points (..., 2) rotated counter-clockwise by ``angle`` (rad) about the origin."""
    c, s = math.cos(angle), math.sin(angle)
    out = np.empty_like(shape)
    out[..., 0] = c * shape[..., 0] - s * shape[..., 1]
    out[..., 1] = s * shape[..., 0] + c * shape[..., 1]
    return out


def simulate_run(
    robot: Robot,
    experiment: Any,
    *,
    scene: Any = None,
    rig: Any = None,
    options: SimOptions = SimOptions(),
    camera: Any = None,
    configured_robot: Robot | None = None,
    configured_robot_yaml: str = "",
    bag: Path | str | None = None,
) -> Any:
    """Run ``experiment`` on the simulated rig with the true robot ``robot``.

    Parameters
    ----------
    robot : Robot
        The true robot (the plant's, before the scene's robot effects).
    experiment : Experiment
        The plan (:func:`amscr_ros.rig.experiment.load_experiment`).
    scene : Scene, optional
        Effects of coils, robot and camera (default ideal).
    rig : RigConfig, optional
        The model calibration and limits the driver uses (default config/rig.yaml).
    options : SimOptions
    camera : CameraSpec, optional
        Default :data:`amscr_ros.rig.camera.DEFAULT_CAMERA` with the robot's width.
    configured_robot : Robot, optional
        The robot the rig was told about; written into the bag's metadata (default
        ``robot``).
    configured_robot_yaml : str
        Its robot file's text for the metadata (default: written from the robot).
    bag : path, optional
        Also write the run as a bag there (a new folder); the returned Run is then read
        back from it (:func:`amscr_ros.bags.replay.load_run`).

    Returns
    -------
    Run
        As :func:`amscr_ros.bags.replay.load_run` returns for a recorded bag.
    """
    from amscr_ros.rig import SimulatedCoilBackend
    from amscr_ros.rig.camera import DEFAULT_CAMERA, render_robot
    from amscr_ros.rig.camera_effects import apply_camera_effects, distortion_coefficients
    from amscr_ros.rig.coils import field_magnitude_direction, load_rig_config
    from amscr_ros.rig.driver import CoilDriver
    from amscr_ros.rig.plant import RobotPlant
    from amscr_ros.rig.scene import Scene
    from amscr_ros.vision.tip import TrackerOptions, measure_tip

    scene = scene if scene is not None else Scene.ideal()
    rig = rig if rig is not None else load_rig_config(None)
    if camera is None:
        from dataclasses import replace

        camera = replace(DEFAULT_CAMERA, robot_width_mm=robot.params.thickness_m * 1e3)
    backend = SimulatedCoilBackend(scene=scene, calibration=rig.calibration)
    k_true = np.array(backend.k_true, dtype=np.float64)
    driver = CoilDriver(backend, config=rig)
    plant = RobotPlant(robot, scene=scene)
    camera_effects = scene.effects_in("camera")
    camera_rng = scene.rng("camera")
    # the tracker node takes the lens distortion from the camera's CameraInfo
    coefficients = tuple(float(v) for v in distortion_coefficients(camera_effects))
    tracker_options = TrackerOptions(
        distortion=coefficients[:5] if any(coefficients) else None,
        expected_length_mm=robot.params.free_length_m * 1e3,
    )
    noise_rng = np.random.default_rng(options.seed)
    segments = experiment.segments()
    start_ns = int(round(options.start_delay_s * 1e9))
    plan_ns = int(round(experiment.duration_s * 1e9))
    end_ns = start_ns + plan_ns + int(round(options.stop_delay_s * 1e9))

    # (time, order, what): data flows downstream at equal times
    ticks: list[tuple[int, int, str]] = []
    for order, (what, rate) in enumerate(
        (
            ("sweep", options.sweep_rate_hz),
            ("driver", options.driver_rate_hz),
            ("plant", options.plant_rate_hz),
            ("camera", options.fps),
        )
    ):
        ticks.extend((t, order, what) for t in _ticks(_period_ns(rate), end_ns))
    ticks.sort()

    rec = _Series()
    driver.enable()
    measured_a = np.zeros(3)
    reference_dir = 0.0
    next_segment = 0
    last_field = (0.0, 0.0)
    previous_tip: float | None = None
    started = ended = False

    def request(t_ns: int, magnitude: float, direction: float) -> None:
        nonlocal reference_dir, last_field
        driver.request_field(magnitude, direction, t_ns * 1e-9)
        reference_dir = direction
        last_field = (magnitude, direction)
        rec.request.append((T0_NS + t_ns, magnitude, direction))

    def event(t_ns: int, kind: int, phase: str, seg: Any, detail: str = "") -> None:
        rec.events.append(
            (
                T0_NS + t_ns,
                kind,
                phase,
                int(seg.step_index),
                int(seg.repeat_index),
                float(seg.end[0]),
                float(seg.end[1]),
                detail,
            )
        )

    for t_ns, _, what in ticks:
        t = t_ns * 1e-9
        if what == "sweep":
            if t_ns < start_ns:
                continue
            if not started:
                started = True
                event(t_ns, 0, "start", segments[0], f"{len(segments)} phases")
            if ended:
                request(t_ns, *last_field)  # hold the final field
                continue
            t_plan = (t_ns - start_ns) * 1e-9
            final = t_ns >= start_ns + plan_ns
            magnitude, direction, seg = experiment.field_at(min(t_plan, experiment.duration_s))
            k = segments.index(seg)
            while next_segment <= k:
                if next_segment > 0:
                    request(t_ns, *segments[next_segment - 1].end)
                event(t_ns, 1, segments[next_segment].phase, segments[next_segment])
                next_segment += 1
            request(t_ns, magnitude, direction)
            if final:
                ended = True
                event(t_ns, 2, "end", segments[-1])
        elif what == "driver":
            state = driver.step(t)
            measured_a = np.array(state.measured_a, dtype=np.float64)
            mag, phi = field_magnitude_direction(state.field_a_per_m, reference_rad=reference_dir)
            rec.currents.append((T0_NS + t_ns, state))
            rec.applied.append(
                (T0_NS + t_ns, float(mag), float(phi), np.array(state.field_a_per_m))
            )
        elif what == "plant":
            st = plant.update(k_true @ measured_a, t)
            rec.true.append((T0_NS + t_ns, st))
        else:  # camera
            theta = plant.state.theta
            if options.measurement == "truth":
                tip = float(theta[-1]) + options.camera_roll_rad
                tip += math.radians(options.noise_deg) * float(noise_rng.standard_normal())
                rec.tips.append((T0_NS + t_ns, True, tip, "", 0.0, 0.0, 1.0))
                continue
            shape = plant.rod.smooth_shape(theta)
            if options.camera_roll_rad:
                shape = _rotate(shape, options.camera_roll_rad)
            seen = apply_camera_effects(
                render_robot(shape, camera), camera_effects, camera_rng, t, camera=camera
            )
            if seen is None:  # dropped
                continue
            frame = seen
            res = measure_tip(
                frame, camera, previous_tip_angle_rad=previous_tip, options=tracker_options
            )
            if res.valid:
                previous_tip = float(res.tip_angle_rad)
            rec.tips.append(
                (
                    T0_NS + t_ns,
                    bool(res.valid),
                    float(res.tip_angle_rad) if res.valid else math.nan,
                    str(res.reason or ""),
                    float(res.tip_x_mm) if res.valid else 0.0,
                    float(res.tip_y_mm) if res.valid else 0.0,
                    float(res.confidence),
                )
            )
            if options.frames_in_bag:
                rec.frames.append((T0_NS + t_ns, frame))
    driver.shutdown()
    name = Path(bag).name if bag is not None else f"sim_{experiment.name}_{robot.name}"
    if bag is not None:
        from amscr_ros.bags.replay import load_run

        _write_bag(
            Path(bag),
            rec,
            experiment,
            configured_robot or robot,
            configured_robot_yaml,
            camera,
        )
        return load_run(bag)
    return _run_from_series(Path(name), rec, experiment)


# --------------------------------------------------------------------------- output
def _run_from_series(path: Path, rec: _Series, experiment: Any) -> Any:
    """The :class:`~amscr_ros.bags.replay.Run` that load_run would read from ``rec``'s bag."""
    from amscr_ros.bags import topics as T
    from amscr_ros.bags.replay import EVENT_KINDS, Event, Run, zoh

    def frozen(values: Any, dtype: Any = np.float64) -> NDArray[Any]:
        arr = np.array(values, dtype=dtype)
        arr.setflags(write=False)
        return arr

    valid = [row for row in rec.tips if row[1]]
    invalid = len(rec.tips) - len(valid)
    meas_t = np.array([r[0] for r in valid], dtype=np.int64)
    meas = np.array([r[2] for r in valid], dtype=np.float64)
    field_t = np.array([r[0] for r in rec.applied], dtype=np.int64)
    field_mag = np.array([r[1] for r in rec.applied], dtype=np.float64)
    field_dir = np.array([r[2] for r in rec.applied], dtype=np.float64)
    true_t = np.array([r[0] for r in rec.true], dtype=np.int64)
    true = np.array([r[1].tip_rad for r in rec.true], dtype=np.float64)
    if meas_t.size:
        t, source = meas_t, T.TRACKER_TIP
    elif true_t.size:
        t, source = true_t, T.TRUE_POSTURE
    else:
        raise FitInputError("the simulated run recorded nothing")
    events = tuple(
        Event(
            e[0],
            e[1],
            EVENT_KINDS.get(e[1], "unknown"),
            experiment.name,
            e[2],
            e[3],
            e[4],
            e[5],
            e[6],
            e[7],
        )
        for e in rec.events
    )
    empty_i = np.zeros(0, dtype=np.int64)
    return Run(
        path=path,
        t_ns=frozen(t, np.int64),
        sample_source=str(source),
        field_source=T.FIELD_APPLIED,
        field_magnitude=frozen(zoh(field_t, field_mag, t)),
        field_direction=frozen(zoh(field_t, field_dir, t)),
        measured=frozen(meas if source == T.TRACKER_TIP else zoh(meas_t, meas, t)),
        predicted=frozen(np.full(t.size, np.nan)),
        true=frozen(zoh(true_t, true, t)),
        field_t_ns=frozen(field_t, np.int64),
        field_magnitude_all=frozen(field_mag),
        field_direction_all=frozen(field_dir),
        predicted_t_ns=frozen(empty_i, np.int64),
        predicted_all=frozen(np.zeros(0)),
        true_t_ns=frozen(true_t, np.int64),
        true_all=frozen(true),
        events=events,
        invalid_measurements=invalid,
    )


def _write_bag(
    path: Path,
    rec: _Series,
    experiment: Any,
    robot: Robot,
    robot_yaml: str,
    camera: Any,
) -> None:
    from amscr_ros.bags import topics as T
    from amscr_ros.bags import types as M
    from amscr_ros.bags.writer import BagWriter
    from amscr_ros.fit.data import ROBOT_NAME_KEY, ROBOT_YAML_KEY
    from amscr_ros.fit.report import robot_yaml_text

    wanted = [
        T.FIELD_REQUEST,
        T.FIELD_APPLIED,
        T.COIL_CURRENTS,
        T.TRUE_POSTURE,
        T.TRACKER_TIP,
        T.EXPERIMENT_EVENTS,
    ]
    if rec.frames:
        wanted.append(T.CAMERA_IMAGE)
    custom = {
        "recorded_by": "amscr_ros.fit.simulate",
        "experiment": experiment.name,
        ROBOT_NAME_KEY: robot.name,
        ROBOT_YAML_KEY: robot_yaml or robot_yaml_text(robot),
    }
    rows: list[tuple[int, str, Any]] = []
    for t, mag, direction in rec.request:
        rows.append((t, T.FIELD_REQUEST, M.make_field_request(t, mag, direction)))
    for t, mag, direction, _vec in rec.applied:
        rows.append((t, T.FIELD_APPLIED, M.make_field_state(t, mag, direction)))
    for t, st in rec.currents:
        rows.append(
            (
                t,
                T.COIL_CURRENTS,
                M.make_coil_currents(
                    t,
                    requested=st.requested_a,
                    commanded=st.commanded_a,
                    measured=st.measured_a,
                    state=1 if st.state.value == "enabled" else 0,
                    saturated=bool(st.saturated),
                    saturation_scale=float(st.saturation_scale),
                    watchdog_tripped=bool(st.watchdog_tripped),
                    fault=str(st.fault or ""),
                ),
            )
        )
    for t, st in rec.true:
        rows.append(
            (
                t,
                T.TRUE_POSTURE,
                M.make_posture(
                    t,
                    np.ascontiguousarray(st.theta),
                    tip_angle=st.tip_rad,
                    shape_x=np.ascontiguousarray(st.shape_xy_m[:, 0]),
                    shape_y=np.ascontiguousarray(st.shape_xy_m[:, 1]),
                    branch=st.branch,
                    stable=st.stable,
                    stability_margin=st.margin,
                    field_magnitude=st.magnitude,
                    field_direction=st.phi,
                    snapped=st.snapped,
                ),
            )
        )
    for t, valid, tip, reason, x_mm, y_mm, conf in rec.tips:
        rows.append(
            (
                t,
                T.TRACKER_TIP,
                M.make_tip_measurement(
                    t,
                    tip if valid else 0.0,
                    valid=valid,
                    reason=reason,
                    tip_x_mm=x_mm,
                    tip_y_mm=y_mm,
                    confidence=conf,
                ),
            )
        )
    for t, kind, phase, step, rep, mag, direction, detail in rec.events:
        rows.append(
            (
                t,
                T.EXPERIMENT_EVENTS,
                M.make_experiment_event(
                    t,
                    kind,
                    experiment.name,
                    phase,
                    step_index=step,
                    repeat_index=rep,
                    target_magnitude=mag,
                    target_direction=direction,
                    detail=detail,
                ),
            )
        )
    for t, frame in rec.frames:
        rows.append((t, T.CAMERA_IMAGE, M.make_image(t, frame)))
    rows.sort(key=lambda r: r[0])
    specs = [T.topic_spec(name) for name in wanted]
    with BagWriter(path, topics=specs, compression="zstd", custom_data=custom) as writer:
        for t, topic, msg in rows:
            writer.write(topic, t, msg)


def _period_ns(rate_hz: float) -> int:
    return max(1, int(round(1e9 / rate_hz)))


def mean_plant_lag_s(options: SimOptions = SimOptions(), *, span_s: float = 100.0) -> float:
    """Mean time from the plant update a frame shows to the frame, s (the true delay_s).

    A frame renders the plant's latest update (at or before it), so the robot it shows
    belongs to the field of up to one plant period earlier; on the simulator's tick grids
    (:func:`simulate_run`) the mean over ``span_s`` of frames.
    """
    cam = np.arange(0, int(span_s * 1e9), _period_ns(options.fps), dtype=np.int64)
    plant = _period_ns(options.plant_rate_hz)
    return float(np.mean(cam % plant) * 1e-9)


def truth_of(
    robot: Robot,
    *,
    scene: Any = None,
    options: SimOptions = SimOptions(),
    plant_lag_s: float | None = None,
) -> FitPoint:
    """The parameters a perfect fit would find for a run simulated with these settings.

    ``lambda``, ``psi_tip`` and ``n`` of the true robot; the gains and the rotation of
    the scene's ``calibration_mismatch`` (its cross-coupling has no parameter); the camera
    roll; and the mean lag of the camera frames behind the plant update they show
    (:func:`mean_plant_lag_s`), unless given.
    """
    gain = (0.0, 0.0, 0.0)
    rotation = 0.0
    if scene is not None:
        mismatch = scene.effect("coils", "calibration_mismatch")
        if mismatch is not None:
            gain = tuple(mismatch.gain_error)
            rotation = float(mismatch.rotation_z_rad)
    lag = mean_plant_lag_s(options) if plant_lag_s is None else float(plant_lag_s)
    return FitPoint(
        lam=float(robot.lam),
        psi_tip_rad=float(robot.pattern.tip_rad),
        field_offset_rad=rotation,
        camera_offset_rad=float(options.camera_roll_rad),
        gain_x=1.0 + float(gain[0]),
        gain_y=1.0 + float(gain[1]),
        delay_s=lag,
        n=int(robot.n),
    )


def scene_with(base: Mapping[str, Any] | None = None, **effects: Mapping[str, Any]) -> Any:
    """A scene built from a mapping (scene file layout) with effect groups replaced/added.

    ``scene_with({"seed": 3}, coils={"calibration_mismatch": {...}})``.
    """
    from amscr_ros.rig.scene import import_effect_modules, scene_from_dict

    import_effect_modules()
    data = dict(base or {})
    groups = {k: dict(v) for k, v in (data.get("effects") or {}).items()}
    for group, by_name in effects.items():
        groups.setdefault(group, {}).update(by_name)
    data["effects"] = groups
    data.setdefault("name", "fit_simulation")
    return scene_from_dict(data)


__all__ = [
    "MEASUREMENTS",
    "SimOptions",
    "T0_NS",
    "mean_plant_lag_s",
    "scene_with",
    "simulate_run",
    "truth_of",
]
