"""Adapter speed: a 640x480 rgb8 Image message to ndarray and back, on rclpy and rosbags objects.

Prints milliseconds per conversion (median of repeated runs; target: under 0.2 ms each way),
for messages as a subscriber gets them (rclpy, deserialized from CDR) and as a bag reader
gets them (rosbags, deserialized from CDR), plus the colour conversion to BGR and JPEG/PNG
encode/decode of the same frame. The baseline is what a node would write without the
adapters: ``np.array(msg.data)`` (a copy) to read, and assigning ``bytes`` to ``msg.data``
(rclpy copies it twice) to write.

Run: .venv/bin/python bench/bench_adapters.py [--repeat N]
"""
import argparse
import statistics
import time

import cv2
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Image

from msg_adapters.factory import RCLPY, RosbagsFactory
from msg_adapters.image import (array_to_compressed, array_to_image, compressed_to_array, image_to_array,
                                image_to_bgr)

TARGET_MS = 0.2


def per_call_ms(fn, repeat: int) -> float:
    """Median over `repeat` timed calls (after a warm-up), in ms."""
    for _ in range(5):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=300, help='timed calls per figure (default 300)')
    args = parser.parse_args()

    typestore = get_typestore(Stores.ROS2_JAZZY)
    rosbags = RosbagsFactory(typestore)
    frame = cv2.GaussianBlur(np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8), (5, 5), 0)
    raw = serialize_message(array_to_image(frame, 'rgb8', 1, 'camera_optical_frame'))
    from_rclpy = deserialize_message(raw, Image)
    from_rosbags = typestore.deserialize_cdr(raw, 'sensor_msgs/msg/Image')
    assert np.array_equal(image_to_array(from_rclpy), frame) and np.array_equal(image_to_array(from_rosbags), frame)

    rows = []

    def figure(label, fn, target=None):
        ms = per_call_ms(fn, args.repeat)
        verdict = '' if target is None else ('  ok' if ms < target else f'  OVER {target} ms')
        rows.append((label, ms))
        print(f'{label:<62} {ms:9.4f} ms{verdict}', flush=True)
        return ms

    print(f'640x480 rgb8 ({frame.nbytes} bytes), median of {args.repeat} calls')
    read_rclpy = figure('rclpy Image -> ndarray (image_to_array)', lambda: image_to_array(from_rclpy), TARGET_MS)
    write_rclpy = figure('ndarray -> rclpy Image (array_to_image)',
                         lambda: array_to_image(frame, 'rgb8', 1, 'camera_optical_frame'), TARGET_MS)
    read_rosbags = figure('rosbags Image -> ndarray (image_to_array)', lambda: image_to_array(from_rosbags), TARGET_MS)
    write_rosbags = figure('ndarray -> rosbags Image (array_to_image, RosbagsFactory)',
                           lambda: array_to_image(frame, 'rgb8', 1, 'camera_optical_frame', rosbags), TARGET_MS)
    figure('rclpy Image rgb8 -> BGR ndarray (image_to_bgr, one cvtColor)', lambda: image_to_bgr(from_rclpy))

    print('baseline: what a node would write without the adapters')

    def naive_write():
        RCLPY.new('sensor_msgs/msg/Image', height=480, width=640, encoding='rgb8', step=1920).data = frame.tobytes()

    naive_read = figure('np.array(msg.data).reshape(...) read, rclpy',
                        lambda: np.array(from_rclpy.data, dtype=np.uint8).reshape(480, 640, 3))
    naive_written = figure('msg.data = array.tobytes() write, rclpy', naive_write)
    print(f'ratio baseline / adapter: read {naive_read / read_rclpy:,.0f}x, write {naive_written / write_rclpy:,.1f}x')

    jpeg = array_to_compressed(frame, 'jpeg', quality=90)
    png = array_to_compressed(frame, 'png')
    print(f'compressed: jpeg q90 {len(jpeg.data)} bytes, png level 3 {len(png.data)} bytes')
    figure('ndarray -> CompressedImage jpeg q90 (array_to_compressed)', lambda: array_to_compressed(frame, 'jpeg'))
    figure('CompressedImage jpeg -> ndarray (compressed_to_array)', lambda: compressed_to_array(jpeg))
    figure('ndarray -> CompressedImage png (array_to_compressed)', lambda: array_to_compressed(frame, 'png'))
    figure('CompressedImage png -> ndarray (compressed_to_array)', lambda: compressed_to_array(png))
    worst = max(read_rclpy, write_rclpy, read_rosbags, write_rosbags)
    print(f'raw Image conversions: worst {worst:.4f} ms vs target {TARGET_MS} ms -> '
          f'{"MET" if worst < TARGET_MS else "MISSED"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
