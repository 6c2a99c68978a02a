"""Read rosbag2 bags (a folder with ``metadata.yaml``, or a bare ``.mcap`` file) without ROS.

:func:`open_bag` returns a :class:`Bag`: its topics with types, QoS and message counts,
its time range, and :meth:`Bag.messages` to iterate ``(topic, t_ns, msg)`` in time order,
optionally for some topics only. Messages are deserialized with the definitions embedded
in the bag (so a bag stays readable after our ``.msg`` files change); a bag without
embedded definitions falls back to :func:`amscr_ros.bags.types.get_typestore`.

MCAP files are read by :mod:`amscr_ros.bags.mcap_reader` (CRCs checked; ``.db3`` files
of the sqlite3 storage by rosbags' ``Reader``).

Damaged bags
------------
By default a bag must be complete: a file without a valid summary (truncated, or never
finished; a damaged summary) raises :class:`BagReadError` with one line naming the file
and the problem, and so does a damaged chunk met while iterating.

With ``allow_partial=True`` everything readable is used: a file without a usable summary
is scanned from its start, every chunk is checked (CRC, compression, records) when the
bag is opened, a damaged chunk is skipped, and the damage is reported: :attr:`Bag.damage`
lists the damaged regions and how many messages they held (when the message indexes
after them say so), :attr:`Bag.partial` is True and :attr:`Bag.warning` says in one line
what was read and what was lost. A file that holds only its header (a recording that has
not flushed yet) is an empty partial bag.

A folder without ``metadata.yaml`` (a recording that never finished) is read through its
single ``.mcap`` file.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType, TracebackType
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from amscr_ros.bags import mcap_reader as MR
from amscr_ros.bags.errors import BagReadError
from amscr_ros.bags.types import deserialize_cdr

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

MCAP_MAGIC = b"\x89MCAP0\r\n"
_IDL_SEPARATOR = "=" * 80 + "\n"
_PARTIAL_HINT = "open_bag(..., allow_partial=True) reads what is intact"


class BagMessage(NamedTuple):
    """One message of a bag: topic, log time in ns, and the message object (or CDR bytes)."""

    topic: str
    t_ns: int
    msg: Any


def resolve_topic(name: str, names: Iterable[str]) -> str | None:
    """The one of ``names`` (a bag's topics) that ``name`` means, or None.

    A name among them is itself. A relative name (``field/request``, as in
    :mod:`amscr_ros.bags.topics`) is ``/field/request`` or, in a bag of a namespaced rig,
    the one name ending in ``/field/request`` (``/rig2/field/request``); None when there
    are several.
    """
    known = names if isinstance(names, (set, frozenset, dict)) else set(names)
    if name in known:
        return name
    if not name or name.startswith("/"):
        return None
    if "/" + name in known:
        return "/" + name
    found = [n for n in known if n.endswith("/" + name)]
    return found[0] if len(found) == 1 else None


class TopicTable(Mapping[str, "BagTopic"]):
    """A bag's topics by their names in the bag; relative names are found as :func:`resolve_topic`.

    Read-only. Iteration, ``len`` and equality use the bag's names (``/field/request``);
    lookups also take the relative names of :mod:`amscr_ros.bags.topics`.
    """

    def __init__(self, data: Mapping[str, BagTopic]) -> None:
        self._data = dict(data)

    def __getitem__(self, name: str) -> BagTopic:
        found = resolve_topic(name, self._data)
        if found is None:
            raise KeyError(name)
        return self._data[found]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"TopicTable({self._data!r})"


class BagRecord(NamedTuple):
    """One message as stored: topic, type, log and publish times (ns), sequence, CDR bytes."""

    topic: str
    msgtype: str
    t_ns: int
    publish_ns: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class BagTopic:
    """A topic of a bag.

    Attributes
    ----------
    name : str
    msgtype : str
        ``pkg/msg/Name``.
    count : int
        Messages on the topic (the readable ones, in a partial bag).
    reliability : str
        Offered QoS reliability: ``"reliable"``, ``"best_effort"`` or ``"unknown"``.
    serialization_format : str
        ``"cdr"`` for ROS 2 bags.
    offered_qos_profiles : tuple of dict
        As rosbag2 writes them (``history``, ``depth``, ``reliability``, ...); empty when
        the bag does not say.
    type_hash : str
        RIHS01 hash of the type description (``topic_type_hash``); empty when unknown.
    """

    name: str
    msgtype: str
    count: int
    reliability: str = "unknown"
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()
    type_hash: str = ""


@dataclass(frozen=True)
class DamageReport:
    """What could not be read from a bag's files.

    Attributes
    ----------
    regions : tuple of (file name, DamagedRegion)
    messages_lost : int
        Messages known to have been in the damaged regions.
    unknown_regions : int
        Damaged regions whose message count is unknown (a record cut off at the end of
        the file, a damaged record header): more may be lost.
    """

    regions: tuple[tuple[str, MR.DamagedRegion], ...] = ()

    @property
    def messages_lost(self) -> int:
        return sum(region.messages_lost or 0 for _, region in self.regions)

    @property
    def unknown_regions(self) -> int:
        return sum(1 for _, region in self.regions if region.messages_lost is None)

    def __bool__(self) -> bool:
        return bool(self.regions)

    def describe(self) -> str:
        """One line: how many regions, how many messages lost (empty when undamaged)."""
        if not self.regions:
            return ""
        n = len(self.regions)
        reasons = "; ".join(f"{name}: {region.reason}" for name, region in self.regions[:2])
        more = f"; {n - 2} more" if n > 2 else ""
        text = (
            f"{n} damaged region{'s' if n > 1 else ''} skipped ({reasons}{more}), "
            f"{self.messages_lost} messages lost"
        )
        if self.unknown_regions:
            text += f" (and an unknown number in {self.unknown_regions} of them)"
        return text


_NO_DAMAGE = DamageReport()


@dataclass(frozen=True, eq=False)
class Bag:
    """An opened bag (see :func:`open_bag`). Holds no open file; iterate with :meth:`messages`.

    Attributes
    ----------
    path : Path
        What was opened (folder or file).
    storage_path : Path
        The (first) MCAP or sqlite3 file holding the messages.
    topics : Mapping[str, BagTopic]
        Topics by name, sorted by name.
    message_count : int
        Messages that can be read.
    start_ns, end_ns : int or None
        Log times of the first and the last message in ns (None when empty).
    partial : bool
        True when the bag is damaged or unfinished and only what is intact is used.
    warning : str
        Why the bag is partial (or was read without its metadata.yaml); empty otherwise.
    custom_data : Mapping[str, str]
        ``custom_data`` of the rosbag2 metadata (empty when unknown).
    damage : DamageReport
        The damaged regions and the messages they held (empty when intact or unchecked).
    ros_distro : str
        As the bag says (``metadata.yaml`` or the MCAP ``rosbag2`` record); may be empty.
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
    damage: DamageReport = _NO_DAMAGE
    ros_distro: str = ""
    _typestore: Any = field(default=None, repr=False)
    _layouts: tuple[MR.Layout, ...] = field(default=(), repr=False)
    _rosbags_target: Path | None = field(default=None, repr=False)

    @property
    def duration_ns(self) -> int:
        """``end_ns - start_ns`` (0 for an empty bag)."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    @property
    def typestore(self) -> Typestore:
        """The typestore of the bag's own message definitions."""
        if self._typestore is None:
            from amscr_ros.bags.types import get_typestore

            return get_typestore()
        return self._typestore

    def resolve(self, topic: str) -> str | None:
        """The bag's name of ``topic``, or None when the bag does not have it.

        A name the bag has is itself. A relative name (``field/request``, as in
        :mod:`amscr_ros.bags.topics`) is the bag's ``/field/request`` or, in a bag of a
        namespaced rig, its one topic ending in ``/field/request`` (``/rig2/field/request``);
        None when there are several.
        """
        return resolve_topic(topic, self.topics)

    def count(self, topic: str) -> int:
        """Messages on ``topic`` (0 when the bag does not have it; names as :meth:`resolve`)."""
        name = self.resolve(topic)
        return self.topics[name].count if name is not None else 0

    def records(self, topics: Iterable[str] | str | None = None) -> Iterator[BagRecord]:
        """Iterate the messages as stored (:class:`BagRecord`), in log-time order.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Only these topics (names the bag does not have are ignored; relative names
            as :meth:`resolve`, and records carry the name asked for). Default all.

        Raises
        ------
        BagReadError
            A damaged chunk in a bag opened without ``allow_partial`` (one line: the
            file, the offset, what is wrong), or the file became unreadable.
        """
        if isinstance(topics, str):
            topics = [topics]
        # the bag's name -> the name asked for (relative names resolved as in resolve())
        asked = {name: name for name in self.topics}
        if topics is not None:
            asked = {}
            for topic in topics:
                name = self.resolve(topic)
                if name is not None:
                    asked[name] = topic
        wanted = set(asked)
        if not wanted:
            return
        if self._rosbags_target is not None:
            found: Iterable[BagRecord] = _rosbags_records(self.path, self._rosbags_target, wanted)
        else:
            sources = [self._layout_records(layout, wanted) for layout in self._layouts]
            found = (
                sources[0] if len(sources) == 1 else heapq.merge(*sources, key=lambda r: r.t_ns)
            )
        for record in found:
            name = asked[record.topic]
            yield record if name == record.topic else record._replace(topic=name)

    def _layout_records(self, layout: MR.Layout, wanted: set[str]) -> Iterator[BagRecord]:
        channels = {
            cid: (ch.topic, layout.schemas[ch.schema_id].name)
            for cid, ch in layout.channels.items()
            if ch.topic in wanted and ch.schema_id in layout.schemas
        }
        if not channels:
            return

        def skip(segment: MR.Segment, err: MR.ChunkError) -> None:
            """A chunk that passed the check at opening fails now: the file changed."""

        try:
            for m in MR.iter_messages(layout, channels, on_damage=skip if self.partial else None):
                topic, msgtype = channels[m.channel_id]
                yield BagRecord(topic, msgtype, m.log_time, m.publish_time, m.sequence, m.data)
        except MR.ChunkError as err:
            raise BagReadError(
                f"cannot read bag {self.path}: {layout.path.name}: {err}; {_PARTIAL_HINT}"
            ) from err
        except (OSError, MR.McapFormatError) as err:
            raise BagReadError(f"cannot read bag {self.path}: {err}") from err

    def messages(
        self, topics: Iterable[str] | str | None = None, *, raw: bool = False
    ) -> Iterator[BagMessage]:
        """Iterate the messages as ``(topic, t_ns, msg)`` in log-time order.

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
            A damaged chunk (without ``allow_partial``), the file became unreadable, or a
            message cannot be deserialized (the error names the topic and the time).
        """
        for record in self.records(topics):
            if raw:
                yield BagMessage(record.topic, record.t_ns, record.data)
                continue
            try:
                msg = deserialize_cdr(self.typestore, record.data, record.msgtype)
            except Exception as err:  # SerdeError, struct.error, ValueError, ...
                raise BagReadError(
                    f"bag {self.path}: cannot deserialize {record.msgtype} on {record.topic} "
                    f"at t={record.t_ns} ns: {err}"
                ) from err
            yield BagMessage(record.topic, record.t_ns, msg)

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
        Use what is intact of a damaged, truncated or unfinished bag instead of raising
        (see the module docstring); the result says what was lost.

    Raises
    ------
    BagReadError
        Missing path, not a bag, damaged or truncated file (without ``allow_partial``, or
        with it when nothing of it is an MCAP file). One line naming file and problem.
    """
    bag_path = Path(path)
    files, metadata, notes = _resolve(bag_path, allow_partial)
    if files[0].suffix == ".db3":
        return _open_rosbags(bag_path, bag_path if bag_path.is_dir() else files[0], notes)
    layouts = [_layout(bag_path, f, allow_partial) for f in files]
    info = metadata.get("rosbag2_bagfile_information", {}) if metadata else {}
    if not info:
        info = _metadata_from_records(layouts)
    return _bag(bag_path, files, layouts, info, notes)


def _resolve(
    path: Path, allow_partial: bool
) -> tuple[list[Path], dict[str, Any] | None, list[str]]:
    """(storage files, parsed metadata.yaml or None, notes) of a bag path."""
    if not path.exists():
        raise BagReadError(f"cannot read bag {path}: no such file or folder")
    if not path.is_dir():
        return [path], None, []
    metadata_file = path / "metadata.yaml"
    if metadata_file.is_file():
        try:
            import yaml

            metadata = yaml.safe_load(metadata_file.read_text(encoding="utf-8"))
            names = metadata["rosbag2_bagfile_information"]["relative_file_paths"]
            files = [path / Path(str(name)).name for name in names]
            if not files:
                raise ValueError("relative_file_paths is empty")
            missing = [f.name for f in files if not f.is_file()]
            if missing:
                raise ValueError(f"its storage file(s) {missing} are missing")
            return files, metadata, []
        except Exception as err:  # YAML errors, missing keys, wrong types
            reason = " ".join(str(err).split()) or type(err).__name__
            if not allow_partial:
                raise BagReadError(
                    f"cannot read bag {path}: metadata.yaml: {reason}; {_PARTIAL_HINT}"
                ) from err
            note = f"metadata.yaml unusable ({reason}); read the storage file itself"
    else:
        note = f"{path} has no metadata.yaml (recording not finished?)"
    mcaps = sorted(path.glob("*.mcap"))
    if len(mcaps) == 1:
        return mcaps, None, [f"{note}; read {mcaps[0].name} directly"]
    what = "no .mcap file" if not mcaps else f"{len(mcaps)} .mcap files"
    raise BagReadError(f"cannot read bag {path}: not a bag folder (no metadata.yaml, {what})")


def _layout(bag_path: Path, file: Path, allow_partial: bool) -> MR.Layout:
    """The checked layout of one MCAP file (see the module docstring)."""
    try:
        size = file.stat().st_size
        if allow_partial and size < len(MCAP_MAGIC) and MR.starts_like_mcap(file):
            # a recording that has just been created: nothing written yet
            return _empty_layout(file, f"holds no data yet ({size} bytes)")
        layout = MR.read_layout(file)
        if layout is not None:
            return MR.verify_layout(layout) if allow_partial else layout
        problem = MR.summary_problem(file)
        if not allow_partial:
            raise BagReadError(
                f"cannot read bag {bag_path}: {file.name} {problem}; {_PARTIAL_HINT}"
            )
        layout = MR.scan_layout(file, reason=problem)
        if not (layout.segments or layout.channels or layout.damage):
            # a recording that has written its header and nothing else yet
            return replace(layout, reason=f"holds no data yet ({size} bytes)")
        return layout
    except MR.McapFormatError as err:
        raise BagReadError(f"cannot read bag {bag_path}: {err}") from err
    except OSError as err:
        raise BagReadError(
            f"cannot read bag {bag_path}: {file.name}: {err.strerror or err}"
        ) from err


def _empty_layout(file: Path, reason: str) -> MR.Layout:
    return MR.Layout(file, 0, "", "", {}, {}, (), (), None, False, reason, (), True)


def _metadata_from_records(layouts: list[MR.Layout]) -> dict[str, Any]:
    """rosbag2_bagfile_information from the last ``rosbag2`` MCAP metadata record, if any."""
    import yaml

    for layout in reversed(layouts):
        for name, data in reversed(layout.metadata):
            if name != "rosbag2":
                continue
            info: dict[str, Any] = {}
            try:
                parsed = yaml.safe_load(data.get("serialized_metadata", "") or "{}")
                if isinstance(parsed, dict):
                    info.update(parsed)
            except yaml.YAMLError:
                pass
            if data.get("ROS_DISTRO"):
                info.setdefault("ros_distro", data["ROS_DISTRO"])
            return info
    return {}


def _qos_profiles(metadata: Mapping[str, str]) -> tuple[Mapping[str, Any], ...]:
    try:
        import yaml

        profiles = yaml.safe_load(metadata.get("offered_qos_profiles", "")) or []
        return tuple(dict(p) for p in profiles if isinstance(p, dict))
    except Exception:  # noqa: BLE001 - the QoS is informational
        return ()


def _reliability(profiles: tuple[Mapping[str, Any], ...]) -> str:
    if not profiles:
        return "unknown"
    value = profiles[0].get("reliability")
    names = {1: "reliable", 2: "best_effort", "reliable": "reliable", "best_effort": "best_effort"}
    return names.get(value.lower() if isinstance(value, str) else value, "unknown")


def _bag(
    bag_path: Path,
    files: list[Path],
    layouts: list[MR.Layout],
    info: Mapping[str, Any],
    notes: list[str],
) -> Bag:
    schemas: list[_Schema] = []
    topics: dict[str, BagTopic] = {}
    regions: list[tuple[str, MR.DamagedRegion]] = []
    starts, ends = [], []
    for layout in layouts:
        counts = layout.counts
        for cid, ch in layout.channels.items():
            schema = layout.schemas.get(ch.schema_id)
            if schema is None:
                notes.append(f"topic {ch.topic} skipped: its schema is missing")
                continue
            schemas.append(
                _Schema(schema.name, schema.encoding, schema.data.decode("utf-8", "replace"))
            )
            profiles = _qos_profiles(ch.metadata)
            previous = topics.get(ch.topic)
            topics[ch.topic] = BagTopic(
                ch.topic,
                schema.name,
                counts.get(cid, 0) + (previous.count if previous else 0),
                _reliability(profiles),
                ch.message_encoding,
                profiles,
                ch.metadata.get("topic_type_hash", ""),
            )
        regions.extend((layout.path.name, region) for region in layout.damage)
        span = layout.time_range()
        if span is not None:
            starts.append(span[0])
            ends.append(span[1])
        if not layout.complete:
            chunks = sum(1 for s in layout.segments if not s.loose)
            total = sum(counts.values())
            notes.append(
                f"partial read: {layout.path.name} {layout.reason}; using {total} messages "
                f"from {chunks} complete chunks"
            )
    damage = DamageReport(tuple(regions))
    if damage:
        notes.append(damage.describe())
    custom = info.get("custom_data") or {}
    return Bag(
        bag_path,
        files[0],
        TopicTable(dict(sorted(topics.items()))),
        sum(t.count for t in topics.values()),
        min(starts) if starts else None,
        max(ends) if ends else None,
        any(not layout.complete for layout in layouts) or bool(damage),
        "; ".join(notes),
        MappingProxyType({str(k): str(v) for k, v in dict(custom).items()}),
        damage,
        str(info.get("ros_distro") or ""),
        _typestore_for(bag_path, schemas),
        tuple(layouts),
    )


@dataclass(frozen=True)
class _Schema:
    msgtype: str
    encoding: str  # "ros2msg", "ros2idl" or "" (no definition)
    text: str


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
        for schema in {s.msgtype: s for s in schemas}.values():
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


# --------------------------------------------------------------------------- sqlite3


def _open_rosbags(bag_path: Path, target: Path, notes: list[str]) -> Bag:
    """A bag of the sqlite3 storage, through rosbags' reader (complete bags only)."""
    from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinitionFormat, QosReliability
    from rosbags.rosbag2 import Reader

    try:
        with Reader(target) as reader:
            connections = list(reader.connections)
            count = reader.message_count
            start = reader.start_time if count else None
            end = reader.end_time - 1 if count else None  # rosbags' end_time is exclusive
            custom = dict(getattr(reader.storage.metadata, "custom", None) or {})
    except Exception as err:  # rosbags ReaderError, sqlite errors, YAML errors ...
        raise BagReadError(f"cannot read bag {bag_path}: {' '.join(str(err).split())}") from err
    formats = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
    schemas = [
        _Schema(c.msgtype, formats.get(c.msgdef.format, ""), c.msgdef.data) for c in connections
    ]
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
            type_hash=conn.digest,
        )
    storage = target if target.is_file() else next(iter(sorted(target.glob("*.db3"))), target)
    return Bag(
        bag_path,
        storage,
        TopicTable(dict(sorted(topics.items()))),
        count,
        start,
        end,
        False,
        "; ".join(notes),
        MappingProxyType(custom),
        _NO_DAMAGE,
        "",
        _typestore_for(bag_path, schemas),
        (),
        target,
    )


def _rosbags_records(bag_path: Path, target: Path, wanted: set[str]) -> Iterator[BagRecord]:
    from rosbags.rosbag2 import Reader

    try:
        with Reader(target) as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, t_ns, data in reader.messages(connections=conns):
                yield BagRecord(conn.topic, conn.msgtype, t_ns, t_ns, 0, bytes(data))
    except BagReadError:
        raise
    except Exception as err:
        raise BagReadError(f"cannot read bag {bag_path}: {err}") from err
