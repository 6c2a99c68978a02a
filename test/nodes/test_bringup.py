"""`amscr rig`: the whole graph as separate processes on loopback.

A tiny experiment, the bag recorded and compared (the README's main job, shortened).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.cli import main

PLAN = """\
name: tiny
description: field on, a quarter turn and back, field off
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 0.3}
  - {name: turn, ramp: {direction_deg: 90}, rate_deg_per_s: 90}
  - {name: back, ramp: {direction_deg: 0}, rate_deg_per_s: 90}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.2}
"""


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_rig_runs_records_and_compares(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    plan = tmp_path / "tiny.yaml"
    plan.write_text(PLAN)
    monkeypatch.chdir(tmp_path)  # logs and plots land in the test's folder
    assert (
        main(
            [
                "rig",
                "--experiment",
                str(plan),
                "--bag-dir",
                str(tmp_path / "bags"),
                "--name",
                "run",
                "--out",
                str(tmp_path / "out"),
                "--json",
            ]
        )
        == 0
    )
    d = json.loads(capsys.readouterr().out)
    assert (tmp_path / "bags" / "run" / "metadata.yaml").is_file()
    rep = d["replay"]
    assert rep["samples"] > 20
    table = rep["table_deg"]
    # JSON carries missing values as null
    truth = np.array(table["simulated truth"], dtype=float)
    measured = np.array(table["measurement (tracker)"], dtype=float)
    seen = np.isfinite(truth) & np.isfinite(measured)
    assert seen.sum() >= 3
    assert (
        np.max(np.abs(truth[seen] - measured[seen])) < 1.0
    )  # the tracker sees the simulated robot
    assert rep["sweep"]["prediction - truth"]["rms_deg"] < 2.0
    assert Path(rep["plot"]).is_file()


def test_rig_refuses_an_unknown_scene_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rig", "--scene", "no_such_scene"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amscr: error:") and "no_such_scene" in err and "\n" not in err
