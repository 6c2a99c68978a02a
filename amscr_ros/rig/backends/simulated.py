"""The simulated amplifiers and coils: ideal unless the scene names coils effects.

:class:`SimulatedCoilBackend` builds the pipeline of
:mod:`amscr_ros.rig.coil_effects` from the scene: every ``coils`` effect with an
``install_on_backend(builder)`` adds its part to a :class:`BackendBuilder`, in the
file's order; an effect the scene does not name is not built at all. The ideal backend
measures exactly the last command, at once.

Time ``t`` (s, monotonic) is passed in explicitly; a call stamped before the previous
one is taken at the previous time (simulated time never goes back, and a late zero
command still takes effect).
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.rig.backends.base import BackendStatus
from amscr_ros.rig.coil_effects import IdealCoilPlant
from amscr_ros.rig.coils import CoilCalibration
from amscr_ros.rig.errors import BackendError, validate_array, validate_scalar, validate_time
from amscr_ros.rig.scene import Scene

FloatArray = NDArray[np.float64]

__all__ = ["BackendBuilder", "SimulatedCoilBackend", "check_scene_limits"]


class _DirectTransport:
    """Commands reach the plant at once."""

    def __init__(self, plant: IdealCoilPlant) -> None:
        self.plant = plant

    def submit(self, currents_a: FloatArray, t: float) -> None:
        self.plant.advance_to(t)
        self.plant.set_target(currents_a)

    def release(self, t: float) -> None:
        return None


class _DelayedTransport:
    """Commands reach the plant ``delay_s`` after they were sent, in order."""

    name = "command_latency"

    def __init__(self, plant: IdealCoilPlant, delay_s: float) -> None:
        self.plant = plant
        self.delay_s = delay_s
        self.queue: collections.deque[tuple[float, FloatArray]] = collections.deque()

    def submit(self, currents_a: FloatArray, t: float) -> None:
        self.release(t)
        self.queue.append((t + self.delay_s, currents_a))

    def release(self, t: float) -> None:
        queue, plant = self.queue, self.plant
        while queue and queue[0][0] <= t:
            t_eff, currents = queue.popleft()
            plant.advance_to(t_eff)
            plant.set_target(currents)


@dataclass
class BackendBuilder:
    """The parts of a :class:`SimulatedCoilBackend` while the scene's effects install them.

    A coils effect takes part in the backend by defining ``install_on_backend(builder)``;
    coils effects without it (consumed elsewhere, e.g. by the plant) are ignored here.
    """

    calibration: CoilCalibration
    scene: Scene
    command_filters: list[Callable[[FloatArray], FloatArray]] = field(default_factory=list)
    plant: IdealCoilPlant = field(default_factory=IdealCoilPlant)
    delay_s: float | None = None
    observers: list[Callable[[float, float, FloatArray, FloatArray], None]] = field(
        default_factory=list
    )
    sensors: list[Callable[[FloatArray], FloatArray]] = field(default_factory=list)
    reporters: list[Callable[[dict[str, object]], None]] = field(default_factory=list)
    k_true: FloatArray | None = None
    parts: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ the simulation
class SimulatedCoilBackend:
    """Simulated amplifiers and coils, ideal unless the scene names coils effects.

    The outputs start off (0 A flows whatever is commanded) until :meth:`set_output`
    switches them on, as on a real supply.

    Parameters
    ----------
    scene : Scene, optional
        Its ``coils`` effects with an ``install_on_backend`` method are built, in the
        file's order; default the ideal scene.
    calibration : CoilCalibration, optional
        Model K (the one the driver inverts); the true K is this one unless the scene
        has ``calibration_mismatch``. Default :class:`CoilCalibration`.
    current_limit_a : float, optional
        The driver's per-coil limit, A. Given, the scene is refused
        (:class:`BackendError`) if an effect could make more than this flow for a
        command within it (a DAC whose rounding goes above it).
    overcurrent_margin_a : float, optional
        The driver's over-current margin, A. Given (with ``current_limit_a``), the scene
        is refused if the current sensors' noise would trip it (6 sigma above it).
    watchdog_s : float, optional
        The supply-side watchdog of programmable supplies: with the outputs on and no
        :meth:`command` for this long (s, > 0), the outputs switch off and the backend
        reports a fault until it is closed. None: no watchdog.

    Attributes
    ----------
    parts : tuple of str
        Names of the effects built (empty for the ideal backend).
    k_true : ndarray, shape (3, 3)
        The rig's true K, (A/m)/A.
    """

    name = "simulated"

    OPTIONS: tuple[str, ...] = ("scene",)
    """Keyword options of :meth:`from_config` (the coil driver's parameters of these names)."""

    def __init__(
        self,
        *,
        scene: Scene | None = None,
        calibration: CoilCalibration | None = None,
        current_limit_a: float | None = None,
        overcurrent_margin_a: float | None = None,
        watchdog_s: float | None = None,
    ) -> None:
        self.scene = scene if scene is not None else Scene.ideal()
        if not isinstance(self.scene, Scene):
            raise BackendError(f"scene must be a Scene, got {type(self.scene).__name__}")
        self.calibration = calibration if calibration is not None else CoilCalibration()
        if current_limit_a is not None:
            check_scene_limits(
                self.scene,
                validate_scalar(
                    "current_limit_a",
                    current_limit_a,
                    low=0.0,
                    low_open=True,
                    unit="A",
                    error=BackendError,
                ),
                None
                if overcurrent_margin_a is None
                else validate_scalar(
                    "overcurrent_margin_a",
                    overcurrent_margin_a,
                    low=0.0,
                    low_open=True,
                    unit="A",
                    error=BackendError,
                ),
            )
        self.watchdog_s = (
            None
            if watchdog_s is None
            else validate_scalar(
                "watchdog_s", watchdog_s, low=1e-3, high=60.0, unit="s", error=BackendError
            )
        )
        builder = BackendBuilder(calibration=self.calibration, scene=self.scene)
        for effect in self.scene.effects_in("coils").values():
            install = getattr(effect, "install_on_backend", None)
            if install is not None:
                install(builder)
        self.parts: tuple[str, ...] = tuple(builder.parts)
        self.k_true: FloatArray = (
            builder.k_true if builder.k_true is not None else self.calibration.matrix
        )
        self._plant = builder.plant
        self._plant.observers = list(builder.observers)
        self._filters = tuple(builder.command_filters)
        self._sensors = tuple(builder.sensors)
        self._reporters = tuple(builder.reporters)
        self._transport: _DirectTransport | _DelayedTransport = (
            _DelayedTransport(self._plant, builder.delay_s)
            if builder.delay_s is not None
            else _DirectTransport(self._plant)
        )
        self._t: float | None = None
        self._closed = False
        self._output_on = False
        self._setpoint = np.zeros(3)
        self._last_command_t: float | None = None
        self._fault: str | None = None

    @classmethod
    def from_config(cls, config: Any, *, scene: Scene | str = "ideal") -> SimulatedCoilBackend:
        """The simulated rig for a :class:`~amscr_ros.rig.coils.RigConfig`.

        Parameters
        ----------
        config : RigConfig
            Its calibration is the model K; its limit and over-current margin refuse
            scenes that could exceed them.
        scene : Scene or str
            A scene, or a name / path for :func:`~amscr_ros.rig.scene.load_scene`.


        Notes
        -----
        The supplies' watchdog stays off here: in the driver's own process it could only
        fire when the driver stalls, and rig_sim models it for a driver that died.
        """
        if isinstance(scene, str):
            from amscr_ros.rig.scene import load_scene

            scene = load_scene(scene)
        return cls(
            scene=scene,
            calibration=config.calibration,
            current_limit_a=config.current_limit_a,
            overcurrent_margin_a=config.overcurrent_margin_a,
        )

    # -- time -----------------------------------------------------------------------
    def _advance(self, t: float, what: str) -> None:
        if self._closed:
            raise BackendError(f"{what}: the backend is closed")
        t = validate_time(what, t, error=BackendError)
        # Simulated time never goes back: a call stamped before the last one (another
        # consumer's clock read a moment earlier, or a stale e-stop stamp) acts at the
        # last time, so that a zero command always goes through.
        if self._t is None or t > self._t:
            self._t = float(t)
        self._check_watchdog()
        self._transport.release(self._t)
        self._plant.advance_to(self._t)

    def _check_watchdog(self) -> None:
        if (
            self.watchdog_s is None
            or not self._output_on
            or self._last_command_t is None
            or self._t is None
            or self._t - self._last_command_t <= self.watchdog_s
        ):
            return
        # the supply switched its outputs off when the watchdog expired
        t_trip = self._last_command_t + self.watchdog_s
        self._fault = f"supply watchdog: no command for {self.watchdog_s:g} s; outputs off"
        self._output_on = False
        self._transport.submit(np.zeros(3), t_trip)

    # -- interface ------------------------------------------------------------------
    def command(self, currents_a: ArrayLike, t: float) -> None:
        """Command coil currents (A, shape (3,), finite) at time ``t`` (s).

        The backend does not limit currents (the driver does); it rejects non-finite ones.
        With the outputs off the setpoint is kept and 0 A flows.
        """
        if (
            isinstance(currents_a, np.ndarray)
            and currents_a.shape == (3,)
            and currents_a.dtype == np.float64
            and all(math.isfinite(v) for v in currents_a.tolist())
        ):  # the driver's hot path: a finite vector as it sends it
            currents = currents_a
        else:
            currents = validate_array(
                "commanded coil currents (A)", currents_a, error=BackendError
            )
            if currents.shape != (3,):
                raise BackendError(
                    f"commanded coil currents (A) must have shape (3,), got {currents.shape}"
                )
        self._advance(t, "command")
        for apply in self._filters:
            currents = apply(currents)
        self._setpoint = currents.copy()
        self._last_command_t = self._t
        self._transport.submit(self._output(), self._t)  # type: ignore[arg-type]

    def set_output(self, on: bool, t: float) -> None:
        """Switch the outputs on (the setpoint flows) or off (0 A) at ``t`` (s).

        After a fault (the supply's watchdog) the outputs stay off until :meth:`close`.
        """
        self._advance(t, "set_output")
        self._output_on = bool(on) and self._fault is None
        self._last_command_t = self._t
        self._transport.submit(self._output(), self._t)  # type: ignore[arg-type]

    def _output(self) -> FloatArray:
        return self._setpoint.copy() if self._output_on else np.zeros(3)

    def actual_currents(self, t: float) -> FloatArray:
        """Currents really flowing at ``t`` (A, shape (3,)), before the sensors' noise."""
        self._advance(t, "actual_currents")
        return self._plant.current.copy()

    def measured_currents(self, t: float) -> FloatArray:
        """Currents as the amplifiers' sensors report them at ``t`` (A, shape (3,))."""
        self._advance(t, "measured_currents")
        currents = self._plant.current.copy()
        for sense in self._sensors:
            currents = sense(currents)
        return currents

    def true_field(self, t: float) -> FloatArray:
        """The field the robot really sees at ``t`` (A/m, (3,)).

        That is ``K_true`` times the actual currents.
        """
        return self.k_true @ self.actual_currents(t)

    def status(self, t: float) -> BackendStatus:
        """Temperature, power, outputs and fault at ``t`` (None where the scene models none)."""
        self._advance(t, "status")
        info: dict[str, object] = {"fault": self._fault, "output_on": self._output_on}
        for report in self._reporters:
            report(info)
        return BackendStatus(**info)  # type: ignore[arg-type]

    def describe(self) -> str:
        """``simulated (scene NAME)``."""
        return f"simulated (scene {self.scene.name})"

    def close(self) -> None:
        """Outputs off, stop the simulation; later calls raise :class:`BackendError`.

        Safe to call twice.
        """
        if not self._closed and self._t is not None:
            self._output_on = False
            self._transport.submit(np.zeros(3), self._t)
        self._closed = True

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def output_on(self) -> bool:
        """The outputs are switched on."""
        return self._output_on

    def __repr__(self) -> str:
        return f"SimulatedCoilBackend(scene={self.scene.name!r}, parts={self.parts!r})"


def check_scene_limits(scene: Scene, current_limit_a: float, margin_a: float | None) -> None:
    """Refuse a scene whose coils effects could exceed the driver's limits.

    Every ``coils`` effect with a ``check_current_limit(limit_a, margin_a)`` method is
    asked; it returns None or a one-line reason.

    Raises
    ------
    BackendError
        Naming the scene, the effect and what would happen.
    """
    where = str(scene.source) if scene.source is not None else f"scene {scene.name}"
    for name, effect in scene.effects_in("coils").items():
        check = getattr(effect, "check_current_limit", None)
        why = None if check is None else check(current_limit_a, margin_a)
        if why:
            raise BackendError(f"{where}: effects.coils.{name}: {why}")
