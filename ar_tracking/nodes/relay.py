"""relay: republishes every message from `input` on `output`, untouched.

Messages stay serialized bytes end to end (``raw=True``), so relaying costs one take and one
publish and no (de)serialization, whatever the type. Used to wire graphs in tests and to
measure the replay harness without a real algorithm in the way.
"""
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ar_tracking.errors import ArTrackingError
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from msg_adapters.factory import rclpy_class


class RelayNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('relay', **kwargs)
        type_name = declare(self, 'message_type', 'std_msgs/msg/String',
                            'Type of the relayed messages, e.g. sensor_msgs/msg/Image', read_only=True)
        depth = declare(self, 'qos_depth', 10, 'History depth of the input and output queues', low=1, high=10000)
        reliable = declare(self, 'reliable', True, 'Reliable QoS on both sides (false: best effort)')
        try:
            msg_type = rclpy_class(type_name)
        except (ValueError, ImportError, AttributeError) as exc:
            raise ArTrackingError(f"parameter message_type: '{type_name}' is not a message type "
                                  f"(expected package/msg/Type): {exc}") from None
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        self._pub = self.create_publisher(msg_type, 'output', qos)
        self.create_subscription(msg_type, 'input', self._on_message, qos, raw=True)

    def _on_message(self, data: bytes) -> None:
        self._pub.publish(data)
        self.counts['relayed'] += 1


def main(args=None) -> int:
    return run_node(RelayNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
