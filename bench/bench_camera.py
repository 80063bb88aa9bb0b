"""Camera benchmarks: camera_capture's per-frame cost (read, convert, publish) and rectification.

Targets (issue 4): capture node overhead per 640x480 frame <= 2 ms; rectification with
precomputed maps <= 2 ms. Baseline for rectification: cv2.undistort (maps rebuilt per frame),
run here in the same process. Run: .venv/bin/python bench/bench_camera.py
"""
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from tqdm import tqdm  # noqa: E402

from ar_tracking.camera.model import CameraModel, save_camera_yaml  # noqa: E402
from ar_tracking.nodes.camera_capture import CameraCaptureNode  # noqa: E402
from msg_adapters.factory import rclpy_class  # noqa: E402

WIDTH, HEIGHT, FRAMES = 640, 480, 300
TARGET_MS = 2.0


def ms(samples):
    a = np.asarray(samples) * 1e3
    return f'median {np.median(a):.3f} ms, mean {a.mean():.3f} ms, p95 {np.percentile(a, 95):.3f} ms'


def write_sources(folder: Path):
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), (WIDTH, HEIGHT))
    frames = [np.roll(base, 3 * k, axis=1) for k in range(30)]
    sources = {}
    for name, fourcc in (('mjpg.avi', 'MJPG'), ('raw.avi', '\0\0\0\0')):
        writer = cv2.VideoWriter(str(folder / name), cv2.VideoWriter_fourcc(*fourcc) if fourcc.strip('\0') else 0,
                                 30.0, (WIDTH, HEIGHT))
        if writer.isOpened():
            for f in frames:
                writer.write(f)
            writer.release()
            sources[f'video {name.split(".")[0].upper()}'] = str(folder / name)
    return sources


def bench_capture(source: str, encoding: str, folder: Path, listener_count: int = 1):
    """Time CameraCaptureNode's timer callback (read + convert + publish Image and CameraInfo)."""
    cal = folder / 'cam.yaml'
    model = CameraModel.from_intrinsics(WIDTH, HEIGHT, 520.0, 520.0, 319.5, 239.5, D=(-0.2, 0.05, 0, 0, 0))
    save_camera_yaml(model, cal)
    node = CameraCaptureNode(namespace='/camera', parameter_overrides=[
        Parameter('source', value=source), Parameter('loop', value=True), Parameter('encoding', value=encoding),
        Parameter('camera_info_url', value=f'file://{cal}'), Parameter('fps', value=1000.0)])
    listener = Node('bench_listener')
    received = []
    listener.create_subscription(rclpy_class('sensor_msgs/msg/Image'), '/camera/image_raw', received.append,
                                 qos_profile_sensor_data)
    end = time.monotonic() + 5.0
    while node._image_pub.get_subscription_count() < listener_count and time.monotonic() < end:
        rclpy.spin_once(listener, timeout_sec=0.05)
    read_s, total_s = [], []
    source_read = node.capture.source.read
    timed = {}

    def timed_read():
        t = time.perf_counter()
        frame = source_read()
        timed['read'] = time.perf_counter() - t
        return frame

    node.capture.source.read = timed_read  # instrument, to split decode from the node's own work
    for _ in tqdm(range(FRAMES), desc=f'capture {Path(source).name} {encoding}', file=sys.stderr, leave=False):
        t = time.perf_counter()
        node._on_timer()
        total_s.append(time.perf_counter() - t)
        read_s.append(timed.get('read', 0.0))
        rclpy.spin_once(listener, timeout_sec=0)
    published = node.counts['published']
    node.destroy_node()
    listener.destroy_node()
    overhead = np.asarray(total_s) - np.asarray(read_s)
    return published, total_s, read_s, overhead


def bench_rectify():
    model = CameraModel.from_intrinsics(WIDTH, HEIGHT, 520.0, 520.0, 319.5, 239.5, D=(-0.28, 0.07, 0.001, 0.0, 0.0))
    image = np.random.default_rng(1).integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    maps = model.rectify_maps()
    remap_s, undistort_s = [], []
    for _ in range(200):
        t = time.perf_counter()
        cv2.remap(image, *maps, cv2.INTER_LINEAR)
        remap_s.append(time.perf_counter() - t)
    for _ in range(50):
        t = time.perf_counter()
        cv2.undistort(image, model.K, model.D)
        undistort_s.append(time.perf_counter() - t)
    return remap_s, undistort_s


def main() -> int:
    print(f'camera benchmarks, {WIDTH}x{HEIGHT}, {FRAMES} frames per source, '
          f'OpenCV {cv2.__version__}, {os.cpu_count()} cores (shared)')
    rclpy.init()
    failed = False
    try:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            for label, path in write_sources(folder).items():
                for encoding in ('bgr8', 'rgb8'):
                    published, total, read, overhead = bench_capture(path, encoding, folder)
                    ok = np.median(overhead) * 1e3 <= TARGET_MS
                    failed |= not ok
                    print(f'capture {label:10s} {encoding}: {published} frames published\n'
                          f'  per frame total (read+decode, convert, publish image_raw + camera_info): {ms(total)}\n'
                          f'  of which source read/decode: {ms(read)}\n'
                          f'  node overhead (convert + publish): {ms(overhead)}  '
                          f'[target <= {TARGET_MS} ms: {"PASS" if ok else "FAIL"}]')
    finally:
        rclpy.try_shutdown()
    remap_s, undistort_s = bench_rectify()
    ok = np.median(remap_s) * 1e3 <= TARGET_MS
    failed |= not ok
    print(f'rectify bgr8 with precomputed maps (cv2.remap, CV_16SC2, bilinear): {ms(remap_s)}  '
          f'[target <= {TARGET_MS} ms: {"PASS" if ok else "FAIL"}]')
    print(f'baseline cv2.undistort (maps rebuilt each frame): {ms(undistort_s)}; '
          f'speed-up x{statistics.median(undistort_s) / statistics.median(remap_s):.1f}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
