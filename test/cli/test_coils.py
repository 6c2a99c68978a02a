"""``amscr coils``: set a field, hold, read back, ramp to zero; a fault exits non-zero."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from amscr_ros.cli import EXIT_OK, main
from amscr_ros.rig import load_rig_config

K_INV = load_rig_config().calibration.inverse


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict | None, str]:
    code = main(["coils", *argv, "--json"])
    captured = capsys.readouterr()
    lines = [ln for ln in captured.out.splitlines() if ln.strip()]
    return code, (json.loads(lines[0]) if lines else None), captured.err


def expected_currents(field: float, phi_deg: float) -> np.ndarray:
    phi = math.radians(phi_deg)
    return K_INV @ np.array([-field * math.sin(phi), field * math.cos(phi), 0.0])


@pytest.mark.parametrize(
    "backend", [["--backend", "simulated"], ["--backend", "scpi"]], ids=["simulated", "scpi"]
)
def test_field_set_read_back_and_ramped_to_zero(capsys, backend: list[str]) -> None:
    code, out, err = run(
        capsys, *backend, "--field-a-per-m", "30000", "--phi-deg", "30", "--hold-s", "0.1"
    )
    assert code == EXIT_OK, err
    assert out is not None and out["state"] == "enabled" and out["fault"] is None
    want = expected_currents(30_000.0, 30.0)
    np.testing.assert_allclose(out["commanded_a"], want, atol=1e-3)
    np.testing.assert_allclose(out["measured_a"], out["commanded_a"], atol=1e-4)
    assert len(out["commanded_a"]) == len(out["measured_a"]) == 3
    final = out["final"]
    assert final["commanded_a"] == [0.0, 0.0, 0.0] and not final["output_on"]
    assert max(abs(v) for v in final["measured_a"]) <= 0.05


def test_a_fault_prints_the_summary_and_exits_non_zero(capsys) -> None:
    code, out, err = run(
        capsys,
        "--backend",
        "scpi",
        "--resource",
        "TCPIP0::coil-supply-timeout.sim::inst0::INSTR",
        "--visa-timeout-s",
        "0.05",
        "--field-a-per-m",
        "30000",
        "--phi-deg",
        "0",
    )
    assert code != EXIT_OK
    assert out is not None and out["state"] == "estop" and "time-out" in out["fault"]
    assert out["measured_a"] == [None, None, None]  # not measured: null, never a stale value
    assert out["final"]["commanded_a"] == [0.0, 0.0, 0.0] and not out["final"]["output_on"]
    assert err.count("\n") == 1 and "latched a fault" in err


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--backend", "simulated", "--field-a-per-m", "1e6", "--phi-deg", "0"], "must be in"),
        (
            ["--backend", "simulated", "--instruments", "x.yaml", "--field-a-per-m", "1"],
            "--instruments applies to --backend scpi only",
        ),
        (["--backend", "scpi", "--scene", "ideal", "--field-a-per-m", "1"], "--scene applies"),
        (["--backend", "nope", "--field-a-per-m", "1", "--phi-deg", "0"], "invalid choice"),
        (
            ["--backend", "scpi", "--dialect", "rigol", "--field-a-per-m", "1", "--phi-deg", "0"],
            "unknown; known dialects",
        ),
        (
            ["--backend", "simulated", "--hold-s", "-1", "--field-a-per-m", "1", "--phi-deg", "0"],
            "--hold-s",
        ),
        (
            ["--backend", "simulated", "--supply-poll-period-s", "0.05", "--field-a-per-m", "1"],
            "--supply-poll-period-s applies to --backend scpi only",
        ),
        (
            ["--backend", "scpi", "--supply-poll-period-s", "0.3", "--field-a-per-m", "1"],
            "supply_poll_period_s=0.3 s must be below half the watchdog",
        ),
        (
            ["--backend", "scpi", "--supply-update-period-s", "2", "--field-a-per-m", "1"],
            r"supply_update_period_s must be in [0, 1] s, got 2 s",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv: list[str], match: str) -> None:
    if "--phi-deg" not in argv:
        argv = [*argv, "--phi-deg", "0"]
    code = main(["coils", *argv])
    err = capsys.readouterr().err
    assert code == 2 and match in err and err.count("\n") == 1, err


def test_the_supply_periods_can_be_set(capsys) -> None:
    code, out, err = run(
        capsys,
        "--backend",
        "scpi",
        "--supply-poll-period-s",
        "0.05",
        "--supply-update-period-s",
        "0.01",
        "--field-a-per-m",
        "20000",
        "--phi-deg",
        "-60",
        "--hold-s",
        "0.2",
    )
    assert code == EXIT_OK, err
    assert out is not None and out["fault"] is None
    np.testing.assert_allclose(out["measured_a"], expected_currents(20_000.0, -60.0), atol=1e-3)
