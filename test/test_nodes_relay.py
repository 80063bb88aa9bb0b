"""relay node: bytes in, the same bytes out, any message type; bad configuration is one clear error."""
import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy

from ar_tracking.errors import ArTrackingError
from ar_tracking.nodes.relay import RelayNode
from ar_tracking.testing.replay import Replay
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.image import array_to_image, image_to_array

pytestmark = pytest.mark.ros


def relay(*params: str) -> RelayNode:
    args = ['--ros-args', '-r', 'input:=/relay_in', '-r', 'output:=/relay_out']
    for param in params:
        args += ['-p', param]
    return RelayNode(cli_args=args)


def test_vga_images_come_out_byte_for_byte(ros_context):
    rng = np.random.default_rng(7)
    frames = [array_to_image(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), 'rgb8', stamp_ns=k * 10**8,
                             frame_id='camera_optical_frame') for k in range(5)]
    node = relay('message_type:=sensor_msgs/msg/Image')
    with Replay([node], ['/relay_out']) as replay:
        for frame in frames:
            replay.publish('/relay_in', frame)
        received = replay.outputs['/relay_out']
    # Field by field, not by re-serializing both sides: CDR leaves its alignment padding
    # uninitialised, so two serializations of one message may differ there.
    assert received == frames
    assert np.array_equal(image_to_array(received[-1]), image_to_array(frames[-1]))
    assert node.counts['relayed'] == 5
    node.destroy_node()


def test_the_relayed_count_reaches_diagnostics(ros_context):
    from std_msgs.msg import String
    node = relay()
    with Replay([node], {'/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}) as replay:
        for k in range(3):
            replay.publish('/relay_in', String(data=str(k)))
        node.publish_diagnostics()
        replay.settle()
        (record,) = msg_to_diagnostics(replay.outputs['/diagnostics'][-1])
    assert record.name == '/relay' and record.level == 'OK'
    assert record.values['relayed'] == '3'
    node.destroy_node()


@pytest.mark.parametrize('reliable, policy', [(True, ReliabilityPolicy.RELIABLE),
                                              (False, ReliabilityPolicy.BEST_EFFORT)])
def test_qos_follows_the_parameters(ros_context, reliable, policy):
    node = relay(f'reliable:={str(reliable).lower()}', 'qos_depth:=42')
    (sub,) = node.subscriptions
    pub = next(p for p in node.publishers if p.topic_name == '/relay_out')
    for qos in (sub.qos_profile, pub.qos_profile):
        assert (qos.reliability, qos.depth) == (policy, 42)
    node.destroy_node()


@pytest.mark.parametrize('type_name', ['Image', 'sensor_msgs/msg/NoSuchType', 'no_such_pkg/msg/X'])
def test_a_bad_message_type_is_one_clear_error(ros_context, type_name):
    with pytest.raises(ArTrackingError, match=f"message_type: '{type_name}' is not a message type"):
        relay(f'message_type:={type_name}')
