"""The simulated rig's coil effects, and the coil models they install.

Each effect is a frozen dataclass registered in the ``coils`` group of the scene
registry (:func:`amscr_ros.rig.scene.register_effect`); a scene that does not name an
effect does not build it. An effect takes part in the
:class:`~amscr_ros.rig.backends.simulated.SimulatedCoilBackend` through its
``install_on_backend(builder)``, which adds one part to the pipeline::

    command -> [dac_quantization] -> [command_latency] -> coil plant -> actual current
    actual current -> [current_noise] -> measured current
    actual current -> [thermal] (I^2 R heating, trip) -> status
    actual current -> K_true ([calibration_mismatch], else the model K) -> true field

The coil plant is ideal (:class:`IdealCoilPlant`) or :class:`LRCoilPlant`
(``L dI/dt = V - R I`` with the supply voltage limit, integrated exactly by the kernel
:func:`lr_current_step`). The camera's effects live in
:mod:`amscr_ros.rig.camera_effects`, the robot's in :mod:`amscr_ros.rig.plant`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.rig.coils import validate_calibration_matrix
from amscr_ros.rig.errors import BackendError, CoilError
from amscr_ros.rig.scene import check_number, check_parameter, register_effect

if TYPE_CHECKING:
    from amscr_ros.rig.backends.simulated import BackendBuilder

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z")

__all__ = [
    "CalibrationMismatch",
    "CoilResponse",
    "CommandLatency",
    "CurrentNoise",
    "DacQuantization",
    "IdealCoilPlant",
    "LRCoilPlant",
    "Thermal",
    "ThermalModel",
    "lr_current_step",
    "quantize_currents",
]


# ------------------------------------------------------------------------ coil models
class IdealCoilPlant:
    """Ideal coil: the actual current jumps to the command. Base of the coil plants.

    ``observers`` are called ``(t0, t1, i0, i1)`` for every interval the plant advances
    over (the thermal model heats with them).
    """

    name = "ideal_coil"

    def __init__(self) -> None:
        self.t: float | None = None
        self.current = np.zeros(3)
        self.target = np.zeros(3)
        self.observers: list[Callable[[float, float, FloatArray, FloatArray], None]] = []

    def set_target(self, currents_a: FloatArray) -> None:
        self.target = currents_a
        self.current = currents_a.copy()

    def _integrate(self, i0: FloatArray, dt: float) -> FloatArray:
        return i0

    def advance_to(self, t: float) -> None:
        if self.t is None:
            self.t = t
            return
        if t <= self.t:
            return
        i0 = self.current
        i1 = self._integrate(i0, t - self.t)
        for observe in self.observers:
            observe(self.t, t, i0, i1)
        self.current = i1
        self.t = t


def lr_current_step(
    i0: float,
    command: float,
    dt: float,
    *,
    inductance_h: float,
    resistance_ohm: float,
    supply_voltage_v: float,
    controller_gain_ohm: float,
) -> float:
    """Exact current of one coil after ``dt`` seconds of a constant command.

    The amplifier applies ``V = clip(R c + k_p (c - I), -V_max, V_max)`` to the coil,
    ``L dI/dt = V - R I``. Inside the unsaturated band the current relaxes to the
    command ``c`` with tau = L / (R + k_p); in saturation it relaxes to +-V_max / R with
    tau = L / R. The solution is exponential in each band; the band boundaries are
    crossed at analytically computed times (at most two crossings).

    Parameters
    ----------
    i0 : float
        Current at the start, A.
    command : float
        Commanded current c, A.
    dt : float
        Duration, s (>= 0).
    inductance_h, resistance_ohm, supply_voltage_v, controller_gain_ohm : float
        L (H), R (ohm), V_max (V), k_p (ohm; 0 = open-loop ``V = clip(R c)``).

    Returns
    -------
    float
        Current after ``dt``, A.
    """
    L, R, vmax, kp = inductance_h, resistance_ohm, supply_voltage_v, controller_gain_ohm
    if kp == 0.0:
        a = min(max(R * command, -vmax), vmax) / R
        return a + (i0 - a) * math.exp(-dt * R / L)
    lo = command - (vmax - R * command) / kp  # below lo: V = +vmax
    hi = command + (vmax + R * command) / kp  # above hi: V = -vmax
    i, remaining = i0, dt
    band = 1 if i < lo else (-1 if i > hi else 0)  # +1: saturated at +vmax
    for _ in range(4):
        if band == 0:
            a, tau, low_b, high_b = command, L / (R + kp), lo, hi
        elif band == 1:
            a, tau, low_b, high_b = vmax / R, L / R, -math.inf, lo
        else:
            a, tau, low_b, high_b = -vmax / R, L / R, hi, math.inf
        if low_b <= a <= high_b or a == i:
            break
        boundary = high_b if a > i else low_b
        t_cross = tau * math.log((i - a) / (boundary - a))
        if t_cross >= remaining:
            break
        i, remaining = boundary, remaining - t_cross
        band += -1 if a > i else 1
    return a + (i - a) * math.exp(-remaining / tau)


class LRCoilPlant(IdealCoilPlant):
    """The L/R coil of :class:`CoilResponse`, integrated exactly per interval."""

    name = "coil_response"

    def __init__(self, effect: CoilResponse) -> None:
        super().__init__()
        self._params = dict(
            inductance_h=effect.inductance_h,
            resistance_ohm=effect.resistance_ohm,
            supply_voltage_v=effect.supply_voltage_v,
            controller_gain_ohm=effect.controller_gain_ohm,
        )
        self.resistance_ohm = effect.resistance_ohm

    def set_target(self, currents_a: FloatArray) -> None:
        self.target = currents_a

    def _integrate(self, i0: FloatArray, dt: float) -> FloatArray:
        p = self._params
        return np.array(
            [lr_current_step(float(i0[k]), float(self.target[k]), dt, **p) for k in range(3)]
        )

    def report(self, info: dict[str, object]) -> None:
        info.setdefault("power_w", float(self.resistance_ohm * np.sum(self.current**2)))


class ThermalModel:
    """Per-coil temperature: C dT/dt = R I^2 - (T - T_amb) / R_th, exact per interval."""

    name = "thermal"

    def __init__(self, effect: Thermal) -> None:
        self.effect = effect
        self.temperature_c = np.full(3, effect.ambient_c)
        self.tau_s = effect.thermal_resistance_k_per_w * effect.heat_capacity_j_per_k
        self.power_w = 0.0

    def observe(self, t0: float, t1: float, i0: FloatArray, i1: FloatArray) -> None:
        e = self.effect
        p = e.resistance_ohm * 0.5 * (i0**2 + i1**2)  # W per coil, trapezoid over the interval
        t_ss = e.ambient_c + p * e.thermal_resistance_k_per_w
        self.temperature_c = t_ss + (self.temperature_c - t_ss) * math.exp(-(t1 - t0) / self.tau_s)
        self.power_w = float(e.resistance_ohm * np.sum(i1**2))

    def report(self, info: dict[str, object]) -> None:
        hottest = int(np.argmax(self.temperature_c))
        t_max = float(self.temperature_c[hottest])
        info["temperature_c"] = t_max
        info.setdefault("power_w", self.power_w)
        if t_max > self.effect.trip_c and info.get("fault") is None:
            info["fault"] = (
                f"coil over-temperature: coil {AXES[hottest]} at {t_max:.1f} degC "
                f"> trip {self.effect.trip_c:g} degC"
            )


# --------------------------------------------------------------------- coil effects
@register_effect("coils", "coil_response")
@dataclass(frozen=True)
class CoilResponse:
    """First-order L/R current response of each coil with a supply voltage limit.

    Parameters
    ----------
    inductance_h : float
        Coil inductance L, H, in [1e-6, 10]. Helmholtz pairs of this size: 10-50 mH.
    resistance_ohm : float
        Coil resistance R, ohm, in [1e-3, 100].
    supply_voltage_v : float
        Amplifier voltage limit V_max, V, in [0.1, 1000]; currents above V_max / R are
        unreachable.
    controller_gain_ohm : float
        Proportional gain k_p of the amplifier's current loop, V/A, in [0, 1e5]; 0 means
        the open-loop voltage ``R c`` (tau = L / R), larger values speed the response up
        (tau = L / (R + k_p)) until the voltage limit is hit.
    """

    inductance_h: float = 0.03
    resistance_ohm: float = 2.0
    supply_voltage_v: float = 48.0
    controller_gain_ohm: float = 0.0

    def __post_init__(self) -> None:
        check_number(self, "inductance_h", low=1e-6, high=10.0, unit="H")
        check_number(self, "resistance_ohm", low=1e-3, high=100.0, unit="ohm")
        check_number(self, "supply_voltage_v", low=0.1, high=1000.0, unit="V")
        check_number(self, "controller_gain_ohm", low=0.0, high=1e5, unit="ohm")

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Replace the ideal coil plant by the L/R model."""
        builder.plant = LRCoilPlant(self)
        builder.reporters.append(builder.plant.report)
        builder.parts.append("coil_response")


@register_effect("coils", "current_noise")
@dataclass(frozen=True)
class CurrentNoise:
    """Gaussian noise of the current sensors (the field itself is not noisy).

    Parameters
    ----------
    sigma_a : float
        Standard deviation of each measured current, A, in [0, 1]. With the driver's
        limits known, noise whose 6 sigma exceed the over-current margin is refused
        (it would trip the driver at full scale).
    """

    sigma_a: float = 0.005

    def __post_init__(self) -> None:
        check_number(self, "sigma_a", low=0.0, high=1.0, unit="A")

    def check_current_limit(self, limit_a: float, margin_a: float | None) -> str | None:
        """A reason to refuse the noise for the driver's limits, or None."""
        if margin_a is not None and 6.0 * self.sigma_a > margin_a:
            return (
                f"sigma_a={self.sigma_a:g} A: 6 sigma ({6.0 * self.sigma_a:g} A) exceed the "
                f"over-current margin {margin_a:g} A, so the driver would trip at full scale "
                "on noise alone; lower sigma_a or raise overcurrent_margin_a in rig.yaml"
            )
        return None

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Add noise to the measured currents (seeded stream ``coils.current_noise``)."""
        rng = builder.scene.rng("coils.current_noise")
        sigma = self.sigma_a
        builder.sensors.append(lambda i: i + rng.normal(0.0, sigma, 3))
        builder.parts.append("current_noise")


def quantize_currents(currents_a: FloatArray, *, bits: int, full_scale_a: float) -> FloatArray:
    """Currents as a bipolar ``bits``-bit DAC spanning +-``full_scale_a`` outputs them.

    The step (LSB) is ``2 full_scale_a / 2**bits``; codes run from ``-2**(bits-1)`` to
    ``2**(bits-1) - 1`` (so +full scale itself is one LSB out of reach).
    """
    lsb = 2.0 * full_scale_a / 2.0**bits
    codes = np.clip(np.round(currents_a / lsb), -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1.0)
    return codes * lsb


@register_effect("coils", "dac_quantization")
@dataclass(frozen=True)
class DacQuantization:
    """Quantization of the current commands by the amplifier's DAC.

    Parameters
    ----------
    bits : int
        DAC resolution, in [2, 32].
    full_scale_a : float
        The DAC spans +-full_scale_a, A, in [1e-3, 1000]. With the driver's limit known
        (the coil driver, rig_sim), a DAC whose rounding would output more than the limit
        for a command within it is refused.
    """

    bits: int = 16
    full_scale_a: float = 20.0

    def __post_init__(self) -> None:
        ok = (
            isinstance(self.bits, (int, np.integer))
            and not isinstance(self.bits, bool)
            and 2 <= self.bits <= 32
        )
        check_parameter(self, "bits", ok, "whole number in [2, 32]")
        check_number(self, "full_scale_a", low=1e-3, high=1000.0, unit="A")

    @property
    def lsb_a(self) -> float:
        """Quantization step, A."""
        return 2.0 * self.full_scale_a / 2.0**self.bits

    def max_output_a(self, limit_a: float) -> float:
        """Largest ``|output|`` for commands within ``+-limit_a``, A (at an end: monotone)."""
        ends = quantize_currents(
            np.array([limit_a, -limit_a]), bits=int(self.bits), full_scale_a=self.full_scale_a
        )
        return float(np.max(np.abs(ends)))

    def check_current_limit(self, limit_a: float, margin_a: float | None) -> str | None:
        """A reason to refuse the DAC for the driver's limit, or None."""
        worst = self.max_output_a(limit_a)
        if worst > limit_a:
            return (
                f"bits={self.bits}, full_scale_a={self.full_scale_a:g} A: a command of "
                f"{limit_a:g} A comes out as {worst:.6g} A, above current_limit_a "
                f"{limit_a:g} A; choose a full scale whose rounding stays within the limit "
                f"(e.g. full_scale_a={limit_a:g})"
            )
        return None

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Quantize every command before it is sent on."""
        bits, fs = int(self.bits), float(self.full_scale_a)
        builder.command_filters.append(lambda i: quantize_currents(i, bits=bits, full_scale_a=fs))
        builder.parts.append("dac_quantization")


@register_effect("coils", "thermal")
@dataclass(frozen=True)
class Thermal:
    """Coil heating by R I^2 with a thermal mass, cooling to ambient, and a trip.

    Parameters
    ----------
    resistance_ohm : float
        Coil resistance for the heating, ohm, in [1e-3, 100].
    heat_capacity_j_per_k : float
        Thermal mass C of one coil pair, J/K, in [1, 1e7] (about 2000-5000 J/K: a few kg
        of copper).
    thermal_resistance_k_per_w : float
        Thermal resistance R_th to ambient, K/W, in [1e-4, 100] (tau = R_th C).
    ambient_c : float
        Ambient and initial temperature, deg C, in [-40, 60].
    trip_c : float
        The backend reports a fault above this temperature, deg C, in (ambient_c, 300].
    """

    resistance_ohm: float = 2.0
    heat_capacity_j_per_k: float = 3000.0
    thermal_resistance_k_per_w: float = 0.1
    ambient_c: float = 25.0
    trip_c: float = 80.0

    def __post_init__(self) -> None:
        check_number(self, "resistance_ohm", low=1e-3, high=100.0, unit="ohm")
        check_number(self, "heat_capacity_j_per_k", low=1.0, high=1e7, unit="J/K")
        check_number(self, "thermal_resistance_k_per_w", low=1e-4, high=100.0, unit="K/W")
        check_number(self, "ambient_c", low=-40.0, high=60.0, unit="degC")
        check_number(
            self, "trip_c", low=float(self.ambient_c), low_open=True, high=300.0, unit="degC"
        )

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Heat the coils with the actual currents; report temperature, power, trip."""
        thermal = ThermalModel(self)
        builder.observers.append(thermal.observe)
        builder.reporters.append(thermal.report)
        builder.parts.append("thermal")


@register_effect("coils", "command_latency")
@dataclass(frozen=True)
class CommandLatency:
    """Transport delay between a command and its effect on the amplifiers.

    Parameters
    ----------
    delay_s : float
        Delay, s, in [0, 10].
    """

    delay_s: float = 0.005

    def __post_init__(self) -> None:
        check_number(self, "delay_s", low=0.0, high=10.0, unit="s")

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Queue commands for ``delay_s``."""
        builder.delay_s = float(self.delay_s)
        builder.parts.append("command_latency")


_Row = tuple[float, float, float]


@register_effect("coils", "calibration_mismatch")
@dataclass(frozen=True)
class CalibrationMismatch:
    """The rig's true K differs from the model K the driver inverts.

    ``K_true = Rz(rotation_z_rad) (I + diag(gain_error) + cross_coupling) K_model``:
    column j of the matrix in parentheses is coil j's field relative to its model gain.

    Parameters
    ----------
    gain_error : tuple of 3 float
        Relative gain error of each coil (0.02 = 2 % stronger), each in (-0.5, 0.5).
    cross_coupling : tuple of 3 rows of 3 float
        Relative field of coil j along axis i (row i, column j), off-diagonal entries in
        (-0.5, 0.5), diagonal 0.
    rotation_z_rad : float
        Rotation of the coil frame about z against the camera / model frame, rad, in
        [-pi, pi].
    """

    gain_error: _Row = (0.0, 0.0, 0.0)
    cross_coupling: tuple[_Row, _Row, _Row] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    rotation_z_rad: float = 0.0

    def __post_init__(self) -> None:
        gain = np.asarray(self.gain_error, dtype=float) if _is_numeric(self.gain_error) else None
        check_parameter(
            self,
            "gain_error",
            gain is not None and gain.shape == (3,) and bool(np.all(np.abs(gain) < 0.5)),
            "3 numbers, each in (-0.5, 0.5)",
        )
        coupling = (
            np.asarray(self.cross_coupling, dtype=float)
            if _is_numeric(self.cross_coupling)
            else None
        )
        check_parameter(
            self,
            "cross_coupling",
            coupling is not None
            and coupling.shape == (3, 3)
            and bool(np.all(np.abs(coupling) < 0.5))
            and bool(np.all(np.diag(coupling) == 0.0)),
            "3 rows of 3 numbers, off-diagonal in (-0.5, 0.5), diagonal 0",
        )
        check_number(self, "rotation_z_rad", low=-math.pi, high=math.pi, unit="rad")
        assert gain is not None and coupling is not None  # check_parameter raised otherwise
        object.__setattr__(self, "gain_error", tuple(float(g) for g in gain))
        object.__setattr__(
            self, "cross_coupling", tuple(tuple(float(c) for c in row) for row in coupling)
        )

    def true_matrix(self, k_model: ArrayLike) -> FloatArray:
        """K_true ((A/m)/A, shape (3, 3)) for a model K."""
        c, s = math.cos(self.rotation_z_rad), math.sin(self.rotation_z_rad)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        m = np.eye(3) + np.diag(self.gain_error) + np.asarray(self.cross_coupling)
        return rz @ m @ np.asarray(k_model, dtype=float)

    def install_on_backend(self, builder: BackendBuilder) -> None:
        """Make the true field use K_true."""
        try:
            builder.k_true = validate_calibration_matrix(
                self.true_matrix(builder.calibration.matrix),
                name="true coil calibration K_true ((A/m)/A)",
            )
        except CoilError as err:
            raise BackendError(f"effect coils.calibration_mismatch: {err}") from err
        builder.parts.append("calibration_mismatch")


def _is_numeric(value: object) -> bool:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return bool(np.all(np.isfinite(arr)))
