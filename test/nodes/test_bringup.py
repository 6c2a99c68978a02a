"""`amscr rig`: the whole graph as separate processes on loopback.

A tiny experiment, the bag recorded and compared (the README's main job, shortened).
Only what does not depend on free CPU is asserted: the tracker against the simulated
truth, the snaps the plan must produce, every topic in the bag. How far the prediction
lags the wall-clock plant is a figure of the benchmark (``amscr bench --only bringup``),
not of this test.
"""

from __future__ import annotations

import json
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
    # the plan crosses the fold going up and the fold of the next branch coming back
    snaps = rep["snaps"]
    assert len(snaps) >= 2, snaps
    up = [s for s in snaps if s["phi_after_deg"] > s["phi_before_deg"]]
    down = [s for s in snaps if s["phi_after_deg"] < s["phi_before_deg"]]
    assert up and down, snaps
    # no snap before its fold; under load it may be seen a few samples late, and a gap in
    # the tracker's samples can add a jump elsewhere (not asserted)
    assert any(FOLD_DEG - 15.0 < s["phi_before_deg"] < 240.0 + 1.0 for s in up), up
    assert any(-1.0 < s["phi_before_deg"] < 360.0 - FOLD_DEG + 15.0 for s in down), down
    # every topic of the graph is in the bag
    bag = open_bag(tmp_path / "bags" / "run")
    missing = [spec.name for spec in topics.DEFAULT_TOPICS if bag.count(spec.name) == 0]
    assert missing == [], f"nothing recorded on {missing}"
    assert Path(rep["plot"]).is_file()


def test_rig_refuses_an_unknown_scene_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rig", "--scene", "no_such_scene"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amscr: error:") and "no_such_scene" in err and "\n" not in err
