"""The ``amscr`` command line: JSON keys, files, and one-line errors.

In-process and as a console script.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.cli import main


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, "--json prints exactly one JSON object"
    return json.loads(lines[0])


def test_workspace_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "workspace")
    for key in (
        "lambda",
        "tip_at_zero_deg",
        "max_plus_deg",
        "max_minus_deg",
        "snap_plus_phi_deg",
        "snap_plus_tip_deg",
        "snap_minus_phi_deg",
        "snap_minus_tip_deg",
    ):
        assert key in d
    assert d["max_plus_deg"] == pytest.approx(123.0, abs=1e-3)
    assert d["max_minus_deg"] == pytest.approx(-123.0, abs=1e-3)
    assert d["snap_plus_tip_deg"] < d["max_plus_deg"]


def test_workspace_options_change_the_robot(capsys: pytest.CaptureFixture[str]) -> None:
    lin = run_json(capsys, "workspace", "--pattern", "linear", "--tip-deg", "90")
    assert lin["max_minus_deg"] < -130.0 and lin["tip_at_zero_deg"] < -10.0
    fine = run_json(
        capsys, "workspace", "--n", "40", "--discretization", "trapezoid", "--lambda", "4"
    )
    assert fine["lambda"] == pytest.approx(4.0)
    assert fine["robot"]["n"] == 40 and fine["robot"]["discretization"] == "trapezoid"


def test_calibrate_json(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "calibrate", "--target-deg", "123")
    assert {"lambda", "magnetization_a_per_m"} <= set(d)
    assert d["achieved_deg"] == pytest.approx(123.0, abs=1e-6)
    from amscr_ros.model import Robot

    assert d["lambda"] == pytest.approx(Robot().lam, rel=1e-6)


def test_design_json_optimum_and_plateau(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    d = run_json(
        capsys,
        "design",
        "--pattern",
        "linear",
        "--tip-range-deg",
        "90",
        "115",
        "--tip-step-deg",
        "0.5",
        "--out",
        str(tmp_path),
        "--no-progress",
    )
    for key in ("optimal_tip_deg", "optimal_max_minus_deg", "plateau_deg", "scan"):
        assert key in d
    lo, hi = d["plateau_deg"]
    assert lo <= d["optimal_tip_deg"] <= hi
    curve = np.array(d["scan"]["max_minus_deg"])
    tips = np.array(d["scan"]["tip_deg"])
    inside = (tips >= lo) & (tips <= hi)
    assert np.all(np.abs(curve[inside]) >= abs(d["optimal_max_minus_deg"]) - 0.1 - 1e-9)
    assert all(Path(f).is_file() for f in d["files"])


def test_response_json_and_snaps(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "response", "--phi-deg", "0", "360", "-360", "0")
    for key in ("phi_deg", "tip_deg", "stable", "snaps"):
        assert key in d
    assert len(d["phi_deg"]) == len(d["tip_deg"]) == len(d["stable"]) == 2881
    assert all(d["stable"])
    assert len(d["snaps"]) == 4
    for s in d["snaps"]:
        assert {"phi_deg", "tip_before_deg", "tip_after_deg"} <= set(s)
    assert d["snaps"][0]["phi_deg"] == pytest.approx(208.46, abs=0.01)


def test_response_from_experiment(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = run_json(capsys, "response", "--experiment", "short_sweep", "--out", str(tmp_path))
    assert d["magnitude_a_per_m"][0] == pytest.approx(30000.0)
    assert len(d["snaps"]) == 4
    assert (tmp_path / "response.csv").is_file() and (tmp_path / "response.png").is_file()


def test_map_small_grid(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = run_json(
        capsys,
        "map",
        "--phi-step-deg",
        "10",
        "--tip-step-deg",
        "10",
        "--out",
        str(tmp_path),
        "--no-progress",
    )
    assert d["shape"] == [73, 73]
    assert d["inner_minimum_unique"] is True
    data = np.load(tmp_path / "energy_map.npz")
    assert data["total"].shape == (73, 73)
    assert (tmp_path / "energy_map.png").is_file()


def test_mold_files(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = run_json(
        capsys,
        "mold",
        "--pattern",
        "linear",
        "--tip-deg",
        "90",
        "--span",
        "sample",
        "--out",
        str(tmp_path),
    )
    csv, svg = (Path(f) for f in d["files"][:2])
    assert csv.read_text().splitlines()[0] == "l_mm,x_mm,y_mm,psi_deg"
    assert "<svg" in svg.read_text() and 'width="' in svg.read_text() and "mm" in svg.read_text()
    # one circular arc: the end point of a 30 mm arc turning by 90 deg
    radius = 30.0 / (np.pi / 2)
    assert d["end_mm"] == pytest.approx([radius, radius], abs=1e-3)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["workspace", "--n", "0"], "n (segments)"),
        (["workspace", "--pattern", "spiral"], "unknown pattern 'spiral'; known:"),
        (
            ["workspace", "--discretization", "fancy"],
            "unknown discretization 'fancy'; known: paper, trapezoid",
        ),
        (["response", "--phi-deg", "nan"], "--phi-deg must be a finite number, got nan"),
        (["response"], "needs --phi-deg"),
        (
            ["response", "--phi-deg", "0", "90", "--magnitude-a-per-m", "-5"],
            "field magnitude (A/m) must be >= 0",
        ),
        (["workspace", "--lambda", "-1"], "lambda must be in"),
        (["calibrate", "--target-deg", "400"], "target tip angle"),
        (["map", "--phi-step-deg", "0"], "map phi step must be > 0"),
        (
            ["response", "--experiment", "no_such_plan"],
            "experiment 'no_such_plan' not found; known:",
        ),
        (["workspace", "--robot", "no_such_robot"], "robot 'no_such_robot' not found; known:"),
        (["bogus"], "invalid choice"),
        (["workspace", "--tip-deg", "abc"], "invalid float value"),
    ],
)
def test_errors_are_one_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("amscr") and needle in err


def test_console_script_error_has_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "amscr_ros.cli", "workspace", "--n", "-3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr


def test_design_report(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    d = run_json(
        capsys,
        "design",
        "--tip-range-deg",
        "95",
        "110",
        "--tip-step-deg",
        "1",
        "--report",
        str(tmp_path),
        "--no-plot",
        "--no-progress",
    )
    md = Path(d["report"]).read_text()
    for heading in (
        "## Workspace",
        "## Response to the reference sweep",
        "## Energy maps",
        "## |theta_max-| against psi_tip",
        "## Patterns at equal psi_tip",
        "## Fixation mold",
    ):
        assert heading in md
    for png in (
        "energy_map_conventional.png",
        "energy_map_optimal.png",
        "response_optimal.png",
        "mold_optimal.png",
    ):
        assert (tmp_path / png).is_file() and f"({png})" in md
    assert (tmp_path / "mold_optimal.svg").is_file() and (tmp_path / "mold_optimal.csv").is_file()
    assert f"{d['optimal_tip_deg']:.1f} deg" in md


def test_help_of_amscr_and_of_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    """`amscr --help` lists every command, and each command's --help works.

    argparse %-formats help strings: a "95 %" in one of them once broke `amscr --help`.
    """
    from amscr_ros.cli import build_parser

    _, handlers = build_parser()
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in handlers), out
    for name in handlers:
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0, name
        assert f"usage: amscr {name}" in capsys.readouterr().out
