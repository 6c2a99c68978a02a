"""Read MCAP files record by record, finding and skipping damage (no ROS, no typestore).

The record layer below :func:`amscr_ros.bags.reader.open_bag`. Two ways to learn what a
file holds (its :class:`Layout`):

- :func:`read_layout` trusts the summary at the end of a complete file (Footer, summary
  CRC checked): schemas, channels, statistics, and where every chunk is. Fast: it reads
  the summary only. ``None`` when the file has no usable summary.
- :func:`scan_layout` reads the data section from the start, record by record, and
  checks every chunk (CRC of its uncompressed records, its compression, its records).
  A damaged chunk is noted (with the number of messages it held, when the message
  indexes after it say so) and skipped; a damaged record header (a flipped bit in a
  length) is skipped by searching forward for the next record that is plausible and
  consistent (a chunk whose sizes add up, a message index); a file that ends inside a
  record (killed while writing, truncated) keeps everything before it.

:func:`verify_layout` checks every chunk of a layout read from the summary in the same
way. :func:`iter_messages` then yields the messages of the readable chunks in log-time
order (chunks may overlap in time: they are merged, and a chunk is only read when its
first message is due).
"""

from __future__ import annotations

import heapq
import mmap
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from io import BytesIO
from pathlib import Path
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from amscr_ros.bags.mcap_writer import MAGIC

_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed CRC
_FOOTER_SIZE = 9 + 20
_KNOWN = frozenset(int(op) for op in Opcode)
_COMPRESSIONS = ("", "zstd", "lz4")
_MAX_UNCOMPRESSED = 1 << 32  # a chunk claiming more is not believed


class McapFormatError(Exception):
    """Not an MCAP file at all (missing, empty, bad magic)."""


class ChunkError(Exception):
    """A chunk (or a run of loose messages) cannot be read; the message says why."""


@dataclass(frozen=True)
class SchemaInfo:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema_id: int
    metadata: Mapping[str, str]


@dataclass(frozen=True)
class Segment:
    """Where messages are: a Chunk record, or a run of messages outside chunks.

    Attributes
    ----------
    offset, length : int
        Of the Chunk record (opcode and length included) or of the run, bytes.
    start, end : int
        Log times of its first and last message, ns.
    counts : Mapping[int, int] or None
        Messages per channel id; None when unknown.
    loose : bool
        A run of top-level Message records (no chunk).
    """

    offset: int
    length: int
    start: int
    end: int
    counts: Mapping[int, int] | None
    loose: bool = False

    @property
    def message_count(self) -> int | None:
        return None if self.counts is None else sum(self.counts.values())


@dataclass(frozen=True)
class DamagedRegion:
    """A part of the file that could not be read.

    Attributes
    ----------
    offset, length : int
        Bytes.
    reason : str
        One line.
    messages_lost : int or None
        Messages it held, when known (from the summary or from the message indexes after
        a damaged chunk); None when unknown.
    """

    offset: int
    length: int
    reason: str
    messages_lost: int | None = None


@dataclass(frozen=True)
class Layout:
    """What an MCAP file holds and where (see the module docstring).

    Attributes
    ----------
    path : Path
    size : int
        File size, bytes.
    profile, library : str
        Of the Header record.
    schemas, channels : Mapping[int, ...]
    segments : tuple of Segment
        Every chunk (and run of loose messages), in file order; damaged chunks are not in
        it once verified or scanned.
    metadata : tuple of (name, mapping)
        The Metadata records, in file order.
    statistics : Statistics or None
        Of the summary (None when scanned).
    complete : bool
        The file has a valid summary (and was read through it).
    reason : str
        Why the summary was not used (empty when complete).
    damage : tuple of DamagedRegion
    verified : bool
        Every segment was read and checked (:func:`scan_layout`, :func:`verify_layout`).
    """

    path: Path
    size: int
    profile: str
    library: str
    schemas: Mapping[int, SchemaInfo]
    channels: Mapping[int, ChannelInfo]
    segments: tuple[Segment, ...]
    metadata: tuple[tuple[str, Mapping[str, str]], ...]
    statistics: Statistics | None
    complete: bool
    reason: str = ""
    damage: tuple[DamagedRegion, ...] = ()
    verified: bool = False

    @property
    def counts(self) -> dict[int, int]:
        """Readable messages per channel id (of the segments; statistics when unverified)."""
        if not self.verified and self.statistics is not None:
            return {
                cid: self.statistics.channel_message_counts.get(cid, 0) for cid in self.channels
            }
        counts = dict.fromkeys(self.channels, 0)
        for seg in self.segments:
            for cid, n in (seg.counts or {}).items():
                counts[cid] = counts.get(cid, 0) + n
        return counts

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost in the damaged regions."""
        return sum(d.messages_lost or 0 for d in self.damage)

    @property
    def unknown_losses(self) -> int:
        """Damaged regions whose message count is unknown."""
        return sum(1 for d in self.damage if d.messages_lost is None)

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) log time of the readable messages, ns; None when there are none."""
        if not self.verified and self.statistics is not None:
            if not self.statistics.message_count:
                return None
            return self.statistics.message_start_time, self.statistics.message_end_time
        times = [(s.start, s.end) for s in self.segments if s.message_count != 0]
        if not times:
            return None
        return min(t[0] for t in times), max(t[1] for t in times)


class RawMessage(NamedTuple):
    """One message as stored: channel id, log time (ns), publish time (ns), sequence, bytes."""

    channel_id: int
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


# --------------------------------------------------------------------------- files


class _File:
    """A read-only memory map of a file (an empty file maps to b"")."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._file = path.open("rb")
        except OSError as err:
            raise McapFormatError(f"{path.name}: cannot be read ({err.strerror or err})") from err
        size = path.stat().st_size
        self.size = size
        self.data: Any = (
            mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
        )

    def close(self) -> None:
        if isinstance(self.data, mmap.mmap):
            try:
                self.data.close()
            except BufferError:  # a view is still alive (an error's traceback): let GC do it
                pass
        self._file.close()

    def __enter__(self) -> _File:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_magic(f: _File) -> None:
    if f.size == 0:
        raise McapFormatError(f"{f.path.name} is empty")
    head = bytes(f.data[: len(MAGIC)])
    if f.size < len(MAGIC) and MAGIC.startswith(head):
        raise McapFormatError(f"{f.path.name} is truncated inside its magic ({f.size} bytes)")
    if head != MAGIC:
        raise McapFormatError(f"{f.path.name} is not an MCAP file (bad magic at the start)")


def starts_like_mcap(path: Path) -> bool:
    """True for a file that is empty or begins with (a prefix of) the MCAP magic."""
    with path.open("rb") as stream:
        head = stream.read(len(MAGIC))
    return MAGIC.startswith(head) or head == MAGIC


def _stream(body: Any) -> ReadDataStream:
    return ReadDataStream(BytesIO(bytes(body)))


def _header(f: _File) -> tuple[str, str, int]:
    """(profile, library, offset after the Header) of a file whose magic is checked."""
    pos = len(MAGIC)
    if f.size < pos + 9:
        return "", "", pos
    op, length = _RECORD_HEAD.unpack_from(f.data, pos)
    if op != Opcode.HEADER or pos + 9 + length > f.size:
        return "", "", pos
    try:
        header = Header.read(_stream(f.data[pos + 9 : pos + 9 + length]))
    except Exception:  # noqa: BLE001 - a damaged header: the scan resyncs
        return "", "", pos
    return header.profile, header.library, pos + 9 + length


# --------------------------------------------------------------------------- summary


def read_layout(path: Path) -> Layout | None:
    """The layout from the summary of a complete file; None without a usable summary.

    Raises
    ------
    McapFormatError
        Missing, empty, or not an MCAP file.
    """
    with _File(path) as f:
        _check_magic(f)
        profile, library, _ = _header(f)
        return _summary_layout(f, profile, library)


def summary_problem(path: Path) -> str:
    """Why :func:`read_layout` finds no usable summary: "is truncated ...", "has ..." (or "")."""
    with _File(path) as f:
        _check_magic(f)
        return _summary_problem(f)


def _footer(f: _File) -> Footer | None:
    end = f.size - len(MAGIC)
    if end - _FOOTER_SIZE < len(MAGIC) or f.data[end:] != MAGIC:
        return None
    op, length = _RECORD_HEAD.unpack_from(f.data, end - _FOOTER_SIZE)
    if op != Opcode.FOOTER or length != 20:
        return None
    return Footer.read(_stream(f.data[end - 20 : end]))


def _summary_problem(f: _File) -> str:
    footer = _footer(f)
    if footer is None:
        return f"is truncated or unfinished (no MCAP footer; {f.size} bytes)"
    if footer.summary_start == 0:
        return "has no summary section"
    crc_end = f.size - len(MAGIC) - 4
    if not len(MAGIC) <= footer.summary_start <= crc_end:
        return "has a damaged footer (it points outside the file)"
    if footer.summary_crc:
        actual = zlib.crc32(f.data[footer.summary_start : crc_end])
        if actual != footer.summary_crc:
            return "has a damaged summary (CRC mismatch)"
    return ""


def _summary_layout(f: _File, profile: str, library: str) -> Layout | None:
    if _summary_problem(f):
        return None
    footer = _footer(f)
    assert footer is not None
    end = f.size - len(MAGIC) - _FOOTER_SIZE
    pos = footer.summary_start
    schemas: dict[int, SchemaInfo] = {}
    channels: dict[int, ChannelInfo] = {}
    chunk_indexes: list[ChunkIndex] = []
    metadata_indexes: list[MetadataIndex] = []
    statistics: Statistics | None = None
    try:
        while pos < end:
            op, length = _RECORD_HEAD.unpack_from(f.data, pos)
            body = f.data[pos + 9 : pos + 9 + length]
            pos += 9 + length
            if op == Opcode.SCHEMA:
                s = Schema.read(_stream(body))
                schemas[s.id] = SchemaInfo(s.id, s.name, s.encoding, bytes(s.data))
            elif op == Opcode.CHANNEL:
                c = Channel.read(_stream(body))
                channels[c.id] = ChannelInfo(
                    c.id, c.topic, c.message_encoding, c.schema_id, dict(c.metadata)
                )
            elif op == Opcode.CHUNK_INDEX:
                chunk_indexes.append(ChunkIndex.read(_stream(body)))
            elif op == Opcode.METADATA_INDEX:
                metadata_indexes.append(MetadataIndex.read(_stream(body)))
            elif op == Opcode.STATISTICS:
                statistics = Statistics.read(_stream(body))
    except Exception:  # noqa: BLE001 - a summary that passed its CRC but does not parse
        return None
    if statistics is not None and statistics.message_count and not chunk_indexes:
        return None  # messages outside chunks: only a scan finds them
    segments = tuple(
        _segment_of(ci) for ci in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset)
    )
    metadata = []
    for index in metadata_indexes:
        record = _metadata_at(f, index.offset)
        if record is not None:
            metadata.append(record)
    return Layout(
        f.path,
        f.size,
        profile,
        library,
        schemas,
        channels,
        segments,
        tuple(metadata),
        statistics,
        True,
    )


def _segment_of(index: ChunkIndex) -> Segment:
    """A chunk's segment; message counts from the spacing of its message indexes."""
    offsets = sorted((offset, cid) for cid, offset in index.message_index_offsets.items())
    stop = index.chunk_start_offset + index.chunk_length + index.message_index_length
    counts: dict[int, int] | None = {}
    for (offset, cid), nxt in zip(offsets, [o for o, _ in offsets[1:]] + [stop], strict=True):
        records = nxt - offset - 15  # opcode, length, channel id, records length
        if records < 0 or records % 16:
            counts = None
            break
        assert counts is not None
        counts[cid] = records // 16
    if not offsets and index.message_index_length == 0:
        counts = None  # written without message indexes
    return Segment(
        index.chunk_start_offset,
        index.chunk_length,
        index.message_start_time,
        index.message_end_time,
        counts,
    )


def _metadata_at(f: _File, offset: int) -> tuple[str, dict[str, str]] | None:
    try:
        op, length = _RECORD_HEAD.unpack_from(f.data, offset)
        if op != Opcode.METADATA or offset + 9 + length > f.size:
            return None
        record = Metadata.read(_stream(f.data[offset + 9 : offset + 9 + length]))
    except Exception:  # noqa: BLE001
        return None
    return record.name, dict(record.metadata)


# --------------------------------------------------------------------------- chunks


def _decompress(compression: str, data: Any, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(bytes(data)))
    raise ChunkError(f"unknown chunk compression {compression!r}")


def _chunk_records(body: Any) -> tuple[int, int, bytes]:
    """(start, end, uncompressed records) of a Chunk record body, checked.

    Raises
    ------
    ChunkError
        Sizes that do not add up, unknown compression, a failed decompression, a CRC
        mismatch.
    """
    if len(body) < _CHUNK_HEAD.size + 4:
        raise ChunkError("chunk record too short")
    start, end, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size
    (clen,) = struct.unpack_from("<I", body, pos)
    pos += 4
    if clen > 16 or pos + clen + 8 > len(body):
        raise ChunkError("chunk header damaged (compression name)")
    compression = bytes(body[pos : pos + clen]).decode("utf-8", "replace")
    pos += clen
    (csize,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + csize != len(body):
        raise ChunkError("chunk header damaged (sizes do not add up)")
    if compression not in _COMPRESSIONS:
        raise ChunkError(f"unknown chunk compression {compression!r}")
    if usize > _MAX_UNCOMPRESSED:
        raise ChunkError(f"chunk header damaged (uncompressed size {usize})")
    try:
        raw = _decompress(compression, body[pos:], usize)
    except ChunkError:
        raise
    except Exception as err:  # noqa: BLE001 - zstd/lz4 errors on damaged data
        raise ChunkError(f"{compression} data damaged ({err})") from err
    if len(raw) != usize:
        raise ChunkError(f"chunk decompresses to {len(raw)} bytes, expected {usize}")
    if crc and zlib.crc32(raw) != crc:
        raise ChunkError("chunk CRC mismatch")
    return start, end, raw


def _parse_records(
    raw: Any, base: int, messages: list[RawMessage] | None, found: Callable[[int, Any], None]
) -> dict[int, int]:
    """Walk the records of ``raw``; collect messages, report schemas/channels to ``found``.

    Returns the message count per channel id. Raises ChunkError on a record that does not
    fit (``base`` is the file offset, for the message).
    """
    counts: dict[int, int] = {}
    pos, size = 0, len(raw)
    while pos < size:
        if size - pos < 9:
            raise ChunkError(f"record at offset {base + pos} cut short")
        op, length = _RECORD_HEAD.unpack_from(raw, pos)
        body_start, body_end = pos + 9, pos + 9 + length
        if body_end > size:
            raise ChunkError(f"record at offset {base + pos} runs past its chunk")
        if op == Opcode.MESSAGE:
            if length < _MESSAGE.size:
                raise ChunkError(f"message record at offset {base + pos} too short")
            cid, seq, log_time, pub_time = _MESSAGE.unpack_from(raw, body_start)
            counts[cid] = counts.get(cid, 0) + 1
            if messages is not None:
                messages.append(
                    RawMessage(
                        cid,
                        log_time,
                        pub_time,
                        seq,
                        bytes(raw[body_start + _MESSAGE.size : body_end]),
                    )
                )
        elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
            found(op, raw[body_start:body_end])
        pos = body_end
    return counts


def read_segment(
    path_or_file: Any, segment: Segment, wanted: Iterable[int] | None = None
) -> list[RawMessage]:
    """The messages of a segment (of the wanted channel ids), sorted by log time.

    Raises
    ------
    ChunkError
        The segment is damaged.
    """
    f = path_or_file
    own = not isinstance(f, _File)
    if own:
        f = _File(Path(path_or_file))
    try:
        messages: list[RawMessage] = []
        data = f.data
        if segment.offset + segment.length > f.size:
            raise ChunkError("the file ends inside it")
        if segment.loose:
            _parse_records(
                data[segment.offset : segment.offset + segment.length],
                segment.offset,
                messages,
                lambda op, body: None,
            )
        else:
            op, length = _RECORD_HEAD.unpack_from(data, segment.offset)
            if op != Opcode.CHUNK or 9 + length != segment.length:
                raise ChunkError("no chunk record where the index says")
            body = data[segment.offset + 9 : segment.offset + 9 + length]
            _, _, raw = _chunk_records(body)
            _parse_records(raw, segment.offset, messages, lambda op, b: None)
    finally:
        if own:
            f.close()
    if wanted is not None:
        keep = set(wanted)
        messages = [m for m in messages if m.channel_id in keep]
    messages.sort(key=lambda m: m.log_time)
    return messages


def verify_layout(layout: Layout) -> Layout:
    """Read and check every chunk of ``layout``: a layout without the damaged ones.

    Each damaged chunk becomes a :class:`DamagedRegion` whose ``messages_lost`` comes
    from the summary's message index offsets (None when unknown).
    """
    if layout.verified:
        return layout
    good: list[Segment] = []
    damage = list(layout.damage)
    with _File(layout.path) as f:
        for seg in layout.segments:
            try:
                messages = read_segment(f, seg)
            except ChunkError as err:
                damage.append(DamagedRegion(seg.offset, seg.length, str(err), seg.message_count))
                continue
            counts: dict[int, int] = {}
            for m in messages:
                counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
            good.append(replace(seg, counts=counts))
    return replace(layout, segments=tuple(good), damage=tuple(damage), verified=True)


# --------------------------------------------------------------------------- scanning


def scan_layout(path: Path, *, reason: str = "") -> Layout:
    """The layout of a file read from its start (see the module docstring).

    Parameters
    ----------
    reason : str
        Why the summary is not used (kept in :attr:`Layout.reason`).

    Raises
    ------
    McapFormatError
        Missing, empty, or not an MCAP file.
    """
    with _File(path) as f:
        _check_magic(f)
        return _Scanner(f).run(reason)


class _Scanner:
    def __init__(self, f: _File) -> None:
        self.f = f
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self.segments: list[Segment] = []
        self.metadata: list[tuple[str, Mapping[str, str]]] = []
        self.damage: list[DamagedRegion] = []
        self.loose: list[tuple[int, int, int, int, int]] = []  # offset, end, cid, log, -
        self.last_damaged: int | None = None  # index into damage of the chunk before

    def found(self, op: int, body: Any) -> None:
        if op == Opcode.SCHEMA:
            s = Schema.read(_stream(body))
            self.schemas[s.id] = SchemaInfo(s.id, s.name, s.encoding, bytes(s.data))
        elif op == Opcode.CHANNEL:
            c = Channel.read(_stream(body))
            self.channels[c.id] = ChannelInfo(
                c.id, c.topic, c.message_encoding, c.schema_id, dict(c.metadata)
            )

    def run(self, reason: str) -> Layout:
        f = self.f
        data, size = f.data, f.size
        profile, library, pos = _header(f)
        if pos == len(MAGIC) and size > pos:
            # the Header itself is damaged: find the first record after it
            nxt = self.resync(pos + 1)
            self.damage.append(DamagedRegion(pos, nxt - pos, "header record damaged", 0))
            pos = nxt
        while pos < size:
            if size - pos < 9:
                self.damage.append(
                    DamagedRegion(pos, size - pos, "the file ends inside a record header")
                )
                break
            op, length = _RECORD_HEAD.unpack_from(data, pos)
            end = pos + 9 + length
            if op not in _KNOWN or end > size or op in (Opcode.HEADER,):
                if op in _KNOWN and end > size and self.resync(pos + 1) >= size:
                    self.damage.append(
                        DamagedRegion(
                            pos,
                            size - pos,
                            f"the file ends inside a {Opcode(op).name.lower()} record "
                            f"({end - size} bytes missing)",
                        )
                    )
                    self.flush_loose()
                    break
                nxt = self.resync(pos + 1)
                self.damage.append(
                    DamagedRegion(pos, nxt - pos, f"damaged record header at offset {pos}")
                )
                self.flush_loose()
                self.last_damaged = len(self.damage) - 1
                pos = nxt
                continue
            if op == Opcode.DATA_END or op == Opcode.FOOTER:
                break
            body = data[pos + 9 : end]
            if op == Opcode.MESSAGE_INDEX:
                self.count_lost(body)
                pos = end
                continue
            self.last_damaged = None
            if op == Opcode.MESSAGE:
                self.add_loose(pos, end, body)
            else:
                self.flush_loose()
                if op == Opcode.CHUNK:
                    self.chunk(pos, end, body)
                elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
                    try:
                        self.found(op, body)
                    except Exception:  # noqa: BLE001
                        self.damage.append(
                            DamagedRegion(
                                pos, end - pos, f"{Opcode(op).name.lower()} record damaged", 0
                            )
                        )
                elif op == Opcode.METADATA:
                    record = _metadata_at(f, pos)
                    if record is None:
                        self.damage.append(
                            DamagedRegion(pos, end - pos, "metadata record damaged", 0)
                        )
                    else:
                        self.metadata.append(record)
            pos = end
        self.flush_loose()
        return Layout(
            f.path,
            size,
            profile,
            library,
            self.schemas,
            self.channels,
            tuple(self.segments),
            tuple(self.metadata),
            None,
            False,
            reason,
            tuple(self.damage),
            True,
        )

    def chunk(self, pos: int, end: int, body: Any) -> None:
        try:
            start, stop, raw = _chunk_records(body)
            counts = _parse_records(raw, pos, None, self.found)
        except Exception as err:  # noqa: BLE001 - ChunkError, or a schema that does not parse
            self.damage.append(DamagedRegion(pos, end - pos, str(err)))
            self.last_damaged = len(self.damage) - 1
            return
        self.segments.append(Segment(pos, end - pos, start, stop, counts))

    def count_lost(self, body: Any) -> None:
        """A MessageIndex after a damaged chunk says how many messages it held."""
        if self.last_damaged is None:
            return
        if len(body) < 6:
            return
        cid, nbytes = struct.unpack_from("<HI", body, 0)
        if nbytes % 16 or 6 + nbytes != len(body):
            return
        region = self.damage[self.last_damaged]
        self.damage[self.last_damaged] = replace(
            region, messages_lost=(region.messages_lost or 0) + nbytes // 16
        )

    def add_loose(self, pos: int, end: int, body: Any) -> None:
        if len(body) < _MESSAGE.size:
            self.damage.append(DamagedRegion(pos, end - pos, "message record too short", 1))
            return
        cid, _, log_time, _ = _MESSAGE.unpack_from(body, 0)
        self.loose.append((pos, end, cid, log_time, 0))

    def flush_loose(self) -> None:
        if not self.loose:
            return
        counts: dict[int, int] = {}
        for _, _, cid, _, _ in self.loose:
            counts[cid] = counts.get(cid, 0) + 1
        times = [m[3] for m in self.loose]
        first, last = self.loose[0][0], self.loose[-1][1]
        self.segments.append(Segment(first, last - first, min(times), max(times), counts, True))
        self.loose = []

    def resync(self, pos: int) -> int:
        """Offset of the next plausible record at or after ``pos`` (the file size if none)."""
        data, size = self.f.data, self.f.size
        candidates = {
            op: data.find(bytes([op]), pos)
            for op in (Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.DATA_END)
        }
        while True:
            live = {op: at for op, at in candidates.items() if at >= 0}
            if not live:
                return size
            op, at = min(live.items(), key=lambda item: item[1])
            if self.plausible(op, at):
                return at
            candidates[op] = data.find(bytes([op]), at + 1)

    def plausible(self, op: int, at: int) -> bool:
        data, size = self.f.data, self.f.size
        if size - at < 9:
            return False
        _, length = _RECORD_HEAD.unpack_from(data, at)
        end = at + 9 + length
        if end > size:
            return False
        body = data[at + 9 : end]
        if op == Opcode.DATA_END:
            return length == 4
        if op == Opcode.MESSAGE_INDEX:
            if length < 6:
                return False
            _, nbytes = struct.unpack_from("<HI", body, 0)
            return nbytes % 16 == 0 and 6 + nbytes == length
        try:
            _chunk_records(body)
        except ChunkError:
            return False
        return True


# --------------------------------------------------------------------------- iterating


def iter_messages(
    layout: Layout,
    wanted: Iterable[int] | None = None,
    *,
    on_damage: Callable[[Segment, ChunkError], None] | None = None,
) -> Iterator[RawMessage]:
    """Messages of the layout's segments in log-time order (ties: file order).

    Parameters
    ----------
    wanted : iterable of int, optional
        Channel ids; default all.
    on_damage : callable, optional
        Called with the segment and the error when a segment turns out damaged while it
        is read (the segment is then skipped); without it the ChunkError propagates.
    """
    keep = None if wanted is None else set(wanted)
    segments = [
        s
        for s in layout.segments
        if keep is None or s.counts is None or any(s.counts.get(c, 0) for c in keep)
    ]
    with _File(layout.path) as f:

        def source(order: int, seg: Segment) -> Iterator[tuple[int, int, int, RawMessage | None]]:
            yield (seg.start, order, -1, None)  # read the segment only when it is due
            try:
                messages = read_segment(f, seg, keep)
            except ChunkError as err:
                if on_damage is None:
                    raise
                on_damage(seg, err)
                return
            for k, m in enumerate(messages):
                yield (m.log_time, order, k, m)

        for _, _, _, message in heapq.merge(*(source(i, s) for i, s in enumerate(segments))):
            if message is not None:
                yield message
