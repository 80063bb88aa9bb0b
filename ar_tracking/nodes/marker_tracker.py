"""marker_tracker: square coded markers, marker maps and tangible tools from camera frames.

Subscribes ``camera/image_raw`` (or ``.../compressed``, parameter image_transport) and
``camera/camera_info``, matched by stamp. Publishes per target ``markers/<target>/pose``
(PoseWithCovarianceStamped in the camera optical frame), ``markers/targets`` (MarkerArray),
per measuring pair ``markers/tools/<pair>/distance`` (Float64) and
``markers/tools/<pair>/relative_pose`` (PoseStamped in the 'from' target's frame), per tool
``markers/tools/<tool>/active`` (Bool), optionally ``markers/debug_image``, and /diagnostics.
"""
import time
from collections import deque

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Bool, Float64
from visualization_msgs.msg import MarkerArray

from ar_tracking.errors import ArTrackingError
from ar_tracking.markers import MarkerConfigError
from ar_tracking.markers.dictionaries import resolve_dictionary
from ar_tracking.markers.draw import draw_frame
from ar_tracking.markers.maps import TargetsConfig, load_targets_yaml
from ar_tracking.markers.tracker import MarkerInputError, MarkerTracker, TrackerConfig
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from ar_tracking.nodes.image_input import ImageInput
from ar_tracking.sync.stamp_sync import StampSynchronizer
from msg_adapters.camera_info import CameraInfoReader
from msg_adapters.errors import MessageError
from msg_adapters.image import array_to_image
from msg_adapters.markers import targets_to_marker_array
from msg_adapters.pose import StampedPose, pose_to_pose_stamped, pose_with_covariance_to_cdr
from msg_adapters.std import bool_to_msg, float_to_float64
from msg_adapters.time import header_fields

RATE_WINDOW = 30
# The edge-line corner model (pose.EdgeLineNoise, fitted per camera with pose.fit_corner_noise):
# where set, it replaces the edge fits' own covariance; all four 0: off.
EDGE_LINE_PARAMETERS = (
    ('edge_offset_sigma_px', 'Edge-line corner model: error of each edge line across itself (px)'),
    ('edge_offset_aligned_px', 'Edge-line corner model: the part of that error for an edge along the pixel grid (px)'),
    ('edge_end_sigma_px', 'Edge-line corner model: error of the difference of each edge\'s two ends (px)'),
    ('edge_end_aligned_px', 'Edge-line corner model: the part of that error for an edge along the pixel grid (px)'),
)


def parse_ids(text: str) -> tuple:
    try:
        return tuple(int(x) for x in text.replace(' ', '').split(',') if x)
    except ValueError:
        raise MarkerConfigError(f'parameter marker_ids: {text!r} is not a comma-separated list of ids') from None


def parse_sizes(text: str) -> dict:
    try:
        pairs = [item.split(':') for item in text.replace(' ', '').split(',') if item]
        return {int(i): float(s) for i, s in pairs}
    except ValueError:
        raise MarkerConfigError(f'parameter marker_sizes: {text!r} is not a list like "3:0.05,7:0.2"') from None


class MarkerTrackerNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('marker_tracker', **kwargs)
        d = TrackerConfig()
        config = TrackerConfig(
            dictionary=declare(self, 'dictionary', d.dictionary,
                               'OpenCV dictionary name (DICT_4X4_50 ... DICT_APRILTAG_36h11) or a custom '
                               'dictionary YAML file', read_only=True),
            backend=declare(self, 'backend', d.backend, 'Detector: aruco (cv2.aruco) or apriltag (AprilTag 3)',
                            read_only=True),
            corner_refinement=declare(self, 'corner_refinement', d.corner_refinement,
                                      'aruco corner refinement: subpix, edges (subpix, then edge lines: more '
                                      'accurate), contour, apriltag or none', read_only=True),
            quad_decimate=declare(self, 'quad_decimate', d.quad_decimate, 'apriltag image decimation',
                                  low=1.0, high=8.0, read_only=True),
            default_size_m=declare(self, 'default_size_m', d.default_size_m, 'Side of a marker (black border), m',
                                   low=1e-4, high=100.0, read_only=True),
            sizes_m=parse_sizes(declare(self, 'marker_sizes', '', 'Per-id sizes overriding default_size_m, '
                                        'e.g. "3:0.05,7:0.2"', read_only=True)),
            marker_ids=parse_ids(declare(self, 'marker_ids', '', 'Ids tracked as single markers, e.g. "1,2,5"; '
                                         'empty: every id not in a map', read_only=True)),
            unknown_ids=declare(self, 'unknown_ids', d.unknown_ids,
                                'Markers of no target: ignore (counted) or report (a diagnostic warning)',
                                read_only=True),
            targets_file=declare(self, 'targets_file', '', 'YAML of marker maps, boards, pairs and tools',
                                 read_only=True),
            rectified=declare(self, 'image_is_rectified', d.rectified,
                              'Images are rectified: solve with P and no distortion', read_only=True),
            ambiguity_memory_frames=declare(self, 'ambiguity_memory_frames', d.ambiguity_memory_frames,
                                            'Frames of reprojection evidence deciding between the two IPPE '
                                            'solutions of a lone marker', low=1.0, high=1000.0, read_only=True),
            inlier_threshold_px=declare(self, 'inlier_threshold_px', d.inlier_threshold_px,
                                        'Map RANSAC: max corner error of an inlier marker, px', low=0.1, high=100.0,
                                        read_only=True),
            continuity_timeout_s=declare(self, 'continuity_timeout_s', d.continuity_timeout_s,
                                         'Time without a target after which its IPPE history is forgotten', low=0.0,
                                         high=60.0, read_only=True),
            corner_sigma_px=declare(self, 'corner_sigma_px', d.corner_sigma_px,
                                    'Corner noise of the covariance, px', low=0.001, high=50.0, read_only=True),
            pool_corner_noise=declare(self, 'pool_corner_noise', d.pool_corner_noise,
                                      'Estimate the corner noise from the LM residuals per target', read_only=True),
            corner_shrink_offset_px=declare(self, 'corner_shrink_offset_px', d.corner_shrink_offset_px,
                                            'Inward pull of subpix corners, constant part (px); fitted per '
                                            'camera with CornerShrink.fit, 0: off', low=0.0, high=5.0,
                                            read_only=True),
            corner_shrink_inverse_px2=declare(self, 'corner_shrink_inverse_px2', d.corner_shrink_inverse_px2,
                                              'Inward pull of subpix corners, part over the marker side '
                                              '(px^2)', low=0.0, high=500.0, read_only=True),
            corner_shrink_sigma_px=declare(self, 'corner_shrink_sigma_px', d.corner_shrink_sigma_px,
                                           'What the shrink correction leaves: radial corner error common to '
                                           'a marker, added to the covariance (px)', low=0.0, high=5.0,
                                           read_only=True),
            corner_floor_sigma_px=declare(self, 'corner_floor_sigma_px', d.corner_floor_sigma_px,
                                          'Independent corner error the refinement\'s covariance leaves out, '
                                          'added to every corner (px), 0: off', low=0.0, high=5.0, read_only=True),
            corner_scale_sigma_px=declare(self, 'corner_scale_sigma_px', d.corner_scale_sigma_px,
                                          'Radial corner error common to a marker (a scale error), constant part '
                                          '(px), 0: off', low=0.0, high=5.0, read_only=True),
            corner_scale_inverse_px2=declare(self, 'corner_scale_inverse_px2', d.corner_scale_inverse_px2,
                                             'Radial corner error common to a marker, part over the marker side '
                                             '(px^2), 0: off', low=0.0, high=500.0, read_only=True),
            flow_max_frames=declare(self, 'flow_max_frames', d.flow_max_frames,
                                    'Frames a lost marker is carried by optical flow (0: off)', low=0, high=30,
                                    read_only=True),
            **{name: declare(self, name, getattr(d, name), text, low=0.0, high=5.0, read_only=True)
               for name, text in EDGE_LINE_PARAMETERS},
        )
        slop_ms = declare(self, 'sync_slop_ms', 0.0, 'Max stamp difference image-camera_info (0: identical)',
                          low=0.0, high=1000.0, read_only=True)
        wait_ms = declare(self, 'sync_max_wait_ms', 200.0, 'How long a frame waits for its camera_info', low=0.0,
                          high=10000.0, read_only=True)
        self.publish_debug = declare(self, 'publish_debug_image', False, 'Publish markers/debug_image')
        targets = TargetsConfig()
        if config.targets_file:
            try:
                targets = load_targets_yaml(config.targets_file, resolve_dictionary(config.dictionary))
            except MarkerConfigError as exc:
                # A broken map must not blind the node: it tracks single markers and says why.
                self.reject('targets_file', exc)
        self.tracker = MarkerTracker(config, targets)
        self.sync = StampSynchronizer(('image', 'info'), slop_ns=int(slop_ms * 1e6), max_wait_ns=int(wait_ms * 1e6))
        self._read_camera_info = CameraInfoReader()
        self._sync_dropped = 0
        self._pose_pubs = {}
        self._tool_pubs = {}
        self._targets_pub = self.create_publisher(MarkerArray, 'markers/targets', 10)
        self._debug_pub = self.create_publisher(Image, 'markers/debug_image', 2)
        self._latency_ms = deque(maxlen=RATE_WINDOW)
        self._frame_times = deque(maxlen=RATE_WINDOW)
        self.image_input = ImageInput(self, 'camera/image_raw', self._on_image)
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_camera_info, 10)

    def _on_camera_info(self, msg) -> None:
        stamp_ns, _ = header_fields(msg)
        try:
            model = self._read_camera_info(msg)
        except MessageError as exc:
            self.reject('camera_info', exc)
            return
        self._process(self.sync.add('info', stamp_ns, model))

    def _on_image(self, stamp_ns: int, frame_id: str, image) -> None:
        self._process(self.sync.add('image', stamp_ns, (stamp_ns, frame_id, image, time.perf_counter())))

    def _process(self, matched: list) -> None:
        dropped = self.sync.dropped['image']
        if dropped > self._sync_dropped:
            self.reject('image', f'{dropped - self._sync_dropped} frame(s) without a camera_info of the same stamp '
                                 f'(slop {self.sync.slop_ns / 1e6:g} ms)')
            self._sync_dropped = dropped
        for item in matched:
            stamp_ns, frame_id, image, received = item['image']
            try:
                result = self.tracker.process(image, item['info'], stamp_ns)
            except MarkerInputError as exc:
                self.reject(exc.kind, exc)
                continue
            except ArTrackingError as exc:
                self.reject('image', exc)
                continue
            self._publish(result, stamp_ns, frame_id, image)
            self._latency_ms.append((time.perf_counter() - received) * 1e3)
            self._frame_times.append(time.monotonic())

    def _publish(self, result, stamp_ns: int, frame_id: str, image) -> None:
        self.counts['frames'] += 1
        self.counts['detections'] += len(result.detections)
        self.counts['carried_by_flow'] += sum(d.source == 'flow' for d in result.detections)
        self.counts['outlier_markers'] += sum(len(v) for v in result.outlier_ids.values())
        if result.unknown_ids:
            if self.tracker.config.unknown_ids == 'report':
                self.reject('unknown_id', f'marker ids {result.unknown_ids} belong to no configured target')
            else:
                self.counts['unknown_ids_ignored'] += len(result.unknown_ids)
        if result.duplicate_ids:
            self.reject('duplicate_id', f'marker ids {result.duplicate_ids} seen more than once in one frame: '
                                        'not used (which of them is the target?)')
        for target in result.targets:
            pub = self._pose_pubs.get(target.name)
            if pub is None:
                pub = self._pose_pubs[target.name] = self.create_publisher(
                    PoseWithCovarianceStamped, f'markers/{target.name}/pose', 10)
            pub.publish(pose_with_covariance_to_cdr(StampedPose(stamp_ns, frame_id, target.T_camera_target,
                                                                target.covariance)))
        # Visualization is built only for a subscriber (as image_transport does): it costs more than the poses.
        # It is the complete set of the frame: configured targets without a pose as searching / lost.
        if self._targets_pub.get_subscription_count() > 0:
            self._targets_pub.publish(targets_to_marker_array(result.all_targets, stamp_ns, frame_id))
        for reading in result.pairs:
            self._tool_pub(Float64, reading.name, 'distance').publish(float_to_float64(reading.distance_m))
            pair = next(p for p in self.tracker.targets.pairs if p.name == reading.name)
            self._tool_pub(PoseStamped, reading.name, 'relative_pose').publish(
                pose_to_pose_stamped(StampedPose(stamp_ns, pair.from_target, reading.T_from_to)))
        for name, active in result.tools_active.items():
            self._tool_pub(Bool, name, 'active').publish(bool_to_msg(active))
        if self.publish_debug and self._debug_pub.get_subscription_count() > 0:
            picture = draw_frame(image, result.detections, result.targets, self.tracker.pinhole)
            self._debug_pub.publish(array_to_image(picture, 'bgr8', stamp_ns, frame_id))

    def _tool_pub(self, msg_type, name: str, leaf: str):
        key = (name, leaf)
        if key not in self._tool_pubs:
            self._tool_pubs[key] = self.create_publisher(msg_type, f'markers/tools/{name}/{leaf}', 10)
        return self._tool_pubs[key]

    def diagnostic_values(self) -> dict:
        values = {'images_waiting_for_camera_info': self.sync.pending['image']}
        if self._latency_ms:
            values['latency_ms'] = round(sum(self._latency_ms) / len(self._latency_ms), 3)
        if len(self._frame_times) > 1:
            span = self._frame_times[-1] - self._frame_times[0]
            values['rate_hz'] = round((len(self._frame_times) - 1) / span, 2) if span > 0 else 0.0
        return values


def main(args=None) -> int:
    return run_node(MarkerTrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
