"""Write rosbag2 bags in the MCAP storage format, without ROS.

The layout is what ``ros2 bag record -s mcap`` makes on Jazzy: a folder holding
``metadata.yaml`` (rosbag2 metadata version 9, the one Jazzy writes) and one
``<folder name>.mcap`` file (profile ``ros2``, every schema embedded as ``ros2msg`` text,
channel metadata ``offered_qos_profiles``, chunk and message indexes, statistics and the
serialized metadata record). The writing is done by rosbags' rosbag2 ``Writer`` with its
MCAP storage plugin; this module adds our typestore, the QoS kinds of
:mod:`amscr_ros.bags.topics`, a lock for writing from several threads, per-topic counts
and translated errors.

The recorder node uses :meth:`BagWriter.write_serialized` with the CDR bytes an rclpy
subscription delivers with ``raw=True``, so it never deserializes a message.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping, Sequence
from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Literal

from amscr_ros.bags.errors import BagError, BagInputError, BagWriteError
from amscr_ros.bags.topics import QOS_KINDS, QOS_RELIABLE, QOS_SENSOR_DATA, TopicSpec
from amscr_ros.bags.types import _check_ns, get_typestore, msgtype_of, serialize

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos
    from rosbags.typesys.store import Typestore

METADATA_VERSION: Literal[9] = 9
"""rosbag2 metadata version written (Jazzy's)."""

COMPRESSIONS = (None, "zstd")
"""Allowed ``compression``: none, or zstd compression of every MCAP chunk."""

# rmw's RMW_DURATION_INFINITE, as rosbag2 on Jazzy writes it in metadata.yaml
_INFINITE = (9223372036, 854775807)

TopicArg = TopicSpec | Sequence[str]


def qos_profile(kind: str) -> Qos:
    """Rosbags QoS profile of a QoS kind.

    ``"reliable"``: keep last 10, reliable, volatile; ``"sensor_data"``: keep last 5, best
    effort, volatile. Deadline, lifespan and liveliness lease are infinite, liveliness
    automatic, as rclpy's defaults.

    Raises
    ------
    BagInputError
        Unknown kind.
    """
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    if kind not in QOS_KINDS:
        raise BagInputError(f"qos must be one of {list(QOS_KINDS)}, got {kind!r}")
    infinite = QosTime(*_INFINITE)
    depth, reliability = {
        QOS_RELIABLE: (10, QosReliability.RELIABLE),
        QOS_SENSOR_DATA: (5, QosReliability.BEST_EFFORT),
    }[kind]
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        reliability,
        QosDurability.VOLATILE,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )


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

    Notes
    -----
    The bag is created when the writer is constructed. :meth:`finish` writes the MCAP
    summary and ``metadata.yaml``; it is safe to call twice and is called by ``__exit__``,
    also when the ``with`` block raises (the messages written so far are kept; the
    original exception propagates). A bag that was never finished has no
    ``metadata.yaml`` and no MCAP footer; :func:`amscr_ros.bags.reader.open_bag` reads its
    complete chunks with ``allow_partial=True``, and :meth:`flush` bounds what a crash loses.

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
    ) -> None:
        from rosbags.rosbag2 import (
            CompressionFormat,
            CompressionMode,
            StoragePlugin,
            Writer,
            WriterError,
        )

        if compression == "none":
            compression = None
        if compression not in COMPRESSIONS:
            raise BagInputError(
                f"compression must be one of {list(COMPRESSIONS)}, got {compression!r}"
            )
        self._path = Path(path)
        if self._path.exists() or self._path.is_symlink():
            raise BagWriteError(
                f"bag {self._path} exists already; not overwriting it "
                "(choose a new name or remove it)"
            )
        self._typestore = typestore if typestore is not None else get_typestore()
        self._lock = threading.Lock()
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._finished = False
        writer = Writer(self._path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            for key, value in (custom_data or {}).items():
                writer.set_custom_data(str(key), value)
            writer.open()
        except WriterError as err:
            raise BagWriteError(f"cannot create bag {self._path}: {err}") from err
        except OSError as err:
            raise BagWriteError(f"cannot create bag {self._path}: {err.strerror or err}") from err
        self._writer = writer
        try:
            for topic in topics:
                if isinstance(topic, TopicSpec):
                    self.add_topic(topic.name, topic.msgtype, qos=topic.qos)
                else:
                    self.add_topic(*topic)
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
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of the topics added so far."""
        with self._lock:
            return {name: conn.msgtype for name, conn in self._connections.items()}

    def stats(self) -> dict[str, int]:
        """Messages written so far per topic (a copy)."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        with self._lock:
            return sum(self._counts.values())

    # ------------------------------------------------------------------ writing
    def add_topic(self, name: str, msgtype: str, qos: str | Qos = QOS_RELIABLE) -> None:
        """Add a topic (an MCAP channel, with its schema the first time a type appears).

        Parameters
        ----------
        name : str
            Topic name, absolute (``/field/request``).
        msgtype : str
            Message type, ``pkg/msg/Name``; must be known to the typestore (its definition
            is embedded in the bag).
        qos : {"reliable", "sensor_data"} or rosbags ``Qos``
            Offered QoS profile recorded for the topic (``offered_qos_profiles`` in the
            MCAP channel metadata and in ``metadata.yaml``).

        Raises
        ------
        BagWriteError
            Bag finished, topic added twice, or the type is unknown.
        BagInputError
            Bad topic name or QoS kind.
        """
        if not isinstance(name, str) or not name.startswith("/") or len(name) < 2:
            raise BagInputError(
                f"topic name must be an absolute name like '/field/request', got {name!r}"
            )
        profile = qos_profile(qos) if isinstance(qos, str) else qos
        with self._lock:
            self._check_open()
            if name in self._connections:
                raise BagWriteError(
                    f"bag {self._path}: topic {name} was added already "
                    f"(as {self._connections[name].msgtype})"
                )
            if msgtype not in self._typestore.fielddefs:
                raise BagWriteError(
                    f"bag {self._path}: unknown message type {msgtype!r} for topic {name}"
                )
            try:
                conn = self._writer.add_connection(
                    name,
                    msgtype,
                    typestore=self._typestore,
                    serialization_format="cdr",
                    offered_qos_profiles=[profile],
                )
            except Exception as err:  # rosbags WriterError, TypesysError, OSError
                raise BagWriteError(
                    f"bag {self._path}: cannot add topic {name} ({msgtype}): {err}"
                ) from err
            self._connections[name] = conn
            self._counts[name] = 0

    def write(self, topic: str, t_ns: int, msg: object) -> None:
        """Serialize a message object and write it.

        Parameters
        ----------
        topic : str
            A topic added before.
        t_ns : int
            Log time of the message in ns (the receive time, as rosbag2 records).
        msg : message object
            Of the topic's type (see :mod:`amscr_ros.bags.types`).
        """
        conn = self._connection(topic)
        msgtype = msgtype_of(msg)
        if msgtype != conn.msgtype:
            raise BagWriteError(
                f"bag {self._path}: topic {topic} is {conn.msgtype}, got a {msgtype} message"
            )
        try:
            data = serialize(msg, msgtype, typestore=self._typestore)
        except BagError as err:
            raise BagWriteError(f"bag {self._path}: topic {topic}: {err}") from err
        self._write(topic, conn, t_ns, data)

    def write_serialized(
        self, topic: str, t_ns: int, data: bytes | bytearray | memoryview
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
        self._write(topic, self._connection(topic), t_ns, bytes(data))

    def _connection(self, topic: str) -> Connection:
        try:
            return self._connections[topic]
        except KeyError:
            known = ", ".join(self._connections) or "none"
            raise BagWriteError(
                f"bag {self._path}: topic {topic!r} was not added (topics: {known})"
            ) from None

    def _write(self, topic: str, conn: Connection, t_ns: int, data: bytes) -> None:
        stamp = _check_ns(t_ns)
        with self._lock:
            self._check_open()
            try:
                self._writer.write(conn, stamp, data)
            except Exception as err:  # OSError (disk full), rosbags WriterError
                raise BagWriteError(f"bag {self._path}: cannot write to {topic}: {err}") from err
            self._counts[topic] += 1

    def flush(self) -> None:
        """Write the pending MCAP chunk to disk now.

        rosbags buffers messages in a chunk of about 1 MiB before writing it; with low-rate
        topics that can be minutes of data. Calling this periodically (the recorder does)
        bounds what a crash loses: the chunks on disk are read back with
        ``open_bag(path, allow_partial=True)``. It uses rosbags' ``McapWriter.close_chunk``
        (checked against rosbags 0.11) and does nothing if that is not available.
        """
        with self._lock:
            self._check_open()
            storage = getattr(self._writer, "storage", None)
            chunk = getattr(storage, "chunk", None)
            if storage is None or chunk is None or not hasattr(storage, "close_chunk"):
                return
            try:
                if chunk.msgs:
                    storage.close_chunk()
                storage.bio.flush()
            except OSError as err:
                raise BagWriteError(f"bag {self._path}: cannot flush: {err}") from err

    def _check_open(self) -> None:
        if self._finished:
            raise BagWriteError(f"bag {self._path} is finished; cannot write to it")

    # ------------------------------------------------------------------ closing
    def finish(self) -> None:
        """Write the MCAP summary and ``metadata.yaml`` and close; safe to call again."""
        with self._lock:
            if self._finished:
                return
            self._finished = True
            try:
                self._writer.close()
            except Exception as err:
                with suppress(Exception):
                    self._writer.abort()
                raise BagWriteError(f"cannot finish bag {self._path}: {err}") from err

    def _abort(self) -> None:
        """Close the file without summary or metadata (used when construction fails)."""
        with self._lock:
            if not self._finished:
                self._finished = True
                with suppress(Exception):
                    self._writer.abort()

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
        state = "finished" if self._finished else "open"
        return f"BagWriter({str(self._path)!r}, {len(self._connections)} topics, {state})"
