"""camera_capture over real DDS: a video file and an image folder written here, through the real capture path."""
import os
import time

import cv2
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from sensor_msgs.srv import SetCameraInfo
from diagnostic_msgs.msg import DiagnosticArray

from ar_tracking.calibration.hil import HilModel, fit_hil
from ar_tracking.calibration.hil_sim import CollimatorDistortion, SimulatedFacility
from ar_tracking.camera.model import CameraModel, load_camera_yaml, save_camera_yaml
from ar_tracking.nodes.camera_capture import CameraCaptureNode
from msg_adapters.camera_info import camera_info_to_model, model_to_camera_info
from msg_adapters.diagnostics import msg_to_diagnostics
from msg_adapters.image import compressed_to_array, image_to_array
from msg_adapters.time import stamp_to_ns

pytestmark = pytest.mark.ros

SIZE = (320, 240)


def write_video(path, frames, fps=25.0):
    """An MJPG .avi; written beside and renamed, so a reader never opens half a file."""
    tmp = str(path) + '.part.avi'
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*'MJPG'), fps, (frames[0].shape[1], frames[0].shape[0]))
    assert writer.isOpened()
    for f in frames:
        writer.write(f)
    writer.release()
    os.replace(tmp, path)


def numbered_frames(n, size=SIZE, seed=0):
    rng = np.random.default_rng(seed)
    frames = []
    for k in range(n):
        f = cv2.resize(rng.integers(0, 255, (size[1] // 8, size[0] // 8, 3), dtype=np.uint8), size,
                       interpolation=cv2.INTER_NEAREST)
        cv2.putText(f, str(k), (10, size[1] // 2), cv2.FONT_HERSHEY_SIMPLEX, 2, (255, 255, 255), 3)
        frames.append(f)
    return frames


def decoded(path):
    """The frames OpenCV decodes from the file: what the node must publish."""
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            return out
        out.append(f)


def calibration(size=SIZE):
    return CameraModel.from_intrinsics(size[0], size[1], 300.0, 301.0, size[0] / 2 - 0.5, size[1] / 2 + 1.5,
                                       D=(-0.2, 0.05, 0.001, -0.001, 0.0), camera_name='testcam')


class Listener(Node):
    def __init__(self, namespace='/camera'):
        super().__init__('listener')
        self.images, self.infos, self.rects, self.hils, self.diags = [], [], [], [], []
        self.create_subscription(Image, f'{namespace}/image_hil', self.hils.append, qos_profile_sensor_data)
        self.compressed = []
        self.create_subscription(CompressedImage, f'{namespace}/image_raw/compressed', self.compressed.append,
                                 qos_profile_sensor_data)
        self.create_subscription(Image, f'{namespace}/image_raw', self.images.append, qos_profile_sensor_data)
        self.create_subscription(CameraInfo, f'{namespace}/camera_info', self.infos.append, qos_profile_sensor_data)
        self.create_subscription(Image, f'{namespace}/image_rect', self.rects.append, qos_profile_sensor_data)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)

    def last_diagnostics(self):
        return msg_to_diagnostics(self.diags[-1])[0].values


@pytest.fixture
def graph(ros_context):
    made = []

    def start(**params):
        params.setdefault('diagnostics_period_s', 0.1)
        node = CameraCaptureNode(namespace='/camera',
                                 parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        listener = Listener()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(listener)
        made.append((executor, node, listener))
        return executor, node, listener

    yield start
    for executor, node, listener in made:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()


def spin_until(executor, condition, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, 'timed out'
        executor.spin_once(timeout_sec=0.02)


def wait_for_subscribers(executor, node):
    spin_until(executor, lambda: node._image_pub.get_subscription_count() > 0
               and node._info_pub.get_subscription_count() > 0)


def test_video_file_frames_stamps_camera_info_and_rect(graph, tmp_path):
    video = tmp_path / 'clip.avi'
    write_video(video, numbered_frames(8))
    expected = decoded(video)
    cal_path = tmp_path / 'cam.yaml'
    save_camera_yaml(calibration(), cal_path)
    executor, node, listener = graph(source=str(video), fps=40.0, camera_info_url=f'file://{cal_path}',
                                     publish_rect=True, frame_id='testcam_optical_frame', reliable=True)
    # Best-effort subscribers receive a reliable publisher; wait so no early frame is lost.
    wait_for_subscribers(executor, node)
    t0 = node.get_clock().now().nanoseconds
    spin_until(executor, lambda: len(listener.images) >= len(expected) and len(listener.rects) >= len(expected)
               and node.capture.state == 'finished')
    t1 = node.get_clock().now().nanoseconds
    assert len(listener.images) == len(expected) == 8
    for msg, frame in zip(listener.images, expected):
        assert msg.encoding == 'bgr8' and msg.header.frame_id == 'testcam_optical_frame'
        np.testing.assert_array_equal(image_to_array(msg), frame)
    stamps = [stamp_to_ns(m.header.stamp) for m in listener.images]
    assert all(t0 <= s <= t1 for s in stamps) and np.all(np.diff(stamps) > 0)
    # 40 fps timer: frames about 25 ms apart (loose: a shared CI machine).
    assert 10e6 < np.median(np.diff(stamps)) < 100e6
    assert [stamp_to_ns(m.header.stamp) for m in listener.infos] == stamps
    model = camera_info_to_model(listener.infos[0])
    np.testing.assert_allclose(model.K, calibration().K)
    np.testing.assert_allclose(model.D, calibration().D)
    maps = calibration().rectify_maps()
    for raw, rect in zip(listener.images, listener.rects):
        np.testing.assert_array_equal(image_to_array(rect), cv2.remap(image_to_array(raw), *maps, cv2.INTER_LINEAR))
    spin_until(executor, lambda: listener.diags and listener.last_diagnostics()['state'] == 'finished')
    values = listener.last_diagnostics()
    assert values['frames'] == '8' and values['reconnects'] == '0' and values['calibrated'] == 'True'


def test_missing_calibration_then_set_camera_info_writes_yaml(graph, tmp_path):
    folder = tmp_path / 'frames'
    folder.mkdir()
    frames = numbered_frames(4, seed=3)
    for k, f in enumerate(frames):
        cv2.imwrite(str(folder / f'frame_{k:03d}.png'), f)
    cal_path = tmp_path / 'calib' / 'cam.yaml'
    executor, node, listener = graph(source=str(folder), fps=50.0, loop=True, camera_name='testcam',
                                     camera_info_url=f'file://{cal_path}', encoding='rgb8', publish_compressed=True)
    spin_until(executor, lambda: len(listener.infos) >= 6 and len(listener.compressed) >= 2)
    # image_raw/compressed: the same frame, same stamp, JPEG-close, restored to rgb8.
    by_stamp = {stamp_to_ns(m.header.stamp): m for m in listener.images}
    jpeg = listener.compressed[0]
    raw = image_to_array(by_stamp[stamp_to_ns(jpeg.header.stamp)]).astype(float)
    assert jpeg.format.startswith('rgb8; jpeg')
    decoded = compressed_to_array(jpeg).astype(float)
    # Sharp random colour blocks are JPEG's worst case; the channel order must still be right.
    assert np.abs(decoded - raw).mean() < 12.0
    assert np.abs(decoded - raw[:, :, ::-1]).mean() > 2 * np.abs(decoded - raw).mean()
    # The folder in name order, converted to RGB, looping; PNG is lossless so the pixels are exact.
    first = [image_to_array(m) for m in listener.images[:6]]
    start = next(k for k in range(4) if np.array_equal(first[0], cv2.cvtColor(frames[k], cv2.COLOR_BGR2RGB)))
    for j, img in enumerate(first):
        np.testing.assert_array_equal(img, cv2.cvtColor(frames[(start + j) % 4], cv2.COLOR_BGR2RGB))
    uncalibrated = camera_info_to_model(listener.infos[-1])
    assert not uncalibrated.is_calibrated and (uncalibrated.width, uncalibrated.height) == SIZE

    client = node.create_client(SetCameraInfo, '/camera/set_camera_info')
    assert client.wait_for_service(timeout_sec=5.0)
    request = SetCameraInfo.Request(camera_info=model_to_camera_info(calibration()))
    future = client.call_async(request)
    spin_until(executor, future.done)
    assert future.result().success, future.result().status_message
    written = load_camera_yaml(cal_path)
    np.testing.assert_allclose(written.K, calibration().K)
    np.testing.assert_allclose(written.D, calibration().D)
    assert written.camera_name == 'testcam'
    seen = len(listener.infos)
    spin_until(executor, lambda: len(listener.infos) > seen + 1)
    np.testing.assert_allclose(camera_info_to_model(listener.infos[-1]).K, calibration().K)

    bad = model_to_camera_info(calibration())
    bad.distortion_model = 'no_such_model'
    future = client.call_async(SetCameraInfo.Request(camera_info=bad))
    spin_until(executor, future.done)
    assert not future.result().success and 'distortion_model' in future.result().status_message
    np.testing.assert_allclose(load_camera_yaml(cal_path).K, calibration().K)
    # A calibration of another size would replace the good one with one the stream cannot use.
    future = client.call_async(SetCameraInfo.Request(camera_info=model_to_camera_info(calibration((640, 480)))))
    spin_until(executor, future.done)
    assert not future.result().success and 'but the stream is' in future.result().status_message
    np.testing.assert_allclose(load_camera_yaml(cal_path).K, calibration().K)


@pytest.mark.parametrize('content, url, reason', [
    ('image_width: 320\nimage_height: 240\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2]}\n', None, 'partial YAML'),
    ('image_width: [320\n', None, 'not YAML'),
    (None, None, 'size differs from the stream'),
    (None, 'http://example.org/cam.yaml', 'unsupported URL'),
])
def test_unusable_calibration_publishes_uncalibrated(graph, tmp_path, content, url, reason):
    video = tmp_path / 'clip.avi'
    write_video(video, numbered_frames(3))
    cal_path = tmp_path / 'cam.yaml'
    if content is None:
        save_camera_yaml(calibration((640, 480)), cal_path)
    else:
        cal_path.write_text(content)
    executor, node, listener = graph(source=str(video), fps=50.0, loop=True,
                                     camera_info_url=url or f'file://{cal_path}')
    spin_until(executor, lambda: len(listener.infos) >= 3)
    model = camera_info_to_model(listener.infos[-1])
    assert not model.is_calibrated, reason
    assert (model.width, model.height) == SIZE
    assert node.counts['rejected_calibration'] == 1


def test_removed_then_replaced_video_reconnects_with_backoff(graph, tmp_path):
    video = tmp_path / 'clip.avi'
    write_video(video, numbered_frames(5))
    executor, node, listener = graph(source=str(video), fps=50.0, loop=True, reconnect_initial_s=0.02,
                                     reconnect_max_s=0.16, camera_info_url=f'file://{tmp_path}/none.yaml')
    spin_until(executor, lambda: len(listener.images) >= 7)
    os.remove(video)
    spin_until(executor, lambda: node.capture.state == 'reconnecting')
    lost_at = len(listener.images)
    t_lost = time.monotonic()
    spin_until(executor, lambda: time.monotonic() - t_lost > 1.0)
    stats = node.capture.stats()
    # Backoff 0.02, 0.04, 0.08, then 0.16 s: about 8 attempts in 1 s, not one per 20 ms period (50).
    assert 4 <= stats.reconnect_attempts <= 12, stats
    assert stats.dropped >= 20 and stats.reconnects == 0  # ~50 periods in 1 s; fewer on a loaded machine
    assert len(listener.images) == lost_at
    spin_until(executor, lambda: listener.diags and listener.last_diagnostics()['state'] == 'reconnecting')
    assert float(listener.last_diagnostics()['actual_fps']) < 10.0
    assert msg_to_diagnostics(listener.diags[-1])[0].level == 'WARN'

    write_video(video, numbered_frames(5, size=(160, 120), seed=9))
    spin_until(executor, lambda: any(m.width == 160 for m in listener.images[lost_at:]))
    assert node.capture.stats().reconnects == 1
    new = [m for m in listener.images[lost_at:] if m.width == 160]
    assert new[0].height == 120
    spin_until(executor, lambda: camera_info_to_model(listener.infos[-1]).width == 160)
    spin_until(executor, lambda: listener.last_diagnostics()['reconnects'] == '1'
               and listener.last_diagnostics()['state'] == 'streaming')


def test_hil_downstream_compensation_output(graph, tmp_path):
    camera = CameraModel.from_intrinsics(*SIZE, 600.0, 600.0, 159.5, 119.5, D=(-0.05, 0, 0, 0, 0))
    screen = CameraModel.from_intrinsics(640, 480, 450.0, 450.0, 319.5, 239.5)
    facility = SimulatedFacility(camera, screen, CollimatorDistortion.typical(0.35, radial_fraction=0.01))
    fit_hil(camera, screen, *facility.patterns(seed=1, count=20), degree=3).save(tmp_path / 'hil.yaml')
    video = tmp_path / 'clip.avi'
    write_video(video, numbered_frames(3))
    executor, node, listener = graph(source=str(video), fps=50.0, hil_model_url=f'file://{tmp_path}/hil.yaml',
                                     camera_info_url=f'file://{tmp_path}/none.yaml', reliable=True)
    wait_for_subscribers(executor, node)
    spin_until(executor, lambda: len(listener.hils) >= 3 and len(listener.images) >= 3)
    maps = HilModel.load(tmp_path / 'hil.yaml').downstream_maps()
    for raw, hil in zip(listener.images, listener.hils):
        assert stamp_to_ns(raw.header.stamp) == stamp_to_ns(hil.header.stamp)
        expected = cv2.remap(image_to_array(raw), *maps, cv2.INTER_LINEAR)
        np.testing.assert_array_equal(image_to_array(hil), expected)
        assert not np.array_equal(image_to_array(hil), image_to_array(raw))


def test_console_node_with_the_params_file_in_its_own_process(ros_context, tmp_path):
    """main() as `ros2 run` starts it, with params/camera_capture.yaml, heard from this process."""
    import signal
    import subprocess
    import sys
    from pathlib import Path

    video = tmp_path / 'clip.avi'
    write_video(video, numbered_frames(4))
    params = Path(__file__).resolve().parents[1] / 'params' / 'camera_capture.yaml'
    listener = Listener()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ar_tracking.nodes.camera_capture', '--ros-args', '--params-file', str(params),
         '-p', f'source:={video}', '-p', 'loop:=true', '-p', 'width:=0', '-p', 'height:=0', '-p', "pixel_format:=''",
         '-p', f'camera_info_url:=file://{tmp_path}/none.yaml', '-r', '__ns:=/camera'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        executor = SingleThreadedExecutor()
        executor.add_node(listener)
        spin_until(executor, lambda: len(listener.images) >= 5 and len(listener.infos) >= 5, timeout_s=30.0)
        assert listener.images[0].header.frame_id == 'camera_optical_frame'
        assert (listener.images[0].width, listener.images[0].height) == SIZE
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
        executor.shutdown()
        listener.destroy_node()
    assert proc.returncode == 0, err
    assert 'not found: publishing an uncalibrated camera_info' in err


@pytest.mark.parametrize('kind, name, reason', [('video', 'clip.avi', 'video file not found'),
                                                ('images', 'frames', 'image folder not found')])
def test_console_node_with_a_missing_file_or_folder_exits_2_with_one_line(tmp_path, kind, name, reason):
    """It retried forever, warning '0 attempts so far' every 5 s."""
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, '-m', 'ar_tracking.nodes.camera_capture', '--ros-args', '-p', f'source:={tmp_path / name}',
         '-p', f'source_kind:={kind}', '-p', f'camera_info_url:=file://{tmp_path}/none.yaml'],
        capture_output=True, text=True, timeout=30)
    assert (result.returncode, result.stderr) == (2, f'CameraCaptureNode: {tmp_path / name}: {reason}\n')


def test_an_absent_device_keeps_retrying_and_counts_every_attempt(graph, tmp_path):
    """A device may be plugged in later; its attempts counted only after a first open (stuck at 0)."""
    executor, node, listener = graph(source='/dev/video_not_plugged_in', source_kind='device', fps=50.0,
                                     reconnect_initial_s=0.02, reconnect_max_s=0.08,
                                     camera_info_url=f'file://{tmp_path}/none.yaml')
    spin_until(executor, lambda: listener.diags and int(listener.last_diagnostics()['reconnect_attempts']) >= 3)
    assert listener.last_diagnostics()['state'] == 'reconnecting'
    assert msg_to_diagnostics(listener.diags[-1])[0].level == 'WARN'
