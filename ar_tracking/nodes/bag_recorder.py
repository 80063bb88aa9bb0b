"""bag_recorder: record topics, as published (raw CDR), into a rosbag2 Jazzy bag.

Each topic is subscribed once its first publisher appears, with a QoS that matches every
publisher (reliable / transient-local only if all offer it) and keep-all history, so a
reliable publisher's messages are not overwritten in our queue before we take them. The
publishers' offered QoS profiles are stored in the bag as rosbag2 stores them.
"""
import time

from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ar_tracking.bag import BagError, BagWriter, common_qos
from ar_tracking.bag.writer import STORAGES
from ar_tracking.nodes.bag_player import to_rclpy_qos
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from msg_adapters.factory import rclpy_class


def _qos_time(duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def from_rclpy_qos(profile: QoSProfile) -> Qos:
    """rclpy QoSProfile (as discovered for a publisher) -> rosbags Qos, values kept as rmw reports them."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth), QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)), _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


class BagRecorder(DiagnosedNode):
    """Writes every message of ``topics`` as it arrives; ``close()`` (or destroy_node) finishes the bag."""

    def __init__(self, **kwargs):
        super().__init__('bag_recorder', **kwargs)
        out = declare(self, 'out', '', 'Bag folder to create (must not exist)', read_only=True)
        topics = declare(self, 'topics', Parameter.Type.STRING_ARRAY, 'Topics to record', read_only=True)
        storage = declare(self, 'storage', 'sqlite3', 'Storage plugin: sqlite3 or mcap', read_only=True)
        period_s = declare(self, 'discovery_period_s', 0.1, 'How often to look for publishers of pending topics',
                           low=0.01, high=10.0)
        if not out:
            raise BagError('bag_recorder: parameter out (the bag to write) is not set')
        if not topics:
            raise BagError('bag_recorder: parameter topics (what to record) is empty')
        if storage not in STORAGES:
            raise BagError(f'bag_recorder: storage {storage!r} is not one of {", ".join(STORAGES)}')
        self._pending = {self.resolve_topic_name(t) for t in topics}
        self._recording = {}
        self._arrived_by_ns = None
        self.writer = BagWriter(out, storage=storage).open()
        self._discovery = self.create_timer(period_s, self._discover)
        self._discover()

    def _discover(self) -> None:
        for topic in sorted(self._pending):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            types = sorted({p.topic_type for p in publishers})
            if len(types) != 1:
                self.reject('topic', f'{topic}: publishers disagree on the type ({", ".join(types)}); not recorded')
                self._pending.discard(topic)
                continue
            offered = [from_rclpy_qos(p.qos_profile) for p in publishers]
            try:
                message_class = rclpy_class(types[0])
                self.writer.add_topic(topic, types[0], qos=offered)
            except (ImportError, AttributeError, BagError) as exc:
                self.reject('topic', f'{topic}: {exc}; not recorded')
                self._pending.discard(topic)
                continue
            qos = to_rclpy_qos(common_qos(offered))
            qos.history = HistoryPolicy.KEEP_ALL
            self._recording[topic] = self.create_subscription(
                message_class, topic, lambda raw, info, topic=topic: self._on_message(topic, raw, info), qos,
                raw=True)
            self._pending.discard(topic)
            self.get_logger().info(f'recording {topic} ({types[0]}, {len(publishers)} publisher(s))')
        if not self._pending:
            self._discovery.cancel()

    def stop_taking(self) -> None:
        """From now on write only what had already arrived: a publisher that never pauses (a live camera)
        must not keep a stopping recorder busy."""
        self._arrived_by_ns = time.time_ns()

    def _on_message(self, topic: str, raw: bytes, info: dict) -> None:
        # The DDS receive time is on the system clock, as time.time_ns() is.
        if self._arrived_by_ns is not None and info['received_timestamp'] > self._arrived_by_ns:
            return
        self.writer.write(topic, self.get_clock().now().nanoseconds, raw)
        self.counts['recorded'] += 1

    def diagnostic_values(self) -> dict:
        return {'pending_topics': len(self._pending), 'recording_topics': len(self._recording)}

    @property
    def recorded(self) -> dict:
        return dict(self.writer.counts)

    def close(self) -> None:
        """Finish the bag (idempotent): metadata.yaml written, folder in place."""
        if self.writer.is_open:
            self.writer.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(BagRecorder, args)
