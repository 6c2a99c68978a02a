"""Read rosbag2 bags (a folder with ``metadata.yaml``, or a bare ``.mcap`` file) without ROS.

:func:`open_bag` returns a :class:`Bag`: its topics with types and message counts, its
time range, and :meth:`Bag.messages` to iterate ``(topic, t_ns, msg)`` in time order,
optionally for some topics only. Messages are deserialized with the definitions embedded
in the bag (so a bag stays readable after our ``.msg`` files change); a bag without
embedded definitions falls back to :func:`amscr_ros.bags.types.get_typestore`.

Reading is done by rosbags' rosbag2 ``Reader``, which needs a complete MCAP file (footer
and summary). A damaged or truncated bag raises :class:`BagReadError` with one line naming
the file and the problem. With ``allow_partial=True`` a file that rosbags cannot open is
scanned from its start with the ``mcap`` package's ``StreamReader`` instead, and every
record up to the first damaged one is used (in practice: the complete chunks of a
recording that was killed before it could write its summary). Such a bag has
``partial=True`` and the reason in ``warning``; its messages come in file order, sorted by
time within each chunk.

A folder without ``metadata.yaml`` (a recording that never finished) is read through its
single ``.mcap`` file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType, TracebackType
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from amscr_ros.bags.errors import BagReadError
from amscr_ros.bags.types import deserialize_cdr

if TYPE_CHECKING:
    from mcap.records import Channel, Message, Schema
    from rosbags.typesys.store import Typestore

MCAP_MAGIC = b"\x89MCAP0\r\n"
_IDL_SEPARATOR = "=" * 80 + "\n"


class BagMessage(NamedTuple):
    """One message of a bag: topic, log time in ns, and the message object (or CDR bytes)."""

    topic: str
    t_ns: int
    msg: Any


@dataclass(frozen=True)
class BagTopic:
    """A topic of a bag.

    Attributes
    ----------
    name : str
    msgtype : str
        ``pkg/msg/Name``.
    count : int
        Messages on the topic.
    reliability : str
        Offered QoS reliability: ``"reliable"``, ``"best_effort"`` or ``"unknown"``.
    serialization_format : str
        ``"cdr"`` for ROS 2 bags.
    """

    name: str
    msgtype: str
    count: int
    reliability: str = "unknown"
    serialization_format: str = "cdr"


@dataclass(frozen=True)
class _Schema:
    msgtype: str
    encoding: str  # "ros2msg", "ros2idl" or "" (no definition)
    text: str


@dataclass(frozen=True, eq=False)
class Bag:
    """An opened bag (see :func:`open_bag`). Holds no open file; iterate with :meth:`messages`.

    Attributes
    ----------
    path : Path
        What was opened (folder or file).
    storage_path : Path
        The MCAP (or sqlite3) file holding the messages.
    topics : Mapping[str, BagTopic]
        Topics by name, sorted by name.
    message_count : int
    start_ns, end_ns : int or None
        Log times of the first and the last message in ns (None when empty).
    partial : bool
        True when only the readable beginning of a damaged file is used.
    warning : str
        Why the bag is partial (or was read without its metadata.yaml); empty otherwise.
    custom_data : Mapping[str, str]
        ``custom_data`` of the rosbag2 metadata (empty when unknown).
    """

    path: Path
    storage_path: Path
    topics: Mapping[str, BagTopic]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    partial: bool = False
    warning: str = ""
    custom_data: Mapping[str, str] = field(default_factory=dict)
    _typestore: Any = field(default=None, repr=False)
    _source: Any = field(default=None, repr=False)

    @property
    def duration_ns(self) -> int:
        """``end_ns - start_ns`` (0 for an empty bag)."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    def count(self, topic: str) -> int:
        """Messages on ``topic`` (0 when the bag does not have it)."""
        info = self.topics.get(topic)
        return info.count if info else 0

    def messages(
        self, topics: Iterable[str] | str | None = None, *, raw: bool = False
    ) -> Iterator[BagMessage]:
        """Iterate the messages as ``(topic, t_ns, msg)``.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Only these topics (names the bag does not have are ignored: check
            :attr:`topics`). Default all.
        raw : bool
            Yield the CDR bytes instead of message objects.

        Raises
        ------
        BagReadError
            The file became unreadable, or a message cannot be deserialized (the error
            names the topic and the time).
        """
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(self.topics) if topics is None else set(topics) & set(self.topics)
        if not wanted:
            return
        for topic, t_ns, msgtype, data in self._source(wanted):
            if raw:
                yield BagMessage(topic, t_ns, data)
                continue
            try:
                msg = deserialize_cdr(self._typestore, data, msgtype)
            except Exception as err:  # SerdeError, struct.error, ValueError, ...
                raise BagReadError(
                    f"bag {self.path}: cannot deserialize {msgtype} on {topic} "
                    f"at t={t_ns} ns: {err}"
                ) from err
            yield BagMessage(topic, t_ns, msg)

    def __iter__(self) -> Iterator[BagMessage]:
        return self.messages()

    def summary(self) -> str:
        """A short human-readable description (like ``ros2 bag info``)."""
        lines = [
            f"bag:      {self.path}",
            f"storage:  {self.storage_path.name}",
            f"messages: {self.message_count}",
            f"duration: {self.duration_ns / 1e9:.3f} s",
        ]
        if self.partial or self.warning:
            lines.append(f"warning:  {self.warning}")
        width = max((len(name) for name in self.topics), default=0)
        for info in self.topics.values():
            lines.append(
                f"  {info.name:<{width}}  {info.count:>7}  {info.msgtype} ({info.reliability})"
            )
        return "\n".join(lines)

    def close(self) -> None:
        """Nothing to release (files are opened per iteration); for symmetry."""

    def __enter__(self) -> Bag:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        return False


# --------------------------------------------------------------------------- opening


def open_bag(path: Path | str, *, allow_partial: bool = False) -> Bag:
    """Open a rosbag2 bag folder or a bare ``.mcap`` file.

    Parameters
    ----------
    path : path
        Bag folder (with ``metadata.yaml``, or an unfinished one with a single ``.mcap``)
        or an ``.mcap`` / ``.db3`` file.
    allow_partial : bool
        If the file is damaged or truncated, use its readable beginning instead of raising
        (the result has ``partial=True`` and a ``warning``).

    Raises
    ------
    BagReadError
        Missing path, not a bag, damaged or truncated file (without ``allow_partial``, or
        with it when not even the beginning is readable). One line naming file and problem.
    """
    bag_path = Path(path)
    target, storage_path, note = _resolve(bag_path)
    try:
        return _open_complete(bag_path, target, storage_path, note)
    except BagReadError:
        raise
    except Exception as err:  # rosbags ReaderError, struct.error, OSError, YAML errors ...
        reason = _describe_failure(storage_path, err)
        if allow_partial and storage_path.suffix == ".mcap":
            bag = _open_partial(bag_path, storage_path, reason)
            if bag is not None:
                return bag
        hint = ""
        if not allow_partial and _looks_truncated(storage_path):
            hint = "; open_bag(..., allow_partial=True) reads the complete chunks before it"
        raise BagReadError(f"cannot read bag {bag_path}: {reason}{hint}") from err


def _resolve(path: Path) -> tuple[Path, Path, str]:
    """(what rosbags opens, the storage file, a note) for a bag path."""
    if not path.exists():
        raise BagReadError(f"cannot read bag {path}: no such file or folder")
    if path.is_dir():
        metadata = path / "metadata.yaml"
        if metadata.is_file():
            storage = _storage_from_metadata(path)
            return path, storage, ""
        mcaps = sorted(path.glob("*.mcap"))
        if len(mcaps) == 1:
            return (
                mcaps[0],
                mcaps[0],
                (
                    f"{path} has no metadata.yaml (recording not "
                    f"finished?); read {mcaps[0].name} directly"
                ),
            )
        what = "no .mcap file" if not mcaps else f"{len(mcaps)} .mcap files"
        raise BagReadError(f"cannot read bag {path}: not a bag folder (no metadata.yaml, {what})")
    return path, path, ""


def _storage_from_metadata(folder: Path) -> Path:
    """The first storage file named in metadata.yaml (for diagnostics), best effort."""
    try:
        import yaml

        info = yaml.safe_load((folder / "metadata.yaml").read_text(encoding="utf-8"))
        name = info["rosbag2_bagfile_information"]["relative_file_paths"][0]
        return folder / Path(name).name
    except Exception:  # the reader reports a bad metadata.yaml itself
        mcaps = sorted(folder.glob("*.mcap"))
        return mcaps[0] if mcaps else folder / f"{folder.name}.mcap"


def _open_complete(bag_path: Path, target: Path, storage_path: Path, note: str) -> Bag:
    from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinitionFormat, QosReliability
    from rosbags.rosbag2 import Reader

    with Reader(target) as reader:
        connections = list(reader.connections)
        count = reader.message_count
        start = reader.start_time if count else None
        end = reader.end_time - 1 if count else None  # rosbags' end_time is exclusive
        custom = dict(getattr(reader.storage.metadata, "custom", None) or {})
    formats = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
    schemas = {
        c.msgtype: _Schema(c.msgtype, formats.get(c.msgdef.format, ""), c.msgdef.data)
        for c in connections
    }
    typestore = _typestore_for(bag_path, schemas.values())
    topics: dict[str, BagTopic] = {}
    for conn in connections:
        qos = conn.ext.offered_qos_profiles if isinstance(conn.ext, ConnectionExtRosbag2) else []
        reliability = "unknown"
        if qos and qos[0].reliability in (QosReliability.RELIABLE, QosReliability.BEST_EFFORT):
            reliability = qos[0].reliability.name.lower()
        previous = topics.get(conn.topic)
        topics[conn.topic] = BagTopic(
            conn.topic,
            conn.msgtype,
            conn.msgcount + (previous.count if previous else 0),
            reliability,
            getattr(conn.ext, "serialization_format", "cdr"),
        )
    source = _complete_source(bag_path, target)
    return Bag(
        bag_path,
        storage_path,
        MappingProxyType(dict(sorted(topics.items()))),
        count,
        start,
        end,
        False,
        note,
        MappingProxyType(custom),
        typestore,
        source,
    )


_Raw = tuple[str, int, str, bytes]  # topic, log time (ns), message type, CDR bytes
_Source = Callable[[set[str]], Iterator[_Raw]]


def _complete_source(bag_path: Path, target: Path) -> _Source:
    """Raw messages of a complete bag, in time order, through rosbags' reader."""

    def source(wanted: set[str]) -> Iterator[_Raw]:
        from rosbags.rosbag2 import Reader

        try:
            with Reader(target) as reader:
                conns = [c for c in reader.connections if c.topic in wanted]
                for conn, t_ns, data in reader.messages(connections=conns):
                    yield conn.topic, t_ns, conn.msgtype, data
        except BagReadError:
            raise
        except Exception as err:
            raise BagReadError(f"cannot read bag {bag_path}: {err}") from err

    return source


def _typestore_for(bag_path: Path, schemas: Iterable[_Schema]) -> Typestore:
    """Typestore with the bag's embedded definitions; ours for types the bag does not define."""
    from rosbags.typesys import (
        Stores,
        TypesysError,
        get_types_from_idl,
        get_types_from_msg,
    )
    from rosbags.typesys import get_typestore as rosbags_typestore

    from amscr_ros.bags.types import get_typestore

    typs: dict[str, Any] = {}
    missing = []
    try:
        for schema in schemas:
            if schema.encoding == "ros2msg" and schema.text:
                typs.update(get_types_from_msg(schema.text, schema.msgtype))
            elif schema.encoding == "ros2idl" and schema.text:
                parts = (
                    schema.text.split(_IDL_SEPARATOR)[1:]
                    if schema.text.startswith(_IDL_SEPARATOR)
                    else ["IDL: \n" + schema.text]
                )
                for part in parts:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1]))
            else:
                missing.append(schema.msgtype)
        store = rosbags_typestore(Stores.EMPTY)
        store.register(typs)
        if missing:
            fallback = get_typestore().fielddefs
            store.register({k: v for k, v in fallback.items() if k not in store.fielddefs})
    except TypesysError as err:
        raise BagReadError(f"bag {bag_path}: cannot parse its message definitions: {err}") from err
    unknown = sorted(t for t in missing if t not in store.fielddefs)
    if unknown:
        raise BagReadError(
            f"bag {bag_path}: no definition for message type(s) {unknown} "
            "(not embedded, not known to amscr_ros)"
        )
    return store


# --------------------------------------------------------------------------- damage


def _file_ends(path: Path) -> tuple[int, bytes, bytes]:
    try:
        size = path.stat().st_size
        with path.open("rb") as stream:
            head = stream.read(8)
            stream.seek(max(0, size - 8))
            tail = stream.read(8)
        return size, head, tail
    except OSError:
        return -1, b"", b""


def _looks_truncated(path: Path) -> bool:
    size, head, tail = _file_ends(path)
    return size > 8 and head == MCAP_MAGIC and tail != MCAP_MAGIC


def _describe_failure(path: Path, err: BaseException) -> str:
    """One line saying what is wrong with a storage file that could not be opened."""
    size, head, tail = _file_ends(path)
    if size < 0:
        return f"{path.name}: cannot be read ({err})"
    if size == 0:
        return f"{path.name} is empty"
    if path.suffix == ".mcap" or head == MCAP_MAGIC:
        if head != MCAP_MAGIC:
            return f"{path.name} is not an MCAP file (bad magic at the start)"
        if tail != MCAP_MAGIC:
            return f"{path.name} is truncated or unfinished (no MCAP footer; {size} bytes)"
    text = str(err).strip() or type(err).__name__
    return f"{path.name}: {text}"


def _reliability(channel_metadata: Mapping[str, str]) -> str:
    """Reliability of the first offered QoS profile in MCAP channel metadata (YAML text)."""
    try:
        import yaml

        profiles = yaml.safe_load(channel_metadata.get("offered_qos_profiles", "")) or []
        value = profiles[0]["reliability"]
    except Exception:
        return "unknown"
    names = {1: "reliable", 2: "best_effort", "reliable": "reliable", "best_effort": "best_effort"}
    return names.get(value.lower() if isinstance(value, str) else value, "unknown")


class _Scan:
    """State of a sequential scan of an MCAP file (filled while :meth:`batches` runs)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, tuple[str, int, str]] = {}  # id -> (topic, schema, QoS)
        self.counts: dict[int, int] = {}
        self.start: int | None = None
        self.end: int | None = None
        self.error = ""
        self.chunks = 0

    def batches(self) -> Iterator[list[Any]]:
        """Yield the messages from the start of the file up to the first damaged record.

        Each complete chunk's messages come sorted by log time, then each top-level message;
        at a damaged record the generator stops and keeps the reason in :attr:`error`.
        """
        from mcap.records import Channel, Chunk, Footer, Message, Schema
        from mcap.stream_reader import StreamReader, breakup_chunk

        try:
            with self.path.open("rb") as stream:
                reader = StreamReader(stream, emit_chunks=True, validate_crcs=True)
                for record in reader.records:
                    if isinstance(record, Footer):
                        return
                    if isinstance(record, Chunk):
                        records = breakup_chunk(record, validate_crc=True)
                        self.chunks += 1
                    elif isinstance(record, (Schema, Channel, Message)):
                        records = [record]
                    else:
                        continue
                    messages = self._take(records, Schema, Channel, Message)
                    if messages:
                        yield messages
        except Exception as err:  # EndOfFile, struct.error, CRC, zstd errors, ...
            self.error = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__

    def _take(
        self,
        records: list[Any],
        schema_cls: type[Schema],
        channel_cls: type[Channel],
        message_cls: type[Message],
    ) -> list[Message]:
        messages: list[Message] = []
        for record in records:
            if isinstance(record, schema_cls):
                self.schemas[record.id] = _Schema(
                    record.name, record.encoding, record.data.decode("utf-8", "replace")
                )
            elif isinstance(record, channel_cls):
                self.channels[record.id] = (
                    record.topic,
                    record.schema_id,
                    _reliability(record.metadata),
                )
            elif isinstance(record, message_cls):
                messages.append(record)
        messages.sort(key=lambda m: m.log_time)
        for message in messages:
            self.counts[message.channel_id] = self.counts.get(message.channel_id, 0) + 1
            t = message.log_time
            self.start = t if self.start is None else min(self.start, t)
            self.end = t if self.end is None else max(self.end, t)
        return messages


def _empty_partial(bag_path: Path, storage_path: Path, warning: str) -> Bag:
    """An empty partial Bag: a recording that has written nothing but its header yet."""

    def source(wanted: set[str]) -> Iterator[_Raw]:
        return iter(())

    return Bag(
        bag_path,
        storage_path,
        MappingProxyType({}),
        0,
        None,
        None,
        True,
        f"partial read: {warning}",
        MappingProxyType({}),
        None,
        source,
    )


def _open_partial(bag_path: Path, storage_path: Path, reason: str) -> Bag | None:
    """A partial Bag from the readable beginning of an MCAP file, or None if nothing is."""
    size, head, _ = _file_ends(storage_path)
    if size == 0:
        return _empty_partial(bag_path, storage_path, f"{storage_path.name} is empty (0 bytes)")
    if head != MCAP_MAGIC:
        return None
    scan = _Scan(storage_path)
    for _ in scan.batches():
        pass
    if not scan.channels:
        if scan.chunks == 0 and not scan.schemas:
            # a writer that has just started: rosbags keeps Schema and Channel records in
            # the pending chunk, so until the first flush the file is its header only
            return _empty_partial(
                bag_path, storage_path, f"{storage_path.name} holds no data yet ({size} bytes)"
            )
        return None
    topics: dict[str, BagTopic] = {}
    for cid, (topic, sid, reliability) in scan.channels.items():
        previous = topics.get(topic)
        total = scan.counts.get(cid, 0) + (previous.count if previous else 0)
        msgtype = scan.schemas[sid].msgtype if sid in scan.schemas else ""
        topics[topic] = BagTopic(topic, msgtype, total, reliability)
    typestore = _typestore_for(bag_path, list(scan.schemas.values()))
    total = sum(scan.counts.values())
    stop = f" (stopped at: {scan.error})" if scan.error else ""
    warning = (
        f"partial read of {storage_path.name}: {reason}; using {total} messages from "
        f"{scan.chunks} complete chunks{stop}"
    )

    def source(wanted: set[str]) -> Iterator[_Raw]:
        rescan = _Scan(storage_path)
        for messages in rescan.batches():
            for m in messages:
                topic, sid, _ = rescan.channels.get(m.channel_id, ("", 0, ""))
                if topic in wanted and sid in rescan.schemas:
                    yield topic, m.log_time, rescan.schemas[sid].msgtype, m.data

    return Bag(
        bag_path,
        storage_path,
        MappingProxyType(dict(sorted(topics.items()))),
        total,
        scan.start,
        scan.end,
        True,
        warning,
        MappingProxyType({}),
        typestore,
        source,
    )
