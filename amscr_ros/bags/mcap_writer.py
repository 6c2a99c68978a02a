"""A chunked MCAP writer that keeps its file readable when writing fails.

The record layer below :class:`amscr_ros.bags.writer.BagWriter`: it knows MCAP (the
`specification <https://mcap.dev/spec>`_) and nothing of ROS. What it writes:

- the magic and a Header record (profile ``ros2``);
- Schema, Channel and Metadata records at the top level of the data section, at once
  (so a file killed a moment after it was opened still names its topics);
- Message records grouped in Chunk records of about :data:`CHUNK_SIZE` bytes
  (uncompressed, or zstd), each chunk with the CRC-32 of its uncompressed records and
  followed by one MessageIndex record per channel;
- on :meth:`McapFileWriter.finish`: a DataEnd record with the CRC-32 of the whole data
  section, the summary (schemas and channels repeated, Statistics, ChunkIndex,
  MetadataIndex and SummaryOffset records) and the Footer with the CRC-32 of the summary.

Every message carries a log time and a publish time (ns) and a sequence number.

What reaches the disk, and when: a chunk is written when it is full and at
:meth:`~McapFileWriter.flush`; :meth:`~McapFileWriter.flush` and
:meth:`~McapFileWriter.finish` also ``fsync`` the file, so what they wrote survives a
crash of the process or of the machine. After each of them the writer notes the file
size ("the last good offset"). When a write fails (a full disk, an I/O error) the writer
stops accepting messages and :meth:`~McapFileWriter.recover` cuts the file back to the
last good offset and writes the summary of what is there, so the file is a valid,
complete MCAP file ending with the last chunk that was written whole. If even that fails
the file is cut back again and left without a summary: a reader scanning it from the
start finds every complete chunk.

The mcap package's ``Writer`` does most of this, but keeps its state private: after a
failed write there is no way to know what reached the file or to write a summary for it.
The records themselves are encoded with the mcap package's record classes
(``mcap.records``), except Message and Chunk records, which are packed here directly
(one ``struct.pack`` per message: the recorder writes thousands a second; a chunk's data
goes to the file without being copied into a record first).
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, BinaryIO, Final

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC: Final = b"\x89MCAP0\r\n"
"""The 8 bytes at the start and the end of every MCAP file."""

CHUNK_SIZE: Final = 1 << 20
"""Uncompressed size (bytes) at which a chunk is closed and written (1 MiB)."""

CHUNK_COMPRESSIONS: Final = ("", "zstd")
"""Chunk compressions written: none (``""``) or zstd."""

ZSTD_LEVEL: Final = 3

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
_MESSAGE_FIXED = 2 + 4 + 8 + 8
# opcode, record length, start and end time, uncompressed size and CRC, compression length
_CHUNK_HEAD = struct.Struct("<BQQQQII")
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8  # the record's fields but the two strings' contents


class McapWriteFailed(OSError):
    """A write to the file failed earlier; the writer accepts nothing more but :meth:`recover`."""


@dataclass
class _Pending:
    """The chunk being filled."""

    records: bytearray = field(default_factory=bytearray)
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    start: int = 0
    end: int = 0
    count: int = 0


@dataclass(frozen=True)
class _Good:
    """The file up to :attr:`offset`: whole records only (a point to cut the file back to)."""

    offset: int = 0
    data_crc: int = 0
    chunks: int = 0  # chunk indexes that describe chunks before offset
    metadata: int = 0  # metadata indexes likewise
    counts: Mapping[int, int] = field(default_factory=dict)  # channel id -> messages
    message_count: int = 0
    start: int = 0
    end: int = 0


class McapFileWriter:
    """Write one MCAP file to an open binary stream (see the module docstring).

    Parameters
    ----------
    stream : binary file
        Open for writing at position 0; a real file (``fileno``) for ``sync``, and
        ``truncate`` for :meth:`recover`. An unbuffered stream (``buffering=0``) makes a
        failed write surface at the call that made it.
    compression : {"", "zstd"}
        Chunk compression.
    chunk_size : int
        A chunk is written once its uncompressed records reach this many bytes (> 0).
    sync : bool
        ``os.fsync`` at every :meth:`flush` and at :meth:`finish`.

    Notes
    -----
    Not thread-safe: the caller serializes the calls (BagWriter holds a lock).
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        compression: str = "",
        chunk_size: int = CHUNK_SIZE,
        sync: bool = True,
    ) -> None:
        if compression not in CHUNK_COMPRESSIONS:
            raise ValueError(
                f"compression must be one of {list(CHUNK_COMPRESSIONS)}, got {compression!r}"
            )
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f"chunk_size must be a number of bytes > 0, got {chunk_size!r}")
        self._stream = stream
        self._compression = compression
        self._compress = _compressor(compression)
        self._chunk_size = chunk_size
        self._sync = sync
        self._offset = 0
        self._data_crc = 0
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._message_count = 0
        self._start = 0
        self._end = 0
        self._pending = _Pending()
        self._good = _Good()
        self._started = False
        self._finished = False
        self._error: OSError | None = None
        self._lost = 0

    # ------------------------------------------------------------------ state
    @property
    def offset(self) -> int:
        """Bytes written to the file so far."""
        return self._offset

    @property
    def good_offset(self) -> int:
        """End of the last record written whole, bytes (where :meth:`recover` cuts)."""
        return self._good.offset

    @property
    def pending_messages(self) -> int:
        """Messages in the chunk not written yet."""
        return self._pending.count

    @property
    def finished(self) -> bool:
        """True once the summary is written (:meth:`finish`, or :meth:`recover` succeeded)."""
        return self._finished

    @property
    def error(self) -> OSError | None:
        """The write error that stopped the writer (None while it works)."""
        return self._error

    @property
    def lost_messages(self) -> int:
        """Messages accepted (their call returned) but not in the file after a failure."""
        return self._lost

    @property
    def message_count(self) -> int:
        """Messages in the file's complete chunks (the pending chunk not counted)."""
        return self._message_count

    @property
    def channel_counts(self) -> dict[int, int]:
        """Messages per channel id, the pending chunk included."""
        counts = dict.fromkeys(self._channels, 0)
        counts.update(self._counts)
        for cid, records in self._pending.index.items():
            counts[cid] = counts.get(cid, 0) + len(records)
        return counts

    @property
    def time_range(self) -> tuple[int, int]:
        """(first, last) log time of the messages, the pending chunk included; ns.

        (0, 0) when there are none.
        """
        spans = [(self._start, self._end)] if self._message_count else []
        if self._pending.count:
            spans.append((self._pending.start, self._pending.end))
        if not spans:
            return 0, 0
        return min(s for s, _ in spans), max(e for _, e in spans)

    @property
    def chunk_count(self) -> int:
        """Chunks in the file."""
        return len(self._chunk_indexes)

    # ------------------------------------------------------------------ writing
    def start(self, *, profile: str = "ros2", library: str = "") -> None:
        """Write the magic and the Header record (once, first)."""
        if self._started:
            raise RuntimeError("start() was called already")
        self._started = True
        builder = RecordBuilder()
        Header(profile=profile, library=library).write(builder)
        self._emit(MAGIC + builder.end())

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a Schema record; return its id (1, 2, ...)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._emit(_encode(schema))
        self._schemas[schema.id] = schema
        return schema.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        """Write a Channel record; return its id (1, 2, ...)."""
        if schema_id not in self._schemas:
            raise ValueError(f"unknown schema id {schema_id}")
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._emit(_encode(channel))
        self._channels[channel.id] = channel
        self._counts.setdefault(channel.id, 0)
        return channel.id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record (indexed in the summary)."""
        offset = self._offset
        record = _encode(Metadata(name=name, metadata=dict(data)))
        self._emit(record, mark=False)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self._mark()

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        publish_time: int,
        data: bytes | bytearray | memoryview,
        sequence: int = 0,
    ) -> None:
        """Add a message to the pending chunk (written when full, or at :meth:`flush`).

        Parameters
        ----------
        channel_id : int
            From :meth:`add_channel`.
        log_time, publish_time : int
            ns, in [0, 2**64).
        data : bytes-like
        sequence : int
            In [0, 2**32).

        Raises
        ------
        OSError
            Writing the full chunk failed; the writer is stopped (see :meth:`recover`).
        """
        self._check_writable()
        if channel_id not in self._channels:
            raise ValueError(f"unknown channel id {channel_id}")
        chunk = self._pending
        if chunk.count == 0:
            chunk.start = chunk.end = log_time
        else:
            chunk.start = min(chunk.start, log_time)
            chunk.end = max(chunk.end, log_time)
        chunk.index.setdefault(channel_id, []).append((log_time, len(chunk.records)))
        chunk.records += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE,
            _MESSAGE_FIXED + len(data),
            channel_id,
            sequence,
            log_time,
            publish_time,
        )
        chunk.records += data
        chunk.count += 1
        if len(chunk.records) >= self._chunk_size:
            try:
                self._write_chunk()
            except OSError:
                self._lost -= 1  # this message was not accepted: the caller gets the error
                raise

    def flush(self) -> None:
        """Write the pending chunk (if it has messages), flush and fsync the file.

        Raises
        ------
        OSError
            The write failed; the writer is stopped (see :meth:`recover`).
        """
        self._check_writable()
        if self._pending.count:
            self._write_chunk()
        self._sync_file()

    def finish(self) -> None:
        """Write the pending chunk, DataEnd, the summary, the Footer and the magic; fsync.

        Safe to call again (does nothing then). After a failure use :meth:`recover`.
        """
        if self._finished:
            return
        self._check_writable()
        if self._pending.count:
            self._write_chunk()
        self._write_summary()
        self._finished = True

    def recover(self) -> bool:
        """After a failed write: cut the file back to the last good offset and finish it.

        Returns
        -------
        bool
            True if the file now ends with a valid summary; False if writing the summary
            failed too (the file is then cut back to the last good offset again: a valid
            data section without summary, which a scanning reader reads whole).
        """
        if self._finished:
            return True
        if self._error is None:
            raise RuntimeError("recover() is for a writer whose write failed")
        self._lost += self._pending.count
        self._pending = _Pending()
        self._restore(self._good)
        try:
            self._truncate(self._good.offset)
            self._error = None
            self._write_summary()
        except OSError:
            try:
                self._truncate(self._good.offset)
            except OSError:
                pass
            return False
        self._finished = True
        return True

    # ------------------------------------------------------------------ internals
    def _check_writable(self) -> None:
        if not self._started:
            raise RuntimeError("start() must be called first")
        if self._finished:
            raise RuntimeError("the MCAP file is finished")
        if self._error is not None:
            raise McapWriteFailed(
                self._error.errno or 0, f"an earlier write failed: {self._error}"
            )

    def _emit(self, data: bytes | bytearray | memoryview, *, mark: bool = True) -> None:
        """Write all of ``data`` (whole records) at the end of the file, or stop the writer.

        ``mark``: the end is then a good point (see :meth:`_mark`).
        """
        if self._error is not None:
            self._check_writable()
        view = memoryview(data)
        try:
            while view:
                written = self._stream.write(view)
                if not written:
                    raise OSError("the file took no more bytes")
                self._offset += written
                self._data_crc = zlib.crc32(view[:written], self._data_crc)
                view = view[written:]
        except OSError as err:
            self._error = err
            raise
        if mark:
            self._mark()

    def _mark(self) -> None:
        """Remember the current end of the file as a good point."""
        self._good = _Good(
            offset=self._offset,
            data_crc=self._data_crc,
            chunks=len(self._chunk_indexes),
            metadata=len(self._metadata_indexes),
            counts=dict(self._counts),
            message_count=self._message_count,
            start=self._start,
            end=self._end,
        )

    def _restore(self, good: _Good) -> None:
        self._data_crc = good.data_crc
        del self._chunk_indexes[good.chunks :]
        del self._metadata_indexes[good.metadata :]
        self._counts = {cid: good.counts.get(cid, 0) for cid in self._channels}
        self._message_count = good.message_count
        self._start, self._end = good.start, good.end

    def _write_chunk(self) -> None:
        chunk = self._pending
        raw = chunk.records  # no copy: the CRC, the compressor and the file read it as it is
        data = self._compress(raw)
        compression = self._compression.encode()
        # the Chunk record: opcode, length, the header fields, then the data itself
        head = _CHUNK_HEAD.pack(
            Opcode.CHUNK,
            _CHUNK_FIXED + len(compression) + len(data),
            chunk.start,
            chunk.end,
            len(raw),
            zlib.crc32(raw),
            len(compression),
        )
        head += compression + struct.pack("<Q", len(data))
        chunk_start = self._offset
        chunk_length = len(head) + len(data)
        index_start = chunk_start + chunk_length
        builder = RecordBuilder()
        offsets: dict[int, int] = {}
        for cid in sorted(chunk.index):
            offsets[cid] = index_start + builder.count
            MessageIndex(channel_id=cid, records=chunk.index[cid]).write(builder)
        indexes = builder.end()
        self._pending = _Pending()
        try:
            # the messages leave the pending chunk now: lost if this write fails
            self._emit(head, mark=False)
            self._emit(data, mark=False)
            self._emit(indexes, mark=False)
        except OSError:
            self._lost += chunk.count
            raise
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.start,
                message_end_time=chunk.end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=len(indexes),
                compression=self._compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            )
        )
        for cid, records in chunk.index.items():
            self._counts[cid] = self._counts.get(cid, 0) + len(records)
        if self._message_count == 0:
            self._start, self._end = chunk.start, chunk.end
        else:
            self._start, self._end = min(self._start, chunk.start), max(self._end, chunk.end)
        self._message_count += chunk.count
        self._mark()

    def _sync_file(self) -> None:
        try:
            self._stream.flush()
            if self._sync:
                os.fsync(self._stream.fileno())
        except OSError as err:
            self._error = err
            raise

    def _truncate(self, offset: int) -> None:
        self._stream.seek(offset)
        self._stream.truncate(offset)
        self._offset = offset

    def _write_summary(self) -> None:
        """DataEnd, summary, Footer and magic for the file as it is; fsync."""
        self._emit(_encode(DataEnd(data_section_crc=self._data_crc)), mark=False)
        summary_start = self._offset
        statistics = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start,
            message_end_time=self._end,
            channel_message_counts={cid: self._counts.get(cid, 0) for cid in self._channels},
        )
        groups: list[tuple[Opcode, list[Any]]] = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, list(self._chunk_indexes)),
            (Opcode.METADATA_INDEX, list(self._metadata_indexes)),
        ]
        builder = RecordBuilder()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=builder.count - start,
                )
            )
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        # the summary CRC covers the summary and the Footer up to its CRC field
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        footer = _encode(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        self._emit(summary + footer + MAGIC, mark=False)
        self._sync_file()


def _encode(record: Any) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())


def _compressor(compression: str) -> Any:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
    return lambda raw: raw
