"""Read rosbag2 bags (folder, split, single .db3/.mcap) and ROS 1 bags, with verified counts.

Built on rosbags, with two things it does not do: the messages of a rosbag2 folder are
taken from each storage file by topic and type (rosbags' folder reader also matches the
QoS, so a bag whose metadata.yaml QoS differs from the storage's silently yields nothing),
and every full read checks the number of messages per topic against the stored count.
"""
import heapq
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag1 import Reader as Rosbag1Reader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import Stores

from ar_tracking.bag.errors import BagError
from ar_tracking.bag.types import bag_typestore

if sys.version_info >= (3, 14):
    from compression import zstd
else:  # what rosbags itself uses before 3.14
    from backports import zstd

STORAGE_SUFFIXES = {'.db3': 'sqlite3', '.mcap': 'mcap'}
_STORAGE_NAMES = {Sqlite3Reader: 'sqlite3', McapReader: 'mcap'}


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag as stored: its type, offered QoS profiles and message count."""
    name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...] = ()


class BagRecord:
    """One message: raw bytes as stored, deserialized (a rosbags object) on first use of ``.message``."""
    __slots__ = ('topic', 'msgtype', 'log_time_ns', 'raw', '_bag', '_message')

    def __init__(self, topic: str, msgtype: str, log_time_ns: int, raw: bytes, bag: 'BagReader'):
        self.topic = topic
        self.msgtype = msgtype
        self.log_time_ns = log_time_ns
        self.raw = raw
        self._bag = bag
        self._message = None

    @property
    def message(self):
        if self._message is None:
            self._message = self._bag.deserialize(self.raw, self.msgtype, self.topic)
        return self._message


@dataclass
class _Stream:
    """One storage to read from, and which bag topic each of its connections feeds."""
    read: Callable  # (connections, start_ns, stop_ns) -> iterator of (Connection, time_ns, data)
    topic_of: dict = field(default_factory=dict)  # storage connection id -> (Connection, TopicInfo)


class BagReader:
    """An open bag. Use as a context manager, or call ``close()``.

    ``serialization`` is 'cdr' for rosbag2 and 'ros1' for ROS 1 bags: ``raw`` is in that
    format, ``message`` is the same rosbags object either way.
    """

    def __init__(self, path: Path, storage: str, serialization: str, topics: list[TopicInfo],
                 streams: list[_Stream], start_ns, end_ns, custom_data: dict, closer,
                 store: Stores, connections: list[Connection], decompress=None):
        self.path = path
        self.storage = storage
        self.serialization = serialization
        self.topics = topics
        self.start_ns = start_ns
        self.end_ns = end_ns
        self.custom_data = custom_data
        self._streams = streams
        self._closer = closer
        self._store = store
        self._connections = connections
        self._decompress = decompress
        self._typestore = None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def duration_ns(self) -> int:
        return 0 if self.start_ns is None else self.end_ns - self.start_ns

    def topic(self, name: str) -> TopicInfo:
        for info in self.topics:
            if info.name == name:
                return info
        raise BagError(f'{self.path}: no topic {name}; the bag has {", ".join(t.name for t in self.topics) or "none"}')

    @property
    def typestore(self):
        """Jazzy (or Noetic for ROS 1) plus the bag's own definitions; built on first use."""
        if self._typestore is None:
            self._typestore = bag_typestore(self._store, self._connections, self.path)
        return self._typestore

    def deserialize(self, raw: bytes, msgtype: str, topic: str):
        typestore = self.typestore
        if msgtype not in typestore.fielddefs:
            raise BagError(f'{self.path}: topic {topic}: unknown message type {msgtype} '
                           f'(not a {self._store.name} type and not defined in the bag)')
        try:
            if self.serialization == 'ros1':
                return typestore.deserialize_ros1(raw, msgtype)
            return typestore.deserialize_cdr(raw, msgtype)
        except Exception as exc:  # rosbags' generated deserializers raise struct, index and value errors
            raise BagError(f'{self.path}: topic {topic}: cannot deserialize {msgtype} '
                           f'from {len(raw)} bytes: {exc!r}') from exc

    def messages(self, topics=None, start_ns: int | None = None, stop_ns: int | None = None) -> Iterator[BagRecord]:
        """Records in log-time order, of ``topics`` (names; None = all) in [start_ns, stop_ns).

        A read of whole topics (no time window) that runs to the end raises BagError if a
        topic yielded a different number of messages than the bag says it holds.
        """
        wanted = {t.name for t in self.topics} if topics is None else set(topics)
        for name in wanted:
            self.topic(name)
        readers = []
        for stream in self._streams:
            connections = [c for c, info in stream.topic_of.values() if info.name in wanted]
            if connections:
                readers.append(self._tagged(stream, connections, start_ns, stop_ns))
        counts = {info: 0 for info in self.topics if info.name in wanted}
        pairs = readers[0] if len(readers) == 1 else heapq.merge(*readers, key=lambda pair: pair[1].log_time_ns)
        for info, record in pairs:
            counts[info] += 1
            yield record
        if start_ns is None and stop_ns is None:
            for info, count in counts.items():
                if count != info.count:
                    raise BagError(f'{self.path}: topic {info.name}: read {count} messages, '
                                   f'the bag says it holds {info.count}')

    def count(self, topics=None, start_ns: int | None = None, stop_ns: int | None = None) -> int:
        """How many records ``messages(topics, start_ns, stop_ns)`` yields: the stored counts, or a window read."""
        if start_ns is None and stop_ns is None:
            return sum(t.count for t in self.topics if topics is None or t.name in topics)
        return sum(1 for _ in self.messages(topics, start_ns, stop_ns))

    def _tagged(self, stream: _Stream, connections, start_ns, stop_ns) -> Iterator[tuple[TopicInfo, BagRecord]]:
        read = 0
        last_topic = None
        try:
            for connection, time_ns, data in stream.read(connections, start_ns, stop_ns):
                info = stream.topic_of[connection.id][1]
                last_topic = info.name
                if self._decompress is not None:
                    data = self._decompress(data)
                read += 1
                yield info, BagRecord(info.name, info.msgtype, time_ns,
                                      data if isinstance(data, bytes) else bytes(data), self)
        except BagError:
            raise
        except Exception as exc:  # sqlite, mcap and ROS 1 parsers each raise their own types on damage
            where = f'after topic {last_topic}' if last_topic else 'before the first message'
            raise BagError(f'{self.path}: damaged or truncated storage: reading failed {where} '
                           f'({read} messages read): {exc}') from exc

    def read_counts(self, deserialize: bool = True, on_record=None) -> dict[str, int]:
        """Read (and deserialize) every message; the count per topic, as --verify shows it.

        Raises BagError where a count disagrees with the stored one or a message does not deserialize.
        """
        counts = {t.name: 0 for t in self.topics}
        for record in self.messages():
            if deserialize:
                _ = record.message
            counts[record.topic] += 1
            if on_record is not None:
                on_record(record)
        return counts

    def close(self) -> None:
        closer, self._closer = self._closer, None
        if closer is not None:
            closer()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
        return False


def open_bag(path) -> BagReader:
    """A rosbag2 folder (metadata.yaml; split files), a single .db3 or .mcap file, or a ROS 1 .bag."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        storage_files = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES)
        if len(storage_files) != 1:
            raise BagError(f'{path}: no metadata.yaml, and {len(storage_files)} storage files (.db3/.mcap) '
                           f'instead of the one a bag without metadata can be read from')
        path = storage_files[0]
    if path.is_file() and path.suffix == '.bag':
        return _open_rosbag1(path)
    if path.is_file() and path.suffix not in STORAGE_SUFFIXES:
        raise BagError(f'{path}: not a bag (expected a rosbag2 folder, .db3, .mcap or ROS 1 .bag)')
    return _open_rosbag2(path)


def _open_reader(reader_class, path: Path):
    reader = reader_class(path)
    try:
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, YAML, sqlite and OS errors here
        raise BagError(f'{path}: cannot open bag: {exc}') from exc
    return reader


def _end_time(reader, count: int):
    # rosbags' end_time is one past the last message.
    return (reader.start_time, reader.end_time - 1) if count else (None, None)


def _group_topics(connections: list[Connection]) -> tuple[list[TopicInfo], dict]:
    """TopicInfo per (topic, type) over the connections that carry it, and connection id -> TopicInfo."""
    grouped = {}
    for connection in connections:
        grouped.setdefault((connection.topic, connection.msgtype), []).append(connection)
    infos, by_id = [], {}
    for (name, msgtype), group in grouped.items():
        qos = tuple(q for c in group for q in getattr(c.ext, 'offered_qos_profiles', ()))
        info = TopicInfo(name, msgtype, sum(c.msgcount for c in group), qos)
        infos.append(info)
        by_id.update({c.id: (c, info) for c in group})
    return infos, by_id


def _open_rosbag1(path: Path) -> BagReader:
    reader = _open_reader(Rosbag1Reader, path)
    topics, by_id = _group_topics(reader.connections)
    start_ns, end_ns = _end_time(reader, reader.message_count)
    stream = _Stream(reader.messages, by_id)
    return BagReader(path, 'rosbag1', 'ros1', topics, [stream], start_ns, end_ns, {}, reader.close,
                     Stores.ROS1_NOETIC, list(reader.connections))


def _open_rosbag2(path: Path) -> BagReader:
    reader = _open_reader(Rosbag2Reader, path)
    try:
        if path.is_dir():
            return _rosbag2_folder(path, reader)
        topics, by_id = _group_topics(reader.connections)
        start_ns, end_ns = _end_time(reader, reader.message_count)
        stream = _Stream(reader.storage.messages, by_id)
        return BagReader(path, STORAGE_SUFFIXES[path.suffix], 'cdr', topics, [stream], start_ns, end_ns, {},
                         reader.close, Stores.ROS2_JAZZY, list(reader.connections))
    except BaseException:
        reader.close()
        raise


def _rosbag2_folder(path: Path, reader: Rosbag2Reader) -> BagReader:
    """Topics from metadata.yaml, messages from each storage file matched by topic and type only."""
    folder = reader.storage  # rosbags' DirectoryReader: metadata plus one open reader per storage file
    topics, _ = _group_topics(reader.connections)
    by_key = {(t.name, t.msgtype): t for t in topics}
    stored = {t: 0 for t in topics}
    streams = []
    storage_connections = []
    for storage in folder.storages:
        topic_of = {}
        for connection in storage.connections:
            info = by_key.get((connection.topic, connection.msgtype))
            if info is None:
                raise BagError(f'{path}: topic {connection.topic} ({connection.msgtype}) is in storage file '
                               f'{Path(storage.path).name} but not in metadata.yaml')
            topic_of[connection.id] = (connection, info)
            stored[info] += connection.msgcount
        streams.append(_Stream(storage.messages, topic_of))
        storage_connections += storage.connections
    for info, count in stored.items():
        if count != info.count:
            raise BagError(f'{path}: topic {info.name}: metadata.yaml says {info.count} messages, '
                           f'the storage files hold {count}')
    # From the storage files, not metadata.yaml: those are the times the messages carry.
    with_messages = [s for s in folder.storages if s.metadata.message_count]
    start_ns = min((s.metadata.start_time for s in with_messages), default=None)
    end_ns = max((s.metadata.end_time - 1 for s in with_messages), default=None)
    storage_name = _STORAGE_NAMES[type(folder.storages[0])] if folder.storages else 'sqlite3'
    decompress = zstd.decompress if reader.compression_mode == 'message' else None
    # Definitions embedded in the storage files (metadata.yaml carries none).
    connections = storage_connections + list(reader.connections)
    return BagReader(path, storage_name, 'cdr', topics, streams, start_ns, end_ns,
                     dict(folder.metadata.custom or {}), reader.close, Stores.ROS2_JAZZY, connections, decompress)
