"""Replay speed: VGA rgb8 frames through a relay node, harness vs a naive publish loop.

Prints, for the same frames in the same process:
- the deterministic harness (ar_tracking.testing.replay): frames/s and frames lost (target:
  >= 500 frames/s, 0 lost), with the received sequence checked byte for byte against the sent one;
- the baseline a test would write first: a background thread spins the executor while the
  main thread publishes as fast as it can into a reliable depth-100 queue; frames/s and lost.

Run: .venv/bin/python bench/bench_replay.py [--frames N] [--transport shm|udp]
"""
import argparse
import os
import statistics
import sys
import threading
import time

import numpy as np
from tqdm import tqdm

from ar_tracking.testing.ros_domain import claim_ros_domain

VGA = (480, 640, 3)
IMAGE = 'sensor_msgs/msg/Image'
NAIVE_DEPTH = 100
# The naive run counts a frame lost when nothing more arrives for this long.
NAIVE_QUIET_S = 2.0
# The tests' setting (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) sends frames over UDP on 127.0.0.1;
# shared memory stays on the machine just the same and needs no kernel round trip.
TRANSPORTS = {'udp': 'UDP on 127.0.0.1 (rmw default for LOCALHOST, as in the tests)',
              'shm': 'FASTDDS_BUILTIN_TRANSPORTS=SHM'}


def make_frames(count: int) -> list:
    """Serialized VGA frames, as a bag holds them: distinct pixels and stamps."""
    from rclpy.serialization import serialize_message

    from msg_adapters.image import array_to_image
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, VGA, dtype=np.uint8)
    return [serialize_message(array_to_image(np.roll(base, k, axis=1), 'rgb8', stamp_ns=(k + 1) * 33_333_333,
                                             frame_id='camera_optical_frame')) for k in range(count)]


def relay(name: str, source: str, target: str):
    from ar_tracking.nodes.relay import RelayNode
    return RelayNode(cli_args=['--ros-args', '-r', f'__node:={name}', '-r', f'input:={source}',
                               '-r', f'output:={target}', '-p', f'message_type:={IMAGE}',
                               '-p', f'qos_depth:={NAIVE_DEPTH}'])


def bench_harness(frames: list, n: int, rounds: int) -> tuple[list, list, int, bool]:
    """Per round of ``n`` frames: frames/s and CPU ms per frame (all threads); frames lost; all identical?"""
    from ar_tracking.testing.replay import Replay
    node = relay('relay_harness', '/bench/in', '/bench/out')
    sent = [frames[k % len(frames)] for k in range(n)]
    rates, cpu_ms, lost, identical = [], [], 0, True
    with Replay([node], ['/bench/out'], raw_outputs=True) as replay:
        replay.publish('/bench/in', frames[0], IMAGE)  # warm-up, not counted
        for _ in tqdm(range(rounds), desc='harness rounds', file=sys.stderr):
            replay.outputs['/bench/out'].clear()
            start, start_cpu = time.perf_counter(), time.process_time()
            for raw in sent:
                replay.publish('/bench/in', raw, IMAGE)
            rates.append(n / (time.perf_counter() - start))
            cpu_ms.append(1000.0 * (time.process_time() - start_cpu) / n)
            received = replay.outputs['/bench/out']
            lost += n - len(received)
            identical = identical and received == sent
    node.destroy_node()
    return rates, cpu_ms, lost, identical


def bench_naive(frames: list, n: int) -> tuple[float, int]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    node = relay('relay_naive', '/naive/in', '/naive/out')
    io = rclpy.create_node('naive_io')
    qos = QoSProfile(depth=NAIVE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    pub = io.create_publisher(Image, '/naive/in', qos)
    received = []
    io.create_subscription(Image, '/naive/out', received.append, qos, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(io)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + 10.0
    while (pub.get_subscription_count() < 1 or node._pub.get_subscription_count() < 1) and time.monotonic() < deadline:
        time.sleep(0.01)
    start = time.perf_counter()
    for k in range(n):
        pub.publish(frames[k % len(frames)])
    last, last_count = time.perf_counter(), -1
    while time.perf_counter() - last < NAIVE_QUIET_S:
        if len(received) != last_count:
            last, last_count = time.perf_counter(), len(received)
        time.sleep(0.01)
    elapsed = last - start
    stop.set()
    spinner.join()
    executor.shutdown()
    node.destroy_node()
    io.destroy_node()
    return len(received) / elapsed, n - len(received)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=1000, help='frames replayed per run (default 1000)')
    parser.add_argument('--rounds', type=int, default=3, help='harness rounds (median and best printed)')
    parser.add_argument('--transport', choices=sorted(TRANSPORTS), default='udp',
                        help='Fast DDS transport (default udp: what the tests get)')
    parser.add_argument('--distinct', type=int, default=50, help='distinct frames cycled through (memory)')
    args = parser.parse_args()
    domain = claim_ros_domain()
    if args.transport == 'shm':
        os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = 'SHM'
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    print(f'replay bench: {args.frames} VGA rgb8 frames through a relay node, ROS domain {domain}, '
          f'transport {TRANSPORTS[args.transport]}', file=sys.stderr)
    frames = make_frames(args.distinct)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        rates, cpu_ms, lost, identical = bench_harness(frames, args.frames, args.rounds)
        naive_rate, naive_lost = bench_naive(frames, args.frames)
    finally:
        rclpy.try_shutdown()
    load = os.getloadavg()[0]
    total = args.frames * args.rounds
    print(f'transport {TRANSPORTS[args.transport]}, {len(frames[0]) / 1e6:.2f} MB per frame, '
          f'load average {load:.1f} on {os.cpu_count()} cores')
    print(f'harness  replay through relay:   {statistics.median(rates):7.1f} frames/s median, {max(rates):7.1f} best '
          f'of {args.rounds} x {args.frames}; lost {lost}/{total}, sequence identical: {identical}   '
          '(target >= 500 frames/s, 0 lost)')
    print(f'harness  CPU per frame (this process, all threads): {statistics.median(cpu_ms):.2f} ms median')
    print(f'naive    publish loop, depth {NAIVE_DEPTH}: {naive_rate:7.1f} frames/s received, '
          f'lost {naive_lost}/{args.frames} ({100.0 * naive_lost / args.frames:.1f} %)')
    print(f'ratio    harness median / naive received rate: {statistics.median(rates) / naive_rate:.2f}')
    return 0 if lost == 0 and identical else 1


if __name__ == '__main__':
    sys.exit(main())
