"""overlay: burns tracked poses, models, measurements and status into the camera frame.

Each frame is held until every tracker in ``target_topics`` has published its MarkerArray
for that exact stamp (or ``max_wait_ms`` passed), then drawn and republished with the
frame's own stamp, so a viewer never sees a pose on a frame it does not belong to.
"""
import time
from collections import deque

from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from visualization_msgs.msg import MarkerArray

from ar_tracking.errors import ArTrackingError
from ar_tracking.geometry import invert_transform, make_transform, quat_xyzw_to_matrix
from ar_tracking.meshes import load_mesh
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from ar_tracking.nodes.image_input import ImageInput
from ar_tracking.overlay.compose import OverlayFrame, OverlayOptions, compose, relative_measurement
from ar_tracking.overlay.frame_sync import FrameSync
from ar_tracking.overlay.wireframe import build_edge_graph
from ar_tracking.targets import TrackedTarget
from msg_adapters.camera_info import camera_info_to_model
from msg_adapters.errors import MessageError
from msg_adapters.image import array_to_compressed, array_to_image
from msg_adapters.markers import marker_array_stamp_ns, marker_array_to_targets
from msg_adapters.pose import odometry_to_state


class OverlayNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('overlay', **kwargs)
        image_topic = declare(self, 'image_topic', '/camera/image_raw', 'Camera frames to draw on', read_only=True)
        info_topic = declare(self, 'camera_info_topic', '/camera/camera_info', 'Calibration of those frames',
                             read_only=True)
        self.target_topics = declare(self, 'target_topics', ['/markers/targets', '/markerless/objects'],
                                     'MarkerArray topics of the trackers; a frame waits for each of them',
                                     read_only=True)
        fused_topic = declare(self, 'fused_topic', '/fusion/odom',
                              'Fused camera pose (Odometry) shown in the panel; empty to hide', read_only=True)
        max_wait_ms = declare(self, 'max_wait_ms', 200.0, 'How long a frame waits for its trackers',
                              low=0.0, high=5000.0)
        self.jpeg_quality = declare(self, 'jpeg_quality', 90, 'Quality of the compressed overlay', low=1, high=100)
        self.options = OverlayOptions(
            low_light_assist=declare(self, 'low_light_assist', False,
                                     'CLAHE on the camera image (not on the drawing) for dark scenes'),
            axes_length_m=declare(self, 'axes_length_m', 0.05, 'Length of the drawn frame axes', low=0.0, high=10.0),
            show_hidden_edges=declare(self, 'show_hidden_edges', True,
                                      'Draw hidden model edges dashed in amber (else in the model colour)'))
        pairs = declare(self, 'measure_pairs', [''], "Distances to draw: 'target_a:target_b' per entry",
                        read_only=True)
        world_names = declare(self, 'world_targets', [''],
                              'Targets with a known world pose, drawn through the fused camera pose while no '
                              'tracker sees them', read_only=True)
        world_poses = declare(self, 'world_target_poses', [0.0],
                              'x y z qx qy qz qw (world frame) per world target', read_only=True)
        world_sizes = declare(self, 'world_target_sizes_m', [0.0], 'Outline size per world target', read_only=True)
        self.fused_max_age_ns = int(declare(self, 'fused_max_age_ms', 50.0,
                                            'Oldest fused pose used to place a world target', low=0.0,
                                            high=1000.0) * 1e6)
        self.edge_graphs = {}       # (mesh URI, scale) -> EdgeGraph, or the load error
        self.world_targets = world_targets(world_names, world_poses, world_sizes)
        self.pairs = [tuple(p.split(':', 1)) for p in filter(None, pairs)]
        if any(len(p) != 2 for p in self.pairs):
            raise ArTrackingError(f'measure_pairs {pairs!r}: each entry must be target_a:target_b')

        self.camera = None
        self.camera_alert = ''
        self.sync = FrameSync(self.target_topics, max_wait_ns=int(max_wait_ms * 1e6))
        self.fused = deque(maxlen=400)
        self.frame_times = deque(maxlen=30)
        self.latency_ms = 0.0
        self.pub_image = self.create_publisher(Image, '/overlay/image', 10)
        self.pub_compressed = self.create_publisher(CompressedImage, '/overlay/image/compressed', 10)
        self.image_input = ImageInput(self, image_topic, self.on_image, qos_profile_sensor_data)
        self.create_subscription(CameraInfo, info_topic, self.on_camera_info, 10)
        for topic in self.target_topics:
            self.create_subscription(MarkerArray, topic, lambda msg, t=topic: self.on_targets(t, msg), 10)
        if fused_topic:
            self.create_subscription(Odometry, fused_topic, self.on_fused, 50)
        # Releases frames of a live stream whose trackers went silent.
        self.create_timer(0.05, lambda: self.emit(self.sync.expire(self.newest_wall_ns())))

    def newest_wall_ns(self):
        return None if self.sync.newest_ns is None or not self.frame_times else (
            self.sync.newest_ns + time.monotonic_ns() - self.frame_times[-1][1])

    def on_camera_info(self, msg) -> None:
        try:
            self.camera = camera_info_to_model(msg)
        except MessageError as exc:
            self.reject('camera_info', exc)
            self.camera, self.camera_alert = None, f'camera_info refused: {exc}'
            return
        if not self.camera.is_calibrated:
            self.camera, self.camera_alert = None, 'camera_info has K = 0 (uncalibrated)'
        else:
            self.camera_alert = ''

    def on_image(self, stamp_ns: int, frame_id: str, image) -> None:
        self.frame_times.append((stamp_ns, time.monotonic_ns()))
        self.emit(self.sync.add_frame(stamp_ns, image))

    def on_targets(self, topic: str, msg) -> None:
        try:
            targets = marker_array_to_targets(msg)
            stamp_ns = marker_array_stamp_ns(msg)
        except MessageError as exc:
            self.reject('targets', exc)
            return
        if stamp_ns is not None:
            self.emit(self.sync.add_annotation(topic, stamp_ns, targets))

    def on_fused(self, msg) -> None:
        try:
            self.fused.append(odometry_to_state(msg))
        except MessageError as exc:
            self.reject('fused', exc)

    def emit(self, ready_frames) -> None:
        for ready in ready_frames:
            self.publish_overlay(ready)

    def publish_overlay(self, ready) -> None:
        image = ready.frame
        camera = self.camera
        alerts = [self.camera_alert] if self.camera_alert else []
        if camera is not None and (camera.width, camera.height) != (image.shape[1], image.shape[0]):
            alerts.append(f'camera_info is {camera.width}x{camera.height}, image is {image.shape[1]}x{image.shape[0]}')
            self.counts['rejected_size_mismatch'] += 1
            camera = None
        alerts += [f'no targets from {s} for this frame' for s in ready.missing]
        targets = [t for items in ready.annotations.values() for t in items]
        by_name = {t.name: t for t in targets}
        measurements = [m for a, b in self.pairs if a in by_name and b in by_name
                        for m in [relative_measurement(by_name[a], by_name[b])] if m is not None]
        arrival = dict(self.frame_times).get(ready.stamp_ns)
        status = self.status_lines(ready.stamp_ns)
        models = {}
        for t in targets:
            if 'mesh_resource' in t.extra:
                graph = self.edge_graph(t.extra['mesh_resource'], t.extra.get('mesh_scale', 1.0))
                if isinstance(graph, str):
                    alerts.append(graph)
                else:
                    models[t.name] = (graph, t.extra['T_target_model'])
        seen = {t.name for t in targets if t.T_camera_target is not None and t.state != 'lost'}
        fused = self.fused_at(ready.stamp_ns)
        predicted = [] if fused is None else [
            TrackedTarget(name, ready.stamp_ns, invert_transform(fused.pose.T) @ T_world_target, size_m=size,
                          source='fused pose') for name, (T_world_target, size) in self.world_targets.items()
            if name not in seen]
        frame = OverlayFrame(image=image, camera=camera, targets=targets, models=models, predicted=predicted,
                             measurements=measurements, status=status, alerts=alerts)
        drawn = compose(frame, self.options)
        self.pub_image.publish(array_to_image(drawn, 'bgr8', ready.stamp_ns, 'camera_optical_frame'))
        self.pub_compressed.publish(array_to_compressed(drawn, 'jpeg', self.jpeg_quality, stamp_ns=ready.stamp_ns,
                                                        frame_id='camera_optical_frame'))
        if arrival is not None:
            self.latency_ms = (time.monotonic_ns() - arrival) * 1e-6
        self.counts['overlays'] += 1

    def edge_graph(self, uri: str, scale: float):
        """The wireframe of a tracker's mesh, loaded once; a mesh that fails is reported on every frame."""
        key = (uri, scale)
        if key not in self.edge_graphs:
            try:
                mesh = load_mesh(uri.removeprefix('file://'), scale=scale)
                self.edge_graphs[key] = build_edge_graph(mesh.vertices, mesh.faces)
            except (ArTrackingError, OSError) as exc:
                self.reject('mesh', exc)
                self.edge_graphs[key] = f'mesh {uri}: {exc}'
        return self.edge_graphs[key]

    def fused_at(self, stamp_ns: int):
        """The newest fused state at or before the frame, if recent enough to place things with."""
        for state in reversed(self.fused):
            if state.pose.stamp_ns <= stamp_ns:
                return state if stamp_ns - state.pose.stamp_ns <= self.fused_max_age_ns else None
        return None

    def status_lines(self, stamp_ns: int) -> list:
        lines = []
        fused = self.fused_at(stamp_ns)
        if fused is not None:
            p = fused.pose.T[:3, 3] * 1000.0
            lines.append(f'fused camera  x {p[0]:8.1f}  y {p[1]:8.1f}  z {p[2]:8.1f} mm  ({fused.pose.frame_id})')
        if len(self.frame_times) > 1:
            span_s = (self.frame_times[-1][0] - self.frame_times[0][0]) * 1e-9
            if span_s > 0:
                lines.append(f'{(len(self.frame_times) - 1) / span_s:5.1f} fps   overlay latency {self.latency_ms:5.1f} ms')
        return lines

    def diagnostic_values(self) -> dict:
        return {**{f'sync_{k}': v for k, v in self.sync.counts.items()}, 'latency_ms': round(self.latency_ms, 2)}


def world_targets(names, poses, sizes) -> dict:
    """name -> (T_world_target, size_m) from the flat parameter lists."""
    names = [n for n in names if n]
    if not names:
        return {}
    if len(poses) != 7 * len(names) or len(sizes) != len(names):
        raise ArTrackingError(f'world_targets: {len(names)} names need {7 * len(names)} numbers in '
                              f'world_target_poses and {len(names)} in world_target_sizes_m, got {len(poses)} '
                              f'and {len(sizes)}')
    out = {}
    for k, name in enumerate(names):
        x, y, z, qx, qy, qz, qw = poses[7 * k:7 * k + 7]
        out[name] = (make_transform(quat_xyzw_to_matrix([qx, qy, qz, qw]), [x, y, z]), float(sizes[k]))
    return out


def main(args=None) -> int:
    return run_node(OverlayNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
