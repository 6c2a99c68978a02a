"""Programmable DC supplies over SCPI with PyVISA: one three-channel supply, or three.

:class:`ScpiCoilBackend` drives the three coils through bipolar (four-quadrant)
programmable supplies in constant-current operation: the current is the setpoint, the
voltage is the compliance. Each coil is one output channel; the outputs are either the
three channels of one instrument (``visa_resources`` has one name) or channel 1 of three
instruments (three names, in the order x, y, z).

What reaches an instrument (the driver has limited every command before; this backend
refuses anything beyond ``current_limit_a`` as a programming error):

- at open: ``*IDN?``, ``*RST``, ``*CLS``, the protection cleared; per output 0 A,
  output off, the output's range (``CURR? MAX``/``MIN``, ``VOLT? MAX``) must cover the
  limit and the compliance, or the backend refuses to open; the compliance voltage
  (``R x I_max`` of the rig config unless given) set and read back (``VOLT?``); the
  supply's I/O watchdog armed with ``supply_watchdog_s`` where the dialect has one (so
  that a driver process that dies leaves the outputs off), read back; the error queue
  must be empty;
- setpoints when they change, at most every ``supply_update_period_s`` (0 A at once);
- ``OUTP 1``/``OUTP 0`` on :meth:`ScpiCoilBackend.set_output`, read back;
- read-back of every output current, of every output's state while the outputs are on
  (``OUTP?``, where the dialect has it: an output the supply switched off by itself is
  a fault), and one ``SYST:ERR?`` per instrument every ``supply_poll_period_s`` (this
  traffic also keeps the supply's watchdog fed);
- at close: 0 A, outputs off, the watchdog disarmed, the sessions closed.

Any instrument error (a non-empty error queue), time-out, lost connection, unreadable
answer or an output that does not switch as told becomes a latched fault: every output
this backend can still reach gets 0 A and is switched off, and
:meth:`ScpiCoilBackend.status` reports the reason until the backend is closed (the
driver latches its e-stop; cleanup + configure opens the instruments again). Once
faulted, an instrument that timed out or lost its link is not asked again (each ask
would stall the driver's step for ``visa_timeout_s``; its currents read NaN), and the
others are read back every :data:`FAULTED_POLL_PERIOD_S` only.

The SCPI commands come from a :class:`ScpiDialect` (:data:`DIALECTS`), so another family
of supplies is a new entry, not new code. PyVISA is imported when a backend opens; the
VISA library is PyVISA's choice (``visa_library``): ``@py`` (pyvisa-py), ``@ivi`` (an
installed IVI VISA such as NI-VISA), or ``FILE@sim`` (pyvisa-sim); empty means the
simulated supplies shipped in ``config/instruments/bench_supply.yaml``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.rig.backends.base import AXES, BackendStatus
from amscr_ros.rig.errors import (
    BackendError,
    InstrumentError,
    validate_array,
    validate_scalar,
    validate_time,
)

FloatArray = NDArray[np.float64]

SIMULATED_INSTRUMENTS = "instruments/bench_supply.yaml"
"""The pyvisa-sim definitions used when ``visa_library`` is empty (under config/)."""

DEFAULT_RESOURCES: tuple[str, ...] = ("TCPIP0::coil-supply.sim::inst0::INSTR",)
"""The three-channel supply of the simulated definitions."""

WATCHDOG_SAFETY_FACTOR = 2.0
"""The driver's step period times this must not exceed ``supply_watchdog_s``: the
supply's watchdog is fed only by the traffic of the driver's steps."""

FAULTED_POLL_PERIOD_S = 1.0
"""After a fault, the outputs that still answer are read back at most this often, s (the
ones that timed out or lost their link are not asked again until the backend reopens:
each ask would stall the driver for ``visa_timeout_s``)."""

COMPLIANCE_READBACK_V = 1e-3
"""The compliance must read back within this (or 1e-4 relative, whichever is larger), V."""

MAX_ERRORS_READ = 10
"""Entries read from an error queue per poll (the first one is the fault's reason)."""

__all__ = [
    "DEFAULT_RESOURCES",
    "DIALECTS",
    "ScpiCoilBackend",
    "ScpiDialect",
    "ScpiSettings",
    "default_visa_library",
    "step_rate_problem",
]


@dataclass(frozen=True)
class ScpiDialect:
    """The SCPI commands of one family of supplies (``{channel}``, ``{value}``, ``{state}``).

    Attributes
    ----------
    name : str
        Registry name.
    description : str
        Which instruments speak it, for humans.
    identify : str
        The identification query, answered at open.
    reset : tuple of str
        Sent once at open, in order.
    select_channel : str or None
        Selects an output; None: the family has one output per instrument. Not sent to
        an instrument that drives one coil only.
    set_current, set_voltage : str
        Program the selected output's current (A) and voltage compliance (V).
    output : str
        Switch the selected output (``{state}`` 1 or 0).
    output_query : str or None
        Read back the selected output's state (answers 1/0 or ON/OFF): after every
        switch, and at every poll while the outputs are on (an output the supply switched
        off by itself, its watchdog or an interlock, is a fault). None where the family
        cannot tell.
    measure_current : str
        Read back the selected output's current, A.
    current_max, current_min, voltage_max : str
        The selected output's programmable range.
    voltage_query : str or None
        Reads back the selected output's voltage compliance, V (checked after it is set
        at open); None where the family cannot.
    error_query : str
        Pops the error queue; the answer starts with the error number (0: no error).
    watchdog_delay, watchdog_enable, watchdog_query : str or None
        The I/O watchdog (outputs off after ``{value}`` s without SCPI traffic); None
        where the family has none.
    """

    name: str
    description: str
    identify: str = "*IDN?"
    reset: tuple[str, ...] = ("*RST", "*CLS", "OUTP:PROT:CLE")
    select_channel: str | None = "INST:NSEL {channel}"
    set_current: str = "CURR {value:.6f}"
    set_voltage: str = "VOLT {value:.6f}"
    output: str = "OUTP {state:d}"
    output_query: str | None = "OUTP?"
    measure_current: str = "MEAS:CURR?"
    current_max: str = "CURR? MAX"
    current_min: str = "CURR? MIN"
    voltage_max: str = "VOLT? MAX"
    voltage_query: str | None = "VOLT?"
    error_query: str = "SYST:ERR?"
    watchdog_delay: str | None = "OUTP:PROT:WDOG:DEL {value:.6f}"
    watchdog_enable: str | None = "OUTP:PROT:WDOG {state:d}"
    watchdog_query: str | None = "OUTP:PROT:WDOG?"

    @property
    def has_watchdog(self) -> bool:
        """The family has an I/O watchdog this backend can arm."""
        return None not in (self.watchdog_delay, self.watchdog_enable, self.watchdog_query)


DIALECTS: dict[str, ScpiDialect] = {
    "inst_nsel": ScpiDialect(
        "inst_nsel",
        "multi-channel supplies with INSTrument:NSELect addressing and an output "
        "watchdog (the Keysight E36300 / N6700 family, the shipped simulated supplies)",
    ),
    "inst_nsel_no_watchdog": ScpiDialect(
        "inst_nsel_no_watchdog",
        "the same commands on supplies without an output watchdog (a dead driver then "
        "leaves the last setpoint on: use a hardware interlock)",
        watchdog_delay=None,
        watchdog_enable=None,
        watchdog_query=None,
    ),
}
"""SCPI dialects by name."""


def step_rate_problem(rate_hz: float, supply_watchdog_s: float) -> str | None:
    """Why the driver's step rate cannot feed the supply's watchdog, or None if it can.

    The scpi backend talks to the supplies only when the driver steps, so the step period
    ``1 / rate_hz`` (s) times :data:`WATCHDOG_SAFETY_FACTOR` must not exceed
    ``supply_watchdog_s`` (s; 0: not armed, anything goes).
    """
    if supply_watchdog_s <= 0.0 or not rate_hz > 0.0:
        return None
    period = 1.0 / rate_hz
    if WATCHDOG_SAFETY_FACTOR * period <= supply_watchdog_s:
        return None
    return (
        f"rate_hz={rate_hz:g} Hz steps every {period:g} s, too slow for supply_watchdog_s="
        f"{supply_watchdog_s:g} s (the steps feed the supplies' watchdog: "
        f"{WATCHDOG_SAFETY_FACTOR:g} x the period must not exceed it); raise rate_hz to at "
        f"least {WATCHDOG_SAFETY_FACTOR / supply_watchdog_s:g} Hz or supply_watchdog_s"
    )


def default_visa_library() -> str:
    """``<config>/instruments/bench_supply.yaml@sim``: the simulated supplies."""
    from amscr_ros.config_paths import config_path

    return f"{config_path(SIMULATED_INSTRUMENTS)}@sim"


@dataclass(frozen=True)
class ScpiSettings:
    """How the SCPI backend reaches its supplies (validated; see the module docstring).

    Parameters
    ----------
    visa_resources : tuple of str
        One VISA resource name (three channels: x, y, z) or three (channel 1 of each).
    visa_library : str
        PyVISA's library: ``""`` (the shipped simulated supplies), ``"@py"``,
        ``"@ivi"``, or ``"FILE@sim"``.
    supply_dialect : str
        A key of :data:`DIALECTS`.
    visa_timeout_s : float
        Time-out of every read, s, in [0.01, 10].
    supply_compliance_v : float
        Voltage compliance of every output, V, in [0.1, 1000], or 0 (the default) for
        ``R x I_max``: the rig config's ``coil_resistance_ohm`` times its (or the node's)
        ``current_limit_a`` (2 ohm x 20 A = 40 V for the shipped rig.yaml). At or above
        ``R I_max`` the supply regulates the current up to the limit; below, it runs into
        the voltage limit and delivers less (the driver's tracking check then trips).
    supply_watchdog_s : float
        The supplies' I/O watchdog delay, s, in [0.05, 60], or 0 to leave it off (only
        with a dialect that has none, or on purpose).
    supply_poll_period_s : float
        Read-back of the currents and of the error queues, s, in [0.001, 1]; also the
        longest time an instrument error goes unnoticed. Must be below the watchdog.
    supply_update_period_s : float
        Shortest time between two setpoint writes, s, in [0, 1] (0 A goes at once).
    """

    visa_resources: tuple[str, ...] = DEFAULT_RESOURCES
    visa_library: str = ""
    supply_dialect: str = "inst_nsel"
    visa_timeout_s: float = 0.5
    supply_compliance_v: float = 0.0
    supply_watchdog_s: float = 0.5
    supply_poll_period_s: float = 0.02
    supply_update_period_s: float = 0.005

    def __post_init__(self) -> None:
        e = BackendError
        res = self.visa_resources
        if isinstance(res, str):
            res = tuple(r.strip() for r in res.split(",") if r.strip())
        if not isinstance(res, (tuple, list)) or not all(isinstance(r, str) and r for r in res):
            raise e(f"visa_resources must be VISA resource names, got {res!r}")
        if len(res) not in (1, 3):
            raise e(
                "visa_resources must name one three-channel supply or three supplies "
                f"(x, y, z), got {len(res)}: {list(res)}"
            )
        if len(set(res)) != len(res):
            raise e(f"visa_resources must be distinct, got {list(res)}")
        object.__setattr__(self, "visa_resources", tuple(res))
        if not isinstance(self.visa_library, str):
            raise e(f"visa_library must be a string, got {self.visa_library!r}")
        if self.supply_dialect not in DIALECTS:
            raise e(
                f"supply_dialect {self.supply_dialect!r} is unknown; known dialects: "
                f"{', '.join(sorted(DIALECTS))}"
            )
        for name, low, high, unit in (
            ("visa_timeout_s", 0.01, 10.0, "s"),
            ("supply_poll_period_s", 1e-3, 1.0, "s"),
            ("supply_update_period_s", 0.0, 1.0, "s"),
        ):
            value = validate_scalar(
                name, getattr(self, name), low=low, high=high, unit=unit, error=e
            )
            object.__setattr__(self, name, value)
        volts = validate_scalar(
            "supply_compliance_v",
            self.supply_compliance_v,
            low=0.0,
            high=1000.0,
            unit="V",
            error=e,
        )
        if 0.0 < volts < 0.1:
            raise e(
                f"supply_compliance_v must be 0 (R x I_max) or in [0.1, 1000] V, got {volts:g}"
            )
        object.__setattr__(self, "supply_compliance_v", volts)
        wd = validate_scalar(
            "supply_watchdog_s", self.supply_watchdog_s, low=0.0, high=60.0, unit="s", error=e
        )
        object.__setattr__(self, "supply_watchdog_s", wd)
        if wd != 0.0:
            if not DIALECTS[self.supply_dialect].has_watchdog:
                raise e(
                    f"supply_watchdog_s={wd:g} s: dialect {self.supply_dialect!r} has no "
                    "output watchdog; set supply_watchdog_s to 0"
                )
            if wd < 0.05:
                raise e(f"supply_watchdog_s must be 0 or in [0.05, 60] s, got {wd:g}")
            if self.supply_poll_period_s >= 0.5 * wd:
                raise e(
                    f"supply_poll_period_s={self.supply_poll_period_s:g} s must be below "
                    f"half the watchdog ({wd:g} s), or the traffic would not keep it fed"
                )

    @property
    def dialect(self) -> ScpiDialect:
        """The :class:`ScpiDialect` named by ``supply_dialect``."""
        return DIALECTS[self.supply_dialect]

    @property
    def channels(self) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
        """(instrument index, channel number) of the coils x, y, z."""
        if len(self.visa_resources) == 1:
            return ((0, 1), (0, 2), (0, 3))
        return ((0, 1), (1, 1), (2, 1))


_OPTION_NAMES = tuple(ScpiSettings.__dataclass_fields__)


class ScpiCoilBackend:
    """Coils on programmable SCPI supplies (see the module docstring).

    Parameters
    ----------
    settings : ScpiSettings
        Resources, VISA library, dialect, compliance, watchdog, periods.
    current_limit_a : float
        The driver's per-coil limit, A: the outputs' range must cover it, and a command
        above it is refused.
    coil_resistance_ohm : float, optional
        The coils' resistance, ohm: with ``supply_compliance_v`` 0 the compliance is
        ``coil_resistance_ohm x current_limit_a`` (required then).

    Attributes
    ----------
    compliance_v : float
        The voltage compliance set on (and read back from) every output, V.

    Raises
    ------
    InstrumentError
        An instrument cannot be opened, does not answer, reports an error while it is
        set up, its compliance or its watchdog does not read back as set.
    BackendError
        Invalid settings, or an output whose range cannot reach the limit or the
        compliance voltage.
    """

    name = "scpi"

    OPTIONS: tuple[str, ...] = _OPTION_NAMES
    """Keyword options of :meth:`from_config` (the coil driver's parameters of the same names)."""

    def __init__(
        self,
        settings: ScpiSettings,
        *,
        current_limit_a: float,
        coil_resistance_ohm: float | None = None,
    ) -> None:
        if not isinstance(settings, ScpiSettings):
            raise BackendError(f"settings must be ScpiSettings, got {type(settings).__name__}")
        self.settings = settings
        self.current_limit_a = validate_scalar(
            "current_limit_a",
            current_limit_a,
            low=0.0,
            low_open=True,
            unit="A",
            error=BackendError,
        )
        self._compliance_derived = settings.supply_compliance_v == 0.0
        if not self._compliance_derived:
            self.compliance_v = settings.supply_compliance_v
        elif coil_resistance_ohm is None:
            raise BackendError(
                "supply_compliance_v=0 (R x I_max) needs the coils' resistance: give "
                "coil_resistance_ohm (rig.yaml) or a supply_compliance_v in [0.1, 1000] V"
            )
        else:
            r = validate_scalar(
                "coil_resistance_ohm",
                coil_resistance_ohm,
                low=0.0,
                low_open=True,
                unit="ohm",
                error=BackendError,
            )
            self.compliance_v = r * self.current_limit_a
        self._dialect = settings.dialect
        self._channels = settings.channels
        self._library = settings.visa_library or default_visa_library()
        self._rm: Any = None
        self._instruments: list[Any] = []
        self._selected: list[int | None] = []
        self.identities: tuple[str, ...] = ()
        self._fault: str | None = None
        self._closed = False
        self._output_on = False
        self._written = np.zeros(3)
        self._pending: FloatArray | None = None
        self._last_write_t: float | None = None
        self._last_poll_t: float | None = None
        self._measured = np.zeros(3)
        self._unreachable: set[int] = set()  # instruments that timed out or went away
        try:
            self._open()
        except BaseException:
            self._release(best_effort_off=True)
            raise

    @classmethod
    def from_config(cls, config: Any, **options: Any) -> ScpiCoilBackend:
        """Open with a :class:`~amscr_ros.rig.coils.RigConfig`'s limit and settings options.

        ``options`` are :class:`ScpiSettings` fields; an empty ``visa_resources`` means
        the default (the simulated three-channel supply).
        """
        unknown = sorted(set(options) - set(cls.OPTIONS))
        if unknown:
            raise BackendError(
                f"scpi backend: unknown option {unknown[0]!r}; known options: "
                f"{', '.join(cls.OPTIONS)}"
            )
        if isinstance(options.get("visa_resources"), list):
            options["visa_resources"] = tuple(options["visa_resources"])
        if not options.get("visa_resources"):
            options.pop("visa_resources", None)
        return cls(
            ScpiSettings(**options),
            current_limit_a=config.current_limit_a,
            coil_resistance_ohm=config.coil_resistance_ohm,
        )

    # -- opening -------------------------------------------------------------------------
    def _open(self) -> None:
        import pyvisa

        s, d = self.settings, self._dialect
        try:
            self._rm = pyvisa.ResourceManager(self._library)
        except (pyvisa.errors.Error, OSError, ValueError) as err:
            raise InstrumentError(
                f"scpi backend: cannot load the VISA library {self._library!r}: {_one_line(err)}"
            ) from err
        identities = []
        for name in s.visa_resources:
            try:
                inst = self._rm.open_resource(
                    name,
                    read_termination="\n",
                    write_termination="\n",
                    timeout=int(round(s.visa_timeout_s * 1e3)),
                )
            except (pyvisa.errors.Error, OSError, ValueError) as err:
                raise InstrumentError(
                    f"scpi backend: cannot open {name} with {self._library!r}: {_one_line(err)}"
                ) from err
            self._instruments.append(inst)
            self._selected.append(None)
        for k, name in enumerate(s.visa_resources):
            identity = self._setup_query(k, d.identify, name)
            if not identity:
                raise InstrumentError(
                    f"scpi backend: {name} did not identify itself ({d.identify!r} answered "
                    "nothing): is the resource name right?"
                )
            identities.append(identity)
            for command in d.reset:
                self._setup_write(k, command, name)
            for _ in range(MAX_ERRORS_READ):  # what an earlier session left (*CLS should)
                if _error_code(self._setup_query(k, d.error_query, name)) == 0:
                    break
        self.identities = tuple(identities)
        for axis, (k, ch) in enumerate(self._channels):
            where = f"coil {AXES[axis]} ({s.visa_resources[k]} channel {ch})"
            self._select(k, ch, setup=True)
            self._setup_write(k, d.output.format(state=0), where)
            self._setup_write(k, d.set_current.format(value=0.0), where)
            high = self._setup_number(k, d.current_max, where)
            low = self._setup_number(k, d.current_min, where)
            vmax = self._setup_number(k, d.voltage_max, where)
            if high < self.current_limit_a or low > -self.current_limit_a:
                raise BackendError(
                    f"scpi backend: {where} programs {low:g} to {high:g} A, which does not "
                    f"cover current_limit_a +-{self.current_limit_a:g} A (bipolar supplies "
                    "needed); lower current_limit_a or use a larger supply"
                )
            volts = self.compliance_v
            if volts > vmax:
                derived = (
                    f" (R x I_max: coil_resistance_ohm x current_limit_a "
                    f"{self.current_limit_a:g} A)"
                    if self._compliance_derived
                    else ""
                )
                raise BackendError(
                    f"scpi backend: supply_compliance_v={volts:g} V{derived} is above "
                    f"{where}'s {vmax:g} V; lower current_limit_a, or set supply_compliance_v "
                    "to what the supply can give (it then limits the current below that)"
                )
            self._setup_write(k, d.set_voltage.format(value=volts), where)
            if d.voltage_query is not None:
                got = self._setup_number(k, d.voltage_query, where)
                if abs(got - volts) > max(COMPLIANCE_READBACK_V, 1e-4 * volts):
                    raise InstrumentError(
                        f"scpi backend: {where}: compliance set to {volts:g} V reads back as "
                        f"{got:g} V"
                    )
        if s.supply_watchdog_s > 0.0:
            for k, name in enumerate(s.visa_resources):
                assert d.watchdog_delay and d.watchdog_enable and d.watchdog_query
                self._setup_write(k, d.watchdog_delay.format(value=s.supply_watchdog_s), name)
                self._setup_write(k, d.watchdog_enable.format(state=1), name)
                if not _truthy(self._setup_query(k, d.watchdog_query, name)):
                    raise InstrumentError(f"scpi backend: {name}: the output watchdog did not arm")
        for k, name in enumerate(s.visa_resources):
            queued = self._setup_query(k, d.error_query, name)
            if _error_code(queued) != 0:
                raise InstrumentError(f"scpi backend: {name} reported {queued!r} while set up")

    def _setup_write(self, k: int, command: str, where: str) -> None:
        try:
            self._instruments[k].write(command)
        except Exception as err:  # noqa: BLE001 - PyVISA and OS errors alike
            raise InstrumentError(
                f"scpi backend: {where}: {command!r} failed: {_one_line(err)}"
            ) from err

    def _setup_query(self, k: int, command: str, where: str) -> str:
        try:
            with warnings.catch_warnings():  # PyVISA warns of an answer without terminator
                warnings.simplefilter("ignore", UserWarning)
                return str(self._instruments[k].query(command)).strip()
        except Exception as err:  # noqa: BLE001
            raise InstrumentError(
                f"scpi backend: {where}: no answer to {command!r}: {_one_line(err)}"
            ) from err

    def _setup_number(self, k: int, command: str, where: str) -> float:
        reply = self._setup_query(k, command, where)
        try:
            value = float(reply)
        except ValueError:
            raise InstrumentError(
                f"scpi backend: {where}: {command!r} answered {reply!r}, not a number"
            ) from None
        if not math.isfinite(value):
            raise InstrumentError(f"scpi backend: {where}: {command!r} answered {reply!r}")
        return value

    # -- I/O at run time (faults latch instead of raising) -------------------------------
    def _select(self, k: int, channel: int, *, setup: bool = False) -> None:
        d = self._dialect
        if d.select_channel is None or self._axes_on(k) == 1 or self._selected[k] == channel:
            return
        command = d.select_channel.format(channel=channel)
        if setup:
            self._setup_write(k, command, self.settings.visa_resources[k])
        else:
            self._instruments[k].write(command)
        self._selected[k] = channel

    def _axes_on(self, k: int) -> int:
        return sum(1 for kk, _ in self._channels if kk == k)

    def _fail(self, reason: str) -> None:
        if self._fault is None:
            self._fault = reason
        self._all_off()
        self._last_poll_t = None  # read back what still answers at the next call

    def _all_off(self, *, retry_unreachable: bool = False) -> None:
        """0 A and output off on every output that still answers (errors ignored).

        Instruments that timed out or lost their link are skipped, unless
        ``retry_unreachable`` (at close: one last try).
        """
        d = self._dialect
        for k, ch in self._channels:
            if k in self._unreachable and not retry_unreachable:
                continue
            try:
                self._selected[k] = None
                self._select(k, ch)
                self._instruments[k].write(d.set_current.format(value=0.0))
                self._instruments[k].write(d.output.format(state=0))
            except Exception as err:  # noqa: BLE001 - best effort: the others must still go off
                self._note_unreachable(k, err)
                continue
        self._output_on = False
        self._written = np.zeros(3)

    def _note_unreachable(self, k: int, err: BaseException) -> None:
        """Stop asking instrument ``k`` after a time-out or a lost link (until reopened)."""
        if _kind(err) in ("time-out", "lost connection"):
            self._unreachable.add(k)

    def _guarded(self, what: str, action: Any, k: int | None = None) -> bool:
        """Run ``action()`` (on instrument ``k``); on any error latch the fault.

        True if it went through.
        """
        if self._fault is not None:
            return False
        try:
            action()
        except Exception as err:  # noqa: BLE001 - PyVISA, OS and parse errors alike
            self._fail(f"{what}: {_kind(err)}: {_one_line(err)}")  # tries k's outputs too
            if k is not None:
                self._note_unreachable(k, err)
            return False
        return True

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise BackendError(f"{what}: the backend is closed")

    # -- interface -----------------------------------------------------------------------
    def command(self, currents_a: ArrayLike, t: float) -> None:
        """Set the three output currents (A, shape (3,), within +-``current_limit_a``).

        Written when they changed, at most every ``supply_update_period_s`` (a zero goes
        at once); with the outputs off the setpoints are written too (0 A flows).
        """
        self._check_open("command")
        currents = validate_array("commanded coil currents (A)", currents_a, error=BackendError)
        if currents.shape != (3,):
            raise BackendError(
                f"commanded coil currents (A) must have shape (3,), got {currents.shape}"
            )
        if np.any(np.abs(currents) > self.current_limit_a):
            raise BackendError(
                f"commanded coil currents {currents.tolist()} A exceed current_limit_a "
                f"{self.current_limit_a:g} A (the driver limits before the backend)"
            )
        t = validate_time("command", t, error=BackendError)
        if self._fault is not None:
            return
        due = (
            self._last_write_t is None
            or t - self._last_write_t >= self.settings.supply_update_period_s
            or not np.any(currents)
        )
        if not due:
            self._pending = currents.copy()
            return
        self._write_setpoints(currents, t)

    def _write_setpoints(self, currents: FloatArray, t: float) -> None:
        d = self._dialect
        self._pending = None
        self._last_write_t = t
        for axis, (k, ch) in enumerate(self._channels):
            if currents[axis] == self._written[axis]:
                continue
            value = float(currents[axis])

            def write(k: int = k, ch: int = ch, value: float = value) -> None:
                self._select(k, ch)
                self._instruments[k].write(d.set_current.format(value=value))

            if not self._guarded(f"coil {AXES[axis]}: setting {value:.6g} A", write, k):
                return
            self._written[axis] = value

    def set_output(self, on: bool, t: float) -> None:
        """Switch every output on or off (off: 0 A first), and read the states back."""
        self._check_open("set_output")
        validate_time("set_output", t, error=BackendError)
        if self._fault is not None:
            return
        d = self._dialect
        if not on:
            self._write_setpoints(np.zeros(3), t)
        for axis, (k, ch) in enumerate(self._channels):

            def switch(k: int = k, ch: int = ch, axis: int = axis) -> None:
                self._select(k, ch)
                self._instruments[k].write(d.output.format(state=int(bool(on))))
                if d.output_query is None:
                    return
                state = _truthy(str(self._instruments[k].query(d.output_query)).strip())
                if state != bool(on):
                    raise _Refused(
                        f"the output stayed {'off' if on else 'on'} "
                        f"({self._first_error(k) or 'no error queued'})"
                    )

            if not self._guarded(f"coil {AXES[axis]}: output {'on' if on else 'off'}", switch, k):
                return
        self._output_on = bool(on)

    def measured_currents(self, t: float) -> FloatArray:
        """The output currents read back at the last poll, A (NaN once the link failed)."""
        self._check_open("measured_currents")
        t = validate_time("measured_currents", t, error=BackendError)
        if self._pending is not None and (
            self._last_write_t is None
            or t - self._last_write_t >= self.settings.supply_update_period_s
        ):
            self._write_setpoints(self._pending, t)
        period = (
            self.settings.supply_poll_period_s if self._fault is None else FAULTED_POLL_PERIOD_S
        )
        if self._last_poll_t is None or t - self._last_poll_t >= period:
            self._last_poll_t = t
            if self._fault is None:
                self._poll()
            else:  # after a fault: what still answers, NaN for the rest (never stale values)
                self._measured = self._read_best_effort()
        return self._measured.copy()

    def _read_best_effort(self) -> FloatArray:
        """After a fault: read back what still answers; NaN for the rest, never asked again."""
        measured = np.full(3, np.nan)
        for axis, (k, ch) in enumerate(self._channels):
            if k in self._unreachable:
                continue
            try:
                self._selected[k] = None
                self._select(k, ch)
                measured[axis] = float(self._instruments[k].query(self._dialect.measure_current))
            except Exception as err:  # noqa: BLE001 - unreadable: NaN
                self._note_unreachable(k, err)
                continue
        return measured

    def _poll(self) -> None:
        d = self._dialect
        measured = np.full(3, np.nan)
        for axis, (k, ch) in enumerate(self._channels):

            def read(k: int = k, ch: int = ch, axis: int = axis) -> None:
                self._select(k, ch)
                reply = str(self._instruments[k].query(d.measure_current)).strip()
                try:
                    measured[axis] = float(reply)
                except ValueError:
                    raise _Refused(f"read-back {reply!r} is not a number") from None

            if not self._guarded(f"coil {AXES[axis]}: reading the current", read, k):
                self._measured = np.full(3, np.nan)
                return
        self._measured = measured
        if self._output_on and d.output_query is not None:
            query = d.output_query
            for axis, (k, ch) in enumerate(self._channels):

                def output_state(k: int = k, ch: int = ch, query: str = query) -> None:
                    self._select(k, ch)
                    if not _truthy(str(self._instruments[k].query(query)).strip()):
                        why = self._first_error(k) or "no error queued"
                        raise _Refused(
                            "the supply switched it off by itself (its watchdog, an "
                            f"interlock, a protection?; {why})"
                        )

                if not self._guarded(
                    f"coil {AXES[axis]}: output off while enabled", output_state, k
                ):
                    return
        for k, name in enumerate(self.settings.visa_resources):
            first: list[str] = []

            def errors(k: int = k, first: list[str] = first) -> None:
                queued = self._first_error(k)
                if queued:
                    first.append(queued)

            if not self._guarded(f"{name}: reading the error queue", errors, k):
                return
            if first:
                self._fail(f"{name} reported {first[0]}")
                return

    def _first_error(self, k: int) -> str | None:
        """Drain up to :data:`MAX_ERRORS_READ` entries of instrument ``k``'s queue; the first."""
        first = None
        for _ in range(MAX_ERRORS_READ):
            reply = str(self._instruments[k].query(self._dialect.error_query)).strip()
            if _error_code(reply) == 0:
                break
            first = first or reply
        return first

    def status(self, t: float) -> BackendStatus:
        """The latched fault (None if healthy) and the outputs' state."""
        self._check_open("status")
        validate_time("status", t, error=BackendError)
        return BackendStatus(fault=self._fault, output_on=self._output_on)

    def describe(self) -> str:
        """``scpi DIALECT on RESOURCE[, ...] (LIBRARY)``."""
        return (
            f"scpi {self.settings.supply_dialect} on {', '.join(self.settings.visa_resources)} "
            f"({self._library})"
        )

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def measurement_lag_s(self) -> float:
        """How old a read-back can be behind a command, s: one poll and one update period.

        The driver adds it to the settling allowance of its tracking check.
        """
        return self.settings.supply_poll_period_s + self.settings.supply_update_period_s

    @property
    def fault(self) -> str | None:
        """The latched fault, if any."""
        return self._fault

    def close(self) -> None:
        """0 A and outputs off, the watchdog disarmed, the sessions closed. Safe twice."""
        if self._closed:
            return
        self._closed = True
        self._release(best_effort_off=True)

    def _release(self, *, best_effort_off: bool) -> None:
        d = self._dialect
        if best_effort_off and self._instruments:
            self._all_off(retry_unreachable=True)
            if self.settings.supply_watchdog_s > 0.0 and d.watchdog_enable is not None:
                for inst in self._instruments:
                    try:
                        inst.write(d.watchdog_enable.format(state=0))
                    except Exception:  # noqa: BLE001, S112 - best effort
                        continue
        for inst in self._instruments:
            try:
                inst.close()
            except Exception:  # noqa: BLE001, S112 - already gone
                continue
        self._instruments = []
        self._rm = None  # PyVISA shares one manager per library: closing it would close all

    def __repr__(self) -> str:
        return f"ScpiCoilBackend({self.describe()!r}, fault={self._fault!r})"


class _Refused(Exception):
    """An instrument answered, but not as it must (a state that did not switch, say)."""


def _truthy(reply: str) -> bool:
    return reply.strip().upper() in ("1", "ON", "+1")


def _error_code(reply: str) -> int:
    """The number at the start of a ``SYST:ERR?`` answer (``+0,"No error"`` -> 0)."""
    head = reply.split(",", 1)[0].strip()
    try:
        return int(head)
    except ValueError:
        return -1  # unreadable: count it as an error


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _kind(err: BaseException) -> str:
    """What went wrong, for the fault text: time-out, lost connection, refused, error."""
    code = getattr(err, "error_code", None)
    text = str(err)
    if "TMO" in text or code == -1073807339:
        return "time-out"
    if type(err).__name__ == "InvalidSession" or "CONN_LOST" in text or isinstance(err, OSError):
        return "lost connection"
    if isinstance(err, _Refused):
        return "refused"
    return "instrument error"
