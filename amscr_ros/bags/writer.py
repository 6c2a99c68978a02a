"""Write rosbag2 bags in the MCAP storage format, without ROS.

The layout is what ``ros2 bag record -s mcap`` makes on Jazzy: a folder holding
``metadata.yaml`` (rosbag2 metadata version 9, ``ros_distro: jazzy``) and one
``<folder name>.mcap`` file with

- profile ``ros2``; every schema embedded as ``ros2msg`` text (the definitions of the
  typestore: ours for amscr_msgs, Jazzy's for the standard types);
- per channel the metadata rosbag2 Jazzy writes: ``offered_qos_profiles`` (YAML) and
  ``topic_type_hash`` (the RIHS01 hash of the type description, computed by rosbags'
  ``Typestore.hash_rihs01``; the same value rosidl generates, see
  test/bags/test_bag_ros_compat.py);
- every message with its log time (when it was received) and its publish time (when it
  was sent, if the caller knows it; else the log time, as rosbag2 does);
- chunks of about 1 MiB (zstd-compressed with ``compression="zstd"``), each with the CRC
  of its records and its message indexes; a summary with its CRC, statistics, chunk and
  metadata indexes; a data-section CRC; the ``rosbag2`` metadata record (``ROS_DISTRO``
  and ``serialized_metadata``) at the start and again at the end, as rosbag2 writes it.

The MCAP records are written by :class:`amscr_ros.bags.mcap_writer.McapFileWriter`
(see there why not rosbags' or the mcap package's writer); this module adds the rosbag2
layer: topics with their types and QoS, the typestore, ``metadata.yaml``, a lock for
writing from several threads, per-topic counts and translated errors.

The recorder node uses :meth:`BagWriter.write_serialized` with the CDR bytes an rclpy
subscription delivers with ``raw=True``, so it never deserializes a message.

Durability
----------
:meth:`BagWriter.flush` writes the pending chunk and fsyncs the file, so a crash
(even of the machine) loses at most what came after the last flush. A failed write (a
full disk, an I/O error) raises :class:`~amscr_ros.bags.errors.BagWriteError` and stops
the writer; :meth:`BagWriter.finish` then cuts the file back to its last complete chunk
and writes the summary and ``metadata.yaml`` of what is there (see
:attr:`BagWriter.failure`).
"""

from __future__ import annotations

import errno
import os
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import suppress
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, BinaryIO, Literal

import yaml

from amscr_ros.bags.builders import check_ns as _check_ns
from amscr_ros.bags.errors import BagError, BagInputError, BagWriteError
from amscr_ros.bags.mcap_writer import CHUNK_SIZE, McapFileWriter
from amscr_ros.bags.topics import QOS_KINDS, QOS_RELIABLE, QOS_SENSOR_DATA, TopicSpec
from amscr_ros.bags.types import get_typestore, msgtype_of, serialize

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

METADATA_VERSION: Literal[9] = 9
"""rosbag2 metadata version written (Jazzy's)."""

ROS_DISTRO = "jazzy"
"""``ros_distro`` written: the distribution whose message definitions the bags embed."""

COMPRESSIONS = (None, "zstd")
"""Allowed ``compression``: none, or zstd compression of every MCAP chunk."""

SERIALIZATION_FORMAT = "cdr"

# rmw's RMW_DURATION_INFINITE, as rosbag2 on Jazzy writes it in metadata.yaml
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

QosProfiles = list[dict[str, Any]]
TopicArg = TopicSpec | Sequence[Any]
Opener = Callable[[Path], BinaryIO]


def _library() -> str:
    try:
        return f"amscr_ros-{version('amscr_ros')}"
    except PackageNotFoundError:  # a source tree without an install
        return "amscr_ros"


def qos_profiles(kind: str) -> QosProfiles:
    """The offered QoS profiles of a QoS kind, as rosbag2 (metadata version 9) writes them.

    ``"reliable"``: keep last 10, reliable, volatile; ``"sensor_data"``: keep last 5,
    reliable, volatile (what the graph's sensor streams offer: REP 2003, published reliable
    and subscribed with the sensor-data profile). Deadline, lifespan and liveliness lease
    are infinite, liveliness automatic, as rclpy's defaults.

    Raises
    ------
    BagInputError
        Unknown kind.
    """
    if kind not in QOS_KINDS:
        raise BagInputError(f"qos must be one of {list(QOS_KINDS)}, got {kind!r}")
    depth, reliability = {QOS_RELIABLE: (10, "reliable"), QOS_SENSOR_DATA: (5, "reliable")}[kind]
    return [
        {
            "history": "keep_last",
            "depth": depth,
            "reliability": reliability,
            "durability": "volatile",
            "deadline": dict(_INFINITE),
            "lifespan": dict(_INFINITE),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE),
            "avoid_ros_namespace_conventions": False,
        }
    ]


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


def _open_exclusive(path: Path) -> BinaryIO:
    """A new file, unbuffered (a failed write surfaces at the call that made it)."""
    return open(path, "xb", buffering=0)  # noqa: SIM115 - the writer owns and closes it


def absolute_topic(name: str) -> str:
    """``name`` resolved in the root namespace: ``field/request`` -> ``/field/request``."""
    return name if name.startswith("/") else "/" + name


class BagWriter:
    """Write one rosbag2 MCAP bag; a context manager.

    Parameters
    ----------
    path : path
        Bag folder to create; it must not exist (the writer never overwrites).
    topics : iterable, optional
        Topics to add at once: :class:`~amscr_ros.bags.topics.TopicSpec` objects or
        ``(name, msgtype)`` / ``(name, msgtype, qos)`` tuples. More can be added later with
        :meth:`add_topic`.
    compression : {None, "zstd"}
        ``"zstd"`` compresses every MCAP chunk (rosbag2's storage-level compression, so
        ``metadata.yaml`` says ``compression_mode: ''`` as Jazzy does).
    custom_data : mapping of str to str, optional
        Stored under ``custom_data`` in the metadata (e.g. the experiment name).
    typestore : optional
        Default :func:`amscr_ros.bags.types.get_typestore`.
    chunk_size : int
        Uncompressed bytes at which a chunk is written (default 1 MiB).
    sync : bool
        ``fsync`` at every :meth:`flush` and at :meth:`finish` (default True).
    opener : callable, optional
        ``opener(path) -> binary file`` opens the new ``.mcap`` file (default: exclusive
        creation, unbuffered); for special files and for tests that inject I/O errors.

    Notes
    -----
    The bag is created when the writer is constructed, with its topics written at once:
    a bag that was never finished (no ``metadata.yaml``, no MCAP summary) is read back by
    :func:`amscr_ros.bags.open_bag` with ``allow_partial=True``, up to its last flush.
    :meth:`finish` writes the MCAP summary and ``metadata.yaml``; it is safe to call twice
    and is called by ``__exit__``, also when the ``with`` block raises (the messages
    written so far are kept; the original exception propagates).

    All methods are thread-safe (one lock).

    Examples
    --------
    >>> with BagWriter(tmp / "run1", topics=DEFAULT_TOPICS) as bag:   # doctest: +SKIP
    ...     bag.write("/field/request", t_ns, make_field_request(t_ns, 30e3, 0.0))
    """

    def __init__(
        self,
        path: Path | str,
        *,
        topics: Iterable[TopicArg] = (),
        compression: str | None = None,
        custom_data: Mapping[str, str] | None = None,
        typestore: Typestore | None = None,
        chunk_size: int = CHUNK_SIZE,
        sync: bool = True,
        opener: Opener | None = None,
    ) -> None:
        if compression == "none":
            compression = None
        if compression not in COMPRESSIONS:
            raise BagInputError(
                f"compression must be one of {list(COMPRESSIONS)}, got {compression!r}"
            )
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise BagInputError(f"chunk_size must be a number of bytes > 0, got {chunk_size!r}")
        custom = dict(custom_data or {})
        for key, value in custom.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagInputError(
                    f"custom_data must map strings to strings, got {key!r}: {value!r}"
                )
        self._path = Path(path)
        if self._path.exists() or self._path.is_symlink():
            raise BagWriteError(
                f"bag {self._path} exists already; not overwriting it "
                "(choose a new name or remove it)"
            )
        self._typestore = typestore if typestore is not None else get_typestore()
        self._compression = compression
        self._custom = custom
        self._lock = threading.Lock()
        self._topics: dict[str, tuple[int, str, QosProfiles, str]] = {}  # id, type, qos, hash
        self._schemas: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._finished = False
        self._failure: BagWriteError | None = None
        self._stream: BinaryIO | None = None
        try:
            self._path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagWriteError(
                f"bag {self._path} exists already; not overwriting it "
                "(choose a new name or remove it)"
            ) from None
        except OSError as err:
            raise BagWriteError(f"cannot create bag {self._path}: {err.strerror or err}") from err
        try:
            self._stream = (opener or _open_exclusive)(self.mcap_path)
            self._mcap = McapFileWriter(
                self._stream,
                compression="zstd" if compression == "zstd" else "",
                chunk_size=chunk_size,
                sync=sync,
            )
            self._mcap.start(profile="ros2", library=_library())
            self._mcap.add_metadata("rosbag2", self._rosbag2_record())
        except OSError as err:
            self._close_stream()
            raise BagWriteError(f"cannot create bag {self._path}: {err.strerror or err}") from err
        try:
            for topic in topics:
                if isinstance(topic, TopicSpec):
                    self.add_topic(topic.name, topic.msgtype, qos=topic.qos)
                else:
                    self.add_topic(*topic)
            with self._lock:
                self._flush_locked()  # the topics are on disk before the first message
        except BaseException:
            self._abort()
            raise

    # ------------------------------------------------------------------ properties
    @property
    def path(self) -> Path:
        """The bag folder."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The ``.mcap`` file inside the bag folder."""
        return self._path / f"{self._path.name}.mcap"

    @property
    def finished(self) -> bool:
        """True once :meth:`finish` has run (no more writes)."""
        return self._finished

    @property
    def failure(self) -> BagWriteError | None:
        """The write error that stopped the writer (None while it works)."""
        return self._failure

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of the topics added so far."""
        with self._lock:
            return {name: entry[1] for name, entry in self._topics.items()}

    def stats(self) -> dict[str, int]:
        """Messages written so far per topic (a copy)."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        with self._lock:
            return sum(self._counts.values())

    @property
    def bytes_written(self) -> int:
        """Size of the ``.mcap`` file so far, bytes (the pending chunk not counted)."""
        return self._mcap.offset

    @property
    def lost_messages(self) -> int:
        """Messages accepted but not in the file after a write failure (0 while it works)."""
        return self._mcap.lost_messages

    # ------------------------------------------------------------------ writing
    def add_topic(self, name: str, msgtype: str, qos: str | QosProfiles = QOS_RELIABLE) -> None:
        """Add a topic (an MCAP channel, with its schema the first time a type appears).

        Parameters
        ----------
        name : str
            Topic name: absolute (``/rig2/field/request``) or relative to the root
            namespace, as the names of :mod:`amscr_ros.bags.topics` (``field/request`` is
            written as ``/field/request``).
        msgtype : str
            Message type, ``pkg/msg/Name``; must be known to the typestore (its definition
            is embedded in the bag).
        qos : {"reliable", "sensor_data"} or list of dict
            Offered QoS profiles recorded for the topic (``offered_qos_profiles`` in the
            MCAP channel metadata and in ``metadata.yaml``): a kind, or the profiles in
            rosbag2's form (see :func:`qos_profiles`).

        Raises
        ------
        BagWriteError
            Bag finished or failed, topic added twice, or the type is unknown.
        BagInputError
            Bad topic name or QoS kind.
        """
        if not isinstance(name, str) or name.strip("/") == "" or name.endswith("/"):
            raise BagInputError(
                f"topic name must be a name like '/field/request' or 'field/request', got {name!r}"
            )
        name = absolute_topic(name)
        profiles = qos_profiles(qos) if isinstance(qos, str) else [dict(p) for p in qos]
        with self._lock:
            self._check_open()
            if name in self._topics:
                raise BagWriteError(
                    f"bag {self._path}: topic {name} was added already "
                    f"(as {self._topics[name][1]})"
                )
            if msgtype not in self._typestore.fielddefs:
                raise BagWriteError(
                    f"bag {self._path}: unknown message type {msgtype!r} for topic {name}"
                )
            try:
                type_hash = self._typestore.hash_rihs01(msgtype)
                schema_id = self._schemas.get(msgtype)
                if schema_id is None:
                    text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
                    schema_id = self._mcap.add_schema(msgtype, "ros2msg", text.encode())
                    self._schemas[msgtype] = schema_id
                channel = self._mcap.add_channel(
                    name,
                    SERIALIZATION_FORMAT,
                    schema_id,
                    {
                        "offered_qos_profiles": _dump(profiles).rstrip("\n"),
                        "topic_type_hash": type_hash,
                    },
                )
            except OSError as err:
                raise self._failed(err, f"cannot add topic {name}") from err
            except Exception as err:  # rosbags TypesysError on a broken definition
                raise BagWriteError(
                    f"bag {self._path}: cannot add topic {name} ({msgtype}): {err}"
                ) from err
            self._topics[name] = (channel, msgtype, profiles, type_hash)
            self._counts[name] = 0

    def write(self, topic: str, t_ns: int, msg: object, *, publish_ns: int | None = None) -> None:
        """Serialize a message object and write it.

        Parameters
        ----------
        topic : str
            A topic added before.
        t_ns : int
            Log time of the message in ns (the receive time, as rosbag2 records).
        msg : message object
            Of the topic's type (see :mod:`amscr_ros.bags.types`).
        publish_ns : int, optional
            When it was sent, ns (the MCAP publish time); default ``t_ns``.
        """
        msgtype = msgtype_of(msg)
        expected = self._entry(topic)[1]
        if msgtype != expected:
            raise BagWriteError(
                f"bag {self._path}: topic {topic} is {expected}, got a {msgtype} message"
            )
        try:
            data = serialize(msg, msgtype, typestore=self._typestore)
        except BagError as err:
            raise BagWriteError(f"bag {self._path}: topic {topic}: {err}") from err
        self._write(topic, t_ns, data, publish_ns)

    def write_serialized(
        self,
        topic: str,
        t_ns: int,
        data: bytes | bytearray | memoryview,
        *,
        publish_ns: int | None = None,
    ) -> None:
        """Write a message already serialized as CDR (with its 4-byte encapsulation header).

        This is the recorder's path: the bytes an rclpy subscription created with
        ``raw=True`` hands to its callback, written as they are. Thread-safe.

        Parameters
        ----------
        topic : str
            A topic added before.
        t_ns : int
            Log time in ns.
        data : bytes-like
            CDR bytes of one message of the topic's type.
        publish_ns : int, optional
            Publish time in ns (the source timestamp of the middleware); default ``t_ns``.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagWriteError(
                f"bag {self._path}: topic {topic}: serialized data must be "
                f"bytes, got {type(data).__name__}"
            )
        if len(data) < 4:
            raise BagWriteError(
                f"bag {self._path}: topic {topic}: {len(data)} bytes is not "
                "a CDR message (no encapsulation header)"
            )
        self._write(topic, t_ns, data, publish_ns)

    def _entry(self, topic: str) -> tuple[int, str, QosProfiles, str]:
        try:
            return self._topics[absolute_topic(topic)]
        except KeyError:
            known = ", ".join(self._topics) or "none"
            raise BagWriteError(
                f"bag {self._path}: topic {topic!r} was not added (topics: {known})"
            ) from None

    def _write(
        self, topic: str, t_ns: int, data: bytes | bytearray | memoryview, publish_ns: int | None
    ) -> None:
        stamp = _check_ns(t_ns)
        sent = stamp if publish_ns is None else _check_ns(publish_ns, "publish_ns")
        channel = self._entry(topic)[0]
        with self._lock:
            self._check_open()
            try:
                self._mcap.add_message(channel, stamp, sent, data)
            except OSError as err:
                raise self._failed(err, f"cannot write to {topic}") from err
            self._counts[absolute_topic(topic)] += 1

    def flush(self) -> None:
        """Write the pending chunk and fsync the file (bounds what a crash loses).

        Chunks are written when they reach ``chunk_size``; with low-rate topics that can
        be minutes of data. The recorder calls this periodically; what was flushed is read
        back from an unfinished bag with ``open_bag(path, allow_partial=True)``.

        Raises
        ------
        BagWriteError
            The bag is finished, or the write failed (the writer is then stopped; see
            :attr:`failure`).
        """
        with self._lock:
            self._check_open()
            self._flush_locked()

    def _flush_locked(self) -> None:
        try:
            self._mcap.flush()
        except OSError as err:
            raise self._failed(err, "cannot flush") from err

    def _failed(self, err: OSError, what: str) -> BagWriteError:
        """Stop the writer after a failed write; the error to raise."""
        reason = err.strerror or str(err)
        if err.errno in (errno.ENOSPC, errno.EDQUOT):
            reason = f"{reason} (the disk is full)"
        failure = BagWriteError(
            f"bag {self._path}: {what}: {reason}; recording stopped, the bag keeps what was "
            "written before (finish() closes it)"
        )
        failure.errno = err.errno  # type: ignore[attr-defined]
        if self._failure is None:
            self._failure = failure
        return failure

    def _check_open(self) -> None:
        if self._finished:
            raise BagWriteError(f"bag {self._path} is finished; cannot write to it")
        if self._failure is not None:
            raise BagWriteError(f"{self._failure}") from self._failure

    # ------------------------------------------------------------------ closing
    def finish(self) -> None:
        """Write the MCAP summary and ``metadata.yaml`` and close; safe to call again.

        After a write failure, the file is cut back to its last complete chunk and
        finished with the summary of what it holds.

        Raises
        ------
        BagWriteError
            The summary or ``metadata.yaml`` could not be written (the bag stays readable
            up to its last complete chunk with ``open_bag(path, allow_partial=True)``).
        """
        with self._lock:
            if self._finished:
                return
            self._finished = True
            try:
                if self._failure is None:
                    try:
                        self._mcap.add_metadata("rosbag2", self._rosbag2_record(final=True))
                        self._mcap.finish()
                    except OSError as err:
                        self._failed(err, "cannot finish")
                if self._failure is not None and not self._mcap.recover():
                    raise BagWriteError(
                        f"cannot finish bag {self._path} after: {self._failure}; no summary "
                        "written (open_bag(path, allow_partial=True) reads its complete "
                        "chunks)"
                    )
            finally:
                self._close_stream()
            try:
                self._write_metadata_yaml()
            except OSError as err:
                raise BagWriteError(
                    f"cannot write {self._path / 'metadata.yaml'}: {err.strerror or err} "
                    "(the .mcap file is complete)"
                ) from err

    def _close_stream(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            with suppress(OSError):
                stream.close()

    def _abort(self) -> None:
        """Close the file without summary or metadata (used when construction fails)."""
        with self._lock:
            if not self._finished:
                self._finished = True
                self._close_stream()

    def _metadata(self, *, final: bool) -> dict[str, Any]:
        """rosbag2_bagfile_information of the bag (counts of the file when ``final``)."""
        counts = self._mcap.channel_counts if final else {}
        first, last = self._mcap.time_range if final else (0, 0)
        total = sum(counts.values())
        duration = max(0, last - first) if total else 0
        start = first if total else 0
        name = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": msgtype,
                        "serialization_format": SERIALIZATION_FORMAT,
                        "offered_qos_profiles": profiles,
                        "type_description_hash": type_hash,
                    },
                    "message_count": counts.get(channel, 0),
                }
                for topic, (channel, msgtype, profiles, type_hash) in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": dict(self._custom) or None,
            "ros_distro": ROS_DISTRO,
        }

    def _rosbag2_record(self, *, final: bool = False) -> dict[str, str]:
        """The ``rosbag2`` MCAP metadata record: the distribution and the metadata."""
        return {
            "ROS_DISTRO": ROS_DISTRO,
            "serialized_metadata": _dump(self._metadata(final=final)).rstrip("\n"),
        }

    def _write_metadata_yaml(self) -> None:
        text = _dump({"rosbag2_bagfile_information": self._metadata(final=True)})
        target = self._path / "metadata.yaml"
        tmp = target.with_suffix(".yaml.tmp")
        with open(tmp, "w", encoding="utf-8") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        tmp.replace(target)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        if exc_type is None:
            self.finish()
        else:
            with suppress(Exception):  # keep what was recorded; the original error wins
                self.finish()
        return False

    def __repr__(self) -> str:
        state = "finished" if self._finished else "failed" if self._failure else "open"
        return f"BagWriter({str(self._path)!r}, {len(self._topics)} topics, {state})"
