"""Overlay: drawing time per frame, and latency from image publication to overlay publication.

- draw: compose() on 640x480 demo frames with two marker targets, a fused-pose target and the
  4876-triangle CAD tool with hidden-line removal (target: at most 5 ms);
- one process: the marker tracker and the overlay on one executor, fed by the replay harness;
  latency = image published -> its overlay received (target: p95 at most 30 ms);
- separate processes: `ar-tracking launch --processes` runs marker_tracker and overlay, this
  process publishes the frames at the camera rate and receives the overlays (target: p95 at
  most 45 ms).
Drawing runs with OpenCV on one thread, as the other single-core figures here: its calls are
small (a label, a 50-pixel z-buffer), and on a shared 2-core machine a thread pool only adds
wake-ups to them.
"""
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ar_tracking.testing.ros_domain import claim_ros_domain

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'bags' / 'scenarios' / 'demo.yaml'
FRAMES = 90


def scene_frames():
    from ar_tracking.sim import Scenario, render_frame
    scenario = Scenario.from_yaml(SCENARIO)
    stamps = scenario.frame_times_ns()[:FRAMES]
    rng = np.random.default_rng(0)
    return scenario, [(int(t), render_frame(scenario, int(t), rng)) for t in stamps]


def cylinder_500():
    """A closed 500-triangle model of the tool's size (a cylinder of 125 sections), where the tool is."""
    import trimesh
    body = trimesh.creation.cylinder(radius=0.02, height=0.12, sections=125)
    return body.vertices, body.faces


def bench_draw(scenario, frames, model) -> list:
    """compose() per frame; ``model`` (vertices, faces) drawn as the tool's wireframe, or None."""
    from ar_tracking.overlay.compose import OverlayFrame, compose
    from ar_tracking.overlay.wireframe import build_edge_graph
    from ar_tracking.targets import TrackedTarget
    models = {} if model is None else {'tool': (build_edge_graph(*model), np.eye(4))}
    times = []
    for t, image in frames:
        targets = [TrackedTarget('marker7', t, scenario.T_camera_object('marker7', t), size_m=0.1),
                   TrackedTarget('map', t, scenario.T_camera_object('map', t), size_m=0.18),
                   TrackedTarget('tool', t, scenario.T_camera_object('tool', t), score=0.93)]
        predicted = [TrackedTarget('marker7', t, scenario.T_camera_object('marker7', t), size_m=0.1,
                                   source='fused pose')]
        frame = OverlayFrame(image=image, camera=scenario.camera_model, targets=targets, predicted=predicted,
                             models=models, status=['fused camera ...', '15.0 fps'])
        start = time.perf_counter()
        compose(frame)
        times.append((time.perf_counter() - start) * 1e3)
    return times


def messages(scenario, frames):
    from msg_adapters.camera_info import model_to_camera_info
    from msg_adapters.image import array_to_compressed
    for t, image in frames:
        yield t, model_to_camera_info(scenario.camera_model, t, 'camera_optical_frame'), \
            array_to_compressed(image, 'jpeg', 90, stamp_ns=t, frame_id='camera_optical_frame')


def tracker_and_overlay_args(overlay_name='overlay'):
    return {'marker_tracker': ['-p', 'dictionary:=DICT_4X4_50', '-p', 'image_transport:=compressed',
                               '-p', "marker_ids:='7'"],
            overlay_name: ['-p', 'image_transport:=compressed', '-p', "target_topics:=['/markers/targets']",
                           '-p', "fused_topic:=''"]}


def bench_one_process(scenario, frames) -> list:
    import rclpy
    from ar_tracking.demo.run import _Collector
    from ar_tracking.nodes.marker_tracker import MarkerTrackerNode
    from ar_tracking.nodes.overlay import OverlayNode
    from ar_tracking.testing.replay import Replay
    from msg_adapters.time import header_fields
    rclpy.init()
    args = tracker_and_overlay_args()
    nodes = [MarkerTrackerNode(cli_args=['--ros-args', *args['marker_tracker']]),
             OverlayNode(cli_args=['--ros-args', *args['overlay']])]
    sink = {'/overlay/image/compressed': []}
    collector = _Collector({'/overlay/image/compressed': 'sensor_msgs/msg/CompressedImage'}, sink,
                           rclpy.get_default_context())
    published = {}
    with Replay(nodes + [collector]) as replay:
        for t, info, image in messages(scenario, frames):
            replay.publish('/camera/camera_info', info)
            published[t] = time.perf_counter_ns()
            replay.publish('/camera/image_raw/compressed', image)
    latencies = [(arrived - published[header_fields(msg)[0]]) * 1e-6 for arrived, msg in sink['/overlay/image/compressed']]
    for node in nodes + [collector]:
        node.destroy_node()
    rclpy.shutdown()
    return latencies


def bench_processes(scenario, frames) -> list:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import CameraInfo, CompressedImage
    from msg_adapters.time import header_fields
    graph = Path(tempfile.mkdtemp()) / 'graph.yaml'
    graph.write_text(
        'nodes:\n'
        '  - executable: marker_tracker\n    parameters: {dictionary: DICT_4X4_50, image_transport: compressed, '
        "marker_ids: '7'}\n"
        "  - executable: overlay\n    parameters: {image_transport: compressed, target_topics: ['/markers/targets'], "
        "fused_topic: ''}\n")
    launcher = subprocess.Popen([str(Path(sys.executable).parent / 'ar-tracking'), 'launch', str(graph), '--processes'],
                                stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node('bench_camera')
    info_pub = node.create_publisher(CameraInfo, '/camera/camera_info', 10)
    image_pub = node.create_publisher(CompressedImage, '/camera/image_raw/compressed', 10)
    arrivals = {}
    node.create_subscription(CompressedImage, '/overlay/image/compressed',
                             lambda m: arrivals.setdefault(header_fields(m)[0], time.perf_counter_ns()), 10)
    deadline = time.monotonic() + 30
    while (image_pub.get_subscription_count() < 2 or info_pub.get_subscription_count() < 2) \
            and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    published = {}
    period = 1 / scenario.imaging.rate_hz
    for t, info, image in messages(scenario, frames):
        info_pub.publish(info)
        published[t] = time.perf_counter_ns()
        image_pub.publish(image)
        until = time.monotonic() + period
        while time.monotonic() < until:
            rclpy.spin_once(node, timeout_sec=max(until - time.monotonic(), 0))
    until = time.monotonic() + 1.0
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
    launcher.send_signal(2)
    launcher.wait(timeout=20)
    node.destroy_node()
    rclpy.shutdown()
    return [(arrivals[t] - published[t]) * 1e-6 for t in published if t in arrivals], len(published)


def stats(values) -> str:
    values = sorted(values)
    p95 = values[int(0.95 * (len(values) - 1))]
    return f'median {statistics.median(values):.2f} ms, p95 {p95:.2f} ms over {len(values)}'


def main():
    import cv2
    claim_ros_domain()
    cv2.setNumThreads(1)
    scenario, frames = scene_frames()
    tool = scenario.object('tool').mesh
    for label, model in (('no CAD model', None), ('a 500-triangle CAD model', cylinder_500()),
                         (f'CAD tool, {len(tool.faces)} triangles', (tool.vertices, tool.faces))):
        print(f'overlay draw, 2 markers + 1 fused-pose target + {label}: '
              f'{stats(bench_draw(scenario, frames, model))}   target <= 5 ms')
    print(f'latency, marker_tracker + overlay in one process: {stats(bench_one_process(scenario, frames))}   '
          f'target p95 <= 30 ms')
    latencies, sent = bench_processes(scenario, frames)
    print(f'latency, marker_tracker and overlay in separate processes: {stats(latencies)} '
          f'({sent - len(latencies)} of {sent} frames not received)   target p95 <= 45 ms')


if __name__ == '__main__':
    main()
