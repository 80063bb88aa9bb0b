"""sensor_msgs/Image and CompressedImage <-> numpy arrays.

``image_to_array`` is zero-copy wherever the bytes already have the array's layout (any
``step`` padding becomes a row stride); it copies only to swap the byte order of a
big-endian 16/32-bit image. The result keeps the message's buffer alive and, for rclpy
messages, is writable and aliases the message: copy it before changing pixels.
"""
import sys

import cv2
import numpy as np

from msg_adapters.errors import MessageError, reads
from msg_adapters.factory import RCLPY
from msg_adapters.time import make_header

# encoding -> (element dtype, channels); the channel order is the encoding's own.
ENCODINGS = {
    'rgb8': (np.dtype(np.uint8), 3),
    'bgr8': (np.dtype(np.uint8), 3),
    'rgba8': (np.dtype(np.uint8), 4),
    'bgra8': (np.dtype(np.uint8), 4),
    'mono8': (np.dtype(np.uint8), 1),
    'mono16': (np.dtype(np.uint16), 1),
    '16UC1': (np.dtype(np.uint16), 1),
    '32FC1': (np.dtype(np.float32), 1),
    # What raw camera drivers record: Bayer mosaics and packed YUV 4:2:2 (UYVY and YUYV).
    'bayer_rggb8': (np.dtype(np.uint8), 1),
    'bayer_bggr8': (np.dtype(np.uint8), 1),
    'bayer_gbrg8': (np.dtype(np.uint8), 1),
    'bayer_grbg8': (np.dtype(np.uint8), 1),
    'yuv422': (np.dtype(np.uint8), 2),
    'yuv422_yuy2': (np.dtype(np.uint8), 2),
}
# OpenCV conversions to BGR for the colour encodings that are not BGR already. The Bayer
# names are OpenCV's explicit ones (COLOR_BayerRGGB2BGR: top-left 2x2 is R G / G B).
_TO_BGR = {
    'rgb8': cv2.COLOR_RGB2BGR, 'rgba8': cv2.COLOR_RGBA2BGR, 'bgra8': cv2.COLOR_BGRA2BGR,
    'bayer_rggb8': cv2.COLOR_BayerRGGB2BGR, 'bayer_bggr8': cv2.COLOR_BayerBGGR2BGR,
    'bayer_gbrg8': cv2.COLOR_BayerGBRG2BGR, 'bayer_grbg8': cv2.COLOR_BayerGRBG2BGR,
    'yuv422': cv2.COLOR_YUV2BGR_UYVY, 'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUY2,
}
# Conversions from what cv2.imdecode returns (BGR, BGRA or grey) back to an original encoding.
_FROM_DECODED = {
    ('bgr8', 'rgb8'): cv2.COLOR_BGR2RGB, ('bgr8', 'rgba8'): cv2.COLOR_BGR2RGBA,
    ('bgr8', 'bgra8'): cv2.COLOR_BGR2BGRA, ('bgr8', 'mono8'): cv2.COLOR_BGR2GRAY,
    ('bgra8', 'bgr8'): cv2.COLOR_BGRA2BGR, ('bgra8', 'rgb8'): cv2.COLOR_BGRA2RGB,
    ('bgra8', 'rgba8'): cv2.COLOR_BGRA2RGBA, ('mono8', 'bgr8'): cv2.COLOR_GRAY2BGR,
    ('mono8', 'rgb8'): cv2.COLOR_GRAY2RGB,
}
CODECS = {'jpeg': '.jpg', 'jpg': '.jpg', 'png': '.png'}


def _layout(encoding: str, what: str):
    try:
        return ENCODINGS[encoding]
    except KeyError:
        raise MessageError(f'{what}: unknown encoding {encoding!r}, expected one of {", ".join(ENCODINGS)}') from None


def _byte_buffer(data, what: str) -> np.ndarray:
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError) as exc:
        raise MessageError(f'{what}: data is not a byte buffer ({type(data).__name__}: {exc})') from None


@reads('sensor_msgs/msg/Image')
def image_to_array(msg) -> np.ndarray:
    """Image -> (H, W) or (H, W, C) array in the encoding's dtype and channel order."""
    height, width, encoding = int(msg.height), int(msg.width), str(msg.encoding)
    step, bigendian = int(msg.step), bool(msg.is_bigendian)
    what = f'Image {width}x{height} {encoding}'
    dtype, channels = _layout(encoding, what)
    if height == 0 or width == 0:
        raise MessageError(f'{what}: empty image (height and width must be positive)')
    buf = _byte_buffer(msg.data, what)
    pixel_bytes = dtype.itemsize * channels
    row_bytes = width * pixel_bytes
    if step < row_bytes or buf.size != step * height:
        raise MessageError(f'{what} needs step >= {row_bytes} and {max(step, row_bytes) * height} bytes, '
                           f'got step {step} and {buf.size} bytes')
    wire = dtype.newbyteorder('>' if bigendian else '<')
    if channels == 1:
        shape, strides = (height, width), (step, dtype.itemsize)
    else:
        shape, strides = (height, width, channels), (step, pixel_bytes, dtype.itemsize)
    array = np.ndarray(shape, dtype=wire, buffer=buf, strides=strides)
    if not wire.isnative:
        array = array.astype(dtype.newbyteorder('='))
    return array


def to_bgr(array: np.ndarray, encoding: str) -> np.ndarray:
    """An array of a listed encoding -> uint8 BGR (H, W, 3), or uint8 mono (H, W) for mono/16UC1/32FC1.

    16-bit images keep their high byte; 32FC1 is read as intensity in [0, 1] (cv_bridge's
    convention for float images), NaN as black.
    """
    dtype, channels = _layout(encoding, f'image {encoding}')
    if encoding in _TO_BGR:
        if encoding.startswith('yuv422') and array.shape[1] % 2:
            raise MessageError(f'image {array.shape[1]}x{array.shape[0]} {encoding}: width must be even '
                               '(pixels come in pairs sharing U and V)')
        return cv2.cvtColor(array, _TO_BGR[encoding])
    if dtype == np.uint16:
        return (array >> 8).astype(np.uint8)
    if dtype == np.float32:
        return (np.clip(np.nan_to_num(array, nan=0.0), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return array


@reads('sensor_msgs/msg/Image')
def image_to_bgr(msg) -> np.ndarray:
    """Image of any listed encoding -> uint8 BGR or mono (zero-copy for bgr8 and mono8)."""
    return to_bgr(image_to_array(msg), str(msg.encoding))


def _check_array(array: np.ndarray, encoding: str, what: str) -> np.ndarray:
    dtype, channels = _layout(encoding, what)
    array = np.asarray(array)
    shape_ok = (array.ndim == 2 and channels == 1) or (array.ndim == 3 and array.shape[2] == channels)
    if not shape_ok or array.dtype.newbyteorder('=') != dtype or 0 in array.shape:
        want = '(H, W)' if channels == 1 else f'(H, W, {channels})'
        raise MessageError(f'{what}: {encoding} needs a non-empty {want} {dtype} array, '
                           f'got {array.shape} {array.dtype}')
    return array


def array_to_image(array: np.ndarray, encoding: str, stamp_ns: int = 0, frame_id: str = '', factory=RCLPY):
    """Array (H, W[, C]) -> Image with a tight step. rclpy messages get a copy of the
    pixels; rosbags messages alias a contiguous array (do not change it afterwards)."""
    array = np.ascontiguousarray(_check_array(array, encoding, 'cannot write Image'))
    order = array.dtype.byteorder
    bigendian = array.dtype.itemsize > 1 and (order == '>' or (order in '=|' and sys.byteorder == 'big'))
    height, width = array.shape[:2]
    return factory.new(
        'sensor_msgs/msg/Image', header=make_header(stamp_ns, frame_id, factory), height=height, width=width,
        encoding=encoding, is_bigendian=int(bigendian), step=width * array.dtype.itemsize * ENCODINGS[encoding][1],
        data=array.reshape(-1).view(np.uint8))


def image_encoding(msg) -> str:
    """The encoding a sensor_msgs/Image declares (to write a processed frame back the same way)."""
    return str(msg.encoding)


def compressed_format(msg):
    """(original encoding or None, codec, compressed encoding) of a CompressedImage's format string."""
    return parse_compressed_format(str(msg.format))


def parse_compressed_format(fmt: str):
    """image_transport format string -> (original encoding or None, codec, compressed encoding or None).

    'jpeg' -> (None, 'jpeg', None); 'rgb8; jpeg compressed bgr8' -> ('rgb8', 'jpeg', 'bgr8').
    """
    head, _, tail = str(fmt).partition(';')
    if tail:
        original, words = head.strip() or None, tail.split()
    else:
        original, words = None, head.split()
    codec = words[0].lower() if words else ''
    packed = words[2] if len(words) >= 3 and words[1] == 'compressed' else None
    if codec not in CODECS:
        raise MessageError(f'CompressedImage: format {fmt!r} is not jpeg or png '
                           '(compressedDepth and other codecs are not supported)')
    return original, codec, packed


def _decode(msg):
    """CompressedImage -> (decoded array, its encoding, the original encoding or None)."""
    fmt = str(msg.format)
    original, codec, _ = parse_compressed_format(fmt)
    what = f'CompressedImage {fmt!r}'
    buf = _byte_buffer(msg.data, what)
    if buf.size == 0:
        raise MessageError(f'{what}: data is empty')
    decoded = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if decoded is None:
        raise MessageError(f'{what}: {buf.size} bytes of data do not decode as {codec}')
    channels = 1 if decoded.ndim == 2 else decoded.shape[2]
    if decoded.dtype == np.uint16:
        if channels != 1:
            raise MessageError(f'{what}: 16-bit colour images are not supported')
        return decoded, 'mono16', original
    if decoded.dtype != np.uint8:
        raise MessageError(f'{what}: decoded to {decoded.dtype}, expected 8 or 16 bit')
    return decoded, {1: 'mono8', 3: 'bgr8', 4: 'bgra8'}[channels], original


@reads('sensor_msgs/msg/CompressedImage')
def compressed_to_array(msg) -> np.ndarray:
    """CompressedImage -> array in its original encoding (the part before ';' of the format,
    as image_transport's subscriber restores it); a bare 'jpeg'/'png' gives BGR or mono."""
    decoded, encoding, original = _decode(msg)
    if original is None or original == encoding or (original == '16UC1' and encoding == 'mono16'):
        return decoded
    if (encoding, original) not in _FROM_DECODED:
        raise MessageError(f'CompressedImage {msg.format!r}: cannot turn a decoded {encoding} image into {original}')
    return cv2.cvtColor(decoded, _FROM_DECODED[(encoding, original)])


@reads('sensor_msgs/msg/CompressedImage')
def compressed_to_bgr(msg) -> np.ndarray:
    """CompressedImage -> uint8 BGR or mono, the way image_to_bgr gives raw frames."""
    decoded, encoding, _ = _decode(msg)
    return to_bgr(decoded, encoding)


def array_to_compressed(array: np.ndarray, fmt: str = 'jpeg', quality: int = 90, stamp_ns: int = 0,
                        frame_id: str = '', encoding: str | None = None, png_level: int = 3, factory=RCLPY):
    """Array -> CompressedImage with image_transport's format string ('bgr8; jpeg compressed bgr8').

    ``encoding`` names the array's layout; by default mono8/bgr8/bgra8/mono16 from its
    shape and dtype. Colour (Bayer and YUV too) is packed as bgr8, alpha dropped, as image_transport
    does.
    """
    codec = fmt.lower()
    if codec not in CODECS:
        raise MessageError(f'cannot write CompressedImage: format {fmt!r} is not jpeg or png')
    array = np.asarray(array)
    if encoding is None:
        channels = 1 if array.ndim == 2 else (array.shape[2] if array.ndim == 3 else 0)
        encoding = {(np.dtype(np.uint8), 1): 'mono8', (np.dtype(np.uint8), 3): 'bgr8',
                    (np.dtype(np.uint8), 4): 'bgra8', (np.dtype(np.uint16), 1): 'mono16'}.get((array.dtype, channels))
        if encoding is None:
            raise MessageError(f'cannot write CompressedImage: no image encoding for a {array.shape} {array.dtype} '
                               'array')
    array = _check_array(array, encoding, 'cannot write CompressedImage')
    dtype, channels = ENCODINGS[encoding]
    if dtype == np.float32 or (dtype == np.uint16 and codec != 'png'):
        raise MessageError(f'cannot write CompressedImage: {codec} cannot hold {encoding} (png holds 16-bit mono)')
    packed = to_bgr(array, encoding) if encoding in _TO_BGR else array
    packed_encoding = ('mono16' if dtype == np.uint16 else 'mono8') if packed.ndim == 2 else 'bgr8'
    if codec == 'png':
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)]
    else:
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    ok, data = cv2.imencode(CODECS[codec], packed.astype(packed.dtype.newbyteorder('='), copy=False), params)
    if not ok:
        raise MessageError(f'cannot write CompressedImage: OpenCV failed to encode {encoding} as {codec}')
    return factory.new('sensor_msgs/msg/CompressedImage', header=make_header(stamp_ns, frame_id, factory),
                       format=f'{encoding}; {codec} compressed {packed_encoding}', data=data.reshape(-1))
