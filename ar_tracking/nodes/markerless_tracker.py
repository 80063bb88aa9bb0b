"""markerless_tracker: CAD models and planar templates tracked by their edges, without markers.

Subscribes ``camera/image_raw`` (or ``.../compressed``, parameter image_transport) and
``camera/camera_info``, matched by stamp. Publishes per object ``markerless/<object>/pose``
(PoseWithCovarianceStamped at the reference point, camera optical frame; nothing while the
object is not tracked), ``markerless/<object>/distance`` (Float64, reference point to camera,
m), ``markerless/objects`` (MarkerArray, every frame, every object: score, state and the CAD
mesh at the model file's frame; DELETE while not tracked), per pair of objects
``markerless/<a>__<b>/distance`` (Float64, m) and ``markerless/<a>__<b>/relative_pose``
(PoseStamped of b's reference frame in a's), optionally ``markerless/debug_image``, and the
score and state of every object in /diagnostics.
"""
import itertools
from pathlib import Path

import cv2
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

from ar_tracking.errors import ArTrackingError
from ar_tracking.markerless.detect import (DETECT_MAX_FALSE_ALARM, DETECT_MIN_SCORE, Detector, PoseRange,
                                           search_effort, train)
from ar_tracking.markerless.model import ModelError, load_model
from ar_tracking.markerless.tracker import (ACCELERATION_SIGMA_DEG, ACCELERATION_SIGMA_M, MAX_FALSE_ALARM,
                                            MIN_SCORE, MOTION_SIGMA_DEG, MOTION_SIGMA_M, TURN_CHECK_EVERY_N_FRAMES,
                                            MultiTracker, ObjectTracker, distance_from_camera_m, measure_pair)
from ar_tracking.nodes.common import DiagnosedNode, declare, run_node
from ar_tracking.nodes.image_input import ImageInput
from ar_tracking.sync.stamp_sync import StampSynchronizer
from ar_tracking.targets import TrackedTarget
from msg_adapters.camera_info import camera_info_to_model
from msg_adapters.errors import MessageError
from msg_adapters.std import float_to_float64
from msg_adapters.image import array_to_image
from msg_adapters.markers import targets_to_marker_array
from msg_adapters.pose import StampedPose, pose_to_pose_stamped, pose_to_pose_with_covariance
from msg_adapters.time import header_fields


class MarkerlessTrackerNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('markerless_tracker', **kwargs)
        files = declare(self, 'model_files', [''], 'Model files: STL, OBJ, PLY, OFF, DXF, .cao, or an image '
                        '(planar template)', read_only=True)
        names = declare(self, 'model_names', [''], 'One name per model file (default: the file stem)',
                        read_only=True)
        units = declare(self, 'units', '', 'Unit of the CAD coordinates: m, cm, mm, in, ft (required for a CAD '
                        'model: a unit-less number is the commonest way to be off by 1000)', read_only=True)
        scale = declare(self, 'scale', 1.0, 'Extra scale factor of the CAD coordinates', low=1e-6, high=1e6,
                        read_only=True)
        width = declare(self, 'template_width_m', 0.0, 'Physical width of a planar template image, m',
                        low=0.0, high=100.0, read_only=True)
        self.min_score = declare(self, 'min_score', MIN_SCORE, 'Score under which an object is re-detected',
                                 low=0.0, high=1.0, read_only=True)
        self.detect_min_score = declare(self, 'detect_min_score', DETECT_MIN_SCORE, 'Score a detection must reach '
                                        'to be believed (stricter than min_score: no prior backs it)', low=0.0,
                                        high=1.0, read_only=True)
        self.max_false_alarm = declare(self, 'max_false_alarm', MAX_FALSE_ALARM, 'Largest probability that the '
                                       'clutter around a tracked pose matches as many of its edge samples by chance '
                                       'for the track to be kept', low=0.0, high=1.0, read_only=True)
        self.detect_max_false_alarm = declare(self, 'detect_max_false_alarm', DETECT_MAX_FALSE_ALARM, 'The same for '
                                              'a detection to be believed', low=0.0, high=1.0, read_only=True)
        self.turn_check_every = declare(self, 'turn_check_every_n_frames', TURN_CHECK_EVERY_N_FRAMES, 'Once in this '
                                        'many tracked frames, if its turn about the line of sight is uncertain, try '
                                        'the pose turned +-25 deg about it and keep that if far less likely by '
                                        'chance (0: never)', low=0, high=100000,
                                        read_only=True)
        self.detect_effort = declare(self, 'detect_effort', 'fast', 'Detection effort: fast (0.3 s over the '
                                     'default range) or thorough (about twice the candidates, checked more finely)',
                                     read_only=True)
        self.detect_every = declare(self, 'detect_every_n_frames', 20, 'While an object is not tracked, run '
                                    'detection on one frame in this many (the others report at once)', low=1,
                                    high=1000, read_only=True)
        self.detect_budget = declare(self, 'detect_budget', 0, 'Candidates a detection attempt refines; the next '
                                     'attempt goes on with the rest (0: all at once)', low=0, high=1000,
                                     read_only=True) or None
        self.motion_sigma_m = declare(self, 'motion_sigma_m', MOTION_SIGMA_M, 'Tracking prior: motion of an '
                                      'object\'s reference point from one frame to the next (one sigma) before its '
                                      'velocity is known, m', low=1e-5, high=10.0, read_only=True)
        self.motion_sigma_deg = declare(self, 'motion_sigma_deg', MOTION_SIGMA_DEG, 'Tracking prior: rotation of an '
                                        'object from one frame to the next (one sigma) before its velocity is known, '
                                        'deg', low=0.01, high=180.0, read_only=True)
        self.acceleration_sigma_m = declare(self, 'acceleration_sigma_m', ACCELERATION_SIGMA_M, 'Tracking prior: '
                                            'change of the reference point\'s motion per frame from one frame to the '
                                            'next (one sigma), m', low=1e-6, high=10.0, read_only=True)
        self.acceleration_sigma_deg = declare(self, 'acceleration_sigma_deg', ACCELERATION_SIGMA_DEG, 'Tracking '
                                              'prior: change of the rotation per frame from one frame to the next '
                                              '(one sigma), deg', low=0.001, high=180.0, read_only=True)
        default = PoseRange()

        def range_parameter(name: str, description: str) -> tuple:
            return tuple(declare(self, name, [float(v) for v in getattr(default, name)], description, read_only=True))

        self.pose_range = PoseRange(
            longitude_deg=range_parameter('longitude_deg', 'Detection: longitude range, deg'),
            latitude_deg=range_parameter('latitude_deg', 'Detection: latitude range, deg'),
            roll_deg=range_parameter('roll_deg', 'Detection: camera roll range, deg'),
            distance_m=range_parameter('distance_m', 'Detection: distance range, m'),
            reference_rpy_deg=range_parameter('reference_rpy_deg', 'Detection: orientation of the model at the '
                                              'range centre, deg'),
            view_step_deg=declare(self, 'view_step_deg', default.view_step_deg, 'Detection: view step, deg',
                                  low=1.0, high=90.0, read_only=True))
        self.cache_dir = declare(self, 'cache_dir', '', 'Folder of trained views (empty: no cache)',
                                 read_only=True) or None
        slop_ms = declare(self, 'sync_slop_ms', 0.0, 'Max stamp difference image-camera_info (0: identical)',
                          low=0.0, high=1000.0, read_only=True)
        wait_ms = declare(self, 'sync_max_wait_ms', 200.0, 'How long a frame waits for its camera_info', low=0.0,
                          high=10000.0, read_only=True)
        self.publish_debug = declare(self, 'publish_debug_image', False, 'Publish markerless/debug_image')
        self.pose_range.validate()
        # Here, not when camera_info first comes and the detectors are trained.
        search_effort(self.detect_effort, 'parameter detect_effort')
        files = [f for f in files if f]
        if not files:
            raise ModelError('parameter model_files is empty: give at least one model file')
        names = [n for n in names if n] or [None] * len(files)
        if len(names) != len(files):
            raise ModelError(f'model_names has {len(names)} entries for {len(files)} model_files')
        self.models = [load_model(f, units=units, scale=scale, name=n, template_width_m=width)
                       for f, n in zip(files, names)]
        # The overlay draws the CAD wireframe and the demo evaluates the model file's frame from these.
        self._mesh_extra = [{} if m.planar else {'mesh_resource': Path(m.path).resolve().as_uri(),
                                                 'T_target_model': m.T_reference_model, 'mesh_scale': m.file_scale_m}
                            for m in self.models]
        self.tracker = None
        self._configuration_error = None
        self._camera = None
        self.states = []
        self.sync = StampSynchronizer(('image', 'info'), slop_ns=int(slop_ms * 1e6), max_wait_ns=int(wait_ms * 1e6))
        self._pubs = {}
        self._objects_pub = self.create_publisher(MarkerArray, 'markerless/objects', 10)
        self._debug_pub = self.create_publisher(Image, 'markerless/debug_image', 2)
        self.image_input = ImageInput(self, 'camera/image_raw', self._on_image)
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_camera_info, 10)

    def _on_camera_info(self, msg) -> None:
        stamp_ns, _ = header_fields(msg)
        try:
            camera = camera_info_to_model(msg).validate()
        except (MessageError, ArTrackingError) as exc:
            self.reject('camera_info', exc)
            return
        self._process(self.sync.add('info', stamp_ns, camera))

    def _on_image(self, stamp_ns: int, frame_id: str, image) -> None:
        self._process(self.sync.add('image', stamp_ns, (stamp_ns, frame_id, image)))

    def _ensure_tracker(self, camera) -> bool:
        """Train (or load from the cache) once per camera model. A camera the configuration cannot serve (a
        pose range in which the model is too small or too large to see) is not trained for again until
        camera_info changes: each of its frames is rejected with the same reason."""
        if self._camera is None or camera.width != self._camera.width or (camera.K != self._camera.K).any():
            self._camera, self.tracker = camera, None
            try:
                self.tracker = self._trained(camera)
            except ArTrackingError as exc:
                self._configuration_error = exc
        if self.tracker is None:
            self.reject('configuration', self._configuration_error)
            return False
        return True

    def _trained(self, camera) -> MultiTracker:
        """The models' trackers for this camera, each with its detector trained over the pose range."""
        detectors = [Detector(m, camera, train(m, camera, self.pose_range, self.cache_dir, progress=False),
                              self.detect_min_score, effort=self.detect_effort,
                              max_false_alarm=self.detect_max_false_alarm) for m in self.models]
        return MultiTracker([ObjectTracker(m, camera, detector, self.min_score, max_false_alarm=self.max_false_alarm,
                                           turn_check_every_n_frames=self.turn_check_every,
                                           detect_every_n_frames=self.detect_every, detect_budget=self.detect_budget,
                                           motion_sigma_m=self.motion_sigma_m, motion_sigma_deg=self.motion_sigma_deg,
                                           acceleration_sigma_m=self.acceleration_sigma_m,
                                           acceleration_sigma_deg=self.acceleration_sigma_deg)
                             for m, detector in zip(self.models, detectors)])

    def _process(self, matched: list) -> None:
        for item in matched:
            stamp_ns, frame_id, image = item['image']
            if not self._ensure_tracker(item['info']):
                continue
            if image.shape[:2] != (self._camera.height, self._camera.width):
                self.reject('image', f'image {image.shape[1]}x{image.shape[0]} does not match camera_info '
                                     f'{self._camera.width}x{self._camera.height}')
                continue
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
            self.states = self.tracker.update(gray)
            self.counts['frames'] += 1
            self._publish(stamp_ns, frame_id, image)

    def _pub(self, msg_type, topic: str):
        if topic not in self._pubs:
            self._pubs[topic] = self.create_publisher(msg_type, topic, 10)
        return self._pubs[topic]

    def _publish(self, stamp_ns: int, frame_id: str, image) -> None:
        targets = []
        for k, state in enumerate(self.states):
            self.counts[f'{state.name}_{state.state}'] += 1
            T = state.T_camera_reference
            targets.append(TrackedTarget(state.name, stamp_ns, T, state.covariance, target_id=k,
                                         size_m=self.models[k].size_m, score=state.score, state=state.state,
                                         source='markerless', extra=self._mesh_extra[k]))
            if T is None:
                continue
            self._pub(PoseWithCovarianceStamped, f'markerless/{state.name}/pose').publish(
                pose_to_pose_with_covariance(StampedPose(stamp_ns, frame_id, T, state.covariance)))
            self._pub(Float64, f'markerless/{state.name}/distance').publish(
                float_to_float64(distance_from_camera_m(state)))
        for a, b in itertools.combinations(self.states, 2):
            pair = measure_pair(a, b)
            if pair is None:
                continue
            self._pub(Float64, f'markerless/{a.name}__{b.name}/distance').publish(
                float_to_float64(pair.distance_m))
            self._pub(PoseStamped, f'markerless/{a.name}__{b.name}/relative_pose').publish(
                pose_to_pose_stamped(StampedPose(stamp_ns, a.name, pair.T_a_b)))
        self._objects_pub.publish(targets_to_marker_array(targets, stamp_ns, frame_id))
        if self.publish_debug and self._debug_pub.get_subscription_count() > 0:
            from ar_tracking.markerless.draw import draw_states
            picture = draw_states(image, self.states, self.models, self._camera)
            self._debug_pub.publish(array_to_image(picture, 'bgr8', stamp_ns, frame_id))

    def diagnostic_values(self) -> dict:
        values = {}
        if self.tracker is not None:
            for tracker in self.tracker.trackers:
                values[f'{tracker.model.name}/detection_attempts'] = tracker.detection_attempts
        for state in self.states:
            values[f'{state.name}/state'] = state.state
            values[f'{state.name}/score'] = round(state.score, 4)
        return values


def main(args=None) -> int:
    return run_node(MarkerlessTrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
