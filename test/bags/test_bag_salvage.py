"""salvage_bag / ``amscr salvage``: a damaged or unfinished bag becomes a valid one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from amscr_ros.bags import (
    BagInputError,
    BagReadError,
    BagWriter,
    absolute_topic,
    open_bag,
    salvage_bag,
)
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M
from amscr_ros.cli import main

T0 = 1_700_000_000_000_000_000
N = 300


def write(path: Path, *, finish: bool = True) -> BagWriter:
    bag = BagWriter(
        path,
        topics=[T.TOPICS[T.TRACKER_TIP], T.TOPICS[T.CAMERA_IMAGE]],
        chunk_size=2048,
        custom_data={"experiment": "salvage"},
    )
    for k in range(N):
        t = T0 + k * 1_000_000
        bag.write(T.TRACKER_TIP, t, M.make_tip_measurement(t, 0.01 * k), publish_ns=t - 7)
    bag.flush()
    if finish:
        bag.finish()
    return bag


def flip_in_chunk(mcap: Path, which: int) -> None:
    from mcap.reader import make_reader

    with mcap.open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[which]
    data = bytearray(mcap.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 25] ^= 0x08
    mcap.write_bytes(bytes(data))


def test_salvage_a_damaged_bag(tmp_path: Path) -> None:
    write(tmp_path / "src")
    flip_in_chunk(tmp_path / "src" / "src.mcap", 4)
    with pytest.raises(BagReadError):
        list(open_bag(tmp_path / "src").messages())
    result = salvage_bag(tmp_path / "src", tmp_path / "fixed")
    assert result.source_partial and result.messages_lost > 0
    assert result.messages + result.messages_lost == N
    assert "messages lost" in result.describe()
    fixed = open_bag(tmp_path / "fixed")  # complete: no allow_partial needed
    assert not fixed.partial and fixed.count(T.TRACKER_TIP) == result.messages
    assert fixed.custom_data["experiment"] == "salvage"
    assert fixed.custom_data["salvaged_from"] == str(tmp_path / "src")
    assert "messages lost" in fixed.custom_data["salvage"]
    src = open_bag(tmp_path / "src", allow_partial=True)
    assert [r[:5] for r in fixed.records()] == [r[:5] for r in src.records()]  # times kept
    assert all(r.t_ns - r.publish_ns == 7 for r in fixed.records())
    for name in (absolute_topic(T.TRACKER_TIP), absolute_topic(T.CAMERA_IMAGE)):
        assert fixed.topics[name].type_hash == src.topics[name].type_hash != ""
        assert fixed.topics[name].offered_qos_profiles == src.topics[name].offered_qos_profiles
    assert fixed.topics[absolute_topic(T.CAMERA_IMAGE)].reliability == "reliable"


def test_salvage_an_unfinished_recording(tmp_path: Path) -> None:
    writer = write(tmp_path / "killed", finish=False)
    writer._close_stream()  # the process died: no summary, no metadata.yaml
    result = salvage_bag(tmp_path / "killed", tmp_path / "fixed", compression="zstd")
    assert result.source_partial and result.messages == N and result.messages_lost == 0
    assert open_bag(tmp_path / "fixed").count(T.TRACKER_TIP) == N
    assert (tmp_path / "fixed" / "metadata.yaml").is_file()


def test_salvage_refuses_bad_targets(tmp_path: Path) -> None:
    write(tmp_path / "src")
    with pytest.raises(BagInputError, match="must not be the source"):
        salvage_bag(tmp_path / "src", tmp_path / "src" / "inner")
    (tmp_path / "taken").mkdir()
    with pytest.raises(Exception, match="exists already"):
        salvage_bag(tmp_path / "src", tmp_path / "taken")
    with pytest.raises(BagReadError, match="no such file"):
        salvage_bag(tmp_path / "nope", tmp_path / "out")


def test_amscr_salvage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write(tmp_path / "src")
    shutil.copytree(tmp_path / "src", tmp_path / "dmg")
    flip_in_chunk(tmp_path / "dmg" / "src.mcap", 2)
    assert main(["salvage", str(tmp_path / "dmg"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["target"] == str(tmp_path / "dmg_salvaged")
    assert out["messages"] + out["messages_lost"] == N and out["damaged_regions"]
    assert out["damaged_regions"][0]["reason"] == "chunk CRC mismatch"
    assert main(["salvage", str(tmp_path / "src"), "--out", str(tmp_path / "copy")]) == 0
    assert "was intact" in capsys.readouterr().out
    assert main(["salvage", str(tmp_path / "src"), "--out", str(tmp_path / "copy")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["salvage", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "not found" in err and len(err.strip().splitlines()) == 1
