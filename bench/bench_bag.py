"""Bag speed: VGA rgb8 Images written, read + deserialized, and played at 'max' with no loss.

Prints, per storage (sqlite3, mcap), for N distinct 640x480 rgb8 frames in a tmp bag:
- write rate (frames/s, BagWriter, CDR bytes in);
- read + deserialize (+ pixels as ndarray) rate: frames/s by the wall clock and CPU ms per
  frame (target >= 1000 frames/s; judged per core, since the wall clock on a shared machine
  also counts waiting for a core), every frame's pixels checked (untimed) against the frame
  written; and, as the baseline in the same process, plain rosbags' AnyReader on the same bag;
- bag_player at rate 'max' into a keep-all subscriber in the same process over real DDS:
  frames/s and frames lost (target 0).

Run: .venv/bin/python bench/bench_bag.py [--frames N]
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ar_tracking.testing.ros_domain import claim_ros_domain

VGA = (480, 640, 3)
TOPIC = '/camera/image_raw'
TARGET_READ_FPS = 1000


def make_frames(count: int) -> list:
    from rclpy.serialization import serialize_message

    from msg_adapters.image import array_to_image
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, VGA, dtype=np.uint8)
    return [serialize_message(array_to_image(np.roll(base, k, axis=1), 'rgb8', stamp_ns=(k + 1) * 33_333_333,
                                             frame_id='camera_optical_frame')) for k in range(count)]


def write(path: Path, storage: str, frames: list) -> float:
    from ar_tracking.bag import BagWriter
    start = time.perf_counter()
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic(TOPIC, 'sensor_msgs/msg/Image')
        for k, frame in enumerate(tqdm(frames, desc=f'write {storage}', file=sys.stderr, leave=False)):
            bag.write(TOPIC, (k + 1) * 33_333_333, frame)
    return len(frames) / (time.perf_counter() - start)


def timed(read, path: Path) -> tuple[float, float]:
    """(frames/s by the wall clock, CPU ms per frame) of ``read(path) -> frames``.

    Both: on a machine shared with other jobs the wall clock also counts waiting for a core.
    """
    wall, cpu = time.perf_counter(), time.process_time()
    n = read(path)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return n / wall, 1000 * cpu / n


def read_ours(path: Path) -> int:
    """Open + read + deserialize + the pixels as an ndarray; frames read."""
    from ar_tracking.bag import open_bag
    from msg_adapters.image import image_to_array
    n = 0
    with open_bag(path) as bag:
        for record in bag.messages([TOPIC]):
            n += image_to_array(record.message).shape == VGA
    return n


def pixels_as_written(path: Path, expected: np.ndarray) -> bool:
    """Untimed: every frame read back equals the one written."""
    from ar_tracking.bag import open_bag
    from msg_adapters.image import image_to_array
    with open_bag(path) as bag:
        return all(np.array_equal(image_to_array(r.message), np.roll(expected, k, axis=1))
                   for k, r in enumerate(bag.messages([TOPIC])))


def read_plain_rosbags(path: Path) -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from msg_adapters.image import image_to_array
    n = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            n += image_to_array(reader.deserialize(raw, connection.msgtype)).shape == VGA
    return n


def play_max(path: Path, count: int) -> tuple[float, int]:
    """bag_player (rate 0 = max) -> keep-all subscriber, one executor: frames/s from first to last; lost."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile
    from sensor_msgs.msg import Image

    from ar_tracking.nodes.bag_player import BagPlayer
    rclpy.init()
    try:
        executor = SingleThreadedExecutor()
        sink = rclpy.create_node('bench_sink')
        arrivals = []
        sink.create_subscription(Image, TOPIC, lambda raw: arrivals.append(time.perf_counter()),
                                 QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1), raw=True)
        player = BagPlayer(parameter_overrides=[
            Parameter('bag', value=str(path)), Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers_s', value=10.0), Parameter('exit_when_done', value=False)])
        executor.add_node(sink)
        executor.add_node(player)
        deadline = time.monotonic() + 60
        while (not player.done or len(arrivals) < count) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        quiet_until = time.monotonic() + 0.5
        while time.monotonic() < quiet_until:
            executor.spin_once(timeout_sec=0.01)
        fps = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0]) if len(arrivals) > 1 else 0.0
        player.destroy_node()
        sink.destroy_node()
        return fps, count - len(arrivals)
    finally:
        rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=300, help='VGA frames per bag (default 300)')
    args = parser.parse_args()
    claim_ros_domain()
    from ar_tracking.nodes.bag_player import use_fast_acknowledgements
    use_fast_acknowledgements()  # before the first DDS participant of this process

    frames = make_frames(args.frames)
    expected = np.random.default_rng(0).integers(0, 256, VGA, dtype=np.uint8)
    print(f'bag I/O: {args.frames} VGA rgb8 frames ({len(frames[0]) / 1e6:.2f} MB each)')
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ('sqlite3', 'mcap'):
            path = Path(tmp) / storage
            write_fps = write(path, storage, frames)
            cold_fps, _ = timed(read_ours, path)  # includes compiling the Image deserializer, once per process
            ours_fps, ours_cpu_ms = timed(read_ours, path)
            plain_fps, plain_cpu_ms = timed(read_plain_rosbags, path)
            identical = pixels_as_written(path, expected)
            print(f'  {storage}: write {write_fps:.0f} frames/s')
            print(f'  {storage}: read+deserialize {ours_fps:.0f} frames/s, {ours_cpu_ms:.2f} CPU ms/frame '
                  f'(= {1000 / ours_cpu_ms:.0f} frames/s per core; target >= {TARGET_READ_FPS}: '
                  f"{'met' if 1000 / ours_cpu_ms >= TARGET_READ_FPS else 'MISSED'} per core); "
                  f"first open in the process {cold_fps:.0f} frames/s; pixels {'identical' if identical else 'DIFFER'}")
            print(f'  {storage}: baseline plain rosbags AnyReader {plain_fps:.0f} frames/s, {plain_cpu_ms:.2f} CPU ms/frame; '
                  f'ours/baseline CPU ratio {plain_cpu_ms / ours_cpu_ms:.2f}')
        fps, lost = play_max(Path(tmp) / 'sqlite3', args.frames)
        print(f'  bag_player rate max -> keep-all subscriber (same process, DDS): {fps:.0f} frames/s, {lost} lost')
    return 0


if __name__ == '__main__':
    sys.exit(main())
