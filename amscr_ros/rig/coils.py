"""Coil model of the 3-axis Helmholtz rig: calibration K, field <-> currents, current limit.

Field from currents is linear, ``H = K I`` (H in A/m, I in A, K in (A/m)/A), with K a
3x3 calibration matrix: diagonal by default (2500 (A/m)/A on every axis, so 20 A gives
50 kA/m), off-diagonal terms for cross-coupling. The kernels are module-level functions
vectorized over leading batch axes (``(..., 3)``); :class:`CoilCalibration` holds a
validated K and calls them.

The in-plane field of the model (model.md) is ``H = |H| (-sin phi, cos phi, 0)``: phi is
measured from +y, counter-clockwise positive seen from +z.

:func:`limit_currents` is the only place that bounds currents: a vector that needs more
than the limit on any coil is scaled down as a whole (direction kept) and flagged; a
per-coil ``np.clip`` after the scaling is a backstop against round-off only. Non-finite
input is an error, never clipped into range.

:func:`load_rig_config` reads ``config/rig.yaml`` into a validated :class:`RigConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.rig.errors import CoilError, RigConfigError, validate_array, validate_scalar

DEFAULT_COIL_CONSTANT: float = 2500.0
"""Default coil constant of every axis, (A/m)/A (20 A -> 50 kA/m)."""

DEFAULT_CURRENT_LIMIT_A: float = 20.0
"""Default per-coil current limit, A."""

MIN_CURRENT_LIMIT_A: float = 0.01
"""Smallest per-coil current limit accepted, A (below it nothing useful flows)."""

COIL_CONSTANT_RANGE: tuple[float, float] = (1.0, 1.0e7)
"""Physically meaningful range of K's singular values, (A/m)/A (a 20 cm Helmholtz pair of
100 turns is about 700 (A/m)/A); outside it a K is a unit mistake."""

MAX_SAFE_RAMP_S: float = 0.2
"""Longest safe ramp (watchdog, disable, clean stop) to exactly 0 A, s."""

MAX_CONDITION_NUMBER: float = 1.0e3
"""Largest accepted 2-norm condition number of K (a near-singular K amplifies errors)."""

FloatArray = NDArray[np.float64]


def _default_matrix() -> FloatArray:
    return np.diag(np.full(3, DEFAULT_COIL_CONSTANT))


def validate_calibration_matrix(
    k: ArrayLike, *, name: str = "coil calibration K ((A/m)/A)"
) -> FloatArray:
    """Return K as a read-only (3, 3) float array if finite, invertible and well-conditioned.

    Raises
    ------
    CoilError
        Wrong shape, a non-finite entry, a condition number above
        :data:`MAX_CONDITION_NUMBER` (singular K included), or coil constants outside
        :data:`COIL_CONSTANT_RANGE`.
    """
    arr = validate_array(name, k, error=CoilError)
    if arr.shape != (3, 3):
        raise CoilError(f"{name} must be a 3x3 matrix, got shape {arr.shape}")
    cond = float(np.linalg.cond(arr)) if np.any(arr) else np.inf
    if not np.isfinite(cond) or cond > MAX_CONDITION_NUMBER:
        raise CoilError(
            f"{name} must be invertible with condition number <= {MAX_CONDITION_NUMBER:g}, "
            f"got {cond:g}"
        )
    sv = np.linalg.svd(arr, compute_uv=False)
    low, high = COIL_CONSTANT_RANGE
    if sv[-1] < low or sv[0] > high:
        raise CoilError(
            f"{name} must have coil constants (singular values) in [{low:g}, {high:g}] "
            f"(A/m)/A, got {sv[-1]:.3g} to {sv[0]:.3g}"
        )
    out = arr.copy()
    out.flags.writeable = False
    return out


# --------------------------------------------------------------------------- kernels
def field_from_currents(k: ArrayLike, currents_a: ArrayLike) -> FloatArray:
    """Field ``H = K I`` for a batch of current vectors.

    Parameters
    ----------
    k : array_like, shape (3, 3)
        Calibration matrix, (A/m)/A.
    currents_a : array_like, shape (..., 3)
        Coil currents, A.

    Returns
    -------
    ndarray, shape (..., 3)
        Field, A/m.
    """
    k_arr = validate_array("coil calibration K ((A/m)/A)", k, shape=(3, 3), error=CoilError)
    i_arr = validate_array("coil currents (A)", currents_a, shape=(3,), error=CoilError)
    return i_arr @ k_arr.T


def currents_for_field(k: ArrayLike, field_a_per_m: ArrayLike) -> FloatArray:
    """Currents ``I = K^-1 H`` that produce a batch of fields (not limited).

    Parameters
    ----------
    k : array_like, shape (3, 3)
        Calibration matrix, (A/m)/A; must be invertible.
    field_a_per_m : array_like, shape (..., 3)
        Requested field, A/m.

    Returns
    -------
    ndarray, shape (..., 3)
        Currents, A. Pass them through :func:`limit_currents` before commanding them.
    """
    k_arr = validate_array("coil calibration K ((A/m)/A)", k, shape=(3, 3), error=CoilError)
    h_arr = validate_array("field (A/m)", field_a_per_m, shape=(3,), error=CoilError)
    flat = h_arr.reshape(-1, 3)
    try:
        sol = np.linalg.solve(k_arr, flat.T).T
    except np.linalg.LinAlgError as err:
        raise CoilError("coil calibration K ((A/m)/A) must be invertible") from err
    return cast(FloatArray, sol.reshape(h_arr.shape))  # float64 in, float64 out


def in_plane_field(magnitude_a_per_m: ArrayLike, direction_rad: ArrayLike) -> FloatArray:
    """In-plane field vector ``H = |H| (-sin phi, cos phi, 0)`` (model.md convention).

    Parameters
    ----------
    magnitude_a_per_m : array_like, shape (...)
        Field magnitude |H| >= 0, A/m.
    direction_rad : array_like, shape (...)
        Field direction phi, rad from +y, counter-clockwise positive; broadcast
        against the magnitude.

    Returns
    -------
    ndarray, shape (..., 3)
        Field, A/m.
    """
    if (
        type(magnitude_a_per_m) is float
        and type(direction_rad) is float
        and 0.0 <= magnitude_a_per_m < math.inf
        and math.isfinite(direction_rad)
    ):  # one field, the driver's hot path: no array validation needed
        m, p = magnitude_a_per_m, direction_rad
        return np.array([-m * math.sin(p), m * math.cos(p), 0.0])
    mag = validate_array("field magnitude (A/m)", magnitude_a_per_m, error=CoilError)
    phi = validate_array("field direction (rad)", direction_rad, error=CoilError)
    if np.any(mag < 0.0):
        raise CoilError(
            f"field magnitude (A/m) must be >= 0, got {float(mag[mag < 0.0].ravel()[0]):g}"
        )
    mag, phi = np.broadcast_arrays(mag, phi)
    return np.stack((-mag * np.sin(phi), mag * np.cos(phi), np.zeros_like(mag)), axis=-1)


def field_magnitude_direction(
    field_a_per_m: ArrayLike, *, reference_rad: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`in_plane_field`: in-plane magnitude and direction of a field.

    Parameters
    ----------
    field_a_per_m : array_like, shape (..., 3)
        Field, A/m. The z component is ignored (the model is planar).
    reference_rad : array_like, shape (...), optional
        If given, each direction is unwrapped to the 2 pi branch nearest this reference
        (rad), so that a sweep beyond +-pi has no wrap jumps; a zero field then gets the
        reference itself as its direction.

    Returns
    -------
    magnitude_a_per_m : ndarray, shape (...)
        sqrt(Hx^2 + Hy^2), A/m.
    direction_rad : ndarray, shape (...)
        atan2(-Hx, Hy) in (-pi, pi], or unwrapped near ``reference_rad``; 0 for a zero
        field without reference.
    """
    h = validate_array("field (A/m)", field_a_per_m, shape=(3,), error=CoilError)
    mag = np.hypot(h[..., 0], h[..., 1])
    phi = np.arctan2(-h[..., 0], h[..., 1])
    if reference_rad is not None:
        ref = validate_array("reference direction (rad)", reference_rad, error=CoilError)
        phi = phi + 2.0 * np.pi * np.round((ref - phi) / (2.0 * np.pi))
        phi = np.where(mag > 0.0, phi, ref)
    return mag, np.asarray(phi, dtype=np.float64)


class LimitedCurrents(NamedTuple):
    """Result of :func:`limit_currents`.

    Attributes
    ----------
    currents_a : ndarray, shape (..., 3)
        Currents to command, A; ``|I_k| <= limit`` guaranteed.
    scale : ndarray, shape (...)
        Factor applied to the whole vector, in (0, 1]; 1 if not saturated.
    saturated : ndarray of bool, shape (...)
        True where the request needed more than the limit on some coil.
    """

    currents_a: FloatArray
    scale: FloatArray
    saturated: NDArray[np.bool_]


def limit_currents(
    currents_a: ArrayLike, limit_a: float = DEFAULT_CURRENT_LIMIT_A
) -> LimitedCurrents:
    """Scale current vectors down as a whole so that no coil exceeds the limit.

    Parameters
    ----------
    currents_a : array_like, shape (..., 3)
        Requested currents, A. NaN or infinity is an error.
    limit_a : float
        Per-coil limit, A (> 0, finite).

    Returns
    -------
    LimitedCurrents
        ``(currents_a, scale, saturated)``: a vector whose largest ``|I_k|`` exceeds the
        limit is multiplied by ``limit / max|I_k|`` (direction kept, largest coil exactly
        at the limit) and flagged; then every coil is clipped to ``[-limit, limit]`` as a
        round-off backstop that can never be exceeded.

    Raises
    ------
    CoilError
        Non-finite currents or an invalid limit.
    """
    if (
        type(limit_a) is float
        and 0.0 < limit_a < math.inf
        and isinstance(currents_a, np.ndarray)
        and currents_a.shape == (3,)
        and currents_a.dtype == np.float64
    ):  # one vector, the driver's hot path: the same rule on three floats
        one = _limit_one(currents_a.tolist(), limit_a)
        if one is not None:
            return one
    limit = validate_scalar(
        "current limit", limit_a, low=0.0, low_open=True, unit="A", error=CoilError
    )
    i_arr = validate_array("requested coil currents (A)", currents_a, shape=(3,), error=CoilError)
    peak = np.max(np.abs(i_arr), axis=-1)
    saturated = peak > limit
    # limit / peak only where peak > limit: no division by zero, no overflow.
    scale = np.where(saturated, limit / np.where(saturated, peak, 1.0), 1.0)
    limited = np.clip(i_arr * scale[..., None], -limit, limit)
    return LimitedCurrents(limited, np.asarray(scale, dtype=np.float64), np.asarray(saturated))


def _limit_one(values: list[float], limit: float) -> LimitedCurrents | None:
    """:func:`limit_currents` of one finite vector in plain floats; None if not finite."""
    if not all(math.isfinite(v) for v in values):
        return None  # the validating path names the culprit
    peak = max(abs(v) for v in values)
    saturated = peak > limit
    scale = limit / peak if saturated else 1.0
    limited = [min(max(v * scale, -limit), limit) for v in values]
    return LimitedCurrents(np.array(limited), np.asarray(scale), np.asarray(saturated))


# ----------------------------------------------------------------------- calibration
@dataclass(frozen=True, eq=False)
class CoilCalibration:
    """A validated coil calibration matrix K.

    Parameters
    ----------
    matrix : array_like, shape (3, 3)
        K in (A/m)/A: column j is the field per ampere in coil j. Default
        ``diag(2500, 2500, 2500)``. Must be finite and well-conditioned
        (cond <= :data:`MAX_CONDITION_NUMBER`); stored read-only.

    Attributes
    ----------
    inverse : ndarray, shape (3, 3)
        K^-1 in A/(A/m).
    """

    matrix: FloatArray = field(default_factory=_default_matrix)
    inverse: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        k = validate_calibration_matrix(self.matrix)
        inv = np.linalg.inv(k)
        inv.flags.writeable = False
        object.__setattr__(self, "matrix", k)
        object.__setattr__(self, "inverse", inv)

    @classmethod
    def diagonal(cls, gains: ArrayLike = DEFAULT_COIL_CONSTANT) -> CoilCalibration:
        """A diagonal K from one gain or three per-axis gains, (A/m)/A."""
        g = validate_array("coil gains ((A/m)/A)", gains, error=CoilError)
        return cls(np.diag(np.broadcast_to(g, (3,)).astype(np.float64)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CoilCalibration):
            return NotImplemented
        return bool(np.array_equal(self.matrix, other.matrix))

    __hash__ = None  # type: ignore[assignment]

    def field(self, currents_a: ArrayLike) -> FloatArray:
        """Field ``K I`` (A/m, shape (..., 3)) of currents (A, shape (..., 3))."""
        return field_from_currents(self.matrix, currents_a)

    def currents(self, field_a_per_m: ArrayLike) -> FloatArray:
        """Unlimited currents ``K^-1 H`` (A, shape (..., 3)) for a field (A/m, shape (..., 3))."""
        if (
            isinstance(field_a_per_m, np.ndarray)
            and field_a_per_m.shape == (3,)
            and field_a_per_m.dtype == np.float64
            and all(math.isfinite(v) for v in field_a_per_m.tolist())
        ):  # one finite field: the driver's hot path
            return self.inverse @ field_a_per_m
        h = validate_array("field (A/m)", field_a_per_m, shape=(3,), error=CoilError)
        return h @ self.inverse.T

    def max_in_plane_current_per_field(self) -> float:
        """Largest ``max_k |I_k|`` per A/m over all in-plane directions, A/(A/m).

        Row k of K^-1 gives ``I_k = |H| (-r_k0 sin phi + r_k1 cos phi)``, whose maximum
        over phi is ``|H| hypot(r_k0, r_k1)``.
        """
        return float(np.max(np.hypot(self.inverse[:, 0], self.inverse[:, 1])))


# ------------------------------------------------------------------------ rig config
@dataclass(frozen=True)
class RigConfig:
    """Calibration and limits of the rig (``config/rig.yaml``), all in SI units.

    Parameters
    ----------
    calibration : CoilCalibration
        Model K of the rig.
    current_limit_a : float
        Per-coil current limit, A, in [0.01, 1e4].
    working_field_a_per_m : float
        Field magnitude of the experiments, A/m; must be reachable in every in-plane
        direction without saturating.
    max_field_a_per_m : float
        Largest field magnitude a request may ask for, A/m (>= working field).
    ramp_tau_s : float
        Time constant of the driver's first-order current ramp, s (0 = immediate).
    command_timeout_s : float
        Watchdog: with no request for this long the driver ramps to 0 A, s (> 0;
        infinity disables the watchdog).
    safe_ramp_s : float
        Duration of the safe ramp, the straight line to exactly 0 A that the watchdog, a
        disable and a clean stop take whatever ``ramp_tau_s`` is, s, in [0.001, 0.2].
    overcurrent_margin_a : float
        The driver trips (latched) when a *measured* current exceeds
        ``current_limit_a + overcurrent_margin_a``; the margin covers the current
        sensors' noise, A, in [0.001, 0.1 current_limit_a].
    tracking_tolerance_a, tracking_tolerance_rel : float
        The driver trips (latched) when a *measured* current differs from the commanded
        one by more than ``tracking_tolerance_a + tracking_tolerance_rel |commanded|``
        (a supply that switched itself off or runs into its voltage limit), A in
        [``overcurrent_margin_a``, 1e4] (at least the margin, so that the scene check of
        the sensors' noise against the margin covers this check too) and a fraction in
        [0, 0.5].
    tracking_settle_s : float
        Settling allowance of the tracking check, s, in [0.001, 10]: a coil is checked
        once its commanded current has moved slower than ``tolerance / tracking_settle_s``
        for this long (the ramp, the coil's L/R lag, the supply's latency; a backend adds
        its own read-back lag, ``measurement_lag_s``).
    coil_resistance_ohm : float
        DC resistance of one coil (pair) with its leads, ohm, in [1e-3, 100]; the scpi
        backend's default voltage compliance is ``coil_resistance_ohm x current_limit_a``
        (the voltage the supply needs to push the limit through the coil).
    temperature_limit_c : float
        The driver faults above this coil temperature, deg C.
    power_limit_w : float
        The driver faults above this total coil power, W.
    """

    calibration: CoilCalibration = field(default_factory=CoilCalibration)
    current_limit_a: float = DEFAULT_CURRENT_LIMIT_A
    working_field_a_per_m: float = 30_000.0
    max_field_a_per_m: float = 50_000.0
    ramp_tau_s: float = 0.05
    command_timeout_s: float = 0.5
    safe_ramp_s: float = 0.1
    overcurrent_margin_a: float = 0.2
    tracking_tolerance_a: float = 0.5
    tracking_tolerance_rel: float = 0.05
    tracking_settle_s: float = 0.1
    coil_resistance_ohm: float = 2.0
    temperature_limit_c: float = 70.0
    power_limit_w: float = 1500.0

    def __post_init__(self) -> None:
        if not isinstance(self.calibration, CoilCalibration):
            raise RigConfigError(
                f"calibration must be a CoilCalibration, got {type(self.calibration).__name__}"
            )
        e = RigConfigError
        limit = validate_scalar(
            "current_limit_a",
            self.current_limit_a,
            low=MIN_CURRENT_LIMIT_A,
            high=1e4,
            unit="A",
            error=e,
        )
        max_field = validate_scalar(
            "max_field_a_per_m",
            self.max_field_a_per_m,
            low=1.0,
            high=1e7,
            unit="A/m",
            error=e,
        )
        work = validate_scalar(
            "working_field_a_per_m",
            self.working_field_a_per_m,
            low=0.0,
            high=max_field,
            unit="A/m",
            error=e,
        )
        validate_scalar("ramp_tau_s", self.ramp_tau_s, low=0.0, high=60.0, unit="s", error=e)
        validate_scalar(
            "command_timeout_s",
            self.command_timeout_s,
            low=0.0,
            low_open=True,
            allow_inf=True,
            unit="s",
            error=e,
        )
        validate_scalar(
            "safe_ramp_s", self.safe_ramp_s, low=1e-3, high=MAX_SAFE_RAMP_S, unit="s", error=e
        )
        validate_scalar(
            "overcurrent_margin_a",
            self.overcurrent_margin_a,
            low=1e-3,
            high=0.1 * limit,
            unit="A",
            error=e,
        )
        validate_scalar(
            "tracking_tolerance_a",
            self.tracking_tolerance_a,
            low=float(self.overcurrent_margin_a),
            high=1e4,
            unit="A",
            error=e,
        )
        validate_scalar(
            "tracking_tolerance_rel", self.tracking_tolerance_rel, low=0.0, high=0.5, error=e
        )
        validate_scalar(
            "tracking_settle_s", self.tracking_settle_s, low=1e-3, high=10.0, unit="s", error=e
        )
        validate_scalar(
            "coil_resistance_ohm",
            self.coil_resistance_ohm,
            low=1e-3,
            high=100.0,
            unit="ohm",
            error=e,
        )
        validate_scalar(
            "temperature_limit_c",
            self.temperature_limit_c,
            low=-50.0,
            high=500.0,
            unit="degC",
            error=e,
        )
        validate_scalar(
            "power_limit_w",
            self.power_limit_w,
            low=0.0,
            low_open=True,
            allow_inf=True,
            unit="W",
            error=e,
        )
        need = work * self.calibration.max_in_plane_current_per_field()
        if need > limit * (1.0 + 1e-12):
            raise RigConfigError(
                f"working_field_a_per_m={work:g} A/m needs up to {need:.3g} A in some in-plane "
                f"direction, above current_limit_a={limit:g} A"
            )
        for name in (
            "current_limit_a",
            "working_field_a_per_m",
            "max_field_a_per_m",
            "ramp_tau_s",
            "command_timeout_s",
            "safe_ramp_s",
            "overcurrent_margin_a",
            "tracking_tolerance_a",
            "tracking_tolerance_rel",
            "tracking_settle_s",
            "coil_resistance_ohm",
            "temperature_limit_c",
            "power_limit_w",
        ):
            object.__setattr__(self, name, float(getattr(self, name)))


RIG_CONFIG_KEYS: tuple[str, ...] = (
    "coil_constant_matrix",
    *(f.name for f in dataclasses.fields(RigConfig) if f.name != "calibration"),
)
"""Keys of ``config/rig.yaml``; ``coil_constant_matrix`` holds the rows of K in (A/m)/A."""


def smallest_current_limit_a(config: RigConfig) -> tuple[float, str]:
    """The smallest ``current_limit_a`` (A) the rest of ``config`` accepts, and why.

    Two things bound a lowered limit from below: the working field must be reachable in
    every in-plane direction (``working_field_a_per_m x max_k |row k of K^-1|``), and the
    over-current margin may be at most 10 % of the limit. The reason names the one that
    decides, with its numbers.
    """
    work = config.working_field_a_per_m
    need = work * config.calibration.max_in_plane_current_per_field()
    margin = config.overcurrent_margin_a
    for_margin = margin / 0.1
    if need >= for_margin and need >= MIN_CURRENT_LIMIT_A:
        return need, (
            f"the working field {work:g} A/m (working_field_a_per_m of the rig config) needs "
            f"{need:.4g} A in some in-plane direction"
        )
    if for_margin >= MIN_CURRENT_LIMIT_A:
        return for_margin, (
            f"the over-current margin {margin:g} A (overcurrent_margin_a of the rig config) "
            "may be at most 10 % of the limit"
        )
    return MIN_CURRENT_LIMIT_A, "below it nothing useful flows"


def rig_config_from_dict(data: Any, *, source: str = "rig config") -> RigConfig:
    """Build a :class:`RigConfig` from a parsed ``rig.yaml`` mapping (missing keys: defaults)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise RigConfigError(f"{source}: must be a mapping with keys {', '.join(RIG_CONFIG_KEYS)}")
    unknown = [k for k in data if k not in RIG_CONFIG_KEYS]
    if unknown:
        raise RigConfigError(
            f"{source}: unknown key {unknown[0]!r}; known keys: {', '.join(RIG_CONFIG_KEYS)}"
        )
    kwargs = {k: v for k, v in data.items() if k != "coil_constant_matrix"}
    try:
        if "coil_constant_matrix" in data:
            kwargs["calibration"] = CoilCalibration(data["coil_constant_matrix"])
        return RigConfig(**kwargs)
    except (CoilError, RigConfigError) as err:
        raise RigConfigError(f"{source}: {err}") from err


def load_rig_config(path: str | Path | None = None) -> RigConfig:
    """Load and validate the rig configuration.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        A rig YAML file, or a bare name of a file in the package's ``config/`` (the one
        rule of :func:`amscr_ros.config_paths.resolve_config`: ``rig`` is
        ``config/rig.yaml``); default ``config/rig.yaml``.

    Returns
    -------
    RigConfig

    Raises
    ------
    RigConfigError
        Missing or unreadable file, YAML syntax error, unknown key, or invalid value;
        the message names the file and the culprit.
    """
    from amscr_ros.config_paths import config_path, read_config_yaml

    if path is None:
        path = config_path("rig.yaml")
    where, data = read_config_yaml("", path, what="rig config", error=RigConfigError)
    return rig_config_from_dict(data, source=str(where))
