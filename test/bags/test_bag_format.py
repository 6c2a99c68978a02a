"""Bags as rosbag2 Jazzy writes them, with CRCs; what a flush keeps and a failed write leaves.

Checked with the mcap package's CRC-validating readers (chunk CRCs; the data-section CRC
with the non-seeking reader), the summary CRC computed here, and rosbags (which checks
chunk CRCs when they are set).
"""

from __future__ import annotations

import errno
import io
import struct
import zlib
from pathlib import Path
from typing import Any, BinaryIO

import pytest
import yaml

from amscr_ros.bags import BagWriteError, BagWriter, absolute_topic, get_typestore, open_bag
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M

T0 = 1_700_000_000_000_000_000
MAGIC = b"\x89MCAP0\r\n"


def tip(t: int, angle: float = 0.1) -> Any:
    return M.make_tip_measurement(t, angle)


def write_tips(path: Path, n: int, *, compression: str | None = None, **kw: Any) -> Path:
    with BagWriter(
        path,
        topics=[T.TOPICS[T.TRACKER_TIP], T.TOPICS[T.CAMERA_IMAGE]],
        compression=compression,
        **kw,
    ) as bag:
        for k in range(n):
            t = T0 + k * 1_000_000
            bag.write(T.TRACKER_TIP, t, tip(t, 0.001 * k), publish_ns=t - 500_000)
            if k % 10 == 0:
                bag.flush()
    return path


def summary_crc_ok(mcap: Path) -> bool:
    data = mcap.read_bytes()
    footer = data[-8 - 29 : -8]
    opcode, length, summary_start, _, crc = struct.unpack("<BQQQI", footer)
    assert (opcode, length) == (0x02, 20) and data[-8:] == MAGIC
    assert crc != 0, "summary CRC not written"
    return zlib.crc32(data[summary_start : len(data) - 8 - 4]) == crc


@pytest.mark.parametrize("compression", [None, "zstd"])
def test_jazzy_metadata_hashes_publish_times_and_crcs(
    tmp_path: Path, compression: str | None
) -> None:
    from mcap.reader import NonSeekingReader, make_reader
    from rosbags.highlevel import AnyReader

    path = write_tips(tmp_path / "b", 100, compression=compression)
    mcap = path / "b.mcap"
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy" and meta["version"] == 9
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
        for t in meta["topics_with_message_count"]
    }
    store = get_typestore()
    with mcap.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 100
        assert summary.statistics.chunk_count >= 10
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.metadata["topic_type_hash"] == store.hash_rihs01(schema.name)
            assert channel.metadata["topic_type_hash"] == hashes[channel.topic]
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["history"] == (
                "keep_last"
            )
        messages = list(reader.iter_messages())  # every chunk CRC checked
        assert len(messages) == 100
        assert all(m.log_time - m.publish_time == 500_000 for _, _, m in messages)
        assert all(c.compression == ("zstd" if compression else "") for c in summary.chunk_indexes)
    with mcap.open("rb") as stream:  # the data-section CRC (DataEnd) is checked too
        assert sum(1 for _ in NonSeekingReader(stream, validate_crcs=True).iter_messages()) == 100
    assert summary_crc_ok(mcap)
    with AnyReader([path]) as reader:
        assert reader.message_count == 100
        assert sum(1 for _ in reader.messages()) == 100


def test_crcs_detect_a_flipped_bit(tmp_path: Path) -> None:
    """Without CRCs (all 0 before) no reader could tell; now the chunk and summary CRCs do."""
    from mcap.reader import make_reader
    from mcap.stream_reader import CRCValidationError

    path = write_tips(tmp_path / "b", 30)
    mcap = path / "b.mcap"
    with mcap.open("rb") as stream:
        first = make_reader(stream).get_summary().chunk_indexes[0]
    data = bytearray(mcap.read_bytes())
    at = first.chunk_start_offset + first.chunk_length - 20  # inside a message of chunk 1
    data[at] ^= 0x10
    mcap.write_bytes(bytes(data))
    with mcap.open("rb") as stream, pytest.raises(CRCValidationError):
        list(make_reader(stream, validate_crcs=True).iter_messages())
    data[at] ^= 0x10
    data[-8 - 29 - 30] ^= 0x01  # in the summary
    mcap.write_bytes(bytes(data))
    assert not summary_crc_ok(mcap)


def test_flush_puts_the_topics_and_messages_on_disk(tmp_path: Path) -> None:
    """A bag killed right after it opened names its topics; after a flush, its messages."""
    writer = BagWriter(tmp_path / "k", topics=T.DEFAULT_TOPICS)
    try:
        bag = open_bag(tmp_path / "k", allow_partial=True)
        assert (
            bag.partial
            and bag.message_count == 0
            and set(bag.topics) == {absolute_topic(t) for t in T.TOPICS}
        )
        for k in range(5):
            writer.write(T.TRACKER_TIP, T0 + k, tip(T0 + k))
        assert open_bag(tmp_path / "k", allow_partial=True).message_count == 0  # pending
        writer.flush()
        assert open_bag(tmp_path / "k", allow_partial=True).count(T.TRACKER_TIP) == 5
    finally:
        writer._abort()


class FullDisk(io.RawIOBase):
    """A file that takes ``capacity`` bytes and then fails with ENOSPC (short write first)."""

    def __init__(self, path: Path, capacity: int) -> None:
        self._file: BinaryIO = open(path, "xb", buffering=0)  # noqa: SIM115
        self.capacity = capacity

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        room = self.capacity - self._file.tell()
        if room <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._file.write(bytes(data)[:room])

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def truncate(self, size: int | None = None) -> int:
        return self._file.truncate(size)

    def fileno(self) -> int:
        return self._file.fileno()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if not self.closed:
            super().close()  # flushes, through self.flush()
            self._file.close()


@pytest.mark.parametrize("compression", [None, "zstd"])
def test_disk_full_keeps_every_complete_chunk_and_finishes(
    tmp_path: Path, compression: str | None
) -> None:
    capacity = 40_000
    writer = BagWriter(
        tmp_path / "full",
        topics=[T.TOPICS[T.TRACKER_TIP]],
        compression=compression,
        chunk_size=4096,
        opener=lambda path: FullDisk(path, capacity),  # type: ignore[arg-type,return-value]
    )
    written = 0
    with pytest.raises(BagWriteError, match="disk is full") as info:
        for k in range(1_000_000):
            writer.write(T.TRACKER_TIP, T0 + k, tip(T0 + k))
            written += 1
            if k % 50 == 0:
                writer.flush()
    assert "\n" not in str(info.value)
    assert writer.failure is not None
    with pytest.raises(BagWriteError, match="recording stopped"):
        writer.write(T.TRACKER_TIP, T0, tip(T0))
    # cut back to the last complete chunk; the summary fits in the room that freed, unless
    # (here with zstd: many small chunks, a long summary) it does not
    try:
        writer.finish()
    except BagWriteError as err:
        assert compression == "zstd" and "no summary written" in str(err)
        complete = False
    else:
        complete = True
    writer.finish()
    bag = open_bag(tmp_path / "full", allow_partial=not complete)
    assert bag.partial is not complete
    kept = bag.count(T.TRACKER_TIP)
    assert 0 < kept <= written and kept + writer.lost_messages == written
    assert kept > written - 200, (kept, written)  # lost at most ~ one chunk of messages
    mcap = tmp_path / "full" / "full.mcap"
    assert mcap.stat().st_size <= capacity
    if complete:
        assert summary_crc_ok(mcap)
        meta = yaml.safe_load((tmp_path / "full" / "metadata.yaml").read_text())
        assert meta["rosbag2_bagfile_information"]["message_count"] == kept


def test_disk_full_with_no_room_for_the_summary(tmp_path: Path) -> None:
    """Even the summary does not fit: the file is cut back and left readable without it."""
    holder: dict[str, FullDisk] = {}

    def opener(path: Path) -> FullDisk:
        holder["f"] = FullDisk(path, 10**9)
        return holder["f"]

    writer = BagWriter(
        tmp_path / "nf",
        topics=[T.TOPICS[T.TRACKER_TIP]],
        chunk_size=2048,
        opener=opener,  # type: ignore[arg-type]
    )
    for k in range(200):
        writer.write(T.TRACKER_TIP, T0 + k, tip(T0 + k))
    writer.flush()
    good = holder["f"].tell()
    holder["f"].capacity = good + 100  # the next chunk (and any summary) will not fit
    with pytest.raises(BagWriteError):
        for k in range(200, 2000):
            writer.write(T.TRACKER_TIP, T0 + k, tip(T0 + k))
    with pytest.raises(BagWriteError, match="no summary written"):
        writer.finish()
    assert (tmp_path / "nf" / "nf.mcap").stat().st_size == good
    bag = open_bag(tmp_path / "nf", allow_partial=True)
    assert bag.partial and bag.count(T.TRACKER_TIP) == 200


FULL_DISK_SCRIPT = """
import json, shutil, subprocess, sys
from pathlib import Path
import numpy as np
from amscr_ros.bags import BagWriteError, BagWriter
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M

mnt, out, compression = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], check=True)
rng = np.random.default_rng(5)
writer = BagWriter(mnt / "bag", topics=[T.TOPICS[T.CAMERA_IMAGE]], compression=compression)
written, error = 0, ""
try:
    for k in range(10_000):
        pixels = rng.integers(0, 256, (48, 64), dtype=np.uint8)  # 3 kB that do not compress
        writer.write(T.CAMERA_IMAGE, 1_000_000 * k, M.make_image(1_000_000 * k, pixels))
        written += 1
        if k % 10 == 9:
            writer.flush()
except BagWriteError as err:
    error = str(err)
try:
    writer.finish()
    complete = True
except BagWriteError:
    complete = False
shutil.copytree(mnt / "bag", out / "bag")
print(json.dumps({"written": written, "lost": writer.lost_messages, "error": error,
                  "complete": complete}))
"""


def _namespace_prefix() -> list[str]:
    """A command prefix that runs a process in its own mount namespace, or skip."""
    import os
    import shutil
    import subprocess

    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for a private tmpfs")
    prefix = ["unshare", "--mount"] if os.geteuid() == 0 else ["unshare", "-rm"]
    probe = subprocess.run([*prefix, "true"], capture_output=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a mount namespace: {probe.stderr.decode().strip()}")
    return prefix


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_real_full_disk(tmp_path: Path, compression: str) -> None:
    """A 256 kB tmpfs in a private mount namespace fills up: ENOSPC from the kernel."""
    import json
    import subprocess
    import sys

    prefix = _namespace_prefix()
    (tmp_path / "mnt").mkdir()
    done = subprocess.run(
        [
            *prefix,
            sys.executable,
            "-c",
            FULL_DISK_SCRIPT,
            str(tmp_path / "mnt"),
            str(tmp_path),
            compression,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert "No space left on device" in result["error"] and "disk is full" in result["error"]
    bag = open_bag(tmp_path / "bag", allow_partial=True)
    assert bag.partial is not result["complete"]
    kept = bag.count(T.CAMERA_IMAGE)
    assert kept + result["lost"] == result["written"]
    assert kept >= result["written"] - 10  # at most the messages since the last flush
    assert kept >= 40  # ~ 256 kB of 3 kB images
