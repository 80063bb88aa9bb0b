"""Camera frames into a node, raw or compressed, as image_transport would deliver them.

The node parameter ``image_transport`` (raw|compressed) picks the subscription: Image on
``topic`` or CompressedImage on ``topic + '/compressed'`` (image_transport's name).
Every frame reaches the callback as ``callback(stamp_ns, frame_id, image)`` with
``image`` uint8 BGR (H, W, 3) or mono (H, W), whatever the wire encoding; a frame that
does not convert is counted with ``node.reject('image', error)`` and dropped.

Without an explicit ``qos`` the subscription is reliable, depth 10 (no frame of a reliable
publisher such as a bag replay is lost), or best effort when the parameter
``image_best_effort`` is true: a reliable subscription never hears a camera driver that
publishes best effort (the sensor-data QoS).
"""
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image

from ar_tracking.errors import ArTrackingError
from ar_tracking.nodes.common import declare
from msg_adapters.errors import MessageError
from msg_adapters.image import compressed_to_bgr, image_to_bgr
from msg_adapters.time import header_fields

QUEUE_DEPTH = 10
TRANSPORTS = {'raw': (Image, image_to_bgr, ''), 'compressed': (CompressedImage, compressed_to_bgr, '/compressed')}


def _parameter(node, name: str, default, description: str):
    """The node's value of a shared parameter, declaring it (read-only) if the node has not."""
    if node.has_parameter(name):
        return node.get_parameter(name).value
    return declare(node, name, default, description, read_only=True)


class ImageInput:
    """One image subscription of ``node`` (a DiagnosedNode) that honours ``image_transport``."""

    def __init__(self, node, topic: str, callback, qos: QoSProfile | int | None = None):
        transport = _parameter(node, 'image_transport', 'raw',
                               'How camera frames arrive: raw (sensor_msgs/Image on the image topic) or compressed '
                               '(sensor_msgs/CompressedImage on <image topic>/compressed)')
        if qos is None:
            best_effort = _parameter(node, 'image_best_effort', False,
                                     'Subscribe to images best effort (for drivers publishing with the sensor-data '
                                     'QoS); reliable otherwise, which loses no frame of a reliable publisher')
            qos = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                             else ReliabilityPolicy.RELIABLE)
        if transport not in TRANSPORTS:
            raise ArTrackingError(f'{node.get_name()}: parameter image_transport is {transport!r}, '
                                  f'expected one of {", ".join(TRANSPORTS)}')
        msg_type, self._convert, suffix = TRANSPORTS[transport]
        self.transport = transport
        self._node = node
        self._callback = callback
        self.subscription = node.create_subscription(msg_type, topic.rstrip('/') + suffix, self._on_message, qos)

    @property
    def topic(self) -> str:
        return self.subscription.topic_name

    def _on_message(self, msg) -> None:
        try:
            image = self._convert(msg)
        except MessageError as exc:
            self._node.reject('image', exc)
            return
        self._node.counts['images_received'] += 1
        stamp_ns, frame_id = header_fields(msg)
        self._callback(stamp_ns, frame_id, image)
