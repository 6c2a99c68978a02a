"""Damaged bags: every readable chunk is kept, the loss is counted, nothing raises.

The campaign of issue 8 as tests: single-bit flips anywhere in a bag of many chunks,
truncation at any point, a damaged summary, a damaged record header. With
``allow_partial=True`` a flip costs at most the chunk it hits (the chunk CRCs find it) and
the bag says how many messages were lost; without it, the damage is one clear error.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags import BagReadError, BagWriter, open_bag
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M

T0 = 1_700_000_000_000_000_000
N = 600


def write_bag(path: Path, compression: str | None = None) -> dict[int, bytes]:
    """A bag of N tip measurements in ~20 chunks; its messages by log time (CDR bytes)."""
    sent = {}
    with BagWriter(
        path, topics=[T.TOPICS[T.TRACKER_TIP]], compression=compression, chunk_size=4096
    ) as bag:
        for k in range(N):
            t = T0 + k * 1_000_000
            msg = M.make_tip_measurement(t, 0.001 * k, tip_x_mm=float(k))
            sent[t] = M.serialize(msg)
            bag.write(T.TRACKER_TIP, t, msg)
    return sent


@pytest.fixture(scope="module", params=[None, "zstd"], ids=["plain", "zstd"])
def original(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[int, bytes]]:
    path = tmp_path_factory.mktemp("damage") / "bag"
    sent = write_bag(path, request.param)
    return path, sent


def per_chunk_max(path: Path) -> int:
    """The most messages one chunk of the bag holds."""
    from mcap.reader import make_reader

    with (path / "bag.mcap").open("rb") as stream:
        summary = make_reader(stream).get_summary()
    counts = []
    for ci in summary.chunk_indexes:
        offsets = sorted(ci.message_index_offsets.values())
        end = ci.chunk_start_offset + ci.chunk_length + ci.message_index_length
        counts.append(
            sum((b - a - 15) // 16 for a, b in zip(offsets, offsets[1:] + [end], strict=True))
        )
    assert sum(counts) == N and len(counts) > 10
    return max(counts)


def damaged_copy(original: Path, tmp_path: Path, edit) -> Path:
    copy = tmp_path / "bag"
    shutil.copytree(original, copy)
    mcap = copy / "bag.mcap"
    data = bytearray(mcap.read_bytes())
    edit(data)
    mcap.write_bytes(bytes(data))
    return copy


def check_partial(path: Path, sent: dict[int, bytes]) -> tuple[int, int]:
    """Open with allow_partial; every message read is one that was written. (read, lost)."""
    bag = open_bag(path, allow_partial=True)
    read = {m.t_ns: m.msg for m in bag.messages(raw=True)}
    assert len(read) == bag.message_count == bag.count(T.TRACKER_TIP)
    assert all(sent[t] == data for t, data in read.items())  # nothing garbled gets through
    lost = N - len(read)
    if bag.damage.unknown_regions == 0:
        assert bag.damage.messages_lost == lost, bag.warning
    if lost:
        assert bag.partial and str(lost) in bag.warning or bag.damage.unknown_regions
    return len(read), lost


def test_sixty_single_bit_flips(original, tmp_path: Path) -> None:
    path, sent = original
    size = (path / "bag.mcap").stat().st_size
    rng = np.random.default_rng(8)
    positions = rng.integers(0, size, 60)
    positions[:3] = [3, size - 3, size - 40]  # the magic, the end magic, the footer
    results = []
    for k, pos in enumerate(positions):
        bit = int(rng.integers(0, 8))
        trial = tmp_path / f"flip{k}"

        def flip(data: bytearray, pos: int = int(pos), bit: int = bit) -> None:
            data[pos] ^= 1 << bit

        copy = damaged_copy(path, trial, flip)
        if pos < 8:
            with pytest.raises(BagReadError, match="not an MCAP file"):
                open_bag(copy, allow_partial=True)
            continue
        read, lost = check_partial(copy, sent)
        assert lost <= per_chunk_max(path), (pos, bit, lost)
        results.append(lost)
        try:  # without allow_partial: read all, or one clear line
            assert sum(1 for _ in open_bag(copy).messages(raw=True)) == N
        except BagReadError as err:
            assert "\n" not in str(err) and "allow_partial=True" in str(err)
    assert len(results) >= 55 and sum(1 for lost in results if lost == 0) >= 1


def test_truncated_anywhere_keeps_the_complete_chunks(original, tmp_path: Path) -> None:
    path, sent = original
    size = (path / "bag.mcap").stat().st_size
    for k, cut in enumerate(np.linspace(60, size - 1, 25).astype(int)):
        copy = damaged_copy(
            path, tmp_path / f"cut{k}", lambda data, cut=cut: data.__delitem__(slice(cut, None))
        )
        read, lost = check_partial(copy, sent)
        # what is lost is the chunk cut in two (and everything after the cut)
        kept = sorted(sent)[:read]
        assert [m.t_ns for m in open_bag(copy, allow_partial=True).messages(raw=True)] == kept
        with pytest.raises(BagReadError, match="truncated or unfinished") as info:
            open_bag(copy)
        assert "\n" not in str(info.value)


def test_damaged_summary_loses_nothing(original, tmp_path: Path) -> None:
    path, sent = original

    def spoil_summary(data: bytearray) -> None:
        data[-8 - 29 - 100] ^= 0xFF  # inside the summary (its CRC no longer matches)

    copy = damaged_copy(path, tmp_path, spoil_summary)
    with pytest.raises(BagReadError, match="damaged summary"):
        open_bag(copy)
    bag = open_bag(copy, allow_partial=True)
    assert bag.partial and "damaged summary" in bag.warning and not bag.damage
    assert check_partial(copy, sent) == (N, 0)


def test_damaged_record_length_is_skipped_by_resync(original, tmp_path: Path) -> None:
    """A flipped bit in a chunk's length: the reader finds the next record and goes on."""
    from mcap.reader import make_reader

    path, sent = original
    with (path / "bag.mcap").open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[5]

    def spoil_length(data: bytearray) -> None:
        data[chunk.chunk_start_offset + 4] ^= 0x40  # a length byte: the record now "ends" far away
        data[-8 - 29 - 100] ^= 0xFF  # and the summary, so that the file is scanned

    copy = damaged_copy(path, tmp_path, spoil_length)
    read, lost = check_partial(copy, sent)
    bag = open_bag(copy, allow_partial=True)
    assert 0 < lost <= per_chunk_max(path) and bag.damage.unknown_regions == 0
    assert "damaged record header" in bag.warning


def test_other_readers_see_the_damage_too(original, tmp_path: Path) -> None:
    """With the chunk CRCs written, rosbags refuses a damaged chunk instead of garbage."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    path, _ = original
    with (path / "bag.mcap").open("rb") as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[3]

    def flip(data: bytearray) -> None:
        data[chunk.chunk_start_offset + chunk.chunk_length - 30] ^= 0x04

    copy = damaged_copy(path, tmp_path, flip)
    with (
        AnyReader([copy]) as reader,
        pytest.raises(Exception, match="(?i)checksum|crc|zstd|decompress"),
    ):
        for _ in reader.messages():
            pass
