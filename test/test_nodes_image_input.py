"""ImageInput in a real node: raw and compressed frames over DDS, bad frames counted, the node keeps going."""
import time

import cv2
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image

from ar_tracking.errors import ArTrackingError
from ar_tracking.nodes.common import DiagnosedNode
from ar_tracking.nodes.image_input import ImageInput
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.image import array_to_compressed, array_to_image

pytestmark = pytest.mark.ros

TIMEOUT_S = 10.0


class Viewer(DiagnosedNode):
    """The smallest image-taking node: keeps what ImageInput hands it."""

    def __init__(self, transport: str, best_effort: bool = False):
        super().__init__('viewer', namespace='camera',
                         parameter_overrides=[Parameter('image_transport', value=transport),
                                              Parameter('image_best_effort', value=best_effort)])
        self.frames = []
        self.input = ImageInput(self, 'image_raw', self.on_image)

    def on_image(self, stamp_ns, frame_id, image):
        self.frames.append((stamp_ns, frame_id, image.copy()))


class Rig:
    """A camera-side node publishing both kinds of frame, and a Viewer, on one executor."""

    def __init__(self, transport: str, best_effort: bool = False):
        self.viewer = Viewer(transport, best_effort)
        self.camera = Node('fake_camera')
        self.raw = self.camera.create_publisher(Image, '/camera/image_raw',
                                                qos_profile_sensor_data if best_effort else 10)
        self.compressed = self.camera.create_publisher(CompressedImage, '/camera/image_raw/compressed', 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.viewer)
        self.executor.add_node(self.camera)
        publisher = self.compressed if transport == 'compressed' else self.raw
        self.spin_until(lambda: publisher.get_subscription_count() == 1, 'the viewer to subscribe')

    def spin_until(self, done, what):
        deadline = time.monotonic() + TIMEOUT_S
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def send(self, msg):
        """Publish one frame and spin until the viewer took it (kept or rejected)."""
        before = len(self.viewer.frames) + self.viewer.counts['rejected_image']
        (self.compressed if isinstance(msg, CompressedImage) else self.raw).publish(msg)
        self.spin_until(lambda: len(self.viewer.frames) + self.viewer.counts['rejected_image'] > before,
                        'the frame to arrive')

    def close(self):
        self.executor.shutdown()
        self.viewer.destroy_node()
        self.camera.destroy_node()


@pytest.fixture
def rig(ros_context, request):
    transport, _, reliability = request.param.partition('+')
    r = Rig(transport, best_effort=reliability == 'best_effort')
    yield r
    r.close()


def picture(seed, height=48, width=64):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return cv2.GaussianBlur(img, (7, 7), 0)   # smooth enough for JPEG to be close


RAW_FRAMES = [
    # (encoding, array sent, BGR/mono expected at the callback)
    ('bgr8', picture(1), lambda a: a),
    ('rgb8', picture(2), lambda a: a[..., ::-1]),
    ('mono8', picture(3)[..., 0], lambda a: a),
    ('mono16', picture(4)[..., 0].astype(np.uint16) * 257, lambda a: (a // 256).astype(np.uint8)),
]


@pytest.mark.parametrize('rig', ['raw'], indirect=True)
def test_raw_frames_arrive_exactly(rig):
    assert rig.viewer.input.topic == '/camera/image_raw' and rig.viewer.input.transport == 'raw'
    for k, (encoding, array, _) in enumerate(RAW_FRAMES):
        rig.send(array_to_image(array, encoding, stamp_ns=1_000 + k, frame_id='camera_optical_frame'))
    assert len(rig.viewer.frames) == len(RAW_FRAMES)
    for (_, frame_id, image), (encoding, array, expected) in zip(rig.viewer.frames, RAW_FRAMES, strict=True):
        assert frame_id == 'camera_optical_frame' and image.dtype == np.uint8
        np.testing.assert_array_equal(image, expected(array), err_msg=encoding)
    assert [f[0] for f in rig.viewer.frames] == [1_000, 1_001, 1_002, 1_003]
    assert rig.viewer.counts['images_received'] == 4 and rig.viewer.counts['rejected_image'] == 0


@pytest.mark.parametrize('rig', ['compressed'], indirect=True)
def test_compressed_frames_arrive_png_exact_jpeg_close(rig):
    assert rig.viewer.input.topic == '/camera/image_raw/compressed'
    bgr, mono = picture(5), picture(6)[..., 1].copy()
    rig.send(array_to_compressed(bgr, 'png', stamp_ns=1, frame_id='cam'))
    rig.send(array_to_compressed(mono, 'png', stamp_ns=2, frame_id='cam'))
    rig.send(array_to_compressed(bgr[..., ::-1].copy(), 'png', stamp_ns=3, frame_id='cam', encoding='rgb8'))
    rig.send(array_to_compressed(bgr, 'jpeg', quality=95, stamp_ns=4, frame_id='cam'))
    frames = rig.viewer.frames
    assert [f[0] for f in frames] == [1, 2, 3, 4]
    np.testing.assert_array_equal(frames[0][2], bgr)
    np.testing.assert_array_equal(frames[1][2], mono)
    np.testing.assert_array_equal(frames[2][2], bgr)   # rgb8 on the wire, BGR at the callback
    assert frames[3][2].shape == bgr.shape and cv2.PSNR(frames[3][2], bgr) > 35


@pytest.mark.parametrize('rig', ['raw'], indirect=True)
def test_bad_raw_frame_is_counted_and_the_node_keeps_going(rig):
    bad = Image(height=480, width=640, encoding='rgb8', step=1000)
    bad.data = bytes(100)
    rig.send(bad)
    assert rig.viewer.counts['rejected_image'] == 1 and rig.viewer.frames == []
    assert 'Image 640x480 rgb8 needs step >= 1920 and 921600 bytes, got step 1000 and 100 bytes' \
        in rig.viewer.last_error
    rig.send(Image(height=1, width=1, encoding='nv21', step=1, data=b'\x00'))
    assert rig.viewer.counts['rejected_image'] == 2 and "unknown encoding 'nv21'" in rig.viewer.last_error
    good = picture(7)
    rig.send(array_to_image(good, 'bgr8', stamp_ns=9))
    assert len(rig.viewer.frames) == 1
    np.testing.assert_array_equal(rig.viewer.frames[0][2], good)
    # What an operator sees: the count in the viewer's /diagnostics, over DDS.
    received = []
    sub = rig.camera.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    rig.spin_until(lambda: sub.get_publisher_count() >= 1, 'the /diagnostics publisher')
    rig.viewer.publish_diagnostics()
    rig.spin_until(lambda: received, '/diagnostics')
    (record,) = msg_to_diagnostics(received[-1])
    assert record.name == '/camera/viewer' and record.level == 'WARN'
    assert (record.values['rejected_image'], record.values['images_received']) == ('2', '1')


@pytest.mark.parametrize('rig', ['compressed'], indirect=True)
def test_bad_compressed_frame_is_counted(rig):
    rig.send(CompressedImage(format='jpeg', data=b'\xff\xd8 not really a jpeg'))
    rig.send(CompressedImage(format='16UC1; compressedDepth png', data=b'\x00' * 20))
    assert rig.viewer.counts['rejected_image'] == 2 and rig.viewer.frames == []
    assert 'compressedDepth' in rig.viewer.last_error
    rig.send(array_to_compressed(picture(8), 'png', stamp_ns=5))
    assert [f[0] for f in rig.viewer.frames] == [5]


def test_unknown_transport_is_a_configuration_error(ros_context):
    with pytest.raises(ArTrackingError, match="parameter image_transport is 'theora', expected one of raw, compressed"):
        Viewer('theora')


@pytest.mark.parametrize('rig', ['raw+best_effort'], indirect=True)
def test_best_effort_subscription_hears_a_sensor_data_publisher(rig):
    assert rig.viewer.input.subscription.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    frame = picture(9)
    rig.send(array_to_image(frame, 'bgr8', stamp_ns=11))
    np.testing.assert_array_equal(rig.viewer.frames[0][2], frame)
