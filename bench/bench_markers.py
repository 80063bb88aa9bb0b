"""Marker tracker throughput: the node over real DDS vs a bare cv2.aruco loop, same frames, same run.

640x480 rendered frames with 1 and with 20 markers (DICT_4X4_50, aruco backend, subpix).
Bare loop: ArucoDetector.detectMarkers, then per marker solvePnPGeneric(IPPE_SQUARE) and
solvePnPRefineLM: the same job through bare library calls. Figures are medians per frame:
  core_ms           MarkerTracker.process (detection, disambiguation, refinement, covariance);
  node_ms           time inside the node's image callback (sync, core, building and publishing
                    the pose messages), measured around the subscription callback, with only the
                    pose topics subscribed;
  node+targets_ms   the same with markers/targets (MarkerArray) subscribed too: the node builds
                    that message only for a subscriber;
  end_to_end_ms     wall time of publish -> node -> outputs taken (adds the DDS transport of a
                    300 kB image and the replay harness), pose topics only.
Single-core figures: OpenCV is limited to one thread. The machine is shared: every figure is
the smallest of ROUNDS medians, the rounds interleaving bare loop, core and node, so that a
burst of load elsewhere does not land on one side of a ratio only.
"""
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(37 + os.getpid() % 60))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from tqdm import tqdm  # noqa: E402

from ar_tracking.camera.model import CameraModel  # noqa: E402
from ar_tracking.geometry.transforms import make_transform, matrix_from_rpy  # noqa: E402
from ar_tracking.markers.dictionaries import get_dictionary  # noqa: E402
from ar_tracking.markers.pose import square_corners  # noqa: E402
from ar_tracking.render.markers import MarkerRenderer, PlacedMarker  # noqa: E402
from ar_tracking.markers.tracker import MarkerTracker, TrackerConfig  # noqa: E402
from ar_tracking.testing.replay import Replay  # noqa: E402
from msg_adapters.camera_info import model_to_camera_info  # noqa: E402
from msg_adapters.image import array_to_image  # noqa: E402

FRAMES = 150
ROUNDS = 3
SIZE_M = 0.08
CAMERA = CameraModel.from_intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)


def render(count: int) -> list:
    dictionary = get_dictionary('DICT_4X4_50')
    synthetic = MarkerRenderer(CAMERA, supersample=1)
    rng = np.random.default_rng(0)
    cols = 5 if count > 1 else 1
    out = []
    for k in tqdm(range(30), desc=f'render {count} marker(s)', file=sys.stderr):
        markers = []
        for i in range(count):
            r, c = divmod(i, cols)
            xy = [0.0, 0.0] if count == 1 else [(c - 2) * 0.13, (r - 1.5) * 0.13]
            T = make_transform(matrix_from_rpy(np.pi + 0.2 * np.sin(0.1 * k + i), 0.2, 0.05 * k),
                               [xy[0] + 0.002 * k, xy[1], 0.9])
            markers.append(PlacedMarker(i, SIZE_M, T))
        out.append(synthetic.render(dictionary, markers, noise_sigma=2.0, rng=rng))
    return [out[k % len(out)] for k in range(FRAMES)]


def bare_loop(frames) -> float:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    obj = square_corners(SIZE_M)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1e-8)
    times = []
    for gray in frames:
        start = time.perf_counter()
        corners, ids, _ = detector.detectMarkers(gray)
        for c in corners:
            pixels = c.reshape(4, 2).astype(np.float64)
            _, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, pixels, CAMERA.K, CAMERA.D, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            cv2.solvePnPRefineLM(obj, pixels, CAMERA.K, CAMERA.D, rvecs[0], tvecs[0], criteria=criteria)
        times.append(time.perf_counter() - start)
    return median_ms(times)


def median_ms(times) -> float:
    # The median per frame: the machine is shared, and a preempted frame says nothing about the code.
    return float(np.median(times) * 1e3)


def core_loop(frames) -> float:
    tracker = MarkerTracker(TrackerConfig(dictionary='DICT_4X4_50', default_size_m=SIZE_M))
    times = []
    for k, gray in enumerate(frames):
        start = time.perf_counter()
        tracker.process(gray, CAMERA, 1_000_000 * (k + 1))
        times.append(time.perf_counter() - start)
    return median_ms(times)


def node_run(frames, count, with_targets: bool) -> tuple[float, float]:
    from ar_tracking.nodes.marker_tracker import MarkerTrackerNode
    node = MarkerTrackerNode(parameter_overrides=[Parameter('dictionary', value='DICT_4X4_50'),
                                                  Parameter('default_size_m', value=SIZE_M)])
    callback_s = []
    sub = node.image_input.subscription
    inner = sub.callback

    def timed(msg):
        t0 = time.perf_counter()
        inner(msg)
        callback_s.append(time.perf_counter() - t0)
    sub.callback = timed
    outputs = {f'/markers/marker_{i}/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped' for i in range(count)}
    if with_targets:
        outputs['/markers/targets'] = 'visualization_msgs/msg/MarkerArray'
    with Replay([node], outputs) as replay:
        messages = [(model_to_camera_info(CAMERA, 1_000_000 * (k + 1), 'cam'),
                     array_to_image(gray, 'mono8', 1_000_000 * (k + 1), 'cam')) for k, gray in enumerate(frames)]
        image_s = []
        for info, image in tqdm(messages, desc=f'node {count} marker(s)', file=sys.stderr, leave=False):
            replay.publish('/camera/camera_info', info)
            t0 = time.perf_counter()
            replay.publish('/camera/image_raw', image)
            image_s.append(time.perf_counter() - t0)
        poses = sum(len(v) for k, v in replay.outputs.items() if k.endswith('/pose'))
    node.destroy_node()
    if poses < 0.95 * count * len(frames):
        raise SystemExit(f'node published {poses} poses for {count} x {len(frames)}: frames were lost')
    return median_ms(callback_s), median_ms(image_s)


def main() -> int:
    cv2.setNumThreads(1)
    rclpy.init()
    try:
        print(f'{"markers":>7} {"bare_ms":>8} {"core_ms":>8} {"node_ms":>8} {"ratio":>6} {"node+targets_ms":>15} '
              f'{"ratio":>6} {"end_to_end_ms":>13} {"node_fps":>8}')
        for count in (1, 20):
            frames = render(count)
            bare_loop(frames[:10])  # warm-up
            rounds = []
            for _ in tqdm(range(ROUNDS), desc=f'rounds {count} marker(s)', file=sys.stderr, leave=False):
                rounds.append((bare_loop(frames), core_loop(frames), *node_run(frames, count, with_targets=False),
                               node_run(frames, count, with_targets=True)[0]))
            bare_ms, core_ms, node_ms, end_to_end_ms, targets_ms = np.min(rounds, axis=0)
            print(f'{count:>7} {bare_ms:8.3f} {core_ms:8.3f} {node_ms:8.3f} {node_ms / bare_ms:6.2f} '
                  f'{targets_ms:15.3f} '
                  f'{targets_ms / bare_ms:6.2f} {end_to_end_ms:13.3f} {1e3 / node_ms:8.1f}')
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
