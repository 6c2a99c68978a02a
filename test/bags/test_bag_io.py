"""BagWriter / open_bag: round trips through our reader, rosbags' and mcap's, and damage."""

from __future__ import annotations

import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from amscr_ros.bags import (
    BagError,
    BagReadError,
    BagWriteError,
    BagWriter,
    absolute_topic,
    open_bag,
)
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M

T0 = 1_700_000_000_000_000_000
FRAMES = 3


def one_of_each(t: int) -> dict[str, object]:
    """A message for every default topic, stamped t (ns)."""
    return {
        T.FIELD_REQUEST: M.make_field_request(t, 30e3, 0.25),
        T.FIELD_APPLIED: M.make_field_state(t, 29.9e3, 0.2501),
        T.COIL_CURRENTS: M.make_coil_currents(
            t,
            requested=[-3.0, 11.6, 0.0],
            commanded=[-3.0, 11.6, 0.0],
            measured=[-2.98, 11.58, 0.01],
        ),
        T.TRUE_POSTURE: M.make_posture(
            t,
            np.linspace(0.0, 0.5, 10),
            branch=0,
            shape_x=np.zeros(11),
            shape_y=np.linspace(0, 0.025, 11),
            field_magnitude=30e3,
            field_direction=0.25,
        ),
        T.CAMERA_IMAGE: M.make_image(t, np.arange(64 * 48, dtype=np.uint8).reshape(48, 64)),
        T.CAMERA_INFO: M.make_camera_info(t, 64, 48, fx=10.0, fy=10.0, cx=32.0, cy=24.0),
        T.TRACKER_TIP: M.make_tip_measurement(
            t, 0.49, tip_x_mm=-5.9, tip_y_mm=24.1, confidence=0.9
        ),
        T.PREDICTED_POSTURE: M.make_posture(t, np.linspace(0.0, 0.48, 10)),
        T.PREDICTOR_MARKER: M.make_line_strip_marker(t, [0.0, 0.001], [0.0, 0.025]),
        T.EXPERIMENT_EVENTS: M.make_experiment_event(t, 1, "sweep", "up", step_index=2),
        T.DIAGNOSTICS: M.make_diagnostic_array(
            t, [{"name": "coil_driver", "level": 0, "values": {"temperature_c": "31.5"}}]
        ),
    }


def write_all_topics(path: Path, compression: str | None = None) -> dict[str, int]:
    """Every default topic; FRAMES frames of each, images 64x48 mono8."""
    with BagWriter(
        path, topics=T.DEFAULT_TOPICS, compression=compression, custom_data={"experiment": "unit"}
    ) as bag:
        for frame in range(FRAMES):
            t = T0 + frame * 33_000_000
            for topic, msg in one_of_each(t).items():
                bag.write(topic, t, msg)
        counts = bag.stats()
    return counts


@pytest.fixture(params=[None, "zstd"], ids=["plain", "zstd"])
def all_topics_bag(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    path = tmp_path / "all_topics"
    counts = write_all_topics(path, request.param)
    assert counts == {absolute_topic(spec.name): FRAMES for spec in T.DEFAULT_TOPICS}
    return path


def test_layout_and_metadata(all_topics_bag: Path) -> None:
    files = sorted(p.name for p in all_topics_bag.iterdir())
    assert files == ["all_topics.mcap", "metadata.yaml"]
    info = yaml.safe_load((all_topics_bag / "metadata.yaml").read_text())
    meta = info["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["all_topics.mcap"]
    assert meta["message_count"] == FRAMES * len(T.DEFAULT_TOPICS)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0
    assert meta["duration"]["nanoseconds"] == (FRAMES - 1) * 33_000_000
    assert meta["files"][0]["message_count"] == meta["message_count"]
    assert meta["compression_mode"] == ""
    assert meta["custom_data"] == {"experiment": "unit"}
    assert meta["ros_distro"] == "jazzy"
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == {absolute_topic(t) for t in T.TOPICS}
    for name, entry in topics.items():
        spec = T.TOPICS[name.lstrip("/")]
        tm = entry["topic_metadata"]
        assert entry["message_count"] == FRAMES
        assert tm["type"] == spec.msgtype
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"].startswith("RIHS01_")
        (qos,) = tm["offered_qos_profiles"]
        expected = "reliable"  # sensor streams too (REP 2003: published reliable)
        assert qos["reliability"] == expected
        assert qos["history"] == "keep_last" and qos["durability"] == "volatile"


def test_our_reader(all_topics_bag: Path) -> None:
    bag = open_bag(all_topics_bag)
    assert not bag.partial and bag.warning == ""
    assert bag.message_count == FRAMES * len(T.DEFAULT_TOPICS)
    assert (bag.start_ns, bag.end_ns) == (T0, T0 + (FRAMES - 1) * 33_000_000)
    assert {n: (i.msgtype, i.count) for n, i in bag.topics.items()} == {
        absolute_topic(s.name): (s.msgtype, FRAMES) for s in T.DEFAULT_TOPICS
    }
    assert bag.topics[absolute_topic(T.CAMERA_IMAGE)].reliability == "reliable"
    assert bag.topics[T.TRACKER_TIP].reliability == "reliable"
    times = [m.t_ns for m in bag.messages()]
    assert times == sorted(times) and len(times) == bag.message_count
    images = list(bag.messages(T.CAMERA_IMAGE))
    assert len(images) == FRAMES
    pixels = M.image_pixels(images[0].msg)
    assert pixels.shape == (48, 64)
    assert np.array_equal(pixels, np.arange(64 * 48, dtype=np.uint8).reshape(48, 64))
    tips = [m.msg for m in bag.messages([T.TRACKER_TIP, "/not/recorded"])]
    assert [M.stamp_ns(m) for m in tips] == [T0 + k * 33_000_000 for k in range(FRAMES)]
    assert tips[0].tip_angle_rad == 0.49 and tips[0].valid
    coils = next(iter(bag.messages(T.COIL_CURRENTS))).msg
    assert np.allclose(coils.measured_a, [-2.98, 11.58, 0.01])
    bare = open_bag(all_topics_bag / "all_topics.mcap")
    assert bare.message_count == bag.message_count and set(bare.topics) == set(bag.topics)


def test_rosbags_own_reader(all_topics_bag: Path) -> None:
    """Rosbags' AnyReader, with only the definitions embedded in the bag (hashes checked)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([all_topics_bag]) as reader:
        assert reader.message_count == FRAMES * len(T.DEFAULT_TOPICS)
        assert {c.topic: c.msgtype for c in reader.connections} == {
            absolute_topic(s.name): s.msgtype for s in T.DEFAULT_TOPICS
        }
        seen = {}
        for conn, _t_ns, raw in reader.messages():
            seen[conn.topic.lstrip("/")] = reader.deserialize(raw, conn.msgtype)
        assert seen[T.FIELD_APPLIED].magnitude_a_per_m == 29.9e3
        assert seen[T.EXPERIMENT_EVENTS].phase == "up"
        assert seen[T.CAMERA_IMAGE].width == 64


def test_plain_mcap_reader(all_topics_bag: Path) -> None:
    from mcap.reader import make_reader

    with (all_topics_bag / "all_topics.mcap").open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == FRAMES * len(T.DEFAULT_TOPICS)
        assert {s.name for s in summary.schemas.values()} == {s.msgtype for s in T.DEFAULT_TOPICS}
        assert all(s.encoding == "ros2msg" and s.data for s in summary.schemas.values())
        assert all(
            c.message_encoding == "cdr" and "offered_qos_profiles" in c.metadata
            for c in summary.channels.values()
        )
        messages = list(reader.iter_messages(topics=[absolute_topic(T.FIELD_REQUEST)]))
        assert len(messages) == FRAMES
        schema, channel, message = messages[0]
        msg = M.deserialize(message.data, schema.name)
        assert msg.magnitude_a_per_m == 30e3 and message.log_time == T0
        # written at the start and at the end, as rosbag2 does; readers take the last
        records = list(reader.iter_metadata())
        assert [m.name for m in records] == ["rosbag2", "rosbag2"]
        assert {m.metadata["ROS_DISTRO"] for m in records} == {"jazzy"}
        final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
        assert final["message_count"] == FRAMES * len(T.DEFAULT_TOPICS)
        assert final["custom_data"] == {"experiment": "unit"}


def test_write_serialized_round_trip(tmp_path: Path) -> None:
    msg = M.make_posture(T0, [0.1, 0.2, 0.3], field_direction=1.25, snapped=True)
    cdr = M.serialize(msg)
    assert cdr[:2] == b"\x00\x01"  # CDR little endian encapsulation header
    with BagWriter(
        tmp_path / "raw", topics=[(T.PREDICTED_POSTURE, "amscr_msgs/msg/Posture")]
    ) as bag:
        bag.write_serialized(T.PREDICTED_POSTURE, T0, cdr)
        bag.write_serialized(T.PREDICTED_POSTURE, T0 + 1, memoryview(cdr))
    raws = [m.msg for m in open_bag(tmp_path / "raw").messages(raw=True)]
    assert raws == [cdr, cdr]
    back = next(iter(open_bag(tmp_path / "raw").messages())).msg
    assert np.array_equal(back.segment_angles_rad, [0.1, 0.2, 0.3])
    assert back.snapped and back.field_direction_rad == 1.25


def test_finish_twice_and_no_write_after(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "b", topics=[(T.FIELD_REQUEST, "amscr_msgs/msg/FieldRequest")])
    bag.write(T.FIELD_REQUEST, T0, M.make_field_request(T0, 1.0, 0.0))
    bag.finish()
    bag.finish()
    with bag:
        pass  # __exit__ finishes again: still fine
    assert bag.finished and bag.stats() == {absolute_topic(T.FIELD_REQUEST): 1}
    with pytest.raises(BagWriteError, match="is finished"):
        bag.write(T.FIELD_REQUEST, T0, M.make_field_request(T0, 1.0, 0.0))
    assert open_bag(tmp_path / "b").message_count == 1


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagWriteError, match="exists already; not overwriting"):
        BagWriter(tmp_path / "taken")
    write_all_topics(tmp_path / "done")
    before = (tmp_path / "done" / "done.mcap").read_bytes()
    with pytest.raises(BagWriteError, match="done exists already"):
        BagWriter(tmp_path / "done", topics=T.DEFAULT_TOPICS)
    assert (tmp_path / "done" / "done.mcap").read_bytes() == before


def test_writer_errors_name_the_culprit(tmp_path: Path) -> None:
    with BagWriter(
        tmp_path / "e", topics=[(T.TRACKER_TIP, "amscr_msgs/msg/TipMeasurement")]
    ) as bag:
        with pytest.raises(BagWriteError, match="'/nope' was not added"):
            bag.write_serialized("/nope", T0, b"\x00\x01\x00\x00")
        with pytest.raises(BagWriteError, match="is amscr_msgs/msg/TipMeasurement, got a"):
            bag.write(T.TRACKER_TIP, T0, M.make_field_request(T0, 1.0, 0.0))
        with pytest.raises(BagWriteError, match="added already"):
            bag.add_topic(T.TRACKER_TIP, "amscr_msgs/msg/TipMeasurement")
        with pytest.raises(BagWriteError, match="unknown message type"):
            bag.add_topic("/x", "amscr_msgs/msg/Nope")
        with pytest.raises(BagWriteError, match="must be bytes"):
            bag.write_serialized(T.TRACKER_TIP, T0, "text")  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="t_ns must be in"):
            bag.write(T.TRACKER_TIP, -1, M.make_tip_measurement(0, 0.0))
        with pytest.raises(ValueError, match="qos must be one of"):
            bag.add_topic("/y", "std_msgs/msg/String", qos="fast")
    with pytest.raises(ValueError, match="compression must be one of"):
        BagWriter(tmp_path / "c", compression="lz4")


def test_exception_in_with_block_keeps_the_data(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="node crashed"):
        with BagWriter(tmp_path / "x", topics=T.DEFAULT_TOPICS) as bag:
            bag.write(T.TRACKER_TIP, T0, M.make_tip_measurement(T0, 0.1))
            raise RuntimeError("node crashed")
    assert open_bag(tmp_path / "x").count(T.TRACKER_TIP) == 1


def test_write_serialized_from_threads(tmp_path: Path) -> None:
    topics = [T.FIELD_APPLIED, T.TRACKER_TIP, T.PREDICTED_POSTURE, T.TRUE_POSTURE]
    payload = {
        T.FIELD_APPLIED: M.serialize(M.make_field_state(T0, 1.0, 0.0)),
        T.TRACKER_TIP: M.serialize(M.make_tip_measurement(T0, 0.0)),
        T.PREDICTED_POSTURE: M.serialize(M.make_posture(T0, [0.0])),
        T.TRUE_POSTURE: M.serialize(M.make_posture(T0, [0.0])),
    }
    per_thread = 300
    with BagWriter(tmp_path / "mt", topics=T.DEFAULT_TOPICS) as bag:

        def work(topic: str) -> None:
            for k in range(per_thread):
                bag.write_serialized(topic, T0 + k, payload[topic])
                if k % 100 == 50:
                    bag.flush()

        threads = [threading.Thread(target=work, args=(topic,)) for topic in topics]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    bag_read = open_bag(tmp_path / "mt")
    assert {t: bag_read.count(t) for t in topics} == {t: per_thread for t in topics}
    assert sum(1 for _ in bag_read.messages(topics)) == per_thread * len(topics)


# --------------------------------------------------------------------------- damage


def chunked_bag(path: Path, groups: int = 4, per_group: int = 5) -> None:
    """A bag with one MCAP chunk per group of messages (flush after each group)."""
    with BagWriter(path, topics=T.DEFAULT_TOPICS) as bag:
        for g in range(groups):
            for k in range(per_group):
                t = T0 + (g * per_group + k) * 1_000_000
                bag.write(T.TRACKER_TIP, t, M.make_tip_measurement(t, 0.01 * k))
            bag.flush()


def chunk_offsets(mcap_path: Path) -> list[tuple[int, int]]:
    from mcap.reader import make_reader

    with mcap_path.open("rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    return [(c.chunk_start_offset, c.chunk_length) for c in indexes]


def test_truncated_file_raises_one_clear_line(tmp_path: Path) -> None:
    chunked_bag(tmp_path / "full")
    mcap = tmp_path / "full" / "full.mcap"
    start, length = chunk_offsets(mcap)[-1]
    shutil.copytree(tmp_path / "full", tmp_path / "cut")
    cut = tmp_path / "cut" / "full.mcap"
    with cut.open("r+b") as stream:
        stream.truncate(start + length // 2)
    with pytest.raises(BagReadError, match=r"full\.mcap is truncated or unfinished") as info:
        open_bag(tmp_path / "cut")
    assert "\n" not in str(info.value) and "allow_partial=True" in str(info.value)
    with pytest.raises(BagReadError, match="truncated"):
        open_bag(cut)


def test_truncated_file_partial_read(tmp_path: Path) -> None:
    chunked_bag(tmp_path / "full", groups=4, per_group=5)
    mcap = tmp_path / "full" / "full.mcap"
    offsets = chunk_offsets(mcap)
    assert len(offsets) == 4
    start, length = offsets[-1]
    with mcap.open("r+b") as stream:
        stream.truncate(start + length // 2)
    bag = open_bag(tmp_path / "full", allow_partial=True)
    assert bag.partial and "truncated" in bag.warning and "3 complete chunks" in bag.warning
    assert bag.count(T.TRACKER_TIP) == 15 and bag.message_count == 15
    assert set(bag.topics) == {absolute_topic(t) for t in T.TOPICS}
    assert bag.topics[absolute_topic(T.CAMERA_IMAGE)].reliability == "reliable"
    times = [m.t_ns for m in bag.messages(T.TRACKER_TIP)]
    assert times == [T0 + k * 1_000_000 for k in range(15)]
    assert (bag.start_ns, bag.end_ns) == (times[0], times[-1])


def test_unfinished_recording_is_read_partially(tmp_path: Path) -> None:
    """A recorder killed before finish(): no metadata.yaml, no footer; flushed chunks count."""
    writer = BagWriter(tmp_path / "killed", topics=T.DEFAULT_TOPICS)
    try:
        for k in range(10):
            writer.write(T.TRACKER_TIP, T0 + k, M.make_tip_measurement(T0 + k, 0.0))
        writer.flush()
        writer.write(T.TRACKER_TIP, T0 + 10, M.make_tip_measurement(T0 + 10, 0.0))  # buffered
        assert not (tmp_path / "killed" / "metadata.yaml").exists()
        with pytest.raises(BagReadError, match="truncated or unfinished"):
            open_bag(tmp_path / "killed")
        bag = open_bag(tmp_path / "killed", allow_partial=True)
        assert bag.partial and bag.count(T.TRACKER_TIP) == 10
        assert len(list(bag.messages())) == 10
    finally:
        writer._abort()  # simulate the crash: close the file without a summary


def test_garbage_and_missing_files(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    for allow_partial in (False, True):
        with pytest.raises(BagReadError, match=r"garbage\.mcap is not an MCAP file"):
            open_bag(garbage, allow_partial=allow_partial)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(BagReadError, match="empty.mcap is empty"):
        open_bag(empty)
    with pytest.raises(BagReadError, match="no such file or folder"):
        open_bag(tmp_path / "missing")
    (tmp_path / "not_a_bag").mkdir()
    with pytest.raises(BagReadError, match="not a bag folder"):
        open_bag(tmp_path / "not_a_bag")
    write_all_topics(tmp_path / "bad_meta")
    (tmp_path / "bad_meta" / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    with pytest.raises(BagReadError, match="cannot read bag .*bad_meta"):
        open_bag(tmp_path / "bad_meta")
    assert issubclass(BagReadError, BagError)


def test_damaged_chunk_in_the_middle(tmp_path: Path) -> None:
    """Garbage over the third of four chunks: the index is intact, so the bag opens.

    Reading the damaged chunk raises a BagReadError (allow_partial only covers files that
    cannot be opened).
    """
    chunked_bag(tmp_path / "d")
    mcap = tmp_path / "d" / "d.mcap"
    start, length = chunk_offsets(mcap)[2]
    data = bytearray(mcap.read_bytes())
    noise = np.random.default_rng(3).integers(0, 256, length - 1, dtype=np.uint8)
    data[start + 1 : start + length] = noise.tobytes()
    mcap.write_bytes(bytes(data))
    bag = open_bag(tmp_path / "d")
    assert bag.message_count == 20
    with pytest.raises(BagReadError, match=r"cannot read bag .*d: "):
        list(bag.messages())


def test_header_only_file_is_an_empty_partial_bag(tmp_path: Path) -> None:
    """A recording that has not flushed yet (0 bytes, or only the MCAP header) is empty.

    Not an error: ``allow_partial=True`` is what a reader of a running recording uses.
    """
    writer = BagWriter(tmp_path / "fresh", topics=T.DEFAULT_TOPICS)
    try:
        bag = open_bag(tmp_path / "fresh", allow_partial=True)
        assert bag.partial and bag.message_count == 0 and list(bag.messages()) == []
        assert "empty" in bag.warning or "no data yet" in bag.warning or bag.topics
        with pytest.raises(BagReadError):
            open_bag(tmp_path / "fresh")  # unfinished: refused without allow_partial
    finally:
        writer._abort()
    (tmp_path / "zero").mkdir()
    (tmp_path / "zero" / "zero.mcap").write_bytes(b"")
    bag = open_bag(tmp_path / "zero", allow_partial=True)
    assert bag.partial and bag.message_count == 0 and "no data yet" in bag.warning
    assert (bag.start_ns, bag.end_ns, bag.duration_ns) == (None, None, 0)
    from mcap.writer import Writer

    (tmp_path / "header").mkdir()
    with (tmp_path / "header" / "header.mcap").open("wb") as stream:
        Writer(stream).start(profile="ros2", library="test")  # the header, nothing else
    assert (tmp_path / "header" / "header.mcap").stat().st_size < 64
    bag = open_bag(tmp_path / "header", allow_partial=True)
    assert bag.partial and bag.message_count == 0 and "no data yet" in bag.warning
