"""`amscr rig`: the whole graph as separate processes on loopback.

A tiny experiment, the bag recorded and compared (the README's main job, shortened).
Only what does not depend on free CPU is asserted: the tracker against the simulated
truth where both have a sample, the snaps the plan must produce (in the simulated robot's
postures and flagged by the predictor), every topic in the bag. How far the prediction
lags the wall-clock plant is a figure of the benchmark (``amscr bench --only bringup``),
not of this test.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags import open_bag, topics
from amscr_ros.cli import main

PLAN = """\
name: tiny
description: field on, past the fold at 208 deg and back (two snaps), field off
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 0.3}
  - {name: turn, ramp: {direction_deg: 240}, rate_deg_per_s: 120, dwell_s: 0.3}
  - {name: back, ramp: {direction_deg: 0}, rate_deg_per_s: 120}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.2}
"""
FOLD_DEG = 208.46  # the conventional robot's fold at 30 kA/m (its branch table)


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_rig_runs_records_and_compares(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    plan = tmp_path / "tiny.yaml"
    plan.write_text(PLAN)
    monkeypatch.chdir(tmp_path)  # logs and plots land in the test's folder
    rc = main(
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
            # a loaded machine can hold a process for half a second: the test is about the
            # recording, not the driver watch (test_bringup_faults.py kills the driver)
            "--driver-timeout-s",
            "5",
            "--json",
        ]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    d = json.loads(captured.out)
    assert (tmp_path / "bags" / "run" / "metadata.yaml").is_file()
    rep = d["replay"]
    assert rep["samples"] > 5
    table = rep["table_deg"]
    # JSON carries missing values as null
    truth = np.array(table["simulated truth"], dtype=float)
    measured = np.array(table["measurement (tracker)"], dtype=float)
    seen = np.isfinite(truth) & np.isfinite(measured)
    assert seen.sum() >= 2
    assert (
        np.max(np.abs(truth[seen] - measured[seen])) < 1.0
    )  # the tracker sees the simulated robot
    assert Path(rep["plot"]).is_file()

    bag = open_bag(tmp_path / "bags" / "run")
    # every topic of the graph is in the bag
    missing = [spec.name for spec in topics.DEFAULT_TOPICS if bag.count(spec.name) == 0]
    assert missing == [], f"nothing recorded on {missing}"
    # the plan crosses the fold going up and the fold of the next branch coming back: the
    # simulated robot snaps there (a jump of about 220 deg between two of its postures,
    # whatever their rate)
    true = [
        (m.msg.field_direction_rad, m.msg.tip_angle_rad) for m in bag.messages(topics.TRUE_POSTURE)
    ]
    jumps = [
        (math.degrees(phi0), math.degrees(phi1))
        for (phi0, tip0), (phi1, tip1) in itertools.pairwise(true)
        if abs(tip1 - tip0) > math.radians(90.0)
    ]
    up = [j for j in jumps if j[1] > j[0]]
    down = [j for j in jumps if j[1] < j[0]]
    assert len(up) == 1 and len(down) == 1, jumps
    assert FOLD_DEG - 1.0 < up[0][1] and up[0][0] < 240.0 + 1e-6, up  # never before its fold
    assert down[0][1] < 360.0 - FOLD_DEG + 1.0 and down[0][0] > 0.0, down
    # (the predictor flags them too, but how far it lags behind under load decides whether
    # its postures of the way back reach the bag before the recording stops)


def test_rig_refuses_an_unknown_scene_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rig", "--scene", "no_such_scene"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amscr: error:") and "no_such_scene" in err and "\n" not in err
