"""camera_capture: frames from a V4L2 device, a video file or an image folder as image_raw + camera_info.

Publishes (node-relative, so a namespace such as `camera` gives /camera/image_raw):
  image_raw (sensor_msgs/Image), camera_info (sensor_msgs/CameraInfo), optionally
  image_raw/compressed (JPEG, image_transport's name), image_rect (rectified with the
  calibration) and image_hil (HIL downstream compensation);
serves set_camera_info (sensor_msgs/srv/SetCameraInfo), which writes the calibration YAML.
Stamps are acquisition times (the ROS clock when the frame was read).
"""
import cv2
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.srv import SetCameraInfo

from ar_tracking.calibration.hil import HilModel
from ar_tracking.camera.camera_info_url import resolve_camera_info_url
from ar_tracking.camera.capture import ENCODINGS, SOURCE_KINDS, Capture, CaptureError, convert_frame, make_source
from ar_tracking.camera.model import CameraModel, CameraModelError, load_camera_yaml, save_camera_yaml
from ar_tracking.nodes.common import BAD_INPUT_LOG_PERIOD_S, DiagnosedNode, declare, run_node
from msg_adapters.camera_info import camera_info_to_model, model_to_camera_info, fill_set_camera_info_response
from msg_adapters.errors import MessageError
from msg_adapters.factory import rclpy_class
from msg_adapters.image import array_to_compressed, array_to_image


class CameraCaptureNode(DiagnosedNode):

    def __init__(self, **kwargs):
        super().__init__('camera_capture', **kwargs)
        source = declare(self, 'source', '', 'Device index or /dev/videoN, video file, image folder or glob',
                         read_only=True)
        kind = declare(self, 'source_kind', 'auto', f'One of {", ".join(SOURCE_KINDS)}', read_only=True)
        fps = declare(self, 'fps', 30.0, 'Requested frame rate (device setting and publish timer)',
                      low=0.1, high=1000.0, read_only=True)
        width = declare(self, 'width', 0, 'Device frame width, 0 keeps the driver default', low=0, high=16384,
                        read_only=True)
        height = declare(self, 'height', 0, 'Device frame height, 0 keeps the driver default', low=0, high=16384,
                         read_only=True)
        pixel_format = declare(self, 'pixel_format', '', 'Device FourCC such as MJPG or YUYV, empty: default',
                               read_only=True)
        loop = declare(self, 'loop', False, 'Restart a video file or image folder at its end', read_only=True)
        self.encoding = declare(self, 'encoding', 'bgr8', f'Published encoding: {", ".join(ENCODINGS)}',
                                read_only=True)
        self.frame_id = declare(self, 'frame_id', 'camera_optical_frame', 'Optical frame (REP 103: x right, '
                                'y down, z forward)', read_only=True)
        self.camera_name = declare(self, 'camera_name', 'camera', 'Name written into the calibration YAML',
                                   read_only=True)
        url = declare(self, 'camera_info_url', '', 'file:// or package:// calibration YAML; empty: '
                      '$ROS_HOME/camera_info/<camera_name>.yaml', read_only=True)
        reliable = declare(self, 'reliable', False, 'Reliable QoS (default: sensor-data best effort)', read_only=True)
        depth = declare(self, 'qos_depth', 5, 'History depth of the image publishers', low=1, high=1000,
                        read_only=True)
        publish_rect = declare(self, 'publish_rect', False, 'Also publish image_rect (needs a calibration)',
                               read_only=True)
        publish_compressed = declare(self, 'publish_compressed', False,
                                     'Also publish image_raw/compressed (sensor_msgs/CompressedImage, JPEG)',
                                     read_only=True)
        self.jpeg_quality = declare(self, 'jpeg_quality', 90, 'JPEG quality of image_raw/compressed',
                                    low=1, high=100, read_only=True)
        hil_url = declare(self, 'hil_model_url', '', 'file:// HIL model from `calibrate hil`: publish image_hil, '
                          'the capture with the facility distortion removed', read_only=True)
        backoff_initial_s = declare(self, 'reconnect_initial_s', 0.1, 'First wait before reopening a lost source',
                                    low=0.001, high=60.0, read_only=True)
        backoff_max_s = declare(self, 'reconnect_max_s', 5.0, 'Longest wait between reopen attempts',
                                low=0.001, high=600.0, read_only=True)
        if self.encoding not in ENCODINGS:
            raise CaptureError(f'parameter encoding {self.encoding!r} is not one of {ENCODINGS}')
        self.capture = Capture(
            make_source(source, kind, width=width, height=height, fps=fps, pixel_format=pixel_format, loop=loop,
                        grayscale=self.encoding == 'mono8'), fps, backoff_initial_s, backoff_max_s)
        # Sensor-data QoS (best effort, volatile) unless asked for reliable delivery.
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        image_type = rclpy_class('sensor_msgs/msg/Image')
        self._image_pub = self.create_publisher(image_type, 'image_raw', qos)
        self._info_pub = self.create_publisher(rclpy_class('sensor_msgs/msg/CameraInfo'), 'camera_info', qos)
        self._rect_pub = self.create_publisher(image_type, 'image_rect', qos) if publish_rect else None
        self._compressed_pub = self.create_publisher(rclpy_class('sensor_msgs/msg/CompressedImage'),
                                                     'image_raw/compressed', qos) if publish_compressed else None
        self._hil_pub = None
        self._hil_maps = None
        if hil_url:
            self._hil = HilModel.load(resolve_camera_info_url(hil_url, self.camera_name))
            self._hil_maps = self._hil.downstream_maps()
            self._hil_pub = self.create_publisher(image_type, 'image_hil', qos)

        self._warned = set()
        try:
            self.calibration_path = resolve_camera_info_url(url, self.camera_name)
        except CameraModelError as exc:
            # As camera_info_manager: a bad URL leaves the camera uncalibrated, it does not stop it.
            self.calibration_path, self._url_error = None, exc
            self.reject('calibration', exc)
        self.calibration = self._load_calibration()
        self._stream_model = None
        self._rect_maps = None
        self.create_service(SetCameraInfo, 'set_camera_info', self._on_set_camera_info)
        self.create_timer(1.0 / fps, self._on_timer)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _load_calibration(self) -> CameraModel | None:
        if self.calibration_path is None:
            return None
        if not self.calibration_path.exists():
            self._warn_once('missing', f'camera calibration file {self.calibration_path} not found: '
                            'publishing an uncalibrated camera_info')
            return None
        try:
            return load_camera_yaml(self.calibration_path)
        except CameraModelError as exc:
            self.reject('calibration', exc)
            return None

    def _model_for(self, width: int, height: int) -> CameraModel:
        """The calibration when it fits the stream, else an uncalibrated model (K = 0) of the stream's size."""
        model = self._stream_model
        if model is not None and (model.width, model.height) == (width, height):
            return model
        cal = self.calibration
        if cal is not None and (cal.width, cal.height) == (width, height):
            model = cal
        else:
            if cal is not None:
                self.reject('calibration', f'calibration {self.calibration_path} is for {cal.width}x{cal.height} '
                            f'but the stream is {width}x{height}: publishing an uncalibrated camera_info')
            model = CameraModel(width=width, height=height, K=np.zeros((3, 3)), camera_name=self.camera_name)
        self._stream_model = model
        self._rect_maps = model.rectify_maps() if model.is_calibrated and self._rect_pub is not None else None
        return model

    def _on_timer(self) -> None:
        frame = self.capture.poll()
        if frame is None:
            if self.capture.state == 'reconnecting':
                self.get_logger().warning(
                    f"source {self.get_parameter('source').value!r} cannot be opened or stopped delivering; "
                    f'retrying with backoff (attempts so far: {self.capture.reconnect_attempts})',
                    throttle_duration_sec=BAD_INPUT_LOG_PERIOD_S)
            return
        stamp_ns = self.get_clock().now().nanoseconds
        image = convert_frame(frame, self.encoding)
        height, width = image.shape[:2]
        model = self._model_for(width, height)
        self._image_pub.publish(array_to_image(image, self.encoding, stamp_ns, self.frame_id))
        self._info_pub.publish(model_to_camera_info(model, stamp_ns, self.frame_id))
        self.counts['published'] += 1
        if self._compressed_pub is not None:
            self._compressed_pub.publish(array_to_compressed(image, 'jpeg', self.jpeg_quality, stamp_ns, self.frame_id,
                                                             encoding=self.encoding))
        if self._rect_pub is not None:
            if self._rect_maps is None:
                self._warn_once('rect', 'image_rect needs a calibration that fits the stream: not published')
            else:
                rect = cv2.remap(image, *self._rect_maps, cv2.INTER_LINEAR)
                self._rect_pub.publish(array_to_image(rect, self.encoding, stamp_ns, self.frame_id))
        if self._hil_pub is not None:
            if self._hil_maps[0].shape != (height, width):
                self.reject('hil', f'HIL model is for {self._hil.camera.width}x{self._hil.camera.height}, '
                            f'the stream is {width}x{height}')
            else:
                self._hil_pub.publish(array_to_image(cv2.remap(image, *self._hil_maps, cv2.INTER_LINEAR),
                                                     self.encoding, stamp_ns, self.frame_id))

    def _on_set_camera_info(self, request, response):
        try:
            if self.calibration_path is None:
                raise self._url_error
            model = camera_info_to_model(request.camera_info).validate()
            stream = self._stream_model
            if stream is not None and (model.width, model.height) != (stream.width, stream.height):
                # Written, it would replace a good calibration with one the stream cannot use.
                raise CameraModelError(f'camera_info is for {model.width}x{model.height} but the stream is '
                                       f'{stream.width}x{stream.height}')
            model.camera_name = self.camera_name
            self.calibration_path.parent.mkdir(parents=True, exist_ok=True)
            save_camera_yaml(model, self.calibration_path)
        except (MessageError, CameraModelError, OSError) as exc:
            self.reject('set_camera_info', exc)
            return fill_set_camera_info_response(response, False, str(exc))
        self.calibration, self._stream_model = model, None
        self.counts['calibrations_set'] += 1
        self.get_logger().info(f'calibration written to {self.calibration_path}')
        return fill_set_camera_info_response(response, True, f'written to {self.calibration_path}')

    def diagnostic_values(self) -> dict:
        s = self.capture.stats()
        return {'state': s.state, 'requested_fps': f'{s.requested_fps:.2f}', 'actual_fps': f'{s.actual_fps:.2f}',
                'frames': s.frames, 'dropped': s.dropped, 'reconnects': s.reconnects,
                'reconnect_attempts': s.reconnect_attempts, 'unreadable_files': s.unreadable,
                'calibrated': bool(self._stream_model is not None and self._stream_model.is_calibrated)}

    def diagnostic_level(self) -> str:
        return 'WARN' if self.capture.state == 'reconnecting' else super().diagnostic_level()

    def destroy_node(self):
        self.capture.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(CameraCaptureNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
