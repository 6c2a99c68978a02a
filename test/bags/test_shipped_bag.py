"""The bag shipped in bags/: it opens without ROS and its replay prints the comparison."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags import absolute_topic, open_bag
from amscr_ros.bags.topics import DEFAULT_TOPICS
from amscr_ros.cli import main

SHIPPED = Path(__file__).resolve().parents[2] / "bags" / "reference_short_sweep_conventional"


def test_shipped_bag_is_small_and_complete() -> None:
    size = sum(p.stat().st_size for p in SHIPPED.iterdir())
    assert size < 5e6, "a few MB at most"
    bag = open_bag(SHIPPED)
    counts = {name: t.count for name, t in bag.topics.items()}
    for spec in DEFAULT_TOPICS:
        assert counts.get(absolute_topic(spec.name), 0) > 0, (
            f"{spec.name} missing from the shipped bag"
        )


def test_shipped_bag_opens_with_rosbags_and_mcap() -> None:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([SHIPPED]) as reader:
        names = {c.topic for c in reader.connections}
        conn = [c for c in reader.connections if c.topic == "/tracker/tip"]
        msgs = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conn)
        ]
    assert {absolute_topic(s.name) for s in DEFAULT_TOPICS} <= names
    assert any(m.valid for m in msgs)
    mcap_file = next(SHIPPED.glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == open_bag(SHIPPED).message_count


def test_shipped_bag_is_written_as_rosbag2_jazzy_writes_it() -> None:
    """The shipped bag comes from today's recorder: jazzy metadata, type hashes, CRCs."""
    import yaml
    from mcap.reader import make_reader

    info = yaml.safe_load((SHIPPED / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy"
    mcap_file = next(SHIPPED.glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert all("topic_type_hash" in c.metadata for c in summary.channels.values())
    assert summary.chunk_indexes and all(
        ci.compression in ("zstd", "") for ci in summary.chunk_indexes
    )
    with open(mcap_file, "rb") as f:  # every chunk's CRC is written (rosbag2 writes them)
        from mcap.records import Chunk
        from mcap.stream_reader import StreamReader

        records = StreamReader(f, emit_chunks=True).records
        crcs = [r.uncompressed_crc for r in records if isinstance(r, Chunk)]
    assert crcs and all(crc != 0 for crc in crcs)


def test_replay_of_the_shipped_bag_prints_the_table(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["replay", str(SHIPPED), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert (
        "theta_1" in out
        and "theta_5" in out
        and "model prediction" in out
        and "measurement (tracker)" in out
    )
    assert (tmp_path / "replay_hysteresis.png").is_file()


def test_recomputed_predictions_match_the_recorded_ones(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert (
        main(
            [
                "replay",
                str(SHIPPED),
                "--out",
                str(tmp_path),
                "--recompute",
                "--robot",
                "conventional",
                "--json",
            ]
        )
        == 0
    )
    d = json.loads(capsys.readouterr().out)
    assert d["prediction_source"] == "recomputed"
    table = d["table_deg"]
    # the model, recomputed offline from the recorded field, meets the tracker within 1 deg
    # at the postures
    assert (
        np.nanmax(
            np.abs(np.array(table["model prediction"]) - np.array(table["measurement (tracker)"]))
        )
        < 1.0
    )
    assert d["sweep"]["measurement - truth"]["rms_deg"] < 0.5


def test_replay_of_a_truncated_bag_warns_and_replays_what_it_can(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    import shutil

    bag = tmp_path / "cut"
    shutil.copytree(SHIPPED, bag)
    mcap_file = next(bag.glob("*.mcap"))
    with open(mcap_file, "r+b") as f:
        f.truncate(1_000_000)
    assert main(["replay", str(bag), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "Traceback" not in captured.err
    assert "theta_1" in captured.out


def test_replay_of_garbage_is_one_error_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(bytes(range(256)) * 20)
    assert main(["replay", str(junk), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("amscr: error:") and "\n" not in err
