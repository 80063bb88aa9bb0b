"""Write rosbag2 Jazzy bags (sqlite3 or mcap) atomically: the bag appears only when closed successfully."""
import shutil
import tempfile
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores

from ar_tracking.bag.errors import BagError
from ar_tracking.bag.types import distro_typestore

# rosbag2 on Jazzy writes metadata version 8 (9 is Kilted's QoS encoding).
JAZZY_METADATA_VERSION = 8
STORAGES = {'sqlite3': StoragePlugin.SQLITE3, 'mcap': StoragePlugin.MCAP}


def rclpy_type_name(message) -> str | None:
    """'std_msgs/msg/String' for an rclpy message instance, None for anything else."""
    module = type(message).__module__.split('.')
    if len(module) >= 2 and module[1] in ('msg', 'srv', 'action') and hasattr(type(message), '_TYPE_SUPPORT'):
        return f'{module[0]}/{module[1]}/{type(message).__name__}'
    return None


class BagWriter:
    """``with BagWriter(path) as bag: bag.add_topic(...); bag.write(...)``.

    Messages go to disk as they are written, into a hidden sibling folder that is renamed
    to ``path`` on a clean close and removed if the block raises, so a reader never sees a
    half-written bag. ``write`` takes raw CDR bytes, an rclpy message (serialized with
    rclpy.serialization) or a rosbags message object (serialized with the Jazzy typestore).
    """

    def __init__(self, path, storage: str = 'sqlite3', custom_data: dict | None = None):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'{self.path}: storage {storage!r} is not one of {", ".join(STORAGES)}')
        if self.path.exists():
            raise BagError(f'{self.path} exists already; a bag is never overwritten')
        for key, value in (custom_data or {}).items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagError(f'{self.path}: custom_data must map str to str, got {key!r}: {type(value).__name__}')
        self.storage = storage
        self.custom_data = dict(custom_data or {})
        self.counts: dict[str, int] = {}
        self._connections = {}
        self._staging: Path | None = None
        self._writer: Writer | None = None

    @property
    def typestore(self):
        return distro_typestore(Stores.ROS2_JAZZY)

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def open(self) -> 'BagWriter':
        if self._writer is not None:
            raise BagError(f'{self.path}: already open')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._staging = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', suffix='.partial', dir=self.path.parent))
        # The bag is built under its final name inside the staging folder, so the storage file
        # (<name>.db3 / <name>.mcap) and metadata.yaml already name it as they will after the rename.
        self._writer = Writer(self._staging / self.path.name, version=JAZZY_METADATA_VERSION,
                              storage_plugin=STORAGES[self.storage])
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        return self

    def add_topic(self, name: str, msgtype: str, qos: Qos | list[Qos] | tuple | None = None,
                  msgdef: str | None = None, rihs01: str | None = None) -> None:
        """Register a topic; ``qos`` = the offered profile(s) to store; a type outside Jazzy needs msgdef + rihs01."""
        self._require_open()
        if name in self._connections:
            raise BagError(f'{self.path}: topic {name} added twice')
        profiles = [] if qos is None else [qos] if isinstance(qos, Qos) else list(qos)
        if msgdef is None and msgtype not in self.typestore.fielddefs:
            raise BagError(f'{self.path}: topic {name}: unknown message type {msgtype} '
                           '(not a Jazzy type; pass msgdef and rihs01)')
        try:
            self._connections[name] = self._writer.add_connection(
                name, msgtype, typestore=self.typestore if msgdef is None else None,
                msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=profiles)
        except Exception as exc:  # rosbags WriterError / TypesysError
            raise BagError(f'{self.path}: topic {name}: cannot add {msgtype}: {exc}') from exc
        self.counts[name] = 0

    def write(self, topic: str, log_time_ns: int, msg) -> None:
        self._require_open()
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f'{self.path}: topic {topic} was not added (add_topic) before writing')
        self._writer.write(connection, int(log_time_ns), self._serialize(topic, connection.msgtype, msg))
        self.counts[topic] += 1

    def _serialize(self, topic: str, msgtype: str, msg) -> bytes:
        if isinstance(msg, (bytes, bytearray, memoryview)):
            return msg
        given = rclpy_type_name(msg)
        if given is not None:
            if given != msgtype:
                raise BagError(f'{self.path}: topic {topic} holds {msgtype}, got an rclpy {given}')
            # Imported here: only callers that hand over rclpy messages need rclpy.
            from rclpy.serialization import serialize_message
            return serialize_message(msg)
        given = getattr(msg, '__msgtype__', None)
        if given is None:
            raise BagError(f'{self.path}: topic {topic}: cannot write a {type(msg).__name__}; '
                           'expected CDR bytes, an rclpy message or a rosbags message')
        if given != msgtype:
            raise BagError(f'{self.path}: topic {topic} holds {msgtype}, got a rosbags {given}')
        return self.typestore.serialize_cdr(msg, msgtype)

    def _require_open(self) -> None:
        if self._writer is None:
            raise BagError(f'{self.path}: bag is not open (use it as a context manager or call open())')

    def close(self) -> None:
        """Finish the bag and move it to ``path``."""
        self._require_open()
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if self.path.exists():
                raise BagError(f'{self.path} appeared while the bag was being written; not overwritten')
            (self._staging / self.path.name).rename(self.path)
        except BaseException:
            self._discard()
            raise
        self._discard()

    def abort(self) -> None:
        """Drop everything written; nothing appears at ``path``."""
        writer, self._writer = self._writer, None
        try:
            if writer is not None:
                writer.abort()
        finally:
            self._discard()

    def _discard(self) -> None:
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False
