"""Engine commands: the inputs of issues 8 (item 5) and 9 at the command line."""

from __future__ import annotations

import json

import pytest

from amscr_ros.cli import main


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--width-mm", "1e-320"], "--width-mm must be in [0.0001, 1000] mm"),
        (["--thickness-mm", "1e-300"], "--thickness-mm must be in [0.0001, 1000] mm"),
        (["--youngs-modulus-pa", "1e-320"], "--youngs-modulus-pa must be in [1, 1e+13] Pa"),
        (["--free-length-mm", "0"], "--free-length-mm must be in"),
        (["--magnetization-a-per-m", "1e-320"], "--magnetization-a-per-m must be 0 or at least"),
        (["--field-a-per-m", "1e-320"], "--field-a-per-m must be 0 or at least"),
        (["--lambda", "2e6"], "--lambda must be in [0, 1e+06]"),
    ],
)
def test_physical_options_are_checked_in_their_own_units(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    assert main(["workspace", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err, err


def test_lambda_above_the_old_magnetization_bound(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "workspace", "--lambda", "1e4")
    assert d["robot"]["lambda"] == pytest.approx(1e4)


def test_negative_values_are_values(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, "workspace", "--pattern", "custom", "--samples-deg", "-109.8,20,45")
    assert d["robot"]["pattern"] == "custom"
    d = run_json(capsys, "workspace", "--tip-deg", "-1e-3", "--pattern", "linear")
    assert d["robot"]["tip_deg"] == pytest.approx(-1e-3)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["map", "--n", "100000", "--no-plot"], "n (segments) must be in [1, 20000]"),
        (["map", "--n", "10000", "--no-plot"], "would take about"),
        (["design", "--n", "20000", "--no-plot"], "would take about"),
        (["design", "--tip-step-deg", "1e-9", "--no-plot"], "at most 100000"),
        (["calibrate", "--n", "20000", "--target-deg", "123", "--engine", "numpy"], "would take"),
    ],
)
def test_oversized_computations_are_refused_up_front(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err, err


def test_trapezoid_fold_at_n_640_is_exact(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 9: 89.4367 deg (bracketed) was reported where the discrete fold is 89.4351."""
    d = run_json(capsys, "workspace", "--discretization", "trapezoid", "--n", "640")
    assert d["snap_plus_tip_deg"] == pytest.approx(89.4351, abs=5e-5)


def test_engine_option_and_json_key(capsys: pytest.CaptureFixture[str]) -> None:
    from amscr_ros.cli.engine import ENGINE_CHOICES
    from amscr_ros.model.accel import ENGINES

    assert ENGINE_CHOICES == tuple(ENGINES)
    d = run_json(capsys, "workspace", "--engine", "numpy")
    assert d["engine"] == "numpy"
    fast = run_json(capsys, "workspace")
    assert fast["max_plus_deg"] == pytest.approx(d["max_plus_deg"], abs=1e-9)


@pytest.mark.parametrize("compress", [False, True])
def test_map_npz_plain_or_compressed(
    capsys: pytest.CaptureFixture[str], tmp_path, compress: bool
) -> None:
    import zipfile

    import numpy as np

    argv = ["map", "--phi-step-deg", "20", "--tip-step-deg", "20", "--no-plot", "--no-progress"]
    d = run_json(capsys, *argv, "--out", str(tmp_path), *(["--compress"] if compress else []))
    path = tmp_path / "energy_map.npz"
    with zipfile.ZipFile(path) as z:
        kinds = {info.compress_type for info in z.infolist()}
    assert kinds == {zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED}
    with np.load(path) as data:
        assert data["total"].dtype == np.float64 and data["total"].shape == tuple(d["shape"])
        np.testing.assert_array_equal(data["total"], data["elastic"] + data["magnetic"])
