"""``amscr fit``: JSON keys, the files it writes, the replay round trip, one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M
from amscr_ros.bags.writer import BagWriter
from amscr_ros.cli import EXIT_ERROR, main
from amscr_ros.fit import SimOptions, simulate_run
from amscr_ros.rig.experiment import load_experiment
from amscr_ros.rig.robot_config import load_robot


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main([*argv, "--json"]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, "--json prints exactly one JSON object"
    return dict(json.loads(lines[0]))


def one_line_error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(list(argv)) == EXIT_ERROR
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


def test_fit_json_has_the_issue_keys(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = run_json(capsys, "fit", str(sim_bag), "--out", str(tmp_path), "--bootstrap", "100")
    for key in ("parameters", "rms_before_deg", "rms_after_deg", "robot_file"):
        assert key in d
    for name in ("lambda", "field_offset_deg", "camera_offset_deg"):
        p = d["parameters"][name]
        assert p["low"] <= p["value"] <= p["high"]
    assert "magnetization_a_per_m" in d["parameters"]
    assert d["robot"] == "conventional" and d["success"] is True
    assert d["rms_after_deg"] < d["rms_before_deg"]
    # the truth of the bag (conftest.sim_bag): Lambda 3 % up, 1.5 deg coil rotation,
    # -1 deg camera roll
    conventional = load_robot("conventional")
    lam = d["parameters"]["lambda"]
    assert lam["low"] <= conventional.lam * 1.03 <= lam["high"]
    assert (
        d["parameters"]["field_offset_deg"]["low"]
        <= 1.5
        <= d["parameters"]["field_offset_deg"]["high"]
    )
    assert (
        d["parameters"]["camera_offset_deg"]["low"]
        <= -1.0
        <= d["parameters"]["camera_offset_deg"]["high"]
    )
    robot = load_robot(d["robot_file"])
    assert robot.lam == pytest.approx(lam["value"], rel=1e-9)
    assert Path(d["rig_calibration_file"]).is_file()
    assert all(Path(p).is_file() for p in d["plots"])
    assert d["snaps"] and {"measured_phi_deg", "fitted_phi_deg"} <= set(d["snaps"][0])


def test_fit_prints_a_summary_without_json(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["fit", str(sim_bag), "--out", str(tmp_path), "--no-plots", "--bootstrap", "50"]) == 0
    )
    out = capsys.readouterr().out
    assert "lambda" in out and "residual RMS" in out and "fitted_robot.yaml" in out


def test_replay_with_the_fitted_robot_shows_it_against_the_run(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The round trip of issue 10 item 4: fit, then replay the bag with the fitted robot."""
    d = run_json(capsys, "fit", str(sim_bag), "--out", str(tmp_path), "--bootstrap", "0")
    fitted = run_json(
        capsys,
        "replay",
        str(sim_bag),
        "--robot",
        d["robot_file"],
        "--recompute",
        "--out",
        str(tmp_path / "fitted"),
    )
    configured = run_json(
        capsys,
        "replay",
        str(sim_bag),
        "--robot",
        "conventional",
        "--recompute",
        "--out",
        str(tmp_path / "configured"),
    )
    key = "prediction - measurement"
    assert fitted["sweep"][key]["rms_deg"] < configured["sweep"][key]["rms_deg"]
    assert fitted["prediction_source"] == "recomputed"


@pytest.fixture(scope="module")
def linear_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of the linear-pattern robot (its metadata says so)."""
    bag = tmp_path_factory.mktemp("linearbag") / "linear"
    simulate_run(
        load_robot("linear_optimal"),
        load_experiment("short_sweep"),
        options=SimOptions(
            measurement="truth",
            fps=25.0,
            plant_rate_hz=50.0,
            driver_rate_hz=100.0,
            sweep_rate_hz=50.0,
        ),
        bag=bag,
    )
    return bag


def test_a_bag_of_another_robot_is_refused(
    linear_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = linear_bag
    err = one_line_error(
        capsys, "fit", str(bag), "--robot", "conventional", "--out", str(tmp_path)
    )
    assert "another robot" in err and "linear_optimal" in err


def test_bags_of_two_robots_are_refused(
    sim_bag: Path, linear_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = linear_bag
    err = one_line_error(capsys, "fit", str(sim_bag), str(bag), "--out", str(tmp_path))
    assert "another robot" in err


def _field_only_bag(path: Path) -> Path:
    with BagWriter(path, topics=[T.topic_spec(T.FIELD_APPLIED)]) as bag:
        for k in range(50):
            t = 10**9 + k * 10**7
            bag.write(T.FIELD_APPLIED, t, M.make_field_state(t, 3e4, 0.01 * k))
    return path


def test_a_bag_without_tip_measurements_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _field_only_bag(tmp_path / "field_only")
    err = one_line_error(
        capsys, "fit", str(bag), "--robot", "conventional", "--out", str(tmp_path)
    )
    assert "no tip measurements" in err


def test_an_empty_bag_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "empty"
    with BagWriter(bag, topics=[T.topic_spec(T.TRACKER_TIP)]):
        pass
    err = one_line_error(
        capsys, "fit", str(bag), "--robot", "conventional", "--out", str(tmp_path)
    )
    assert str(bag) in err


def test_unknown_free_names_are_refused(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = one_line_error(
        capsys, "fit", str(sim_bag), "--free", "lambda", "mass", "--out", str(tmp_path)
    )
    assert "'mass'" in err and "known: lambda" in err


def test_a_missing_bag_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = one_line_error(capsys, "fit", str(tmp_path / "nope"))
    assert "not found" in err


def test_psi_tip_of_the_conventional_robot_is_refused(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = one_line_error(
        capsys, "fit", str(sim_bag), "--free", "psi_tip_deg", "--out", str(tmp_path)
    )
    assert "uniform" in err


def test_the_shipped_bag_is_fitted_as_the_conventional_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A real recording: the ideal simulated rig through ROS (docs/fit.md).

    No metadata, so the robot comes from its recorded predictions. Its truth is the
    configured robot up to what the model leaves out (ROS timing jitter, the tracker's
    small over-reading of large angles), so the check is that the fit stays near it.
    """
    bag = Path(__file__).resolve().parents[2] / "bags" / "reference_short_sweep_conventional"
    d = run_json(capsys, "fit", str(bag), "--out", str(tmp_path), "--bootstrap", "200")
    assert d["robot"] == "conventional" and d["success"]
    conventional = load_robot("conventional")
    lam = d["parameters"]["lambda"]
    assert abs(lam["value"] / conventional.lam - 1.0) < 0.002
    for name in ("field_offset_deg", "camera_offset_deg"):
        assert abs(d["parameters"][name]["value"]) < 0.3, name
    # ROS adds a camera-to-field latency of a fraction of a frame
    assert 0.0 < d["parameters"]["delay_s"]["value"] < 0.05
    assert any("recorded predictions" in n for n in d["notes"])
    assert d["rms_after_deg"] < 0.6 and math.isfinite(d["sigma_deg"])
    assert np.isfinite(d["correlation"]["matrix"]).all()
