"""Image / CompressedImage adapters on rclpy and rosbags messages: round trips, layouts, rejections."""
import array
import re

import cv2
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import CompressedImage, Image

from msg_adapters import MessageError
from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.image import (ENCODINGS, array_to_compressed, array_to_image, compressed_to_array,
                                compressed_to_bgr, image_to_array, image_to_bgr, parse_compressed_format, to_bgr)
from msg_adapters.time import stamp_to_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS = RosbagsFactory(TYPESTORE)
FACTORIES = {'rclpy': RCLPY, 'rosbags': ROSBAGS}


def random_image(encoding, height=7, width=5, seed=0):
    rng = np.random.default_rng(seed)
    dtype, channels = ENCODINGS[encoding]
    shape = (height, width) if channels == 1 else (height, width, channels)
    if dtype == np.float32:
        return rng.uniform(-10, 10, shape).astype(np.float32)
    return rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)


def scene_bgr(height=120, width=160):
    """A smooth picture with edges, the kind JPEG is made for."""
    v, u = np.mgrid[0:height, 0:width]
    img = np.stack([u * 255 // width, v * 255 // height, (u + v) * 255 // (width + height)], axis=-1).astype(np.uint8)
    cv2.rectangle(img, (20, 20), (70, 90), (255, 255, 255), -1)
    cv2.circle(img, (110, 60), 25, (0, 0, 0), -1)
    return img


def data_buffer(msg) -> np.ndarray:
    return np.frombuffer(msg.data, dtype=np.uint8)


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('encoding', ENCODINGS)
def test_array_image_round_trip(encoding, factory):
    expected = random_image(encoding)
    msg = array_to_image(expected, encoding, stamp_ns=1_234_567_890_123, frame_id='cam', factory=FACTORIES[factory])
    assert (msg.height, msg.width, msg.encoding) == (7, 5, encoding)
    assert msg.step == 5 * expected.itemsize * ENCODINGS[encoding][1]
    assert stamp_to_ns(msg.header.stamp) == 1_234_567_890_123 and msg.header.frame_id == 'cam'
    got = image_to_array(msg)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)
    assert np.shares_memory(got, data_buffer(msg)), 'a tightly packed image must convert without a copy'


@pytest.mark.parametrize('encoding', ENCODINGS)
def test_image_through_cdr_both_ways(encoding):
    """What rclpy publishes, rosbags reads (and the other way), through real CDR bytes."""
    expected = random_image(encoding, 9, 4, seed=1)
    from_rclpy = TYPESTORE.deserialize_cdr(serialize_message(array_to_image(expected, encoding)),
                                           'sensor_msgs/msg/Image')
    assert isinstance(from_rclpy.data, np.ndarray)
    got = image_to_array(from_rclpy)
    np.testing.assert_array_equal(got, expected)
    assert np.shares_memory(got, from_rclpy.data)
    raw = TYPESTORE.serialize_cdr(array_to_image(expected, encoding, factory=ROSBAGS), 'sensor_msgs/msg/Image')
    np.testing.assert_array_equal(image_to_array(deserialize_message(bytes(raw), Image)), expected)


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('encoding', ['rgb8', 'mono8', 'mono16', '32FC1', 'bgra8'])
def test_step_padding_is_a_row_stride(encoding, factory):
    expected = random_image(encoding, 6, 5, seed=2)
    row = expected.reshape(6, -1).view(np.uint8).reshape(6, -1)
    padding = 7
    padded = np.hstack([row, np.full((6, padding), 0xAB, np.uint8)])
    msg = FACTORIES[factory].new('sensor_msgs/msg/Image', height=6, width=5, encoding=encoding,
                                 step=row.shape[1] + padding, data=padded.reshape(-1))
    got = image_to_array(msg)
    np.testing.assert_array_equal(got, expected)
    assert np.shares_memory(got, data_buffer(msg))
    assert got.strides[0] == row.shape[1] + padding
    np.testing.assert_array_equal(image_to_bgr(msg), BGR_CASES[encoding](expected))


def test_rclpy_array_aliases_the_message():
    msg = array_to_image(np.zeros((4, 4), np.uint8), 'mono8')
    assert isinstance(msg.data, array.array)
    image_to_array(msg)[2, 3] = 77
    assert msg.data[2 * 4 + 3] == 77


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('encoding', ['mono16', '16UC1', '32FC1'])
def test_big_endian_images(encoding, factory):
    expected = random_image(encoding, 3, 4, seed=3)
    wire = expected.astype(expected.dtype.newbyteorder('>'))
    msg = FACTORIES[factory].new('sensor_msgs/msg/Image', height=3, width=4, encoding=encoding, is_bigendian=1,
                                 step=4 * expected.itemsize, data=wire.reshape(-1).view(np.uint8))
    got = image_to_array(msg)
    assert got.dtype.isnative
    np.testing.assert_array_equal(got, expected)
    # Written back, a native array says little endian on this machine and carries the same values.
    back = array_to_image(wire, encoding, factory=FACTORIES[factory])
    assert back.is_bigendian == 1
    np.testing.assert_array_equal(image_to_array(back), expected)


BGR_CASES = {
    'bgr8': lambda a: a,
    'rgb8': lambda a: a[..., ::-1],
    'rgba8': lambda a: a[..., 2::-1],
    'bgra8': lambda a: a[..., :3],
    'mono8': lambda a: a,
    'mono16': lambda a: (a // 256).astype(np.uint8),
    '16UC1': lambda a: (a // 256).astype(np.uint8),
    '32FC1': lambda a: np.round(np.clip(a, 0, 1) * 255).astype(np.uint8),
}


@pytest.mark.parametrize('encoding', BGR_CASES)
def test_image_to_bgr(encoding):
    source = random_image(encoding, 5, 6, seed=4)
    if encoding == '32FC1':
        source = np.random.default_rng(4).uniform(-0.2, 1.2, (5, 6)).astype(np.float32)
    got = image_to_bgr(array_to_image(source, encoding))
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, BGR_CASES[encoding](source))


def test_image_to_bgr_is_zero_copy_for_bgr8():
    msg = array_to_image(random_image('bgr8'), 'bgr8', factory=ROSBAGS)
    assert np.shares_memory(image_to_bgr(msg), msg.data)


BAD_IMAGES = [
    # (fields, text the error must contain)
    (dict(height=480, width=640, encoding='rgb8', step=1000, data=np.zeros(100, np.uint8)),
     'Image 640x480 rgb8 needs step >= 1920 and 921600 bytes, got step 1000 and 100 bytes'),
    (dict(height=480, width=640, encoding='rgb8', step=1920, data=np.zeros(921599, np.uint8)),
     'Image 640x480 rgb8 needs step >= 1920 and 921600 bytes, got step 1920 and 921599 bytes'),
    (dict(height=2, width=2, encoding='mono16', step=6, data=np.zeros(13, np.uint8)),
     'Image 2x2 mono16 needs step >= 4 and 12 bytes, got step 6 and 13 bytes'),
    (dict(height=2, width=2, encoding='nv21', step=4, data=np.zeros(8, np.uint8)),
     "unknown encoding 'nv21'"),
    (dict(height=0, width=0, encoding='mono8', step=0, data=np.zeros(0, np.uint8)), 'empty image'),
]


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('fields, text', BAD_IMAGES)
def test_malformed_images_are_rejected(fields, text, factory):
    msg = FACTORIES[factory].new('sensor_msgs/msg/Image', **fields)
    with pytest.raises(MessageError, match=re.escape(text)):
        image_to_array(msg)


@pytest.mark.parametrize('array_, encoding, text', [
    (np.zeros((4, 4, 3), np.float64), 'rgb8', 'rgb8 needs a non-empty (H, W, 3) uint8 array'),
    (np.zeros((4, 4), np.uint8), 'bgr8', 'bgr8 needs a non-empty (H, W, 3) uint8 array'),
    (np.zeros((4, 4, 3), np.uint8), 'mono8', 'mono8 needs a non-empty (H, W) uint8 array'),
    (np.zeros((0, 4), np.uint16), 'mono16', 'non-empty'),
    (np.zeros((4, 4), np.uint8), 'nv12', "unknown encoding 'nv12'"),
])
def test_array_to_image_rejects_mismatched_arrays(array_, encoding, text):
    with pytest.raises(MessageError, match=re.escape(text)):
        array_to_image(array_, encoding)


@pytest.mark.parametrize('fmt, parsed', [
    ('jpeg', (None, 'jpeg', None)),
    ('png', (None, 'png', None)),
    ('rgb8; jpeg compressed bgr8', ('rgb8', 'jpeg', 'bgr8')),
    ('mono16; png compressed mono16', ('mono16', 'png', 'mono16')),
    ('bgra8; png compressed bgr8', ('bgra8', 'png', 'bgr8')),
])
def test_parse_compressed_format(fmt, parsed):
    assert parse_compressed_format(fmt) == parsed


@pytest.mark.parametrize('fmt', ['16UC1; compressedDepth png', 'tiff', ''])
def test_unsupported_compressed_formats(fmt):
    with pytest.raises(MessageError, match='is not jpeg or png'):
        parse_compressed_format(fmt)


PNG_CASES = {
    # encoding of the array written -> (format written, what compressed_to_array gives back)
    'bgr8': ('bgr8; png compressed bgr8', lambda a: a),
    'rgb8': ('rgb8; png compressed bgr8', lambda a: a),
    'mono8': ('mono8; png compressed mono8', lambda a: a),
    'mono16': ('mono16; png compressed mono16', lambda a: a),
    '16UC1': ('16UC1; png compressed mono16', lambda a: a),
    'bgra8': ('bgra8; png compressed bgr8', lambda a: np.dstack([a[..., :3], np.full(a.shape[:2], 255, np.uint8)])),
}


@pytest.mark.parametrize('factory', FACTORIES)
@pytest.mark.parametrize('encoding', PNG_CASES)
def test_png_is_lossless(encoding, factory):
    source = random_image(encoding, 16, 12, seed=5)
    msg = array_to_compressed(source, 'png', stamp_ns=42, frame_id='cam', encoding=encoding,
                              factory=FACTORIES[factory])
    fmt, expected = PNG_CASES[encoding]
    assert msg.format == fmt and bytes(msg.data[:8]) == b'\x89PNG\r\n\x1a\n'
    assert stamp_to_ns(msg.header.stamp) == 42
    np.testing.assert_array_equal(compressed_to_array(msg), expected(source))


@pytest.mark.parametrize('factory', FACTORIES)
def test_jpeg_round_trip_quality(factory):
    source = scene_bgr()
    msg = array_to_compressed(source, 'jpeg', quality=90, factory=FACTORIES[factory])
    assert msg.format == 'bgr8; jpeg compressed bgr8' and bytes(msg.data[:2]) == b'\xff\xd8'
    decoded = compressed_to_array(msg)
    assert decoded.shape == source.shape
    psnr = cv2.PSNR(decoded, source)
    assert psnr > 30, psnr
    smaller = array_to_compressed(source, 'jpeg', quality=30, factory=FACTORIES[factory])
    assert len(smaller.data) < len(msg.data)
    assert cv2.PSNR(compressed_to_array(smaller), source) < psnr


def test_compressed_restores_the_original_channel_order():
    rgb = scene_bgr()[..., ::-1].copy()
    msg = array_to_compressed(rgb, 'png', encoding='rgb8')
    np.testing.assert_array_equal(compressed_to_array(msg), rgb)
    np.testing.assert_array_equal(compressed_to_bgr(msg), rgb[..., ::-1])


@pytest.mark.shared_data
def test_decodes_a_real_jpeg(shared_data):
    path = sorted((shared_data / 'apriltag').glob('*.jpg'))[0]
    msg = CompressedImage(format='jpeg', data=array.array('B', path.read_bytes()))
    got = compressed_to_bgr(msg)
    expected = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert got.shape == expected.shape and got.shape[:2] == (533, 799)
    np.testing.assert_array_equal(got, expected if expected.ndim == 2 else expected[..., :3])


@pytest.mark.parametrize('fields, text', [
    (dict(format='jpeg', data=b''), "CompressedImage 'jpeg': data is empty"),
    (dict(format='png', data=b'not a png at all'), "CompressedImage 'png': 16 bytes of data do not decode as png"),
    (dict(format='bgr8; jpeg compressed bgr8', data=b'\xff\xd8\xff\x00garbage'), 'do not decode as jpeg'),
])
def test_malformed_compressed_images_are_rejected(fields, text):
    msg = CompressedImage(format=fields['format'], data=array.array('B', fields['data']))
    with pytest.raises(MessageError, match=text):
        compressed_to_array(msg)


@pytest.mark.parametrize('array_, fmt, text', [
    (np.zeros((4, 4), np.float32), 'png', 'no image encoding'),
    (np.zeros((4, 4), np.uint16), 'jpeg', 'jpeg cannot hold mono16'),
    (np.zeros((4, 4, 3), np.uint8), 'webp', "format 'webp' is not jpeg or png"),
])
def test_array_to_compressed_rejections(array_, fmt, text):
    with pytest.raises(MessageError, match=text):
        array_to_compressed(array_, fmt)


def mosaic(bgr, pattern):
    """The Bayer mosaic a sensor with this 2x2 pattern (e.g. 'rggb': R G / G B) records of a BGR scene."""
    out = np.empty(bgr.shape[:2], np.uint8)
    for (dy, dx), colour in zip([(0, 0), (0, 1), (1, 0), (1, 1)], pattern, strict=True):
        out[dy::2, dx::2] = bgr[dy::2, dx::2, 'bgr'.index(colour)]
    return out


@pytest.mark.parametrize('pattern', ['rggb', 'bggr', 'gbrg', 'grbg'])
def test_bayer_frames_demosaic_to_the_scene(pattern):
    scene = cv2.GaussianBlur(scene_bgr(), (9, 9), 0)
    msg = array_to_image(mosaic(scene, pattern), f'bayer_{pattern}8', factory=ROSBAGS)
    got = image_to_bgr(msg)
    inner = (slice(4, -4), slice(4, -4))
    assert cv2.PSNR(got[inner], scene[inner]) > 30
    wrong = 'bggr' if pattern == 'rggb' else 'rggb'   # the check can fail: the swapped pattern is far off
    assert cv2.PSNR(to_bgr(mosaic(scene, pattern), f'bayer_{wrong}8')[inner], scene[inner]) < 25


@pytest.mark.parametrize('encoding, forward', [('yuv422', cv2.COLOR_BGR2YUV_UYVY),
                                               ('yuv422_yuy2', cv2.COLOR_BGR2YUV_YUY2)])
def test_packed_yuv_frames(encoding, forward):
    scene = cv2.GaussianBlur(scene_bgr(), (5, 5), 0)
    packed = cv2.cvtColor(scene, forward)
    assert packed.shape == scene.shape[:2] + (2,)
    got = image_to_bgr(array_to_image(packed, encoding))
    assert cv2.PSNR(got, scene) > 35
    with pytest.raises(MessageError, match='width must be even'):
        to_bgr(packed[:, :-1], encoding)
    jpeg = array_to_compressed(packed, 'jpeg', encoding=encoding)
    assert jpeg.format == f'{encoding}; jpeg compressed bgr8'
    assert cv2.PSNR(compressed_to_bgr(jpeg), scene) > 30
