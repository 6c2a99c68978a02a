"""``amscr coils``: bring the coils up on the bench, without ROS.

``amscr coils --backend NAME --field-a-per-m H --phi-deg PHI [--hold-s S]`` opens the
backend (the simulated rig, or SCPI supplies: the shipped simulated supplies by default,
real ones with ``--visa-library`` and ``--resource``), enables the driver, requests the
field, waits for the ramp, holds it for ``S`` seconds (requesting it again every step,
so that the watchdog stays quiet), reads the currents back, and brings them to 0 A
through the safe ramp before it closes the backend. Whatever happens (a fault, Ctrl-C,
an error), the coils end at 0 A with the outputs off.

It prints what was commanded and what was measured; ``--json`` prints one object with
``commanded_a`` and ``measured_a`` (three currents each, at the end of the hold),
``state`` and ``fault`` (null when healthy), and the state after the ramp-down
(``final``). A fault the driver latched is a runtime failure: the summary is printed,
then one line on stderr and a non-zero exit.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.cli.common import AddCommand, CliError, Handler
from amscr_ros.errors import AmscrError

STEP_S = 0.005
"""Period of the driver's steps, s (200 Hz, the node's default)."""

SETTLE_RTOL = 1e-4
"""The ramp has settled when every commanded current is within this fraction of the target."""

MAX_HOLD_S = 3600.0


class CoilsFault(AmscrError):
    """The driver latched a fault while ``amscr coils`` ran (the coils are at 0 A)."""


def _backend_options(args: argparse.Namespace) -> dict[str, Any]:
    """The chosen backend's options from the command line (others refused, by name)."""
    scpi_given = [
        flag
        for flag, value in (
            ("--instruments", args.instruments),
            ("--visa-library", args.visa_library),
            ("--resource", args.resource),
            ("--dialect", args.dialect),
            ("--compliance-v", args.compliance_v),
            ("--visa-timeout-s", args.visa_timeout_s),
            ("--supply-watchdog-s", args.supply_watchdog_s),
            ("--supply-poll-period-s", args.supply_poll_period_s),
            ("--supply-update-period-s", args.supply_update_period_s),
        )
        if value is not None
    ]
    if args.backend == "simulated":
        if scpi_given:
            raise CliError(f"amscr coils: {scpi_given[0]} applies to --backend scpi only")
        return {"scene": args.scene or "ideal"}
    if args.scene is not None:
        raise CliError("amscr coils: --scene applies to --backend simulated only")
    if args.instruments is not None and args.visa_library is not None:
        raise CliError("amscr coils: give --instruments (simulated supplies) or --visa-library")
    options: dict[str, Any] = {}
    if args.instruments is not None:
        path = Path(args.instruments).expanduser()
        if not path.is_file():
            raise CliError(f"amscr coils: --instruments {path}: no such file")
        options["visa_library"] = f"{path}@sim"
    elif args.visa_library is not None:
        options["visa_library"] = args.visa_library
    if args.resource:
        options["visa_resources"] = tuple(
            r for item in args.resource for r in item.split(",") if r
        )
    for key, value in (
        ("supply_dialect", args.dialect),
        ("supply_compliance_v", args.compliance_v),
        ("visa_timeout_s", args.visa_timeout_s),
        ("supply_watchdog_s", args.supply_watchdog_s),
        ("supply_poll_period_s", args.supply_poll_period_s),
        ("supply_update_period_s", args.supply_update_period_s),
    ):
        if value is not None:
            options[key] = value
    return options


def _currents(values: Any) -> list[float | None]:
    """Three currents as JSON numbers; None where nothing was measured (NaN)."""
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def _snapshot(state: Any) -> dict[str, Any]:
    return {
        "state": state.state.value,
        "commanded_a": _currents(state.commanded_a),
        "measured_a": _currents(state.measured_a),
        "output_on": bool(state.output_on),
        "fault": state.fault,
    }


def _until_measured_zero(driver: Any, now: Any, state: Any, tolerance_a: float) -> Any:
    """Step on (outputs off) until the read-back is within ``tolerance_a`` of 0, at most 1 s.

    The commanded currents are 0 A at once after the safe ramp; the coils' inductance
    and the supplies' latency make the measured ones follow a moment later.
    """
    deadline = now() + 1.0
    while np.max(np.abs(np.nan_to_num(state.measured_a, nan=np.inf))) > tolerance_a:
        if now() > deadline:
            break
        time.sleep(STEP_S)
        state = driver.step(max(now(), state.t))
    return state


def run_coils(args: argparse.Namespace) -> dict[str, Any]:
    """Enable, set the field, hold, read back, ramp to zero (see the module docstring)."""
    from amscr_ros.rig import CoilDriver, DriverMode, load_rig_config, make_backend

    hold_s = float(args.hold_s)
    if not 0.0 <= hold_s <= MAX_HOLD_S:
        raise CliError(f"amscr coils: --hold-s must be in [0, {MAX_HOLD_S:g}] s, got {hold_s:g}")
    rig = load_rig_config(args.rig_config)
    if not 0.0 <= args.field_a_per_m <= rig.max_field_a_per_m:
        raise CliError(
            f"amscr coils: --field-a-per-m must be in [0, {rig.max_field_a_per_m:g}] A/m "
            f"(max_field_a_per_m of the rig config), got {args.field_a_per_m:g}"
        )
    options = _backend_options(args)
    backend = make_backend(args.backend, config=rig, **options)
    driver = CoilDriver(backend, config=rig)
    phi = math.radians(args.phi_deg)
    t_start = time.monotonic()

    def now() -> float:
        return time.monotonic() - t_start

    held = None
    hold_measured: list[np.ndarray] = []
    final = None
    try:
        state = driver.step(now())
        transition = driver.enable()
        limited = driver.request_field(args.field_a_per_m, phi, now())
        target = np.asarray(limited.currents_a, dtype=float)
        settle_deadline = now() + 20.0 * rig.ramp_tau_s + 1.0
        hold_until = None
        while transition.ok and state.state is not DriverMode.ESTOP:
            t = now()
            driver.request_field(args.field_a_per_m, phi, t)
            state = driver.step(t)
            if hold_until is None:
                settled = np.all(
                    np.abs(state.commanded_a - target) <= SETTLE_RTOL * np.max(np.abs(target))
                )
                if settled or t > settle_deadline:
                    hold_until = t + hold_s
            else:
                hold_measured.append(np.asarray(state.measured_a, dtype=float))
                if t >= hold_until:
                    break
            time.sleep(STEP_S)
        held = state
        final = driver.safe_stop(now, sleep=time.sleep, period_s=STEP_S)
        final = _until_measured_zero(driver, now, final, rig.overcurrent_margin_a / 4.0)
    finally:
        if not driver.closed:
            if final is None and driver.state is not DriverMode.ESTOP:
                try:
                    final = driver.safe_stop(now, sleep=time.sleep, period_s=STEP_S)
                except BaseException:  # noqa: BLE001 - Ctrl-C again, say: 0 A at once below
                    pass
            driver.shutdown()
    mean = np.mean(hold_measured, axis=0) if hold_measured else held.measured_a
    out: dict[str, Any] = {
        "backend": args.backend,
        "hardware": backend.describe(),
        "field_a_per_m": float(args.field_a_per_m),
        "phi_deg": float(args.phi_deg),
        "hold_s": hold_s,
        "requested_a": _currents(target),
        "saturated": bool(limited.saturated),
        **_snapshot(held),
        "measured_mean_a": _currents(mean),
        "hold_samples": len(hold_measured),
        "field_measured_a_per_m": _currents(rig.calibration.matrix @ np.asarray(held.measured_a)),
        "enable": transition.message,
        "final": _snapshot(final) if final is not None else None,
    }
    return out


def _print_summary(out: dict[str, Any]) -> None:
    def fmt(values: list[float | None]) -> str:
        return "[" + ", ".join("      n/a" if v is None else f"{v:+9.4f}" for v in values) + "] A"

    print(f"coils on {out['hardware']}")
    print(
        f"  field {out['field_a_per_m']:g} A/m at {out['phi_deg']:g} deg"
        + ("  (saturated: scaled down, direction kept)" if out["saturated"] else "")
    )
    print(f"  commanded {fmt(out['commanded_a'])}")
    mean = (
        f"  (mean over the {out['hold_s']:g} s hold: {fmt(out['measured_mean_a'])})"
        if out["hold_samples"]
        else ""
    )
    print(f"  measured  {fmt(out['measured_a'])}{mean}")
    print(f"  state {out['state']}" + (f", fault: {out['fault']}" if out["fault"] else ""))
    final = out["final"]
    if final is not None:
        print(
            f"  after the ramp-down: {fmt(final['commanded_a'])} commanded, outputs "
            f"{'on' if final['output_on'] else 'off'}"
        )


def cmd_coils(args: argparse.Namespace) -> dict[str, Any]:
    """The ``coils`` subcommand."""
    out = run_coils(args)
    if out["fault"] or out["state"] == "estop":
        if args.json:
            json.dump(out, sys.stdout, allow_nan=False)
            sys.stdout.write("\n")
        else:
            _print_summary(out)
        sys.stdout.flush()
        raise CoilsFault(f"the coil driver latched a fault: {out['fault'] or 'e-stop'}")
    if not args.json:
        _print_summary(out)
    return out


def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``coils``; return its handler."""
    from amscr_ros.rig import BACKENDS

    p = add(
        "coils",
        "bring the coils up on the bench without ROS: set a field, hold, zero",
        robot=False,
    )
    p.add_argument("--backend", required=True, choices=sorted(BACKENDS), help="coil backend")
    p.add_argument(
        "--field-a-per-m", type=float, required=True, metavar="H", help="field magnitude, A/m"
    )
    p.add_argument(
        "--phi-deg", type=float, required=True, metavar="PHI", help="field direction, deg"
    )
    p.add_argument(
        "--hold-s", type=float, default=1.0, metavar="S", help="hold time, s (default 1)"
    )
    p.add_argument("--rig-config", metavar="FILE", help="rig.yaml (default config/rig.yaml)")
    g = p.add_argument_group("simulated backend")
    g.add_argument("--scene", metavar="NAME|FILE", help="scene of the simulated rig (ideal)")
    g = p.add_argument_group("scpi backend")
    g.add_argument(
        "--instruments",
        metavar="FILE",
        help="pyvisa-sim definitions (default config/instruments/bench_supply.yaml)",
    )
    g.add_argument(
        "--visa-library", metavar="LIB", help="a real VISA library instead: @py, @ivi or a path"
    )
    g.add_argument(
        "--resource",
        action="append",
        metavar="NAME",
        help="VISA resource: one three-channel supply, or three (x, y, z; repeat or commas)",
    )
    g.add_argument("--dialect", metavar="NAME", help="SCPI dialect (default inst_nsel)")
    g.add_argument(
        "--compliance-v",
        type=float,
        metavar="V",
        help="voltage compliance (default 0: R x I_max, coil_resistance_ohm x current_limit_a "
        "of the rig config, 40 V)",
    )
    g.add_argument("--visa-timeout-s", type=float, metavar="S", help="read time-out (0.5)")
    g.add_argument(
        "--supply-watchdog-s",
        type=float,
        metavar="S",
        help="the supplies' output watchdog delay (0.5; 0 = not armed)",
    )
    g.add_argument(
        "--supply-poll-period-s",
        type=float,
        metavar="S",
        help="read-back of the currents, output states and error queues (0.02; below half "
        "the watchdog)",
    )
    g.add_argument(
        "--supply-update-period-s",
        type=float,
        metavar="S",
        help="shortest time between setpoint writes (0.005; 0 A goes at once)",
    )
    return {"coils": cmd_coils}
